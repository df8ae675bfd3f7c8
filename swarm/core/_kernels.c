/* The map's hot loops in C: see swarm/core/kernels.py, which documents them
 * and holds the numpy versions they must equal bit for bit.
 *
 * Plain IEEE double arithmetic in numpy's order; built with
 * -ffp-contract=off so no multiply-add is fused. Arrays come through the
 * buffer protocol (no numpy headers needed to build). */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <stdlib.h>
#include <string.h>
#include <math.h>

static int
get_buffer(PyObject *obj, Py_buffer *view, int writable, char kind, Py_ssize_t itemsize, const char *name)
{
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, view, flags) != 0)
        return -1;
    const char *f = view->format ? view->format : "B";
    if (*f == '=' || *f == '<' || *f == '@')
        f++;
    int ok = view->itemsize == itemsize && (f[0] == kind || (kind == 'n' && (f[0] == 'l' || f[0] == 'q'))) && f[1] == 0;
    if (!ok) {
        PyErr_Format(PyExc_TypeError, "%s: expected a C-contiguous array of '%c' items of %zd bytes, got '%s'",
                     name, kind, itemsize, view->format ? view->format : "B");
        PyBuffer_Release(view);
        return -1;
    }
    return 0;
}

static void
release_all(Py_buffer *b, int n)
{
    for (int i = 0; i < n; i++)
        PyBuffer_Release(&b[i]);
}

/* Parse (array, double) into a writable double buffer and the number. */
static int
array_and_double(PyObject *args, Py_buffer *b, double *d, const char *name)
{
    PyObject *o;
    if (!PyArg_ParseTuple(args, "Od", &o, d))
        return -1;
    return get_buffer(o, b, 1, 'd', 8, name);
}

/* dst[j] = src[j] == 0.5 over a row; returns how many are. */
static Py_ssize_t
mark_half(unsigned char *restrict dst, const double *restrict src, Py_ssize_t nx)
{
    unsigned int n = 0;
    for (Py_ssize_t j = 0; j < nx; j++) {
        unsigned char e = src[j] == 0.5;
        dst[j] = e;
        n += e;
    }
    return (Py_ssize_t)n;
}

/* One row of law B: a cell that is not 0.5 with a 0.5 cell in its cross moves. */
static void
law_b_row(double *restrict row, const unsigned char *up, const unsigned char *mid,
          const unsigned char *down, Py_ssize_t nx, double p)
{
    for (Py_ssize_t j = 0; j < nx; j++) {
        if (!mid[j] && (up[j] | down[j] | mid[j - 1] | mid[j + 1])) {
            double old = row[j], s = 0.5 - old;
            if (s < -p) /* np.maximum(s, -p), a NaN kept */
                s = -p;
            if (s > p) /* np.minimum(s, p) */
                s = p;
            row[j] = old + s; /* eq. 14.5 */
        }
    }
}

/* law_b(q, p): eq. 14.5 in place on the (ny, nx) map q. */
static PyObject *
law_b(PyObject *self, PyObject *args)
{
    double p;
    Py_buffer q;
    if (array_and_double(args, &q, &p, "q") != 0)
        return NULL;
    if (q.ndim != 2) {
        PyBuffer_Release(&q);
        return PyErr_Format(PyExc_ValueError, "q: expected 2 dimensions, got %d", q.ndim);
    }
    Py_ssize_t ny = q.shape[0], nx = q.shape[1], w = nx + 2;
    double *v = (double *)q.buf;
    /* "== 0.5" with a False border, then the count of 0.5 cells of each row (aligned: w is padded) */
    size_t eq_bytes = ((size_t)(ny + 2) * (size_t)w + 7) / 8 * 8;
    unsigned char *eq = calloc(eq_bytes + (size_t)(ny + 2) * sizeof(Py_ssize_t), 1);
    if (eq == NULL) {
        PyBuffer_Release(&q);
        return PyErr_NoMemory();
    }
    Py_ssize_t *half = (Py_ssize_t *)(eq + eq_bytes); /* 0.5 cells per row, 0 above and below */
    for (Py_ssize_t i = 0; i < ny; i++)
        half[i + 1] = mark_half(eq + (i + 1) * w + 1, v + i * nx, nx);
    for (Py_ssize_t i = 0; i < ny; i++) /* a row moves only if it has a cell that is not 0.5 and a 0.5 cell near */
        if (half[i + 1] < nx && (half[i] | half[i + 1] | half[i + 2]))
            law_b_row(v + i * nx, eq + i * w + 1, eq + (i + 1) * w + 1, eq + (i + 2) * w + 1, nx, p);
    free(eq);
    PyBuffer_Release(&q);
    Py_RETURN_NONE;
}

/* bayes_no_detection(flat, idx, alpha, beta): section 14.3.2 over the
 * cells idx (intp, negative ones from the end) of the map's buffer; every
 * value read before any is written. */
static PyObject *
bayes_no_detection(PyObject *self, PyObject *args)
{
    PyObject *qo, *io;
    double alpha, beta;
    Py_buffer q, ix;
    if (!PyArg_ParseTuple(args, "OOdd", &qo, &io, &alpha, &beta) || get_buffer(qo, &q, 1, 'd', 8, "q") != 0)
        return NULL;
    if (get_buffer(io, &ix, 0, 'n', (Py_ssize_t)sizeof(Py_ssize_t), "idx") != 0) {
        PyBuffer_Release(&q);
        return NULL;
    }
    Py_ssize_t size = q.len / 8, n = ix.len / (Py_ssize_t)sizeof(Py_ssize_t);
    const Py_ssize_t *idx = (const Py_ssize_t *)ix.buf;
    double *v = (double *)q.buf, *out = malloc((size_t)(n > 0 ? n : 1) * sizeof(double));
    PyObject *result = NULL;
    if (out == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    int chapter = alpha == 1.0 && beta == 0.0; /* 0 / (1 - q) is exactly 0, and 0 / 0 -> 0.5 */
    double a1 = 1.0 - alpha, b1 = 1.0 - beta;
    for (Py_ssize_t k = 0; k < n; k++) {
        Py_ssize_t i = idx[k] < 0 ? idx[k] + size : idx[k];
        if (i < 0 || i >= size) {
            PyErr_Format(PyExc_IndexError, "cell %zd is outside the map of %zd cells", idx[k], size);
            goto done;
        }
        double x = v[i];
        if (chapter) {
            out[k] = x == 1.0 ? 0.5 : 0.0;
        } else {
            double num = a1 * x, den = num + b1 * (1.0 - x);
            out[k] = den != 0.0 ? num / den : 0.5; /* 0/0: contradiction -> unknown */
        }
    }
    for (Py_ssize_t k = 0; k < n; k++)
        v[idx[k] < 0 ? idx[k] + size : idx[k]] = out[k];
    result = Py_None;
    Py_INCREF(result);
done:
    free(out);
    PyBuffer_Release(&ix);
    PyBuffer_Release(&q);
    return result;
}

/* imprint_exponent(cy, cx, y0, x0, r2, two_s2, v, inside): over the window
 * of cell centres cy x cx, v = -d2 / two_s2 and inside = d2 <= r2. */
static PyObject *
imprint_exponent(PyObject *self, PyObject *args)
{
    PyObject *o[4];
    double y0, x0, r2, two_s2;
    Py_buffer b[4];
    const char *names[4] = {"cy", "cx", "v", "inside"};
    if (!PyArg_ParseTuple(args, "OOddddOO", &o[0], &o[1], &y0, &x0, &r2, &two_s2, &o[2], &o[3]))
        return NULL;
    for (int i = 0; i < 4; i++)
        if (get_buffer(o[i], &b[i], i >= 2, i == 3 ? '?' : 'd', i == 3 ? 1 : 8, names[i]) != 0) {
            release_all(b, i);
            return NULL;
        }
    Py_ssize_t ny = b[0].len / 8, nx = b[1].len / 8;
    if (b[2].len != ny * nx * 8 || b[3].len != ny * nx) {
        release_all(b, 4);
        PyErr_SetString(PyExc_ValueError, "v and inside must hold len(cy) x len(cx) cells");
        return NULL;
    }
    const double *ys = b[0].buf, *xs = b[1].buf;
    double *out = b[2].buf;
    unsigned char *mask = b[3].buf;
    for (Py_ssize_t i = 0; i < ny; i++) {
        double dy = ys[i] - y0, dy2 = dy * dy;
        for (Py_ssize_t j = 0; j < nx; j++) {
            double dx = xs[j] - x0, d2 = dy2 + dx * dx;
            mask[i * nx + j] = d2 <= r2;
            out[i * nx + j] = -d2 / two_s2;
        }
    }
    release_all(b, 4);
    Py_RETURN_NONE;
}

/* imprint_rescale(g, g_rim): in place, clip(0.5 + 0.5 (g - g_rim) / (1 - g_rim), 0.5, 1). */
static PyObject *
imprint_rescale(PyObject *self, PyObject *args)
{
    double g_rim;
    Py_buffer g;
    if (array_and_double(args, &g, &g_rim, "g") != 0)
        return NULL;
    double *x = g.buf, one_minus = 1.0 - g_rim;
    for (Py_ssize_t k = 0; k < g.len / 8; k++) {
        double y = ((x[k] - g_rim) * 0.5) / one_minus + 0.5;
        if (y < 0.5) /* np.maximum(y, 0.5), a NaN kept */
            y = 0.5;
        if (y > 1.0) /* np.minimum(y, 1.0) */
            y = 1.0;
        x[k] = y;
    }
    PyBuffer_Release(&g);
    Py_RETURN_NONE;
}


/* --- the Kalman filter's predict and update (swarm/core/kalman.py) ------- */

/* C (n x m) = A (n x k) B (k x m), B read transposed if bt (B given m x k):
 * each entry a0 b0 + a1 b1 + ... summed left to right, from the first product. */
static void
mm(const double *A, const double *B, double *C, int n, int k, int m, int bt)
{
    for (int i = 0; i < n; i++)
        for (int j = 0; j < m; j++) {
            double s = A[i * k] * (bt ? B[j * k] : B[j]);
            for (int t = 1; t < k; t++)
                s += A[i * k + t] * (bt ? B[j * k + t] : B[t * m + j]);
            C[i * m + j] = s;
        }
}

#define KF_MAX 8

static int
get_doubles(PyObject *o, Py_buffer *b, Py_ssize_t n, const char *name, int writable)
{
    if (get_buffer(o, b, writable, 'd', 8, name) != 0)
        return -1;
    if (b->len != n * 8) {
        PyErr_Format(PyExc_ValueError, "%s: expected %zd numbers, got %zd", name, n, b->len / 8);
        PyBuffer_Release(b);
        return -1;
    }
    return 0;
}

/* kf_predict(F, Q, x, P, x_out, P_out): x- = F x+, P- = (F P+) F' + Q. */
static PyObject *
kf_predict(PyObject *self, PyObject *args)
{
    PyObject *o[6];
    Py_buffer b[6];
    const char *names[6] = {"F", "Q", "x", "P", "x_out", "P_out"};
    if (!PyArg_ParseTuple(args, "OOOOOO", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5]))
        return NULL;
    if (get_buffer(o[0], &b[0], 0, 'd', 8, "F") != 0)
        return NULL;
    Py_ssize_t n = b[0].ndim == 2 ? b[0].shape[0] : 0;
    if (n == 0 || b[0].shape[1] != n || n > KF_MAX) {
        PyBuffer_Release(&b[0]);
        return PyErr_Format(PyExc_ValueError, "F: expected a square matrix of at most %d x %d", KF_MAX, KF_MAX);
    }
    for (int i = 1; i < 6; i++)
        if (get_doubles(o[i], &b[i], (i == 2 || i == 4) ? n : n * n, names[i], i >= 4) != 0) {
            release_all(b, i);
            return NULL;
        }
    const double *F = b[0].buf, *Q = b[1].buf, *x = b[2].buf, *P = b[3].buf;
    double *xo = b[4].buf, *Po = b[5].buf, FP[KF_MAX * KF_MAX];
    int k = (int)n;
    mm(F, x, xo, k, k, 1, 0);  /* x- = A x+ */
    mm(F, P, FP, k, k, k, 0);
    mm(FP, F, Po, k, k, k, 1); /* P- = A P+ A' + Q */
    for (int i = 0; i < k * k; i++)
        Po[i] += Q[i];
    release_all(b, 6);
    Py_RETURN_NONE;
}

/* kf_update(H, R, x, P, z, x_out, P_out) -> bool, for m = 2 measurements:
 * y = z - H x, S = (H P) H' + R, K = (P H') S^-1, x+ = x + K y,
 * P+ = ((I - K H) P) (I - K H)' + (K R) K' (Joseph form). False, with
 * nothing written, when S is singular (det S = 0 or not finite). */
static PyObject *
kf_update(PyObject *self, PyObject *args)
{
    PyObject *o[7];
    Py_buffer b[7];
    const char *names[7] = {"H", "R", "x", "P", "z", "x_out", "P_out"};
    if (!PyArg_ParseTuple(args, "OOOOOOO", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5], &o[6]))
        return NULL;
    if (get_buffer(o[0], &b[0], 0, 'd', 8, "H") != 0)
        return NULL;
    Py_ssize_t n = b[0].len / 16;
    if (b[0].len != n * 16 || n > KF_MAX) {
        PyBuffer_Release(&b[0]);
        return PyErr_Format(PyExc_ValueError, "H: expected a 2 x n matrix, n at most %d", KF_MAX);
    }
    Py_ssize_t sizes[7] = {2 * n, 4, n, n * n, 2, n, n * n};
    for (int i = 1; i < 7; i++)
        if (get_doubles(o[i], &b[i], sizes[i], names[i], i >= 5) != 0) {
            release_all(b, i);
            return NULL;
        }
    const double *H = b[0].buf, *R = b[1].buf, *x = b[2].buf, *P = b[3].buf, *z = b[4].buf;
    double *xo = b[5].buf, *Po = b[6].buf;
    double Hx[2], HP[2 * KF_MAX], S[4], Si[4], PHt[2 * KF_MAX], K[2 * KF_MAX], y[2], Ky[KF_MAX];
    double IKH[KF_MAX * KF_MAX], T[KF_MAX * KF_MAX], KR[2 * KF_MAX], KRK[KF_MAX * KF_MAX];
    int k = (int)n;
    mm(H, x, Hx, 2, k, 1, 0);
    y[0] = z[0] - Hx[0]; /* the innovation z - H x */
    y[1] = z[1] - Hx[1];
    mm(H, P, HP, 2, k, k, 0);
    mm(HP, H, S, 2, k, 2, 1);
    for (int i = 0; i < 4; i++)
        S[i] += R[i]; /* S = H P H' + R */
    double det = S[0] * S[3] - S[1] * S[2];
    if (!(det != 0.0 && isfinite(det))) {
        release_all(b, 7);
        Py_RETURN_FALSE;
    }
    Si[0] = S[3] / det, Si[1] = -S[1] / det, Si[2] = -S[2] / det, Si[3] = S[0] / det;
    mm(P, H, PHt, k, k, 2, 1);
    mm(PHt, Si, K, k, 2, 2, 0); /* K = P H' S^-1 */
    mm(K, y, Ky, k, 2, 1, 0);
    for (int i = 0; i < k; i++)
        xo[i] = x[i] + Ky[i]; /* x+ = x- + K y */
    mm(K, H, IKH, k, 2, k, 0);
    for (int i = 0; i < k * k; i++)
        IKH[i] = (i % (k + 1) == 0 ? 1.0 : 0.0) - IKH[i];
    mm(IKH, P, T, k, k, k, 0);
    mm(T, IKH, Po, k, k, k, 1);
    mm(K, R, KR, k, 2, 2, 0);
    mm(KR, K, KRK, k, 2, k, 1);
    for (int i = 0; i < k * k; i++)
        Po[i] += KRK[i]; /* P+ = (I - K H) P- (I - K H)' + K R K' */
    release_all(b, 7);
    Py_RETURN_TRUE;
}

/* Buffers of n objects: read-only doubles, then the last a writable intp array (the cells out); -1 with
 * the error set (and nothing held) if one is not. */
static int
doubles_then_indices(PyObject **o, Py_buffer *b, int n, const char **names)
{
    for (int i = 0; i < n; i++) {
        int ok = i < n - 1 ? get_buffer(o[i], &b[i], 0, 'd', 8, names[i])
                           : get_buffer(o[i], &b[i], 1, 'n', (Py_ssize_t)sizeof(Py_ssize_t), names[i]);
        if (ok != 0) {
            release_all(b, i);
            return -1;
        }
    }
    return 0;
}

/* The flat indices base + iy * nx + ix (iy < my, ix < mx, in that order) of
 * the cells whose offsets (xs[ix] - x0, ys[iy] - y0) pass all five tests
 * L <= R of camera._terms (see footprint_window), into out; their count. */
static Py_ssize_t
window_tests(const double *c, const double *xs, Py_ssize_t mx, double x0, const double *ys, Py_ssize_t my, double y0,
             Py_ssize_t base, Py_ssize_t nx, Py_ssize_t *out)
{
    Py_ssize_t n = 0;
    for (Py_ssize_t iy = 0; iy < my; iy++) {
        double y = ys[iy] - y0, r[5];
        for (int k = 0; k < 4; k++)
            r[k] = c[5 + k] * y + c[10 + k];
        double yy = y * y;
        yy = yy * c[9];
        r[4] = yy + c[14];
        for (Py_ssize_t ix = 0; ix < mx; ix++) {
            double x = xs[ix] - x0;
            if (c[0] * x <= r[0] && c[1] * x <= r[1] && c[2] * x <= r[2] && c[3] * x <= r[3] && x * x <= r[4])
                out[n++] = base + iy * nx + ix;
        }
    }
    return n;
}

/* footprint_window(coef, dx, dy, base, nx, out) -> n: the flat indices
 * base + iy * nx + ix (iy over dy, ix over dx, in that order) of the window
 * cells whose offsets (dx[ix], dy[iy]) pass all five tests L <= R of
 * camera._terms: L = coef[0][c] * dx (c < 4), dx * dx; R = coef[1][c] * dy
 * + coef[2][c], with R's fifth (dy * dy) * coef[1][4] + coef[2][4]. Writes
 * them into out (intp, room for len(dx) * len(dy)); returns their count. */
static PyObject *
footprint_window(PyObject *self, PyObject *args)
{
    PyObject *o[4];
    Py_ssize_t base, nx;
    Py_buffer b[4];
    if (!PyArg_ParseTuple(args, "OOOnnO", &o[0], &o[1], &o[2], &base, &nx, &o[3]))
        return NULL;
    const char *names[4] = {"coef", "dx", "dy", "out"};
    if (doubles_then_indices(o, b, 4, names) != 0)
        return NULL;
    Py_ssize_t mx = b[1].len / 8, my = b[2].len / 8;
    if (b[0].len != 15 * 8 || b[3].len / (Py_ssize_t)sizeof(Py_ssize_t) < mx * my) {
        release_all(b, 4);
        return PyErr_Format(PyExc_ValueError, "coef: expected 15 values; out: expected room for %zd", mx * my);
    }
    const double *c = (const double *)b[0].buf, *dx = (const double *)b[1].buf, *dy = (const double *)b[2].buf;
    Py_ssize_t n = window_tests(c, dx, mx, 0.0, dy, my, 0.0, base, nx, (Py_ssize_t *)b[3].buf);
    release_all(b, 4);
    return PyLong_FromSsize_t(n);
}

/* The first and one-past-last index of the cells whose centres may lie within r of c
 * (grid.Grid.window: floor((c - r) / cell) and ceil((c + r) / cell) + 1, clipped to [0, n]). */
static void
window_range(double c, double r, double cell, Py_ssize_t n, Py_ssize_t *lo, Py_ssize_t *hi)
{
    double f0 = floor((c - r) / cell), f1 = ceil((c + r) / cell) + 1.0;
    *lo = f0 < 0.0 ? 0 : (f0 > (double)n ? n : (Py_ssize_t)f0);
    Py_ssize_t h = f1 > (double)n ? n : (f1 < 0.0 ? 0 : (Py_ssize_t)f1);
    *hi = h < *lo ? *lo : h;
}

/* footprint_cells(x, y, h, heading, pan, tilt, fov, range, radius, cell, centres_x, centres_y, out) -> n:
 * camera.footprint_cells in one call: the window of cells around (x, y)
 * within the ground radius (Grid.window), the view pyramid's coefficients
 * (camera._coefficients, the same float operations in the same order) and
 * footprint_window's tests on the window's centre offsets (window_tests); the sorted flat
 * indices into out (intp); returns their count (-1: out too small). */
static PyObject *
footprint_cells(PyObject *self, PyObject *args)
{
    double x, y, h, heading, pan, tilt, fov, range, radius, cell;
    PyObject *o[3];
    Py_buffer b[3];
    if (!PyArg_ParseTuple(args, "ddddddddddOOO", &x, &y, &h, &heading, &pan, &tilt, &fov, &range, &radius, &cell,
                          &o[0], &o[1], &o[2]))
        return NULL;
    const char *names[3] = {"centres_x", "centres_y", "out"};
    if (doubles_then_indices(o, b, 3, names) != 0)
        return NULL;
    const double *cx = (const double *)b[0].buf, *cy = (const double *)b[1].buf;
    Py_ssize_t nx = b[0].len / 8, ny = b[1].len / 8, room = b[2].len / (Py_ssize_t)sizeof(Py_ssize_t);
    Py_ssize_t ix0, ix1, iy0, iy1;
    window_range(x, radius, cell, nx, &ix0, &ix1);
    window_range(y, radius, cell, ny, &iy0, &iy1);
    if ((ix1 - ix0) * (iy1 - iy0) > room) {
        release_all(b, 3);
        return PyLong_FromLong(-1);
    }
    /* camera._axes and _faces: a (optical axis), u (image up), r (image right); faces A dx + B dy + C >= 0 */
    double phi = heading + pan;
    double cp = cos(phi), sp = sin(phi), ct = cos(tilt), st = sin(tilt);
    double a[3] = {st * cp, st * sp, -ct}, u[3] = {ct * cp, ct * sp, st}, rv[3] = {sp, -cp, 0.0};
    double t = tan(0.5 * fov), c[15];
    const double *vs[2] = {rv, u};
    for (int f = 0; f < 4; f++) {
        const double *v = vs[f / 2];
        double sgn = f % 2 == 0 ? 1.0 : -1.0;
        c[f] = -(t * a[0] - sgn * v[0]);       /* camera._coefficients: -A */
        c[5 + f] = t * a[1] - sgn * v[1];      /* B */
        c[10 + f] = -(t * a[2] - sgn * v[2]) * h; /* C */
    }
    c[4] = 1.0;
    c[9] = -1.0;
    c[14] = range * range - h * h; /* the ground radius squared */
    Py_ssize_t n = window_tests(c, cx + ix0, ix1 - ix0, x, cy + iy0, iy1 - iy0, y, iy0 * nx + ix0, nx,
                                (Py_ssize_t *)b[2].buf);
    release_all(b, 3);
    return PyLong_FromSsize_t(n);
}

/* numpy's pairwise summation of n doubles at a stride of st doubles (its
 * loops_utils.h.src): the bits of np.add.reduce along a contiguous axis
 * of up to 8192 items (numpy's buffer: one inner loop a row). */
static double
pairwise_sum(const double *a, Py_ssize_t n, Py_ssize_t st)
{
    if (n < 8) {
        double res = -0.0;
        for (Py_ssize_t i = 0; i < n; i++)
            res += a[i * st];
        return res;
    }
    if (n <= 128) {
        double r[8];
        for (int j = 0; j < 8; j++)
            r[j] = a[j * st];
        Py_ssize_t i;
        for (i = 8; i < n - (n % 8); i += 8)
            for (int j = 0; j < 8; j++)
                r[j] += a[(i + j) * st];
        double res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        for (; i < n; i++)
            res += a[i * st];
        return res;
    }
    Py_ssize_t n2 = n / 2;
    n2 -= n2 % 8;
    return pairwise_sum(a, n2, st) + pairwise_sum(a + n2 * st, n - n2, st);
}

/* segment_sums(world, q, mask, cell_m, size_x, size_y, scores, sums): for
 * each segment s of world (len(scores) segments of m points (x, y)),
 * scores[s] = the pairwise sum over its points of q[iy, ix] * mask[iy, ix]
 * (q alone if mask is None) for a point on the map (0 <= x < size_x,
 * 0 <= y < size_y; the cell floor(x / cell_m), clipped), 0.0 for one off
 * it, and sums[s] = the sums of its points' x and of their y, point after
 * point: guidance.goal_vector's np.add.reduce(np.where(on_map, sampled,
 * 0.0), axis=1) and np.add.reduce(world[s], axis=0). */
static PyObject *
segment_sums(PyObject *self, PyObject *args)
{
    PyObject *o[5];
    double cell_m, size_x, size_y;
    Py_buffer b[5];
    if (!PyArg_ParseTuple(args, "OOOdddOO", &o[0], &o[1], &o[2], &cell_m, &size_x, &size_y, &o[3], &o[4]))
        return NULL;
    const char *names[5] = {"world", "q", "mask", "scores", "sums"};
    int has_mask = o[2] != Py_None;
    for (int i = 0; i < 5; i++) {
        if (i == 2 && !has_mask) {
            b[i].obj = NULL; /* PyBuffer_Release ignores it */
            continue;
        }
        if (get_buffer(o[i], &b[i], i >= 3, 'd', 8, names[i]) != 0) {
            release_all(b, i);
            return NULL;
        }
    }
    Py_ssize_t nseg = b[3].len / 8, m = nseg ? b[0].len / 8 / 2 / nseg : 0;
    if (b[1].ndim != 2 || (has_mask && b[2].len != b[1].len) || b[4].len != nseg * 2 * 8
        || b[0].len != nseg * m * 2 * 8 || m < 1 || m > 8192) {
        release_all(b, 5);
        return PyErr_Format(PyExc_ValueError, "segment_sums: world (%zd segments of 1..8192 points, 2), q (2-D), "
                            "mask like q, sums (%zd, 2)", nseg, nseg);
    }
    Py_ssize_t ny = b[1].shape[0], nx = b[1].shape[1];
    double *v = malloc((size_t)m * sizeof(double));
    if (v == NULL) {
        release_all(b, 5);
        return PyErr_NoMemory();
    }
    const double *w = (const double *)b[0].buf, *q = (const double *)b[1].buf;
    const double *mask = has_mask ? (const double *)b[2].buf : NULL;
    double *scores = (double *)b[3].buf, *sums = (double *)b[4].buf;
    for (Py_ssize_t s = 0; s < nseg; s++) {
        const double *p = w + s * m * 2;
        double sx = 0.0, sy = 0.0;
        for (Py_ssize_t i = 0; i < m; i++) {
            double x = p[2 * i], y = p[2 * i + 1];
            sx += x;
            sy += y;
            v[i] = 0.0;
            if (x >= 0 && y >= 0 && x < size_x && y < size_y) {
                double fx = floor(x / cell_m), fy = floor(y / cell_m);
                Py_ssize_t ix = fx < 0 ? 0 : fx > (double)(nx - 1) ? nx - 1 : (Py_ssize_t)fx;
                Py_ssize_t iy = fy < 0 ? 0 : fy > (double)(ny - 1) ? ny - 1 : (Py_ssize_t)fy;
                Py_ssize_t f = iy * nx + ix;
                v[i] = mask ? q[f] * mask[f] : q[f];
            }
        }
        scores[s] = 0.0 + pairwise_sum(v, m, 1);
        sums[2 * s] = sx;
        sums[2 * s + 1] = sy;
    }
    free(v);
    release_all(b, 5);
    Py_RETURN_NONE;
}

static PyMethodDef methods[] = {
    {"law_b", law_b, METH_VARARGS, "law_b(q, p): eq. 14.5 in place"},
    {"bayes_no_detection", bayes_no_detection, METH_VARARGS, "bayes_no_detection(q, idx, alpha, beta) in place"},
    {"imprint_exponent", imprint_exponent, METH_VARARGS, "imprint_exponent(cy, cx, y0, x0, r2, two_s2, v, inside)"},
    {"imprint_rescale", imprint_rescale, METH_VARARGS, "imprint_rescale(g, g_rim) in place"},
    {"footprint_window", footprint_window, METH_VARARGS, "footprint_window(coef, dx, dy, base, nx, out) -> n"},
    {"footprint_cells", footprint_cells, METH_VARARGS,
     "footprint_cells(x, y, h, heading, pan, tilt, fov, range, radius, cell, centres_x, centres_y, out) -> n"},
    {"kf_predict", kf_predict, METH_VARARGS, "kf_predict(F, Q, x, P, x_out, P_out)"},
    {"kf_update", kf_update, METH_VARARGS, "kf_update(H, R, x, P, z, x_out, P_out) -> bool"},
    {"segment_sums", segment_sums, METH_VARARGS, "segment_sums(world, q, mask, cell_m, size_x, size_y, scores, sums)"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_kernels", "The map's hot loops (see kernels.py).", -1, methods, NULL, NULL, NULL, NULL};

PyMODINIT_FUNC
PyInit__kernels(void)
{
    return PyModule_Create(&module);
}
