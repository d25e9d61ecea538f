/* The State message of one control tick, read straight from MuJoCo's mjData and packed as msgpack.

   Why C: in a lockstep graph the sim's Python state() + encode was the largest single stage of a tick
   (docs/performance.md). This builds the same bytes as World.state() + codec.encode(): every field, in the
   schema's order, with msgpack-python's choice of formats (smallest int, float64, bin for f64s). The Python
   path stays the reference; tests/test_statepack.py compares the two byte for byte over standing, walking,
   falling and props.

   Where the Python reference does something this file does not copy exactly (numpy's pairwise sums for a
   body pair with 8 or more contact rows, flex contacts, non-finite contact points), pack() returns None and
   the caller takes the Python path for that tick.

   Needs only MuJoCo's headers (struct layouts); it calls no MuJoCo function, so it links to nothing. */

#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <mujoco/mujoco.h>

/* ---------------------------------------------------------------------------------------------------------
   a growable byte buffer with msgpack writers (the formats msgpack-python's Packer picks) */
typedef struct {
  char* p;
  size_t n, cap;
  int oom;
} Buf;

static void buf_need(Buf* b, size_t more) {
  if (b->n + more <= b->cap) return;
  size_t cap = b->cap ? b->cap : 4096;
  while (cap < b->n + more) cap *= 2;
  char* p = (char*)realloc(b->p, cap);
  if (!p) {
    b->oom = 1;
    return;
  }
  b->p = p;
  b->cap = cap;
}

static void put(Buf* b, const void* src, size_t len) {
  buf_need(b, len);
  if (b->oom) return;
  memcpy(b->p + b->n, src, len);
  b->n += len;
}

static void put_u8(Buf* b, uint8_t v) { put(b, &v, 1); }

static void put_be(Buf* b, uint64_t v, int bytes) {
  uint8_t out[8];
  for (int i = 0; i < bytes; i++) out[i] = (uint8_t)(v >> (8 * (bytes - 1 - i)));
  put(b, out, (size_t)bytes);
}

static void pack_int(Buf* b, long long v) {
  if (v >= 0) {
    if (v < 128) put_u8(b, (uint8_t)v);
    else if (v < 256) { put_u8(b, 0xcc); put_be(b, (uint64_t)v, 1); }
    else if (v < 65536) { put_u8(b, 0xcd); put_be(b, (uint64_t)v, 2); }
    else if (v < 4294967296LL) { put_u8(b, 0xce); put_be(b, (uint64_t)v, 4); }
    else { put_u8(b, 0xcf); put_be(b, (uint64_t)v, 8); }
  } else {
    if (v >= -32) put_u8(b, (uint8_t)(0xe0 | (v + 32)));
    else if (v >= -128) { put_u8(b, 0xd0); put_be(b, (uint64_t)(uint8_t)(int8_t)v, 1); }
    else if (v >= -32768) { put_u8(b, 0xd1); put_be(b, (uint64_t)(uint16_t)(int16_t)v, 2); }
    else if (v >= -2147483648LL) { put_u8(b, 0xd2); put_be(b, (uint64_t)(uint32_t)(int32_t)v, 4); }
    else { put_u8(b, 0xd3); put_be(b, (uint64_t)v, 8); }
  }
}

static void pack_double(Buf* b, double v) {
  uint64_t bits;
  memcpy(&bits, &v, 8);
  put_u8(b, 0xcb);
  put_be(b, bits, 8);
}

static void pack_str(Buf* b, const char* s, size_t len) {
  if (len < 32) put_u8(b, (uint8_t)(0xa0 | len));
  else if (len < 256) { put_u8(b, 0xd9); put_be(b, len, 1); }
  else if (len < 65536) { put_u8(b, 0xda); put_be(b, len, 2); }
  else { put_u8(b, 0xdb); put_be(b, len, 4); }
  put(b, s, len);
}

static void pack_key(Buf* b, const char* s) { pack_str(b, s, strlen(s)); }

static void pack_array_header(Buf* b, size_t n) {
  if (n < 16) put_u8(b, (uint8_t)(0x90 | n));
  else if (n < 65536) { put_u8(b, 0xdc); put_be(b, n, 2); }
  else { put_u8(b, 0xdd); put_be(b, n, 4); }
}

static void pack_map_header(Buf* b, size_t n) {
  if (n < 16) put_u8(b, (uint8_t)(0x80 | n));
  else if (n < 65536) { put_u8(b, 0xde); put_be(b, n, 2); }
  else { put_u8(b, 0xdf); put_be(b, n, 4); }
}

/* f64s: msgpack bin of little-endian float64 (x86 and ARM are little-endian; checked at import) */
static void pack_bin_header(Buf* b, size_t len) {
  if (len < 256) { put_u8(b, 0xc4); put_be(b, len, 1); }
  else if (len < 65536) { put_u8(b, 0xc5); put_be(b, len, 2); }
  else { put_u8(b, 0xc6); put_be(b, len, 4); }
}

static void pack_f64s(Buf* b, const double* v, size_t n) {
  pack_bin_header(b, n * 8);
  put(b, v, n * 8);
}

/* ---------------------------------------------------------------------------------------------------------
   the packer: what is fixed once the World is compiled */
typedef struct {
  PyObject_HEAD
  int nq_sel, nbody_sel, nbody;
  int* qadr;      /* joint qpos addresses */
  int* dadr;      /* joint dof addresses */
  int* body_ids;  /* bodies reported, in State order */
  int root, root_free_dadr;  /* -1: the root has no free joint */
  unsigned char* char_mask;  /* per body id: 1 = part of the character */
  PyObject* body_name_packed;  /* tuple of bytes: msgpack str of every body's name, by id */
  Buf buf;
  /* scratch, sized at the first tick that needs it */
  double* forces;
  int* pair_of_row;
  int* pair_rows;
  double* pts;
  int scratch_cap;
  Py_ssize_t fallbacks;
} Packer;

static int ints_from_seq(PyObject* seq, int** out, int* n) {
  PyObject* fast = PySequence_Fast(seq, "expected a sequence of ints");
  if (!fast) return -1;
  Py_ssize_t len = PySequence_Fast_GET_SIZE(fast);
  int* v = (int*)malloc(sizeof(int) * (size_t)(len ? len : 1));
  if (!v) { Py_DECREF(fast); PyErr_NoMemory(); return -1; }
  for (Py_ssize_t i = 0; i < len; i++) {
    long x = PyLong_AsLong(PySequence_Fast_GET_ITEM(fast, i));
    if (x == -1 && PyErr_Occurred()) { free(v); Py_DECREF(fast); return -1; }
    v[i] = (int)x;
  }
  Py_DECREF(fast);
  *out = v;
  *n = (int)len;
  return 0;
}

static void Packer_dealloc(Packer* self) {
  free(self->qadr);
  free(self->dadr);
  free(self->body_ids);
  free(self->char_mask);
  free(self->buf.p);
  free(self->forces);
  free(self->pair_of_row);
  free(self->pair_rows);
  free(self->pts);
  Py_XDECREF(self->body_name_packed);
  Py_TYPE(self)->tp_free((PyObject*)self);
}

/* StatePacker(qadr, dadr, body_ids, root, root_free_dadr, char_mask, body_name_packed) */
static int Packer_init(Packer* self, PyObject* args, PyObject* kw) {
  PyObject *qadr, *dadr, *bids, *mask, *names;
  int root, free_dadr, nd, nmask;
  if (!PyArg_ParseTuple(args, "OOOiiOO!", &qadr, &dadr, &bids, &root, &free_dadr, &mask, &PyTuple_Type, &names))
    return -1;
  if (ints_from_seq(qadr, &self->qadr, &self->nq_sel) < 0) return -1;
  if (ints_from_seq(dadr, &self->dadr, &nd) < 0) return -1;
  if (nd != self->nq_sel) { PyErr_SetString(PyExc_ValueError, "qadr and dadr differ in length"); return -1; }
  if (ints_from_seq(bids, &self->body_ids, &self->nbody_sel) < 0) return -1;
  int* m = NULL;
  if (ints_from_seq(mask, &m, &nmask) < 0) return -1;
  self->char_mask = (unsigned char*)malloc((size_t)(nmask ? nmask : 1));
  if (!self->char_mask) { free(m); PyErr_NoMemory(); return -1; }
  for (int i = 0; i < nmask; i++) self->char_mask[i] = m[i] ? 1 : 0;
  free(m);
  self->nbody = nmask;
  if (PyTuple_GET_SIZE(names) != nmask) {
    PyErr_SetString(PyExc_ValueError, "body_name_packed needs one entry per body id");
    return -1;
  }
  for (Py_ssize_t i = 0; i < PyTuple_GET_SIZE(names); i++) {
    if (!PyBytes_Check(PyTuple_GET_ITEM(names, i))) {
      PyErr_SetString(PyExc_TypeError, "body_name_packed entries must be bytes");
      return -1;
    }
  }
  Py_INCREF(names);
  self->body_name_packed = names;
  self->root = root;
  self->root_free_dadr = free_dadr;
  return 0;
}

static int ensure_scratch(Packer* self, int ncon) {
  if (ncon <= self->scratch_cap) return 0;
  int cap = ncon < 64 ? 64 : ncon * 2;
  free(self->forces); free(self->pair_of_row); free(self->pair_rows); free(self->pts);
  self->forces = (double*)malloc(sizeof(double) * (size_t)cap);
  self->pair_of_row = (int*)malloc(sizeof(int) * (size_t)cap);
  self->pair_rows = (int*)malloc(sizeof(int) * (size_t)cap);
  self->pts = (double*)malloc(sizeof(double) * 3 * (size_t)cap);
  if (!self->forces || !self->pair_of_row || !self->pair_rows || !self->pts) {
    self->scratch_cap = 0;
    return -1;
  }
  self->scratch_cap = cap;
  return 0;
}

/* normal force of every contact, as gambol.sim.contacts._normal_forces computes it (same order of adds) */
static int normal_forces(const mjModel* m, const mjData* d, double* out) {
  int n = d->ncon;
  const mjtNum* f = d->efc_force;
  if (m->opt.cone == mjCONE_PYRAMIDAL) {
    /* Python: csum = accumulate(efc_force, initial=0.0); f = csum[a + span] - csum[a] */
    int nefc = d->nefc;
    double* csum = (double*)malloc(sizeof(double) * (size_t)(nefc + 1));
    if (!csum) return -1;
    csum[0] = 0.0;
    for (int i = 0; i < nefc; i++) csum[i + 1] = csum[i] + f[i];
    for (int i = 0; i < n; i++) {
      int a = d->contact[i].efc_address;
      int dim = d->contact[i].dim;
      if (a < 0) { out[i] = 0.0; continue; }
      int span = dim > 1 ? 2 * (dim - 1) : 1;
      if (a + span > nefc) { free(csum); return 1; }
      double v = csum[a + span] - csum[a];
      out[i] = (v < 0.0) ? 0.0 : v;
    }
    free(csum);
  } else {
    for (int i = 0; i < n; i++) {
      int a = d->contact[i].efc_address;
      double v = a >= 0 ? f[a] : 0.0;
      out[i] = (v < 0.0) ? 0.0 : v;
    }
  }
  return 0;
}

/* Python's round(x, 9), bit for bit: the integer k nearest to x * 1e9 (ties to even), then k / 1e9, which IEEE
   division rounds to the double nearest k * 10^-9, as CPython's strtod of the rounded digits does. The
   product x * 1e9 is off by at most half an ulp, so k is certain unless the product lies within a few ulps
   of a half: then (rare) the digits come from printf, which rounds the exact binary value as CPython does. */
static double round9(double x) {
  double p = x * 1e9;
  double ap = fabs(p);
  if (isfinite(p) && ap < 4503599627370496.0) { /* 2^52: whole numbers still have room for a half */
    double fl = floor(p);
    double f = p - fl;                            /* exact for |p| < 2^52 */
    double ulp = nextafter(ap, INFINITY) - ap;
    if (fabs(f - 0.5) > 4 * ulp) {
      double k = f > 0.5 ? fl + 1.0 : fl;
      return k == 0.0 ? copysign(0.0, x) : k / 1e9;
    }
  }
  char buf[512];
  snprintf(buf, sizeof buf, "%.9f", x);
  return strtod(buf, NULL);
}

/* points as (x, y, index of the contact): ties in x and y go to the earlier contact, the one Python's set keeps */
static int cmp_pt(const void* pa, const void* pb) {
  const double* a = (const double*)pa;
  const double* b = (const double*)pb;
  for (int k = 0; k < 3; k++) {
    if (a[k] < b[k]) return -1;
    if (a[k] > b[k]) return 1;
  }
  return 0;
}

/* one half of Andrew's monotone chain over pts[0..n) (stride 2) walked forward or backward; returns its length */
static int half_chain(const double* pts, int n, int backward, double* chain) {
  int len = 0;
  for (int k = 0; k < n; k++) {
    const double* p = pts + 2 * (backward ? n - 1 - k : k);
    while (len >= 2) {
      double ox = chain[2 * (len - 2)], oy = chain[2 * (len - 2) + 1];
      double ax = chain[2 * (len - 1)], ay = chain[2 * (len - 1) + 1];
      if ((ax - ox) * (p[1] - oy) - (ay - oy) * (p[0] - ox) > 0) break;
      len--;
    }
    chain[2 * len] = p[0];
    chain[2 * len + 1] = p[1];
    len++;
  }
  return len;
}

/* support polygon (gambol.sim.contacts.support_points + convex_hull) into b as f64s; 1 = not handled here */
static int pack_support(Packer* self, const mjModel* m, const mjData* d, Buf* b) {
  int n = d->ncon, np_ = 0;
  double* pts = self->pts;
  for (int i = 0; i < n; i++) {
    const mjContact* c = d->contact + i;
    int b1 = m->geom_bodyid[c->geom[0]], b2 = m->geom_bodyid[c->geom[1]];
    if (self->char_mask[b1] != self->char_mask[b2] && fabs(c->frame[2]) > 0.5) {
      if (!isfinite(c->pos[0]) || !isfinite(c->pos[1])) return 1;
      pts[3 * np_] = round9(c->pos[0]);
      pts[3 * np_ + 1] = round9(c->pos[1]);
      pts[3 * np_ + 2] = (double)i;
      np_++;
    }
  }
  qsort(pts, (size_t)np_, 3 * sizeof(double), cmp_pt);
  /* exact duplicates out (0.0 == -0.0 as in Python): the first contact's copy stays, as in Python's set() */
  int u = 0;
  for (int i = 0; i < np_; i++) {
    if (u > 0 && pts[2 * (u - 1)] == pts[3 * i] && pts[2 * (u - 1) + 1] == pts[3 * i + 1]) continue;
    pts[2 * u] = pts[3 * i];  /* compacts to (x, y) pairs in place: 2u <= 3i */
    pts[2 * u + 1] = pts[3 * i + 1];
    u++;
  }
  if (u <= 2) {
    pack_f64s(b, pts, (size_t)(2 * u));
    return 0;
  }
  double* chain = (double*)malloc(sizeof(double) * 4 * (size_t)(u + 1));
  if (!chain) return -1;
  int lo = half_chain(pts, u, 0, chain);
  int hi = half_chain(pts, u, 1, chain + 2 * (u + 1));
  /* lower[:-1] + upper[:-1] */
  size_t total = (size_t)(lo - 1 + hi - 1);
  pack_bin_header(b, total * 16);
  put(b, chain, (size_t)(lo - 1) * 16);
  put(b, chain + 2 * (u + 1), (size_t)(hi - 1) * 16);
  free(chain);
  return 0;
}

/* contacts by body pair, as gambol.sim.contacts.body_pair_contacts; 1 = not handled here */
static int pack_contacts(Packer* self, const mjModel* m, const mjData* d, Buf* b) {
  int n = d->ncon;
  double* forces = self->forces;
  int rc = normal_forces(m, d, forces);
  if (rc) return rc;
  /* pairs in order of their first row; pair_of_row[i] = pair index; rows listed per pair in row order */
  int npairs = 0;
  int* key_a = (int*)malloc(sizeof(int) * 2 * (size_t)(n ? n : 1));
  if (!key_a) return -1;
  int* key_b = key_a + n;
  for (int i = 0; i < n; i++) {
    int b1 = m->geom_bodyid[d->contact[i].geom[0]], b2 = m->geom_bodyid[d->contact[i].geom[1]];
    int ka = b1 < b2 ? b1 : b2, kb = b1 < b2 ? b2 : b1;
    int p = 0;
    while (p < npairs && !(key_a[p] == ka && key_b[p] == kb)) p++;
    if (p == npairs) { key_a[p] = ka; key_b[p] = kb; npairs++; }
    self->pair_of_row[i] = p;
  }
  /* numpy sums 8 or more values pairwise: leave such a pair to the Python path */
  for (int p = 0; p < npairs; p++) {
    int count = 0;
    for (int i = 0; i < n; i++) count += self->pair_of_row[i] == p;
    if (count >= 8) { free(key_a); return 1; }
  }
  pack_array_header(b, (size_t)npairs);
  for (int p = 0; p < npairs; p++) {
    int rows = 0;
    for (int i = 0; i < n; i++)
      if (self->pair_of_row[i] == p) self->pair_rows[rows++] = i;
    /* force: plain sum in row order; position: force-weighted mean (weights floored at 1e-9) */
    double fsum = forces[self->pair_rows[0]];
    double w0 = forces[self->pair_rows[0]] > 1e-9 ? forces[self->pair_rows[0]] : 1e-9;
    double wsum = w0;
    const mjtNum* p0 = d->contact[self->pair_rows[0]].pos;
    double x = p0[0] * w0, y = p0[1] * w0, z = p0[2] * w0;
    for (int r = 1; r < rows; r++) {
      int i = self->pair_rows[r];
      double f = forces[i];
      double w = f > 1e-9 ? f : 1e-9;
      fsum += f;
      wsum += w;
      const mjtNum* pr = d->contact[i].pos;
      x += pr[0] * w;
      y += pr[1] * w;
      z += pr[2] * w;
    }
    pack_map_header(b, 4);
    pack_key(b, "a");
    PyObject* na = PyTuple_GET_ITEM(self->body_name_packed, key_a[p]);
    put(b, PyBytes_AS_STRING(na), (size_t)PyBytes_GET_SIZE(na));
    pack_key(b, "b");
    PyObject* nb = PyTuple_GET_ITEM(self->body_name_packed, key_b[p]);
    put(b, PyBytes_AS_STRING(nb), (size_t)PyBytes_GET_SIZE(nb));
    pack_key(b, "force");
    pack_double(b, fsum);
    pack_key(b, "pos");
    pack_array_header(b, 3);
    pack_double(b, x / wsum);
    pack_double(b, y / wsum);
    pack_double(b, z / wsum);
  }
  free(key_a);
  return 0;
}

static int get_buffer(PyObject* o, Py_buffer* view, const char* what) {
  if (PyObject_GetBuffer(o, view, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0) return -1;
  (void)what;
  return 0;
}

/* pack(model_address, data_address, seq, stamp, source, tick, time, joint_names, target, owner, layers,
        body_names, attachments, modifiers, standing_height, barrier) -> bytes, or None for the Python path.

   joint_names, layers, body_names, attachments, modifiers, barrier: already packed msgpack (bytes);
   source: the node id (str); target: float64 buffer (one per joint); owner: int64 buffer (one per joint). */
static PyObject* Packer_pack(Packer* self, PyObject* args) {
  unsigned long long maddr, daddr;
  long long seq, tick;
  double stamp, time, standing;
  PyObject *source, *target_o, *owner_o;
  Py_buffer jn, layers, bnames, att, mods, barrier;
  if (!PyArg_ParseTuple(args, "KKLdULdy*OOy*y*y*y*dy*", &maddr, &daddr, &seq, &stamp, &source, &tick, &time,
                        &jn, &target_o, &owner_o, &layers, &bnames, &att, &mods, &standing, &barrier))
    return NULL;
  PyObject* result = NULL;
  Py_buffer tgt = {0}, own = {0};
  int have_tgt = 0, have_own = 0;
  const mjModel* m = (const mjModel*)(uintptr_t)maddr;
  const mjData* d = (const mjData*)(uintptr_t)daddr;
  if (get_buffer(target_o, &tgt, "target") < 0) goto done;
  have_tgt = 1;
  if (get_buffer(owner_o, &own, "owner") < 0) goto done;
  have_own = 1;
  if (tgt.itemsize != 8 || (tgt.format && strcmp(tgt.format, "d") != 0) || tgt.len != 8 * self->nq_sel) {
    PyErr_SetString(PyExc_ValueError, "target must be float64, one per joint");
    goto done;
  }
  if (own.itemsize != 8 || (own.format && strcmp(own.format, "l") != 0 && strcmp(own.format, "q") != 0) ||
      own.len != 8 * self->nq_sel) {
    PyErr_SetString(PyExc_ValueError, "owner must be int64, one per joint");
    goto done;
  }
  if (m->nbody != self->nbody) {
    PyErr_SetString(PyExc_ValueError, "model has a different number of bodies than the packer was made for");
    goto done;
  }
  int n = d->ncon;
  for (int i = 0; i < n; i++) {  /* flex contacts (geom -1): the Python path */
    if (d->contact[i].geom[0] < 0 || d->contact[i].geom[1] < 0) {
      self->fallbacks++;
      result = Py_NewRef(Py_None);
      goto done;
    }
  }
  if (ensure_scratch(self, n) < 0) { PyErr_NoMemory(); goto done; }

  Buf* b = &self->buf;
  b->n = 0;
  b->oom = 0;
  pack_map_header(b, 24);
  pack_key(b, "kind"); pack_key(b, "State");
  pack_key(b, "seq"); pack_int(b, seq);
  pack_key(b, "stamp"); pack_double(b, stamp);
  Py_ssize_t slen;
  const char* s = PyUnicode_AsUTF8AndSize(source, &slen);
  if (!s) goto done;
  pack_key(b, "source"); pack_str(b, s, (size_t)slen);
  pack_key(b, "tick"); pack_int(b, tick);
  pack_key(b, "time"); pack_double(b, time);
  pack_key(b, "joint_names"); put(b, jn.buf, (size_t)jn.len);

  int nj = self->nq_sel;
  pack_key(b, "q");
  pack_bin_header(b, 8 * (size_t)nj);
  for (int j = 0; j < nj; j++) put(b, d->qpos + self->qadr[j], 8);
  pack_key(b, "dq");
  pack_bin_header(b, 8 * (size_t)nj);
  for (int j = 0; j < nj; j++) put(b, d->qvel + self->dadr[j], 8);
  pack_key(b, "target"); pack_f64s(b, (const double*)tgt.buf, (size_t)nj);
  pack_key(b, "owner");
  pack_array_header(b, (size_t)nj);
  for (int j = 0; j < nj; j++) pack_int(b, ((const int64_t*)own.buf)[j]);
  pack_key(b, "layers"); put(b, layers.buf, (size_t)layers.len);
  pack_key(b, "body_names"); put(b, bnames.buf, (size_t)bnames.len);

  int nb = self->nbody_sel;
  pack_key(b, "body_pos");
  pack_bin_header(b, 24 * (size_t)nb);
  for (int k = 0; k < nb; k++) put(b, d->xpos + 3 * self->body_ids[k], 24);
  pack_key(b, "body_quat");
  pack_bin_header(b, 32 * (size_t)nb);
  for (int k = 0; k < nb; k++) put(b, d->xquat + 4 * self->body_ids[k], 32);

  pack_key(b, "root_vel");
  pack_bin_header(b, 48);
  if (self->root_free_dadr >= 0) {
    /* linear: the free joint's (world frame); angular: the first half of cvel (world frame) */
    put(b, d->qvel + self->root_free_dadr, 24);
    put(b, d->cvel + 6 * self->root, 24);
  } else {
    static const double zeros[6] = {0, 0, 0, 0, 0, 0};
    put(b, zeros, 48);
  }
  pack_key(b, "com"); pack_f64s(b, d->subtree_com + 3 * self->root, 3);
  pack_key(b, "com_vel"); pack_f64s(b, d->subtree_linvel + 3 * self->root, 3);

  pack_key(b, "support");
  int rc = n ? pack_support(self, m, d, b) : (pack_f64s(b, NULL, 0), 0);
  if (rc < 0) { PyErr_NoMemory(); goto done; }
  if (rc == 0) {
    pack_key(b, "contacts");
    rc = n ? pack_contacts(self, m, d, b) : (pack_array_header(b, 0), 0);
    if (rc < 0) { PyErr_NoMemory(); goto done; }
  }
  if (rc > 0) {
    self->fallbacks++;
    result = Py_NewRef(Py_None);
    goto done;
  }
  pack_key(b, "attachments"); put(b, att.buf, (size_t)att.len);
  pack_key(b, "modifiers"); put(b, mods.buf, (size_t)mods.len);
  pack_key(b, "standing_height"); pack_double(b, standing);
  pack_key(b, "barrier"); put(b, barrier.buf, (size_t)barrier.len);
  if (b->oom) { PyErr_NoMemory(); goto done; }
  result = PyBytes_FromStringAndSize(b->p, (Py_ssize_t)b->n);

done:
  if (have_tgt) PyBuffer_Release(&tgt);
  if (have_own) PyBuffer_Release(&own);
  PyBuffer_Release(&jn);
  PyBuffer_Release(&layers);
  PyBuffer_Release(&bnames);
  PyBuffer_Release(&att);
  PyBuffer_Release(&mods);
  PyBuffer_Release(&barrier);
  return result;
}

static PyObject* Packer_fallbacks(Packer* self, void* closure) {
  (void)closure;
  return PyLong_FromSsize_t(self->fallbacks);
}

static PyObject* py_round9(PyObject* self, PyObject* arg) {
  (void)self;
  double x = PyFloat_AsDouble(arg);
  if (x == -1.0 && PyErr_Occurred()) return NULL;
  return PyFloat_FromDouble(round9(x));
}

static PyMethodDef module_methods[] = {
    {"round9", (PyCFunction)py_round9, METH_O, "round9(x): Python's round(x, 9) as the packer computes it (tests)"},
    {NULL, NULL, 0, NULL},
};

static PyMethodDef Packer_methods[] = {
    {"pack", (PyCFunction)Packer_pack, METH_VARARGS,
     "pack(model_address, data_address, seq, stamp, source, tick, time, joint_names, target, owner, layers, "
     "body_names, attachments, modifiers, standing_height, barrier) -> bytes | None"},
    {NULL, NULL, 0, NULL},
};

static PyGetSetDef Packer_getset[] = {
    {"fallbacks", (getter)Packer_fallbacks, NULL, "ticks left to the Python path", NULL},
    {NULL, NULL, NULL, NULL, NULL},
};

static PyTypeObject PackerType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "gambol.sim._statepack.StatePacker",
    .tp_basicsize = sizeof(Packer),
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "Packs the State message of a World straight from mjData (see gambol/sim/statepack.py).",
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)Packer_init,
    .tp_dealloc = (destructor)Packer_dealloc,
    .tp_methods = Packer_methods,
    .tp_getset = Packer_getset,
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_statepack", "The State message packed in C (gambol/sim/statepack.py).", -1,
    module_methods,
};

PyMODINIT_FUNC PyInit__statepack(void) {
  const uint16_t probe = 1;
  if (*(const uint8_t*)&probe != 1) {
    PyErr_SetString(PyExc_ImportError, "_statepack writes f64s as native bytes: needs a little-endian machine");
    return NULL;
  }
  if (PyType_Ready(&PackerType) < 0) return NULL;
  PyObject* mod = PyModule_Create(&module);
  if (!mod) return NULL;
  Py_INCREF(&PackerType);
  if (PyModule_AddObject(mod, "StatePacker", (PyObject*)&PackerType) < 0) {
    Py_DECREF(&PackerType);
    Py_DECREF(mod);
    return NULL;
  }
  PyModule_AddIntConstant(mod, "MJCONTACT_SIZE", (long)sizeof(mjContact));
  PyModule_AddIntConstant(mod, "MJ_VERSION_HEADER", (long)mjVERSION_HEADER);
  return mod;
}
