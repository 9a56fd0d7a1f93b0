/* The compiled PSC kernel (issue 13; docs/extraction-psc.md, "Speed").
 *
 * The same arithmetic as the numpy code in sonard/extraction/psc.py, operation for operation
 * and in the same order of additions, so the lines are bit-identical (the tests of
 * tests/extraction/test_psc_kernel.py): the arcs (discretise_arcs), votes per cell (4.1), the
 * sparse low-pass B = A * (h x h) from the occupied cells only (4.13-4.14, the order of
 * np.bincount), the 8-connected components of B >= level with the theta axis closed
 * (numbered by their first cell in raster order, as scipy.ndimage.label and the wrap merge
 * do), the cluster statistics (4.15-4.17), path misfits, medians, end points of every
 * candidate cluster, the refinement of a cluster with misfitting echoes (_refine, _centre:
 * numpy's pairwise sums), the split rounds, the member fit (fit_lines: sums in member order,
 * as np.bincount) and the corner rules. extract() runs the whole chain of extract_psc in one
 * call; the other functions are its steps, for psc_stages. tr_fit is TR's window fit
 * (tr.fit_windows with the exact solver), the operations of tr.fit_windows_numpy in order.
 *
 * No numpy C API: arrays arrive through the buffer protocol (C-contiguous, dtypes checked by
 * size), so the build needs only Python's headers. Compiled with -ffp-contract=off: no fused
 * multiply-add, every product is rounded as numpy rounds it.
 */
#include "_kernel_buffers.h" /* includes Python.h first */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

static int get(PyObject *obj, Buf *b, Py_ssize_t item, int writable, int none_ok,
               const char *name) {
    return get_buffer(obj, b, item, -1, writable, none_ok, name);
}

#define NELEM(b) ((b).view.len / ((b).view.itemsize ? (b).view.itemsize : 1))

/* ---------------------------------------------------------------- components */

static int32_t find(int32_t *parent, int32_t i) {
    while (parent[i] != i) {
        parent[i] = parent[parent[i]];
        i = parent[i];
    }
    return i;
}

static void unite(int32_t *parent, int32_t a, int32_t b) {
    a = find(parent, a);
    b = find(parent, b);
    if (a != b) {
        if (a < b) parent[b] = a;
        else parent[a] = b;
    }
}

/* Components of mask (0/1 per cell, rows x cols), 8-neighbours, columns closed into a circle;
 * labels[c] = 1.. numbered by each component's first cell in raster order, 0 = none. on: the
 * non ones of mask in raster order (the only cells visited). A union keeps the lesser root,
 * so a root is its component's first cell in raster order: the raster pass meets it before
 * the rest and numbers the components as they are met. */
static Py_ssize_t components(const uint8_t *mask, const int32_t *on, Py_ssize_t non,
                             Py_ssize_t rows, Py_ssize_t cols, int64_t *labels) {
    Py_ssize_t n = rows * cols;
    int32_t *parent = (int32_t *)malloc((size_t)(n > 0 ? n : 1) * sizeof(int32_t));
    if (parent == NULL) return -1;
    for (Py_ssize_t k = 0; k < non; k++) {
        Py_ssize_t c = on[k], r = c / cols, t = c % cols;
        parent[c] = (int32_t)c;
        /* neighbours already visited in raster order: (r, t-1) and row r-1 (t-1, t, t+1),
         * plus the wrap: the last column meets the first (same row and rows r +- 1) */
        Py_ssize_t tl = (t + cols - 1) % cols, tr = (t + 1) % cols;
        if (t > 0 && mask[c - 1]) unite(parent, (int32_t)c, (int32_t)(c - 1));
        if (r > 0) {
            Py_ssize_t up = (r - 1) * cols;
            if (mask[up + tl] && (t > 0 || cols > 1)) unite(parent, (int32_t)c, (int32_t)(up + tl));
            if (mask[up + t]) unite(parent, (int32_t)c, (int32_t)(up + t));
            if (mask[up + tr]) unite(parent, (int32_t)c, (int32_t)(up + tr));
        }
        if (t == cols - 1 && cols > 1) {
            Py_ssize_t row0 = r * cols;
            if (mask[row0]) unite(parent, (int32_t)c, (int32_t)row0);
        }
    }
    /* the first column against the last of the next row is reached from that row's last
     * cell (its up-right neighbour wraps to column 0): every wrap pair is covered */
    memset(labels, 0, (size_t)n * sizeof(int64_t));
    int64_t next = 0;
    for (Py_ssize_t k = 0; k < non; k++) {
        int32_t c = on[k], root = find(parent, c);
        labels[c] = root == c ? ++next : labels[root];
    }
    free(parent);
    return (Py_ssize_t)next;
}

/* ---------------------------------------------------------------- votes and filter */

/* The cell of each arc point (-1 beyond the last rho row), the votes per cell and B. */
static void grid_core(const double *rho, const double *theta, Py_ssize_t npt, Py_ssize_t rows,
                      Py_ssize_t cols, double rstep, double tstep, const Py_ssize_t *target,
                      const double *taps, Py_ssize_t k, int64_t *cell, int64_t *counts,
                      double *B) {
    Py_ssize_t n = rows * cols;
    memset(counts, 0, (size_t)n * sizeof(int64_t));
    for (Py_ssize_t i = 0; i < npt; i++) {
        /* ri = floor(rho / rstep), ti = floor((theta + pi) / tstep), theta = pi in cell 0 */
        double fr = floor(rho[i] / rstep);
        if (!(fr < (double)rows)) {
            cell[i] = -1;
            continue;
        }
        int64_t ti = (int64_t)floor((theta[i] + M_PI) / tstep);
        if (ti >= cols) ti -= cols;
        int64_t c = (int64_t)fr * cols + ti;
        cell[i] = c;
        counts[c] += 1;
    }
    /* B: np.bincount(target[cells].ravel(), (votes[:, None] * taps).ravel()): the occupied
     * cells in ascending order, each cell's taps in table order, added from 0.0 */
    for (Py_ssize_t c = 0; c < n; c++) B[c] = 0.0;
    for (Py_ssize_t c = 0; c < n; c++) {
        if (counts[c] == 0) continue;
        double v = (double)counts[c];
        const Py_ssize_t *tg = target + c * k;
        for (Py_ssize_t j = 0; j < k; j++) {
            Py_ssize_t t = tg[j];
            if (t < n) B[t] += v * taps[j];
        }
    }
}

/* The components of B >= level, restricted (prev != NULL) to the cells whose previous label
 * is marked in mixed (nmixed entries); -1 when out of memory. */
static Py_ssize_t label_core(const double *B, double level, const int64_t *prev,
                             const uint8_t *mixed, Py_ssize_t nmixed, Py_ssize_t rows,
                             Py_ssize_t cols, int64_t *labels) {
    Py_ssize_t n = rows * cols;
    uint8_t *mask = (uint8_t *)malloc((size_t)(n > 0 ? n : 1));
    int32_t *on = (int32_t *)malloc((size_t)(n > 0 ? n : 1) * sizeof(int32_t));
    if (mask == NULL || on == NULL) {
        free(mask);
        free(on);
        return -1;
    }
    if (prev == NULL) {
        for (Py_ssize_t c = 0; c < n; c++) mask[c] = (uint8_t)(B[c] >= level);
    } else {
        for (Py_ssize_t c = 0; c < n; c++) {
            int m = B[c] >= level;
            if (m) {
                int64_t p = prev[c];
                m = p >= 0 && p < nmixed && mixed[p];
            }
            mask[c] = (uint8_t)m;
        }
    }
    Py_ssize_t non = 0;
    for (Py_ssize_t c = 0; c < n; c++) { /* the set cells, in raster order (no branch) */
        on[non] = (int32_t)c;
        non += mask[c];
    }
    Py_ssize_t count = components(mask, on, non, rows, cols, labels);
    free(on);
    free(mask);
    return count;
}

/* label(b, level, prev, mixed, rows, cols, labels_out) -> count
 * The components of b >= level, restricted to the cells whose prev label is marked in mixed
 * (when prev is not None). */
static PyObject *py_label(PyObject *self, PyObject *args) {
    PyObject *ob, *oprev, *omixed, *olab;
    double level;
    Py_ssize_t rows, cols;
    if (!PyArg_ParseTuple(args, "OdOOnnO", &ob, &level, &oprev, &omixed, &rows, &cols, &olab))
        return NULL;
    Buf b[4];
    memset(b, 0, sizeof(b));
    PyObject *ret = NULL;
    if (get(ob, &b[0], 8, 0, 0, "b") < 0 || get(oprev, &b[1], 8, 0, 1, "prev") < 0 ||
        get(omixed, &b[2], 1, 0, 1, "mixed") < 0 || get(olab, &b[3], 8, 1, 0, "labels") < 0)
        goto done;
    Py_ssize_t n = rows * cols;
    if (NELEM(b[0]) != n || NELEM(b[3]) != n || (b[1].held && NELEM(b[1]) != n)) {
        PyErr_SetString(PyExc_ValueError, "label: grid sizes differ");
        goto done;
    }
    Py_ssize_t count = label_core(
        (const double *)b[0].view.buf, level,
        b[1].held ? (const int64_t *)b[1].view.buf : NULL,
        b[2].held ? (const uint8_t *)b[2].view.buf : NULL, b[2].held ? NELEM(b[2]) : 0, rows,
        cols, (int64_t *)b[3].view.buf);
    if (count < 0) {
        PyErr_NoMemory();
        goto done;
    }
    ret = PyLong_FromSsize_t(count);
done:
    release(b, 4);
    return ret;
}

/* grid(rho, theta, rows, cols, rstep, tstep, target, taps, level,
 *      cell_out, counts_out, b_out, labels_out) -> count
 * rho/theta: the arc points (E*np, robot frame, rho >= 0); cell_out: each point's cell or -1
 * beyond the last rho row; counts_out: votes per cell; b_out: B; labels_out: the components
 * of B >= level. */
static PyObject *py_grid(PyObject *self, PyObject *args) {
    PyObject *orho, *otheta, *otarget, *otaps, *ocell, *ocounts, *ob, *olab;
    Py_ssize_t rows, cols;
    double rstep, tstep, level;
    if (!PyArg_ParseTuple(args, "OOnnddOOdOOOO", &orho, &otheta, &rows, &cols, &rstep, &tstep,
                          &otarget, &otaps, &level, &ocell, &ocounts, &ob, &olab))
        return NULL;
    Buf b[8];
    memset(b, 0, sizeof(b));
    PyObject *ret = NULL;
    if (get(orho, &b[0], 8, 0, 0, "rho") < 0 || get(otheta, &b[1], 8, 0, 0, "theta") < 0 ||
        get(otarget, &b[2], sizeof(Py_ssize_t), 0, 0, "target") < 0 ||
        get(otaps, &b[3], 8, 0, 0, "taps") < 0 || get(ocell, &b[4], 8, 1, 0, "cell") < 0 ||
        get(ocounts, &b[5], 8, 1, 0, "counts") < 0 || get(ob, &b[6], 8, 1, 0, "b") < 0 ||
        get(olab, &b[7], 8, 1, 0, "labels") < 0)
        goto done;
    Py_ssize_t n = rows * cols, npt = NELEM(b[0]), k = NELEM(b[3]);
    if (NELEM(b[1]) != npt || NELEM(b[4]) != npt || NELEM(b[2]) != n * k ||
        NELEM(b[5]) != n || NELEM(b[6]) != n || NELEM(b[7]) != n) {
        PyErr_SetString(PyExc_ValueError, "grid: array sizes differ");
        goto done;
    }
    double *B = (double *)b[6].view.buf;
    grid_core((const double *)b[0].view.buf, (const double *)b[1].view.buf, npt, rows, cols,
              rstep, tstep, (const Py_ssize_t *)b[2].view.buf, (const double *)b[3].view.buf,
              k, (int64_t *)b[4].view.buf, (int64_t *)b[5].view.buf, B);
    Py_ssize_t count = label_core(B, level, NULL, NULL, 0, rows, cols, (int64_t *)b[7].view.buf);
    if (count < 0) {
        PyErr_NoMemory();
        goto done;
    }
    ret = PyLong_FromSsize_t(count);
done:
    release(b, 8);
    return ret;
}

/* ---------------------------------------------------------------- clusters */

/* np.remainder(a + pi, 2 pi) - pi, then w <= -pi -> w + 2 pi (geometry.lines.wrap_angles):
 * numpy's remainder is fmod with the sign of the divisor. */
static double wrap(double a) {
    const double b = 2.0 * M_PI;
    double x = a + M_PI;
    double mod = fmod(x, b);
    if (mod != 0.0) {
        if ((b < 0) != (mod < 0)) mod += b;
    } else {
        mod = copysign(0.0, b);
    }
    double w = mod - M_PI;
    return w <= -M_PI ? w + b : w;
}

/* Line.normalized: rho >= 0 and theta in (-pi, pi] (math.remainder is exact: so is C's) */
static void normalized(double *rho, double *theta) {
    double r = *rho, t = *theta;
    if (r < 0.0) {
        r = -r;
        t = t + M_PI;
    }
    double w = remainder(t, 2.0 * M_PI);
    *rho = r;
    *theta = (w == -M_PI) ? M_PI : w;
}

/* np.maximum: NaN propagates */
static double npmax(double a, double b) {
    if (isnan(a)) return a;
    if (isnan(b)) return b;
    return a >= b ? a : b;
}

/* numpy's pairwise sum of a contiguous float64 array (np.add.reduce, what ndarray.sum()
 * does): blocks of 8 accumulators up to 128 elements, halves beyond. */
static double pairwise(const double *a, Py_ssize_t n) {
    if (n < 8) {
        double r = -0.0;
        for (Py_ssize_t i = 0; i < n; i++) r += a[i];
        return r;
    }
    if (n <= 128) {
        double r[8];
        Py_ssize_t i;
        for (int j = 0; j < 8; j++) r[j] = a[j];
        for (i = 8; i < n - (n % 8); i += 8)
            for (int j = 0; j < 8; j++) r[j] += a[i + j];
        double res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        for (; i < n; i++) res += a[i];
        return res;
    }
    Py_ssize_t n2 = n / 2;
    n2 -= n2 % 8;
    return pairwise(a, n2) + pairwise(a + n2, n - n2);
}

static int cmp_double(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static int cmp_pair(const void *a, const void *b) {
    const int64_t *x = (const int64_t *)a, *y = (const int64_t *)b;
    if (x[0] != y[0]) return (x[0] > y[0]) - (x[0] < y[0]);
    return (x[1] > y[1]) - (x[1] < y[1]);
}

/* The sorted distinct (tx, rx) pairs of m echoes, into pairs (2 m); returns their number. */
static Py_ssize_t distinct_pairs(const int64_t *rows, Py_ssize_t m, const int64_t *tx,
                                 const int64_t *rx, int64_t *pairs) {
    for (Py_ssize_t j = 0; j < m; j++) {
        pairs[2 * j] = tx[rows[j]];
        pairs[2 * j + 1] = rx[rows[j]];
    }
    qsort(pairs, (size_t)m, 2 * sizeof(int64_t), cmp_pair);
    Py_ssize_t u = 0;
    for (Py_ssize_t j = 0; j < m; j++) {
        if (u > 0 && pairs[2 * j] == pairs[2 * (u - 1)] &&
            pairs[2 * j + 1] == pairs[2 * (u - 1) + 1])
            continue;
        pairs[2 * u] = pairs[2 * j];
        pairs[2 * u + 1] = pairs[2 * j + 1];
        u++;
    }
    return u;
}

/* The extreme feet o_y c - o_x s of the (virtual) sensors of m echoes on a line of normal
 * (c, s) (endpoints.perpendicular_feet). */
static void feet_range(const int64_t *rows, Py_ssize_t m, const double *origin, double c,
                       double s, double *t_lo, double *t_hi) {
    double lo = 0.0, hi = 0.0;
    for (Py_ssize_t j = 0; j < m; j++) {
        int64_t e = rows[j];
        double foot = origin[2 * e + 1] * c - origin[2 * e] * s;
        if (j == 0 || foot < lo) lo = foot;
        if (j == 0 || foot > hi) hi = foot;
    }
    *t_lo = lo;
    *t_hi = hi;
}

/* The echoes and arc points of one cycle, as the kernel's steps share them. */
typedef struct {
    Py_ssize_t ne, npoints, npt, ncell, nsens, npath;
    const int64_t *path, *tx, *rx;
    const double *path_m, *origin, *pos;
    const int64_t *cell;                  /* each point's cell or -1 */
    const double *rho, *theta, *sn, *cs;  /* per point */
    const double *wgrid;                  /* B (a point weighs B at its cell), NULL: plain */
    int later;                            /* later echoes: count distinct paths */
} Scene;

/* A candidate cluster: the normalised centre, eq. 4.17's moments; for one to refine its m
 * echoes (rows) and misfits in the found lists at off, else the end points and its npairs
 * distinct (tx, rx) pairs at off. */
typedef struct {
    Py_ssize_t k, m, off, npairs;
    double rho, theta, s_rr, s_rt, s_tt, p1x, p1y, p2x, p2y;
    double tol; /* misfit_tolerance of psc.py */
    int refine;
} Cand;

typedef struct {
    Cand *cand;
    int64_t *mixed; /* 1-based labels of the components of several reflectors */
    int64_t *ia;    /* rows of the candidates to refine, (tx, rx) pairs of the others */
    double *da;     /* misfits of the rows */
    Py_ssize_t ncand, nmixed;
    /* work */
    double *acc, *res, *srt;
    uint8_t *member;
    int64_t *rows;
} Found;

static void found_free(Found *f) {
    free(f->cand);
    free(f->mixed);
    free(f->ia);
    free(f->da);
    free(f->acc);
    free(f->res);
    free(f->srt);
    free(f->member);
    free(f->rows);
    memset(f, 0, sizeof(*f));
}

#define NA 10 /* per component: n, sum w, w rho, w sin, w cos, rho_c, theta_c, s_rr, s_rt, s_tt */

/* _clusters of psc.py for the count components of lab: the sums in point order (the
 * bincounts), the candidates (min_paths distinct paths, two points), their misfits against
 * the tolerance max(max_res, span of the members' feet * tan_a), medians, end points and
 * pairs. 0, or -1 when out of memory. */
static int clusters_core(const Scene *sc, const int64_t *lab, Py_ssize_t count,
                         Py_ssize_t min_paths, double max_res, double tan_a, int refine_on,
                         Found *f) {
    Py_ssize_t ne = sc->ne, npt = sc->npt, npath = sc->npath;
    const int64_t *tx = sc->tx, *rx = sc->rx, *path = sc->path;
    const double *pos = sc->pos, *origin = sc->origin, *path_m = sc->path_m;
    memset(f, 0, sizeof(*f));
    Py_ssize_t width = sc->later ? npath : ne;
    f->cand = (Cand *)malloc((size_t)(count + 1) * sizeof(Cand));
    f->mixed = (int64_t *)malloc((size_t)(count + 1) * sizeof(int64_t));
    f->ia = (int64_t *)malloc((size_t)(2 * npt + 2) * sizeof(int64_t));
    f->da = (double *)malloc((size_t)(npt + 1) * sizeof(double));
    f->acc = (double *)calloc((size_t)(count * NA + 1), sizeof(double));
    f->member = (uint8_t *)calloc((size_t)(count * (ne + (sc->later ? npath : 0)) + 1), 1);
    f->res = (double *)malloc((size_t)(ne + 1) * sizeof(double));
    f->srt = (double *)malloc((size_t)(ne + 1) * sizeof(double));
    f->rows = (int64_t *)malloc((size_t)(ne + 1) * sizeof(int64_t));
    if (f->cand == NULL || f->mixed == NULL || f->ia == NULL || f->da == NULL ||
        f->acc == NULL || f->member == NULL || f->res == NULL || f->srt == NULL ||
        f->rows == NULL)
        return -1;
    if (count == 0) return 0;
    double *acc = f->acc;
    uint8_t *member = f->member;
    for (Py_ssize_t i = 0; i < npt; i++) {
        int64_t c = sc->cell[i];
        if (c < 0 || c >= sc->ncell) continue;
        int64_t k = lab[c];
        if (k <= 0 || k > count) continue;
        double *a = acc + (k - 1) * NA;
        double w = sc->wgrid ? sc->wgrid[c] : 1.0;
        a[0] += 1.0;
        a[1] += w;
        a[2] += w * sc->rho[i];
        a[3] += w * sc->sn[i];
        a[4] += w * sc->cs[i];
        Py_ssize_t e = i / sc->npoints;
        member[(k - 1) * ne + e] = 1;
        if (sc->later) member[count * ne + (k - 1) * npath + path[e]] = 1;
    }
    for (Py_ssize_t k = 0; k < count; k++) {
        double *a = acc + k * NA;
        double wsum = a[1] > 1e-300 ? a[1] : 1e-300; /* np.maximum(., 1e-300) */
        a[5] = a[2] / wsum;
        a[6] = atan2(a[3], a[4]);
    }
    for (Py_ssize_t i = 0; i < npt; i++) {
        int64_t c = sc->cell[i];
        if (c < 0 || c >= sc->ncell) continue;
        int64_t k = lab[c];
        if (k <= 0 || k > count) continue;
        double *a = acc + (k - 1) * NA;
        double dr = sc->rho[i] - a[5];
        double dt = wrap(sc->theta[i] - a[6]);
        a[7] += dr * dr;
        a[8] += dr * dt;
        a[9] += dt * dt;
    }
    double *res = f->res, *srt = f->srt;
    int64_t *rows_buf = f->rows;
    Py_ssize_t used = 0; /* of ia (and da) */
    for (Py_ssize_t k = 0; k < count; k++) {
        double *a = acc + k * NA;
        const uint8_t *mrow = member + k * ne;
        const uint8_t *prow = sc->later ? member + count * ne + k * npath : mrow;
        Py_ssize_t n_paths = 0;
        for (Py_ssize_t j = 0; j < width; j++) n_paths += prow[j];
        if (!(n_paths >= min_paths && a[0] >= 2.0)) continue;
        double n = a[0];
        double dof = n - 1.0 > 1.0 ? n - 1.0 : 1.0;
        double lr = a[5], lt = a[6];
        normalized(&lr, &lt);
        double c = cos(lt), s = sin(lt);
        Py_ssize_t m = 0;
        for (Py_ssize_t e = 0; e < ne; e++)
            if (mrow[e]) rows_buf[m++] = e;
        /* end points: extreme feet of the members' (virtual) sensors; their span is the
         * lever arm of the misfit tolerance (np.maximum(max_res, span * tan_a)) */
        double t_lo, t_hi;
        feet_range(rows_buf, m, origin, c, s, &t_lo, &t_hi);
        double tol = (t_hi - t_lo) * tan_a;
        if (!(tol > max_res)) tol = max_res;
        int over = 0;
        if (max_res > 0.0) {
            double worst = -INFINITY;
            for (Py_ssize_t j = 0; j < m; j++) {
                int64_t e = rows_buf[j];
                double f1x = pos[2 * tx[e]], f1y = pos[2 * tx[e] + 1];
                double f2x = pos[2 * rx[e]], f2y = pos[2 * rx[e] + 1];
                double d1 = 2.0 * ((f1x * c + f1y * s) - lr);
                double h = hypot((f1x - d1 * c) - f2x, (f1y - d1 * s) - f2y);
                res[j] = fabs(h - path_m[e]);
                if (res[j] > worst || j == 0) worst = res[j];
            }
            over = worst > tol;
            if (over) {
                memcpy(srt, res, (size_t)m * sizeof(double));
                qsort(srt, (size_t)m, sizeof(double), cmp_double);
                double median = 0.5 * (srt[(m - 1) / 2] + srt[m / 2]);
                if (median > tol) {
                    f->mixed[f->nmixed++] = k + 1; /* echoes of several reflectors */
                    continue;
                }
            }
        }
        Cand *cd = f->cand + f->ncand++;
        cd->k = k;
        cd->m = m;
        cd->rho = lr;
        cd->theta = lt;
        cd->s_rr = a[7] / dof;
        cd->s_rt = a[8] / dof;
        cd->s_tt = a[9] / dof;
        cd->refine = over && refine_on;
        cd->tol = tol;
        cd->off = used;
        if (cd->refine) {
            memcpy(f->ia + used, rows_buf, (size_t)m * sizeof(int64_t));
            memcpy(f->da + used, res, (size_t)m * sizeof(double));
            cd->npairs = 0;
            cd->p1x = cd->p1y = cd->p2x = cd->p2y = 0.0;
            used += m;
        } else {
            /* end points (t_lo, t_hi above); point_at: (rho c - t s, rho s + t c) */
            cd->p1x = lr * c - t_lo * s;
            cd->p1y = lr * s + t_lo * c;
            cd->p2x = lr * c - t_hi * s;
            cd->p2y = lr * s + t_hi * c;
            cd->npairs = distinct_pairs(rows_buf, m, tx, rx, f->ia + used);
            used += 2 * cd->npairs;
        }
    }
    return 0;
}

/* Check a cycle's arrays (per echo: path, tx, rx, path_m, origin; positions) and fill sc's
 * echo part; -1 with an exception set. */
static int scene_echoes(Scene *sc, Buf *path, Buf *tx, Buf *rx, Buf *path_m, Buf *origin,
                        Buf *pos, const char *who) {
    Py_ssize_t ne = NELEM(*path);
    if (NELEM(*tx) != ne || NELEM(*rx) != ne || NELEM(*path_m) != ne ||
        NELEM(*origin) != 2 * ne) {
        PyErr_Format(PyExc_ValueError, "%s: echo array sizes differ", who);
        return -1;
    }
    sc->ne = ne;
    sc->path = (const int64_t *)path->view.buf;
    sc->tx = (const int64_t *)tx->view.buf;
    sc->rx = (const int64_t *)rx->view.buf;
    sc->path_m = (const double *)path_m->view.buf;
    sc->origin = (const double *)origin->view.buf;
    sc->pos = (const double *)pos->view.buf;
    sc->nsens = NELEM(*pos) / 2;
    sc->npath = 0;
    for (Py_ssize_t e = 0; e < ne; e++) {
        if (sc->tx[e] < 0 || sc->tx[e] >= sc->nsens || sc->rx[e] < 0 ||
            sc->rx[e] >= sc->nsens || sc->path[e] < 0) {
            PyErr_Format(PyExc_ValueError, "%s: sensor or path index out of range", who);
            return -1;
        }
        if (sc->path[e] + 1 > sc->npath) sc->npath = sc->path[e] + 1;
    }
    return 0;
}

static PyObject *pairs_tuple(const int64_t *pairs, Py_ssize_t n) {
    PyObject *pt = PyTuple_New(n);
    if (pt == NULL) return NULL;
    for (Py_ssize_t j = 0; j < n; j++) {
        PyObject *p = Py_BuildValue("(LL)", (long long)pairs[2 * j], (long long)pairs[2 * j + 1]);
        if (p == NULL) {
            Py_DECREF(pt);
            return NULL;
        }
        PyTuple_SET_ITEM(pt, j, p);
    }
    return pt;
}

/* clusters(cell, labels, count, n_points, rho, theta, sin, cos, weight,
 *          path, tx, rx, path_m, origin, positions, later, min_paths, max_residual,
 *          tan_residual, refine)
 *   -> (lines, mixed)
 * cell: each arc point's cell or -1; labels: the component of each cell (0 = none), count of
 * them; rho .. cos: per arc point; weight: B (the point's weight is B at its cell) or None
 * (plain means); path .. origin: per echo; positions: the sensors (N, 2).
 * lines: per accepted candidate in component order, (k, rho, theta, s_rr, s_rt, s_tt,
 *   p1x, p1y, p2x, p2y, pairs, n_rows, rows, res, tol) with k the 0-based component, the
 *   normalised centre, eq. 4.17's moments, the end points, the sorted distinct (tx, rx)
 *   pairs; rows and res (the echoes and their misfits) only for a candidate to refine
 *   (then the end points and pairs are to be recomputed), else None; tol the candidate's
 *   misfit tolerance max(max_residual, span of the feet * tan_residual).
 * mixed: 1-based labels of the components whose median misfit exceeds their tolerance. */
static PyObject *py_clusters(PyObject *self, PyObject *args) {
    PyObject *ocell, *olab, *orho, *otheta, *osin, *ocos, *ow, *opath, *otx, *orx, *opm,
        *oorg, *opos;
    Py_ssize_t count, npoints;
    int later, refine_on;
    Py_ssize_t min_paths;
    double max_res, tan_a;
    if (!PyArg_ParseTuple(args, "OOnnOOOOOOOOOOOpnddp", &ocell, &olab, &count, &npoints, &orho,
                          &otheta, &osin, &ocos, &ow, &opath, &otx, &orx, &opm, &oorg, &opos,
                          &later, &min_paths, &max_res, &tan_a, &refine_on))
        return NULL;
    Buf b[13];
    memset(b, 0, sizeof(b));
    Found f;
    memset(&f, 0, sizeof(f));
    PyObject *ret = NULL, *lines = NULL, *mixed = NULL;
    if (get(ocell, &b[0], 8, 0, 0, "cell") < 0 || get(olab, &b[1], 8, 0, 0, "labels") < 0 ||
        get(orho, &b[2], 8, 0, 0, "rho") < 0 || get(otheta, &b[3], 8, 0, 0, "theta") < 0 ||
        get(osin, &b[4], 8, 0, 0, "sin") < 0 || get(ocos, &b[5], 8, 0, 0, "cos") < 0 ||
        get(ow, &b[6], 8, 0, 1, "weight") < 0 || get(opath, &b[7], 8, 0, 0, "path") < 0 ||
        get(otx, &b[8], 8, 0, 0, "tx") < 0 || get(orx, &b[9], 8, 0, 0, "rx") < 0 ||
        get(opm, &b[10], 8, 0, 0, "path_m") < 0 || get(oorg, &b[11], 8, 0, 0, "origin") < 0 ||
        get(opos, &b[12], 8, 0, 0, "positions") < 0)
        goto done;
    Scene sc;
    if (scene_echoes(&sc, &b[7], &b[8], &b[9], &b[10], &b[11], &b[12], "clusters") < 0)
        goto done;
    Py_ssize_t npt = NELEM(b[0]), ncell = NELEM(b[1]);
    if (NELEM(b[2]) != npt || NELEM(b[3]) != npt || NELEM(b[4]) != npt ||
        NELEM(b[5]) != npt || (b[6].held && NELEM(b[6]) != ncell) || npoints <= 0 ||
        npt != sc.ne * npoints || count < 0) {
        PyErr_SetString(PyExc_ValueError, "clusters: array sizes differ");
        goto done;
    }
    sc.npoints = npoints;
    sc.npt = npt;
    sc.ncell = ncell;
    sc.cell = (const int64_t *)b[0].view.buf;
    sc.rho = (const double *)b[2].view.buf;
    sc.theta = (const double *)b[3].view.buf;
    sc.sn = (const double *)b[4].view.buf;
    sc.cs = (const double *)b[5].view.buf;
    sc.wgrid = b[6].held ? (const double *)b[6].view.buf : NULL;
    sc.later = later;
    if (clusters_core(&sc, (const int64_t *)b[1].view.buf, count, min_paths, max_res, tan_a,
                      refine_on, &f) < 0) {
        PyErr_NoMemory();
        goto done;
    }
    lines = PyList_New(f.ncand);
    mixed = PyList_New(f.nmixed);
    if (lines == NULL || mixed == NULL) goto done;
    for (Py_ssize_t j = 0; j < f.nmixed; j++) {
        PyObject *v = PyLong_FromLongLong(f.mixed[j]);
        if (v == NULL) goto done;
        PyList_SET_ITEM(mixed, j, v);
    }
    for (Py_ssize_t j = 0; j < f.ncand; j++) {
        const Cand *cd = f.cand + j;
        PyObject *item;
        if (cd->refine) {
            PyObject *rl = PyList_New(cd->m), *ql = PyList_New(cd->m);
            if (rl == NULL || ql == NULL) {
                Py_XDECREF(rl);
                Py_XDECREF(ql);
                goto done;
            }
            for (Py_ssize_t i = 0; i < cd->m; i++) {
                PyObject *iv = PyLong_FromLongLong(f.ia[cd->off + i]);
                PyObject *dv = PyFloat_FromDouble(f.da[cd->off + i]);
                if (iv == NULL || dv == NULL) {
                    Py_XDECREF(iv);
                    Py_XDECREF(dv);
                    Py_DECREF(rl);
                    Py_DECREF(ql);
                    goto done;
                }
                PyList_SET_ITEM(rl, i, iv);
                PyList_SET_ITEM(ql, i, dv);
            }
            item = Py_BuildValue("(ndddddddddOnNNd)", cd->k, cd->rho, cd->theta, cd->s_rr,
                                 cd->s_rt, cd->s_tt, 0.0, 0.0, 0.0, 0.0, Py_None, cd->m, rl,
                                 ql, cd->tol);
        } else {
            PyObject *pt = pairs_tuple(f.ia + cd->off, cd->npairs);
            if (pt == NULL) goto done;
            item = Py_BuildValue("(ndddddddddNnOOd)", cd->k, cd->rho, cd->theta, cd->s_rr,
                                 cd->s_rt, cd->s_tt, cd->p1x, cd->p1y, cd->p2x, cd->p2y, pt,
                                 cd->m, Py_None, Py_None, cd->tol);
        }
        if (item == NULL) goto done;
        PyList_SET_ITEM(lines, j, item);
    }
    ret = PyTuple_Pack(2, lines, mixed);
done:
    Py_XDECREF(lines);
    Py_XDECREF(mixed);
    found_free(&f);
    release(b, 13);
    return ret;
}

/* ---------------------------------------------------------------- refinement */

/* Work space of _centre/_refine: n points at most. */
typedef struct {
    int64_t *sel;              /* the component's points */
    double *r, *t, *w, *p, *q; /* gathered rho, theta, weight; products */
    uint8_t *fits;             /* per echo */
    int64_t *rows;             /* per echo */
    double *res;
} Work;

static void work_free(Work *w) {
    free(w->sel);
    free(w->r);
    free(w->t);
    free(w->w);
    free(w->p);
    free(w->q);
    free(w->fits);
    free(w->rows);
    free(w->res);
    memset(w, 0, sizeof(*w));
}

static int work_alloc(Work *w, Py_ssize_t npt, Py_ssize_t ne) {
    size_t n = (size_t)npt + 1, m = (size_t)ne + 1;
    w->sel = (int64_t *)malloc(n * sizeof(int64_t));
    w->r = (double *)malloc(n * sizeof(double));
    w->t = (double *)malloc(n * sizeof(double));
    w->w = (double *)malloc(n * sizeof(double));
    w->p = (double *)malloc(n * sizeof(double));
    w->q = (double *)malloc(n * sizeof(double));
    w->fits = (uint8_t *)malloc(m);
    w->rows = (int64_t *)malloc(m * sizeof(int64_t));
    w->res = (double *)malloc(m * sizeof(double));
    return (w->sel && w->r && w->t && w->w && w->p && w->q && w->fits && w->rows && w->res)
               ? 0 : -1;
}

/* _centre of psc.py: weighted centre (4.15, circular 4.16) and covariance (4.17) of n points
 * (r, t, w), with numpy's pairwise sums of the products; the line normalised. */
static void centre_core(Work *wk, Py_ssize_t n, double *rho, double *theta, double cov[3]) {
    double *r = wk->r, *t = wk->t, *w = wk->w, *p = wk->p, *q = wk->q;
    double ws = pairwise(w, n);
    if (1e-300 > ws) ws = 1e-300; /* max(ws, 1e-300) */
    for (Py_ssize_t i = 0; i < n; i++) p[i] = w[i] * r[i];
    double rc = pairwise(p, n) / ws;
    for (Py_ssize_t i = 0; i < n; i++) p[i] = w[i] * sin(t[i]);
    double sy = pairwise(p, n);
    for (Py_ssize_t i = 0; i < n; i++) p[i] = w[i] * cos(t[i]);
    double tc = atan2(sy, pairwise(p, n));
    /* p = dr, q = dt, then their products */
    for (Py_ssize_t i = 0; i < n; i++) {
        p[i] = r[i] - rc;
        q[i] = wrap(t[i] - tc);
    }
    double dof = (double)(n - 1 > 1 ? n - 1 : 1);
    for (Py_ssize_t i = 0; i < n; i++) w[i] = p[i] * q[i]; /* w is free now */
    double rt = pairwise(w, n);
    for (Py_ssize_t i = 0; i < n; i++) w[i] = p[i] * p[i];
    double rr = pairwise(w, n);
    for (Py_ssize_t i = 0; i < n; i++) w[i] = q[i] * q[i];
    double tt = pairwise(w, n);
    cov[0] = rr / dof;
    cov[1] = rt / dof;
    cov[2] = tt / dof;
    normalized(&rc, &tc);
    *rho = rc;
    *theta = tc;
}

/* _refine of psc.py for candidate cd of component labels lab: the centre again from the
 * points of the echoes that fit the line within max_res (the candidate's tol), up to rounds
 * times. 1 with the line, cov and the
 * fitting echoes (wk->rows, *nrows); 0 when fewer than min_paths echoes fit. */
static int refine_core(const Scene *sc, const int64_t *lab, const Cand *cd, const int64_t *rows0,
                       const double *res0, Py_ssize_t rounds, Py_ssize_t min_paths,
                       double max_res, Work *wk, double *rho, double *theta, double cov[3],
                       Py_ssize_t *nrows) {
    /* the component's points, in point order */
    Py_ssize_t ns = 0;
    for (Py_ssize_t i = 0; i < sc->npt; i++) {
        int64_t c = sc->cell[i];
        if (c >= 0 && c < sc->ncell && lab[c] == cd->k + 1) wk->sel[ns++] = i;
    }
    Py_ssize_t m = cd->m;
    memcpy(wk->rows, rows0, (size_t)m * sizeof(int64_t));
    memcpy(wk->res, res0, (size_t)m * sizeof(double));
    int refined = 0;
    for (Py_ssize_t round = 0; round < rounds; round++) {
        Py_ssize_t n_in = 0;
        for (Py_ssize_t j = 0; j < m; j++) n_in += fabs(wk->res[j]) <= max_res;
        if (n_in == m) break;
        if (n_in < min_paths) return 0;
        memset(wk->fits, 0, (size_t)sc->ne);
        Py_ssize_t u = 0;
        for (Py_ssize_t j = 0; j < m; j++) {
            if (fabs(wk->res[j]) <= max_res) {
                wk->fits[wk->rows[j]] = 1;
                wk->rows[u++] = wk->rows[j];
            }
        }
        m = u;
        Py_ssize_t v = 0;
        for (Py_ssize_t j = 0; j < ns; j++) {
            int64_t i = wk->sel[j];
            if (wk->fits[i / sc->npoints]) wk->sel[v++] = i;
        }
        ns = v;
        for (Py_ssize_t j = 0; j < ns; j++) {
            int64_t i = wk->sel[j];
            wk->r[j] = sc->rho[i];
            wk->t[j] = sc->theta[i];
            wk->w[j] = sc->wgrid ? sc->wgrid[sc->cell[i]] : 1.0;
        }
        centre_core(wk, ns, rho, theta, cov);
        refined = 1;
        /* path_residuals: the mirror construction */
        double c = cos(*theta), s = sin(*theta);
        for (Py_ssize_t j = 0; j < m; j++) {
            int64_t e = wk->rows[j];
            const double *f1 = sc->pos + 2 * sc->tx[e], *f2 = sc->pos + 2 * sc->rx[e];
            double d1 = 2.0 * ((f1[0] * c + f1[1] * s) - *rho);
            wk->res[j] = hypot((f1[0] - d1 * c) - f2[0], (f1[1] - d1 * s) - f2[1]) -
                         sc->path_m[e];
        }
    }
    if (!refined) return 0; /* called only for a cluster with a misfitting echo */
    *nrows = m;
    return 1;
}

/* ---------------------------------------------------------------- member fit */

/* A line of the cycle: (rho, theta) normalised, cov (2 x 2, row major), end points, and its
 * npairs (tx, rx) pairs at poff of the pairs vector. */
typedef struct {
    double rho, theta, cov[4], p1x, p1y, p2x, p2y;
    Py_ssize_t poff, npairs;
} OutLine;

typedef struct {
    Py_ssize_t rounds, min_paths;
    double gate, sigma_m, sigma_rel, prior, reject_k, keep_k2, max_sigma2, max_th, max_rho;
    int cov_fit;
} FitCfg;

/* A member echo of a line: its foci, path and weight 1 / sigma^2. */
typedef struct {
    double x1, y1, x2, y2, m, sig, w, res;
    int64_t e;
} Member;

/* fit_lines' misfit r_i = |tx' - rx| - m_i of a member, and its Jacobian (jr, jt). */
static double misfit(const Member *q, double rho, double c, double s, double *jr, double *jt) {
    double qr = q->x1 * c + q->y1 * s, qi = q->y1 * c - q->x1 * s;
    double d1 = qr - rho;
    double gr = (qr - 2.0 * d1) - (q->x2 * c + q->y2 * s);
    double gi = qi - (q->y2 * c - q->x2 * s);
    double glen = npmax(hypot(gr, gi), 1e-12);
    if (jr != NULL) {
        *jr = 2.0 * gr / glen;
        *jt = -2.0 * (gr * qi + gi * d1) / glen;
    }
    return glen - q->m;
}

/* normal_equations of fit_lines for one line: JtWJ (a, b, d), JtWr (u, v), chi^2, summed in
 * member order from 0 (np.bincount); each member's residual into its res. */
static void normal_eq(Member *mm, Py_ssize_t n, double rho, double th, double th0,
                      double prior, double sums[6]) {
    double c = cos(th), s = sin(th);
    for (int i = 0; i < 6; i++) sums[i] = 0.0;
    for (Py_ssize_t j = 0; j < n; j++) {
        double jr, jt;
        double r = misfit(mm + j, rho, c, s, &jr, &jt);
        double w = mm[j].w, wr = w * jr, wt = w * jt;
        sums[0] += wr * jr;
        sums[1] += wr * jt;
        sums[2] += wt * jt;
        sums[3] += wr * r;
        sums[4] += wt * r;
        sums[5] += w * r * r;
        mm[j].res = r;
    }
    if (prior != 0.0) { /* the centre's theta as a prior (a term of chi^2) */
        sums[2] += prior;
        sums[4] += prior * wrap(th - th0);
    }
}

/* gauss_newton of fit_lines for one line */
static void gauss_newton(Member *mm, Py_ssize_t n, const FitCfg *fc, double th0, double *rho,
                         double *th, int *ok) {
    double sums[6];
    for (Py_ssize_t k = 0; k < fc->rounds; k++) {
        normal_eq(mm, n, *rho, *th, th0, fc->prior, sums);
        double a = sums[0], b = sums[1], d = sums[2], u = sums[3], v = sums[4];
        double det = a * d - b * b;
        *ok = *ok && (det > 1e-9 * npmax(a * d, 1e-300));
        if (*ok) {
            *rho = *rho - (d * u - b * v) / det;
            *th = *th - (a * v - b * u) / det;
        }
    }
}

/* Per line of the fit: the state across the phases. */
typedef struct {
    double rho, th, sums[6];
    Py_ssize_t off, n; /* its members */
    int ok;
} FitLine;

/* fit_lines of psc.py (docs/extraction-psc.md item 14) on nl lines in place: the same steps
 * per line, with the one coupling of the numpy code (a second fit of every line when any
 * line dropped a member). -1 when out of memory. */
static int fit_core(const Scene *sc, OutLine *lines, Py_ssize_t nl, const int64_t *pairs,
                    const FitCfg *fc) {
    if (fc->rounds == 0 || nl == 0 || sc->ne == 0) return 0;
    Py_ssize_t total = 0;
    for (Py_ssize_t i = 0; i < nl; i++) total += lines[i].npairs;
    Member *mm = (Member *)malloc((size_t)(total + 1) * sizeof(Member));
    FitLine *fl = (FitLine *)malloc((size_t)nl * sizeof(FitLine));
    if (mm == NULL || fl == NULL) {
        free(mm);
        free(fl);
        return -1;
    }
    Py_ssize_t need = fc->min_paths > 3 ? fc->min_paths : 3;
    const double *pos = sc->pos;
    Py_ssize_t used = 0;
    int any_drop = 0;
    for (Py_ssize_t i = 0; i < nl; i++) {
        OutLine *ln = lines + i;
        FitLine *f = fl + i;
        double c0 = cos(ln->theta), s0 = sin(ln->theta);
        f->off = used;
        /* one echo per path: the best-fitting echo of each (line, path) within the gate
         * (ties: the first echo) */
        for (Py_ssize_t p = 0; p < ln->npairs; p++) {
            int64_t ptx = pairs[2 * (ln->poff + p)], prx = pairs[2 * (ln->poff + p) + 1];
            double best = INFINITY;
            int64_t arg = -1;
            for (Py_ssize_t e = 0; e < sc->ne; e++) {
                if (sc->tx[e] != ptx || sc->rx[e] != prx) continue;
                Member q = {pos[2 * ptx], pos[2 * ptx + 1], pos[2 * prx], pos[2 * prx + 1],
                            sc->path_m[e], 0.0, 0.0, 0.0, e};
                double r = fabs(misfit(&q, ln->rho, c0, s0, NULL, NULL));
                if (isnan(best)) continue;
                if (isnan(r) || r < best) {
                    best = r;
                    arg = e;
                }
            }
            if (arg < 0 || !(best <= fc->gate)) continue;
            Member *q = mm + used++;
            q->x1 = pos[2 * ptx];
            q->y1 = pos[2 * ptx + 1];
            q->x2 = pos[2 * prx];
            q->y2 = pos[2 * prx + 1];
            q->m = sc->path_m[arg];
            q->sig = fc->sigma_m + fc->sigma_rel * q->m;
            q->w = 1.0 / (q->sig * q->sig);
            q->e = arg;
        }
        f->n = used - f->off;
        f->ok = f->n >= need;
        f->rho = ln->rho;
        f->th = ln->theta;
        gauss_newton(mm + f->off, f->n, fc, ln->theta, &f->rho, &f->th, &f->ok);
        /* members misfitting the fit by more than reject_k sigma (sigma scaled by the line's
         * own s when it exceeds the model) are dropped */
        normal_eq(mm + f->off, f->n, f->rho, f->th, ln->theta, fc->prior, f->sums);
        double dof = (double)(f->n - 2 > 1 ? f->n - 2 : 1);
        double scale = sqrt(npmax(f->sums[5] / dof, 1.0));
        for (Py_ssize_t j = 0; j < f->n; j++) {
            Member *q = mm + f->off + j;
            if (!(fabs(q->res) <= fc->reject_k * q->sig * scale)) any_drop = 1;
        }
    }
    if (any_drop) { /* the fit repeated, every line */
        for (Py_ssize_t i = 0; i < nl; i++) {
            FitLine *f = fl + i;
            double dof = (double)(f->n - 2 > 1 ? f->n - 2 : 1);
            double scale = sqrt(npmax(f->sums[5] / dof, 1.0));
            Py_ssize_t u = 0;
            for (Py_ssize_t j = 0; j < f->n; j++) {
                Member *q = mm + f->off + j;
                if (fabs(q->res) <= fc->reject_k * q->sig * scale) mm[f->off + u++] = *q;
            }
            f->n = u;
            f->ok = f->ok && f->n >= need;
            gauss_newton(mm + f->off, f->n, fc, lines[i].theta, &f->rho, &f->th, &f->ok);
            normal_eq(mm + f->off, f->n, f->rho, f->th, lines[i].theta, fc->prior, f->sums);
        }
    }
    for (Py_ssize_t i = 0; i < nl; i++) {
        OutLine *ln = lines + i;
        FitLine *f = fl + i;
        double a = f->sums[0], b = f->sums[1], d = f->sums[2];
        double dof = (double)(f->n - 2 > 1 ? f->n - 2 : 1);
        double s2 = npmax(f->sums[5] / dof, 1.0);
        double det = f->ok ? a * d - b * b : 1.0;
        double var_th = s2 * a / det; /* C = s^2 (JtWJ)^-1 */
        double rho = f->rho, th = f->th, th0 = ln->theta;
        double dth = wrap(th - th0);
        /* theta within keep_k sigma of the centre's, hardly fixed, or moved too far: the
         * centre's theta, rho alone */
        int same = f->ok && ((dth * dth <= fc->keep_k2 * var_th) || (var_th > fc->max_sigma2) ||
                             (fabs(dth) > fc->max_th));
        if (same) {
            double ss[6];
            th = th0;
            normal_eq(mm + f->off, f->n, rho, th, th0, fc->prior, ss);
            if (ss[0] > 0.0) rho = rho - ss[3] / ss[0];
        }
        if (!(f->ok && fabs(rho - ln->rho) <= fc->max_rho)) continue; /* the centre stays */
        if (rho < 0.0) { /* Line.normalized's (-rho, theta) -> (rho, theta + pi) */
            rho = -rho;
            th = th + M_PI;
        }
        /* end points: extreme feet of the members' (virtual) sensors on the fitted line */
        double c = cos(th), s = sin(th);
        double t_lo = INFINITY, t_hi = -INFINITY;
        for (Py_ssize_t j = 0; j < f->n; j++) {
            int64_t e = mm[f->off + j].e;
            double foot = sc->origin[2 * e + 1] * c - sc->origin[2 * e] * s;
            if (foot < t_lo) t_lo = foot;
            if (foot > t_hi) t_hi = foot;
        }
        normalized(&rho, &th);
        double cl = cos(th), sl = sin(th);
        ln->rho = rho;
        ln->theta = th;
        ln->p1x = rho * cl - t_lo * sl;
        ln->p1y = rho * sl + t_lo * cl;
        ln->p2x = rho * cl - t_hi * sl;
        ln->p2y = rho * sl + t_hi * cl;
        if (fc->cov_fit) {
            double k = s2 / det;
            ln->cov[0] = d * k;
            ln->cov[1] = -b * k;
            ln->cov[2] = -b * k;
            ln->cov[3] = a * k;
        }
    }
    free(mm);
    free(fl);
    return 0;
}

/* ---------------------------------------------------------------- corner phantoms */

/* The rules of sonard.extraction.corners.corner_phantoms (between two lines, and with
 * one_wall the one-wall rule), the same arithmetic, on n lines g = (theta, rho, p1x, p1y,
 * p2x, p2y) each; drop (n, zeroed) marks the phantoms. -1 when out of memory. */
static int corners_core(const double *g, Py_ssize_t n, double radius, double sin_min,
                        double sin_off, int one_wall, uint8_t *drop) {
    double *c = (double *)malloc((size_t)(n + 1) * 4 * sizeof(double));
    if (c == NULL) return -1;
    /* per line: cos, sin, midpoint (0.5 * (p1 + p2)) */
    double *cs = c, *sn = c + n, *mx = c + 2 * n, *my = c + 3 * n;
    for (Py_ssize_t l = 0; l < n; l++) {
        const double *q = g + 6 * l;
        cs[l] = cos(q[0]);
        sn[l] = sin(q[0]);
        mx[l] = 0.5 * (q[2] + q[4]);
        my[l] = 0.5 * (q[3] + q[5]);
    }
#define TH(l) g[6 * (l)]
#define RH(l) g[6 * (l) + 1]
    if (n >= 3) { /* _between_two */
        for (Py_ssize_t i = 0; i < n; i++) {
            for (Py_ssize_t j = i + 1; j < n; j++) {
                double det = sin(TH(j) - TH(i));
                if (!(fabs(det) >= sin_min)) continue;
                double x = (RH(i) * sn[j] - RH(j) * sn[i]) / det;
                double y = (RH(j) * cs[i] - RH(i) * cs[j]) / det;
                for (Py_ssize_t l = 0; l < n; l++) {
                    if (l == i || l == j || drop[l]) continue;
                    double dist = fabs((x * cs[l] + y * sn[l]) - RH(l));
                    int near = hypot(mx[l] - x, my[l] - y) <= 2.0 * radius;
                    int oblique = fabs(sin(TH(l) - TH(i))) >= sin_off &&
                                  fabs(sin(TH(l) - TH(j))) >= sin_off;
                    if (dist <= radius && near && oblique) drop[l] = 1;
                }
            }
        }
    }
    if (one_wall && n >= 2) { /* _one_wall: line i's midpoint against line j */
        for (Py_ssize_t i = 0; i < n; i++) {
            if (drop[i]) continue;
            for (Py_ssize_t j = 0; j < n; j++) {
                if (j == i) continue;
                const double *q = g + 6 * j;
                double dist = fabs((mx[i] * cs[j] + my[i] * sn[j]) - RH(j));
                double t = my[i] * cs[j] - mx[i] * sn[j];
                double t1 = q[3] * cs[j] - q[2] * sn[j];
                double t2 = q[5] * cs[j] - q[4] * sn[j];
                double lo = t1 < t2 ? t1 : t2, hi = t1 > t2 ? t1 : t2;
                int outside = t < lo || t > hi;
                int oblique = fabs(sin(TH(i) - TH(j))) >= sin_off;
                if (dist <= radius && outside && oblique) {
                    drop[i] = 1;
                    break;
                }
            }
        }
    }
#undef TH
#undef RH
    free(c);
    return 0;
}

/* corners(geometry, radius, sin_min_angle, sin_off, one_wall) -> list of bool
 * geometry: (theta, rho, p1x, p1y, p2x, p2y) per line, flat (corners_core). */
static PyObject *py_corners(PyObject *self, PyObject *args) {
    PyObject *og;
    double radius, sin_min, sin_off;
    int one_wall;
    if (!PyArg_ParseTuple(args, "Odddp", &og, &radius, &sin_min, &sin_off, &one_wall))
        return NULL;
    PyObject *seq = PySequence_Fast(og, "corners: geometry must be a sequence");
    if (seq == NULL) return NULL;
    Py_ssize_t len = PySequence_Fast_GET_SIZE(seq);
    if (len % 6 != 0) {
        Py_DECREF(seq);
        PyErr_SetString(PyExc_ValueError, "corners: six numbers per line");
        return NULL;
    }
    Py_ssize_t n = len / 6;
    PyObject *ret = NULL;
    double *g = (double *)malloc((size_t)(len + 1) * sizeof(double));
    uint8_t *drop = (uint8_t *)calloc((size_t)n + 1, 1);
    if (g == NULL || drop == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    PyObject **items = PySequence_Fast_ITEMS(seq);
    for (Py_ssize_t i = 0; i < len; i++) {
        g[i] = PyFloat_AsDouble(items[i]);
        if (g[i] == -1.0 && PyErr_Occurred()) goto done;
    }
    if (corners_core(g, n, radius, sin_min, sin_off, one_wall, drop) < 0) {
        PyErr_NoMemory();
        goto done;
    }
    ret = PyList_New(n);
    if (ret == NULL) goto done;
    for (Py_ssize_t l = 0; l < n; l++) {
        PyObject *v = drop[l] ? Py_True : Py_False;
        Py_INCREF(v);
        PyList_SET_ITEM(ret, l, v);
    }
done:
    free(g);
    free(drop);
    Py_DECREF(seq);
    return ret;
}

/* ---------------------------------------------------------------- arcs */

/* psc.discretise_arcs for every echo (per echo e and point j of its path's table row):
 * a = path_m / 2, b = range_m, r = a b / sqrt((b cos psi)^2 + (a sin psi)^2), the point
 * origin + r (cos phi, sin phi), the tangent's normal gamma = atan2(r sin psi / b^2,
 * r cos psi / a^2) + beta, rho = x cos gamma + y sin gamma (4.1), theta = gamma (+ pi when
 * rho < 0) wrapped, |rho|; and sin theta, cos theta of the wrapped theta. pts may be NULL.
 * The paths are in range (checked by the caller). */
static void arcs_core(const int64_t *path, const double *path_m, const double *range_m,
                      const double *origin, Py_ssize_t ne, const double *cpsi,
                      const double *spsi, const double *dir, const double *beta,
                      Py_ssize_t np_, double *pts, double *rho, double *theta, double *so,
                      double *co) {
    for (Py_ssize_t e = 0; e < ne; e++) {
        int64_t p = path[e];
        double a2 = 0.5 * path_m[e], b2 = range_m[e];
        double ox = origin[2 * e], oy = origin[2 * e + 1], bt = beta[p];
        for (Py_ssize_t j = 0; j < np_; j++) {
            Py_ssize_t q = p * np_ + j, i = e * np_ + j;
            double cp = cpsi[q], sp = spsi[q];
            double u = b2 * cp, v = a2 * sp;
            double r = (a2 * b2) / sqrt(u * u + v * v);
            double x = ox + r * dir[2 * q], y = oy + r * dir[2 * q + 1];
            double gamma = atan2((r * sp) / (b2 * b2), (r * cp) / (a2 * a2)) + bt;
            double h = x * cos(gamma) + y * sin(gamma);
            double t = wrap(h < 0.0 ? gamma + M_PI : gamma);
            if (pts != NULL) {
                pts[2 * i] = x;
                pts[2 * i + 1] = y;
            }
            rho[i] = fabs(h);
            theta[i] = t;
            so[i] = sin(t);
            co[i] = cos(t);
        }
    }
}

/* arcs(path, path_m, range_m, origin, cos_psi, sin_psi, direction, beta, n_points,
 *      pts_out, rho_out, theta_out, sin_out, cos_out) -> None (arcs_core) */
static PyObject *py_arcs(PyObject *self, PyObject *args) {
    PyObject *o[14];
    Py_ssize_t npoints;
    if (!PyArg_ParseTuple(args, "OOOOOOOOnOOOOO", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5],
                          &o[6], &o[7], &npoints, &o[8], &o[9], &o[10], &o[11], &o[12]))
        return NULL;
    Buf b[13];
    memset(b, 0, sizeof(b));
    PyObject *ret = NULL;
    static const char *names[13] = {"path", "path_m", "range_m", "origin", "cos_psi", "sin_psi",
                                    "direction", "beta", "pts", "rho", "theta", "sin", "cos"};
    for (int i = 0; i < 13; i++) {
        if (get(o[i], &b[i], 8, i >= 8, 0, names[i]) < 0) goto done;
    }
    Py_ssize_t ne = NELEM(b[0]), np_ = npoints, npath = NELEM(b[7]);
    if (np_ <= 0 || NELEM(b[1]) != ne || NELEM(b[2]) != ne || NELEM(b[3]) != 2 * ne ||
        NELEM(b[4]) != npath * np_ || NELEM(b[5]) != npath * np_ ||
        NELEM(b[6]) != 2 * npath * np_ || NELEM(b[8]) != 2 * ne * np_ ||
        NELEM(b[9]) != ne * np_ || NELEM(b[10]) != ne * np_ || NELEM(b[11]) != ne * np_ ||
        NELEM(b[12]) != ne * np_) {
        PyErr_SetString(PyExc_ValueError, "arcs: array sizes differ");
        goto done;
    }
    const int64_t *path = (const int64_t *)b[0].view.buf;
    for (Py_ssize_t e = 0; e < ne; e++) {
        if (path[e] < 0 || path[e] >= npath) {
            PyErr_SetString(PyExc_ValueError, "arcs: path index out of range");
            goto done;
        }
    }
    arcs_core(path, (const double *)b[1].view.buf, (const double *)b[2].view.buf,
              (const double *)b[3].view.buf, ne, (const double *)b[4].view.buf,
              (const double *)b[5].view.buf, (const double *)b[6].view.buf,
              (const double *)b[7].view.buf, np_, (double *)b[8].view.buf,
              (double *)b[9].view.buf, (double *)b[10].view.buf, (double *)b[11].view.buf,
              (double *)b[12].view.buf);
    Py_INCREF(Py_None);
    ret = Py_None;
done:
    release(b, 13);
    return ret;
}

/* ---------------------------------------------------------------- the whole chain */

/* Growable arrays of the lines and their pairs. */
typedef struct {
    OutLine *v;
    Py_ssize_t n, cap;
    int64_t *pairs; /* (tx, rx) */
    Py_ssize_t np, pcap;
} Lines;

static OutLine *lines_add(Lines *L, const int64_t *pairs, Py_ssize_t npairs) {
    if (L->n == L->cap) {
        Py_ssize_t cap = L->cap ? 2 * L->cap : 16;
        OutLine *v = (OutLine *)realloc(L->v, (size_t)cap * sizeof(OutLine));
        if (v == NULL) return NULL;
        L->v = v;
        L->cap = cap;
    }
    if (L->np + npairs > L->pcap) {
        Py_ssize_t cap = L->pcap ? 2 * L->pcap : 256;
        while (cap < L->np + npairs) cap *= 2;
        int64_t *p = (int64_t *)realloc(L->pairs, (size_t)cap * 2 * sizeof(int64_t));
        if (p == NULL) return NULL;
        L->pairs = p;
        L->pcap = cap;
    }
    OutLine *ln = L->v + L->n++;
    memcpy(L->pairs + 2 * L->np, pairs, (size_t)npairs * 2 * sizeof(int64_t));
    ln->poff = L->np;
    ln->npairs = npairs;
    L->np += npairs;
    return ln;
}

/* extract(path, tx, rx, path_m, range_m, origin, later, cos_psi, sin_psi, direction, beta,
 *         positions, target, taps, ints, floats) -> list of
 *   (rho, theta, c00, c01, c10, c11, p1x, p1y, p2x, p2y, pairs)
 * extract_psc of one cycle: the arcs, votes, filter, labelling, clusters, refinement and split
 * rounds of _run (keep=False), the member fit (fit_lines), the corner rules and
 * tangent_to_members.
 * ints: n_points, rows, cols, split_rounds, refine_rounds, min_paths, fit_rounds, occupancy,
 *   centre, cov_fit, corner_one_wall;
 * floats: rho_step, theta_step, threshold, split_factor, max_residual, tan_residual (tan of
 *   max_residual_deg, 0 = off), fit_gate, fit_sigma,
 *   fit_sigma_rel, fit_prior (sigma^-2, 0 = none), fit_reject_k, fit_keep_k^2,
 *   fit_max_sigma^2 (rad^2), fit_max (rad), fit_max_rho, corner_radius, sin of the corner
 *   angle, sin of the phantom's obliquity. */
static PyObject *py_extract(PyObject *self, PyObject *args) {
    PyObject *o[14], *oints, *ofl;
    int later;
    if (!PyArg_ParseTuple(args, "OOOOOOpOOOOOOOO!O!", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5],
                          &later, &o[6], &o[7], &o[8], &o[9], &o[10], &o[11], &o[12],
                          &PyTuple_Type, &oints, &PyTuple_Type, &ofl))
        return NULL;
    Py_ssize_t npoints, rows, cols, split_rounds, refine_rounds;
    int occupancy, centre, one_wall;
    FitCfg fc;
    double rstep, tstep, level, split_factor, max_res, tan_a, corner_radius, sin_corner,
        sin_off;
    if (!PyArg_ParseTuple(oints, "nnnnnnnpppp", &npoints, &rows, &cols, &split_rounds,
                          &refine_rounds, &fc.min_paths, &fc.rounds, &occupancy, &centre,
                          &fc.cov_fit, &one_wall) ||
        !PyArg_ParseTuple(ofl, "dddddddddddddddddd", &rstep, &tstep, &level, &split_factor,
                          &max_res, &tan_a, &fc.gate, &fc.sigma_m, &fc.sigma_rel, &fc.prior,
                          &fc.reject_k, &fc.keep_k2, &fc.max_sigma2, &fc.max_th, &fc.max_rho,
                          &corner_radius, &sin_corner, &sin_off))
        return NULL;
    Buf b[13];
    memset(b, 0, sizeof(b));
    static const char *names[13] = {"path", "tx", "rx", "path_m", "range_m", "origin",
                                    "cos_psi", "sin_psi", "direction", "beta", "positions",
                                    "target", "taps"};
    Scene sc;
    Work wk;
    Found f;
    Lines L;
    memset(&wk, 0, sizeof(wk));
    memset(&f, 0, sizeof(f));
    memset(&L, 0, sizeof(L));
    PyObject *ret = NULL;
    double *fbuf = NULL, *g = NULL;
    int64_t *ibuf = NULL;
    uint8_t *flags = NULL, *drop = NULL;
    for (int i = 0; i < 13; i++) {
        Py_ssize_t item = i == 11 ? (Py_ssize_t)sizeof(Py_ssize_t) : 8;
        if (get(o[i], &b[i], item, 0, 0, names[i]) < 0) goto done;
    }
    if (scene_echoes(&sc, &b[0], &b[1], &b[2], &b[3], &b[5], &b[10], "extract") < 0) goto done;
    Py_ssize_t ne = sc.ne, npath = NELEM(b[9]), n = rows * cols, k = NELEM(b[12]);
    if (npoints <= 0 || rows <= 0 || cols <= 0 || NELEM(b[4]) != ne ||
        NELEM(b[6]) != npath * npoints || NELEM(b[7]) != npath * npoints ||
        NELEM(b[8]) != 2 * npath * npoints || NELEM(b[11]) != n * k || sc.npath > npath) {
        PyErr_SetString(PyExc_ValueError, "extract: array sizes differ");
        goto done;
    }
    Py_ssize_t npt = ne * npoints;
    /* per point: rho, theta, sin, cos; per cell: B. cell per point; counts, two label grids */
    fbuf = (double *)malloc((size_t)(4 * npt + n + 1) * sizeof(double));
    ibuf = (int64_t *)malloc((size_t)(npt + 3 * n + 1) * sizeof(int64_t));
    if (fbuf == NULL || ibuf == NULL || work_alloc(&wk, npt, ne) < 0) {
        PyErr_NoMemory();
        goto done;
    }
    double *rho = fbuf, *theta = fbuf + npt, *sn = fbuf + 2 * npt, *cs = fbuf + 3 * npt;
    double *B = fbuf + 4 * npt;
    int64_t *cell = ibuf, *counts = ibuf + npt, *raster = ibuf + npt + n;
    int64_t *nxt = ibuf + npt + 2 * n;
    arcs_core(sc.path, sc.path_m, (const double *)b[4].view.buf, sc.origin, ne,
              (const double *)b[6].view.buf, (const double *)b[7].view.buf,
              (const double *)b[8].view.buf, (const double *)b[9].view.buf, npoints, NULL,
              rho, theta, sn, cs);
    grid_core(rho, theta, npt, rows, cols, rstep, tstep, (const Py_ssize_t *)b[11].view.buf,
              (const double *)b[12].view.buf, k, cell, counts, B);
    Py_ssize_t count = label_core(B, level, NULL, NULL, 0, rows, cols, raster);
    if (count < 0) {
        PyErr_NoMemory();
        goto done;
    }
    sc.npoints = npoints;
    sc.npt = npt;
    sc.ncell = n;
    sc.cell = cell;
    sc.rho = rho;
    sc.theta = theta;
    sc.sn = sn;
    sc.cs = cs;
    sc.wgrid = occupancy ? B : NULL;
    sc.later = later;
    int refine_on = refine_rounds > 0 && max_res > 0.0;
    for (Py_ssize_t round = 0; round <= split_rounds && count > 0; round++) {
        if (clusters_core(&sc, raster, count, fc.min_paths, max_res, tan_a, refine_on, &f) <
            0) {
            PyErr_NoMemory();
            goto done;
        }
        for (Py_ssize_t j = 0; j < f.ncand; j++) {
            const Cand *cd = f.cand + j;
            OutLine *ln;
            double cov[3], n_rows;
            if (cd->refine) {
                double lr, lt;
                Py_ssize_t nr;
                if (!refine_core(&sc, raster, cd, f.ia + cd->off, f.da + cd->off,
                                 refine_rounds, fc.min_paths, cd->tol, &wk, &lr, &lt, cov,
                                 &nr))
                    continue; /* fewer than min_paths echoes fit the line: no line */
                double c = cos(lt), s = sin(lt), t_lo, t_hi;
                feet_range(wk.rows, nr, sc.origin, c, s, &t_lo, &t_hi);
                /* wk.rows' pairs into f.ia past the candidates (ia holds 2 npt + 2) */
                int64_t *tmp = (int64_t *)malloc((size_t)(2 * nr + 2) * sizeof(int64_t));
                if (tmp == NULL) {
                    PyErr_NoMemory();
                    goto done;
                }
                Py_ssize_t np_ = distinct_pairs(wk.rows, nr, sc.tx, sc.rx, tmp);
                ln = lines_add(&L, tmp, np_);
                free(tmp);
                if (ln == NULL) {
                    PyErr_NoMemory();
                    goto done;
                }
                ln->rho = lr;
                ln->theta = lt;
                ln->p1x = lr * c - t_lo * s;
                ln->p1y = lr * s + t_lo * c;
                ln->p2x = lr * c - t_hi * s;
                ln->p2y = lr * s + t_hi * c;
                n_rows = (double)nr;
            } else {
                ln = lines_add(&L, f.ia + cd->off, cd->npairs);
                if (ln == NULL) {
                    PyErr_NoMemory();
                    goto done;
                }
                ln->rho = cd->rho;
                ln->theta = cd->theta;
                ln->p1x = cd->p1x;
                ln->p1y = cd->p1y;
                ln->p2x = cd->p2x;
                ln->p2y = cd->p2y;
                cov[0] = cd->s_rr;
                cov[1] = cd->s_rt;
                cov[2] = cd->s_tt;
                n_rows = (double)cd->m;
            }
            if (centre) { /* the centre of the cluster: as many readings as echoes */
                for (int i = 0; i < 3; i++) cov[i] = cov[i] / n_rows;
            }
            ln->cov[0] = cov[0];
            ln->cov[1] = cov[1];
            ln->cov[2] = cov[1];
            ln->cov[3] = cov[2];
        }
        if (f.nmixed == 0 || round == split_rounds) break;
        /* a blob of several reflectors: look again at its cells above a higher level */
        level *= split_factor;
        flags = (uint8_t *)calloc((size_t)count + 1, 1);
        if (flags == NULL) {
            PyErr_NoMemory();
            goto done;
        }
        for (Py_ssize_t j = 0; j < f.nmixed; j++) flags[f.mixed[j]] = 1;
        count = label_core(B, level, raster, flags, count + 1, rows, cols, nxt);
        free(flags);
        flags = NULL;
        if (count < 0) {
            PyErr_NoMemory();
            goto done;
        }
        int64_t *swap = raster;
        raster = nxt;
        nxt = swap;
        found_free(&f);
    }
    if (fit_core(&sc, L.v, L.n, L.pairs, &fc) < 0) {
        PyErr_NoMemory();
        goto done;
    }
    drop = (uint8_t *)calloc((size_t)L.n + 1, 1);
    g = (double *)malloc((size_t)(6 * L.n + 1) * sizeof(double));
    if (drop == NULL || g == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    if (corner_radius > 0.0) {
        for (Py_ssize_t i = 0; i < L.n; i++) {
            const OutLine *ln = L.v + i;
            double *q = g + 6 * i;
            q[0] = ln->theta;
            q[1] = ln->rho;
            q[2] = ln->p1x;
            q[3] = ln->p1y;
            q[4] = ln->p2x;
            q[5] = ln->p2y;
        }
        if (corners_core(g, L.n, corner_radius, sin_corner, sin_off, one_wall, drop) < 0) {
            PyErr_NoMemory();
            goto done;
        }
    }
    if (max_res > 0.0) {
        /* tangent_to_members of psc.py: a line needs min_paths of its paths with an echo
         * misfitting it by at most its tolerance max(max_res, segment length * tan_a) */
        for (Py_ssize_t i = 0; i < L.n; i++) {
            if (drop[i]) continue;
            const OutLine *ln = L.v + i;
            double c = cos(ln->theta), s = sin(ln->theta);
            double tol = hypot(ln->p2x - ln->p1x, ln->p2y - ln->p1y) * tan_a;
            if (!(tol > max_res)) tol = max_res;
            const int64_t *pp = L.pairs + 2 * ln->poff;
            Py_ssize_t fits = 0;
            for (Py_ssize_t j = 0; j < ln->npairs; j++) {
                double best = INFINITY;
                for (Py_ssize_t e = 0; e < sc.ne; e++) {
                    if (sc.tx[e] != pp[2 * j] || sc.rx[e] != pp[2 * j + 1]) continue;
                    const double *f1 = sc.pos + 2 * sc.tx[e], *f2 = sc.pos + 2 * sc.rx[e];
                    double d1 = 2.0 * ((f1[0] * c + f1[1] * s) - ln->rho);
                    double r = fabs(hypot((f1[0] - d1 * c) - f2[0], (f1[1] - d1 * s) - f2[1]) -
                                    sc.path_m[e]);
                    if (r < best) best = r;
                }
                fits += best <= tol;
            }
            if (fits < fc.min_paths) drop[i] = 1;
        }
    }
    PyObject *out = PyList_New(0);
    if (out == NULL) goto done;
    for (Py_ssize_t i = 0; i < L.n; i++) {
        if (drop[i]) continue;
        const OutLine *ln = L.v + i;
        PyObject *pt = pairs_tuple(L.pairs + 2 * ln->poff, ln->npairs);
        PyObject *item = pt == NULL ? NULL
            : Py_BuildValue("(ddddddddddN)", ln->rho, ln->theta, ln->cov[0], ln->cov[1],
                            ln->cov[2], ln->cov[3], ln->p1x, ln->p1y, ln->p2x, ln->p2y, pt);
        if (item == NULL || PyList_Append(out, item) < 0) {
            Py_XDECREF(item);
            Py_DECREF(out);
            goto done;
        }
        Py_DECREF(item);
    }
    ret = out;
done:
    free(fbuf);
    free(ibuf);
    free(flags);
    free(drop);
    free(g);
    free(L.v);
    free(L.pairs);
    work_free(&wk);
    found_free(&f);
    release(b, 13);
    return ret;
}

/* ---------------------------------------------------------------- TR windows */

/* np.minimum: NaN propagates */
static double npmin(double a, double b) {
    if (isnan(a)) return a;
    if (isnan(b)) return b;
    return a <= b ? a : b;
}

/* tr._valid for one window: validity (a) RMSE, (b) the perpendicular in every domain within
 * tol (lo, hi unwrapped about their middle), rho >= 0, finite, rmin > 0 */
static int tr_valid(double theta, double rho, double sse, double nn, double lo, double hi,
                    double rmin, double rmse_max, double tol) {
    double ref = 0.5 * (lo + hi);
    double tu = ref + wrap(theta - ref);
    int in_dom = (tu >= lo - tol) && (tu <= hi + tol);
    int rmse_ok = sqrt(sse / nn) < rmse_max;
    return isfinite(theta) && isfinite(rho) && in_dom && rmse_ok && (rho >= 0.0) &&
           (rmin > 0.0);
}

/* tr._min_near for one window: theta of the local minimum of F nearest [lo, hi] (grid of
 * 13, then 4 clipped Newton steps), wrapped */
static double tr_min_near(double a, double b, double d, double gx, double gy, double lo,
                          double hi, double widen, const double *grid) {
    double lo_w = lo - widen, hi_w = npmax(hi, lo) + widen;
    double span = hi_w - lo_w;
    double best = 0.0, t = 0.0;
    int have = 0;
    for (int j = 0; j < 13; j++) {
        double th = lo_w + span * grid[j];
        double c = cos(th), s = sin(th);
        double f = ((a * c) * c + ((2.0 * b) * c) * s + (d * s) * s) +
                   2.0 * (gx * c + gy * s);
        /* np.argmin: the first least value, or the first NaN */
        if (isnan(f)) {
            t = th;
            break;
        }
        if (!have || f < best) {
            best = f;
            t = th;
            have = 1;
        }
    }
    double step_max = span / 12.0;
    for (int it = 0; it < 4; it++) {
        double c = cos(t), s = sin(t);
        double c2 = c * c - s * s, s2 = (2.0 * s) * c;
        double f1 = ((-(a - d)) * s2 + (2.0 * b) * c2 - (2.0 * gx) * s) + (2.0 * gy) * c;
        double f2 = (((-2.0 * (a - d)) * c2 - (4.0 * b) * s2) - (2.0 * gx) * c) -
                    (2.0 * gy) * s;
        double step = f2 > 0.0 ? (-f1) / f2 : 0.0;
        t = t + npmin(npmax(step, -step_max), step_max);
    }
    return wrap(t);
}

/* The prefix sums of the circle columns 1, x, y, x², xy, y², r, rx, ry, r² (sequential, as
 * np.cumsum): pref (ne + 1) x 10, row 0 zero. */
static void tr_prefix(const double *c, const double *r, Py_ssize_t ne, double *pref) {
    for (int j = 0; j < 10; j++) pref[j] = 0.0;
    for (Py_ssize_t i = 0; i < ne; i++) {
        double x = c[2 * i], y = c[2 * i + 1], ri = r[i];
        double col[10] = {1.0, x, y, x * x, x * y, y * y, ri, ri * x, ri * y, ri * ri};
        const double *p = pref + 10 * i;
        double *q = pref + 10 * (i + 1);
        for (int j = 0; j < 10; j++) q[j] = p[j] + col[j];
    }
}

typedef struct {
    double rmse_max, tol, widen;
    int valid_side;
    const double *grid;
} TRCfg;

typedef struct {
    double rho, theta, sse, sums[6]; /* sums: n, Σx, Σy, a, b, d */
    int valid;
} TRFit;

/* One window [start, start + length) of tr.fit_windows with the exact solver
 * (tr._exact_batch), operation for operation: the window sums from the prefix sums, the
 * eigenbasis of S, Newton on the quartic's largest root, both candidates, validity, the
 * valid-side minimum (valid_side) and the half-plane check of an unsure window. */
static void tr_fit_one(const double *pref, const double *c, int64_t start, int64_t length,
                       double lo, double hi, double rmin, const TRCfg *tc, TRFit *out) {
    const double rmse_max = tc->rmse_max, tol = tc->tol;
    const double *p1 = pref + 10 * (start + length), *p0 = pref + 10 * start;
    double nn = p1[0] - p0[0], sx = p1[1] - p0[1], sy = p1[2] - p0[2];
    double sxx = p1[3] - p0[3], sxy = p1[4] - p0[4], syy = p1[5] - p0[5];
    double sr = p1[6] - p0[6], srx = p1[7] - p0[7], sry = p1[8] - p0[8];
    double srr = p1[9] - p0[9];
    double mx = sx / nn, my = sy / nn, mr = sr / nn;
    double a = sxx - sx * mx, bb = sxy - sx * my, d = syy - sy * my;
    double gx = srx - sr * mx, gy = sry - sr * my;
    double q = npmax(srr - sr * mr, 0.0);
    double rad = hypot(0.5 * (a - d), bb);
    double e1 = 0.5 * (a + d) - rad, e2 = 0.5 * (a + d) + rad, delta = 2.0 * rad;
    double phi = 0.5 * atan2(2.0 * bb, a - d);
    double cp = cos(phi), sp = sin(phi);
    double h1 = (-sp) * gx + cp * gy, h2 = cp * gx + sp * gy;
    /* _exact_batch */
    double hn = hypot(h1, h2);
    double scale = npmax(hn + e2, 1e-300);
    double lo_mu = npmax(npmax(fabs(h1), fabs(h2) - delta), 1e-15 * scale);
    double mu = lo_mu, hi_mu = npmax(hn, lo_mu);
    double h1s = h1 * h1, h2s = h2 * h2;
    for (int it = 0; it < 8; it++) {
        double s1 = h1s / (mu * mu);
        double md = mu + delta;
        double s2 = h2s / (md * md);
        double nrm = sqrt(s1 + s2);
        double psi = 1.0 / nrm - 1.0;
        double dpsi = (s1 / mu + s2 / md) / ((nrm * nrm) * nrm);
        double step = dpsi > 0.0 ? (-psi) / dpsi : 0.0;
        mu = npmin(npmax(mu + step, lo_mu), hi_mu);
    }
    int hard = (fabs(h1) <= 1e-10 * scale) && (fabs(h2) <= delta);
    double n1 = (-h1) / mu, n2 = (-h2) / (mu + delta);
    double norm = hypot(n1, n2);
    n1 = n1 / norm;
    n2 = n2 / norm;
    double n2h = delta > 0.0 ? (-h2) / delta : 0.0;
    double n1h = sqrt(npmax(1.0 - n2h * n2h, 0.0));
    double n1a = hard ? n1h : n1, n2a = hard ? n2h : n2, n1b = hard ? -n1h : n1;
    double n2b = n2a;
    double nxa = (-sp) * n1a + cp * n2a, nya = cp * n1a + sp * n2a;
    double nxb = (-sp) * n1b + cp * n2b, nyb = cp * n1b + sp * n2b;
    double fa = npmax(((e1 * (n1a * n1a) + e2 * (n2a * n2a)) +
                       2.0 * (h1 * n1a + h2 * n2a)) + q, 0.0);
    double fb = npmax(((e1 * (n1b * n1b) + e2 * (n2b * n2b)) +
                       2.0 * (h1 * n1b + h2 * n2b)) + q, 0.0);
    double rho_a = (nxa * mx + nya * my) + mr, rho_b = (nxb * mx + nyb * my) + mr;
    double th_a = atan2(nya, nxa), th_b = atan2(nyb, nxb);
    int ok_a = tr_valid(th_a, rho_a, fa, nn, lo, hi, rmin, rmse_max, tol);
    int ok_b = tr_valid(th_b, rho_b, fb, nn, lo, hi, rmin, rmse_max, tol);
    int use_b = (ok_b && !ok_a) || ((ok_a == ok_b) && (fb < fa));
    double theta = use_b ? th_b : th_a, rho = use_b ? rho_b : rho_a;
    double sse = use_b ? fb : fa;
    int valid = use_b ? ok_b : ok_a;
    if (tc->valid_side && !valid && (sqrt(sse / nn) < rmse_max) && (rmin > 0.0)) {
        double thc = tr_min_near(a, bb, d, gx, gy, lo, hi, tc->widen, tc->grid);
        double cc = cos(thc), sc = sin(thc);
        double fc = npmax(((((a * cc) * cc + ((2.0 * bb) * cc) * sc) + (d * sc) * sc) +
                           2.0 * (gx * cc + gy * sc)) + q, 0.0);
        double rho_c = (cc * mx + sc * my) + mr;
        if (tr_valid(thc, rho_c, fc, nn, lo, hi, rmin, rmse_max, tol)) {
            theta = thc;
            rho = rho_c;
            sse = fc;
            valid = 1;
        }
    }
    /* half-plane n.c_i < rho of every member unless min r_i > sqrt(F) implies it */
    if (valid && !(rmin > sqrt(sse))) {
        double ct = cos(theta), st = sin(theta);
        for (int64_t i = start; i < start + length; i++) {
            double fitted = rho - (c[2 * i] * ct + c[2 * i + 1] * st);
            if (!(fitted > 0.0)) {
                valid = 0;
                break;
            }
        }
    }
    out->rho = rho;
    out->theta = theta;
    out->sse = sse;
    out->valid = valid;
    out->sums[0] = nn;
    out->sums[1] = sx;
    out->sums[2] = sy;
    out->sums[3] = a;
    out->sums[4] = bb;
    out->sums[5] = d;
}

/* tr.fit_windows with the exact solver: every window through tr_fit_one. */
static PyObject *py_tr_fit(PyObject *self, PyObject *args) {
    PyObject *oc, *orad, *ost, *oln, *olo, *ohi, *ormin, *ogrid, *orho, *oth, *osse, *ova,
        *osums;
    TRCfg tc;
    if (!PyArg_ParseTuple(args, "OOOOOOOOdddpOOOOO", &oc, &orad, &ost, &oln, &olo, &ohi,
                          &ormin, &ogrid, &tc.rmse_max, &tc.tol, &tc.widen, &tc.valid_side,
                          &orho, &oth, &osse, &ova, &osums))
        return NULL;
    Buf b[13];
    memset(b, 0, sizeof(b));
    PyObject *ret = NULL;
    double *pref = NULL;
    if (get(orad, &b[1], 8, 0, 0, "radii") < 0) goto done;
    Py_ssize_t ne = NELEM(b[1]);
    if (get_buffer(oc, &b[0], 8, 2 * ne, 0, 0, "centres") < 0) goto done;
    if (get(ost, &b[2], 8, 0, 0, "start") < 0) goto done;
    Py_ssize_t nk = NELEM(b[2]);
    if (get_buffer(oln, &b[3], 8, nk, 0, 0, "length") < 0 ||
        get_buffer(olo, &b[4], 8, nk, 0, 0, "lo") < 0 ||
        get_buffer(ohi, &b[5], 8, nk, 0, 0, "hi") < 0 ||
        get_buffer(ormin, &b[6], 8, nk, 0, 0, "rmin") < 0 ||
        get_buffer(ogrid, &b[7], 8, 13, 0, 0, "grid") < 0 ||
        get_buffer(orho, &b[8], 8, nk, 1, 0, "rho_out") < 0 ||
        get_buffer(oth, &b[9], 8, nk, 1, 0, "theta_out") < 0 ||
        get_buffer(osse, &b[10], 8, nk, 1, 0, "sse_out") < 0 ||
        get_buffer(ova, &b[11], 1, nk, 1, 0, "valid_out") < 0 ||
        get_buffer(osums, &b[12], 8, 6 * nk, 1, 0, "sums_out") < 0)
        goto done;
    const double *c = (const double *)b[0].view.buf, *r = (const double *)b[1].view.buf;
    const int64_t *start = (const int64_t *)b[2].view.buf;
    const int64_t *length = (const int64_t *)b[3].view.buf;
    const double *lo = (const double *)b[4].view.buf, *hi = (const double *)b[5].view.buf;
    const double *rmin = (const double *)b[6].view.buf;
    tc.grid = (const double *)b[7].view.buf;
    double *rho_o = (double *)b[8].view.buf, *th_o = (double *)b[9].view.buf;
    double *sse_o = (double *)b[10].view.buf, *sums_o = (double *)b[12].view.buf;
    uint8_t *va_o = (uint8_t *)b[11].view.buf;
    for (Py_ssize_t k = 0; k < nk; k++) {
        if (start[k] < 0 || length[k] < 1 || start[k] + length[k] > ne) {
            PyErr_SetString(PyExc_IndexError, "tr_fit: window beyond the list");
            goto done;
        }
    }
    pref = (double *)malloc((size_t)(ne + 1) * 10 * sizeof(double));
    if (pref == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    tr_prefix(c, r, ne, pref);
    for (Py_ssize_t k = 0; k < nk; k++) {
        TRFit f;
        tr_fit_one(pref, c, start[k], length[k], lo[k], hi[k], rmin[k], &tc, &f);
        rho_o[k] = f.rho;
        th_o[k] = f.theta;
        sse_o[k] = f.sse;
        va_o[k] = (uint8_t)f.valid;
        memcpy(sums_o + 6 * k, f.sums, sizeof(f.sums));
    }
    Py_INCREF(Py_None);
    ret = Py_None;
done:
    free(pref);
    release(b, 13);
    return ret;
}

/* ---------------------------------------------------------------- TR list */

/* np.searchsorted(a, v, side="left") of a sorted int64 array: the first i with a[i] >= v */
static Py_ssize_t ss_left(const int64_t *a, Py_ssize_t n, int64_t v) {
    Py_ssize_t lo = 0, hi = n;
    while (lo < hi) {
        Py_ssize_t mid = lo + (hi - lo) / 2;
        if (a[mid] < v)
            lo = mid + 1;
        else
            hi = mid;
    }
    return lo;
}

/* np.searchsorted(a, v, side="right") of a sorted float64 array: the first i with a[i] > v */
static Py_ssize_t ss_right(const double *a, Py_ssize_t n, double v) {
    Py_ssize_t lo = 0, hi = n;
    while (lo < hi) {
        Py_ssize_t mid = lo + (hi - lo) / 2;
        if (a[mid] <= v)
            lo = mid + 1;
        else
            hi = mid;
    }
    return lo;
}

/* tr._axis_key of one axis: np.round(np.mod(axis + pi, 2 pi), 9) (numpy's round: rint of
 * the product by 1e9, divided by 1e9; its mod: fmod with the divisor's sign), 0 from the
 * rounded 2 pi (two_pi_9 = round(2 pi, 9)) on, minus pi */
static double tr_axis_key(double axis, double two_pi_9) {
    const double b = 2.0 * M_PI;
    double mod = fmod(axis + M_PI, b);
    if (mod != 0.0) {
        if ((b < 0) != (mod < 0)) mod += b;
    } else {
        mod = copysign(0.0, b);
    }
    double r = rint(mod * 1e9) / 1e9;
    return (r >= two_pi_9 ? 0.0 : r) - M_PI;
}

/* the sort key of a reading of the list: np.lexsort((path, pair, -half_width, axis)), stable
 * (the position among the readings breaks ties, as lexsort keeps their order) */
typedef struct {
    double ax, neg_hw;
    int64_t pair, path, pos;
} TRKey;

static int cmp_trkey(const void *pa, const void *pb) {
    const TRKey *x = (const TRKey *)pa, *y = (const TRKey *)pb;
    if (x->ax != y->ax) return x->ax < y->ax ? -1 : 1;
    if (x->neg_hw != y->neg_hw) return x->neg_hw < y->neg_hw ? -1 : 1;
    if (x->pair != y->pair) return x->pair < y->pair ? -1 : 1;
    if (x->path != y->path) return x->path < y->path ? -1 : 1;
    return (x->pos > y->pos) - (x->pos < y->pos);
}

/* an element of the search: (position in the list, length in units) */
typedef struct {
    int64_t s, len;
} TREl;

static int cmp_trel(const void *pa, const void *pb) {
    const TREl *x = (const TREl *)pa, *y = (const TREl *)pb;
    if (x->s != y->s) return x->s < y->s ? -1 : 1;
    return (x->len > y->len) - (x->len < y->len);
}

typedef struct {
    const int64_t *grow, *l0;
    int64_t nu;
} TRScan;

/* tr._extract_rows' scan: valid elements in the list positions [lo, hi), appended to out */
static Py_ssize_t tr_scan(const TRScan *sc, int64_t lo, int64_t hi, TREl *out) {
    Py_ssize_t n = 0;
    int64_t i = lo;
    while (i < hi) {
        int64_t u = i % sc->nu;
        int64_t g = sc->grow[u] < hi - i ? sc->grow[u] : hi - i;
        if (g >= sc->l0[u] && g > 0) {
            out[n].s = i;
            out[n].len = g;
            n++;
            i += g;
        } else {
            i += 1;
        }
    }
    return n;
}

/* tr._merge_wrap: middle + new (starts modulo nu), sorted; into out, returns the count */
static Py_ssize_t tr_merge_wrap(const TREl *middle, Py_ssize_t nm, const TREl *nw,
                                Py_ssize_t nn, int64_t nu, TREl *out) {
    Py_ssize_t n = 0;
    for (Py_ssize_t k = 0; k < nm; k++) out[n++] = middle[k];
    for (Py_ssize_t k = 0; k < nn; k++) {
        out[n].s = nw[k].s % nu;
        out[n].len = nw[k].len;
        n++;
    }
    qsort(out, (size_t)n, sizeof(TREl), cmp_trel);
    return n;
}

/* tr_rows(tx, rx, path, range_m, origin, half_width, axis, use, ints, floats, grid)
 *   -> None | [(rows, rho, theta, c_rr, c_rt, c_tt, p1x, p1y, p2x, p2y, paths, refit, rho0,
 *               theta0, sse0), ...]
 * tr._extract_rows_numpy, the numpy code's operations in order: the reciprocity check
 * (tr.reciprocal), the list in ascending axis key (tr._axis_key of the echoes' axes), its units (sensors or paths), over the
 * doubled list of a closed ring the units' domains and least radii, the initial window of
 * every start (min_window readings, min_sensors sensors), the running domain intersection
 * (tr._running), the window fits (tr_fit_one; a start's lengths are fitted up to its first
 * invalid window: the numpy code fits them all, a window's fit depends on no other), the
 * search with the data fusion across the list's end (tr._fuse, tr._merge_wrap), and per
 * element the normalised line (Line.normalized), its covariance (tr.covariance), end points
 * (endpoints.segment_endpoints) and (tx, rx) paths. None: too few readings.
 * ints: (count, closed, min_window, min_sensors, unit_sensor, valid_side, outlier_on);
 * floats: (reciprocity_m, reciprocity_rel, rmse_max, tol, widen, sigma_min, two_pi_9).
 * rows: the element's echo rows; refit: the window's F exceeds (2 rmse_max)² with outlier_on (tr._inlier_refit may refit it: rho0,
 * theta0, sse0 are the fit before normalisation). */
static PyObject *py_tr_rows(PyObject *self, PyObject *args) {
    PyObject *otx, *orx, *opath, *orng, *oorg, *ohw, *oax, *ouse, *ogrid;
    long long count_ll;
    int closed, n0i, min_sensors, unit_sensor, outlier_on;
    double rec_m, rec_rel;
    TRCfg tc;
    double sigma_min, two_pi_9;
    if (!PyArg_ParseTuple(args, "OOOOOOOO(Lpiippp)(ddddddd)O", &otx, &orx, &opath, &orng,
                          &oorg, &ohw, &oax, &ouse, &count_ll, &closed, &n0i, &min_sensors,
                          &unit_sensor, &tc.valid_side, &outlier_on, &rec_m, &rec_rel,
                          &tc.rmse_max, &tc.tol, &tc.widen, &sigma_min, &two_pi_9, &ogrid))
        return NULL;
    Buf b[9];
    memset(b, 0, sizeof(b));
    PyObject *ret = NULL;
    void *mem = NULL, *mem2 = NULL;
    if (get(otx, &b[0], 8, 0, 0, "tx") < 0) goto done;
    Py_ssize_t ne = NELEM(b[0]);
    if (get_buffer(orx, &b[1], 8, ne, 0, 0, "rx") < 0 ||
        get_buffer(opath, &b[2], 8, ne, 0, 0, "path") < 0 ||
        get_buffer(orng, &b[3], 8, ne, 0, 0, "range_m") < 0 ||
        get_buffer(oorg, &b[4], 8, 2 * ne, 0, 0, "origin") < 0 ||
        get_buffer(ohw, &b[5], 8, ne, 0, 0, "half_width") < 0 ||
        get_buffer(oax, &b[6], 8, ne, 0, 0, "axis") < 0 ||
        get(ouse, &b[7], 8, 0, 0, "use") < 0 ||
        get_buffer(ogrid, &b[8], 8, 13, 0, 0, "grid") < 0)
        goto done;
    const int64_t *tx = (const int64_t *)b[0].view.buf, *rx = (const int64_t *)b[1].view.buf;
    const int64_t *pth = (const int64_t *)b[2].view.buf;
    const double *rng = (const double *)b[3].view.buf, *org = (const double *)b[4].view.buf;
    const double *hw_e = (const double *)b[5].view.buf, *ax_e = (const double *)b[6].view.buf;
    const int64_t *use0 = (const int64_t *)b[7].view.buf;
    tc.grid = (const double *)b[8].view.buf;
    Py_ssize_t nuse = NELEM(b[7]);
    for (Py_ssize_t k = 0; k < nuse; k++) {
        if (use0[k] < 0 || use0[k] >= ne) {
            PyErr_SetString(PyExc_IndexError, "tr_rows: row beyond the echo set");
            goto done;
        }
    }
    const int64_t count = (int64_t)count_ll, n0 = n0i;
    const int reps = closed ? 2 : 1;
    Py_ssize_t U = nuse > 0 ? nuse : 1;
    /* workspace, sized for the largest case (nu = e = nuse); width <= nu */
    size_t sz = 0;
#define TAKE(T, n) (sz += (((size_t)(n) * sizeof(T)) + 15) & ~(size_t)15)
    TAKE(int64_t, U);               /* use */
    TAKE(TRKey, U);                 /* keys (also the reciprocity sort) */
    TAKE(uint8_t, U);               /* keep */
    TAKE(int64_t, 2 * U);           /* idx */
    TAKE(double, 2 * U);            /* axis */
    TAKE(double, 2 * U);            /* hw */
    TAKE(double, 4 * U);            /* centres */
    TAKE(double, 2 * U);            /* radii */
    TAKE(int64_t, U);               /* sid */
    TAKE(int64_t, U);               /* ustart */
    TAKE(int64_t, 2 * U + 1);       /* ub */
    TAKE(double, 2 * U);            /* u_lo */
    TAKE(double, 2 * U);            /* u_hi */
    TAKE(double, 2 * U);            /* u_r */
    TAKE(double, 2 * U);            /* u_axis */
    TAKE(int64_t, 2 * U);           /* u_sid_last */
    TAKE(int64_t, U);               /* cap */
    TAKE(int64_t, U);               /* l0 */
    TAKE(int64_t, U);               /* lmax */
    TAKE(int64_t, U);               /* grow */
    TAKE(int64_t, U + 1);           /* fit offset */
    TAKE(double, 10 * (2 * U + 1)); /* prefix sums */
    TAKE(TREl, 10 * U + 10);        /* elements */
#undef TAKE
    mem = malloc(sz);
    if (mem == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    char *cur = (char *)mem;
#define CARVE(T, name, n)                                            \
    T *name = (T *)cur;                                              \
    cur += (((size_t)(n) * sizeof(T)) + 15) & ~(size_t)15
    CARVE(int64_t, use, U);
    CARVE(TRKey, key, U);
    CARVE(uint8_t, keep, U);
    CARVE(int64_t, idx, 2 * U);
    CARVE(double, axis, 2 * U);
    CARVE(double, hw, 2 * U);
    CARVE(double, cen, 4 * U);
    CARVE(double, rad, 2 * U);
    CARVE(int64_t, sid, U);
    CARVE(int64_t, ustart, U);
    CARVE(int64_t, ub, 2 * U + 1);
    CARVE(double, u_lo, 2 * U);
    CARVE(double, u_hi, 2 * U);
    CARVE(double, u_r, 2 * U);
    CARVE(double, u_axis, 2 * U);
    CARVE(int64_t, u_sid_last, 2 * U);
    CARVE(int64_t, cap, U);
    CARVE(int64_t, l0, U);
    CARVE(int64_t, lmax, U);
    CARVE(int64_t, grow, U);
    CARVE(int64_t, foff, U + 1);
    CARVE(double, pref, 10 * (2 * U + 1));
    CARVE(TREl, el, 10 * U + 10);
#undef CARVE
    /* the reciprocity check (tr.reciprocal): a cross reading with the reverse path's within
     * tol + rel * the lesser range, neighbours in the stable order of their pair key */
    Py_ssize_t e = 0;
    if (rec_m > 0.0) {
        Py_ssize_t nc = 0;
        for (Py_ssize_t k = 0; k < nuse; k++) {
            int64_t t = tx[use0[k]], r = rx[use0[k]];
            keep[k] = t == r;
            if (t != r) {
                int64_t lo = t < r ? t : r, hi = t < r ? r : t;
                key[nc].pair = lo * (count + 1) + hi;
                key[nc].pos = k;
                key[nc].ax = key[nc].neg_hw = 0.0;
                key[nc].path = 0;
                nc++;
            }
        }
        qsort(key, (size_t)nc, sizeof(TRKey), cmp_trkey);
        for (Py_ssize_t j = 0; j + 1 < nc; j++) {
            if (key[j + 1].pair != key[j].pair) continue;
            double r1 = rng[use0[key[j + 1].pos]], r0 = rng[use0[key[j].pos]];
            double lim = rec_m + rec_rel * npmin(r1, r0);
            if (fabs(r1 - r0) <= lim) keep[key[j].pos] = keep[key[j + 1].pos] = 1;
        }
        for (Py_ssize_t k = 0; k < nuse; k++)
            if (keep[k]) use[e++] = use0[k];
    } else {
        for (Py_ssize_t k = 0; k < nuse; k++) use[e++] = use0[k];
    }
    if (e < 3) {
        Py_INCREF(Py_None);
        ret = Py_None;
        goto done;
    }
    /* the list: ascending axis key; ties: the wider domain first, then the sensor pair */
    for (Py_ssize_t k = 0; k < e; k++) {
        int64_t row = use[k], t = tx[row], r = rx[row];
        int64_t lo = t < r ? t : r, hi = t < r ? r : t;
        key[k].ax = tr_axis_key(ax_e[row], two_pi_9);
        key[k].neg_hw = -hw_e[row];
        key[k].pair = lo * (count + 1) + hi;
        key[k].path = pth[row];
        key[k].pos = k;
    }
    qsort(key, (size_t)e, sizeof(TRKey), cmp_trkey);
    Py_ssize_t nu = 0;
    int64_t n_sens = 0;
    for (Py_ssize_t k = 0; k < e; k++) {
        int fresh = k == 0 || key[k].pair != key[k - 1].pair;
        n_sens += fresh;
        sid[k] = n_sens - 1;
        if (!unit_sensor || fresh) ustart[nu++] = k;
    }
    if (e < n0) {
        Py_INCREF(Py_None);
        ret = Py_None;
        goto done;
    }
    const Py_ssize_t L = reps * e, LU = reps * nu;
    double hw_max = 0.0;
    for (Py_ssize_t i = 0; i < L; i++) {
        int64_t row = use[key[i % e].pos];
        idx[i] = row;
        axis[i] = key[i % e].ax + (double)(i / e) * (2.0 * M_PI);
        hw[i] = hw_e[row];
        cen[2 * i] = org[2 * row];
        cen[2 * i + 1] = org[2 * row + 1];
        rad[i] = rng[row];
        hw_max = i == 0 ? hw[i] : npmax(hw_max, hw[i]);
    }
    for (int k = 0; k < reps; k++)
        for (Py_ssize_t j = 0; j < nu; j++) ub[k * nu + j] = ustart[j] + k * e;
    ub[LU] = L;
    for (Py_ssize_t j = 0; j < LU; j++) {
        int64_t f = ub[j];
        u_lo[j] = axis[f] - hw[f];
        u_hi[j] = axis[f] + hw[f];
        double m = rad[f];
        for (int64_t i = f + 1; i < ub[j + 1]; i++) m = npmin(m, rad[i]);
        u_r[j] = m;
        u_axis[j] = axis[f];
        int64_t last = ub[j + 1] - 1;
        u_sid_last[j] = sid[last % e] + (last / e) * n_sens;
    }
    /* the initial window of each start and the widest window worth looking at */
    const int64_t span = closed ? nu : 0;
    int64_t width = 0, l0_min = 0, reach_max = 0;
    for (Py_ssize_t s = 0; s < nu; s++) {
        cap[s] = nu < (nu + span) - s ? nu : (nu + span) - s;
        int64_t l_read = (int64_t)ss_left(ub, LU + 1, ub[s] + n0) - s;
        int64_t l_sens = (int64_t)ss_left(u_sid_last, LU, sid[ub[s]] + min_sensors - 1) + 1;
        int64_t v = l_read > l_sens - s ? l_read : l_sens - s;
        l0[s] = v <= cap[s] ? v : nu + 1;
        int64_t reach = (int64_t)ss_right(u_axis, LU, (u_axis[s] + 2.0 * hw_max) + 1e-6) - s;
        if (s == 0 || reach > reach_max) reach_max = reach;
        if (s == 0 || l0[s] < l0_min) l0_min = l0[s];
    }
    width = reach_max > l0_min ? reach_max : l0_min;
    if (width > nu) width = nu;
    /* tr._running: the running domain intersection and least radius, lengths 1 .. width;
     * the windows' fits (at most width per start) */
    mem2 = malloc((size_t)(nu * width) * (3 * sizeof(double) + sizeof(TRFit)));
    if (mem2 == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    double *run = (double *)mem2;
    TRFit *fits = (TRFit *)(run + 3 * nu * width);
    double *run_lo = run, *run_hi = run + nu * width, *run_r = run + 2 * nu * width;
    for (Py_ssize_t s = 0; s < nu; s++) {
        int64_t okn = 0;
        double lo = 0.0, hi = 0.0, rr = 0.0;
        for (int64_t col = 0; col < width; col++) {
            int64_t i = s + col < LU - 1 ? s + col : LU - 1;
            lo = col == 0 ? u_lo[i] : npmax(lo, u_lo[i]);
            hi = col == 0 ? u_hi[i] : npmin(hi, u_hi[i]);
            rr = col == 0 ? u_r[i] : npmin(rr, u_r[i]);
            run_lo[s * width + col] = lo;
            run_hi[s * width + col] = hi;
            run_r[s * width + col] = rr;
            okn += (lo <= hi + 2.0 * tc.tol) && (col < cap[s]);
        }
        lmax[s] = okn;
    }
    /* the windows of every start from its initial length up to its first invalid one */
    tr_prefix(cen, rad, L, pref);
    foff[0] = 0;
    for (Py_ssize_t s = 0; s < nu; s++) {
        int64_t nwin = lmax[s] >= l0[s] ? lmax[s] - l0[s] + 1 : 0;
        foff[s + 1] = foff[s] + nwin;
        grow[s] = 0;
        for (int64_t w = 0; w < nwin; w++) {
            int64_t ln = l0[s] + w, col = ln - 1;
            int64_t e0 = ub[s];
            TRFit *f = fits + foff[s] + w;
            tr_fit_one(pref, cen, e0, ub[s + ln] - e0, run_lo[s * width + col],
                       run_hi[s * width + col], run_r[s * width + col], &tc, f);
            if (!f->valid) {
                grow[s] = w == 0 ? 0 : ln - 1;
                break;
            }
            if (w == nwin - 1) grow[s] = lmax[s];
        }
    }
    /* the search (4.3.2) and the data fusion across the list's end (Fig. 4.28) */
    TRScan sc = {grow, l0, nu};
    TREl *found = el, *tmp = el + 2 * U + 2, *alt = el + 4 * U + 4, *fin = el + 6 * U + 6;
    /* found <= nu elements, tmp and alt <= 2 nu (a search over at most 2 nu positions),
     * fin <= 3 nu (the middle of found and a search) */
    Py_ssize_t nf = tr_scan(&sc, 0, nu, found), nfin = 0;
    if (closed && nf == 0) {
        int64_t first = -1;
        for (int64_t i = nu - width > 0 ? nu - width : 0; i < nu; i++) {
            if (grow[i] >= l0[i] && grow[i] > 0 && i + grow[i] > nu) {
                first = i;
                break;
            }
        }
        if (first >= 0) {
            Py_ssize_t nt = tr_scan(&sc, first, first + nu, tmp);
            nfin = tr_merge_wrap(NULL, 0, tmp, nt, nu, fin);
        }
    } else if (closed && nf >= 2) {
        int64_t s_f = found[0].s, l_f = found[0].len, s_l = found[nf - 1].s;
        Py_ssize_t nt = tr_scan(&sc, s_l, nu + s_f + l_f, tmp);
        nfin = tr_merge_wrap(found + 1, nf - 2, tmp, nt, nu, fin);
    } else if (closed && nf == 1) {
        int64_t s0 = found[0].s, ln0 = found[0].len;
        Py_ssize_t na = tr_scan(&sc, s0, s0 + nu, tmp);
        Py_ssize_t nb = tr_scan(&sc, s0 + ln0, s0 + ln0 + nu, alt);
        int64_t sa = 0, sb = 0;
        for (Py_ssize_t k = 0; k < na; k++) sa += tmp[k].len;
        for (Py_ssize_t k = 0; k < nb; k++) sb += alt[k].len;
        nfin = sb > sa ? tr_merge_wrap(NULL, 0, alt, nb, nu, fin)
                       : tr_merge_wrap(NULL, 0, tmp, na, nu, fin);
    } else {
        for (Py_ssize_t k = 0; k < nf; k++) fin[k] = found[k];
        nfin = nf;
    }
    /* the lines */
    PyObject *out = PyList_New(nfin);
    if (out == NULL) goto done;
    for (Py_ssize_t k = 0; k < nfin; k++) {
        int64_t s = fin[k].s % nu, ln = fin[k].len;
        const TRFit *f = fits + foff[s] + (ln - l0[s]);
        int64_t r0 = ub[s], r1 = ub[s + ln];
        Py_ssize_t m = (Py_ssize_t)(r1 - r0);
        double rho = f->rho, theta = f->theta;
        normalized(&rho, &theta);
        /* tr.covariance (Python floats, left to right) */
        const double nn = f->sums[0], sx = f->sums[1], sy = f->sums[2];
        const double a = f->sums[3], bb = f->sums[4], d = f->sums[5];
        double ct = cos(f->theta), st = sin(f->theta);
        double t_sum = (-st) * sx + ct * sy;
        double spread = ((st * st) * a - ((2.0 * st) * ct) * bb) + (ct * ct) * d;
        double t2 = spread + (t_sum * t_sum) / nn;
        double dof = 1.0 > nn - 2.0 ? 1.0 : nn - 2.0;
        double s2a = f->sse / dof, s2b = sigma_min * sigma_min;
        double sigma2 = s2b > s2a ? s2b : s2a;
        double det = 1e-12 > nn * spread ? 1e-12 : nn * spread;
        double kk = sigma2 / det;
        /* endpoints.segment_endpoints on the normalised line */
        double cn = cos(theta), sn = sin(theta), tlo = 0.0, thi = 0.0;
        PyObject *rows = PyList_New(m), *paths = PyTuple_New(m);
        if (rows == NULL || paths == NULL) {
            Py_XDECREF(rows);
            Py_XDECREF(paths);
            Py_DECREF(out);
            goto done;
        }
        for (Py_ssize_t j = 0; j < m; j++) {
            int64_t row = idx[r0 + j];
            double t = (-org[2 * row]) * sn + org[2 * row + 1] * cn;
            tlo = j == 0 ? t : npmin(tlo, t);
            thi = j == 0 ? t : npmax(thi, t);
            PyObject *rv = PyLong_FromLongLong((long long)row);
            PyObject *pv = Py_BuildValue("(LL)", (long long)tx[row], (long long)rx[row]);
            if (rv == NULL || pv == NULL) { /* out of memory: no NULL items handed back */
                Py_XDECREF(rv);
                Py_XDECREF(pv);
                Py_DECREF(rows);
                Py_DECREF(paths);
                Py_DECREF(out);
                goto done;
            }
            PyList_SET_ITEM(rows, j, rv);
            PyTuple_SET_ITEM(paths, j, pv);
        }
        int refit = outlier_on && !(f->sse <= (2.0 * tc.rmse_max) * (2.0 * tc.rmse_max));
        PyObject *item = Py_BuildValue(
            "(NdddddddddNNddd)", rows, rho, theta, kk * t2, kk * t_sum, kk * nn,
            rho * cn - tlo * sn, rho * sn + tlo * cn, rho * cn - thi * sn, rho * sn + thi * cn,
            paths, PyBool_FromLong(refit), f->rho, f->theta, f->sse);
        if (item == NULL) {
            Py_DECREF(out);
            goto done;
        }
        PyList_SET_ITEM(out, k, item);
    }
    ret = out;
done:
    free(mem);
    free(mem2);
    release(b, 9);
    return ret;
}

/* tr_second(path, rank, first, used, out) -> n
 * tr._second_layer_numpy: the rows of TR's second list, ascending (np.sort of the
 * concatenation, repeats kept): every second echo (rank 1), and each row of first whose path
 * has no second echo and which no line used; the first n entries of out (sized for both). */
static PyObject *py_tr_second(PyObject *self, PyObject *args) {
    PyObject *opath, *orank, *ofirst, *oused, *oout;
    if (!PyArg_ParseTuple(args, "OOOOO", &opath, &orank, &ofirst, &oused, &oout)) return NULL;
    Buf b[5];
    memset(b, 0, sizeof(b));
    PyObject *ret = NULL;
    int64_t *has2 = NULL, *mult = NULL;
    if (get(opath, &b[0], 8, 0, 0, "path") < 0) goto done;
    Py_ssize_t ne = NELEM(b[0]);
    if (get_buffer(orank, &b[1], 8, ne, 0, 0, "rank") < 0 ||
        get(ofirst, &b[2], 8, 0, 0, "first") < 0 || get(oused, &b[3], 8, 0, 0, "used") < 0 ||
        get(oout, &b[4], 8, 1, 0, "out") < 0)
        goto done;
    const int64_t *path = (const int64_t *)b[0].view.buf, *rank = (const int64_t *)b[1].view.buf;
    const int64_t *first = (const int64_t *)b[2].view.buf, *used = (const int64_t *)b[3].view.buf;
    int64_t *out = (int64_t *)b[4].view.buf;
    Py_ssize_t nf = NELEM(b[2]), nu = NELEM(b[3]), nout = NELEM(b[4]);
    int64_t pmax = -1;
    for (Py_ssize_t i = 0; i < ne; i++) {
        if (path[i] < 0) { /* an echo set holds paths of the ring only */
            PyErr_SetString(PyExc_ValueError, "tr_second: negative path");
            goto done;
        }
        pmax = path[i] > pmax ? path[i] : pmax;
    }
    for (Py_ssize_t i = 0; i < nf; i++)
        if (first[i] < 0 || first[i] >= ne) {
            PyErr_SetString(PyExc_IndexError, "tr_second: row beyond the echo set");
            goto done;
        }
    for (Py_ssize_t i = 0; i < nu; i++)
        if (used[i] < 0 || used[i] >= ne) {
            PyErr_SetString(PyExc_IndexError, "tr_second: row beyond the echo set");
            goto done;
        }
    has2 = (int64_t *)calloc((size_t)(pmax + 2), sizeof(int64_t));
    mult = (int64_t *)calloc((size_t)(ne > 0 ? ne : 1), sizeof(int64_t));
    if (has2 == NULL || mult == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    for (Py_ssize_t i = 0; i < ne; i++)
        if (rank[i] == 1) {
            has2[path[i]] = 1;
            mult[i] += 1;
        }
    uint8_t *is_used = (uint8_t *)calloc((size_t)(ne > 0 ? ne : 1), 1);
    if (is_used == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    for (Py_ssize_t i = 0; i < nu; i++) is_used[used[i]] = 1;
    for (Py_ssize_t i = 0; i < nf; i++) {
        int64_t f = first[i];
        if (!has2[path[f]] && !is_used[f]) mult[f] += 1;
    }
    free(is_used);
    Py_ssize_t n = 0;
    for (Py_ssize_t i = 0; i < ne; i++) {
        for (int64_t j = 0; j < mult[i]; j++) {
            if (n >= nout) {
                PyErr_SetString(PyExc_ValueError, "tr_second: out too short");
                goto done;
            }
            out[n++] = i;
        }
    }
    ret = PyLong_FromSsize_t(n);
done:
    free(has2);
    free(mult);
    release(b, 5);
    return ret;
}

/* ---------------------------------------------------------------- echo set */

/* echoes(tx, rx, tof, index, half_separation, origin, axis, half_width, exclude, later,
 *        c_scale, range_cap, path_o, tx_o, rx_o, rank_o, path_m_o, range_o, origin_o, axis_o,
 *        half_width_o, half_separation_o) -> n
 * EchoSet.from_cycle_numpy, row for row: every finite tof of the cycle (path by path, echo by
 * echo: Cycle.all_echoes, rank = the echo's column), the first ones only unless later, of a
 * path of the ring (RingPaths.lookup: index[tx, rx] >= 0 with both in range) and no excluded
 * sensor (exclude[clip(tx)], exclude[clip(rx)]; None: none), its range about the (virtual)
 * sensor sqrt((0.5 c t)^2 - s^2) (eq. 4.94) finite, positive and at most range_cap; the
 * first n rows of the outputs (sized for every tof) are the set. */
static PyObject *py_echoes(PyObject *self, PyObject *args) {
    PyObject *o[22];
    int later;
    double c_scale, range_cap;
    if (!PyArg_ParseTuple(args, "OOOOOOOOOpddOOOOOOOOOO", &o[0], &o[1], &o[2], &o[3], &o[4],
                          &o[5], &o[6], &o[7], &o[8], &later, &c_scale, &range_cap, &o[9],
                          &o[10], &o[11], &o[12], &o[13], &o[14], &o[15], &o[16], &o[17],
                          &o[18]))
        return NULL;
    Buf b[19];
    memset(b, 0, sizeof(b));
    PyObject *ret = NULL;
    if (get(o[0], &b[0], 8, 0, 0, "tx") < 0) goto done;
    Py_ssize_t np_ = NELEM(b[0]);
    if (get_buffer(o[1], &b[1], 8, np_, 0, 0, "rx") < 0 || get(o[2], &b[2], 8, 0, 0, "tof") < 0)
        goto done;
    Py_ssize_t ntof = NELEM(b[2]);
    if (np_ == 0 ? ntof != 0 : ntof % np_ != 0) {
        PyErr_SetString(PyExc_ValueError, "echoes: tof is not (paths, echoes)");
        goto done;
    }
    Py_ssize_t m = np_ ? ntof / np_ : 0;
    if (get(o[3], &b[3], 8, 0, 0, "index") < 0 || get(o[4], &b[4], 8, 0, 0, "half_sep") < 0)
        goto done;
    Py_ssize_t nidx = NELEM(b[3]), npath = NELEM(b[4]);
    Py_ssize_t n = 0;
    while ((n + 1) * (n + 1) <= nidx) n++;
    if (n * n != nidx) {
        PyErr_SetString(PyExc_ValueError, "echoes: index is not square");
        goto done;
    }
    if (get_buffer(o[5], &b[5], 8, 2 * npath, 0, 0, "origin") < 0 ||
        get_buffer(o[6], &b[6], 8, npath, 0, 0, "axis") < 0 ||
        get_buffer(o[7], &b[7], 8, npath, 0, 0, "half_width") < 0 ||
        get(o[8], &b[8], 1, 0, 1, "exclude") < 0)
        goto done;
    Py_ssize_t nex = b[8].held ? NELEM(b[8]) : 0;
    const char *names[10] = {"path_o", "tx_o", "rx_o", "rank_o", "path_m_o", "range_o",
                             "origin_o", "axis_o", "half_width_o", "half_separation_o"};
    for (int j = 0; j < 10; j++)
        if (get_buffer(o[9 + j], &b[9 + j], 8, j == 6 ? 2 * ntof : ntof, 1, 0, names[j]) < 0)
            goto done;
    const int64_t *tx = (const int64_t *)b[0].view.buf, *rx = (const int64_t *)b[1].view.buf;
    const double *tof = (const double *)b[2].view.buf;
    const int64_t *index = (const int64_t *)b[3].view.buf;
    const double *hs = (const double *)b[4].view.buf, *org = (const double *)b[5].view.buf;
    const double *ax = (const double *)b[6].view.buf, *hw = (const double *)b[7].view.buf;
    const uint8_t *ex = (const uint8_t *)b[8].view.buf;
    int64_t *path_o = (int64_t *)b[9].view.buf, *tx_o = (int64_t *)b[10].view.buf;
    int64_t *rx_o = (int64_t *)b[11].view.buf, *rank_o = (int64_t *)b[12].view.buf;
    double *pm_o = (double *)b[13].view.buf, *rng_o = (double *)b[14].view.buf;
    double *org_o = (double *)b[15].view.buf, *ax_o = (double *)b[16].view.buf;
    double *hw_o = (double *)b[17].view.buf, *hs_o = (double *)b[18].view.buf;
    Py_ssize_t out = 0;
    for (Py_ssize_t p = 0; p < np_; p++) {
        int64_t t = tx[p], r = rx[p];
        int64_t path = (t >= 0 && t < n && r >= 0 && r < n) ? index[t * n + r] : -1;
        if (path < 0) continue;
        if (path >= npath) {
            PyErr_SetString(PyExc_IndexError, "echoes: path beyond the ring's paths");
            goto done;
        }
        if (nex > 0) {
            int64_t ct = t < 0 ? 0 : (t > nex - 1 ? nex - 1 : t);
            int64_t cr = r < 0 ? 0 : (r > nex - 1 ? nex - 1 : r);
            if (ex[ct] || ex[cr]) continue;
        }
        for (Py_ssize_t k = 0; k < (later ? m : (m > 0 ? 1 : 0)); k++) {
            double tv = tof[p * m + k];
            if (!isfinite(tv)) continue;
            double pm = tv * c_scale;
            double s = hs[path], h = 0.5 * pm;
            double rng = sqrt(h * h - s * s);
            if (!(isfinite(rng) && rng > 0.0 && rng <= range_cap)) continue;
            path_o[out] = path;
            tx_o[out] = t;
            rx_o[out] = r;
            rank_o[out] = k;
            pm_o[out] = pm;
            rng_o[out] = rng;
            org_o[2 * out] = org[2 * path];
            org_o[2 * out + 1] = org[2 * path + 1];
            ax_o[out] = ax[path];
            hw_o[out] = hw[path];
            hs_o[out] = s;
            out++;
        }
    }
    ret = PyLong_FromSsize_t(out);
done:
    release(b, 19);
    return ret;
}

static PyMethodDef methods[] = {
    {"arcs", py_arcs, METH_VARARGS, "The discretised echo arcs and their potential lines."},
    {"grid", py_grid, METH_VARARGS, "Votes, sparse low-pass and components of one cycle."},
    {"label", py_label, METH_VARARGS, "Components of B >= level (within mixed components)."},
    {"corners", py_corners, METH_VARARGS, "Which lines are corner phantoms (both rules)."},
    {"clusters", py_clusters, METH_VARARGS, "Centres, covariances, misfits of the clusters."},
    {"extract", py_extract, METH_VARARGS, "The lines of one cycle (extract_psc)."},
    {"tr_fit", py_tr_fit, METH_VARARGS, "TR: fit and validate windows (tr.fit_windows)."},
    {"echoes", py_echoes, METH_VARARGS, "The echo set of one cycle (EchoSet.from_cycle)."},
    {"tr_second", py_tr_second, METH_VARARGS, "TR: the rows of the second list."},
    {"tr_rows", py_tr_rows, METH_VARARGS, "TR: the lines of one list (tr._extract_rows)."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_pscc", "The compiled PSC kernel (sonard.extraction.psc).", -1,
    methods,
};

PyMODINIT_FUNC PyInit__pscc(void) { return PyModule_Create(&module); }
