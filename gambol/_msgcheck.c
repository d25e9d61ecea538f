/* The fast decoding path of gambol.codec in C: the exact-type checks of one decoded message map.

   Why C: every control tick each receiver checks the State it decodes (24 fields, two name lists, nine
   float arrays), and the generated Python check (codec._fast_decoder_py) cost about twice msgpack's own
   unpacking of the same bytes. This does the same tests in the same order with the same conversions, in
   place (f64s bytes to read-only float64 arrays as numpy.frombuffer makes them, an
   int where a float is due to that float, an absent optional field to its default) and raises the caller's
   "slow" exception on anything it does not expect, so the full checks then decide, as with the Python path.
   tests/test_msgcheck.py runs both on the shared test vectors and on mutated messages and compares results.

   A Checker is built once per message kind from its field table:
     Checker(fields, slow_exc, dtype, f64s_default)
   fields: a tuple of (name, type, required, default[, finite, size_k, size_ref, multiple_of, empty_ok]) in the
   schema's order (header fields first); type one of int bool str float f64s strs ints map maps any; default:
   the value an absent optional field gets (not used for f64s: f64s_default(default) is called each time, a
   fresh array as the Python path makes). The schema's checks on values (messages/schema.yaml): finite (a float
   or every value of an f64s is not NaN or +-inf), size_k and size_ref (the field has size_k values, or size_k
   per item of the list field size_ref; 0: no size), multiple_of (a whole number of groups of that many values;
   0 or 1: any), empty_ok (an empty value passes the size checks). Sizes are checked after every field's type,
   as codec._decode_checked does. */

#define PY_SSIZE_T_CLEAN
#include <Python.h>

#define NPY_NO_DEPRECATED_API NPY_1_7_API_VERSION
#include <numpy/arrayobject.h>

#include <stddef.h>
#include <stdint.h>
#include <string.h>

enum { T_INT, T_BOOL, T_STR, T_FLOAT, T_F64S, T_STRS, T_INTS, T_MAP, T_MAPS, T_ANY };

typedef struct {
  PyObject* name; /* str */
  int type;
  int required;
  PyObject* dflt;
  int finite;
  Py_ssize_t size_k;
  PyObject* size_ref; /* str, or NULL: exactly size_k values */
  Py_ssize_t multiple_of;
  int empty_ok;
} FieldSpec;

typedef struct {
  PyObject_HEAD
  Py_ssize_t n;
  FieldSpec* fields;
  PyObject *slow, *dtype, *f64s_default;
  vectorcallfunc vectorcall;
} Checker;

static int type_code(PyObject* s) {
  static const char* names[] = {"int", "bool", "str", "float", "f64s", "strs", "ints", "map", "maps", "any"};
  const char* t = PyUnicode_AsUTF8(s);
  if (!t) return -1;
  for (int i = 0; i <= T_ANY; i++)
    if (strcmp(t, names[i]) == 0) return i;
  PyErr_Format(PyExc_ValueError, "unknown field type %R", s);
  return -1;
}

/* 0: fine, 1: not what the fast path expects (slow), -1: a Python error */
static int all_exact(PyObject* list, PyTypeObject* want) {
  Py_ssize_t n = PyList_GET_SIZE(list);
  for (Py_ssize_t i = 0; i < n; i++)
    if (Py_TYPE(PyList_GET_ITEM(list, i)) != want) return 1;
  return 0;
}

static int keys_exact_str(PyObject* dict) {
  PyObject *k, *v;
  Py_ssize_t pos = 0;
  while (PyDict_Next(dict, &pos, &k, &v))
    if (!PyUnicode_CheckExact(k)) return 1;
  return 0;
}

/* numpy.frombuffer(v, "<f8") as numpy's own code makes it (the bytes as base, read-only, C order, alignment
   as the address gives it), without the call's argument parsing: a third of the State's checks went there. */
static PyObject* f64s_array(Checker* self, PyObject* v) {
  npy_intp dims[1] = {PyBytes_GET_SIZE(v) / 8};
  PyArray_Descr* descr = (PyArray_Descr*)self->dtype;
  Py_INCREF(descr); /* stolen below */
  PyObject* arr = PyArray_NewFromDescr(&PyArray_Type, descr, 1, dims, NULL, PyBytes_AS_STRING(v),
                                       NPY_ARRAY_C_CONTIGUOUS | NPY_ARRAY_F_CONTIGUOUS, NULL);
  if (!arr) return NULL;
  Py_INCREF(v);
  if (PyArray_SetBaseObject((PyArrayObject*)arr, v) < 0) { /* steals v, even on failure */
    Py_DECREF(arr);
    return NULL;
  }
  PyArray_UpdateFlags((PyArrayObject*)arr, NPY_ARRAY_ALIGNED);
  return arr;
}

/* 1 when none of the n little-endian float64 at p is NaN or +-inf (exponent bits all set). One pass without a
   branch per value: a State's nine arrays (a few hundred values) cost well under a microsecond. */
static int all_finite(const char* p, Py_ssize_t n) {
  const uint64_t exp = 0x7ff0000000000000ULL;
  uint64_t bad = 0;
  for (Py_ssize_t i = 0; i < n; i++) {
    uint64_t bits;
    memcpy(&bits, p + 8 * i, 8);
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_BIG_ENDIAN__
    bits = __builtin_bswap64(bits);
#endif
    bad |= (uint64_t)((bits & exp) == exp);
  }
  return !bad;
}

/* Check (and convert) one present value; 0 fine, 1 slow, -1 error. */
static int check_value(Checker* self, PyObject* o, FieldSpec* f, PyObject* v) {
  switch (f->type) {
    case T_INT:
      return PyLong_CheckExact(v) ? 0 : 1;
    case T_BOOL:
      return PyBool_Check(v) ? 0 : 1;
    case T_STR:
      return PyUnicode_CheckExact(v) ? 0 : 1;
    case T_FLOAT:
      if (PyFloat_CheckExact(v)) return f->finite && !isfinite(PyFloat_AS_DOUBLE(v)) ? 1 : 0;
      if (PyLong_CheckExact(v)) {
        /* float(v): msgpack's ints fit 64 bits, so this never overflows, and rounds as float() does */
        PyObject* fv = PyNumber_Float(v);
        if (!fv) return -1;
        int rc = PyDict_SetItem(o, f->name, fv);
        Py_DECREF(fv);
        return rc < 0 ? -1 : 0;
      }
      return 1;
    case T_F64S: {
      if (!PyBytes_CheckExact(v) || (PyBytes_GET_SIZE(v) & 7)) return 1;
      PyObject* arr = f64s_array(self, v);
      if (!arr) return -1;
      int rc = PyDict_SetItem(o, f->name, arr);
      Py_DECREF(arr);
      if (rc < 0) return -1;
      /* checked once converted, as the Python path does: a refusal leaves the same map */
      return f->finite && !all_finite(PyBytes_AS_STRING(v), PyBytes_GET_SIZE(v) / 8) ? 1 : 0;
    }
    case T_STRS:
      return PyList_CheckExact(v) ? all_exact(v, &PyUnicode_Type) : 1;
    case T_INTS:
      return PyList_CheckExact(v) ? all_exact(v, &PyLong_Type) : 1;
    case T_MAP:
      return PyDict_CheckExact(v) ? keys_exact_str(v) : 1;
    case T_MAPS:
      return PyList_CheckExact(v) ? all_exact(v, &PyDict_Type) : 1;
    default:
      return 0;
  }
}

/* The number of items of a checked value (a list, or an f64s as its array); -1: neither. */
static Py_ssize_t length_of(PyObject* v) {
  if (PyList_CheckExact(v)) return PyList_GET_SIZE(v);
  if (PyArray_Check(v) && PyArray_NDIM((PyArrayObject*)v) == 1) return PyArray_DIM((PyArrayObject*)v, 0);
  return -1;
}

/* The field's size and multiple_of; 0 fine, 1 slow, -1 error. */
static int check_size(PyObject* o, FieldSpec* f) {
  PyObject* v = PyDict_GetItemWithError(o, f->name); /* borrowed */
  if (!v) return PyErr_Occurred() ? -1 : 1;
  Py_ssize_t n = length_of(v);
  if (n < 0) return 1;
  if (n == 0 && f->empty_ok) return 0;
  if (f->size_k > 0) {
    Py_ssize_t want = f->size_k;
    if (f->size_ref) {
      PyObject* r = PyDict_GetItemWithError(o, f->size_ref);
      if (!r) return PyErr_Occurred() ? -1 : 1;
      if (!PyList_CheckExact(r)) return 1;
      want *= PyList_GET_SIZE(r);
    }
    if (n != want) return 1;
  }
  if (f->multiple_of > 1 && n % f->multiple_of) return 1;
  return 0;
}

static PyObject* checker_check(Checker* self, PyObject* o) {
  if (!PyDict_CheckExact(o) || PyDict_GET_SIZE(o) > self->n) goto slow;
  for (Py_ssize_t i = 0; i < self->n; i++) {
    FieldSpec* f = &self->fields[i];
    PyObject* v = PyDict_GetItemWithError(o, f->name); /* borrowed */
    if (!v) {
      if (PyErr_Occurred()) return NULL;
      if (f->required) goto slow;
      PyObject* d;
      if (f->type == T_F64S) {
        d = PyObject_CallOneArg(self->f64s_default, f->dflt);
        if (!d) return NULL;
      } else {
        d = f->dflt;
        Py_INCREF(d);
      }
      int rc = PyDict_SetItem(o, f->name, d);
      Py_DECREF(d);
      if (rc < 0) return NULL;
      continue; /* the Python path checks a default as it was set: they are all of their field's type */
    }
    Py_INCREF(v); /* a conversion below replaces it in the dict */
    int rc = check_value(self, o, f, v);
    Py_DECREF(v);
    if (rc < 0) return NULL;
    if (rc > 0) goto slow;
  }
  if (PyDict_GET_SIZE(o) != self->n) goto slow;
  for (Py_ssize_t i = 0; i < self->n; i++) { /* sizes, once every field has its type */
    FieldSpec* f = &self->fields[i];
    if (f->size_k == 0 && f->multiple_of < 2) continue;
    int rc = check_size(o, f);
    if (rc < 0) return NULL;
    if (rc > 0) goto slow;
  }
  Py_INCREF(o);
  return o;
slow:
  PyErr_SetNone(self->slow);
  return NULL;
}

static PyObject* checker_vectorcall(PyObject* callable, PyObject* const* args, size_t nargsf, PyObject* kwnames) {
  Py_ssize_t nargs = PyVectorcall_NARGS(nargsf);
  if (nargs != 1 || (kwnames && PyTuple_GET_SIZE(kwnames))) {
    PyErr_SetString(PyExc_TypeError, "Checker takes one message map");
    return NULL;
  }
  return checker_check((Checker*)callable, args[0]);
}

static void checker_dealloc(Checker* self) {
  PyObject_GC_UnTrack(self);
  if (self->fields) {
    for (Py_ssize_t i = 0; i < self->n; i++) {
      Py_XDECREF(self->fields[i].name);
      Py_XDECREF(self->fields[i].dflt);
      Py_XDECREF(self->fields[i].size_ref);
    }
    PyMem_Free(self->fields);
  }
  Py_XDECREF(self->slow);
  Py_XDECREF(self->dtype);
  Py_XDECREF(self->f64s_default);
  Py_TYPE(self)->tp_free((PyObject*)self);
}

static int checker_traverse(Checker* self, visitproc visit, void* arg) {
  for (Py_ssize_t i = 0; i < self->n && self->fields; i++) Py_VISIT(self->fields[i].dflt);
  Py_VISIT(self->slow);
  Py_VISIT(self->dtype);
  Py_VISIT(self->f64s_default);
  return 0;
}

static PyObject* checker_new(PyTypeObject* type, PyObject* args, PyObject* kwds) {
  PyObject *fields, *slow, *dtype, *f64s_default;
  if (!PyArg_ParseTuple(args, "O!OOO:Checker", &PyTuple_Type, &fields, &slow, &dtype, &f64s_default))
    return NULL;
  if (!PyArray_DescrCheck(dtype) || ((PyArray_Descr*)dtype)->type_num != NPY_DOUBLE) {
    PyErr_SetString(PyExc_TypeError, "Checker: dtype must be numpy.dtype('<f8')");
    return NULL;
  }
  if (!PyExceptionClass_Check(slow)) {
    PyErr_SetString(PyExc_TypeError, "Checker: slow must be an exception class");
    return NULL;
  }
  Checker* self = (Checker*)type->tp_alloc(type, 0);
  if (!self) return NULL;
  self->vectorcall = checker_vectorcall;
  Py_ssize_t n = PyTuple_GET_SIZE(fields);
  self->fields = PyMem_Calloc(n ? n : 1, sizeof(FieldSpec));
  if (!self->fields) {
    Py_DECREF(self);
    return PyErr_NoMemory();
  }
  for (Py_ssize_t i = 0; i < n; i++) {
    PyObject *name, *tname, *dflt, *size_ref = Py_None;
    int required, finite = 0, empty_ok = 0;
    Py_ssize_t size_k = 0, multiple_of = 0;
    PyObject* item = PyTuple_GET_ITEM(fields, i);
    if (!PyTuple_Check(item) || !PyArg_ParseTuple(item, "UUpO|pnOnp", &name, &tname, &required, &dflt, &finite,
                                                  &size_k, &size_ref, &multiple_of, &empty_ok)) {
      if (!PyErr_Occurred())
        PyErr_SetString(PyExc_TypeError, "Checker: a field is (name, type, required, default[, finite, size_k, "
                                         "size_ref, multiple_of, empty_ok])");
      Py_DECREF(self);
      return NULL;
    }
    if (size_k < 0 || multiple_of < 0 || (size_ref != Py_None && !PyUnicode_Check(size_ref))) {
      PyErr_SetString(PyExc_ValueError, "Checker: size_k and multiple_of are >= 0, size_ref a name or None");
      Py_DECREF(self);
      return NULL;
    }
    int t = type_code(tname);
    if (t < 0) {
      Py_DECREF(self);
      return NULL;
    }
    Py_INCREF(name);
    PyUnicode_InternInPlace(&name);
    self->fields[i].name = name;
    self->fields[i].type = t;
    self->fields[i].required = required;
    Py_INCREF(dflt);
    self->fields[i].dflt = dflt;
    self->fields[i].finite = finite;
    self->fields[i].size_k = size_k;
    self->fields[i].multiple_of = multiple_of;
    self->fields[i].empty_ok = empty_ok;
    if (size_ref != Py_None) {
      Py_INCREF(size_ref);
      PyUnicode_InternInPlace(&size_ref);
      self->fields[i].size_ref = size_ref;
    }
    self->n = i + 1;
  }
  self->n = n;
  Py_INCREF(slow);
  self->slow = slow;
  Py_INCREF(dtype);
  self->dtype = dtype;
  Py_INCREF(f64s_default);
  self->f64s_default = f64s_default;
  return (PyObject*)self;
}

static PyObject* checker_call(PyObject* self, PyObject* args, PyObject* kwds) {
  if (PyTuple_GET_SIZE(args) != 1 || (kwds && PyDict_GET_SIZE(kwds))) {
    PyErr_SetString(PyExc_TypeError, "Checker takes one message map");
    return NULL;
  }
  return checker_check((Checker*)self, PyTuple_GET_ITEM(args, 0));
}

static PyTypeObject CheckerType = {
    PyVarObject_HEAD_INIT(NULL, 0).tp_name = "gambol._msgcheck.Checker",
    .tp_basicsize = sizeof(Checker),
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_HAVE_GC | Py_TPFLAGS_HAVE_VECTORCALL,
    .tp_doc = "Exact-type checks of one decoded message map of one kind (gambol.codec's fast path).",
    .tp_new = checker_new,
    .tp_dealloc = (destructor)checker_dealloc,
    .tp_free = PyObject_GC_Del,
    .tp_traverse = (traverseproc)checker_traverse,
    .tp_call = checker_call,
    .tp_vectorcall_offset = offsetof(Checker, vectorcall),
};

static struct PyModuleDef moduledef = {PyModuleDef_HEAD_INIT, "gambol._msgcheck",
                                       "gambol.codec's fast message checks in C (see _msgcheck.c).", -1, NULL};

PyMODINIT_FUNC PyInit__msgcheck(void) {
  import_array();
  if (PyType_Ready(&CheckerType) < 0) return NULL;
  PyObject* m = PyModule_Create(&moduledef);
  if (!m) return NULL;
  Py_INCREF(&CheckerType);
  if (PyModule_AddObject(m, "Checker", (PyObject*)&CheckerType) < 0) {
    Py_DECREF(&CheckerType);
    Py_DECREF(m);
    return NULL;
  }
  return m;
}
