/* The laser front end's compiled kernels (issue 13): the point-to-line ICP of the scan
 * alignment (localization/scanmatch.py, icp), the split of a laser scan into groups
 * (extraction/laser.py, split_groups), the corner-phantom rules of the map's
 * consolidation (landmarks/corners.py, corner_flags; sonar maps use them too), and the
 * coupled SLAM's explore loop with its geometry (explore, lines_to_world,
 * segment_distances), and the EKF step's elementwise work (localization/: the deskew of a
 * cycle's lines, deskew_lines; the targets' prediction, predict_targets; the corner rule,
 * corner_refused; the validation gates, gate; each at its section below).
 *
 * corner_flags is landmarks.corners._corner_flags_numpy operation for operation (numpy's
 * remainder, sin, cos and hypot are the C library's here; tests/landmarks/
 * test_corners_kernel.py): the same phantoms. It skips the corner of a wall pair no
 * candidate uses both walls of (that corner can flag none).
 *
 * split_groups is extraction.laser._split_groups_numpy operation for operation (prefix sums
 * in order as numpy's cumsum, the RMSE in the same scalar operations, the farthest point as
 * numpy's argmax, np.hypot the C library's and the chord's length Python's own math.hypot,
 * which differs from it in the last bit now and then; -ffp-contract=off): the same groups, to
 * the bit (tests/localization/test_scanmatch_kernel.py).
 *
 * icp: one call runs scanmatch._icp_numpy (the reference and the fallback) whole: every start,
 * every correspondence-distance round (max_dist halved down to min_dist), up to `iterations`
 * Gauss–Newton steps a round, the twin rule between starts and the choice of the start with
 * the largest inlier weight. The numpy code pays a k-d tree query and about 60 small array
 * operations per step (~15 steps a scan); here a step is one pass over the samples.
 *
 * Same decisions, rounding-level differences: each sample pairs with the nearest of its
 * min(3, n) nearest reference samples strictly within the round's distance (cKDTree.query(k=3,
 * distance_upper_bound): squared distance < dist², ties to the lower index) whose normal is
 * parallel within max_angle (|n_ref · R n| >= cos max_angle); residual e = n·(R p + t − a),
 * J = [n_x, n_y, n·(R' p)], Huber weights w (Censi 2008, point-to-line; the module docstring,
 * step 3), A = Σ w JᵀJ, b = Σ w J e summed in sample order, δ = −(A + 1e-9 I)⁻¹ b by
 * Gaussian elimination with partial pivoting (LAPACK dgesv's pivots; a zero pivot is dgesv's
 * "singular"). numpy sums these with BLAS (another order, fused multiply-adds), so A, b and
 * the poses agree to ~1e-15 relative, not to the bit (tests/localization/
 * test_scanmatch_kernel.py holds them within 1e-12 with the same pairs and iteration counts).
 *
 * The reference's nearest samples come from a hashed grid of cell min_dist (at least
 * max_dist / 16), searched ring by ring around the query until the k nearest are certain
 * (pair_of).
 *
 * explore: the coupled SLAM's explore loop (localization/slam.py, _explore_numpy's loop over
 * the unmatched lines: the `similar` tests against the walls and the candidates, the Kalman
 * merges, new candidates), returning at each candidate to promote; lines_to_world:
 * landmarks/transform.py's segments to the world frame; segment_distances: landmarks/
 * bookkeeping.py's point-to-segment distances. The same operations in the same order as
 * the numpy code; where numpy calls BLAS or LAPACK on 2 × 2 and 2 × 3 matrices they are
 * formed as OpenBLAS's Haswell kernels form them (an entry as x0 y0 then one fused
 * multiply-add per further term; dgesv's pivoting and reciprocals), so the results are the
 * numpy code's to the bit on this build (tests/localization/test_slam_kernel.py,
 * tests/landmarks/test_transform_kernel.py) and to rounding on another BLAS kernel.
 *
 * No numpy C API: arrays arrive through the buffer protocol (sonard/_kernel_buffers.h).
 */
#include "_kernel_buffers.h" /* includes Python.h first */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

typedef struct {
    const double *sp, *sn; /* scan samples and normals, (m, 2) */
    Py_ssize_t m;
    const double *rp, *rn; /* reference samples and normals, (n, 2) */
    Py_ssize_t n;
    int iterations, k;
    double cos_max, huber;
    /* hashed grid of the reference */
    double cell, ox, oy;
    uint32_t mask;
    int32_t *start; /* mask + 2 bucket starts into order */
    int32_t *order; /* n reference indices grouped by bucket */
    int64_t *cx, *cy; /* each reference sample's cell */
    int32_t *row_i, *row_j; /* per step: the paired samples and their reference sample */
} Ctx;

typedef struct {
    double x[3], a[9], w;
    Py_ssize_t ne;
    double *e; /* m */
} Res;

static uint32_t bucket(const Ctx *c, int64_t ix, int64_t iy) {
    uint64_t h = (uint64_t)ix * 0x9E3779B97F4A7C15ull ^ (uint64_t)iy * 0xC2B2AE3D27D4EB4Full;
    return (uint32_t)(h >> 32) & c->mask;
}

static int64_t cell_of(double v, double o, double cell) { return (int64_t)floor((v - o) / cell); }

/* The grid of the reference samples (counting sort by bucket; each sample's cell kept, so a
 * bucket holding two cells is read for the asked one only). */
static void build_grid(Ctx *c) {
    uint32_t nb = c->mask + 1;
    memset(c->start, 0, (nb + 1) * sizeof(int32_t));
    for (Py_ssize_t i = 0; i < c->n; i++) {
        c->cx[i] = cell_of(c->rp[2 * i], c->ox, c->cell);
        c->cy[i] = cell_of(c->rp[2 * i + 1], c->oy, c->cell);
        c->start[bucket(c, c->cx[i], c->cy[i]) + 1]++;
    }
    for (uint32_t b = 0; b < nb; b++) c->start[b + 1] += c->start[b];
    for (Py_ssize_t i = 0; i < c->n; i++)
        c->order[c->start[bucket(c, c->cx[i], c->cy[i])]++] = (int32_t)i;
    for (uint32_t b = nb; b > 0; b--) c->start[b] = c->start[b - 1];
    c->start[0] = 0;
}

/* The samples of cell (ix, iy) into the sorted k best (squared distance, then index) of
 * those strictly within d2max of q. */
static void visit(const Ctx *c, int64_t ix, int64_t iy, double qx, double qy, double d2max,
                  double *bd, int32_t *bi, int *cnt) {
    int k = c->k;
    uint32_t b = bucket(c, ix, iy);
    for (int32_t t = c->start[b]; t < c->start[b + 1]; t++) {
        int32_t j = c->order[t];
        if (c->cx[j] != ix || c->cy[j] != iy) continue;
        double dx = c->rp[2 * j] - qx, dy = c->rp[2 * j + 1] - qy;
        double d2 = dx * dx + dy * dy;
        if (!(d2 < d2max)) continue;
        if (*cnt == k && (d2 > bd[k - 1] || (d2 == bd[k - 1] && j > bi[k - 1]))) continue;
        int p = *cnt < k ? (*cnt)++ : k - 1; /* insertion into the sorted k best */
        while (p > 0 && (bd[p - 1] > d2 || (bd[p - 1] == d2 && bi[p - 1] > j))) {
            bd[p] = bd[p - 1];
            bi[p] = bi[p - 1];
            p--;
        }
        bd[p] = d2;
        bi[p] = j;
    }
}

/* The reference sample paired with the point q of normal nq: the first parallel one of the
 * k nearest strictly within dist (cKDTree order: by squared distance, then index); -1: none.
 * Rings of cells around q's cell, nearest first: after ring r every sample nearer than
 * r · cell has been seen, so the search stops once the k-th best is nearer than that (less
 * 1e-9 m against rounding) or r · cell covers dist. */
static int32_t pair_of(const Ctx *c, double qx, double qy, double nqx, double nqy, double dist) {
    double d2max = dist * dist, cell = c->cell;
    int64_t ix = cell_of(qx, c->ox, cell), iy = cell_of(qy, c->oy, cell);
    double bd[3];
    int32_t bi[3];
    int cnt = 0;
    visit(c, ix, iy, qx, qy, d2max, bd, bi, &cnt);
    for (int64_t r = 1;; r++) {
        for (int64_t u = -r; u <= r; u++) {
            visit(c, ix + u, iy - r, qx, qy, d2max, bd, bi, &cnt);
            visit(c, ix + u, iy + r, qx, qy, d2max, bd, bi, &cnt);
        }
        for (int64_t u = -r + 1; u <= r - 1; u++) {
            visit(c, ix - r, iy + u, qx, qy, d2max, bd, bi, &cnt);
            visit(c, ix + r, iy + u, qx, qy, d2max, bd, bi, &cnt);
        }
        double covered = (double)r * cell - 1e-9;
        if (covered > dist) break;
        if (cnt == c->k && covered > 0.0 && bd[cnt - 1] < covered * covered) break;
    }
    for (int t = 0; t < cnt; t++) {
        int32_t j = bi[t];
        if (fabs(c->rn[2 * j] * nqx + c->rn[2 * j + 1] * nqy) >= c->cos_max) return j;
    }
    return -1;
}

/* (A + 1e-9 I) δ = b by Gaussian elimination with partial pivoting; 0: a zero pivot. */
static int solve3(const double a_in[9], const double b_in[3], double out[3]) {
    double a[3][3], b[3];
    for (int r = 0; r < 3; r++) {
        for (int q = 0; q < 3; q++) a[r][q] = a_in[3 * r + q] + (r == q ? 1e-9 : 0.0);
        b[r] = b_in[r];
    }
    for (int col = 0; col < 3; col++) {
        int piv = col;
        for (int r = col + 1; r < 3; r++)
            if (fabs(a[r][col]) > fabs(a[piv][col])) piv = r;
        if (a[piv][col] == 0.0) return 0;
        if (piv != col) {
            for (int q = 0; q < 3; q++) {
                double t = a[col][q];
                a[col][q] = a[piv][q];
                a[piv][q] = t;
            }
            double t = b[col];
            b[col] = b[piv];
            b[piv] = t;
        }
        for (int r = col + 1; r < 3; r++) {
            double l = a[r][col] / a[col][col];
            for (int q = col; q < 3; q++) a[r][q] -= l * a[col][q];
            b[r] -= l * b[col];
        }
    }
    for (int r = 2; r >= 0; r--) {
        double s = b[r];
        for (int q = r + 1; q < 3; q++) s -= a[r][q] * out[q];
        out[r] = s / a[r][r];
    }
    return 1;
}

/* One correspondence-distance round from x0 (scanmatch._icp_round); 0: None. */
static int icp_round(const Ctx *c, const double x0[3], double dist, Res *out) {
    double x[3] = {x0[0], x0[1], x0[2]};
    int have = 0;
    for (int it = 0; it < c->iterations; it++) {
        double cs = cos(x[2]), sn = sin(x[2]);
        Py_ssize_t nr = 0;
        for (Py_ssize_t i = 0; i < c->m; i++) {
            double px = c->sp[2 * i], py = c->sp[2 * i + 1];
            double nx = c->sn[2 * i], ny = c->sn[2 * i + 1];
            double qx = px * cs + py * -sn + x[0], qy = px * sn + py * cs + x[1];
            double nqx = nx * cs + ny * -sn, nqy = nx * sn + ny * cs;
            int32_t j = pair_of(c, qx, qy, nqx, nqy, dist);
            if (j >= 0) {
                c->row_i[nr] = (int32_t)i;
                c->row_j[nr] = j;
                nr++;
            }
        }
        if (nr < 3) return 0;
        double a[9] = {0}, b[3] = {0}, wsum = 0.0;
        for (Py_ssize_t r = 0; r < nr; r++) {
            int32_t i = c->row_i[r], j = c->row_j[r];
            double px = c->sp[2 * i], py = c->sp[2 * i + 1];
            double rpx = px * cs + py * -sn, rpy = px * sn + py * cs; /* R p */
            double qx = rpx + x[0], qy = rpy + x[1];
            double nx = c->rn[2 * j], ny = c->rn[2 * j + 1];
            double e = nx * (qx - c->rp[2 * j]) + ny * (qy - c->rp[2 * j + 1]);
            double jac[3] = {nx, ny, -nx * rpy + ny * rpx};
            double ae = fabs(e);
            double w = ae <= c->huber ? 1.0 : c->huber / (ae > 1e-12 ? ae : 1e-12);
            for (int u = 0; u < 3; u++) {
                double ju = jac[u] * w;
                for (int v = 0; v < 3; v++) a[3 * u + v] += ju * jac[v];
                b[u] += ju * e;
            }
            wsum += w;
            out->e[r] = e;
        }
        double d[3];
        if (!solve3(a, b, d)) return 0;
        for (int u = 0; u < 3; u++) x[u] += -d[u];
        memcpy(out->x, x, sizeof(x));
        memcpy(out->a, a, sizeof(a));
        out->w = wsum;
        out->ne = nr;
        have = 1;
        if (fabs(-d[2]) < 1e-5 && hypot(-d[0], -d[1]) < 1e-4) break;
    }
    return have;
}

static void copy_res(Res *dst, const Res *src) {
    memcpy(dst->x, src->x, sizeof(src->x));
    memcpy(dst->a, src->a, sizeof(src->a));
    dst->w = src->w;
    dst->ne = src->ne;
    memcpy(dst->e, src->e, (size_t)src->ne * sizeof(double));
}

/* icp(scan_points, scan_normals, ref_points, ref_normals, starts, max_dist, min_dist,
 *     iterations, cos_max, huber, x_out, a_out, e_out) -> None | (count, inlier_weight)
 *
 * scanmatch._icp_numpy: the winner's pose into x_out (3), Σ w JᵀJ into a_out (3 × 3), its
 * residuals into e_out[:count] (e_out has room for every scan sample). */
static PyObject *icp(PyObject *self, PyObject *args) {
    (void)self;
    PyObject *o[8];
    double max_dist, min_dist, cos_max, huber;
    int iterations;
    if (!PyArg_ParseTuple(args, "OOOOOddiddOOO", &o[0], &o[1], &o[2], &o[3], &o[4], &max_dist,
                          &min_dist, &iterations, &cos_max, &huber, &o[5], &o[6], &o[7]))
        return NULL;
    Buf bf[8];
    for (int i = 0; i < 8; i++) bf[i].held = 0;
    PyObject *res = NULL;
    Ctx c;
    memset(&c, 0, sizeof(c));
    Res *slots = NULL;
    double *ebuf = NULL;
    if (get_buffer(o[0], &bf[0], 8, -1, 0, 0, "scan_points") < 0) goto done;
    c.m = bf[0].view.len / 16;
    if (get_buffer(o[1], &bf[1], 8, 2 * c.m, 0, 0, "scan_normals") < 0) goto done;
    if (get_buffer(o[2], &bf[2], 8, -1, 0, 0, "ref_points") < 0) goto done;
    c.n = bf[2].view.len / 16;
    if (get_buffer(o[3], &bf[3], 8, 2 * c.n, 0, 0, "ref_normals") < 0) goto done;
    if (get_buffer(o[4], &bf[4], 8, -1, 0, 0, "starts") < 0) goto done;
    Py_ssize_t ns = bf[4].view.len / 24;
    if (get_buffer(o[5], &bf[5], 8, 3, 1, 0, "x_out") < 0) goto done;
    if (get_buffer(o[6], &bf[6], 8, 9, 1, 0, "a_out") < 0) goto done;
    if (get_buffer(o[7], &bf[7], 8, c.m, 1, 0, "e_out") < 0) goto done;
    if (c.n == 0 || c.m == 0 || ns == 0 || c.n > INT32_MAX / 2 || c.m > INT32_MAX / 2) {
        res = Py_None;
        Py_INCREF(res);
        goto done;
    }
    c.sp = bf[0].view.buf;
    c.sn = bf[1].view.buf;
    c.rp = bf[2].view.buf;
    c.rn = bf[3].view.buf;
    c.iterations = iterations;
    c.k = c.n < 3 ? (int)c.n : 3;
    c.cos_max = cos_max;
    c.huber = huber;
    c.ox = c.rp[0];
    c.oy = c.rp[1];
    for (Py_ssize_t i = 1; i < c.n; i++) {
        if (c.rp[2 * i] < c.ox) c.ox = c.rp[2 * i];
        if (c.rp[2 * i + 1] < c.oy) c.oy = c.rp[2 * i + 1];
    }
    uint32_t nb = 16;
    while (nb < 2 * (uint64_t)c.n && nb < (1u << 30)) nb <<= 1;
    c.mask = nb - 1;
    c.start = malloc((nb + 1) * sizeof(int32_t));
    c.order = malloc((size_t)c.n * sizeof(int32_t));
    c.cx = malloc((size_t)c.n * sizeof(int64_t));
    c.cy = malloc((size_t)c.n * sizeof(int64_t));
    c.cell = fmax(min_dist, max_dist / 16.0); /* at most 16 rings */
    c.row_i = malloc((size_t)c.m * sizeof(int32_t));
    c.row_j = malloc((size_t)c.m * sizeof(int32_t));
    Py_ssize_t nslot = 2 * ns + 1; /* live, next, and the round being run */
    slots = calloc((size_t)nslot, sizeof(Res));
    ebuf = malloc((size_t)(nslot * c.m) * sizeof(double));
    if (!c.start || !c.order || !c.cx || !c.cy || !c.row_i || !c.row_j || !slots || !ebuf) {
        PyErr_NoMemory();
        goto done;
    }
    for (Py_ssize_t s = 0; s < nslot; s++) slots[s].e = ebuf + s * c.m;
    {
        Res *live = slots, *nxt = slots + ns, *tmp = slots + 2 * ns;
        const double *st = bf[4].view.buf;
        Py_ssize_t nlive = ns;
        int first = 1;
        double dist = max_dist;
        build_grid(&c);
        while (nlive > 0) {
            Py_ssize_t nn = 0;
            for (Py_ssize_t s = 0; s < nlive; s++) {
                const double *xs = first ? st + 3 * s : live[s].x;
                if (!icp_round(&c, xs, dist, tmp)) continue;
                Py_ssize_t twin = -1;
                for (Py_ssize_t q = 0; q < nn && twin < 0; q++)
                    if (fabs(nxt[q].x[2] - tmp->x[2]) < 1e-4 &&
                        hypot(nxt[q].x[0] - tmp->x[0], nxt[q].x[1] - tmp->x[1]) < 1e-3)
                        twin = q;
                if (twin < 0)
                    copy_res(&nxt[nn++], tmp);
                else if (tmp->w > nxt[twin].w)
                    copy_res(&nxt[twin], tmp);
            }
            Res *sw = live;
            live = nxt;
            nxt = sw;
            nlive = nn;
            first = 0;
            if (dist <= min_dist) break;
            dist = 0.5 * dist > min_dist ? 0.5 * dist : min_dist;
        }
        if (nlive == 0) {
            res = Py_None;
            Py_INCREF(res);
            goto done;
        }
        Py_ssize_t best = 0;
        for (Py_ssize_t s = 1; s < nlive; s++)
            if (live[s].w > live[best].w) best = s;
        memcpy(bf[5].view.buf, live[best].x, 3 * sizeof(double));
        memcpy(bf[6].view.buf, live[best].a, 9 * sizeof(double));
        memcpy(bf[7].view.buf, live[best].e, (size_t)live[best].ne * sizeof(double));
        res = Py_BuildValue("(nd)", live[best].ne, live[best].w);
    }
done:
    release(bf, 8);
    free(c.start);
    free(c.order);
    free(c.cx);
    free(c.cy);
    free(c.row_i);
    free(c.row_j);
    free(slots);
    free(ebuf);
    return res;
}

/* ------------------------------------------------------------------ laser split */

static PyObject *math_hypot; /* Python's math.hypot (module init) */

/* extraction.laser._farthest: index in (i, j) of the point farthest from the chord i–j;
 * -1 with a Python exception set when math.hypot fails. */
static Py_ssize_t farthest(const double *p, Py_ssize_t i, Py_ssize_t j) {
    double ax = p[2 * i], ay = p[2 * i + 1];
    double dx = p[2 * j] - ax, dy = p[2 * j + 1] - ay;
    PyObject *h = PyObject_CallFunction(math_hypot, "dd", dx, dy);
    if (h == NULL) return -1;
    double norm = PyFloat_AsDouble(h);
    Py_DECREF(h);
    if (norm == -1.0 && PyErr_Occurred()) return -1;
    Py_ssize_t best = i + 1;
    double bv = 0.0;
    for (Py_ssize_t k = i + 1; k < j; k++) {
        double v = norm == 0.0 ? hypot(p[2 * k] - ax, p[2 * k + 1] - ay)
                               : fabs(dx * (p[2 * k + 1] - ay) - dy * (p[2 * k] - ax)) / norm;
        if (k == i + 1) {
            bv = v;
            if (v != v) break; /* numpy's argmax: the first NaN */
        } else if (v > bv || v != v) {
            bv = v;
            best = k;
            if (v != v) break;
        }
    }
    return best;
}

/* split_groups(points, rmse_max, split_first, out) -> groups
 *
 * extraction.laser._split_groups_numpy: the groups [i, j] into out (int64, 2 per group; room
 * for m − 1 groups). */
static PyObject *split_groups(PyObject *self, PyObject *args) {
    (void)self;
    PyObject *o[2];
    double rmse_max;
    int split_first;
    if (!PyArg_ParseTuple(args, "OdpO", &o[0], &rmse_max, &split_first, &o[1])) return NULL;
    Buf bf[2];
    bf[0].held = bf[1].held = 0;
    PyObject *res = NULL;
    double *c = NULL;
    if (get_buffer(o[0], &bf[0], 8, -1, 0, 0, "points") < 0) goto done;
    Py_ssize_t m = bf[0].view.len / 16;
    if (get_buffer(o[1], &bf[1], 8, m > 1 ? 2 * (m - 1) : 0, 1, 0, "out") < 0) goto done;
    {
        const double *p = bf[0].view.buf;
        int64_t *out = bf[1].view.buf;
        /* _prefix_rmse: cumulative x, y, x², y², xy about the first point, a zero row first */
        c = malloc((size_t)(5 * (m + 1)) * sizeof(double));
        if (!c) {
            PyErr_NoMemory();
            goto done;
        }
        for (int u = 0; u < 5; u++) c[u] = 0.0;
        for (Py_ssize_t i = 0; i < m; i++) {
            double qx = p[2 * i] - p[0], qy = p[2 * i + 1] - p[1];
            double v[5] = {qx, qy, qx * qx, qy * qy, qx * qy};
            for (int u = 0; u < 5; u++) c[5 * (i + 1) + u] = i == 0 ? v[u] : c[5 * i + u] + v[u];
        }
        Py_ssize_t ng = 0, start = 0;
        int first = split_first;
        while (start < m - 1) {
            Py_ssize_t end = m - 1;
            if (first && end - start >= 2) end = farthest(p, start, end);
            if (end < 0) goto done;
            first = 0;
            while (end - start >= 2) {
                const double *a = c + 5 * start, *b = c + 5 * (end + 1);
                double n = (double)(end - start + 1);
                double sx = b[0] - a[0], sy = b[1] - a[1];
                double sxx = b[2] - a[2] - sx * sx / n; /* eq. 4.9 */
                double syy = b[3] - a[3] - sy * sy / n; /* eq. 4.10 */
                double sxy = b[4] - a[4] - sx * sy / n; /* eq. 4.11 */
                double dd = syy - sxx;
                double sse = 0.5 * (sxx + syy - sqrt(4.0 * sxy * sxy + dd * dd)); /* 4.6 */
                double rmse = sqrt((0.0 > sse ? 0.0 : sse) / n);                 /* 4.12 */
                if (!(rmse >= rmse_max)) break;
                end = farthest(p, start, end);
                if (end < 0) goto done;
            }
            out[2 * ng] = start;
            out[2 * ng + 1] = end;
            ng++;
            start = end;
        }
        res = PyLong_FromSsize_t(ng);
    }
done:
    release(bf, 2);
    free(c);
    return res;
}

/* ------------------------------------------------------------------ corner phantoms */

/* numpy's remainder (npy_divmod's mod): fmod, moved to the divisor's sign */
static double np_remainder(double a, double b) {
    double mod = fmod(a, b);
    if (mod != 0.0) {
        if ((b < 0) != (mod < 0)) mod += b;
    } else {
        mod = copysign(0.0, b);
    }
    return mod;
}

/* landmarks.corners._angles of two directions */
static double angle_of(double a, double b) {
    double d = fabs(np_remainder(a - b + M_PI, 2.0 * M_PI) - M_PI);
    double e = M_PI - d;
    return (d != d || d <= e) ? d : e; /* np.minimum */
}

/* landmarks.corners._intersections of one pair of lines (ρ, cos θ, sin θ); 0 when (nearly)
 * parallel */
static int intersect(double rho_a, double ca, double sa, double rho_b, double cb, double sb,
                     double *x, double *y) {
    double det = ca * sb - sa * cb;
    int ok = fabs(det) >= 1e-9;
    double safe = ok ? det : 1.0;
    *x = (rho_a * sb - rho_b * sa) / safe;
    *y = (rho_b * ca - rho_a * cb) / safe;
    return ok;
}

/* landmarks.corners._point_segments of one point and one segment (x1, y1, x2, y2) */
static double point_segment(double px, double py, const double *sg) {
    double dx = sg[2] - sg[0], dy = sg[3] - sg[1];
    double ll = dx * dx + dy * dy;
    double u = ((px - sg[0]) * dx + (py - sg[1]) * dy) / (ll > 0.0 ? ll : 1.0);
    u = u != u ? u : (u < 0.0 ? 0.0 : (u > 1.0 ? 1.0 : u)); /* np.clip */
    if (!(ll > 0.0)) u = 0.0;
    double fx = sg[0] + u * dx, fy = sg[1] + u * dy;
    return hypot(px - fx, py - fy);
}

/* corner_flags(ids, theta, rho, seg, length, centre, is_wall, cand, wall_ratio, reach, line_tol,
 *              radius, min_angle, one_max, wall_angle_min, slack, flag_out)
 *
 * landmarks.corners._corner_flags_numpy: which candidates cand (indices into the walls) are
 * corner phantoms among the walls (is_wall: uint8 per wall, which may serve as walls). */
static PyObject *corner_flags(PyObject *self, PyObject *args) {
    (void)self;
    PyObject *o[9];
    double wall_ratio, reach, line_tol, radius, min_angle, one_max, wall_angle_min, slack;
    if (!PyArg_ParseTuple(args, "OOOOOOOOddddddddO", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5],
                          &o[6], &o[7], &wall_ratio, &reach, &line_tol, &radius, &min_angle,
                          &one_max, &wall_angle_min, &slack, &o[8]))
        return NULL;
    Buf bf[9];
    for (int i = 0; i < 9; i++) bf[i].held = 0;
    PyObject *res = NULL;
    uint8_t *use = NULL, *rowuse = NULL;
    double *wcs = NULL, *cs = NULL;
    uint64_t *bits = NULL;
    if (get_buffer(o[0], &bf[0], 8, -1, 0, 0, "ids") < 0) goto done;
    Py_ssize_t nw = bf[0].view.len / 8;
    if (get_buffer(o[1], &bf[1], 8, nw, 0, 0, "theta") < 0) goto done;
    if (get_buffer(o[2], &bf[2], 8, nw, 0, 0, "rho") < 0) goto done;
    if (get_buffer(o[3], &bf[3], 8, 4 * nw, 0, 0, "seg") < 0) goto done;
    if (get_buffer(o[4], &bf[4], 8, nw, 0, 0, "length") < 0) goto done;
    if (get_buffer(o[5], &bf[5], 8, 2 * nw, 0, 0, "centre") < 0) goto done;
    if (get_buffer(o[6], &bf[6], 1, nw, 0, 0, "is_wall") < 0) goto done;
    if (get_buffer(o[7], &bf[7], 8, -1, 0, 0, "cand") < 0) goto done;
    Py_ssize_t ns = bf[7].view.len / 8;
    if (get_buffer(o[8], &bf[8], 1, ns, 1, 0, "flag_out") < 0) goto done;
    {
        const int64_t *ids = bf[0].view.buf, *cand = bf[7].view.buf;
        const double *th = bf[1].view.buf, *rho = bf[2].view.buf, *seg = bf[3].view.buf;
        const double *len = bf[4].view.buf, *cen = bf[5].view.buf;
        const uint8_t *is_wall = bf[6].view.buf;
        uint8_t *flag = bf[8].view.buf;
        for (Py_ssize_t s = 0; s < ns; s++) {
            if (cand[s] < 0 || cand[s] >= nw) {
                PyErr_SetString(PyExc_IndexError, "cand: segment out of range");
                goto done;
            }
        }
        use = calloc((size_t)(ns * nw) + 1, 1);
        rowuse = calloc((size_t)nw + 1, 1);
        wcs = malloc((size_t)(2 * nw + 1) * sizeof(double));
        cs = malloc((size_t)(2 * ns + 1) * sizeof(double));
        if (!use || !rowuse || !wcs || !cs) {
            PyErr_NoMemory();
            goto done;
        }
        for (Py_ssize_t w = 0; w < nw; w++) {
            wcs[2 * w] = cos(th[w]);
            wcs[2 * w + 1] = sin(th[w]);
        }
        memset(flag, 0, (size_t)ns);
        for (Py_ssize_t s = 0; s < ns; s++) {
            int64_t k = cand[s];
            const double *e = seg + 4 * k;
            double mx = (e[0] + e[2]) / 2.0, my = (e[1] + e[3]) / 2.0; /* ends.mean(axis=1) */
            double reach_s = reach + radius + len[k];
            double ths = th[k], rhos = rho[k], sn = sin(ths), cn = cos(ths);
            cs[2 * s] = cn;
            cs[2 * s + 1] = sn;
            double se0 = -e[0] * sn + e[1] * cn, se1 = -e[2] * sn + e[3] * cn;
            double se_lo = se0 <= se1 ? se0 : se1, se_hi = se0 >= se1 ? se0 : se1;
            double margin = line_tol / 3.0;
            for (Py_ssize_t w = 0; w < nw; w++) {
                double d = hypot(cen[2 * w] - mx, cen[2 * w + 1] - my);
                int u = ids[w] != ids[k] && len[w] >= wall_ratio * len[k] &&
                        d - 0.5 * len[w] <= reach_s + slack && is_wall[w];
                double a = u ? angle_of(ths, th[w]) : 0.0;
                u = u && a >= min_angle;
                use[s * nw + w] = (uint8_t)u;
                /* one wall: s crosses it */
                if (u && !flag[s] && a <= one_max) {
                    double x, y;
                    int ok = intersect(rhos, cn, sn, rho[w], wcs[2 * w], wcs[2 * w + 1], &x, &y);
                    double sx = -x * sn + y * cn;
                    if (ok && sx >= se_lo + margin && sx <= se_hi - margin &&
                        point_segment(x, y, seg + 4 * w) <= line_tol)
                        flag[s] = 1;
                }
            }
        }
        /* two walls at least 60° apart meeting near s, among the walls any s not flagged by
         * one wall may use: per wall the bit set of those rows using it; a pair no row uses
         * both of can flag none, so its corner is not computed */
        Py_ssize_t words = (ns + 63) / 64, ncols = 0;
        bits = calloc((size_t)(nw * words) + 1, sizeof(uint64_t));
        if (!bits) {
            PyErr_NoMemory();
            goto done;
        }
        for (Py_ssize_t s = 0; s < ns; s++) {
            if (flag[s]) continue;
            for (Py_ssize_t w = 0; w < nw; w++)
                if (use[s * nw + w]) bits[w * words + s / 64] |= (uint64_t)1 << (s % 64);
        }
        for (Py_ssize_t w = 0; w < nw; w++) {
            for (Py_ssize_t q = 0; q < words; q++) rowuse[w] |= bits[w * words + q] != 0;
            ncols += rowuse[w];
        }
        if (ncols >= 2) {
            for (Py_ssize_t i = 0; i < nw; i++) {
                if (!rowuse[i]) continue;
                for (Py_ssize_t j = i + 1; j < nw; j++) {
                    if (!rowuse[j]) continue;
                    int any = 0;
                    for (Py_ssize_t q = 0; q < words && !any; q++)
                        any = (bits[i * words + q] & bits[j * words + q]) != 0;
                    if (!any) continue;
                    if (!(angle_of(th[i], th[j]) >= wall_angle_min)) continue;
                    double cx, cy;
                    if (!intersect(rho[i], wcs[2 * i], wcs[2 * i + 1], rho[j], wcs[2 * j],
                                   wcs[2 * j + 1], &cx, &cy))
                        continue;
                    if (!(point_segment(cx, cy, seg + 4 * i) <= reach &&
                          point_segment(cx, cy, seg + 4 * j) <= reach))
                        continue;
                    for (Py_ssize_t q = 0; q < words; q++) {
                        uint64_t both = bits[i * words + q] & bits[j * words + q];
                        while (both) {
                            Py_ssize_t s = q * 64 + __builtin_ctzll(both);
                            both &= both - 1;
                            int64_t k = cand[s];
                            double dist = fabs(cx * cs[2 * s] + cy * cs[2 * s + 1] - rho[k]);
                            if (dist <= line_tol && point_segment(cx, cy, seg + 4 * k) <= radius)
                                flag[s] = 2; /* by the pair rule */
                        }
                    }
                }
            }
        }
        for (Py_ssize_t s = 0; s < ns; s++) flag[s] = flag[s] != 0;
        Py_INCREF(Py_None);
        res = Py_None;
    }
done:
    release(bf, 9);
    free(use);
    free(rowuse);
    free(wcs);
    free(cs);
    free(bits);
    return res;
}

/* ------------------------------------------------------------------ SLAM explore pass */

/* geometry.lines.wrap_angle: math.remainder(a, 2π) (IEEE remainder, exact: the C library's),
 * −π moved to π */
static double wrap(double a) {
    double w = remainder(a, 2.0 * M_PI);
    return w == -M_PI ? M_PI : w;
}

/* Python's min(a, b) and max(a, b): the first unless the second is smaller / larger */
static double pmin(double a, double b) { return b < a ? b : a; }
static double pmax(double a, double b) { return b > a ? b : a; }

/* 2×2 solve a x = b by LAPACK dgesv's steps (partial pivoting, the multiplier by the pivot's
 * reciprocal; `recip`: the back substitution by the reciprocals of the diagonal too, as
 * OpenBLAS's dgetrs does for more than one right-hand side (dtrsm), else divided (dtrsv));
 * 0 when dgesv reports a singular matrix (an exactly zero pivot) */
static int solve2(const double a[4], const double b[2], double x[2], int recip) {
    double a00 = a[0], a01 = a[1], a10 = a[2], a11 = a[3], b0 = b[0], b1 = b[1];
    if (fabs(a10) > fabs(a00)) { /* idamax: the first of the largest */
        double t;
        t = a00, a00 = a10, a10 = t;
        t = a01, a01 = a11, a11 = t;
        t = b0, b0 = b1, b1 = t;
    }
    if (a00 == 0.0) return 0;
    double l = a10 * (1.0 / a00);
    double u11 = a11 - l * a01;
    if (u11 == 0.0) return 0;
    double y1 = b1 - l * b0;
    x[1] = recip ? y1 * (1.0 / u11) : y1 / u11;
    x[0] = recip ? (b0 - a01 * x[1]) * (1.0 / a00) : (b0 - a01 * x[1]) / a00;
    return 1;
}

/* j c jᵀ symmetrised (geometry.lines._finish) for j = [[j00, j01], [0, 1]]: numpy's 2 × 2
 * products as OpenBLAS's Haswell kernel forms them, r_ij = fma(x_i1, y_1j, x_i0 y_0j) (the
 * same figures to the bit on this machine; elsewhere to rounding) */
static double mm2(double x0, double x1, double y0, double y1) { return fma(x1, y1, x0 * y0); }

static void jcj(double j00, double j01, const double c[4], double out[4]) {
    double t00 = mm2(j00, j01, c[0], c[2]), t01 = mm2(j00, j01, c[1], c[3]);
    double t10 = mm2(0.0, 1.0, c[0], c[2]), t11 = mm2(0.0, 1.0, c[1], c[3]);
    double o00 = mm2(t00, t01, j00, j01), o01 = mm2(t00, t01, 0.0, 1.0);
    double o10 = mm2(t10, t11, j00, j01), o11 = mm2(t10, t11, 0.0, 1.0);
    out[0] = 0.5 * (o00 + o00);
    out[1] = 0.5 * (o01 + o10);
    out[2] = 0.5 * (o10 + o01);
    out[3] = 0.5 * (o11 + o11);
}

/* Line.to_robot of (ρ, θ) with covariance c at the pose (x, y, 0): the line and its cov */
static void to_robot0(double rho, double th, const double c[4], double x, double y,
                      double *r_out, double *t_out, double cov[4]) {
    double rr = rho - x * cos(th) - y * sin(th);
    double j00 = 1.0, j01 = x * sin(th) - y * cos(th);
    double tr = th - 0.0;
    if (rr < 0.0) { /* _finish: the row of ρ negated; Line.normalized */
        j00 = -j00;
        j01 = -j01;
        *r_out = -rr;
        tr = tr + M_PI;
    } else {
        *r_out = rr;
    }
    *t_out = wrap(tr);
    jcj(j00, j01, c, cov);
}

/* landmarks.segments.mahalanobis2 about (mx, my) */
static double mahalanobis2(double rho1, double th1, const double c1[4], double rho2,
                           double th2, const double c2[4], double mx, double my) {
    double r1, t1, p1[4], r2, t2, p2[4];
    to_robot0(rho1, th1, c1, mx, my, &r1, &t1, p1);
    to_robot0(rho2, th2, c2, mx, my, &r2, &t2, p2);
    double d = wrap(t2 - t1); /* segments.align to t1 */
    if (fabs(d) > 0.5 * M_PI) {
        r2 = -r2;
        d = wrap(d + M_PI);
        p2[1] = -p2[1];
        p2[2] = -p2[2];
    }
    t2 = t1 + d;
    double diff[2] = {r2 - r1, t2 - t1};
    double s[4] = {p1[0] + p2[0], p1[1] + p2[1], p1[2] + p2[2], p1[3] + p2[3]};
    double xs[2];
    if (!solve2(s, diff, xs, 0)) return INFINITY;
    return diff[0] * xs[0] + diff[1] * xs[1];
}

/* landmarks.segments.similar (its _similar_two) of map segment a — ρ, θ, end points
 * a[2..5], covariance a[6..9] — and a new line (ρ, θ, cov, two end points e): the score,
 * or −1 for None */
static double similar2(const double *a, double rho, double th, const double *cov,
                       const double *e, double ds, double theta_s, double dp, double gate) {
    double dth = fabs(wrap(th - a[1]));
    dth = pmin(dth, M_PI - dth);
    if (dth >= 3.0 * theta_s) return -1.0;
    double c = cos(a[1]), s = sin(a[1]);
    double x1 = e[0], y1 = e[1], x2 = e[2], y2 = e[3];
    double sa1 = -a[2] * s + a[3] * c, sa2 = -a[4] * s + a[5] * c;
    double sn1 = -x1 * s + y1 * c, sn2 = -x2 * s + y2 * c;
    double gap = pmax(pmax(pmin(sn1, sn2) - pmax(sa1, sa2), pmin(sa1, sa2) - pmax(sn1, sn2)),
                      0.0);
    if (gap > dp) return -1.0;
    double mx = (x1 + x2) / 2.0, my = (y1 + y2) / 2.0;
    if (fabs(mx * c + my * s - a[0]) >= ds) return -1.0;
    double d1 = fabs(x1 * c + y1 * s - a[0]), d2 = fabs(x2 * c + y2 * s - a[0]);
    if (dth < theta_s && pmax(d1, d2) < ds) return (d1 + d2) / 2.0;
    if (gate <= 0.0) return -1.0;
    double m2 = mahalanobis2(a[0], a[1], a + 6, rho, th, cov, mx, my);
    return m2 < gate ? (d1 + d2) / 2.0 : -1.0;
}

#define EXT_KEEP 8 /* landmarks.segments.EXT_KEEP */
#define POOL_W 11  /* pool row: ρ, θ, p1, p2, cov (4), last_t */
#define WALL_W 10  /* wall row: ρ, θ, p1, p2, cov (4) */
#define ITEM_W 10  /* item row: ρ, θ, cov (4), two end points */

/* segments.outermost of the n points pts (≤ 2 EXT_KEEP + 2) on the line of normal angle θ,
 * into out: all when n ≤ 2 EXT_KEEP, else the EXT_KEEP with the smallest and the EXT_KEEP
 * with the largest projections in a stable order (np.argsort kind="stable"); the count */
static int outermost(double th, const double *pts, int n, double *out) {
    if (n <= 2 * EXT_KEEP) {
        memmove(out, pts, (size_t)(2 * n) * sizeof(double));
        return n;
    }
    double sn = sin(th), c = cos(th), s[2 * EXT_KEEP + 2];
    int order[2 * EXT_KEEP + 2];
    for (int i = 0; i < n; i++) {
        s[i] = -pts[2 * i] * sn + pts[2 * i + 1] * c;
        int k = i;
        while (k > 0 && s[order[k - 1]] > s[i]) { /* insertion: stable */
            order[k] = order[k - 1];
            k--;
        }
        order[k] = i;
    }
    double tmp[4 * EXT_KEEP];
    for (int i = 0; i < EXT_KEEP; i++) {
        tmp[2 * i] = pts[2 * order[i]], tmp[2 * i + 1] = pts[2 * order[i] + 1];
        int h = order[n - EXT_KEEP + i];
        tmp[2 * (EXT_KEEP + i)] = pts[2 * h], tmp[2 * (EXT_KEEP + i) + 1] = pts[2 * h + 1];
    }
    memcpy(out, tmp, sizeof(tmp));
    return 2 * EXT_KEEP;
}

/* segments.merge_into of pool row a (its end points ext, next of them) and the item (ρ, θ,
 * cov, end points e) at time t: a, ext and next updated in place */
static void merge_into(double *a, double *ext, int64_t *next, double rho, double th,
                       const double *cov, const double *e, double t, double floor_r,
                       double floor_t) {
    /* segments.align to a's θ */
    double d = wrap(th - a[1]);
    double c2[4] = {cov[0], cov[1], cov[2], cov[3]};
    double r2 = rho;
    if (fabs(d) > 0.5 * M_PI) {
        r2 = -r2;
        d = wrap(d + M_PI);
        c2[1] = -c2[1];
        c2[2] = -c2[2];
    }
    double t2 = a[1] + d;
    /* kalman_merge: K = P1 S⁻¹ (solve(Sᵀ, P1ᵀ)ᵀ), u = u1 + K Δ, P = P1 − K P1 */
    const double *p1 = a + 6;
    double u0 = a[0], u1 = a[1], p[4] = {p1[0], p1[1], p1[2], p1[3]};
    double st[4] = {p1[0] + c2[0], p1[2] + c2[2], p1[1] + c2[1], p1[3] + c2[3]}; /* Sᵀ */
    double k[4], col[2], b[2];
    int ok = 1;
    for (int j = 0; j < 2 && ok; j++) { /* Sᵀ Kᵀ = P1ᵀ column by column: K's row j */
        b[0] = p1[j * 2 + 0], b[1] = p1[j * 2 + 1]; /* P1ᵀ's column j = P1's row j */
        ok = solve2(st, b, col, 1); /* dgesv with both columns of P1ᵀ */
        k[j * 2 + 0] = col[0], k[j * 2 + 1] = col[1];
    }
    if (ok) {
        double df0 = r2 - a[0], df1 = wrap(t2 - a[1]);
        u0 = a[0] + (k[0] * df0 + k[1] * df1);
        u1 = a[1] + (k[2] * df0 + k[3] * df1);
        /* K P1 as numpy's 2 × 2 product (mm2); K Δ as its product with a vector, plain */
        double q00 = p1[0] - mm2(k[0], k[1], p1[0], p1[2]);
        double q01 = p1[1] - mm2(k[0], k[1], p1[1], p1[3]);
        double q10 = p1[2] - mm2(k[2], k[3], p1[0], p1[2]);
        double q11 = p1[3] - mm2(k[2], k[3], p1[1], p1[3]);
        p[0] = 0.5 * (q00 + q00);
        p[1] = 0.5 * (q01 + q10);
        p[2] = 0.5 * (q10 + q01);
        p[3] = 0.5 * (q11 + q11);
    }
    /* segments.normalize, floor_cov */
    double r = u0, h = u1;
    if (r < 0.0) {
        r = -r;
        h = h + M_PI;
        p[1] = -p[1];
        p[2] = -p[2];
    }
    h = wrap(h);
    p[0] = pmax(p[0], floor_r * floor_r);
    p[3] = pmax(p[3], floor_t * floor_t);
    /* the extent of a's and the new end points (merge_into's scalar form), at() */
    double sn = sin(h), c = cos(h);
    double sv[4] = {-a[2] * sn + a[3] * c, -a[4] * sn + a[5] * c, -e[0] * sn + e[1] * c,
                    -e[2] * sn + e[3] * c};
    double lo = sv[0], hi = sv[0];
    for (int i = 1; i < 4; i++) {
        lo = pmin(lo, sv[i]);
        hi = pmax(hi, sv[i]);
    }
    double ac = cos(h), an = sin(h);
    a[2] = r * ac - lo * an, a[3] = r * an + lo * ac;
    a[4] = r * ac - hi * an, a[5] = r * an + hi * ac;
    a[0] = r, a[1] = h;
    a[6] = p[0], a[7] = p[1], a[8] = p[2], a[9] = p[3];
    a[10] = pmax(a[10], t);
    /* ext = outermost(line, vstack([a.ext, ends])) */
    int n = (int)*next;
    ext[2 * n] = e[0], ext[2 * n + 1] = e[1], ext[2 * n + 2] = e[2], ext[2 * n + 3] = e[3];
    *next = outermost(h, ext, n + 2, ext);
}

/* explore(items, walls, n_walls, pool, ext, ints, n_pool, start, params, act) -> (stop, n_pool)
 *
 * The loop of CoupledSlam._explore_pass_numpy over the items from `start` (the lines of this
 * cycle in the world frame, ITEM_W columns): a line similar to a wall (the targets and the
 * stored targets near, WALL_W columns) is dropped (act −1); else it merges into the most
 * similar candidate of the pool (act: that row) or joins it (act −2). Stops after a merge
 * that makes a candidate a promotion candidate (observations ≥ promote and length ≥
 * min_length; the length by Python's math.hypot, as MapLine.length's math.dist): the
 * caller decides on it (corner rules, new target) and calls again from stop + 1; stop =
 * len(items) when done. The pool rows (POOL_W), end points (ext, (cap, 2 EXT_KEEP + 2, 2))
 * and ints (observations, end point count) are updated in place, n_pool is the new count.
 * params: ds, θs, dp, gate, σρ floor, σθ floor, min_length, promote, t. */
static PyObject *explore(PyObject *self, PyObject *args) {
    (void)self;
    PyObject *o[7];
    Py_ssize_t n_walls, n_pool, start;
    if (!PyArg_ParseTuple(args, "OOnOOOnnOO", &o[0], &o[1], &n_walls, &o[2], &o[3], &o[4],
                          &n_pool, &start, &o[5], &o[6]))
        return NULL;
    Buf bf[7];
    for (int i = 0; i < 7; i++) bf[i].held = 0;
    PyObject *res = NULL;
    if (get_buffer(o[0], &bf[0], 8, -1, 0, 0, "items") < 0) goto done;
    Py_ssize_t ni = bf[0].view.len / (8 * ITEM_W);
    if (get_buffer(o[1], &bf[1], 8, -1, 0, 0, "walls") < 0) goto done;
    if (get_buffer(o[2], &bf[2], 8, -1, 1, 0, "pool") < 0) goto done;
    Py_ssize_t cap = bf[2].view.len / (8 * POOL_W);
    if (get_buffer(o[3], &bf[3], 8, cap * 2 * (2 * EXT_KEEP + 2), 1, 0, "ext") < 0) goto done;
    if (get_buffer(o[4], &bf[4], 8, cap * 2, 1, 0, "ints") < 0) goto done;
    if (get_buffer(o[5], &bf[5], 8, 9, 0, 0, "params") < 0) goto done;
    if (get_buffer(o[6], &bf[6], 8, ni, 1, 0, "act") < 0) goto done;
    /* every count from Python checked before use (a pool row holds at most 2 EXT_KEEP end
     * points; merge_into appends two and outermost keeps 2 EXT_KEEP of them) */
    if (n_walls < 0 || n_pool < 0 || start < 0 || start > ni
        || n_walls > bf[1].view.len / (WALL_W * 8) || n_pool > cap
        || n_pool + ni - start > cap || bf[0].view.len % (ITEM_W * 8) != 0) {
        PyErr_SetString(PyExc_ValueError, "explore: walls, items or pool beyond their arrays");
        goto done;
    }
    for (Py_ssize_t k = 0; k < n_pool; k++) {
        int64_t cnt = ((const int64_t *)bf[4].view.buf)[2 * k + 1];
        if (cnt < 0 || cnt > 2 * EXT_KEEP) {
            PyErr_SetString(PyExc_ValueError, "explore: a pool row's end-point count is out of range");
            goto done;
        }
    }
    {
        const double *it = bf[0].view.buf, *wl = bf[1].view.buf, *pr = bf[5].view.buf;
        double *pool = bf[2].view.buf, *ext = bf[3].view.buf;
        int64_t *ints = bf[4].view.buf, *act = bf[6].view.buf;
        double ds = pr[0], theta_s = pr[1], dp = pr[2], gate = pr[3], fr = pr[4], ft = pr[5];
        double min_length = pr[6], t = pr[8];
        int64_t promote = (int64_t)pr[7];
        const Py_ssize_t ew = 2 * (2 * EXT_KEEP + 2);
        Py_ssize_t col = start;
        for (; col < ni; col++) {
            const double *x = it + ITEM_W * col;
            double rho = x[0], th = x[1];
            const double *cov = x + 2, *e = x + 6;
            int wall = 0;
            for (Py_ssize_t j = 0; j < n_walls && !wall; j++)
                wall = similar2(wl + WALL_W * j, rho, th, cov, e, ds, theta_s, dp, gate) >= 0.0;
            if (wall) {
                act[col] = -1;
                continue;
            }
            Py_ssize_t best = -1;
            double best_s = 0.0;
            for (Py_ssize_t k = 0; k < n_pool; k++) {
                double sc = similar2(pool + POOL_W * k, rho, th, cov, e, ds, theta_s, dp, gate);
                if (sc >= 0.0 && (best < 0 || sc < best_s)) best = k, best_s = sc;
            }
            if (best < 0) { /* a new candidate: the item as a MapLine (extent of its ends) */
                double *a = pool + POOL_W * n_pool;
                double sn = sin(th), c = cos(th);
                double s1 = -e[0] * sn + e[1] * c, s2 = -e[2] * sn + e[3] * c;
                double lo = pmin(s1, s2), hi = pmax(s1, s2), ac = cos(th), an = sin(th);
                a[0] = rho, a[1] = th;
                a[2] = rho * ac - lo * an, a[3] = rho * an + lo * ac;
                a[4] = rho * ac - hi * an, a[5] = rho * an + hi * ac;
                for (int u = 0; u < 4; u++) a[6 + u] = cov[u];
                a[10] = t;
                memcpy(ext + ew * n_pool, e, 4 * sizeof(double));
                ints[2 * n_pool] = 1, ints[2 * n_pool + 1] = 2;
                n_pool++;
                act[col] = -2;
                continue;
            }
            double *a = pool + POOL_W * best;
            merge_into(a, ext + ew * best, ints + 2 * best + 1, rho, th, cov, e, t, fr, ft);
            ints[2 * best] += 1;
            act[col] = best;
            if (ints[2 * best] >= promote) {
                PyObject *h = PyObject_CallFunction(math_hypot, "dd", a[2] - a[4], a[3] - a[5]);
                if (h == NULL) goto done;
                double len = PyFloat_AsDouble(h);
                Py_DECREF(h);
                if (len == -1.0 && PyErr_Occurred()) goto done;
                if (len >= min_length) break;
            }
        }
        res = Py_BuildValue("nn", col, n_pool);
    }
done:
    release(bf, 7);
    return res;
}
/* ------------------------------------------------------------------ lines to the world frame */

/* numpy's matmul of small stacked matrices as OpenBLAS's Haswell kernel forms each entry: the
 * first product, then a fused multiply-add per further term (k = 2 or 3) */
static double dot_fwd(const double *x, Py_ssize_t xs, const double *y, Py_ssize_t ys, int k) {
    double acc = x[0] * y[0];
    for (int l = 1; l < k; l++) acc = fma(x[l * xs], y[l * ys], acc);
    return acc;
}

/* lines_to_world(lines, poses, cov, ends, pose_cov, floor_rho, floor_theta, out)
 *
 * landmarks.transform.segments_to_world's arithmetic for n segments (the same operations in
 * the same order; numpy's stacked 2 × 2 and 2 × 3 products as dot_fwd): lines (n, 2) robot
 * frame ρ, θ; poses (n, 3) the measurement poses; cov (n, 2, 2); ends (n, 2, 2) robot frame;
 * pose_cov (3, 3). out (n, 10): the world ρ, θ, covariance (4) and end points projected
 * onto the world line (4), the rows of explore's items. */
static PyObject *lines_to_world(PyObject *self, PyObject *args) {
    (void)self;
    PyObject *o[6];
    double fr, ft;
    if (!PyArg_ParseTuple(args, "OOOOOddO", &o[0], &o[1], &o[2], &o[3], &o[4], &fr, &ft, &o[5]))
        return NULL;
    Buf bf[6];
    for (int i = 0; i < 6; i++) bf[i].held = 0;
    PyObject *res = NULL;
    if (get_buffer(o[0], &bf[0], 8, -1, 0, 0, "lines") < 0) goto done;
    Py_ssize_t n = bf[0].view.len / 16;
    if (get_buffer(o[1], &bf[1], 8, 3 * n, 0, 0, "poses") < 0) goto done;
    if (get_buffer(o[2], &bf[2], 8, 4 * n, 0, 0, "cov") < 0) goto done;
    if (get_buffer(o[3], &bf[3], 8, 4 * n, 0, 0, "ends") < 0) goto done;
    if (get_buffer(o[4], &bf[4], 8, 9, 0, 0, "pose_cov") < 0) goto done;
    if (get_buffer(o[5], &bf[5], 8, 10 * n, 1, 0, "out") < 0) goto done;
    {
        const double *ln = bf[0].view.buf, *ps = bf[1].view.buf, *cv = bf[2].view.buf;
        const double *en = bf[3].view.buf, *pc = bf[4].view.buf;
        double *out = bf[5].view.buf;
        for (Py_ssize_t m = 0; m < n; m++) {
            double rho_r = ln[2 * m], th_r = ln[2 * m + 1];
            double px = ps[3 * m], py = ps[3 * m + 1], ph = ps[3 * m + 2];
            const double *c_r = cv + 4 * m, *e = en + 4 * m;
            double *r = out + 10 * m;
            /* Line.to_world and its _finish */
            double tw = th_r + ph;
            double c = cos(tw), s = sin(tw);
            double rw = rho_r + px * c + py * s;
            int flip = rw < 0.0;
            double lever = -px * s + py * c;
            double j[4] = {1.0, lever, 0.0, 1.0};
            if (flip) j[0] = -j[0], j[1] = -j[1];
            double rho_w = flip ? -rw : rw;
            double th_w = wrap(flip ? tw + M_PI : tw);
            double t[4], w[4]; /* j cov, then (j cov) jᵀ */
            for (int a = 0; a < 2; a++)
                for (int b = 0; b < 2; b++) t[2 * a + b] = dot_fwd(j + 2 * a, 1, c_r + b, 2, 2);
            for (int a = 0; a < 2; a++)
                for (int b = 0; b < 2; b++) w[2 * a + b] = dot_fwd(t + 2 * a, 1, j + 2 * b, 1, 2);
            double cw[4] = {0.5 * (w[0] + w[0]), 0.5 * (w[1] + w[2]), 0.5 * (w[2] + w[1]),
                            0.5 * (w[3] + w[3])};
            /* line_to_world: the pose's covariance by jacobian_to_world_wrt_pose */
            double jp[6] = {c, s, lever, 0.0, 0.0, 1.0};
            if (flip) jp[0] = -jp[0], jp[1] = -jp[1], jp[2] = -jp[2];
            double u[6], q[4];
            for (int a = 0; a < 2; a++)
                for (int b = 0; b < 3; b++) u[3 * a + b] = dot_fwd(jp + 3 * a, 1, pc + b, 3, 3);
            for (int a = 0; a < 2; a++)
                for (int b = 0; b < 2; b++) q[2 * a + b] = dot_fwd(u + 3 * a, 1, jp + 3 * b, 1, 3);
            double v[4] = {cw[0] + q[0], cw[1] + q[1], cw[2] + q[2], cw[3] + q[3]};
            double f[4] = {0.5 * (v[0] + v[0]), 0.5 * (v[1] + v[2]), 0.5 * (v[2] + v[1]),
                           0.5 * (v[3] + v[3])};
            /* floor_cov (np.maximum) */
            double f0 = fr * fr, f1 = ft * ft;
            if (!(f[0] >= f0) && f[0] == f[0]) f[0] = f0;
            if (!(f[3] >= f1) && f[3] == f[3]) f[3] = f1;
            /* Pose2.to_world of the end points, then Line.project onto the world line */
            double cp = cos(ph), sp = sin(ph), cn = cos(th_w), sn = sin(th_w);
            r[0] = rho_w, r[1] = th_w;
            r[2] = f[0], r[3] = f[1], r[4] = f[2], r[5] = f[3];
            for (int k = 0; k < 2; k++) {
                double ex = px + cp * e[2 * k] - sp * e[2 * k + 1];
                double ey = py + sp * e[2 * k] + cp * e[2 * k + 1];
                double d = ex * cn + ey * sn - rho_w;
                r[6 + 2 * k] = ex - d * cn;
                r[7 + 2 * k] = ey - d * sn;
            }
        }
        Py_INCREF(Py_None);
        res = Py_None;
    }
done:
    release(bf, 6);
    return res;
}
/* ------------------------------------------------------------------ point to segments */

/* segment_distances(pos, seg, out): landmarks.bookkeeping._segment_distances_numpy, the
 * distance of the point pos (2,) to each segment of seg (n, 2, 2), into out (n,): the same
 * operations (einsum's two-term sums plain, np.clip as max then min, np.hypot the C
 * library's), the same figures to the bit. */
static PyObject *segment_distances(PyObject *self, PyObject *args) {
    (void)self;
    PyObject *o[3];
    if (!PyArg_ParseTuple(args, "OOO", &o[0], &o[1], &o[2])) return NULL;
    Buf bf[3];
    for (int i = 0; i < 3; i++) bf[i].held = 0;
    PyObject *res = NULL;
    if (get_buffer(o[0], &bf[0], 8, 2, 0, 0, "pos") < 0) goto done;
    if (get_buffer(o[1], &bf[1], 8, -1, 0, 0, "seg") < 0) goto done;
    Py_ssize_t n = bf[1].view.len / 32;
    if (get_buffer(o[2], &bf[2], 8, n, 1, 0, "out") < 0) goto done;
    {
        const double *p = bf[0].view.buf, *sg = bf[1].view.buf;
        double *out = bf[2].view.buf;
        double px = p[0], py = p[1];
        for (Py_ssize_t i = 0; i < n; i++) {
            const double *s = sg + 4 * i;
            double abx = s[2] - s[0], aby = s[3] - s[1];
            double ll = abx * abx + aby * aby;
            double u = ((px - s[0]) * abx + (py - s[1]) * aby) / (ll > 0.0 ? ll : 1.0);
            u = ll > 0.0 ? u : 0.0;
            u = u != u ? u : (u > 0.0 ? u : 0.0); /* np.maximum(u, 0) */
            u = u != u ? u : (u < 1.0 ? u : 1.0); /* np.minimum(u, 1) */
            double fx = s[0] + u * abx, fy = s[1] + u * aby;
            out[i] = hypot(fx - px, fy - py);
        }
        Py_INCREF(Py_None);
        res = Py_None;
    }
done:
    release(bf, 3);
    return res;
}


/* ------------------------------------------------------------------ corner rule of the EKF */

/* geometry.lines.wrap_angles of one value: numpy's remainder(a + π, 2π) − π, ≤ −π moved by 2π */
static double wrap_np(double a) {
    double w = np_remainder(a + M_PI, 2.0 * M_PI) - M_PI;
    return w <= -M_PI ? w + 2.0 * M_PI : w;
}

/* np.maximum (NaN propagates) and np.sign */
static double np_max(double a, double b) { return (a >= b || a != a) ? a : b; }
static double np_sign(double a) { return a > 0.0 ? 1.0 : (a < 0.0 ? -1.0 : (a == 0.0 ? 0.0 : a)); }

/* localization.matching._corner_refused_numpy after the per-map geometry, operation for
 * operation (numpy's arctan2, hypot and remainder are the C library's; -ffp-contract=off):
 * the same refused pairs (tests/localization/test_corner_kernel.py). corners (C, 2), bisector,
 * half_opening (C,), on (M, C) bytes, sensors (S, 3) x, y, heading, pose (x, y, cos Φ, sin Φ),
 * theta_pred (M,), theta_l (N,), idx: every line's path sensors (tx, rx, …) line by line,
 * counts (N,) how many of them each line has, out (N, M) bytes. Returns -1 when the robot
 * is inside no corner's opening (out untouched), else the number of refused pairs. */
static PyObject *corner_refused(PyObject *self, PyObject *args) {
    (void)self;
    PyObject *o[11];
    double half_cone, range_max, limit_share, min_turn;
    if (!PyArg_ParseTuple(args, "OOOOOOOOOOOdddd", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5],
                          &o[6], &o[7], &o[8], &o[9], &o[10], &half_cone, &range_max,
                          &limit_share, &min_turn))
        return NULL;
    Buf bf[11];
    for (int i = 0; i < 11; i++) bf[i].held = 0;
    PyObject *res = NULL;
    int8_t *inside = NULL, *sees = NULL, *seen = NULL;
    double *delta = NULL, *limit = NULL;
    if (get_buffer(o[0], &bf[0], 8, -1, 0, 0, "corners") < 0) goto done;
    Py_ssize_t nc = bf[0].view.len / 16;
    if (bf[0].view.len != nc * 16) {
        PyErr_SetString(PyExc_ValueError, "corners: not (C, 2)");
        goto done;
    }
    if (get_buffer(o[1], &bf[1], 8, nc, 0, 0, "bisector") < 0) goto done;
    if (get_buffer(o[2], &bf[2], 8, nc, 0, 0, "half_opening") < 0) goto done;
    if (get_buffer(o[8], &bf[8], 8, -1, 0, 0, "theta_pred") < 0) goto done;
    Py_ssize_t m = bf[8].view.len / 8;
    if (get_buffer(o[3], &bf[3], 1, m * nc, 0, 0, "on") < 0) goto done;
    if (get_buffer(o[4], &bf[4], 8, -1, 0, 0, "sensors") < 0) goto done;
    Py_ssize_t ns = bf[4].view.len / 24;
    if (bf[4].view.len != ns * 24) {
        PyErr_SetString(PyExc_ValueError, "sensors: not (S, 3)");
        goto done;
    }
    if (get_buffer(o[5], &bf[5], 8, 4, 0, 0, "pose") < 0) goto done;
    if (get_buffer(o[6], &bf[6], 8, -1, 0, 0, "theta_l") < 0) goto done;
    Py_ssize_t n = bf[6].view.len / 8;
    if (get_buffer(o[7], &bf[7], 8, -1, 0, 0, "idx") < 0) goto done;
    Py_ssize_t n_idx = bf[7].view.len / 8;
    if (get_buffer(o[9], &bf[9], 8, n, 0, 0, "counts") < 0) goto done;
    if (get_buffer(o[10], &bf[10], 1, n * m, 1, 0, "out") < 0) goto done;
    {
        const double *cn = bf[0].view.buf, *bis = bf[1].view.buf, *hop = bf[2].view.buf;
        const int8_t *on = bf[3].view.buf;
        const double *sen = bf[4].view.buf, *ps = bf[5].view.buf, *thp = bf[8].view.buf;
        const double *thl = bf[6].view.buf;
        const int64_t *idx = bf[7].view.buf, *counts = bf[9].view.buf;
        int8_t *out = bf[10].view.buf;
        Py_ssize_t total = 0;
        for (Py_ssize_t i = 0; i < n; i++) {
            if (counts[i] < 0 || counts[i] > n_idx - total) {
                PyErr_SetString(PyExc_ValueError, "counts: more path sensors than idx holds");
                goto done;
            }
            total += (Py_ssize_t)counts[i];
        }
        if (total != n_idx) {
            PyErr_SetString(PyExc_ValueError, "counts: do not sum to len(idx)");
            goto done;
        }
        Py_ssize_t nc1 = nc > 0 ? nc : 1;
        inside = malloc((size_t)nc1);
        sees = malloc((size_t)((ns > 0 ? ns : 1) * nc1));
        seen = malloc((size_t)((n > 0 ? n : 1) * nc1));
        delta = malloc(sizeof(double) * (size_t)((m > 0 ? m : 1) * nc1));
        limit = malloc(sizeof(double) * (size_t)((m > 0 ? m : 1) * nc1));
        if (!inside || !sees || !seen || !delta || !limit) {
            PyErr_NoMemory();
            goto done;
        }
        double px = ps[0], py = ps[1], c = ps[2], s = ps[3];
        int any_inside = 0;
        double *rx = malloc(sizeof(double) * (size_t)nc1 * 2); /* corners, robot frame */
        if (!rx) {
            PyErr_NoMemory();
            goto done;
        }
        for (Py_ssize_t k = 0; k < nc; k++) {
            double wx = cn[2 * k] - px, wy = cn[2 * k + 1] - py;
            rx[2 * k] = c * wx + s * wy;
            rx[2 * k + 1] = -s * wx + c * wy;
            double a = wrap_np(atan2(wy, wx) + M_PI - bis[k]);
            inside[k] = fabs(a) < hop[k];
            any_inside |= inside[k];
        }
        if (!any_inside) {
            free(rx);
            res = PyLong_FromLong(-1);
            goto done;
        }
        for (Py_ssize_t q = 0; q < ns; q++) {
            for (Py_ssize_t k = 0; k < nc; k++) {
                double ex = rx[2 * k] - sen[3 * q], ey = rx[2 * k + 1] - sen[3 * q + 1];
                double off = fabs(wrap_np(atan2(ey, ex) - sen[3 * q + 2]));
                sees[q * nc + k] = (off <= half_cone) && (hypot(ex, ey) <= range_max);
            }
        }
        for (Py_ssize_t j = 0; j < m; j++) {
            for (Py_ssize_t k = 0; k < nc; k++) {
                double bearing = atan2(rx[2 * k + 1], rx[2 * k]);
                double d = wrap_np(bearing - thp[j]);
                delta[j * nc + k] = d;
                limit[j * nc + k] = np_max(limit_share * fabs(d), min_turn);
            }
        }
        free(rx);
        Py_ssize_t at = 0;
        for (Py_ssize_t i = 0; i < n; i++) {
            int8_t *row = seen + i * nc;
            memset(row, 0, (size_t)nc);
            for (int64_t e = 0; e < counts[i]; e++, at++) {
                int64_t q = idx[at];
                if (q < 0 || q >= ns) continue; /* a sensor the ring does not have */
                for (Py_ssize_t k = 0; k < nc; k++) row[k] |= sees[q * nc + k];
            }
        }
        long refused = 0;
        for (Py_ssize_t i = 0; i < n; i++) {
            for (Py_ssize_t j = 0; j < m; j++) {
                double turn = wrap_np(thl[i] - thp[j]);
                int8_t r = 0;
                for (Py_ssize_t k = 0; k < nc && !r; k++) {
                    if (!on[j * nc + k] || !inside[k] || !seen[i * nc + k]) continue;
                    r = turn * np_sign(delta[j * nc + k]) > limit[j * nc + k];
                }
                out[i * m + j] = r;
                refused += r;
            }
        }
        res = PyLong_FromLong(refused);
    }
done:
    release(bf, 11);
    free(inside);
    free(sees);
    free(seen);
    free(delta);
    free(limit);
    return res;
}

/* ------------------------------------------------------------------ the EKF's validation gates */

static double np_min(double a, double b) { return (a <= b || a != a) ? a : b; }

/* localization.matching._gate_numpy, operation for operation (numpy's hypot and remainder the
 * C library's, its two-term einsum products the plain x0 y0 + x1 y1 as on this machine;
 * -ffp-contract=off): the lines measured from one pose `at` (x, y, cos, sin) against the M
 * targets. Targets: p1, ab (M, 2), ab_long (M,) bytes, ab_div (M,), z_pred (M, 2),
 * hph (M, 2, 2) H P Hᵀ (numpy's product), r_t (M, 2, 2), direction (M, 2), t_lo, t_hi (M,);
 * lines: z (N, 2), r (N, 2, 2), ends (N, 2, 2) robot frame; refused (N, M) bytes or None.
 * params: max_range, min_range, max_angle, margin0 (overlap margin + 3σ position), margin1
 * (3σ heading), gate_chi2, big. Out: ok (N, M) bytes, d2 and cost (N, M). Returns the
 * number of pairs ok. */
static PyObject *gate(PyObject *self, PyObject *args) {
    (void)self;
    enum { NB = 19 };
    PyObject *o[NB];
    if (!PyArg_ParseTuple(args, "OOOOOOOOOOOOOOOOOOO", &o[0], &o[1], &o[2], &o[3], &o[4],
                          &o[5], &o[6], &o[7], &o[8], &o[9], &o[10], &o[11], &o[12], &o[13],
                          &o[14], &o[15], &o[16], &o[17], &o[18]))
        return NULL;
    Buf bf[NB];
    for (int i = 0; i < NB; i++) bf[i].held = 0;
    PyObject *res = NULL;
    if (get_buffer(o[9], &bf[9], 8, -1, 0, 0, "t_lo") < 0) goto done;
    Py_ssize_t m = bf[9].view.len / 8;
    if (get_buffer(o[11], &bf[11], 8, -1, 0, 0, "z") < 0) goto done;
    Py_ssize_t n = bf[11].view.len / 16;
    if (bf[11].view.len != n * 16) {
        PyErr_SetString(PyExc_ValueError, "z: not (N, 2)");
        goto done;
    }
    if (get_buffer(o[0], &bf[0], 8, 2 * m, 0, 0, "p1") < 0) goto done;
    if (get_buffer(o[1], &bf[1], 8, 2 * m, 0, 0, "ab") < 0) goto done;
    if (get_buffer(o[2], &bf[2], 1, m, 0, 0, "ab_long") < 0) goto done;
    if (get_buffer(o[3], &bf[3], 8, m, 0, 0, "ab_div") < 0) goto done;
    if (get_buffer(o[4], &bf[4], 8, 2 * m, 0, 0, "z_pred") < 0) goto done;
    if (get_buffer(o[5], &bf[5], 8, 4 * m, 0, 0, "hph") < 0) goto done;
    if (get_buffer(o[6], &bf[6], 8, 4 * m, 0, 0, "r_t") < 0) goto done;
    if (get_buffer(o[7], &bf[7], 8, 2 * m, 0, 0, "direction") < 0) goto done;
    if (get_buffer(o[8], &bf[8], 8, 4, 0, 0, "at") < 0) goto done;
    if (get_buffer(o[10], &bf[10], 8, m, 0, 0, "t_hi") < 0) goto done;
    if (get_buffer(o[12], &bf[12], 8, 4 * n, 0, 0, "r") < 0) goto done;
    if (get_buffer(o[13], &bf[13], 8, 4 * n, 0, 0, "ends") < 0) goto done;
    if (get_buffer(o[14], &bf[14], 1, n * m, 0, 1, "refused") < 0) goto done;
    if (get_buffer(o[15], &bf[15], 8, 7, 0, 0, "params") < 0) goto done;
    if (get_buffer(o[16], &bf[16], 1, n * m, 1, 0, "ok") < 0) goto done;
    if (get_buffer(o[17], &bf[17], 8, n * m, 1, 0, "d2") < 0) goto done;
    if (get_buffer(o[18], &bf[18], 8, n * m, 1, 0, "cost") < 0) goto done;
    {
        const double *p1 = bf[0].view.buf, *ab = bf[1].view.buf, *div = bf[3].view.buf;
        const int8_t *lng = bf[2].view.buf, *refused = bf[14].view.buf;
        const double *zp = bf[4].view.buf, *hph = bf[5].view.buf, *rt = bf[6].view.buf;
        const double *dir = bf[7].view.buf, *at = bf[8].view.buf, *tlo = bf[9].view.buf;
        const double *thi = bf[10].view.buf, *z = bf[11].view.buf, *r = bf[12].view.buf;
        const double *ends = bf[13].view.buf, *prm = bf[15].view.buf;
        int8_t *ok = bf[16].view.buf;
        double *d2 = bf[17].view.buf, *cost = bf[18].view.buf;
        double px = at[0], py = at[1], c = at[2], s = at[3];
        double max_range = prm[0], min_range = prm[1], max_angle = prm[2], margin0 = prm[3];
        double margin1 = prm[4], gate_chi2 = prm[5], big = prm[6];
        Py_ssize_t n_ok = 0;
        for (Py_ssize_t i = 0; i < n; i++) {
            const double *e = ends + 4 * i;
            /* Pose2.to_world of the end points, the reach and the overlap margin */
            double w[4] = {px + c * e[0] - s * e[1], py + s * e[0] + c * e[1],
                           px + c * e[2] - s * e[3], py + s * e[2] + c * e[3]};
            double reach = np_max(hypot(e[0], e[1]), hypot(e[2], e[3]));
            double margin = margin0 + margin1 * reach;
            for (Py_ssize_t j = 0; j < m; j++) {
                Py_ssize_t q = i * m + j;
                d2[q] = 0.0;
                cost[q] = big;
                ok[q] = 0;
                /* segment_distance of the pose to the target segment */
                double t = ((px - p1[2 * j]) * ab[2 * j] + (py - p1[2 * j + 1]) * ab[2 * j + 1])
                           / div[j];
                t = lng[j] ? t : 0.0;
                t = np_min(np_max(t, 0.0), 1.0);
                double fx = p1[2 * j] + t * ab[2 * j], fy = p1[2 * j + 1] + t * ab[2 * j + 1];
                int good = (hypot(fx - px, fy - py) <= max_range) & (zp[2 * j] >= min_range);
                double nu0 = z[2 * i] - zp[2 * j];
                double nu1 = wrap_np(z[2 * i + 1] - zp[2 * j + 1]);
                good &= fabs(nu1) <= max_angle;
                if (refused != NULL) good &= !refused[q];
                double te0 = w[0] * dir[2 * j] + w[1] * dir[2 * j + 1];
                double te1 = w[2] * dir[2 * j] + w[3] * dir[2 * j + 1];
                good &= np_max(te0, te1) >= tlo[j] - margin;
                good &= np_min(te0, te1) <= thi[j] + margin;
                /* Mahalanobis gate, S = H P Hᵀ + R (5.46) */
                const double *h = hph + 4 * j, *b = rt + 4 * j, *a = r + 4 * i;
                double s00 = h[0] + b[0] + a[0], s01 = h[1] + b[1] + a[1];
                double s10 = h[2] + b[2] + a[2], s11 = h[3] + b[3] + a[3];
                double det = s00 * s11 - s01 * s10;
                det = det > 0.0 ? det : INFINITY;
                double v = (nu0 * nu0 * s11 - 2.0 * nu0 * nu1 * s01 + nu1 * nu1 * s00) / det;
                good &= isfinite(v) && v <= gate_chi2;
                d2[q] = v;
                ok[q] = (int8_t)good;
                cost[q] = good ? v : big;
                n_ok += good;
            }
        }
        res = PyLong_FromSsize_t(n_ok);
    }
done:
    release(bf, NB);
    return res;
}

/* ------------------------------------------------------------------ deskew of the EKF's lines */

/* np.add.reduce of a contiguous 1-D array: numpy's pairwise sum */
static double pairwise_sum(const double *a, Py_ssize_t n) {
    if (n < 8) {
        double res = 0.0;
        for (Py_ssize_t i = 0; i < n; i++) res += a[i];
        return res;
    }
    if (n <= 128) {
        double r[8];
        for (int j = 0; j < 8; j++) r[j] = a[j];
        Py_ssize_t i;
        for (i = 8; i < n - (n % 8); i += 8)
            for (int j = 0; j < 8; j++) r[j] += a[i + j];
        double res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        for (; i < n; i++) res += a[i];
        return res;
    }
    Py_ssize_t n2 = n / 2;
    n2 -= n2 % 8;
    return pairwise_sum(a, n2) + pairwise_sum(a + n2, n - n2);
}

/* geometry.lines.Line.normalized */
static void normalized(double rho, double th, double *out) {
    if (rho < 0.0) {
        rho = -rho;
        th = th + M_PI;
    }
    out[0] = rho;
    out[1] = wrap(th);
}

/* motion._foot of (px, py) on the line (rho, th) */
static void foot(double rho, double th, double px, double py, double *out) {
    double c = cos(th), s = sin(th);
    double d = px * c + py * s - rho;
    out[0] = px - d * c;
    out[1] = py - d * s;
}

#define DESKEW_MAX_PATHS 4096 /* per line; more is no ring's */

/* deskew_lines(lines, counts, origins, taus, motion, out)
 *
 * localization.motion.deskew of each line, operation for operation, with the turn
 * omega · mean_of(taus) (Localizer.deskewed): lines (L, 6) ρ, θ, p1, p2; counts (L,) the
 * line's echo paths (>= 1), their rows of origins (K, 2) and taus (K,) in order; motion
 * (vx, vy, omega). numpy's (K, 2) @ (2,) products as OpenBLAS's gemv forms them for K >= 2,
 * fma(o0, v0, o1 v1) (only those enter the fit), the moment matrix cenᵀ cen as its syrk,
 * dot_fwd over the rows, np.add.reduce's sums (pairwise for a 1-D array, in row order along
 * axis 0); the same figures to the bit on this machine (tests/localization/
 * test_deskew_kernel.py). out (L, 6): the deskewed ρ, θ, p1, p2. */
static PyObject *deskew_lines(PyObject *self, PyObject *args) {
    (void)self;
    PyObject *o[6];
    if (!PyArg_ParseTuple(args, "OOOOOO", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5]))
        return NULL;
    Buf bf[6];
    for (int i = 0; i < 6; i++) bf[i].held = 0;
    PyObject *res = NULL;
    double *scratch = NULL;
    if (get_buffer(o[0], &bf[0], 8, -1, 0, 0, "lines") < 0) goto done;
    Py_ssize_t nl = bf[0].view.len / 48;
    if (bf[0].view.len != nl * 48) {
        PyErr_SetString(PyExc_ValueError, "lines: not (L, 6)");
        goto done;
    }
    if (get_buffer(o[1], &bf[1], 8, nl, 0, 0, "counts") < 0) goto done;
    if (get_buffer(o[3], &bf[3], 8, -1, 0, 0, "taus") < 0) goto done;
    Py_ssize_t k_all = bf[3].view.len / 8;
    if (get_buffer(o[2], &bf[2], 8, 2 * k_all, 0, 0, "origins") < 0) goto done;
    if (get_buffer(o[4], &bf[4], 8, 3, 0, 0, "motion") < 0) goto done;
    if (get_buffer(o[5], &bf[5], 8, 6 * nl, 1, 0, "out") < 0) goto done;
    {
        const double *ln = bf[0].view.buf, *org = bf[2].view.buf, *tau = bf[3].view.buf;
        const int64_t *counts = bf[1].view.buf;
        const double *mo = bf[4].view.buf;
        double *out = bf[5].view.buf;
        Py_ssize_t total = 0;
        for (Py_ssize_t l = 0; l < nl; l++) {
            if (counts[l] < 1 || counts[l] > DESKEW_MAX_PATHS || counts[l] > k_all - total) {
                PyErr_SetString(PyExc_ValueError, "counts: each in [1, 4096], summing to K");
                goto done;
            }
            total += (Py_ssize_t)counts[l];
        }
        if (total != k_all) {
            PyErr_SetString(PyExc_ValueError, "counts: each in [1, 4096], summing to K");
            goto done;
        }
        scratch = malloc(sizeof(double) * 4 * DESKEW_MAX_PATHS);
        if (scratch == NULL) {
            PyErr_NoMemory();
            goto done;
        }
        double vx = mo[0], vy = mo[1], omega = mo[2];
        Py_ssize_t at = 0;
        for (Py_ssize_t l = 0; l < nl; l++) {
            const double *li = ln + 6 * l;
            Py_ssize_t k = (Py_ssize_t)counts[l];
            const double *og = org + 2 * at, *ta = tau + at;
            double rho = li[0], th = li[1];
            double c = cos(th), s = sin(th);
            double mean_tau = pairwise_sum(ta, k) / (double)k;
            double turn = omega * mean_tau;
            double spread = 0.0;
            double *cen = scratch; /* (k, 4): origins, ranges, τ, then centred */
            if (k >= 2) {
                double lo = 0.0, hi = 0.0;
                for (Py_ssize_t q = 0; q < k; q++) {
                    double ox = og[2 * q], oy = og[2 * q + 1];
                    double along = fma(ox, -s, oy * c);
                    cen[4 * q] = ox;
                    cen[4 * q + 1] = oy;
                    cen[4 * q + 2] = rho - fma(ox, c, oy * s);
                    cen[4 * q + 3] = ta[q];
                    if (q == 0 || along > hi) hi = along; /* Python's max and min */
                    if (q == 0 || along < lo) lo = along;
                }
                spread = hi - lo;
            }
            double nw[2];
            if (spread < 0.01) { /* MIN_SPREAD_M */
                normalized(rho + (c * vx + s * vy) * mean_tau, th, nw);
            } else {
                double mean[4];
                for (int a = 0; a < 4; a++) mean[a] = cen[a];
                for (Py_ssize_t q = 1; q < k; q++)
                    for (int a = 0; a < 4; a++) mean[a] = mean[a] + cen[4 * q + a];
                for (int a = 0; a < 4; a++) mean[a] = mean[a] / (double)k;
                for (Py_ssize_t q = 0; q < k; q++)
                    for (int a = 0; a < 4; a++) cen[4 * q + a] = cen[4 * q + a] - mean[a];
                double g[16];
                for (int a = 0; a < 4; a++)
                    for (int b = 0; b < 4; b++) g[4 * a + b] = dot_fwd(cen + a, 4, cen + b, 4, (int)k);
                double mx = mean[0], my = mean[1], mr = mean[2], mt = mean[3];
                double sxx = g[0], sxy = g[1], syy = g[5], sxr = g[2], syr = g[6];
                double sxt = g[3], syt = g[7];
                for (int it = 0; it < 3; it++) { /* GAUSS_NEWTON_STEPS */
                    double cc = cos(th), ss = sin(th);
                    double w = cc * vx + ss * vy;
                    double big_a = cc * my - ss * mx;
                    double big_r = rho - (cc * mx + ss * my) - mr - w * mt;
                    double q = cc * cc * syy - 2.0 * cc * ss * sxy + ss * ss * sxx;
                    double pp = -(cc * ss * (syy - sxx) + (cc * cc - ss * ss) * sxy)
                                - (cc * syr - ss * sxr) - w * (cc * syt - ss * sxt);
                    if (!(q > 0.0)) break;
                    double d_th = pp / q;
                    rho += big_a * d_th - big_r;
                    th += d_th;
                }
                normalized(rho, th, nw);
            }
            double f1[2], f2[2];
            foot(nw[0], nw[1], li[2], li[3], f1);
            foot(nw[0], nw[1], li[4], li[5], f2);
            double *ot = out + 6 * l;
            if (turn == 0.0) {
                ot[0] = nw[0];
                ot[1] = nw[1];
                ot[2] = f1[0];
                ot[3] = f1[1];
                ot[4] = f2[0];
                ot[5] = f2[1];
            } else {
                double ct = cos(turn), st = sin(turn);
                normalized(nw[0], nw[1] + turn, ot);
                ot[2] = ct * f1[0] - st * f1[1];
                ot[3] = st * f1[0] + ct * f1[1];
                ot[4] = ct * f2[0] - st * f2[1];
                ot[5] = st * f2[0] + ct * f2[1];
            }
            at += k;
        }
        Py_INCREF(Py_None);
        res = Py_None;
    }
done:
    release(bf, 6);
    free(scratch);
    return res;
}

/* ------------------------------------------------------------------ the EKF's measurement model */

/* predict_targets(rho, theta, cos, sin, pose, z, h, sign)
 *
 * localization.measurement._predict_numpy's ẑ, H and σ of M targets at pose (x, y, Φ)
 * (eq. 5.38–5.40, 5.45), operation for operation: rho, theta, cos, sin (M,) (cos θ and sin θ
 * numpy's), out z (M, 2), h (M, 2, 3), sign (M,). */
static PyObject *predict_targets(PyObject *self, PyObject *args) {
    (void)self;
    PyObject *o[8];
    if (!PyArg_ParseTuple(args, "OOOOOOOO", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5], &o[6],
                          &o[7]))
        return NULL;
    Buf bf[8];
    for (int i = 0; i < 8; i++) bf[i].held = 0;
    PyObject *res = NULL;
    if (get_buffer(o[0], &bf[0], 8, -1, 0, 0, "rho") < 0) goto done;
    Py_ssize_t m = bf[0].view.len / 8;
    if (get_buffer(o[1], &bf[1], 8, m, 0, 0, "theta") < 0) goto done;
    if (get_buffer(o[2], &bf[2], 8, m, 0, 0, "cos") < 0) goto done;
    if (get_buffer(o[3], &bf[3], 8, m, 0, 0, "sin") < 0) goto done;
    if (get_buffer(o[4], &bf[4], 8, 3, 0, 0, "pose") < 0) goto done;
    if (get_buffer(o[5], &bf[5], 8, 2 * m, 1, 0, "z") < 0) goto done;
    if (get_buffer(o[6], &bf[6], 8, 6 * m, 1, 0, "h") < 0) goto done;
    if (get_buffer(o[7], &bf[7], 8, m, 1, 0, "sign") < 0) goto done;
    {
        const double *rho = bf[0].view.buf, *th = bf[1].view.buf, *c = bf[2].view.buf;
        const double *s = bf[3].view.buf, *ps = bf[4].view.buf;
        double *z = bf[5].view.buf, *h = bf[6].view.buf, *sg = bf[7].view.buf;
        double x = ps[0], y = ps[1], phi = ps[2];
        for (Py_ssize_t j = 0; j < m; j++) {
            double rr = rho[j] - x * c[j] - y * s[j];
            double sign = rr < 0.0 ? -1.0 : 1.0;
            z[2 * j] = sign * rr;
            z[2 * j + 1] = wrap_np(th[j] - phi + (sign < 0.0 ? M_PI : 0.0));
            double neg = -sign;
            double *hj = h + 6 * j;
            hj[0] = neg * c[j];
            hj[1] = neg * s[j];
            hj[2] = 0.0;
            hj[3] = 0.0;
            hj[4] = 0.0;
            hj[5] = -1.0;
            sg[j] = sign;
        }
        Py_INCREF(Py_None);
        res = Py_None;
    }
done:
    release(bf, 8);
    return res;
}

static PyMethodDef methods[] = {
    {"icp", icp, METH_VARARGS, "Point-to-line ICP from each start (scanmatch._icp_numpy)."},
    {"split_groups", split_groups, METH_VARARGS, "extraction.laser._split_groups_numpy."},
    {"corner_flags", corner_flags, METH_VARARGS, "landmarks.corners._corner_flags_numpy."},
    {"explore", explore, METH_VARARGS, "localization.slam's candidate pool loop (_explore)."},
    {"lines_to_world", lines_to_world, METH_VARARGS, "landmarks.transform.segments_to_world."},
    {"segment_distances", segment_distances, METH_VARARGS, "landmarks.bookkeeping's distances."},
    {"corner_refused", corner_refused, METH_VARARGS, "localization.matching's corner rule."},
    {"gate", gate, METH_VARARGS, "localization.matching's validation gates (_gate_numpy)."},
    {"deskew_lines", deskew_lines, METH_VARARGS, "localization.motion.deskew of lines."},
    {"predict_targets", predict_targets, METH_VARARGS, "localization.measurement's ẑ, H."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_laserc",
    "The laser front end's kernels: scan alignment ICP (localization.scanmatch), split"
    " (extraction.laser), corner-phantom rules (landmarks.corners), the EKF step's deskew,"
    " prediction, corner rule and gates (localization).", -1, methods,
};

PyMODINIT_FUNC PyInit__laserc(void) {
    PyObject *math = PyImport_ImportModule("math");
    if (math == NULL) return NULL;
    math_hypot = PyObject_GetAttrString(math, "hypot");
    Py_DECREF(math);
    if (math_hypot == NULL) return NULL;
    return PyModule_Create(&module);
}
