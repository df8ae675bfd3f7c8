/* The radio decoder's per-entry passes in C: see swarm/protocol/wire.py,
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

static PyMethodDef methods[] = {
    {"digest_columns", digest_columns, METH_VARARGS, "digest_columns(pairs, known) -> (origins, seqs bytes, top) | None"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_wirec", "The radio decoder's hot passes (see wire.py).",
                                    -1, methods, NULL, NULL, NULL, NULL};

PyMODINIT_FUNC
PyInit__wirec(void)
{
    return PyModule_Create(&module);
}
