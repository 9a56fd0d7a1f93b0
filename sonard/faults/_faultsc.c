/* The compiled numeric parts of the fault assessment (issues 11/13; sonard/faults/kernels.py).
 *
 * Only geometry and bookkeeping that encode no decision: which model elements are within
 * reach of the robot (the simulation model's local part, sonard.faults.model.nearby, and the
 * point–segment distance behind it), the closest pair of line elements of every overlap
 * (eq. 7.2, ArcElements.delta_rho), which echoes of one list have one in another within a
 * tolerance (the reciprocity test's evidence._matched), the sensors of a line's paths (the
 * neighbour model), per evidence row whether any / the largest value of its other sensors
 * (masking, explaining away), per bin whether any row is true, a cycle's acoustic
 * lengths per ring path (path_lengths, all_lengths); and (branch fcost4) the per-cycle
 * passes of the evidence and of the decision itself, the numpy code's decisions exactly:
 * Dr of 7.3 (pair_readings), the step-1 and step-2 rows' categories (step1, step2), the
 * per-sensor LLR and the length ratios (sensor_llr, ratios), the sensor tracker's cycle
 * (tracker); (branch fcost5) the reciprocity and time-base tests' passes over the cross
 * pairs (recip, time_base) and the confidences of 7.3-7.5 around their exponentials, which
 * stay numpy's (conf_rows, conf_nb, conf_sums). Each is the numpy code's
 * arithmetic operation for operation (the numpy
 * code stays the reference and the fallback, tests/faults/test_kernels.py), so the results
 * are bit-identical: compiled with -ffp-contract=off (no fused multiply-add), hypot is the C
 * library's as numpy's, sqrt correctly rounded in both, numpy's NaN rules of maximum, minimum
 * and argmin kept.
 *
 * No numpy C API: arrays arrive through the buffer protocol (C-contiguous, item sizes and
 * counts checked, sonard/_kernel_buffers.h), so the build needs only Python's headers.
 */
#include "_kernel_buffers.h" /* includes Python.h first */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

static int get(PyObject *obj, Buf *b, Py_ssize_t item, Py_ssize_t count, int writable,
               const char *name) {
    return get_buffer(obj, b, item, count, writable, 0, name);
}

/* numpy's maximum / minimum: a NaN operand gives NaN */
static double np_max(double a, double b) { return (a != a || a >= b) ? a : b; }
static double np_min(double a, double b) { return (a != a || a <= b) ? a : b; }

/* The distance of (x, y) to each segment p1[s] → p2[s]: model._point_segment_distance's
 * arithmetic (shared by within). */
static double seg_distance(double x, double y, double ax, double ay, double bx, double by) {
    double dx = bx - ax, dy = by - ay;
    double ll = np_max(dx * dx + dy * dy, 1e-300);
    double w = ((x - ax) * dx + (y - ay) * dy) / ll;
    w = np_min(np_max(w, 0.0), 1.0);
    double qx = ax + w * dx, qy = ay + w * dy;
    return hypot(qx - x, qy - y);
}

/* within(x, y, p1, p2, corners, corner_segments, radius, keep_out, corner_keep_out) -> kept
 *
 * sonard.faults.model.nearby's masks: keep[s] = distance of (x, y) to segment p1[s] → p2[s]
 * (_point_segment_distance) <= radius; corner_keep[c] = hypot(corner − (x, y)) <= radius and
 * both of its segments kept. Returns the number of segments kept. */
static PyObject *within(PyObject *self, PyObject *args) {
    PyObject *o[6];
    double x, y, radius;
    if (!PyArg_ParseTuple(args, "ddOOOOdOO", &x, &y, &o[0], &o[1], &o[2], &o[3], &radius,
                          &o[4], &o[5]))
        return NULL;
    Buf b[6];
    for (int i = 0; i < 6; i++) b[i].held = 0;
    PyObject *res = NULL;
    if (get(o[0], &b[0], 8, -1, 0, "p1") < 0) goto done;
    Py_ssize_t ns = b[0].view.len / 16;
    if (get(o[1], &b[1], 8, 2 * ns, 0, "p2") < 0) goto done;
    if (get(o[2], &b[2], 8, -1, 0, "corners") < 0) goto done;
    Py_ssize_t nc = b[2].view.len / 16;
    if (get(o[3], &b[3], 8, 2 * nc, 0, "corner_segments") < 0) goto done;
    if (get(o[4], &b[4], 1, ns, 1, "keep_out") < 0) goto done;
    if (get(o[5], &b[5], 1, nc, 1, "corner_keep_out") < 0) goto done;
    {
        const double *p1 = b[0].view.buf, *p2 = b[1].view.buf, *cxy = b[2].view.buf;
        const int64_t *cs = b[3].view.buf;
        uint8_t *keep = b[4].view.buf, *ck = b[5].view.buf;
        Py_ssize_t kept = 0;
        for (Py_ssize_t s = 0; s < ns; s++) {
            keep[s] = seg_distance(x, y, p1[2 * s], p1[2 * s + 1], p2[2 * s], p2[2 * s + 1]) <=
                      radius;
            kept += keep[s];
        }
        for (Py_ssize_t c = 0; c < nc; c++) {
            int64_t s0 = cs[2 * c], s1 = cs[2 * c + 1];
            if (s0 < 0 || s0 >= ns || s1 < 0 || s1 >= ns) {
                PyErr_SetString(PyExc_IndexError, "corner_segments: segment out of range");
                goto done;
            }
            ck[c] = hypot(cxy[2 * c] - x, cxy[2 * c + 1] - y) <= radius && keep[s0] && keep[s1];
        }
        res = PyLong_FromSsize_t(kept);
    }
done:
    release(b, 6);
    return res;
}

/* delta_rho(dist, u_ref, u_test, dc, theta_term, row_u, row_flip, scale, ordered, out)
 *
 * ArcElements.delta_rho: per unique overlap u, drho = (dist[ref] − dist[test]) + dc[u, k]
 * over its K candidate element pairs, the pair of least drho²·scale + theta_term[u, k]
 * (the first least, a NaN first; scale = 0.25/σρ²), Δρ = −drho there; per row r that of its
 * overlap row_u[r], negated where row_flip[r].
 *
 * ``ordered``: every row of theta_term ascends and dc is finite (ArcElements.build orders the
 * candidates by θ). Then no later candidate can be less than the least so far once its
 * theta_term reaches it (drho²·scale >= 0, and adding it rounds to no less), and a NaN can
 * only come from dist (then the first candidate is NaN): the scan stops there, same result. */
static PyObject *delta_rho(PyObject *self, PyObject *args) {
    PyObject *o[8];
    double scale;
    int ordered;
    if (!PyArg_ParseTuple(args, "OOOOOOOdpO", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5], &o[6],
                          &scale, &ordered, &o[7]))
        return NULL;
    Buf b[8];
    for (int i = 0; i < 8; i++) b[i].held = 0;
    PyObject *res = NULL;
    double *best = NULL;
    if (get(o[0], &b[0], 8, -1, 0, "dist") < 0) goto done;
    Py_ssize_t nq = b[0].view.len / 8;
    if (get(o[1], &b[1], 8, -1, 0, "u_ref") < 0) goto done;
    Py_ssize_t nu = b[1].view.len / 8;
    if (get(o[2], &b[2], 8, nu, 0, "u_test") < 0) goto done;
    if (get(o[3], &b[3], 8, -1, 0, "dc") < 0) goto done;
    Py_ssize_t k = nu ? b[3].view.len / 8 / nu : 0;
    if (b[3].view.len != 8 * nu * k) {
        PyErr_SetString(PyExc_ValueError, "dc: not (U, K)");
        goto done;
    }
    if (get(o[4], &b[4], 8, nu * k, 0, "theta_term") < 0) goto done;
    if (get(o[5], &b[5], 8, -1, 0, "row_u") < 0) goto done;
    Py_ssize_t nr = b[5].view.len / 8;
    if (get(o[6], &b[6], 1, nr, 0, "row_flip") < 0) goto done;
    if (get(o[7], &b[7], 8, nr, 1, "out") < 0) goto done;
    if (nu > 0 && k == 0) {
        PyErr_SetString(PyExc_ValueError, "dc: no candidate element pairs");
        goto done;
    }
    best = PyMem_Malloc((size_t)(nu ? nu : 1) * sizeof(double));
    if (best == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    {
        const double *dist = b[0].view.buf, *dc = b[3].view.buf, *th = b[4].view.buf;
        const int64_t *ur = b[1].view.buf, *ut = b[2].view.buf, *ru = b[5].view.buf;
        const uint8_t *flip = b[6].view.buf;
        double *out = b[7].view.buf;
        for (Py_ssize_t u = 0; u < nu; u++) {
            if (ur[u] < 0 || ur[u] >= nq || ut[u] < 0 || ut[u] >= nq) {
                PyErr_SetString(PyExc_IndexError, "u_ref/u_test: pair out of range");
                goto done;
            }
            double dr = dist[ur[u]] - dist[ut[u]];
            const double *dcu = dc + u * k, *thu = th + u * k;
            double dmin = 0.0, at = 0.0;
            for (Py_ssize_t j = 0; j < k; j++) {
                if (ordered && j > 0 && thu[j] >= dmin) break;
                double drho = dr + dcu[j];
                double d = drho * drho * scale + thu[j];
                if (j == 0 || d < dmin || (d != d && dmin == dmin)) {
                    dmin = d;
                    at = drho;
                    if (d != d) break; /* argmin: the first NaN */
                }
            }
            best[u] = -at;
        }
        for (Py_ssize_t r = 0; r < nr; r++) {
            if (ru[r] < 0 || ru[r] >= nu) {
                PyErr_SetString(PyExc_IndexError, "row_u: overlap out of range");
                goto done;
            }
            double v = best[ru[r]];
            out[r] = flip[r] ? -v : v;
        }
        Py_INCREF(Py_None);
        res = Py_None;
    }
done:
    PyMem_Free(best);
    release(b, 8);
    return res;
}

/* matched(x, y, tol, out): x (Q, E), y (Q, F), out (Q, E) bool: whether x[q, e] has an echo
 * y[q, f] with |x − y| <= tol (evidence._matched; NaN: none near). */
static PyObject *matched(PyObject *self, PyObject *args) {
    PyObject *o[3];
    Py_ssize_t nq, ne, nf;
    double tol;
    if (!PyArg_ParseTuple(args, "nnnOOdO", &nq, &ne, &nf, &o[0], &o[1], &tol, &o[2]))
        return NULL;
    Buf b[3];
    for (int i = 0; i < 3; i++) b[i].held = 0;
    PyObject *res = NULL;
    if (nq < 0 || ne < 0 || nf < 0) {
        PyErr_SetString(PyExc_ValueError, "negative shape");
        goto done;
    }
    if (get(o[0], &b[0], 8, nq * ne, 0, "x") < 0) goto done;
    if (get(o[1], &b[1], 8, nq * nf, 0, "y") < 0) goto done;
    if (get(o[2], &b[2], 1, nq * ne, 1, "out") < 0) goto done;
    {
        const double *xs = b[0].view.buf, *ys = b[1].view.buf;
        uint8_t *out = b[2].view.buf;
        for (Py_ssize_t q = 0; q < nq; q++) {
            const double *xq = xs + q * ne, *yq = ys + q * nf;
            for (Py_ssize_t e = 0; e < ne; e++) {
                uint8_t hit = 0;
                for (Py_ssize_t f = 0; f < nf && !hit; f++) hit = fabs(xq[e] - yq[f]) <= tol;
                out[q * ne + e] = hit;
            }
        }
        Py_INCREF(Py_None);
        res = Py_None;
    }
done:
    release(b, 3);
    return res;
}

/* segment_distance(x, y, p1, p2, out): model._point_segment_distance. */
static PyObject *segment_distance(PyObject *self, PyObject *args) {
    PyObject *o[3];
    double x, y;
    if (!PyArg_ParseTuple(args, "ddOOO", &x, &y, &o[0], &o[1], &o[2])) return NULL;
    Buf b[3];
    for (int i = 0; i < 3; i++) b[i].held = 0;
    PyObject *res = NULL;
    if (get(o[0], &b[0], 8, -1, 0, "p1") < 0) goto done;
    Py_ssize_t ns = b[0].view.len / 16;
    if (get(o[1], &b[1], 8, 2 * ns, 0, "p2") < 0) goto done;
    if (get(o[2], &b[2], 8, ns, 1, "out") < 0) goto done;
    {
        const double *p1 = b[0].view.buf, *p2 = b[1].view.buf;
        double *out = b[2].view.buf;
        for (Py_ssize_t s = 0; s < ns; s++)
            out[s] = seg_distance(x, y, p1[2 * s], p1[2 * s + 1], p2[2 * s], p2[2 * s + 1]);
        Py_INCREF(Py_None);
        res = Py_None;
    }
done:
    release(b, 3);
    return res;
}

/* supporters(paths, n) -> list: the sensors 0…n−1 named in a line's (tx, rx) paths, sorted
 * and unique, each taken as int() takes it (the neighbour model's members of a line). */
static PyObject *supporters(PyObject *self, PyObject *args) {
    PyObject *paths;
    Py_ssize_t n;
    if (!PyArg_ParseTuple(args, "On", &paths, &n)) return NULL;
    if (n < 0) {
        PyErr_SetString(PyExc_ValueError, "n < 0");
        return NULL;
    }
    unsigned char *mark = PyMem_Calloc((size_t)(n ? n : 1), 1);
    if (mark == NULL) return PyErr_NoMemory();
    PyObject *res = NULL, *outer = PySequence_Fast(paths, "paths: not a sequence");
    if (outer == NULL) goto done;
    Py_ssize_t np_ = PySequence_Fast_GET_SIZE(outer);
    for (Py_ssize_t i = 0; i < np_; i++) {
        PyObject *inner = PySequence_Fast(PySequence_Fast_GET_ITEM(outer, i),
                                          "paths: a path is not a sequence");
        if (inner == NULL) goto done;
        Py_ssize_t m = PySequence_Fast_GET_SIZE(inner);
        for (Py_ssize_t j = 0; j < m; j++) {
            PyObject *v = PyNumber_Long(PySequence_Fast_GET_ITEM(inner, j));
            if (v == NULL) {
                Py_DECREF(inner);
                goto done;
            }
            int overflow = 0;
            long long a = PyLong_AsLongLongAndOverflow(v, &overflow);
            Py_DECREF(v);
            if (a == -1 && PyErr_Occurred()) {
                Py_DECREF(inner);
                goto done;
            }
            if (!overflow && a >= 0 && a < (long long)n) mark[a] = 1;
        }
        Py_DECREF(inner);
    }
    res = PyList_New(0);
    if (res == NULL) goto done;
    for (Py_ssize_t a = 0; a < n; a++) {
        if (!mark[a]) continue;
        PyObject *v = PyLong_FromSsize_t(a);
        if (v == NULL || PyList_Append(res, v) < 0) {
            Py_XDECREF(v);
            Py_CLEAR(res);
            goto done;
        }
        Py_DECREF(v);
    }
done:
    Py_XDECREF(outer);
    PyMem_Free(mark);
    return res;
}

/* Per row r of others (R, C; −1: no sensor) over its C columns v = values[others] (fill where
 * −1): none_of: no v is true (~(declared[oth] & valid).any(axis=1)); max_of: the largest v,
 * numpy's max (a NaN wins: np.where(valid, values[oth], fill).max(axis=1)). */
static int rows_args(PyObject *args, Buf *b, Py_ssize_t item, double *fill, int with_fill,
                     Py_ssize_t *nv, Py_ssize_t *nr, Py_ssize_t *nc) {
    PyObject *o[3];
    for (int i = 0; i < 3; i++) b[i].held = 0;
    if (with_fill) {
        if (!PyArg_ParseTuple(args, "nOOdO", nc, &o[0], &o[1], fill, &o[2])) return -1;
    } else if (!PyArg_ParseTuple(args, "nOOO", nc, &o[0], &o[1], &o[2])) {
        return -1;
    }
    if (*nc <= 0) {
        PyErr_SetString(PyExc_ValueError, "columns <= 0");
        return -1;
    }
    if (get(o[0], &b[0], item, -1, 0, "values") < 0) return -1;
    *nv = b[0].view.len / item;
    if (get(o[1], &b[1], 8, -1, 0, "others") < 0) return -1;
    *nr = b[1].view.len / 8 / *nc;
    if (b[1].view.len != 8 * *nr * *nc) {
        PyErr_SetString(PyExc_ValueError, "others: not (R, columns)");
        return -1;
    }
    if (get(o[2], &b[2], item, *nr, 1, "out") < 0) return -1;
    const int64_t *oth = b[1].view.buf;
    for (Py_ssize_t i = 0; i < *nr * *nc; i++) {
        if (oth[i] >= *nv) {
            PyErr_SetString(PyExc_IndexError, "others: sensor out of range");
            return -1;
        }
    }
    return 0;
}

/* keep[r] = none of row r's other sensors (oth, -1: none) is flagged in val */
static void rows_none_of(Py_ssize_t nr, Py_ssize_t nc, const int64_t *oth, const uint8_t *val,
                         uint8_t *keep) {
    for (Py_ssize_t r = 0; r < nr; r++) {
        uint8_t any = 0;
        for (Py_ssize_t c = 0; c < nc; c++) {
            int64_t s = oth[r * nc + c];
            any |= s >= 0 && val[s];
        }
        keep[r] = !any;
    }
}

static PyObject *none_of(PyObject *self, PyObject *args) {
    Buf b[3];
    Py_ssize_t nv, nr, nc;
    PyObject *res = NULL;
    if (rows_args(args, b, 1, NULL, 0, &nv, &nr, &nc) < 0) goto done;
    {
        rows_none_of(nr, nc, b[1].view.buf, b[0].view.buf, b[2].view.buf);
        Py_INCREF(Py_None);
        res = Py_None;
    }
done:
    release(b, 3);
    return res;
}

static PyObject *max_of(PyObject *self, PyObject *args) {
    Buf b[3];
    Py_ssize_t nv, nr, nc;
    double fill;
    PyObject *res = NULL;
    if (rows_args(args, b, 8, &fill, 1, &nv, &nr, &nc) < 0) goto done;
    {
        const double *val = b[0].view.buf;
        const int64_t *oth = b[1].view.buf;
        double *out = b[2].view.buf;
        for (Py_ssize_t r = 0; r < nr; r++) {
            double m = 0.0;
            for (Py_ssize_t c = 0; c < nc; c++) {
                int64_t s = oth[r * nc + c];
                double v = s >= 0 ? val[s] : fill;
                m = c == 0 ? v : np_max(m, v);
            }
            out[r] = m;
        }
        Py_INCREF(Py_None);
        res = Py_None;
    }
done:
    release(b, 3);
    return res;
}

/* any_by(index, value, out): per bin i of out (n,) whether any value[m] with index[m] == i
 * is true (evidence._any_by: np.bincount(index, value, minlength=n) > 0). */
static PyObject *any_by(PyObject *self, PyObject *args) {
    PyObject *o[3];
    if (!PyArg_ParseTuple(args, "OOO", &o[0], &o[1], &o[2])) return NULL;
    Buf b[3];
    for (int i = 0; i < 3; i++) b[i].held = 0;
    PyObject *res = NULL;
    if (get(o[0], &b[0], 8, -1, 0, "index") < 0) goto done;
    Py_ssize_t m = b[0].view.len / 8;
    if (get(o[1], &b[1], 1, m, 0, "value") < 0) goto done;
    if (get(o[2], &b[2], 1, -1, 1, "out") < 0) goto done;
    {
        const int64_t *idx = b[0].view.buf;
        const uint8_t *val = b[1].view.buf;
        uint8_t *out = b[2].view.buf;
        Py_ssize_t n = b[2].view.len;
        memset(out, 0, (size_t)n);
        for (Py_ssize_t k = 0; k < m; k++) {
            if (idx[k] < 0 || idx[k] >= n) {
                PyErr_SetString(PyExc_ValueError, "index: bin out of range");
                goto done;
            }
            out[idx[k]] |= val[k] != 0;
        }
        Py_INCREF(Py_None);
        res = Py_None;
    }
done:
    release(b, 3);
    return res;
}

/* lengths(rows, echoes, tx, rx, tof, index, factor, first_only, out, listened_out)
 *
 * The acoustic lengths of one cycle's receptions per ring path (confidence.path_lengths,
 * evidence.all_lengths): reception m of (tx[m], rx[m]) is path index[tx, rx] (N × N, −1: not
 * a path; a sensor outside 0…N−1: none); out[path] = tof[m] · factor (its first echo only
 * when first_only: out (P,), else every echo: out (P, E), NaN elsewhere), listened[path]. A
 * path received twice keeps the last reception, as numpy's fancy assignment does. */
static PyObject *lengths(PyObject *self, PyObject *args) {
    PyObject *o[6];
    Py_ssize_t nm, ne;
    double factor;
    int first_only;
    if (!PyArg_ParseTuple(args, "nnOOOOdpOO", &nm, &ne, &o[0], &o[1], &o[2], &o[3], &factor,
                          &first_only, &o[4], &o[5]))
        return NULL;
    Buf b[6];
    for (int i = 0; i < 6; i++) b[i].held = 0;
    PyObject *res = NULL;
    if (nm < 0 || ne < 1) {
        PyErr_SetString(PyExc_ValueError, "bad shape");
        goto done;
    }
    if (get(o[0], &b[0], 8, nm, 0, "tx") < 0) goto done;
    if (get(o[1], &b[1], 8, nm, 0, "rx") < 0) goto done;
    if (get(o[2], &b[2], 8, nm * ne, 0, "tof") < 0) goto done;
    if (get(o[3], &b[3], 8, -1, 0, "index") < 0) goto done;
    Py_ssize_t nn = 0;
    while ((nn + 1) * (nn + 1) * 8 <= b[3].view.len) nn++;
    if (nn * nn * 8 != b[3].view.len) {
        PyErr_SetString(PyExc_ValueError, "index: not N x N");
        goto done;
    }
    if (get(o[5], &b[5], 1, -1, 1, "listened_out") < 0) goto done;
    Py_ssize_t np_ = b[5].view.len;
    Py_ssize_t width = first_only ? 1 : ne;
    if (get(o[4], &b[4], 8, np_ * width, 1, "out") < 0) goto done;
    {
        const int64_t *tx = b[0].view.buf, *rx = b[1].view.buf, *index = b[3].view.buf;
        const double *tof = b[2].view.buf;
        double *out = b[4].view.buf;
        uint8_t *listened = b[5].view.buf;
        for (Py_ssize_t i = 0; i < np_ * width; i++) out[i] = NAN;
        memset(listened, 0, (size_t)np_);
        for (Py_ssize_t m = 0; m < nm; m++) {
            if (tx[m] < 0 || tx[m] >= nn || rx[m] < 0 || rx[m] >= nn) continue;
            int64_t p = index[tx[m] * nn + rx[m]];
            if (p < 0) continue;
            if (p >= np_) {
                PyErr_SetString(PyExc_IndexError, "index: path out of range");
                goto done;
            }
            for (Py_ssize_t e = 0; e < width; e++) out[p * width + e] = tof[m * ne + e] * factor;
            listened[p] = 1;
        }
        Py_INCREF(Py_None);
        res = Py_None;
    }
done:
    release(b, 6);
    return res;
}

/* verdicts(n, nop, columns, flags, op, src, cats, others, declared, corr_nb, quiet_nb,
 *          owner_op, quiet_op, lost_op, gap_op, excused_le, excused_x,
 *          ni_out, nb_out, cats_out, nbm_out, dis_out, keep_out, verdict_out)
 *
 * EvidenceRows.cycle's two verdict passes with the explaining away between them (the numpy
 * code: evidence._verdicts_numpy). Rows r (R) of (owner, pair) op[r], source src[r] (0 error
 * code, 1 model, 2 overlap, 3 neighbourhood lines, 4 gap), category cats[r] (−1: none) and
 * other sensors others[r] (R × columns, −1: none); the last Rn rows are the overlaps (src 2),
 * corr_nb / quiet_nb (Rn,) theirs. flags: 1 the model's rows are rows nop…2·nop−1 (a model),
 * 2 confirmed, 4 model evidence (a complete model or slam_model_evidence), 8
 * slam_quiet_evidence. Outputs per sensor: informative and bad pairs, (N × NCAT) categories,
 * bad pairs against the model, pairs the model disagrees with; per (owner, pair) its verdict
 * (0 none or good, 1 bad, 2 bad as strongly as against the model). Counting only, but for the
 * explaining away's fractions nb / max(ni, 1) in double as numpy's true division. */
#define NCAT 6
static void verdict_pass(Py_ssize_t n, Py_ssize_t nop, Py_ssize_t nr, Py_ssize_t rn, int flags,
                         const int64_t *op, const int64_t *src, const int64_t *cats,
                         const uint8_t *keep, const uint8_t *corr_nb, const uint8_t *quiet_nb,
                         const int64_t *owner_op, const uint8_t *quiet_op,
                         const uint8_t *lost_op, const uint8_t *gap_op,
                         const uint8_t *excused_le, const uint8_t *excused_x, int64_t *work,
                         int64_t *ni, int64_t *nb, int64_t *cats_out, int64_t *nbm,
                         int64_t *dis, int64_t *vop) {
    /* work per op: cc[6], srcs[5], nb_ok, sim_ok, corr, quiet, sim_extra, sim_miss */
    enum { W = 17 };
    memset(work, 0, (size_t)(nop * W) * sizeof(int64_t));
    for (Py_ssize_t r = 0; r < nr; r++) {
        if (!keep[r]) continue;
        int64_t *w = work + op[r] * W;
        if (r >= nr - rn) {
            w[13] += corr_nb[r - (nr - rn)] != 0;
            w[14] += quiet_nb[r - (nr - rn)] != 0;
        }
        int64_t c = cats[r];
        if (c < 0) continue;
        int64_t s = src[r];
        w[c]++;
        w[NCAT + s]++;
        if (s == 2 && c == 0) w[11]++;
        if (s == 1) {
            if (c == 0) w[12]++;
            else if (c == 4) w[15]++;
            else if (c == 3) w[16]++;
        }
    }
    memset(ni, 0, (size_t)n * sizeof(int64_t));
    memset(nb, 0, (size_t)n * sizeof(int64_t));
    if (nbm) memset(nbm, 0, (size_t)n * sizeof(int64_t));
    if (dis) memset(dis, 0, (size_t)n * sizeof(int64_t));
    if (cats_out) memset(cats_out, 0, (size_t)(n * NCAT) * sizeof(int64_t));
    int has_sim = flags & 1, confirmed = (flags & 2) != 0;
    for (Py_ssize_t o = 0; o < nop; o++) {
        const int64_t *w = work + o * W;
        const int64_t *srcs = w + NCAT;
        int64_t nb_ok = w[11], sim_ok = w[12], sim_extra = w[15], sim_miss = w[16];
        int corroborated = w[13] > 0 || confirmed;
        int quiet = w[14] > 0 || confirmed;
        int64_t sim_bad = corroborated ? srcs[1] - sim_ok - sim_extra : 0;
        sim_bad += quiet ? sim_extra : 0;
        if (!(flags & 4))
            sim_bad = (corroborated && quiet_op[o] && (flags & 8)) ? sim_miss : 0;
        int err = srcs[0] > 0;
        int good = !err && (nb_ok > 0 || sim_ok > 0);
        int bad_n = !good && (srcs[3] > 0 || srcs[4] > 0);
        int bad_m = err || (!good && sim_bad > 0);
        int bad_p = bad_m || bad_n;
        bad_m = bad_m || (bad_n && lost_op[o]);
        bad_m = bad_m || (!good && srcs[4] > 0 && gap_op[o]);
        int64_t who = owner_op[o];
        ni[who] += good || bad_p;
        nb[who] += bad_p;
        if (nbm) nbm[who] += bad_m;
        if (vop) vop[o] = bad_m ? 2 : (bad_p ? 1 : 0);
        if (dis) {
            int k1 = has_sim ? keep[nop + o] != 0 : 0;
            int hint = (corroborated && excused_le[o] && k1) || (quiet && excused_x[o] && k1);
            dis[who] += !err && sim_ok == 0 && (sim_bad > 0 || hint);
        }
        if (cats_out)
            for (int c = 0; c < NCAT; c++) cats_out[who * NCAT + c] += w[c];
    }
}

static PyObject *verdicts(PyObject *self, PyObject *args) {
    enum { NB = 20 };
    PyObject *o[NB];
    Py_ssize_t n, nop, nc;
    int flags;
    Buf b[NB];
    for (int i = 0; i < NB; i++) b[i].held = 0;
    PyObject *res = NULL;
    uint8_t *keep = NULL;
    int64_t *work = NULL;
    if (!PyArg_ParseTuple(args, "nnniOOOOOOOOOOOOOOOOOOOO", &n, &nop, &nc, &flags, &o[0],
                          &o[1], &o[2], &o[3], &o[4], &o[5], &o[6], &o[7], &o[8], &o[9], &o[10],
                          &o[11], &o[12], &o[13], &o[14], &o[15], &o[16], &o[17], &o[18],
                          &o[19]))
        return NULL;
    if (n <= 0 || nop < 0 || nc <= 0) {
        PyErr_SetString(PyExc_ValueError, "verdicts: sizes");
        return NULL;
    }
    if (get(o[0], &b[0], 8, -1, 0, "op") < 0) goto done;
    Py_ssize_t nr = b[0].view.len / 8;
    if (get(o[1], &b[1], 8, nr, 0, "src") < 0) goto done;
    if (get(o[2], &b[2], 8, nr, 0, "cats") < 0) goto done;
    if (get(o[3], &b[3], 8, nr * nc, 0, "others") < 0) goto done;
    if (get(o[4], &b[4], 1, n, 0, "declared") < 0) goto done;
    if (get(o[5], &b[5], 1, -1, 0, "corr_nb") < 0) goto done;
    Py_ssize_t rn = b[5].view.len;
    if (get(o[6], &b[6], 1, rn, 0, "quiet_nb") < 0) goto done;
    if (get(o[7], &b[7], 8, nop, 0, "owner_op") < 0) goto done;
    const char *names[] = {"quiet_op", "lost_op", "gap_op", "excused_le", "excused_x"};
    for (int i = 0; i < 5; i++)
        if (get(o[8 + i], &b[8 + i], 1, nop, 0, names[i]) < 0) goto done;
    if (get(o[13], &b[13], 8, n, 1, "ni_out") < 0) goto done;
    if (get(o[14], &b[14], 8, n, 1, "nb_out") < 0) goto done;
    if (get(o[15], &b[15], 8, n * NCAT, 1, "cats_out") < 0) goto done;
    if (get(o[16], &b[16], 8, n, 1, "nbm_out") < 0) goto done;
    if (get(o[17], &b[17], 8, n, 1, "dis_out") < 0) goto done;
    if (get(o[18], &b[18], 1, nr, 1, "keep_out") < 0) goto done;
    if (get(o[19], &b[19], 8, nop, 1, "verdict_out") < 0) goto done;
    if (rn > nr || ((flags & 1) && 2 * nop > nr)) {
        PyErr_SetString(PyExc_ValueError, "verdicts: rows");
        goto done;
    }
    const int64_t *op = b[0].view.buf, *src = b[1].view.buf, *cats = b[2].view.buf;
    const int64_t *oth = b[3].view.buf, *owner_op = b[7].view.buf;
    const uint8_t *declared = b[4].view.buf;
    for (Py_ssize_t r = 0; r < nr; r++) {
        if (op[r] < 0 || op[r] >= nop || src[r] < 0 || src[r] > 4 || cats[r] >= NCAT) {
            PyErr_SetString(PyExc_ValueError, "verdicts: op, src or category out of range");
            goto done;
        }
    }
    for (Py_ssize_t i = 0; i < nr * nc; i++) {
        if (oth[i] >= n) {
            PyErr_SetString(PyExc_IndexError, "others: sensor out of range");
            goto done;
        }
    }
    for (Py_ssize_t i = 0; i < nop; i++) {
        if (owner_op[i] < 0 || owner_op[i] >= n) {
            PyErr_SetString(PyExc_IndexError, "owner_op: sensor out of range");
            goto done;
        }
    }
    keep = b[18].view.buf;
    work = malloc((size_t)(nop > 0 ? nop : 1) * 17 * sizeof(int64_t));
    double *frac = malloc((size_t)n * sizeof(double));
    if (!work || !frac) {
        free(frac);
        PyErr_NoMemory();
        goto done;
    }
    int64_t *ni = b[13].view.buf, *nb = b[14].view.buf;
    /* masking: rows with a declared other sensor */
    rows_none_of(nr, nc, oth, declared, keep);
    const uint8_t *cn = b[5].view.buf, *qn = b[6].view.buf;
    const uint8_t *qo = b[8].view.buf, *lo = b[9].view.buf, *go = b[10].view.buf;
    const uint8_t *el = b[11].view.buf, *ex = b[12].view.buf;
    verdict_pass(n, nop, nr, rn, flags, op, src, cats, keep, cn, qn, owner_op, qo, lo, go, el,
                 ex, work, ni, nb, NULL, NULL, NULL, NULL);
    for (Py_ssize_t i = 0; i < n; i++) {
        frac[i] = ni[i] > 0 ? (double)nb[i] / (double)(ni[i] > 1 ? ni[i] : 1) : 0.0;
        if (declared[i]) frac[i] = 1.0;
    }
    /* explaining away: rows whose other sensors are clearly more suspect this cycle */
    for (Py_ssize_t r = 0; r < nr; r++) {
        double m = 0.0;
        for (Py_ssize_t c = 0; c < nc; c++) {
            int64_t s = oth[r * nc + c];
            double v = s >= 0 ? frac[s] : 0.0;
            m = c == 0 ? v : np_max(m, v);
        }
        if (m > 0.5 && m > frac[owner_op[op[r]]] + 0.2) keep[r] = 0;
    }
    free(frac);
    verdict_pass(n, nop, nr, rn, flags, op, src, cats, keep, cn, qn, owner_op, qo, lo, go, el,
                 ex, work, ni, nb, b[15].view.buf, b[16].view.buf, b[17].view.buf,
                 b[19].view.buf);
    Py_INCREF(Py_None);
    res = Py_None;
done:
    free(work);
    release(b, NB);
    return res;
}

/* tracker(n, k, window_len, keep, flags, scalars, <state ×20>, <evidence ×15>) -> (new, back)
 *
 * sonard.faults.diagnosis.SensorTracker._update_numpy after its time-base evidence (m_llr,
 * computed in Python): one cycle folded into the CUSUMs, the verdict window, the episode
 * signature and the covered run, in place on the tracker's arrays, the numpy code's
 * operations in its order (the CUSUM steps and recovery sums as numpy adds them: the same
 * doubles). ``k`` is the cycle count after this cycle (the window slot written is
 * (k − 1) mod window_len); flags: 1 reciprocity evidence given, 2 covered_hold given,
 * 4 covered_start given. scalars: cycle_llr_max, cusum_drift, covered_spread_m,
 * declare_llr, clear_llr, l_extra, l_same, intermittent_bad, covered_cycles. Returns the
 * newly declared and the reintegrated sensors (ascending). */
static PyObject *tracker(PyObject *self, PyObject *args) {
    enum { NB = 36 };
    PyObject *o[NB];
    Py_ssize_t n, k, wl, keep;
    int flags;
    double cap, drift, spread, declare, clear, l_extra, l_same, ibad, ccyc;
    Buf b[NB];
    for (int i = 0; i < NB; i++) b[i].held = 0;
    PyObject *res = NULL, *lnew = NULL, *lback = NULL;
    uint8_t *tmp = NULL;
    if (!PyArg_ParseTuple(args, "nnnni(ddddddddd)OOOOOOOOOOOOOOOOOOOOOOOOOOOOOOOOOOOO", &n, &k,
                          &wl, &keep, &flags, &cap, &drift, &spread, &declare, &clear,
                          &l_extra, &l_same, &ibad, &ccyc, &o[0], &o[1], &o[2], &o[3], &o[4],
                          &o[5], &o[6], &o[7], &o[8], &o[9], &o[10], &o[11], &o[12], &o[13],
                          &o[14], &o[15], &o[16], &o[17], &o[18], &o[19], &o[20], &o[21],
                          &o[22], &o[23], &o[24], &o[25], &o[26], &o[27], &o[28], &o[29],
                          &o[30], &o[31], &o[32], &o[33], &o[34], &o[35]))
        return NULL;
    if (n <= 0 || wl <= 0 || keep <= 0 || k <= 0) {
        PyErr_SetString(PyExc_ValueError, "tracker: sizes");
        return NULL;
    }
    const Py_ssize_t nc = 2 * keep + 1;
    /* state (writable): s r h m declared window ep_cats ep_cycles ep_assessed ep_dead_like
     * ep_direct ep_ratios ep_n_direct ep_n_ratios by_window by_cover by_recip by_scale
     * cov_run cov_d h_llr_out */
    const Py_ssize_t item[NB] = {8, 8, 8, 8, 1, 1, 8, 8, 8, 8, 8, 8, 8, 8, 1, 1, 1, 1, 8, 8, 8,
                                 /* evidence: llr informative need bad categories own_heard
                                  * own_expected direct_d ratios covered covered_hold
                                  * covered_start recip_pairs recip_extra m_llr */
                                 8, 8, 8, 8, 8, 1, 1, 8, 8, 1, 1, 1, 8, 8, 8};
    const Py_ssize_t count[NB] = {n, n, n, n, n, wl * n, n * 6, n, n, n, n * nc, n * nc, n, n,
                                  n, n, n, n, n, n, n,
                                  n, n, n, n, n * 6, n, n, n, n, n, n, n, n, n, n};
    const char *names[NB] = {
        "s", "r", "h", "m", "declared", "window", "ep_cats", "ep_cycles", "ep_assessed",
        "ep_dead_like", "ep_direct", "ep_ratios", "ep_n_direct", "ep_n_ratios", "by_window",
        "by_cover", "by_recip", "by_scale", "cov_run", "cov_d", "h_llr_out", "llr",
        "informative", "need", "bad", "categories", "own_heard", "own_expected", "direct_d",
        "ratios", "covered", "covered_hold", "covered_start", "recip_pairs", "recip_extra",
        "m_llr"};
    for (int i = 0; i < NB; i++) {
        int none_ok = (i == 31 && !(flags & 2)) || (i == 32 && !(flags & 4)) ||
                      ((i == 33 || i == 34) && !(flags & 1));
        if (get_buffer(o[i], &b[i], item[i], count[i], i <= 20, none_ok, names[i]) < 0)
            goto done;
    }
    {
        double *s = b[0].view.buf, *r = b[1].view.buf, *h = b[2].view.buf, *m = b[3].view.buf;
        uint8_t *declared = b[4].view.buf;
        int8_t *window = b[5].view.buf;
        int64_t *ep_cats = b[6].view.buf, *ep_cycles = b[7].view.buf;
        int64_t *ep_assessed = b[8].view.buf, *ep_dead = b[9].view.buf;
        double *ep_direct = b[10].view.buf, *ep_ratios = b[11].view.buf;
        int64_t *n_direct = b[12].view.buf, *n_ratios = b[13].view.buf;
        uint8_t *by_window = b[14].view.buf, *by_cover = b[15].view.buf;
        uint8_t *by_recip = b[16].view.buf, *by_scale = b[17].view.buf;
        int64_t *cov_run = b[18].view.buf;
        double *cov_d = b[19].view.buf, *h_llr = b[20].view.buf;
        const double *llr = b[21].view.buf;
        const int64_t *inf = b[22].view.buf, *need = b[23].view.buf, *bad = b[24].view.buf;
        const int64_t *cats = b[25].view.buf;
        const uint8_t *own_heard = b[26].view.buf, *own_exp = b[27].view.buf;
        const double *dd = b[28].view.buf, *ratios = b[29].view.buf;
        const uint8_t *covered = b[30].view.buf;
        const uint8_t *chold = (flags & 2) ? b[31].view.buf : NULL;
        const uint8_t *cstart = (flags & 4) ? b[32].view.buf : NULL;
        const int64_t *rp = (flags & 1) ? b[33].view.buf : NULL;
        const int64_t *rx = (flags & 1) ? b[34].view.buf : NULL;
        const double *m_llr = b[35].view.buf;
        const double strong_at = 0.75 * cap;
        const double mcap = -cap;
        int8_t *slot = window + ((k - 1) % wl) * n;
        const int64_t oldest = k % wl;
        tmp = malloc((size_t)n * 2);
        lnew = PyList_New(0);
        lback = PyList_New(0);
        if (!tmp || !lnew || !lback) {
            if (!tmp) PyErr_NoMemory();
            goto done;
        }
        uint8_t *isnew = tmp, *isback = tmp + n;
        for (Py_ssize_t i = 0; i < n; i++) {
            int assessed = inf[i] >= need[i];
            int strong = assessed && llr[i] >= strong_at;
            int good = assessed && llr[i] < 0.0;
            slot[i] = (int8_t)(strong ? 1 : (good ? -1 : 0));
        }
        for (Py_ssize_t i = 0; i < n; i++) {
            int dec = declared[i];
            int assessed = inf[i] >= need[i];
            /* episode signatures (restart when the evidence has gone back to zero) */
            if (!dec && s[i] <= 0.0 && llr[i] > 0.0) {
                for (int c = 0; c < 6; c++) ep_cats[i * 6 + c] = 0;
                ep_cycles[i] = ep_assessed[i] = ep_dead[i] = n_direct[i] = n_ratios[i] = 0;
            }
            int upd = (assessed || dec) && !(dec && ep_cycles[i] >= keep);
            if (upd) {
                for (int c = 0; c < 6; c++) ep_cats[i * 6 + c] += cats[i * 6 + c];
                ep_cycles[i] += 1;
                ep_assessed[i] += assessed;
                ep_dead[i] += !own_heard[i] && own_exp[i];
                if (isfinite(dd[i])) {
                    ep_direct[i * nc + n_direct[i]] = dd[i];
                    if (++n_direct[i] > 2 * keep) {
                        memmove(ep_direct + i * nc, ep_direct + i * nc + n_direct[i] - keep,
                                (size_t)keep * sizeof(double));
                        n_direct[i] = keep;
                    }
                }
                if (isfinite(ratios[i])) {
                    ep_ratios[i * nc + n_ratios[i]] = ratios[i];
                    if (++n_ratios[i] > 2 * keep) {
                        memmove(ep_ratios + i * nc, ep_ratios + i * nc + n_ratios[i] - keep,
                                (size_t)keep * sizeof(double));
                        n_ratios[i] = keep;
                    }
                }
            }
            /* the CUSUM: a weak good cycle decays it in proportion */
            int weak_good = !assessed && inf[i] > 0 && bad[i] == 0;
            double decay = mcap * (double)inf[i] / (double)(need[i] > 1 ? need[i] : 1);
            double step = assessed ? llr[i] - drift : (weak_good ? decay : 0.0);
            s[i] = dec ? 0.0 : np_max(0.0, s[i] + step);
            double hl = rp ? (double)rx[i] * l_extra + (double)(rp[i] - rx[i]) * l_same : 0.0;
            h_llr[i] = hl;
            h[i] = dec ? 0.0 : np_max(0.0, h[i] + hl);
            m[i] = dec ? 0.0 : np_max(0.0, m[i] + m_llr[i]);
            double rec = llr[i] + ((dec && by_recip[i]) ? hl : 0.0);
            rec += (dec && by_scale[i]) ? m_llr[i] : 0.0;
            r[i] = dec ? np_max(0.0, r[i] - rec) : 0.0;
            int64_t nbad = 0, ngood = 0;
            for (Py_ssize_t j = 0; j < wl; j++) {
                int8_t v = window[j * n + i];
                nbad += v == 1;
                ngood += v == -1;
            }
            int intermittent = (double)nbad >= ibad && ngood >= 1;
            /* covered: the signature at a constant distance on end */
            double d = dd[i];
            int same = fabs(d - cov_d[i]) <= spread;
            int run = cov_run[i] > 0;
            int cont = covered[i] && run && same;
            int hold = !covered[i] && !isfinite(d) && run;
            if (chold) hold = hold || (!covered[i] && chold[i] && run && same);
            int start = covered[i] || (cstart && cstart[i] && cov_run[i] == 0);
            cov_d[i] = (cont || hold) ? cov_d[i] : (start ? d : NAN);
            cov_run[i] = cont ? cov_run[i] + 1 : (hold ? cov_run[i] : (start ? 1 : 0));
            int bcover = (double)cov_run[i] >= ccyc;
            int bcusum = s[i] >= declare, brecip = h[i] >= declare, bscale = m[i] >= declare;
            int nw = !dec && (bcusum || intermittent || bcover || brecip || bscale);
            int interleaved = 0;
            if (nw && intermittent) { /* a good cycle between strongly bad ones */
                int64_t before = 0;
                for (Py_ssize_t j = 0; j < wl; j++) {
                    int8_t v = window[((oldest + j) % wl) * n + i];
                    before += v == 1;
                    if (v == -1 && before > 0 && before < nbad) interleaved = 1;
                }
            }
            by_cover[i] = nw && bcover;
            if (nw) {
                by_recip[i] = brecip && !bcover;
                by_scale[i] = bscale && !brecip && !bcover;
            }
            by_window[i] = nw && (!bcusum || (intermittent && interleaved)) && !bcover &&
                           !brecip && !bscale;
            int bk = dec && r[i] >= clear && nbad == 0 && !covered[i] && !(hl > 0.0) &&
                     !(m_llr[i] > 0.0);
            declared[i] = (dec || nw) && !bk;
            if (nw || bk) s[i] = r[i] = h[i] = m[i] = 0.0;
            if (bk) {
                by_recip[i] = by_scale[i] = 0;
                cov_run[i] = 0;
                cov_d[i] = NAN;
                for (Py_ssize_t j = 0; j < wl; j++) window[j * n + i] = 0;
            }
            isnew[i] = (uint8_t)nw;
            isback[i] = (uint8_t)bk;
        }
        for (Py_ssize_t i = 0; i < n; i++) {
            PyObject *v;
            if (isnew[i]) {
                if (!(v = PyLong_FromSsize_t(i)) || PyList_Append(lnew, v) < 0) {
                    Py_XDECREF(v);
                    goto done;
                }
                Py_DECREF(v);
            }
        }
        for (Py_ssize_t i = 0; i < n; i++) {
            PyObject *v;
            if (isback[i]) {
                if (!(v = PyLong_FromSsize_t(i)) || PyList_Append(lback, v) < 0) {
                    Py_XDECREF(v);
                    goto done;
                }
                Py_DECREF(v);
            }
        }
        res = PyTuple_Pack(2, lnew, lback);
    }
done:
    free(tmp);
    Py_XDECREF(lnew);
    Py_XDECREF(lback);
    release(b, NB);
    return res;
}

/* sensor_llr(n, min_rows, (l_silent_x, l_bad, l_good, cap), verdict_op, op_cross, st_op,
 *            avail_op, quiet, owner_op, op_partner, own_heard, ni, nb, nb_model,
 *            llr_out, need_out, nbx_out)
 *
 * The tail of sonard.faults.evidence.EvidenceRows.cycle (_sensor_llr_numpy, the reference):
 * per sensor its silent cross pairs (a bad verdict against the model on a cross pair silent
 * both ways, the sensor quiet, the partner hearing), the capped log-likelihood ratio of its
 * verdicts and the informative pairs it needs, numpy's arithmetic in its order. */
static PyObject *sensor_llr(PyObject *self, PyObject *args) {
    enum { NB = 14 };
    PyObject *o[NB];
    Py_ssize_t n, min_rows;
    double l_sx, l_bad, l_good, cap;
    Buf b[NB];
    for (int i = 0; i < NB; i++) b[i].held = 0;
    PyObject *res = NULL;
    int64_t *listened = NULL;
    if (!PyArg_ParseTuple(args, "nn(dddd)OOOOOOOOOOOOOO", &n, &min_rows, &l_sx, &l_bad, &l_good,
                          &cap, &o[0], &o[1], &o[2], &o[3], &o[4], &o[5], &o[6], &o[7], &o[8],
                          &o[9], &o[10], &o[11], &o[12], &o[13]))
        return NULL;
    if (n <= 0) {
        PyErr_SetString(PyExc_ValueError, "sensor_llr: sizes");
        return NULL;
    }
    if (get(o[0], &b[0], 8, -1, 0, "verdict_op") < 0) goto done;
    Py_ssize_t nop = b[0].view.len / 8;
    const Py_ssize_t item[NB] = {8, 1, 8, 1, 1, 8, 8, 1, 8, 8, 8, 8, 8, 8};
    const Py_ssize_t count[NB] = {nop, nop, nop, nop, n, nop, nop, n, n, n, n, n, n, n};
    const char *names[NB] = {"verdict_op", "op_cross", "st_op", "avail_op", "quiet", "owner_op",
                             "op_partner", "own_heard", "ni", "nb", "nb_model", "llr_out",
                             "need_out", "nbx_out"};
    for (int i = 1; i < 14; i++)
        if (get(o[i], &b[i], item[i], count[i], i >= 11, names[i]) < 0) goto done;
    const int64_t *verdict = b[0].view.buf, *st = b[2].view.buf, *owner = b[5].view.buf;
    const int64_t *partner = b[6].view.buf;
    const uint8_t *cross = b[1].view.buf, *avail = b[3].view.buf, *quiet = b[4].view.buf;
    const uint8_t *heard = b[7].view.buf;
    const int64_t *ni = b[8].view.buf, *nb = b[9].view.buf, *nbm = b[10].view.buf;
    double *llr = b[11].view.buf;
    int64_t *need = b[12].view.buf, *nbx = b[13].view.buf;
    for (Py_ssize_t q = 0; q < nop; q++) {
        if (owner[q] < 0 || owner[q] >= n || partner[q] < 0 || partner[q] >= n) {
            PyErr_SetString(PyExc_IndexError, "sensor_llr: sensor out of range");
            goto done;
        }
    }
    listened = calloc((size_t)n, sizeof(int64_t));
    if (!listened) {
        PyErr_NoMemory();
        goto done;
    }
    for (Py_ssize_t i = 0; i < n; i++) nbx[i] = 0;
    for (Py_ssize_t q = 0; q < nop; q++) {
        int64_t o_ = owner[q];
        /* st: 0 heard, 1 silent, 2 error, 3 unheard (sonard.faults.confidence) */
        if (verdict[q] == 2 && cross[q] && st[q] == 1 && quiet[o_] && heard[partner[q]])
            nbx[o_] += 1;
        if (st[q] != 3 && avail[q]) listened[o_] += 1;
    }
    const double mr = (double)(min_rows > 1 ? min_rows : 1);
    const double mcap = -cap;
    for (Py_ssize_t i = 0; i < n; i++) {
        double v = (double)nbx[i] * l_sx + (double)(nb[i] - nbx[i]) * l_bad +
                   (double)(ni[i] - nb[i]) * l_good;
        double ne = (double)listened[i] < (double)min_rows ? (double)listened[i]
                                                           : (double)min_rows;
        int64_t nd = (int64_t)ne;
        if (nd < 1) nd = 1;
        double hi = cap * np_max(1.0, (double)nbm[i] / mr);
        if (nbx[i] > 0) {
            hi = np_max(hi, l_sx);
            nd = 1;
        }
        need[i] = nd;
        llr[i] = ni[i] >= nd ? np_min(np_max(v, mcap), hi) : 0.0;
    }
    Py_INCREF(Py_None);
    res = Py_None;
done:
    free(listened);
    release(b, NB);
    return res;
}

/* ratios(n, length_ab, length_ba, x_pair, x_owner, x_owner_is_b, x_partner, declared, out)
 *
 * sonard.faults.evidence._ratios_numpy: per sensor the median (numpy's: the mean of the two
 * middle values) received / transmitted length ratio over its cross pairs heard both ways
 * whose partner is not declared; NaN where none. */
static PyObject *ratios(PyObject *self, PyObject *args) {
    enum { NB = 8 };
    PyObject *o[NB];
    Py_ssize_t n;
    Buf b[NB];
    for (int i = 0; i < NB; i++) b[i].held = 0;
    PyObject *res = NULL;
    double *vals = NULL;
    Py_ssize_t *cnt = NULL;
    if (!PyArg_ParseTuple(args, "nOOOOOOOO", &n, &o[0], &o[1], &o[2], &o[3], &o[4], &o[5],
                          &o[6], &o[7]))
        return NULL;
    if (n <= 0) {
        PyErr_SetString(PyExc_ValueError, "ratios: sizes");
        return NULL;
    }
    if (get(o[0], &b[0], 8, -1, 0, "length_ab") < 0) goto done;
    Py_ssize_t np_ = b[0].view.len / 8;
    if (get(o[1], &b[1], 8, np_, 0, "length_ba") < 0) goto done;
    if (get(o[2], &b[2], 8, -1, 0, "x_pair") < 0) goto done;
    Py_ssize_t nx = b[2].view.len / 8;
    if (get(o[3], &b[3], 8, nx, 0, "x_owner") < 0) goto done;
    if (get(o[4], &b[4], 1, nx, 0, "x_owner_is_b") < 0) goto done;
    if (get(o[5], &b[5], 8, nx, 0, "x_partner") < 0) goto done;
    if (get(o[6], &b[6], 1, n, 0, "declared") < 0) goto done;
    if (get(o[7], &b[7], 8, n, 1, "out") < 0) goto done;
    const double *la = b[0].view.buf, *lb = b[1].view.buf;
    const int64_t *xp = b[2].view.buf, *xo = b[3].view.buf, *xq = b[5].view.buf;
    const uint8_t *isb = b[4].view.buf, *declared = b[6].view.buf;
    double *out = b[7].view.buf;
    for (Py_ssize_t j = 0; j < nx; j++) {
        if (xp[j] < 0 || xp[j] >= np_ || xo[j] < 0 || xo[j] >= n || xq[j] < 0 || xq[j] >= n) {
            PyErr_SetString(PyExc_IndexError, "ratios: index out of range");
            goto done;
        }
    }
    vals = malloc((size_t)(nx > 0 ? nx : 1) * sizeof(double));
    cnt = calloc((size_t)n + 1, sizeof(Py_ssize_t));
    if (!vals || !cnt) {
        PyErr_NoMemory();
        goto done;
    }
    /* per owner its values, in blocks (counting sort by owner), each block sorted */
    for (Py_ssize_t j = 0; j < nx; j++) {
        double r = isb[j] ? la[xp[j]] / lb[xp[j]] : lb[xp[j]] / la[xp[j]];
        if (isfinite(r) && !declared[xq[j]]) cnt[xo[j] + 1] += 1;
    }
    for (Py_ssize_t i = 0; i < n; i++) cnt[i + 1] += cnt[i];
    {
        Py_ssize_t *fill = malloc((size_t)n * sizeof(Py_ssize_t));
        if (!fill) {
            PyErr_NoMemory();
            goto done;
        }
        for (Py_ssize_t i = 0; i < n; i++) fill[i] = cnt[i];
        for (Py_ssize_t j = 0; j < nx; j++) {
            double r = isb[j] ? la[xp[j]] / lb[xp[j]] : lb[xp[j]] / la[xp[j]];
            if (isfinite(r) && !declared[xq[j]]) {
                /* insertion into the owner's block, ascending */
                Py_ssize_t lo = cnt[xo[j]], k = fill[xo[j]]++;
                while (k > lo && vals[k - 1] > r) {
                    vals[k] = vals[k - 1];
                    k--;
                }
                vals[k] = r;
            }
        }
        free(fill);
    }
    for (Py_ssize_t i = 0; i < n; i++) {
        Py_ssize_t lo = cnt[i], c = cnt[i + 1] - cnt[i];
        out[i] = c > 0 ? 0.5 * (vals[lo + (c - 1) / 2] + vals[lo + c / 2]) : NAN;
    }
    Py_INCREF(Py_None);
    res = Py_None;
done:
    free(vals);
    free(cnt);
    release(b, NB);
    return res;
}

/* pair_readings(length, listened, pair_ab, pair_ba, half_separation, consistency, range_max,
 *               distance_out, status_out, la_out, lb_out)
 *
 * sonard.faults.confidence.pair_readings without masked paths (Dr of 7.3): both directions
 * averaged when consistent, the error code when not; the distance about the (virtual)
 * sensor by eq. 4.94 (sonard.geometry.sound.cross_circle_radius's operations) confined to
 * d_max, numpy's arithmetic in its order. Status: 0 heard, 1 silent, 2 error, 3 unheard. */
static PyObject *pair_readings(PyObject *self, PyObject *args) {
    enum { NB = 9 };
    PyObject *o[NB];
    double tol, rmax;
    Buf b[NB];
    for (int i = 0; i < NB; i++) b[i].held = 0;
    PyObject *res = NULL;
    if (!PyArg_ParseTuple(args, "OOOOOddOOOO", &o[0], &o[1], &o[2], &o[3], &o[4], &tol, &rmax,
                          &o[5], &o[6], &o[7], &o[8]))
        return NULL;
    if (get(o[0], &b[0], 8, -1, 0, "length") < 0) goto done;
    Py_ssize_t np_ = b[0].view.len / 8;
    if (get(o[1], &b[1], 1, np_, 0, "listened") < 0) goto done;
    if (get(o[2], &b[2], 8, -1, 0, "pair_ab") < 0) goto done;
    Py_ssize_t nq = b[2].view.len / 8;
    if (get(o[3], &b[3], 8, nq, 0, "pair_ba") < 0) goto done;
    if (get(o[4], &b[4], 8, np_, 0, "half_separation") < 0) goto done;
    if (get(o[5], &b[5], 8, nq, 1, "distance_out") < 0) goto done;
    if (get(o[6], &b[6], 8, nq, 1, "status_out") < 0) goto done;
    if (get(o[7], &b[7], 8, nq, 1, "la_out") < 0) goto done;
    if (get(o[8], &b[8], 8, nq, 1, "lb_out") < 0) goto done;
    {
        const double *length = b[0].view.buf, *hs = b[4].view.buf;
        const uint8_t *listened = b[1].view.buf;
        const int64_t *ab = b[2].view.buf, *ba = b[3].view.buf;
        double *dist = b[5].view.buf, *la_o = b[7].view.buf, *lb_o = b[8].view.buf;
        int64_t *status = b[6].view.buf;
        for (Py_ssize_t q = 0; q < nq; q++) {
            if (ab[q] < 0 || ab[q] >= np_ || ba[q] < 0 || ba[q] >= np_) {
                PyErr_SetString(PyExc_IndexError, "pair_readings: path out of range");
                goto done;
            }
        }
        for (Py_ssize_t q = 0; q < nq; q++) {
            int sa = listened[ab[q]], sb = listened[ba[q]];
            double la = sa ? length[ab[q]] : NAN, lb = sb ? length[ba[q]] : NAN;
            int ha = isfinite(la), hb = isfinite(lb);
            int agree = ha && hb && fabs(la - lb) <= tol;
            double mean = agree ? 0.5 * (la + lb)
                                : ((ha && !sb) ? la : ((hb && !sa) ? lb : NAN));
            int64_t st = 2;
            if (isfinite(mean)) st = 0;
            if ((sa && sb && !ha && !hb) || (sa && !sb && !ha) || (sb && !sa && !hb)) st = 1;
            if (!sa && !sb) st = 3;
            double half = 0.5 * mean, sep = hs[ab[q]];
            double sq = half * half - sep * sep;
            double d = sq >= 0.0 ? sqrt(np_max(sq, 0.0)) : NAN;
            d = np_min(d, rmax);
            d = st == 1 ? rmax : (st == 0 ? d : NAN);
            if (st == 0 && !isfinite(d)) st = 2;
            dist[q] = d;
            status[q] = st;
            la_o[q] = la;
            lb_o[q] = lb;
        }
    }
    Py_INCREF(Py_None);
    res = Py_None;
done:
    release(b, NB);
    return res;
}

/* step1(sp, heard, status, distance, sim, sure, dmax_eps, agree, expect_max, complete,
 *       cat_out, exp_out, heard_out)
 *
 * sonard.faults.evidence._step1_numpy: each (owner, pair) step-1 row's category against the
 * model before what may be heard — ok / late / early where both the pair and the model
 * have an echo, missing where the (narrowed-cone) model's echo is sure and within reach
 * and the pair silent, extra where the pair heard one the model lacks (complete model
 * only); per row also whether the model expects an echo and the pair heard one. ``sure``
 * None: the model itself. Status: 0 heard, 1 silent. */
static PyObject *step1(PyObject *self, PyObject *args) {
    enum { NB = 9 };
    PyObject *o[NB];
    double dmax_eps, agree, expect_max;
    int complete;
    Buf b[NB];
    for (int i = 0; i < NB; i++) b[i].held = 0;
    PyObject *res = NULL;
    if (!PyArg_ParseTuple(args, "OOOOOOdddpOOO", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5],
                          &dmax_eps, &agree, &expect_max, &complete, &o[6], &o[7], &o[8]))
        return NULL;
    if (get(o[0], &b[0], 8, -1, 0, "sp") < 0) goto done;
    Py_ssize_t nop = b[0].view.len / 8;
    if (get(o[1], &b[1], 1, -1, 0, "heard") < 0) goto done;
    Py_ssize_t np_ = b[1].view.len;
    if (get(o[2], &b[2], 8, np_, 0, "status") < 0) goto done;
    if (get(o[3], &b[3], 8, np_, 0, "distance") < 0) goto done;
    if (get(o[4], &b[4], 8, np_, 0, "sim") < 0) goto done;
    if (get_buffer(o[5], &b[5], 8, np_, 0, 1, "sure") < 0) goto done;
    if (get(o[6], &b[6], 8, nop, 1, "cat_out") < 0) goto done;
    if (get(o[7], &b[7], 1, nop, 1, "exp_out") < 0) goto done;
    if (get(o[8], &b[8], 1, nop, 1, "heard_out") < 0) goto done;
    {
        const int64_t *sp = b[0].view.buf, *st = b[2].view.buf;
        const uint8_t *heard = b[1].view.buf;
        const double *dist = b[3].view.buf, *sim = b[4].view.buf;
        const double *sure = o[5] == Py_None ? sim : (const double *)b[5].view.buf;
        int64_t *cat = b[6].view.buf;
        uint8_t *exp_o = b[7].view.buf, *h_o = b[8].view.buf;
        for (Py_ssize_t r = 0; r < nop; r++) {
            if (sp[r] < 0 || sp[r] >= np_) {
                PyErr_SetString(PyExc_IndexError, "step1: pair out of range");
                goto done;
            }
        }
        for (Py_ssize_t r = 0; r < nop; r++) {
            int64_t q = sp[r];
            double sq = sim[q];
            int exp = sq < dmax_eps;
            int h = heard[q];
            int64_t s = st[q];
            double x = dist[q] - sq;
            int64_t c = -1;
            if (h && exp) {
                if (fabs(x) <= agree) c = 0;
                if (x > agree) c = 1;
                if (x < -agree) c = 2;
            }
            double sd = sure[q];
            int sure_exp = sd < expect_max && fabs(sd - sq) <= agree;
            if (exp && sure_exp && s == 1) c = 3;
            if (exp && sure_exp && s == 0 && !h) c = 3;
            if (h && !exp) c = complete ? 4 : -1;
            cat[r] = c;
            exp_o[r] = (uint8_t)exp;
            h_o[r] = (uint8_t)h;
        }
    }
    Py_INCREF(Py_None);
    res = Py_None;
done:
    release(b, NB);
    return res;
}

/* step2(heard, status, distance, sim, dmax_eps, agree, memory, complete, agreed_age,
 *       agreed_d, rows_test, rows_ref, nb_x, avail_nb, lately_out, cat_out, corr_out,
 *       quiet_out) -> confirmed
 *
 * sonard.faults.evidence._step2_numpy: per pair whether the model agrees with it (and its
 * memory of MODEL_MEMORY cycles: agreed_age and agreed_d updated in place), whether a
 * surveyed map is confirmed by the ring as a whole; per step-2 row (7.4) its category and
 * whether its reference pair confirms the model or is silent as the model predicts.
 * ``sim`` None: no model. Status: 0 heard, 1 silent. */
static PyObject *step2(PyObject *self, PyObject *args) {
    enum { NB = 14 };
    PyObject *o[NB];
    double dmax_eps, agree;
    Py_ssize_t memory;
    int complete;
    Buf b[NB];
    for (int i = 0; i < NB; i++) b[i].held = 0;
    PyObject *res = NULL;
    if (!PyArg_ParseTuple(args, "OOOOddnpOOOOOOOOOO", &o[0], &o[1], &o[2], &o[3], &dmax_eps,
                          &agree, &memory, &complete, &o[4], &o[5], &o[6], &o[7], &o[8], &o[9],
                          &o[10], &o[11], &o[12], &o[13]))
        return NULL;
    if (get(o[0], &b[0], 1, -1, 0, "heard") < 0) goto done;
    Py_ssize_t np_ = b[0].view.len;
    if (get(o[1], &b[1], 8, np_, 0, "status") < 0) goto done;
    if (get(o[2], &b[2], 8, np_, 0, "distance") < 0) goto done;
    if (get_buffer(o[3], &b[3], 8, np_, 0, 1, "sim") < 0) goto done;
    if (get(o[4], &b[4], 8, np_, 1, "agreed_age") < 0) goto done;
    if (get(o[5], &b[5], 8, np_, 1, "agreed_d") < 0) goto done;
    if (get(o[6], &b[6], 8, -1, 0, "rows_test") < 0) goto done;
    Py_ssize_t rn = b[6].view.len / 8;
    if (get(o[7], &b[7], 8, rn, 0, "rows_ref") < 0) goto done;
    if (get(o[8], &b[8], 8, rn, 0, "nb_x") < 0) goto done;
    if (get(o[9], &b[9], 1, rn, 0, "avail_nb") < 0) goto done;
    if (get(o[10], &b[10], 1, np_, 1, "lately_out") < 0) goto done;
    if (get(o[11], &b[11], 8, rn, 1, "cat_out") < 0) goto done;
    if (get(o[12], &b[12], 1, rn, 1, "corr_out") < 0) goto done;
    if (get(o[13], &b[13], 1, rn, 1, "quiet_out") < 0) goto done;
    {
        const uint8_t *heard = b[0].view.buf, *avail = b[9].view.buf;
        const int64_t *st = b[1].view.buf, *t = b[6].view.buf, *r = b[7].view.buf;
        const double *dist = b[2].view.buf, *nbx = b[8].view.buf;
        const double *sim = o[3] == Py_None ? NULL : (const double *)b[3].view.buf;
        int64_t *age = b[4].view.buf, *cat = b[11].view.buf;
        double *agreed = b[5].view.buf;
        uint8_t *lately = b[10].view.buf, *corr = b[12].view.buf, *quiet = b[13].view.buf;
        for (Py_ssize_t k = 0; k < rn; k++) {
            if (t[k] < 0 || t[k] >= np_ || r[k] < 0 || r[k] >= np_) {
                PyErr_SetString(PyExc_IndexError, "step2: pair out of range");
                goto done;
            }
        }
        /* model_ok and model_quiet per pair, kept in lately_out's bits 1 and 2 meanwhile */
        Py_ssize_t n_both = 0, n_ok = 0;
        for (Py_ssize_t q = 0; q < np_; q++) {
            int ok = 0, mq = 0;
            if (sim) {
                mq = st[q] == 1 && sim[q] >= dmax_eps;
                ok = heard[q] && sim[q] < dmax_eps && fabs(dist[q] - sim[q]) <= agree;
                n_both += heard[q] && sim[q] < dmax_eps;
                n_ok += ok;
            }
            age[q] += 1;
            if (ok) {
                age[q] = 0;
                agreed[q] = dist[q];
            }
            int late = ok || (heard[q] && age[q] < memory && fabs(dist[q] - agreed[q]) <= agree);
            lately[q] = (uint8_t)(late | (ok << 1) | (mq << 2));
        }
        for (Py_ssize_t k = 0; k < rn; k++) {
            int64_t c = -1;
            if (heard[t[k]] && heard[r[k]]) {
                if (fabs(nbx[k]) <= agree) c = 0;
                if (nbx[k] > agree) c = 1;
                if (nbx[k] < -agree) c = 2;
            }
            cat[k] = avail[k] ? c : -1;
            corr[k] = (uint8_t)(((lately[r[k]] >> 1) & 1) && avail[k]);
            quiet[k] = (uint8_t)(((lately[r[k]] >> 2) & 1) && avail[k]);
        }
        for (Py_ssize_t q = 0; q < np_; q++) lately[q] &= 1;
        int confirmed = sim && complete && n_both >= 3 && (double)n_ok >= 0.7 * (double)n_both;
        res = PyBool_FromLong(confirmed);
    }
done:
    release(b, NB);
    return res;
}

/* evidence._recip_numpy: the reciprocity test's pass over the cross pairs q (paths ab[q],
 * ba[q], sensors a[q], b[q]) with e echoes per path: ua / ub the echoes of one direction the
 * other lacks (not within tol of any of its echoes, not beyond the last of a full list +
 * tol), na / nb those also not within persist of the pair's echoes of the previous cycle
 * (prev, both directions; none: has_prev 0), comp_a / comp_b compared both ways with the
 * partner not declared, not_ua / not_ub no echo the other lacks; per sensor the pairs
 * compared and the extra ones (bincounts as counts). */
static PyObject *recip(PyObject *self, PyObject *args) {
    enum { NB = 16 };
    PyObject *o[NB];
    Py_ssize_t nq, e, np_, n;
    double tol, persist;
    int has_prev;
    Buf b[NB];
    for (int i = 0; i < NB; i++) b[i].held = 0;
    PyObject *res = NULL;
    if (!PyArg_ParseTuple(args, "nnnnddpOOOOOOOOOOOOOOOO", &nq, &e, &np_, &n, &tol, &persist,
                          &has_prev, &o[0], &o[1], &o[2], &o[3], &o[4], &o[5], &o[6], &o[7],
                          &o[8], &o[9], &o[10], &o[11], &o[12], &o[13], &o[14], &o[15]))
        return NULL;
    if (nq < 0 || e < 1 || np_ < 0 || n < 0) {
        PyErr_SetString(PyExc_ValueError, "recip: sizes");
        return NULL;
    }
    static const char *names[NB] = {"lengths", "listened", "prev", "declared", "ab", "ba", "a",
                                    "b", "na_out", "nb_out", "not_ua_out", "not_ub_out",
                                    "comp_a_out", "comp_b_out", "pairs_out", "extra_out"};
    const Py_ssize_t item[NB] = {8, 1, 8, 1, 8, 8, 8, 8, 1, 1, 1, 1, 1, 1, 8, 8};
    const Py_ssize_t count[NB] = {np_ * e, np_, has_prev ? np_ * e : -1, n, nq, nq, nq, nq,
                                  nq * e, nq * e, nq, nq, nq, nq, n, n};
    for (int i = 0; i < NB; i++) {
        if (i == 2 && !has_prev) continue;
        if (get(o[i], &b[i], item[i], count[i], i >= 8, names[i]) < 0) goto done;
    }
    const double *len = b[0].view.buf, *prev = has_prev ? b[2].view.buf : NULL;
    const uint8_t *listened = b[1].view.buf, *declared = b[3].view.buf;
    const int64_t *ab = b[4].view.buf, *ba = b[5].view.buf, *pa = b[6].view.buf;
    const int64_t *pb = b[7].view.buf;
    uint8_t *na = b[8].view.buf, *nb = b[9].view.buf, *not_ua = b[10].view.buf;
    uint8_t *not_ub = b[11].view.buf, *comp_a = b[12].view.buf, *comp_b = b[13].view.buf;
    int64_t *pairs = b[14].view.buf, *extra = b[15].view.buf;
    for (Py_ssize_t q = 0; q < nq; q++) {
        if (ab[q] < 0 || ab[q] >= np_ || ba[q] < 0 || ba[q] >= np_ || pa[q] < 0 || pa[q] >= n ||
            pb[q] < 0 || pb[q] >= n) {
            PyErr_SetString(PyExc_IndexError, "recip: index out of range");
            goto done;
        }
    }
    for (Py_ssize_t i = 0; i < n; i++) pairs[i] = extra[i] = 0;
    for (Py_ssize_t q = 0; q < nq; q++) {
        const double *xa = len + ab[q] * e, *xb = len + ba[q] * e;
        double la = isfinite(xa[e - 1]) ? xa[e - 1] : INFINITY;
        double lb = isfinite(xb[e - 1]) ? xb[e - 1] : INFINITY;
        double lim = np_min(la, lb) + tol;
        int any_ua = 0, any_ub = 0, any_na = 0, any_nb = 0;
        for (int side = 0; side < 2; side++) {
            const double *x = side ? xb : xa, *y = side ? xa : xb;
            uint8_t *nx = (side ? nb : na) + q * e;
            for (Py_ssize_t k = 0; k < e; k++) {
                double v = x[k];
                int u = isfinite(v) && v <= lim;
                for (Py_ssize_t j = 0; u && j < e; j++)
                    if (fabs(v - y[j]) <= tol) u = 0;
                if (u) {
                    if (side) any_ub = 1; else any_ua = 1;
                }
                int nn = u;
                if (nn && prev) {
                    const double *p1 = prev + ab[q] * e, *p2 = prev + ba[q] * e;
                    for (Py_ssize_t j = 0; nn && j < e; j++)
                        if (fabs(v - p1[j]) <= persist || fabs(v - p2[j]) <= persist) nn = 0;
                }
                nx[k] = (uint8_t)nn;
                if (nn) {
                    if (side) any_nb = 1; else any_na = 1;
                }
            }
        }
        int comp = listened[ab[q]] && listened[ba[q]];
        int cb = comp && !declared[pa[q]], ca = comp && !declared[pb[q]];
        comp_a[q] = (uint8_t)ca;
        comp_b[q] = (uint8_t)cb;
        not_ua[q] = (uint8_t)!any_ua;
        not_ub[q] = (uint8_t)!any_ub;
        pairs[pa[q]] += ca;
        pairs[pb[q]] += cb;
        extra[pb[q]] += cb && any_na && !any_ub;
        extra[pa[q]] += ca && any_nb && !any_ua;
    }
    res = Py_None;
    Py_INCREF(res);
done:
    release(b, NB);
    return res;
}

/* evidence._time_base_numpy: per cross pair (paths ab, ba, sensors a, b; e >= 2 echoes) the
 * first echoes compared both ways (both finite, neither the other's second within tol),
 * the ratio q = received by b / sent by b where it is off (by more than tol and than dev);
 * per sensor the pairs compared with the partner not declared; ratio_out (n, n) q at
 * [b, a], 1 / q at [a, b], NaN elsewhere and in the declared sensors' columns. */
static PyObject *time_base(PyObject *self, PyObject *args) {
    enum { NB = 8 };
    PyObject *o[NB];
    Py_ssize_t nq, e, np_, n;
    double tol, dev;
    Buf b[NB];
    for (int i = 0; i < NB; i++) b[i].held = 0;
    PyObject *res = NULL;
    if (!PyArg_ParseTuple(args, "nnnnddOOOOOOOO", &nq, &e, &np_, &n, &tol, &dev, &o[0],
                          &o[1], &o[2], &o[3], &o[4], &o[5], &o[6], &o[7]))
        return NULL;
    if (nq < 0 || e < 2 || np_ < 0 || n < 0) {
        PyErr_SetString(PyExc_ValueError, "time_base: sizes");
        return NULL;
    }
    static const char *names[NB] = {"lengths", "declared", "ab", "ba", "a", "b", "pairs_out",
                                    "ratio_out"};
    const Py_ssize_t item[NB] = {8, 1, 8, 8, 8, 8, 8, 8};
    const Py_ssize_t count[NB] = {np_ * e, n, nq, nq, nq, nq, n, n * n};
    for (int i = 0; i < NB; i++)
        if (get(o[i], &b[i], item[i], count[i], i >= 6, names[i]) < 0) goto done;
    const double *len = b[0].view.buf;
    const uint8_t *declared = b[1].view.buf;
    const int64_t *ab = b[2].view.buf, *ba = b[3].view.buf, *pa = b[4].view.buf;
    const int64_t *pb = b[5].view.buf;
    int64_t *pairs = b[6].view.buf;
    double *ratio = b[7].view.buf;
    for (Py_ssize_t q = 0; q < nq; q++) {
        if (ab[q] < 0 || ab[q] >= np_ || ba[q] < 0 || ba[q] >= np_ || pa[q] < 0 || pa[q] >= n ||
            pb[q] < 0 || pb[q] >= n) {
            PyErr_SetString(PyExc_IndexError, "time_base: index out of range");
            goto done;
        }
    }
    for (Py_ssize_t i = 0; i < n; i++) pairs[i] = 0;
    for (Py_ssize_t i = 0; i < n * n; i++) ratio[i] = NAN;
    /* numpy's order: every ratio[b, a] = q first, then every ratio[a, b] = 1/q (the same
     * entries only if both orders of a pair were cross pairs) */
    for (int pass = 0; pass < 2; pass++)
        for (Py_ssize_t q = 0; q < nq; q++) {
            const double *xa = len + ab[q] * e, *xb = len + ba[q] * e;
            int drop = fabs(xa[0] - xb[1]) <= tol || fabs(xb[0] - xa[1]) <= tol;
            int comp = isfinite(xa[0]) && isfinite(xb[0]) && !drop;
            double r = xa[0] / xb[0];
            int off = comp && fabs(xa[0] - xb[0]) > tol && fabs(r - 1.0) > dev;
            if (pass == 0) {
                pairs[pa[q]] += comp && !declared[pb[q]];
                pairs[pb[q]] += comp && !declared[pa[q]];
                if (off) ratio[pb[q] * n + pa[q]] = r;
            } else if (off) {
                ratio[pa[q] * n + pb[q]] = 1.0 / r;
            }
        }
    for (Py_ssize_t j = 0; j < n; j++)
        if (declared[j])
            for (Py_ssize_t i = 0; i < n; i++) ratio[i * n + j] = NAN;
    res = Py_None;
    Py_INCREF(res);
done:
    release(b, NB);
    return res;
}

/* confidence.confidences before its exponentials (f_conf's argument -(x/alpha)^2, with x
 * 0 where NaN): per pair ok = status <= 1 (heard or silent), dist_out its distance where ok
 * (else 0); with a model (has_sim) per step-1 row sim_x = Dr - Ds of its pair (NaN where
 * not ok) and arg_out; without, the step-1 outputs are not touched. */
static PyObject *conf_rows(PyObject *self, PyObject *args) {
    enum { NB = 7 };
    PyObject *o[NB];
    Py_ssize_t nq, rs;
    double alpha;
    int has_sim;
    Buf b[NB];
    for (int i = 0; i < NB; i++) b[i].held = 0;
    PyObject *res = NULL;
    if (!PyArg_ParseTuple(args, "nndpOOOOOOO", &nq, &rs, &alpha, &has_sim, &o[0], &o[1], &o[2],
                          &o[3], &o[4], &o[5], &o[6]))
        return NULL;
    if (nq < 0 || rs < 0) {
        PyErr_SetString(PyExc_ValueError, "conf_rows: sizes");
        return NULL;
    }
    static const char *names[NB] = {"status", "distance", "sim", "sim_pair", "dist_out",
                                    "sim_x_out", "arg_out"};
    const Py_ssize_t item[NB] = {8, 8, 8, 8, 8, 8, 8};
    const Py_ssize_t count[NB] = {nq, nq, nq, rs, nq, rs, rs};
    for (int i = 0; i < NB; i++) {
        if (!has_sim && (i == 2 || i == 3 || i == 5 || i == 6)) continue;
        if (get(o[i], &b[i], item[i], count[i], i >= 4, names[i]) < 0) goto done;
    }
    const int64_t *status = b[0].view.buf;
    const double *distance = b[1].view.buf;
    double *dist = b[4].view.buf;
    for (Py_ssize_t q = 0; q < nq; q++) dist[q] = status[q] <= 1 ? distance[q] : 0.0;
    if (has_sim) {
        const double *sim = b[2].view.buf;
        const int64_t *sp = b[3].view.buf;
        double *sim_x = b[5].view.buf, *arg = b[6].view.buf;
        for (Py_ssize_t r = 0; r < rs; r++) {
            int64_t q = sp[r];
            if (q < 0 || q >= nq) {
                PyErr_SetString(PyExc_IndexError, "conf_rows: pair out of range");
                goto done;
            }
            double x = status[q] <= 1 ? distance[q] - sim[q] : NAN;
            sim_x[r] = x;
            double t = (isnan(x) ? 0.0 : x) / alpha;
            arg[r] = -(t * t);
        }
    }
    res = Py_None;
    Py_INCREF(res);
done:
    release(b, NB);
    return res;
}

/* confidence.confidences' step-2 rows before the exponentials: valid where both pairs are
 * ok (status <= 1), nb_x = delta rho where valid (else NaN), arg_out f_conf's argument. */
static PyObject *conf_nb(PyObject *self, PyObject *args) {
    enum { NB = 7 };
    PyObject *o[NB];
    Py_ssize_t nq, rn;
    double alpha;
    Buf b[NB];
    for (int i = 0; i < NB; i++) b[i].held = 0;
    PyObject *res = NULL;
    if (!PyArg_ParseTuple(args, "nndOOOOOOO", &nq, &rn, &alpha, &o[0], &o[1], &o[2], &o[3],
                          &o[4], &o[5], &o[6]))
        return NULL;
    if (nq < 0 || rn < 0) {
        PyErr_SetString(PyExc_ValueError, "conf_nb: sizes");
        return NULL;
    }
    static const char *names[NB] = {"status", "nb", "rows_test", "rows_ref", "valid_out",
                                    "nb_x_out", "arg_out"};
    const Py_ssize_t item[NB] = {8, 8, 8, 8, 1, 8, 8};
    const Py_ssize_t count[NB] = {nq, rn, rn, rn, rn, rn, rn};
    for (int i = 0; i < NB; i++)
        if (get(o[i], &b[i], item[i], count[i], i >= 4, names[i]) < 0) goto done;
    const int64_t *status = b[0].view.buf, *rt = b[2].view.buf, *rr = b[3].view.buf;
    const double *nb = b[1].view.buf;
    uint8_t *valid = b[4].view.buf;
    double *nb_x = b[5].view.buf, *arg = b[6].view.buf;
    for (Py_ssize_t r = 0; r < rn; r++) {
        if (rt[r] < 0 || rt[r] >= nq || rr[r] < 0 || rr[r] >= nq) {
            PyErr_SetString(PyExc_IndexError, "conf_nb: pair out of range");
            goto done;
        }
        int v = status[rt[r]] <= 1 && status[rr[r]] <= 1;
        valid[r] = (uint8_t)v;
        double x = v ? nb[r] : NAN;
        nb_x[r] = x;
        double t = (isnan(x) ? 0.0 : x) / alpha;
        arg[r] = -(t * t);
    }
    res = Py_None;
    Py_INCREF(res);
done:
    release(b, NB);
    return res;
}

/* confidence.confidences after its exponentials: cs = the step-1 rows' f (0 where sim_x is
 * not finite) summed per owner in row order (np.bincount) / max(ms, 1), cn the same of the
 * valid step-2 rows / max(mn, 1), co = l1 cs + l2 cn (without a model l2 cn). */
static PyObject *conf_sums(PyObject *self, PyObject *args) {
    enum { NB = 13 };
    PyObject *o[NB];
    Py_ssize_t n, rs, rn;
    int has_sim;
    Buf b[NB];
    for (int i = 0; i < NB; i++) b[i].held = 0;
    PyObject *res = NULL;
    if (!PyArg_ParseTuple(args, "nnnpOOOOOOOOOOOOO", &n, &rs, &rn, &has_sim, &o[0], &o[1],
                          &o[2], &o[3], &o[4], &o[5], &o[6], &o[7], &o[8], &o[9], &o[10],
                          &o[11], &o[12]))
        return NULL;
    if (n < 0 || rs < 0 || rn < 0) {
        PyErr_SetString(PyExc_ValueError, "conf_sums: sizes");
        return NULL;
    }
    static const char *names[NB] = {"sim_x", "es", "sim_owner", "ms", "valid", "en",
                                    "rows_owner", "mn", "l1", "l2", "cs_out", "cn_out",
                                    "co_out"};
    const Py_ssize_t item[NB] = {8, 8, 8, 8, 1, 8, 8, 8, 8, 8, 8, 8, 8};
    const Py_ssize_t count[NB] = {rs, rs, rs, n, rn, rn, rn, n, n, n, n, n, n};
    for (int i = 0; i < NB; i++) {
        if (!has_sim && (i <= 3 || i == 8 || i == 10)) continue;
        if (get(o[i], &b[i], item[i], count[i], i >= 10, names[i]) < 0) goto done;
    }
    const uint8_t *valid = b[4].view.buf;
    const double *en = b[5].view.buf, *l2 = b[9].view.buf;
    const int64_t *ro = b[6].view.buf, *mn = b[7].view.buf;
    double *cn = b[11].view.buf, *co = b[12].view.buf;
    for (Py_ssize_t r = 0; r < rn; r++)
        if (ro[r] < 0 || ro[r] >= n) {
            PyErr_SetString(PyExc_IndexError, "conf_sums: owner out of range");
            goto done;
        }
    for (Py_ssize_t i = 0; i < n; i++) cn[i] = 0.0;
    for (Py_ssize_t r = 0; r < rn; r++) cn[ro[r]] += valid[r] ? en[r] : 0.0;
    for (Py_ssize_t i = 0; i < n; i++) cn[i] = cn[i] / (double)(mn[i] > 1 ? mn[i] : 1);
    if (has_sim) {
        const double *sim_x = b[0].view.buf, *es = b[1].view.buf, *l1 = b[8].view.buf;
        const int64_t *so = b[2].view.buf, *ms = b[3].view.buf;
        double *cs = b[10].view.buf;
        for (Py_ssize_t r = 0; r < rs; r++)
            if (so[r] < 0 || so[r] >= n) {
                PyErr_SetString(PyExc_IndexError, "conf_sums: owner out of range");
                goto done;
            }
        for (Py_ssize_t i = 0; i < n; i++) cs[i] = 0.0;
        for (Py_ssize_t r = 0; r < rs; r++) cs[so[r]] += isfinite(sim_x[r]) ? es[r] : 0.0;
        for (Py_ssize_t i = 0; i < n; i++) {
            cs[i] = cs[i] / (double)(ms[i] > 1 ? ms[i] : 1);
            co[i] = l1[i] * cs[i] + l2[i] * cn[i];
        }
    } else {
        for (Py_ssize_t i = 0; i < n; i++) co[i] = l2[i] * cn[i];
    }
    res = Py_None;
    Py_INCREF(res);
done:
    release(b, NB);
    return res;
}

/* eq. 4.94 as geometry.sound.cross_circle_radius computes it (NaN where (L/2)^2 < s^2) */
static double circle_radius(double length, double s) {
    double half = 0.5 * length;
    double sq = half * half - s * s;
    return sq >= 0.0 ? sqrt(np_max(sq, 0.0)) : NAN;
}

/* EvidenceRows.cycle's error-code test against the model (evidence._err_code_numpy): per
 * step-1 row r (pair sp[r], owner sim_owner[r]) the distance of the direction the owner
 * received (ring.distances of real_len_to_tof: c t / 2 direct, eq. 4.94 cross, from the
 * length / c * 1e6 of the time of flight), both it and the model's (sim_path of the path
 * recv[r]) clipped to dmax (NaN or infinite: dmax) into got_out; is_err (in place) keeps
 * the rows where the two differ by more than agree. */
static PyObject *err_code(PyObject *self, PyObject *args) {
    enum { NB = 10 };
    PyObject *o[NB];
    Py_ssize_t nop, nq, np_;
    double c, dmax, agree;
    Buf b[NB];
    for (int i = 0; i < NB; i++) b[i].held = 0;
    PyObject *res = NULL;
    if (!PyArg_ParseTuple(args, "nnndddOOOOOOOOOO", &nop, &nq, &np_, &c, &dmax, &agree, &o[0],
                          &o[1], &o[2], &o[3], &o[4], &o[5], &o[6], &o[7], &o[8], &o[9]))
        return NULL;
    if (nop < 0 || nq < 0 || np_ < 0) {
        PyErr_SetString(PyExc_ValueError, "err_code: sizes");
        return NULL;
    }
    static const char *names[NB] = {"sim_pair", "sim_owner", "pair_b", "length_ab",
                                    "length_ba", "recv", "half_separation", "sim_path",
                                    "is_err", "got_out"};
    const Py_ssize_t item[NB] = {8, 8, 8, 8, 8, 8, 8, 8, 1, 8};
    const Py_ssize_t count[NB] = {nop, nop, nq, nq, nq, nop, np_, np_, nop, nop};
    for (int i = 0; i < NB; i++)
        if (get(o[i], &b[i], item[i], count[i], i >= 8, names[i]) < 0) goto done;
    const int64_t *sp = b[0].view.buf, *so = b[1].view.buf, *pb = b[2].view.buf;
    const double *lab = b[3].view.buf, *lba = b[4].view.buf;
    const int64_t *recv = b[5].view.buf;
    const double *hs = b[6].view.buf, *sim = b[7].view.buf;
    uint8_t *is_err = b[8].view.buf;
    double *got = b[9].view.buf;
    const double half_c = c * 0.5e-6, full_c = c * 1e-6;
    for (Py_ssize_t r = 0; r < nop; r++) {
        int64_t q = sp[r], p = recv[r];
        if (q < 0 || q >= nq || p < 0 || p >= np_) {
            PyErr_SetString(PyExc_IndexError, "err_code: index out of range");
            goto done;
        }
        double length = so[r] == pb[q] ? lab[q] : lba[q];
        double tof = length / c * 1e6;
        double s = hs[p];
        double d = s == 0.0 ? tof * half_c : circle_radius(tof * full_c, s);
        double g = isfinite(d) ? np_min(d, dmax) : dmax;
        double w = isfinite(sim[p]) ? np_min(sim[p], dmax) : dmax;
        got[r] = g;
        is_err[r] = (uint8_t)(is_err[r] && fabs(g - w) > agree);
    }
    res = Py_None;
    Py_INCREF(res);
done:
    release(b, NB);
    return res;
}

/* gap(heard, distance, direct_pair, quiet, model_quiet, sensor, left, right, outer_l, outer_r,
 *     gap_max, gap_tol, tol3, out)
 *
 * sonard.faults.evidence._gap_numpy: the gap signature per sensor (out, (N,), all written).
 * dd[i] = distance[direct_pair[i]] where that pair is heard, inf elsewhere; per gap row g
 * (sensor s, neighbours l, r, next ones out ol, orr): quiet[s], dd[l] and dd[r] nearer than
 * gap_max, |dd[l] - dd[r]| <= gap_tol, neither next one out (when on the ring) nearer than
 * dd[l] - tol3 (dd[r] - tol3), not model_quiet[s] (None: no map). Comparisons and one
 * subtraction each: numpy's results exactly. */
static PyObject *gap(PyObject *self, PyObject *args) {
    enum { NB = 11 };
    PyObject *o[NB];
    double gap_max, gap_tol, tol3;
    Buf b[NB];
    for (int i = 0; i < NB; i++) b[i].held = 0;
    PyObject *res = NULL;
    if (!PyArg_ParseTuple(args, "OOOOOOOOOOdddO", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5],
                          &o[6], &o[7], &o[8], &o[9], &gap_max, &gap_tol, &tol3, &o[10]))
        return NULL;
    if (get(o[0], &b[0], 1, -1, 0, "heard") < 0) goto done;
    Py_ssize_t np_ = b[0].view.len;
    if (get(o[1], &b[1], 8, np_, 0, "distance") < 0) goto done;
    if (get(o[2], &b[2], 8, -1, 0, "direct_pair") < 0) goto done;
    Py_ssize_t n = b[2].view.len / 8;
    if (get(o[3], &b[3], 1, n, 0, "quiet") < 0) goto done;
    if (get_buffer(o[4], &b[4], 1, n, 0, 1, "model_quiet") < 0) goto done;
    if (get(o[5], &b[5], 8, -1, 0, "sensor") < 0) goto done;
    Py_ssize_t ng = b[5].view.len / 8;
    if (get(o[6], &b[6], 8, ng, 0, "left") < 0) goto done;
    if (get(o[7], &b[7], 8, ng, 0, "right") < 0) goto done;
    if (get(o[8], &b[8], 8, ng, 0, "outer_l") < 0) goto done;
    if (get(o[9], &b[9], 8, ng, 0, "outer_r") < 0) goto done;
    if (get(o[10], &b[10], 1, n, 1, "out") < 0) goto done;
    {
        const uint8_t *heard = b[0].view.buf, *quiet = b[3].view.buf;
        const uint8_t *mq = o[4] == Py_None ? NULL : (const uint8_t *)b[4].view.buf;
        const double *dist = b[1].view.buf;
        const int64_t *dp = b[2].view.buf, *gs = b[5].view.buf, *gl = b[6].view.buf;
        const int64_t *gr = b[7].view.buf, *ol = b[8].view.buf, *orr = b[9].view.buf;
        uint8_t *out = b[10].view.buf;
        for (Py_ssize_t i = 0; i < n; i++) {
            if (dp[i] >= np_) {
                PyErr_SetString(PyExc_IndexError, "gap: direct pair out of range");
                goto done;
            }
        }
        for (Py_ssize_t g = 0; g < ng; g++) {
            if (gs[g] < 0 || gs[g] >= n || gl[g] < 0 || gl[g] >= n || gr[g] < 0 || gr[g] >= n) {
                PyErr_SetString(PyExc_IndexError, "gap: sensor out of range");
                goto done;
            }
        }
        memset(out, 0, (size_t)n);
#define DD(i) ((dp[i] >= 0 && heard[dp[i]]) ? dist[dp[i]] : INFINITY)
        for (Py_ssize_t g = 0; g < ng; g++) {
            int64_t s = gs[g];
            if (!quiet[s]) continue;
            double dl = DD(gl[g]), dr = DD(gr[g]);
            if (!(dl < gap_max && dr < gap_max)) continue;
            if (!(fabs(dl - dr) <= gap_tol)) continue;
            double vl = (ol[g] >= 0 && ol[g] < n) ? DD(ol[g]) : INFINITY;
            double vr = (orr[g] >= 0 && orr[g] < n) ? DD(orr[g]) : INFINITY;
            if (vl < dl - tol3 || vr < dr - tol3) continue;
            if (mq && mq[s]) continue;
            out[s] = 1;
        }
#undef DD
    }
    Py_INCREF(Py_None);
    res = Py_None;
done:
    release(b, NB);
    return res;
}

/* quiet(n, pair_a, pair_b, status, distance, dmax_eps, out)
 *
 * sonard.faults.evidence.quiet_sensors: per sensor (out, (n,)) whether it listened on two
 * or more of its pairs (status != 3, unheard) and heard on none (status 0, heard, nearer
 * than dmax_eps; NaN: not); a direct pair counts once. Counts: numpy's bincount exactly. */
static PyObject *quiet(PyObject *self, PyObject *args) {
    enum { NB = 5 };
    PyObject *o[NB];
    Py_ssize_t n;
    double dmax_eps;
    Buf b[NB];
    for (int i = 0; i < NB; i++) b[i].held = 0;
    PyObject *res = NULL;
    int64_t *cnt = NULL;
    if (!PyArg_ParseTuple(args, "nOOOOdO", &n, &o[0], &o[1], &o[2], &o[3], &dmax_eps, &o[4]))
        return NULL;
    if (n < 0) {
        PyErr_SetString(PyExc_ValueError, "quiet: sizes");
        return NULL;
    }
    if (get(o[0], &b[0], 8, -1, 0, "pair_a") < 0) goto done;
    Py_ssize_t q = b[0].view.len / 8;
    if (get(o[1], &b[1], 8, q, 0, "pair_b") < 0) goto done;
    if (get(o[2], &b[2], 8, q, 0, "status") < 0) goto done;
    if (get(o[3], &b[3], 8, q, 0, "distance") < 0) goto done;
    if (get(o[4], &b[4], 1, n, 1, "out") < 0) goto done;
    {
        const int64_t *pa = b[0].view.buf, *pb = b[1].view.buf, *st = b[2].view.buf;
        const double *dist = b[3].view.buf;
        uint8_t *out = b[4].view.buf;
        for (Py_ssize_t p = 0; p < q; p++) {
            if (pa[p] < 0 || pa[p] >= n || pb[p] < 0 || pb[p] >= n) {
                PyErr_SetString(PyExc_IndexError, "quiet: sensor out of range");
                goto done;
            }
        }
        cnt = calloc((size_t)(2 * n + 1), sizeof(int64_t));
        if (!cnt) {
            PyErr_NoMemory();
            goto done;
        }
        int64_t *nl = cnt, *nh = cnt + n;
        for (Py_ssize_t p = 0; p < q; p++) {
            int l = st[p] != 3, h = st[p] == 0 && dist[p] < dmax_eps;
            nl[pa[p]] += l;
            nh[pa[p]] += h;
            if (pa[p] != pb[p]) {
                nl[pb[p]] += l;
                nh[pb[p]] += h;
            }
        }
        for (Py_ssize_t i = 0; i < n; i++) out[i] = (uint8_t)(nl[i] >= 2 && nh[i] == 0);
    }
    Py_INCREF(Py_None);
    res = Py_None;
done:
    free(cnt);
    release(b, NB);
    return res;
}

static PyMethodDef methods[] = {
    {"within", within, METH_VARARGS, "Segments and corners within reach (model.nearby)."},
    {"recip", recip, METH_VARARGS, "The reciprocity test's pass (evidence._recip_numpy)."},
    {"err_code", err_code, METH_VARARGS, "The error-code test (evidence._err_code_numpy)."},
    {"conf_rows", conf_rows, METH_VARARGS, "Step-1 rows of confidence.confidences."},
    {"conf_nb", conf_nb, METH_VARARGS, "Step-2 rows of confidence.confidences."},
    {"conf_sums", conf_sums, METH_VARARGS, "cs, cn, co of confidence.confidences."},
    {"time_base", time_base, METH_VARARGS, "The time-base test (evidence._time_base_numpy)."},
    {"delta_rho", delta_rho, METH_VARARGS, "Δρ of the closest line elements (eq. 7.2)."},
    {"matched", matched, METH_VARARGS, "Echoes with one in another list (evidence._matched)."},
    {"segment_distance", segment_distance, METH_VARARGS, "model._point_segment_distance."},
    {"supporters", supporters, METH_VARARGS, "Sensors 0…n−1 of a line's paths, sorted."},
    {"none_of", none_of, METH_VARARGS, "Rows with no true value among their sensors."},
    {"max_of", max_of, METH_VARARGS, "Per row the largest value of its sensors."},
    {"any_by", any_by, METH_VARARGS, "Per bin whether any value is true (evidence._any_by)."},
    {"lengths", lengths, METH_VARARGS, "A cycle's acoustic lengths per ring path."},
    {"verdicts", verdicts, METH_VARARGS, "The evidence rows' two verdict passes (evidence)."},
    {"tracker", tracker, METH_VARARGS, "One cycle of the sensor tracker (diagnosis)."},
    {"sensor_llr", sensor_llr, METH_VARARGS, "Per sensor the cycle's capped LLR (evidence)."},
    {"ratios", ratios, METH_VARARGS, "Per sensor the median cross-pair length ratio."},
    {"pair_readings", pair_readings, METH_VARARGS, "Dr of 7.3 (confidence.pair_readings)."},
    {"quiet", quiet, METH_VARARGS, "Sensors silent on every pair (evidence.quiet_sensors)."},
    {"gap", gap, METH_VARARGS, "The gap signature per sensor (evidence._gap_numpy)."},
    {"step1", step1, METH_VARARGS, "The step-1 rows' categories before what may be heard."},
    {"step2", step2, METH_VARARGS, "The model's agreement per pair and the step-2 rows."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_faultsc",
    "The compiled numeric parts of the fault assessment (sonard.faults.kernels).", -1, methods,
};

PyMODINIT_FUNC PyInit__faultsc(void) { return PyModule_Create(&module); }
