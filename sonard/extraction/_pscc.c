/* The compiled PSC kernel (issue 13; docs/extraction-psc.md, "Speed").
 *
 * The same arithmetic as the numpy code in sonard/extraction/psc.py, operation for operation
 * and in the same order of additions, so the lines are bit-identical (the test
 * test_compiled_kernel_gives_the_numpy_lines): votes per cell (4.1), the sparse low-pass
 * B = A * (h x h) from the occupied cells only (4.13-4.14, the order of np.bincount), the
 * 8-connected components of B >= level with the theta axis closed (numbered by their first
 * cell in raster order, as scipy.ndimage.label and the wrap merge do), and the cluster
 * statistics (4.15-4.17), path misfits, medians and end points of every candidate cluster.
 * The arcs (discretise_arcs) too. Refinement of a cluster with misfitting echoes stays in
 * Python (BLAS dot products).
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
 * labels[c] = 1.. numbered by each component's first cell in raster order, 0 = none. */
static Py_ssize_t components(const uint8_t *mask, Py_ssize_t rows, Py_ssize_t cols,
                             int64_t *labels) {
    Py_ssize_t n = rows * cols;
    int32_t *parent = (int32_t *)malloc((size_t)n * sizeof(int32_t));
    if (parent == NULL) return -1;
    for (Py_ssize_t r = 0; r < rows; r++) {
        for (Py_ssize_t t = 0; t < cols; t++) {
            Py_ssize_t c = r * cols + t;
            if (!mask[c]) continue;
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
    }
    /* the first column against the last of the next row is reached from that row's last
     * cell (its up-right neighbour wraps to column 0): every wrap pair is covered */
    int64_t next = 0;
    int64_t *id = (int64_t *)calloc((size_t)n, sizeof(int64_t));
    if (id == NULL) {
        free(parent);
        return -1;
    }
    for (Py_ssize_t c = 0; c < n; c++) {
        if (!mask[c]) {
            labels[c] = 0;
            continue;
        }
        int32_t root = find(parent, (int32_t)c);
        if (id[root] == 0) id[root] = ++next;
        labels[c] = id[root];
    }
    free(id);
    free(parent);
    return (Py_ssize_t)next;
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
    uint8_t *mask = NULL;
    if (get(ob, &b[0], 8, 0, 0, "b") < 0 || get(oprev, &b[1], 8, 0, 1, "prev") < 0 ||
        get(omixed, &b[2], 1, 0, 1, "mixed") < 0 || get(olab, &b[3], 8, 1, 0, "labels") < 0)
        goto done;
    Py_ssize_t n = rows * cols;
    if (NELEM(b[0]) != n || NELEM(b[3]) != n || (b[1].held && NELEM(b[1]) != n)) {
        PyErr_SetString(PyExc_ValueError, "label: grid sizes differ");
        goto done;
    }
    const double *B = (const double *)b[0].view.buf;
    const int64_t *prev = b[1].held ? (const int64_t *)b[1].view.buf : NULL;
    const uint8_t *mixed = b[2].held ? (const uint8_t *)b[2].view.buf : NULL;
    Py_ssize_t nmixed = b[2].held ? NELEM(b[2]) : 0;
    mask = (uint8_t *)malloc((size_t)n);
    if (mask == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    for (Py_ssize_t c = 0; c < n; c++) {
        int m = B[c] >= level;
        if (m && prev != NULL) {
            int64_t p = prev[c];
            m = p >= 0 && p < nmixed && mixed[p];
        }
        mask[c] = (uint8_t)m;
    }
    Py_ssize_t count = components(mask, rows, cols, (int64_t *)b[3].view.buf);
    if (count < 0) {
        PyErr_NoMemory();
        goto done;
    }
    ret = PyLong_FromSsize_t(count);
done:
    free(mask);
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
    uint8_t *mask = NULL;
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
    const double *rho = (const double *)b[0].view.buf, *theta = (const double *)b[1].view.buf;
    const Py_ssize_t *target = (const Py_ssize_t *)b[2].view.buf;
    const double *taps = (const double *)b[3].view.buf;
    int64_t *cell = (int64_t *)b[4].view.buf, *counts = (int64_t *)b[5].view.buf;
    double *B = (double *)b[6].view.buf;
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
    mask = (uint8_t *)malloc((size_t)n);
    if (mask == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    for (Py_ssize_t c = 0; c < n; c++) mask[c] = (uint8_t)(B[c] >= level);
    Py_ssize_t count = components(mask, rows, cols, (int64_t *)b[7].view.buf);
    if (count < 0) {
        PyErr_NoMemory();
        goto done;
    }
    ret = PyLong_FromSsize_t(count);
done:
    free(mask);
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

static int cmp_double(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static int cmp_pair(const void *a, const void *b) {
    const int64_t *x = (const int64_t *)a, *y = (const int64_t *)b;
    if (x[0] != y[0]) return (x[0] > y[0]) - (x[0] < y[0]);
    return (x[1] > y[1]) - (x[1] < y[1]);
}

/* clusters(cell, labels, count, n_points, rho, theta, sin, cos, weight,
 *          path, tx, rx, path_m, origin, positions, later, min_paths, max_residual, refine)
 *   -> (lines, mixed)
 * cell: each arc point's cell or -1; labels: the component of each cell (0 = none), count of
 * them; rho .. cos: per arc point; weight: B (the point's weight is B at its cell) or None
 * (plain means); path .. origin: per echo; positions: the sensors (N, 2).
 * lines: per accepted candidate in component order, (k, rho, theta, s_rr, s_rt, s_tt,
 *   p1x, p1y, p2x, p2y, pairs, n_rows, rows, res) with k the 0-based component, the
 *   normalised centre, eq. 4.17's moments, the end points, the sorted distinct (tx, rx)
 *   pairs; rows and res (the echoes and their misfits) only for a candidate to refine
 *   (then the end points and pairs are to be recomputed), else None.
 * mixed: 1-based labels of the components whose median misfit exceeds max_residual. */
static PyObject *py_clusters(PyObject *self, PyObject *args) {
    PyObject *ocell, *olab, *orho, *otheta, *osin, *ocos, *ow, *opath, *otx, *orx, *opm,
        *oorg, *opos;
    Py_ssize_t count, npoints;
    int later, refine_on;
    Py_ssize_t min_paths;
    double max_res;
    if (!PyArg_ParseTuple(args, "OOnnOOOOOOOOOOOpndp", &ocell, &olab, &count, &npoints, &orho,
                          &otheta, &osin, &ocos, &ow, &opath, &otx, &orx, &opm, &oorg, &opos,
                          &later, &min_paths, &max_res, &refine_on))
        return NULL;
    Buf b[13];
    memset(b, 0, sizeof(b));
    PyObject *ret = NULL, *lines = NULL, *mixed = NULL;
    double *acc = NULL, *res = NULL, *srt = NULL;
    uint8_t *member = NULL;
    int64_t *rows_buf = NULL, *pairs = NULL;
    if (get(ocell, &b[0], 8, 0, 0, "cell") < 0 || get(olab, &b[1], 8, 0, 0, "labels") < 0 ||
        get(orho, &b[2], 8, 0, 0, "rho") < 0 || get(otheta, &b[3], 8, 0, 0, "theta") < 0 ||
        get(osin, &b[4], 8, 0, 0, "sin") < 0 || get(ocos, &b[5], 8, 0, 0, "cos") < 0 ||
        get(ow, &b[6], 8, 0, 1, "weight") < 0 || get(opath, &b[7], 8, 0, 0, "path") < 0 ||
        get(otx, &b[8], 8, 0, 0, "tx") < 0 || get(orx, &b[9], 8, 0, 0, "rx") < 0 ||
        get(opm, &b[10], 8, 0, 0, "path_m") < 0 || get(oorg, &b[11], 8, 0, 0, "origin") < 0 ||
        get(opos, &b[12], 8, 0, 0, "positions") < 0)
        goto done;
    Py_ssize_t npt = NELEM(b[0]), ncell = NELEM(b[1]), ne = NELEM(b[7]);
    Py_ssize_t nsens = NELEM(b[12]) / 2;
    if (NELEM(b[2]) != npt || NELEM(b[3]) != npt || NELEM(b[4]) != npt ||
        NELEM(b[5]) != npt || (b[6].held && NELEM(b[6]) != ncell) || NELEM(b[8]) != ne ||
        NELEM(b[9]) != ne || NELEM(b[10]) != ne || NELEM(b[11]) != 2 * ne ||
        npoints <= 0 || npt != ne * npoints || count < 0) {
        PyErr_SetString(PyExc_ValueError, "clusters: array sizes differ");
        goto done;
    }
    const int64_t *cell = (const int64_t *)b[0].view.buf, *lab = (const int64_t *)b[1].view.buf;
    const double *rho = (const double *)b[2].view.buf, *theta = (const double *)b[3].view.buf;
    const double *sn = (const double *)b[4].view.buf, *cs = (const double *)b[5].view.buf;
    const double *wgrid = b[6].held ? (const double *)b[6].view.buf : NULL;
    const int64_t *path = (const int64_t *)b[7].view.buf, *tx = (const int64_t *)b[8].view.buf;
    const int64_t *rx = (const int64_t *)b[9].view.buf;
    const double *path_m = (const double *)b[10].view.buf, *origin = (const double *)b[11].view.buf;
    const double *pos = (const double *)b[12].view.buf;
    for (Py_ssize_t e = 0; e < ne; e++) {
        if (tx[e] < 0 || tx[e] >= nsens || rx[e] < 0 || rx[e] >= nsens) {
            PyErr_SetString(PyExc_ValueError, "clusters: sensor index out of range");
            goto done;
        }
    }
    lines = PyList_New(0);
    mixed = PyList_New(0);
    if (lines == NULL || mixed == NULL) goto done;
    if (count == 0) goto build;
    /* per component: n, sum w, sum w rho, sum w sin, sum w cos, rho_c, theta_c, s_rr, s_rt,
     * s_tt (the bincounts of _clusters, in point order) */
    const int NA = 10;
    acc = (double *)calloc((size_t)(count * NA), sizeof(double));
    Py_ssize_t npath = 0;
    for (Py_ssize_t e = 0; e < ne; e++)
        if (path[e] + 1 > npath) npath = path[e] + 1;
    Py_ssize_t width = later ? npath : ne;
    member = (uint8_t *)calloc((size_t)(count * (ne + (later ? npath : 0)) + 1), 1);
    if (acc == NULL || member == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    for (Py_ssize_t i = 0; i < npt; i++) {
        int64_t c = cell[i];
        if (c < 0 || c >= ncell) continue;
        int64_t k = lab[c];
        if (k <= 0 || k > count) continue;
        double *a = acc + (k - 1) * NA;
        double w = wgrid ? wgrid[c] : 1.0;
        a[0] += 1.0;
        a[1] += w;
        a[2] += w * rho[i];
        a[3] += w * sn[i];
        a[4] += w * cs[i];
        Py_ssize_t e = i / npoints;
        member[(k - 1) * ne + e] = 1;
        if (later) member[count * ne + (k - 1) * npath + path[e]] = 1;
    }
    for (Py_ssize_t k = 0; k < count; k++) {
        double *a = acc + k * NA;
        double wsum = a[1] > 1e-300 ? a[1] : 1e-300; /* np.maximum(., 1e-300) */
        a[5] = a[2] / wsum;
        a[6] = atan2(a[3], a[4]);
    }
    for (Py_ssize_t i = 0; i < npt; i++) {
        int64_t c = cell[i];
        if (c < 0 || c >= ncell) continue;
        int64_t k = lab[c];
        if (k <= 0 || k > count) continue;
        double *a = acc + (k - 1) * NA;
        double dr = rho[i] - a[5];
        double dt = wrap(theta[i] - a[6]);
        a[7] += dr * dr;
        a[8] += dr * dt;
        a[9] += dt * dt;
    }
    res = (double *)malloc((size_t)(ne + 1) * sizeof(double));
    srt = (double *)malloc((size_t)(ne + 1) * sizeof(double));
    rows_buf = (int64_t *)malloc((size_t)(ne + 1) * sizeof(int64_t));
    pairs = (int64_t *)malloc((size_t)(2 * ne + 2) * sizeof(int64_t));
    if (res == NULL || srt == NULL || rows_buf == NULL || pairs == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    for (Py_ssize_t k = 0; k < count; k++) {
        double *a = acc + k * NA;
        const uint8_t *mrow = member + k * ne;
        const uint8_t *prow = later ? member + count * ne + k * npath : mrow;
        Py_ssize_t n_paths = 0;
        for (Py_ssize_t j = 0; j < width; j++) n_paths += prow[j];
        if (!(n_paths >= min_paths && a[0] >= 2.0)) continue;
        double n = a[0];
        double dof = n - 1.0 > 1.0 ? n - 1.0 : 1.0;
        double s_rr = a[7] / dof, s_rt = a[8] / dof, s_tt = a[9] / dof;
        double lr = a[5], lt = a[6];
        normalized(&lr, &lt);
        double c = cos(lt), s = sin(lt);
        Py_ssize_t m = 0;
        for (Py_ssize_t e = 0; e < ne; e++)
            if (mrow[e]) rows_buf[m++] = e;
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
            over = worst > max_res;
            if (over) {
                memcpy(srt, res, (size_t)m * sizeof(double));
                qsort(srt, (size_t)m, sizeof(double), cmp_double);
                double median = 0.5 * (srt[(m - 1) / 2] + srt[m / 2]);
                if (median > max_res) {
                    PyObject *v = PyLong_FromSsize_t(k + 1);
                    if (v == NULL || PyList_Append(mixed, v) < 0) {
                        Py_XDECREF(v);
                        goto done;
                    }
                    Py_DECREF(v);
                    continue; /* echoes of several reflectors in one blob */
                }
            }
        }
        int refine = over && refine_on;
        PyObject *item = NULL;
        if (refine) {
            PyObject *rl = PyList_New(m), *ql = PyList_New(m);
            if (rl == NULL || ql == NULL) {
                Py_XDECREF(rl);
                Py_XDECREF(ql);
                goto done;
            }
            for (Py_ssize_t j = 0; j < m; j++) {
                PyList_SET_ITEM(rl, j, PyLong_FromLongLong(rows_buf[j]));
                PyList_SET_ITEM(ql, j, PyFloat_FromDouble(res[j]));
            }
            item = Py_BuildValue("(ndddddddddOnNN)", k, lr, lt, s_rr, s_rt, s_tt, 0.0, 0.0,
                                 0.0, 0.0, Py_None, m, rl, ql);
        } else {
            /* end points: extreme feet o_y c - o_x s of the members' (virtual) sensors */
            double t_lo = 0.0, t_hi = 0.0;
            for (Py_ssize_t j = 0; j < m; j++) {
                int64_t e = rows_buf[j];
                double foot = origin[2 * e + 1] * c - origin[2 * e] * s;
                if (j == 0 || foot < t_lo) t_lo = foot;
                if (j == 0 || foot > t_hi) t_hi = foot;
                pairs[2 * j] = tx[e];
                pairs[2 * j + 1] = rx[e];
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
            PyObject *pt = PyTuple_New(u);
            if (pt == NULL) goto done;
            for (Py_ssize_t j = 0; j < u; j++)
                PyTuple_SET_ITEM(pt, j, Py_BuildValue("(LL)", (long long)pairs[2 * j],
                                                      (long long)pairs[2 * j + 1]));
            /* point_at: (rho c - t s, rho s + t c) */
            item = Py_BuildValue("(ndddddddddNnOO)", k, lr, lt, s_rr, s_rt, s_tt,
                                 lr * c - t_lo * s, lr * s + t_lo * c, lr * c - t_hi * s,
                                 lr * s + t_hi * c, pt, m, Py_None, Py_None);
        }
        if (item == NULL || PyList_Append(lines, item) < 0) {
            Py_XDECREF(item);
            goto done;
        }
        Py_DECREF(item);
    }
build:
    ret = PyTuple_Pack(2, lines, mixed);
done:
    Py_XDECREF(lines);
    Py_XDECREF(mixed);
    free(acc);
    free(member);
    free(res);
    free(srt);
    free(rows_buf);
    free(pairs);
    release(b, 13);
    return ret;
}


/* ---------------------------------------------------------------- corner phantoms */

/* corners(geometry, radius, sin_min_angle, sin_off, one_wall) -> list of bool
 * geometry: (theta, rho, p1x, p1y, p2x, p2y) per line, flat; the rules of
 * sonard.extraction.corners.corner_phantoms (between two lines, and with one_wall the one-wall
 * rule), the same arithmetic. */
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
    double *c = (double *)malloc((size_t)(n + 1) * 4 * sizeof(double));
    uint8_t *drop = (uint8_t *)calloc((size_t)n + 1, 1);
    if (g == NULL || c == NULL || drop == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    PyObject **items = PySequence_Fast_ITEMS(seq);
    for (Py_ssize_t i = 0; i < len; i++) {
        g[i] = PyFloat_AsDouble(items[i]);
        if (g[i] == -1.0 && PyErr_Occurred()) goto done;
    }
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
    ret = PyList_New(n);
    if (ret == NULL) goto done;
    for (Py_ssize_t l = 0; l < n; l++) {
        PyObject *v = drop[l] ? Py_True : Py_False;
        Py_INCREF(v);
        PyList_SET_ITEM(ret, l, v);
    }
done:
    free(g);
    free(c);
    free(drop);
    Py_DECREF(seq);
    return ret;
}


/* ---------------------------------------------------------------- arcs */

/* arcs(path, path_m, range_m, origin, cos_psi, sin_psi, direction, beta, n_points,
 *      pts_out, rho_out, theta_out, sin_out, cos_out) -> None
 * psc.discretise_arcs for every echo (per echo e and point j of its path's table row):
 * a = path_m / 2, b = range_m, r = a b / sqrt((b cos psi)^2 + (a sin psi)^2), the point
 * origin + r (cos phi, sin phi), the tangent's normal gamma = atan2(r sin psi / b^2,
 * r cos psi / a^2) + beta, rho = x cos gamma + y sin gamma (4.1), theta = gamma (+ pi when
 * rho < 0) wrapped, |rho|; and sin theta, cos theta of the wrapped theta. */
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
    const double *path_m = (const double *)b[1].view.buf, *range_m = (const double *)b[2].view.buf;
    const double *origin = (const double *)b[3].view.buf;
    const double *cpsi = (const double *)b[4].view.buf, *spsi = (const double *)b[5].view.buf;
    const double *dir = (const double *)b[6].view.buf, *beta = (const double *)b[7].view.buf;
    double *pts = (double *)b[8].view.buf, *rho = (double *)b[9].view.buf;
    double *theta = (double *)b[10].view.buf, *so = (double *)b[11].view.buf;
    double *co = (double *)b[12].view.buf;
    for (Py_ssize_t e = 0; e < ne; e++) {
        int64_t p = path[e];
        if (p < 0 || p >= npath) {
            PyErr_SetString(PyExc_ValueError, "arcs: path index out of range");
            goto done;
        }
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
            pts[2 * i] = x;
            pts[2 * i + 1] = y;
            rho[i] = fabs(h);
            theta[i] = t;
            so[i] = sin(t);
            co[i] = cos(t);
        }
    }
    Py_INCREF(Py_None);
    ret = Py_None;
done:
    release(b, 13);
    return ret;
}

static PyMethodDef methods[] = {
    {"arcs", py_arcs, METH_VARARGS, "The discretised echo arcs and their potential lines."},
    {"grid", py_grid, METH_VARARGS, "Votes, sparse low-pass and components of one cycle."},
    {"label", py_label, METH_VARARGS, "Components of B >= level (within mixed components)."},
    {"corners", py_corners, METH_VARARGS, "Which lines are corner phantoms (both rules)."},
    {"clusters", py_clusters, METH_VARARGS, "Centres, covariances, misfits of the clusters."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_pscc", "The compiled PSC kernel (sonard.extraction.psc).", -1,
    methods,
};

PyMODINIT_FUNC PyInit__pscc(void) { return PyModule_Create(&module); }
