/* The radio decoder's passes in C (a bundle's map, a digest's entries): see swarm/protocol/wire.py,
 * whose Python checks these must agree with. Every function here only
 * accepts: on anything it does not accept it returns None, and the Python
 * path runs on the same input and raises the precise WireError. So a valid
 * payload decodes to the same values either way, and a bad one fails with
 * the same cause and detail. */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <stdint.h>
#include <string.h>

#define MAX_NAME 128 /* wire._str: a short string, 1..128 code points */

/* Whether o is a str the wire takes as a name. */
static int
is_name(PyObject *o)
{
    if (!PyUnicode_CheckExact(o))
        return 0;
    Py_ssize_t n = PyUnicode_GET_LENGTH(o);
    return n >= 1 && n <= MAX_NAME;
}

/* digest_columns(pairs, known) -> (origins, seqs, top) or None.
 *
 * pairs: the msgpack list [[origin, seq], ...] of a digest (not empty).
 * Accepted when every entry is a list of 2, its origin a name, its seq an
 * int (not a bool) in [-1, 2**63), the origins strictly increasing. Then
 * origins is a tuple of the strings, with each equal to known[i] replaced
 * by known[i] itself (known: a tuple of names, the origins met last), and
 * known itself when every one is: a receiver's digests usually name the
 * swarm's ids in order, and identical strings compare and hash at once;
 * seqs is the bytes of the seqs as native int64, top the highest of them
 * (a receiver checks it against the bundle's step). */
static PyObject *
digest_columns(PyObject *self, PyObject *args)
{
    PyObject *pairs, *known;
    if (!PyArg_ParseTuple(args, "O!O!", &PyList_Type, &pairs, &PyTuple_Type, &known))
        return NULL;
    Py_ssize_t n = PyList_GET_SIZE(pairs), nk = PyTuple_GET_SIZE(known);
    if (n == 0)
        Py_RETURN_NONE;
    PyObject *origins = PyTuple_New(n);
    PyObject *seqs = PyBytes_FromStringAndSize(NULL, n * (Py_ssize_t)sizeof(int64_t));
    if (origins == NULL || seqs == NULL)
        goto fail;
    int64_t *out = (int64_t *)PyBytes_AS_STRING(seqs);
    int same = n == nk;
    PyObject *prev = NULL;
    long long top = -1;
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *p = PyList_GET_ITEM(pairs, i);
        if (!PyList_CheckExact(p) || PyList_GET_SIZE(p) != 2)
            goto refuse;
        PyObject *o = PyList_GET_ITEM(p, 0), *s = PyList_GET_ITEM(p, 1);
        if (!is_name(o) || !PyLong_CheckExact(s))
            goto refuse;
        int overflow = 0;
        long long v = PyLong_AsLongLongAndOverflow(s, &overflow);
        if (overflow || v < -1)
            goto refuse;
        if (i < nk) {
            PyObject *k = PyTuple_GET_ITEM(known, i);
            if (k != o && PyUnicode_CheckExact(k)) {
                int eq = PyUnicode_Compare(k, o);
                if (eq == -1 && PyErr_Occurred())
                    goto fail;
                if (eq == 0)
                    o = k;
            }
            same = same && o == k;
        }
        if (prev != NULL) {
            int c = PyUnicode_Compare(prev, o);
            if (c == -1 && PyErr_Occurred())
                goto fail;
            if (c >= 0) /* repeated or out of order */
                goto refuse;
        }
        Py_INCREF(o);
        PyTuple_SET_ITEM(origins, i, o);
        out[i] = (int64_t)v;
        top = v > top ? v : top;
        prev = o;
    }
    if (same) {
        Py_DECREF(origins);
        Py_INCREF(known);
        origins = known;
    }
    return Py_BuildValue("NNL", origins, seqs, top);
refuse:
    Py_XDECREF(origins);
    Py_XDECREF(seqs);
    Py_RETURN_NONE;
fail:
    Py_XDECREF(origins);
    Py_XDECREF(seqs);
    return NULL;
}

/* ---------------------------------------------------------------------------
 * radio_fields(payload, known, n_modes, version, max_items) -> tuple | None
 *
 * A radio bundle's msgpack map read in one pass, for the usual message: the
 * keys v, k ("radio"), u, s, m, r, and dg, p, w when present, nothing else,
 * each once; the whole payload used. Returns (sender, step, mode, records,
 * digest, pose, w):
 *   records: a list of (origin, seq, step, numbers, width), numbers the
 *            bytes of the record's float block, width 4 or 8;
 *   digest:  None (absent or empty) or (origins, seqs, top) as
 *            digest_columns gives them;
 *   pose:    the 16 bytes of a float32 pose block, or None (absent);
 *   w:       the send time (0.0 absent).
 * Every name a str of 1..128 code points (valid UTF-8), every int in range,
 * mode an int below n_modes, lists at most max_items long, a record's
 * block of 6 + 2 n numbers: what wire._dradio's schema asks. Anything else
 * (a greeting, map cells, a float where an int goes, a mode by name, a
 * pose as a list, a value out of range) is refused: wire.py decodes it
 * again in Python, which raises the precise error or accepts it (the
 * finiteness of the numbers is checked there, on both paths).
 * ------------------------------------------------------------------------- */

typedef struct {
    const unsigned char *p, *end;
} Reader;

static int
need(Reader *r, Py_ssize_t n)
{
    return r->end - r->p >= n;
}

static uint64_t
be(const unsigned char *p, int n)
{
    uint64_t v = 0;
    for (int i = 0; i < n; i++)
        v = (v << 8) | p[i];
    return v;
}

/* An int (positive or negative fixint, uint8..64, int8..64) into *out; 0 if not one or not an int64. */
static int
read_int(Reader *r, int64_t *out)
{
    if (!need(r, 1))
        return 0;
    unsigned char c = *r->p;
    if (c <= 0x7f || c >= 0xe0) {
        *out = (int8_t)c;
        r->p += 1;
        return 1;
    }
    int n = c == 0xcc || c == 0xd0 ? 1 : c == 0xcd || c == 0xd1 ? 2 : c == 0xce || c == 0xd2 ? 4
          : c == 0xcf || c == 0xd3 ? 8 : 0;
    if (n == 0 || !need(r, 1 + n))
        return 0;
    uint64_t v = be(r->p + 1, n);
    if (c >= 0xd0) { /* signed: sign-extend */
        if (n < 8 && (v >> (8 * n - 1)) & 1)
            v |= ~(uint64_t)0 << (8 * n);
        *out = (int64_t)v;
    } else {
        if (v > (uint64_t)INT64_MAX)
            return 0;
        *out = (int64_t)v;
    }
    r->p += 1 + n;
    return 1;
}

/* The len bytes after an h-byte header: at *s, their count in *n. */
static int
take(Reader *r, Py_ssize_t h, uint64_t len, const char **s, Py_ssize_t *n)
{
    if (!need(r, h) || (uint64_t)(r->end - r->p - h) < len)
        return 0;
    *s = (const char *)r->p + h;
    *n = (Py_ssize_t)len;
    r->p += h + len;
    return 1;
}

/* A str header: its bytes at *s, their count in *n. */
static int
read_str(Reader *r, const char **s, Py_ssize_t *n)
{
    if (!need(r, 1))
        return 0;
    unsigned char c = *r->p;
    int h;
    uint64_t len;
    if ((c & 0xe0) == 0xa0) {
        h = 1, len = c & 0x1f;
    } else if (c == 0xd9 || c == 0xda || c == 0xdb) {
        int w = c == 0xd9 ? 1 : c == 0xda ? 2 : 4;
        if (!need(r, 1 + w))
            return 0;
        h = 1 + w, len = be(r->p + 1, w);
    } else {
        return 0;
    }
    return take(r, h, len, s, n);
}

static int
read_bin(Reader *r, const char **s, Py_ssize_t *n)
{
    if (!need(r, 1))
        return 0;
    unsigned char c = *r->p;
    int w = c == 0xc4 ? 1 : c == 0xc5 ? 2 : c == 0xc6 ? 4 : 0;
    if (w == 0 || !need(r, 1 + w))
        return 0;
    return take(r, 1 + w, be(r->p + 1, w), s, n);
}

/* An array or map header (map: is_map), its count in *n. */
static int
read_head(Reader *r, int is_map, Py_ssize_t *n)
{
    if (!need(r, 1))
        return 0;
    unsigned char c = *r->p;
    unsigned char fix = is_map ? 0x80 : 0x90, w16 = is_map ? 0xde : 0xdc, w32 = is_map ? 0xdf : 0xdd;
    if ((c & 0xf0) == fix) {
        *n = c & 0x0f;
        r->p += 1;
        return 1;
    }
    int w = c == w16 ? 2 : c == w32 ? 4 : 0;
    if (w == 0 || !need(r, 1 + w))
        return 0;
    *n = (Py_ssize_t)be(r->p + 1, w);
    r->p += 1 + w;
    return 1;
}

static int
read_float(Reader *r, double *out)
{
    if (!need(r, 1))
        return 0;
    unsigned char c = *r->p;
    if (c == 0xcb && need(r, 9)) {
        uint64_t v = be(r->p + 1, 8);
        memcpy(out, &v, 8);
        r->p += 9;
        return 1;
    }
    if (c == 0xca && need(r, 5)) {
        uint32_t v = (uint32_t)be(r->p + 1, 4);
        float f;
        memcpy(&f, &v, 4);
        *out = (double)f;
        r->p += 5;
        return 1;
    }
    return 0;
}

/* A name (wire._str) as a new str, or known[i] itself when its bytes are
 * equal (i < 0: none to reuse); NULL with no error set: refused. */
static PyObject *
read_name(Reader *r, PyObject *known, Py_ssize_t i)
{
    const char *s;
    Py_ssize_t n;
    if (!read_str(r, &s, &n) || n < 1 || n > 4 * MAX_NAME)
        return NULL;
    if (i >= 0 && i < PyTuple_GET_SIZE(known)) {
        PyObject *k = PyTuple_GET_ITEM(known, i);
        Py_ssize_t kn;
        const char *ks = PyUnicode_CheckExact(k) ? PyUnicode_AsUTF8AndSize(k, &kn) : NULL;
        if (ks == NULL)
            PyErr_Clear();
        else if (kn == n && memcmp(ks, s, (size_t)n) == 0) {
            Py_INCREF(k);
            return k;
        }
    }
    PyObject *o = PyUnicode_DecodeUTF8(s, n, NULL);
    if (o == NULL) {
        PyErr_Clear();
        return NULL;
    }
    if (!is_name(o)) {
        Py_DECREF(o);
        return NULL;
    }
    return o;
}

/* One record: [origin, seq, step, block] or [origin, seq, step, block, 8]. */
static PyObject *
read_record(Reader *r, Py_ssize_t max_items)
{
    Py_ssize_t n, nb;
    int64_t seq, step, eight = 0;
    const char *block;
    if (!read_head(r, 0, &n) || (n != 4 && n != 5))
        return NULL;
    PyObject *origin = read_name(r, NULL, -1);
    if (origin == NULL)
        return NULL;
    if (!read_int(r, &seq) || seq < 0 || !read_int(r, &step) || step < 0 || !read_bin(r, &block, &nb)
        || (n == 5 && (!read_int(r, &eight) || eight != 8))) {
        Py_DECREF(origin);
        return NULL;
    }
    int width = n == 4 ? 4 : 8;
    if (nb % (2 * width) || nb < 6 * width || nb > 8 * max_items) {
        Py_DECREF(origin);
        return NULL;
    }
    return Py_BuildValue("NLLy#i", origin, (long long)seq, (long long)step, block, nb, width);
}

static PyObject *
read_records(Reader *r, Py_ssize_t max_items)
{
    Py_ssize_t n;
    if (!read_head(r, 0, &n) || n > max_items)
        return NULL;
    PyObject *out = PyList_New(n);
    if (out == NULL)
        return NULL;
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *rec = read_record(r, max_items);
        if (rec == NULL) {
            Py_DECREF(out);
            return NULL;
        }
        PyList_SET_ITEM(out, i, rec);
    }
    return out;
}

/* The digest [[origin, seq], ...]: Py_None when empty, else as digest_columns gives it. */
static PyObject *
read_digest(Reader *r, PyObject *known, Py_ssize_t max_items)
{
    Py_ssize_t n;
    if (!read_head(r, 0, &n) || n > max_items)
        return NULL;
    if (n == 0) {
        Py_INCREF(Py_None);
        return Py_None;
    }
    PyObject *origins = PyTuple_New(n);
    PyObject *seqs = PyBytes_FromStringAndSize(NULL, n * (Py_ssize_t)sizeof(int64_t));
    if (origins == NULL || seqs == NULL)
        goto fail;
    int64_t *out = (int64_t *)PyBytes_AS_STRING(seqs);
    int same = n == PyTuple_GET_SIZE(known);
    const char *prev = NULL;
    Py_ssize_t prev_n = 0;
    int64_t top = -1;
    for (Py_ssize_t i = 0; i < n; i++) {
        Py_ssize_t two;
        int64_t v;
        if (!read_head(r, 0, &two) || two != 2)
            goto fail;
        PyObject *o = read_name(r, known, i);
        if (o == NULL || !read_int(r, &v) || v < -1) {
            Py_XDECREF(o);
            goto fail;
        }
        PyTuple_SET_ITEM(origins, i, o);
        same = same && o == PyTuple_GET_ITEM(known, i);
        Py_ssize_t on;
        const char *os = PyUnicode_AsUTF8AndSize(o, &on); /* UTF-8 order is code point order */
        if (os == NULL) {
            PyErr_Clear();
            goto fail;
        }
        if (prev != NULL) {
            int c = memcmp(prev, os, (size_t)(prev_n < on ? prev_n : on));
            if (c > 0 || (c == 0 && prev_n >= on)) /* repeated or out of order */
                goto fail;
        }
        prev = os, prev_n = on;
        out[i] = v;
        top = v > top ? v : top;
    }
    if (same) {
        Py_DECREF(origins);
        Py_INCREF(known);
        origins = known;
    }
    return Py_BuildValue("NNL", origins, seqs, (long long)top);
fail:
    Py_XDECREF(origins);
    Py_XDECREF(seqs);
    return NULL;
}

static int
key_is(const char *s, Py_ssize_t n, const char *name)
{
    return (Py_ssize_t)strlen(name) == n && memcmp(s, name, (size_t)n) == 0;
}

static PyObject *
radio_fields(PyObject *self, PyObject *args)
{
    Py_buffer buf;
    PyObject *known;
    int n_modes;
    long long version;
    Py_ssize_t max_items;
    if (!PyArg_ParseTuple(args, "y*O!iLn", &buf, &PyTuple_Type, &known, &n_modes, &version, &max_items))
        return NULL;
    Reader r = {(const unsigned char *)buf.buf, (const unsigned char *)buf.buf + buf.len};
    PyObject *sender = NULL, *records = NULL, *digest = NULL, *pose = NULL;
    int64_t v = -1, step = -1, mode = -1;
    int got_k = 0, got_w = 0;
    double w = 0.0;
    Py_ssize_t n;
    if (!read_head(&r, 1, &n))
        goto refuse;
    for (Py_ssize_t i = 0; i < n; i++) {
        const char *k, *s;
        Py_ssize_t kn, sn;
        if (!read_str(&r, &k, &kn))
            goto refuse;
        if (key_is(k, kn, "v") && v < 0) {
            if (!read_int(&r, &v) || v != version)
                goto refuse;
        } else if (key_is(k, kn, "k") && !got_k) {
            if (!read_str(&r, &s, &sn) || !key_is(s, sn, "radio"))
                goto refuse;
            got_k = 1;
        } else if (key_is(k, kn, "u") && sender == NULL) {
            if ((sender = read_name(&r, NULL, -1)) == NULL)
                goto refuse;
        } else if (key_is(k, kn, "s") && step < 0) {
            if (!read_int(&r, &step) || step < 0)
                goto refuse;
        } else if (key_is(k, kn, "m") && mode < 0) {
            if (!read_int(&r, &mode) || mode < 0 || mode >= n_modes)
                goto refuse;
        } else if (key_is(k, kn, "r") && records == NULL) {
            if ((records = read_records(&r, max_items)) == NULL)
                goto refuse;
        } else if (key_is(k, kn, "dg") && digest == NULL) {
            if ((digest = read_digest(&r, known, max_items)) == NULL)
                goto refuse;
        } else if (key_is(k, kn, "p") && pose == NULL) {
            if (!read_bin(&r, &s, &sn) || sn != 16 || (pose = PyBytes_FromStringAndSize(s, sn)) == NULL)
                goto refuse;
        } else if (key_is(k, kn, "w") && !got_w) {
            if (!read_float(&r, &w))
                goto refuse;
            got_w = 1;
        } else {
            goto refuse; /* another key, or one again */
        }
    }
    if (r.p != r.end || v < 0 || !got_k || sender == NULL || step < 0 || mode < 0 || records == NULL)
        goto refuse;
    PyBuffer_Release(&buf);
    if (digest == NULL) {
        Py_INCREF(Py_None);
        digest = Py_None;
    }
    if (pose == NULL) {
        Py_INCREF(Py_None);
        pose = Py_None;
    }
    return Py_BuildValue("NLLNNNd", sender, (long long)step, (long long)mode, records, digest, pose, w);
refuse:
    PyErr_Clear(); /* (a failed allocation refuses too: the Python path meets it again) */
    PyBuffer_Release(&buf);
    Py_XDECREF(sender);
    Py_XDECREF(records);
    Py_XDECREF(digest);
    Py_XDECREF(pose);
    Py_RETURN_NONE;
}

static PyMethodDef methods[] = {
    {"digest_columns", digest_columns, METH_VARARGS, "digest_columns(pairs, known) -> (origins, seqs bytes, top) | None"},
    {"radio_fields", radio_fields, METH_VARARGS,
     "radio_fields(payload, known, n_modes, version, max_items) -> (sender, step, mode, records, digest, pose, w) | None"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_wirec", "The radio decoder's hot passes (see wire.py).",
                                    -1, methods, NULL, NULL, NULL, NULL};

PyMODINIT_FUNC
PyInit__wirec(void)
{
    return PyModule_Create(&module);
}
