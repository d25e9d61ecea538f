/* The per-tick bookkeeping of gambol.sim.World.tick in C: the limit-spring arming test, the stability check,
   and the two small array kernels of a streaming target (bounds of a per-joint array, a row's live test).

   Why C: with a controller streaming targets every tick, the Python around mj_step (a dozen small numpy calls
   of ~0.5-1 us each) was ~25 % of a tick's time against bare physics (docs/performance.md, step_ratio). Each
   function here does the same arithmetic, in the same order, as the Python reference in world.py / layers.py
   / commands.py (compiled with -ffp-contract=off, so no fused multiply-add changes a rounding); the Python
   path stays, and tests/test_simtick.py runs both on the same inputs and compares the results bit for bit.

   Needs only MuJoCo's headers (mjData's layout); it calls no MuJoCo function, so it links to nothing. */

#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <mujoco/mujoco.h>

/* ---------------------------------------------------------------------------------------------------------
   Kernel: one World's fixed joint tables (qpos / qvel addresses, limit middles and half-widths) */
typedef struct {
  PyObject_HEAD
  PyObject* data_obj; /* the MjData, kept alive while the kernel reads its memory */
  mjData* d;
  int n, nv;
  int *qadr, *dadr;
  double *mid, *half;
  double horizon;
  unsigned char *mask, *prev;
  /* limit springs: per-joint limits, the spring torque each armed joint now adds to qfrc_applied, the armed
     joints (prev's ones, in joint order), the paper's constants, the largest excess seen */
  double *lo, *hi, *tau;
  int* armed;
  int n_armed;
  double kse, kse2, kde, clip, max_excess;
} Kernel;

static int fetch_doubles(PyObject* seq, int n, double* out, const char* what) {
  PyObject* fast = PySequence_Fast(seq, what);
  if (!fast) return -1;
  if (PySequence_Fast_GET_SIZE(fast) != n) {
    Py_DECREF(fast);
    PyErr_Format(PyExc_ValueError, "%s: %d values needed", what, n);
    return -1;
  }
  for (int i = 0; i < n; i++) {
    out[i] = PyFloat_AsDouble(PySequence_Fast_GET_ITEM(fast, i));
    if (out[i] == -1.0 && PyErr_Occurred()) {
      Py_DECREF(fast);
      return -1;
    }
  }
  Py_DECREF(fast);
  return 0;
}

static int fetch_ints(PyObject* seq, int n, int* out, const char* what) {
  PyObject* fast = PySequence_Fast(seq, what);
  if (!fast) return -1;
  if (PySequence_Fast_GET_SIZE(fast) != n) {
    Py_DECREF(fast);
    PyErr_Format(PyExc_ValueError, "%s: %d values needed", what, n);
    return -1;
  }
  for (int i = 0; i < n; i++) {
    long v = PyLong_AsLong(PySequence_Fast_GET_ITEM(fast, i));
    if (v == -1 && PyErr_Occurred()) {
      Py_DECREF(fast);
      return -1;
    }
    out[i] = (int)v;
  }
  Py_DECREF(fast);
  return 0;
}

static void Kernel_dealloc(Kernel* self) {
  Py_XDECREF(self->data_obj);
  free(self->qadr);
  free(self->dadr);
  free(self->mid);
  free(self->half);
  free(self->mask);
  free(self->prev);
  free(self->lo);
  free(self->hi);
  free(self->tau);
  free(self->armed);
  Py_TYPE(self)->tp_free((PyObject*)self);
}

/* Kernel(data, data_address, nv, qadr, dadr, mid, half, horizon, lo, hi, kse, kse2, kde, clip): lists of the
   joint tables, then the limit springs' limits and constants */
static int Kernel_init(Kernel* self, PyObject* args, PyObject* kw) {
  PyObject *data, *qadr, *dadr, *mid, *half, *lo, *hi;
  unsigned long long daddr;
  int nv;
  double horizon;
  (void)kw;
  if (self->qadr) {
    PyErr_SetString(PyExc_RuntimeError, "Kernel: already initialised");
    return -1;
  }
  if (!PyArg_ParseTuple(args, "OKiOOOOdOOdddd", &data, &daddr, &nv, &qadr, &dadr, &mid, &half, &horizon, &lo, &hi,
                        &self->kse, &self->kse2, &self->kde, &self->clip))
    return -1;
  Py_ssize_t n = PySequence_Size(qadr);
  if (n < 0) return -1;
  self->n = (int)n;
  self->nv = nv;
  self->d = (mjData*)(uintptr_t)daddr;
  Py_XINCREF(data);
  Py_XSETREF(self->data_obj, data);
  size_t k = (size_t)(n ? n : 1);
  self->qadr = calloc(k, sizeof(int));
  self->dadr = calloc(k, sizeof(int));
  self->mid = calloc(k, sizeof(double));
  self->half = calloc(k, sizeof(double));
  self->mask = calloc(k, 1);
  self->prev = calloc(k, 1);
  self->lo = calloc(k, sizeof(double));
  self->hi = calloc(k, sizeof(double));
  self->tau = calloc(k, sizeof(double));
  self->armed = calloc(k, sizeof(int));
  if (!self->qadr || !self->dadr || !self->mid || !self->half || !self->mask || !self->prev || !self->lo ||
      !self->hi || !self->tau || !self->armed) {
    PyErr_NoMemory();
    return -1;
  }
  if (fetch_ints(qadr, self->n, self->qadr, "qadr") < 0 || fetch_ints(dadr, self->n, self->dadr, "dadr") < 0 ||
      fetch_doubles(mid, self->n, self->mid, "mid") < 0 || fetch_doubles(half, self->n, self->half, "half") < 0 ||
      fetch_doubles(lo, self->n, self->lo, "lo") < 0 || fetch_doubles(hi, self->n, self->hi, "hi") < 0)
    return -1;
  self->horizon = horizon;
  return 0;
}

/* arm(armed) -> None (no change) or bytes, the new mask (1: the joint could pass a limit within the horizon).
   World._arm_limit_springs_py's arithmetic: pad = |dq| * horizon + 0.02; dist = |q - mid| + pad; dist > half.
   None when nothing is armed and nothing needs to be, or when the mask is the one last returned. A new mask
   also re-arms the springs() set: a joint leaving it has its spring torque taken back out of qfrc_applied
   (World._rearm's qfrc write; the Python list of armed joints is then bookkeeping only). */
static PyObject* Kernel_arm(Kernel* self, PyObject* armed) {
  const mjData* d = self->d;
  const int n = self->n;
  int any = 0, same = 1;
  for (int i = 0; i < n; i++) {
    double pad = fabs(d->qvel[self->dadr[i]]);
    pad *= self->horizon;
    pad += 0.02;
    double dist = fabs(d->qpos[self->qadr[i]] - self->mid[i]);
    dist += pad;
    unsigned char m = dist > self->half[i];
    self->mask[i] = m;
    any |= m;
    same &= (m == self->prev[i]);
  }
  int is_armed = PyObject_IsTrue(armed);
  if (is_armed < 0) return NULL;
  if ((!is_armed && !any) || same) Py_RETURN_NONE;
  double* qfrc = self->d->qfrc_applied;
  self->n_armed = 0;
  for (int i = 0; i < n; i++) {
    if (self->prev[i] && !self->mask[i]) {
      qfrc[self->dadr[i]] -= self->tau[i];
      self->tau[i] = 0.0;
    }
    if (self->mask[i]) self->armed[self->n_armed++] = i;
  }
  memcpy(self->prev, self->mask, (size_t)n);
  return PyBytes_FromStringAndSize((const char*)self->mask, n);
}

/* clear(): no joint armed, no spring torque (World.reset, which zeroes qfrc_applied itself) */
static PyObject* Kernel_clear(Kernel* self, PyObject* unused) {
  (void)unused;
  memset(self->prev, 0, (size_t)self->n);
  for (int i = 0; i < self->n; i++) self->tau[i] = 0.0;
  self->n_armed = 0;
  Py_RETURN_NONE;
}

/* springs() -> float: paper eq. 4 for the armed joints, once per substep, into qfrc_applied; returns the
   largest excess past a limit seen so far. World._limit_springs_py's arithmetic in its order:
   past hi: tau = -kse * (exp(min(kse2 * dist, clip)) - 1) - kde * dq; past lo: the same with +kse; else 0;
   qfrc += tau - previous tau only when tau changed. (min(a, b) as Python's: b when b < a, else a.) */
static PyObject* Kernel_springs(Kernel* self, PyObject* unused) {
  (void)unused;
  const mjData* d = self->d;
  double* qfrc = d->qfrc_applied;
  const double kse = self->kse, kse2 = self->kse2, kde = self->kde, clip = self->clip;
  for (int k = 0; k < self->n_armed; k++) {
    const int i = self->armed[k], dv = self->dadr[i];
    const double q = d->qpos[self->qadr[i]];
    double dist, tau, x;
    if (q > self->hi[i]) {
      dist = q - self->hi[i];
      x = kse2 * dist;
      tau = -kse * (exp(clip < x ? clip : x) - 1.0) - kde * d->qvel[dv];
    } else if (q < self->lo[i]) {
      dist = self->lo[i] - q;
      x = kse2 * dist;
      tau = kse * (exp(clip < x ? clip : x) - 1.0) - kde * d->qvel[dv];
    } else {
      dist = 0.0;
      tau = 0.0;
    }
    if (tau != self->tau[i]) {
      qfrc[dv] += tau - self->tau[i];
      self->tau[i] = tau;
    }
    if (dist > self->max_excess) self->max_excess = dist;
  }
  return PyFloat_FromDouble(self->max_excess);
}

/* stable(bad_count, max_speed2) -> int: the count of MuJoCo's bad-state warnings when it is not bad_count;
   else -2 when qvel.qvel is not finite, -3 when it exceeds max_speed2, -1 when all is well. (qvel.qvel is only
   compared, never stored: numpy's dot may sum in another order, which moves it by an ulp, not across 1e6.) */
static PyObject* Kernel_stable(Kernel* self, PyObject* const* args, Py_ssize_t nargs) {
  if (nargs != 2) {
    PyErr_SetString(PyExc_TypeError, "stable(bad_count, max_speed2)");
    return NULL;
  }
  long long bad = PyLong_AsLongLong(args[0]);
  if (bad == -1 && PyErr_Occurred()) return NULL;
  double max2 = PyFloat_AsDouble(args[1]);
  if (max2 == -1.0 && PyErr_Occurred()) return NULL;
  const mjData* d = self->d;
  long long now = (long long)d->warning[mjWARN_BADQACC].number + d->warning[mjWARN_BADQPOS].number +
                  d->warning[mjWARN_BADQVEL].number;
  if (now != bad) return PyLong_FromLongLong(now);
  double v2 = 0.0;
  for (int i = 0; i < self->nv; i++) v2 += d->qvel[i] * d->qvel[i];
  if (!isfinite(v2)) return PyLong_FromLong(-2);
  if (v2 > max2) return PyLong_FromLong(-3);
  return PyLong_FromLong(-1);
}

/* qpos(i) -> float: one qpos entry (the root height) without building a numpy view of qpos */
static PyObject* Kernel_qpos(Kernel* self, PyObject* i) {
  long k = PyLong_AsLong(i);
  if (k == -1 && PyErr_Occurred()) return NULL;
  return PyFloat_FromDouble(self->d->qpos[k]);
}

static PyMethodDef Kernel_methods[] = {
    {"arm", (PyCFunction)Kernel_arm, METH_O, "arm(armed) -> None or bytes: the limit-spring arming mask"},
    {"clear", (PyCFunction)Kernel_clear, METH_NOARGS, "clear(): forget the last mask (nothing armed)"},
    {"springs", (PyCFunction)Kernel_springs, METH_NOARGS, "springs() -> float: the limit springs of a substep"},
    {"stable", (PyCFunction)(void (*)(void))Kernel_stable, METH_FASTCALL,
     "stable(bad_count, max_speed2) -> int (see _simtick.c)"},
    {"qpos", (PyCFunction)Kernel_qpos, METH_O, "qpos(i) -> float"},
    {NULL, NULL, 0, NULL}};

static PyTypeObject KernelType = {
    PyVarObject_HEAD_INIT(NULL, 0).tp_name = "gambol.sim._simtick.Kernel",
    .tp_basicsize = sizeof(Kernel),
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)Kernel_init,
    .tp_dealloc = (destructor)Kernel_dealloc,
    .tp_methods = Kernel_methods,
    .tp_doc = "One World's per-tick bookkeeping in C (see gambol/sim/_simtick.c).",
};

/* ---------------------------------------------------------------------------------------------------------
   Rows: the streaming fast path of LayerStack (layers.py). A layer that already owns every joint and streams a
   full row of new angles with unchanged gains costs, in Python, a fingerprint of its bytes, two row writes, the
   applied row and ctrl (a dozen ~0.3 us numpy calls); here it is one memcmp and three copies. The arrays are
   the LayerStack's own (q rows, expiry rows, applied q) and the World's ctrl of its actuators, bound once
   (their buffers held, so numpy cannot reallocate them); the Python path in layers.py stays the reference. */
typedef struct {
  PyObject_HEAD
  Py_buffer q, expire, applied, ctrl;
  int have_q, have_expire, have_applied, have_ctrl;
  Py_ssize_t rows, n;
} Rows;

static void Rows_dealloc(Rows* self) {
  if (self->have_q) PyBuffer_Release(&self->q);
  if (self->have_expire) PyBuffer_Release(&self->expire);
  if (self->have_applied) PyBuffer_Release(&self->applied);
  if (self->have_ctrl) PyBuffer_Release(&self->ctrl);
  Py_TYPE(self)->tp_free((PyObject*)self);
}

/* a writable C-contiguous float64 buffer of exactly `count` doubles */
static int get_doubles(PyObject* o, Py_buffer* v, Py_ssize_t count, const char* what) {
  if (PyObject_GetBuffer(o, v, PyBUF_C_CONTIGUOUS | PyBUF_WRITABLE | PyBUF_FORMAT) < 0) return -1;
  if (v->itemsize != (Py_ssize_t)sizeof(double) || !v->format || strcmp(v->format, "d") != 0 ||
      v->len != count * (Py_ssize_t)sizeof(double)) {
    PyBuffer_Release(v);
    PyErr_Format(PyExc_ValueError, "%s: %zd contiguous float64 values needed", what, count);
    return -1;
  }
  return 0;
}

/* Rows(q, expire, applied_q): q and expire (rows, n) float64, applied_q (n,) float64 */
static int Rows_init(Rows* self, PyObject* args, PyObject* kw) {
  PyObject *q, *expire, *applied;
  Py_ssize_t rows, n;
  (void)kw;
  if (!PyArg_ParseTuple(args, "OOOnn", &q, &expire, &applied, &rows, &n)) return -1;
  if (self->have_q) {
    PyErr_SetString(PyExc_RuntimeError, "Rows: already initialised");
    return -1;
  }
  if (rows < 1 || n < 1) {
    PyErr_SetString(PyExc_ValueError, "Rows: rows and n must be >= 1");
    return -1;
  }
  self->rows = rows;
  self->n = n;
  if (get_doubles(q, &self->q, rows * n, "q") < 0) return -1;
  self->have_q = 1;
  if (get_doubles(expire, &self->expire, rows * n, "expire") < 0) return -1;
  self->have_expire = 1;
  if (get_doubles(applied, &self->applied, n, "applied_q") < 0) return -1;
  self->have_applied = 1;
  return 0;
}

/* bind_ctrl(ctrl): where apply() also copies the applied row (the World's ctrl of its actuators, n values) */
static PyObject* Rows_bind_ctrl(Rows* self, PyObject* ctrl) {
  if (self->have_ctrl) {
    PyBuffer_Release(&self->ctrl);
    self->have_ctrl = 0;
  }
  if (get_doubles(ctrl, &self->ctrl, self->n, "ctrl") < 0) return NULL;
  self->have_ctrl = 1;
  Py_RETURN_NONE;
}

static int row_arg(Rows* self, PyObject* o, Py_ssize_t* row) {
  *row = PyLong_AsSsize_t(o);
  if (*row == -1 && PyErr_Occurred()) return -1;
  if (*row < 0 || *row >= self->rows) {
    PyErr_Format(PyExc_IndexError, "row %zd of %zd", *row, self->rows);
    return -1;
  }
  return 0;
}

/* set(row, q, expire_at) -> bool: LayerStack.set of a full row whose gains are unchanged. Every expiry of the
   row becomes expire_at; q is copied into the row when its bytes differ from the row's (True: new values, an
   update is pending) and left alone when they are the same (False: a renewal). The row's bytes are the last
   values the layer sent (layers.py keeps that so), hence the same answer as the Python fingerprint's. */
static PyObject* Rows_set(Rows* self, PyObject* const* args, Py_ssize_t nargs) {
  if (nargs != 3) {
    PyErr_SetString(PyExc_TypeError, "set(row, q, expire_at)");
    return NULL;
  }
  Py_ssize_t row;
  if (row_arg(self, args[0], &row) < 0) return NULL;
  double expire_at = PyFloat_AsDouble(args[2]);
  if (expire_at == -1.0 && PyErr_Occurred()) return NULL;
  Py_buffer v;
  if (PyObject_GetBuffer(args[1], &v, PyBUF_C_CONTIGUOUS) < 0) return NULL;
  const Py_ssize_t n = self->n, bytes = n * (Py_ssize_t)sizeof(double);
  if (v.len != bytes) {
    PyBuffer_Release(&v);
    PyErr_Format(PyExc_ValueError, "q: %zd values needed", n);
    return NULL;
  }
  double* qrow = (double*)self->q.buf + row * n;
  double* erow = (double*)self->expire.buf + row * n;
  int changed = memcmp(qrow, v.buf, (size_t)bytes) != 0;
  if (changed) memcpy(qrow, v.buf, (size_t)bytes);
  PyBuffer_Release(&v);
  for (Py_ssize_t i = 0; i < n; i++) erow[i] = expire_at;
  return PyBool_FromLong(changed);
}

/* apply(row) -> bool: the applied angles become the row's (LayerStack.update of a row owning every joint, no
   blend, gains unchanged), and ctrl when bound (World._write_actuators' ctrl write). True when ctrl was written. */
static PyObject* Rows_apply(Rows* self, PyObject* o) {
  Py_ssize_t row;
  if (row_arg(self, o, &row) < 0) return NULL;
  const size_t bytes = (size_t)self->n * sizeof(double);
  const double* qrow = (const double*)self->q.buf + row * self->n;
  memcpy(self->applied.buf, qrow, bytes);
  if (!self->have_ctrl) Py_RETURN_FALSE;
  memcpy(self->ctrl.buf, qrow, bytes);
  Py_RETURN_TRUE;
}

static PyMethodDef Rows_methods[] = {
    {"set", (PyCFunction)(void (*)(void))Rows_set, METH_FASTCALL, "set(row, q, expire_at) -> bool (see _simtick.c)"},
    {"apply", (PyCFunction)Rows_apply, METH_O, "apply(row) -> bool: applied q (and ctrl) from the row"},
    {"bind_ctrl", (PyCFunction)Rows_bind_ctrl, METH_O, "bind_ctrl(ctrl): apply() writes there too"},
    {NULL, NULL, 0, NULL}};

static PyTypeObject RowsType = {
    PyVarObject_HEAD_INIT(NULL, 0).tp_name = "gambol.sim._simtick.Rows",
    .tp_basicsize = sizeof(Rows),
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)Rows_init,
    .tp_dealloc = (destructor)Rows_dealloc,
    .tp_methods = Rows_methods,
    .tp_doc = "A LayerStack's streaming fast path in C (see gambol/sim/_simtick.c).",
};

/* ---------------------------------------------------------------------------------------------------------
   module functions on numpy arrays (the buffer protocol: C-contiguous float64 / bool) */
static int get_buf(PyObject* o, Py_buffer* v) { return PyObject_GetBuffer(o, v, PyBUF_SIMPLE); }

/* within(arr, lo, hi) -> bool: every entry of a C-contiguous float64 array in [lo, hi] (NaN is not). False
   sends the caller to its slow path, commands.check_array, which names the entry (or finds none). */
static PyObject* within(PyObject* mod, PyObject* const* args, Py_ssize_t nargs) {
  (void)mod;
  if (nargs != 3) {
    PyErr_SetString(PyExc_TypeError, "within(arr, lo, hi)");
    return NULL;
  }
  double lo = PyFloat_AsDouble(args[1]), hi = PyFloat_AsDouble(args[2]);
  if (PyErr_Occurred()) return NULL;
  Py_buffer v;
  if (get_buf(args[0], &v) < 0) { /* not one contiguous block (a strided view): the caller's numpy path */
    PyErr_Clear();
    Py_RETURN_FALSE;
  }
  const double* a = (const double*)v.buf;
  Py_ssize_t n = v.len / (Py_ssize_t)sizeof(double);
  int ok = 1;
  for (Py_ssize_t i = 0; i < n; i++) {
    if (!(a[i] >= lo && a[i] <= hi)) {
      ok = 0;
      break;
    }
  }
  PyBuffer_Release(&v);
  return PyBool_FromLong(ok);
}

static PyMethodDef module_methods[] = {
    {"within", (PyCFunction)(void (*)(void))within, METH_FASTCALL, "within(arr, lo, hi) -> bool"},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef moduledef = {PyModuleDef_HEAD_INIT, "_simtick",
                                       "World.tick's per-tick bookkeeping in C (see gambol/sim/_simtick.c).", -1,
                                       module_methods};

PyMODINIT_FUNC PyInit__simtick(void) {
  if (PyType_Ready(&KernelType) < 0) return NULL;
  if (PyType_Ready(&RowsType) < 0) return NULL;
  PyObject* mod = PyModule_Create(&moduledef);
  if (!mod) return NULL;
  Py_INCREF(&KernelType);
  if (PyModule_AddObject(mod, "Kernel", (PyObject*)&KernelType) < 0) {
    Py_DECREF(&KernelType);
    Py_DECREF(mod);
    return NULL;
  }
  Py_INCREF(&RowsType);
  if (PyModule_AddObject(mod, "Rows", (PyObject*)&RowsType) < 0) {
    Py_DECREF(&RowsType);
    Py_DECREF(mod);
    return NULL;
  }
  if (PyModule_AddIntConstant(mod, "MJ_VERSION_HEADER", (long)mjVERSION_HEADER) < 0) {
    Py_DECREF(mod);
    return NULL;
  }
  return mod;
}
