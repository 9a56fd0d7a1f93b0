/* The compiled specular echo geometry (issue 11/13; sonard/sim/acoustics.py).
 *
 * The same arithmetic as the numpy code of sonard.sim.acoustics._simulate, operation for
 * operation, so the echoes are bit-identical (tests/sim/test_acoustics_kernel.py): for every
 * echo path and every plane the specular point by the mirror construction, its tests (same
 * side, on the segment, both cones, dead time, range limit with the piston radiation
 * characteristic of eq. 2.3, occlusion of both legs); for every corner the retro-reflection
 * tests; then the ascending merge of echoes within one pulse length (_merge). The numpy code
 * filters (path, feature) combinations test after test; here each combination runs the same
 * tests in one pass, which changes no value (every test is a pure filter).
 *
 * rough() is sonard.sim.multipath.rough_echoes after its speckle draws (the diffuse returns
 * of rough walls, the fault model's "may be heard") the same way: every (path, wall) in the
 * numpy code's row-major order, its tests in one pass (tests/sim/test_multipath.py).
 *
 * possible() is sonard.faults.model.PossibleEchoes.table (what a healthy sensor may hear)
 * in one pass per path: the widened cone's echoes (sim_one, the per-path body of
 * simulate()), the crosstalk (xt_heard's), the configured cone on the near walls and their
 * diffuse returns (rough()'s loop with unit speckle), as eq. 4.94 distances in the table's
 * columns (tests/faults/test_model_possible.py holds it equal to the calls one by one).
 *
 * The signed distances of the sensors to the planes (a matrix product in numpy, BLAS's
 * rounding) arrive computed by numpy. J1 is the Cephes rational approximation that
 * scipy.special.j1 evaluates (same coefficients, same Horner order); sin, cos, atan2, hypot
 * and fmod are the C library's, which numpy uses for float64 on x86-64 without AVX-512.
 *
 * No numpy C API: arrays arrive through the buffer protocol (C-contiguous, item sizes
 * checked), so the build needs only Python's headers. Compiled with -ffp-contract=off: no
 * fused multiply-add, every product is rounded as numpy rounds it.
 */
#include "_kernel_buffers.h" /* includes Python.h first */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#define LEG_EPS_M 1e-3
#define OPENING_EPS_RAD 1e-9
#define PI 3.141592653589793
#define TWO_PI (2.0 * PI)

static int get(PyObject *obj, Buf *b, Py_ssize_t item, Py_ssize_t count, int writable,
               const char *name) {
    return get_buffer(obj, b, item, count, writable, 0, name);
}

/* the n arrays of a call (the ones from first_out on writable), all or none: on failure the
 * ones taken are released and -1 returned */
static int get_all(PyObject *const *o, Buf *b, int n, const Py_ssize_t *item,
                   const Py_ssize_t *count, int first_out, const char *const *names) {
    memset(b, 0, sizeof(Buf) * (size_t)n);
    for (int i = 0; i < n; i++) {
        if (get(o[i], &b[i], item[i], count[i], i >= first_out, names[i]) < 0) {
            release(b, n);
            return -1;
        }
    }
    return 0;
}

/* a and b are the same double, bit for bit (cos and sin of one are those of the other; -0.0
 * and 0.0 have sines of different sign) */
static int same_bits(double a, double b) { return memcmp(&a, &b, sizeof(double)) == 0; }

/* (a + pi) % (2 pi) - pi with numpy's float remainder (npy_divmod: fmod, then the sign of
 * the divisor). */
static double wrap(double a) {
    double m = fmod(a + PI, TWO_PI);
    if (m != 0.0) {
        if ((TWO_PI < 0.0) != (m < 0.0)) m += TWO_PI;
    } else {
        m = 0.0;
    }
    return m - PI;
}

/* scipy.special.j1 (Cephes j1.c): the rational approximation below 5, the asymptotic form
 * above. */
static const double RP[4] = {-8.99971225705559398224E8, 4.52228297998194034323E11,
                             -7.27494245221818276015E13, 3.68295732863852883286E15};
static const double RQ[8] = {6.20836478118054335476E2, 2.56987256757748830383E5,
                             8.35146791431949253037E7, 2.21511595479792499675E10,
                             4.74914122079991414898E12, 7.84369607876235854894E14,
                             8.95222336184627338078E16, 5.32278620332680085395E18};
static const double PP[7] = {7.62125616208173112003E-4, 7.31397056940917570436E-2,
                             1.12719608129684925192E0, 5.11207951146807644818E0,
                             8.42404590141772420927E0, 5.21451598682361504063E0,
                             1.00000000000000000254E0};
static const double PQ[7] = {5.71323128072548699714E-4, 6.88455908754495404082E-2,
                             1.10514232634061696926E0, 5.07386386128601488557E0,
                             8.39985554327604159757E0, 5.20982848682361821619E0,
                             9.99999999999999997461E-1};
static const double QP[8] = {5.10862594750176621635E-2, 4.98213872951233449420E0,
                             7.58238284132545283818E1, 3.66779609360150777800E2,
                             7.10856304998926107277E2, 5.97489612400613639965E2,
                             2.11688757100572135698E2, 2.52070205858023719784E1};
static const double QQ[7] = {7.42373277035675149943E1, 1.05644886038262816351E3,
                             4.98641058337653607651E3, 9.56231892404756170795E3,
                             7.99704160447350683650E3, 2.82619278517639096600E3,
                             3.36093607810698293419E2};

/* sum c[i] z^(n-1-i), leading coefficient c[0] */
static double horner(double z, const double *c, int n) {
    double acc = c[0];
    for (int i = 1; i < n; i++) acc = acc * z + c[i];
    return acc;
}

/* the same with an implicit leading coefficient 1 */
static double horner1(double z, const double *c, int n) {
    double acc = z + c[0];
    for (int i = 1; i < n; i++) acc = acc * z + c[i];
    return acc;
}

static double bessel_j1(double x) {
    double w = x < 0.0 ? -x : x;
    if (w <= 5.0) {
        double z = x * x;
        w = horner(z, RP, 4) / horner1(z, RQ, 8);
        return w * x * (z - 1.46819706421238932572E1) * (z - 4.92184563216946036703E1);
    }
    w = 5.0 / x;
    double z = w * w;
    double p = horner(z, PP, 7) / horner(z, PQ, 7);
    double q = horner(z, QP, 8) / horner1(z, QQ, 7);
    double xn = x - 2.35619449019234492885;
    p = p * cos(xn) - w * q * sin(xn);
    return p * 7.9788456080286535587989E-1 / sqrt(x);
}

/* Radiation.gain: P(theta) = |2 J1(x) / x|, x = ka sin(min(|theta|, pi/2)) (eq. 2.3) */
static double gain(double ka, double off_axis) {
    double a = fabs(off_axis);
    double x = ka * sin(a < PI / 2 ? a : PI / 2);
    if (!(fabs(x) > 1e-12)) return 1.0;
    return fabs(2.0 * bessel_j1(x) / x);
}

typedef struct {
    const double *q1, *q2; /* (O, 2) sonar-visible segments */
    const int64_t *idx;    /* (O,) their indices in the environment */
    Py_ssize_t n;
} Occluders;

/* _blocked: whether leg a -> b (stopping LEG_EPS_M short of b) crosses a segment other than
 * ex0, ex1. */
static int blocked(const Occluders *o, double ax, double ay, double bx, double by,
                   int64_t ex0, int64_t ex1) {
    double rx = bx - ax, ry = by - ay;
    double ln = hypot(rx, ry);
    double scale = ln > LEG_EPS_M ? (ln - LEG_EPS_M) / (ln > 1e-300 ? ln : 1e-300) : 0.0;
    rx = rx * scale;
    ry = ry * scale;
    for (Py_ssize_t j = 0; j < o->n; j++) {
        if (o->idx[j] == ex0 || o->idx[j] == ex1) continue;
        double q1x = o->q1[2 * j], q1y = o->q1[2 * j + 1];
        double svx = o->q2[2 * j] - q1x, svy = o->q2[2 * j + 1] - q1y;
        double den = rx * svy - ry * svx;
        if (!(fabs(den) > 1e-15)) continue;
        double wx = q1x - ax, wy = q1y - ay;
        double t = (wx * svy - wy * svx) / den;
        double uu = (wx * ry - wy * rx) / den;
        if (t > 0.0 && t < 1.0 && uu >= 0.0 && uu <= 1.0) return 1;
    }
    return 0;
}

/* An exact pre-test before the costly angles: whether direction (vx, vy) is certainly more
 * than the test's angle plus 1e-6 rad away from the unit direction (c, s), cmin the cosine of
 * that angle. The cosine from the dot product errs by a few ulps, the 1e-9 margin covers it
 * many times over, and atan2's angle errs by far less than 1e-6: a direction rejected here
 * fails the exact test (|wrap(atan2 - heading)| <= limit) too, so no result changes. */
static int surely_outside(double vx, double vy, double c, double s, double cmin) {
    double n = sqrt(vx * vx + vy * vy);
    return vx * c + vy * s < (cmin - 1e-9) * n;
}

/* cos(limit + 1e-6), or -2 (never outside) when that reaches pi */
static double pre_cos(double limit) {
    double a = limit + 1e-6;
    return a < PI ? cos(a) : -2.0;
}

typedef struct {
    double len;
    int64_t col;
} Cand;

/* One environment's tables and the simulation's parameters (acoustics._simulate). */
typedef struct {
    Py_ssize_t ns, nc;
    const double *p1, *dd, *seglen, *nrm, *refl;
    const uint8_t *vis;
    const double *cp, *bis, *ho, *crefl;
    const int64_t *cseg;
    Occluders occ;
    double *bdir; /* (nc, 3) bisector direction and the opening pre-test cosine */
    double cone, cone_cos, dead, lmax0, ka, merge_m;
    int attenuation;
    Py_ssize_t k;
} Scene;

/* the derived parts of a scene (its bisector table allocated: scene_free); -1: no memory */
static int scene_init(Scene *sc, double half, double range_min) {
    sc->bdir = (double *)malloc(sizeof(double) * (size_t)(3 * sc->nc + 1));
    if (!sc->bdir) return -1;
    sc->cone = half + 1e-12;
    sc->dead = 2.0 * range_min;
    sc->cone_cos = pre_cos(sc->cone);
    for (Py_ssize_t c = 0; c < sc->nc; c++) { /* bisector directions, opening pre-test cosines */
        sc->bdir[3 * c] = cos(sc->bis[c]);
        sc->bdir[3 * c + 1] = sin(sc->bis[c]);
        sc->bdir[3 * c + 2] = pre_cos(sc->ho[c] - OPENING_EPS_RAD);
    }
    return 0;
}

static void scene_free(Scene *sc) {
    free(sc->bdir);
    sc->bdir = NULL;
}

/* The echoes of one path (tx at (tx, ty) heading th with cosine and sine tc, ts; rx the
 * same), dtm / drm its signed distances to the scene's planes: the first k lengths and
 * features into lo / fo (NaN / -1 padded); cand holds ns + nc + 1 entries. */
static void sim_one(const Scene *sc, Cand *cand, double tx, double ty, double rx, double ry,
                    double th, double rh, int dir, double tc, double ts, double rc, double rs,
                    const double *dtm, const double *drm, double *lo, int64_t *fo) {
    const Py_ssize_t ns = sc->ns, nc = sc->nc, k = sc->k;
    const double *p1 = sc->p1, *dd = sc->dd, *seglen = sc->seglen, *nrm = sc->nrm;
    const double *refl = sc->refl, *cp = sc->cp, *bis = sc->bis, *ho = sc->ho;
    const double *crefl = sc->crefl, *bdir = sc->bdir;
    const uint8_t *vis = sc->vis;
    const int64_t *cseg = sc->cseg;
    const Occluders *occ = &sc->occ;
    const double cone = sc->cone, dead = sc->dead, cone_cos = sc->cone_cos;
    const double lmax0 = sc->lmax0, ka = sc->ka;
    const int attenuation = sc->attenuation;
    Py_ssize_t m = 0;
    /* planes */
    for (Py_ssize_t s = 0; s < ns; s++) {
        double dt = dtm[s], dr = drm[s];
        if (!(dt * dr > 0.0) || !vis[s]) continue;
        double reach = lmax0 * refl[s];
        if (!(fabs(dt + dr) <= reach)) continue;
        double u = dt / (dt + dr);
        double nx = nrm[2 * s], ny = nrm[2 * s + 1];
        double mx = rx - 2.0 * dr * nx, my = ry - 2.0 * dr * ny;
        double qx = tx + u * (mx - tx), qy = ty + u * (my - ty);
        double ddx = dd[2 * s], ddy = dd[2 * s + 1];
        double w = ((qx - p1[2 * s]) * ddx + (qy - p1[2 * s + 1]) * ddy) /
                   (seglen[s] * seglen[s]);
        if (!(w >= 0.0 && w <= 1.0)) continue;
        if (surely_outside(qx - tx, qy - ty, tc, ts, cone_cos) ||
            surely_outside(qx - rx, qy - ry, rc, rs, cone_cos))
            continue;
        double length = hypot(mx - tx, my - ty);
        double at = wrap(atan2(qy - ty, qx - tx) - th);
        double ar = wrap(atan2(qy - ry, qx - rx) - rh);
        if (!(fabs(at) <= cone && fabs(ar) <= cone)) continue;
        if (dir && length < dead) continue;
        double lim = reach;
        if (attenuation) lim = lim * gain(ka, at) * gain(ka, ar);
        if (!(length <= lim)) continue;
        if (blocked(occ, tx, ty, qx, qy, s, s) || blocked(occ, rx, ry, qx, qy, s, s))
            continue;
        cand[m].len = length;
        cand[m].col = s;
        m++;
    }
    /* corners */
    for (Py_ssize_t c = 0; c < nc; c++) {
        double cx = cp[2 * c], cy = cp[2 * c + 1];
        double vtx = cx - tx, vty = cy - ty, vrx = cx - rx, vry = cy - ry;
        if (surely_outside(vtx, vty, tc, ts, cone_cos) ||
            surely_outside(vrx, vry, rc, rs, cone_cos) ||
            surely_outside(-vtx, -vty, bdir[3 * c], bdir[3 * c + 1], bdir[3 * c + 2]) ||
            surely_outside(-vrx, -vry, bdir[3 * c], bdir[3 * c + 1], bdir[3 * c + 2]))
            continue;
        double length = hypot(vtx, vty) + hypot(vrx, vry);
        double reach = lmax0 * crefl[c];
        if (!(length <= reach)) continue;
        if (dir && length < dead) continue;
        double at = wrap(atan2(vty, vtx) - th);
        double ar = wrap(atan2(vry, vrx) - rh);
        if (!(fabs(at) <= cone && fabs(ar) <= cone)) continue;
        double bt = wrap(atan2(-vty, -vtx) - bis[c]);
        double br = wrap(atan2(-vry, -vrx) - bis[c]);
        double open = ho[c] - OPENING_EPS_RAD;
        if (!(fabs(bt) < open && fabs(br) < open)) continue;
        double lim = reach;
        if (attenuation) lim = lim * gain(ka, at) * gain(ka, ar);
        if (!(length <= lim)) continue;
        int64_t e0 = cseg[2 * c], e1 = cseg[2 * c + 1];
        if (blocked(occ, tx, ty, cx, cy, e0, e1) || blocked(occ, rx, ry, cx, cy, e0, e1))
            continue;
        cand[m].len = length;
        cand[m].col = ns + c;
        m++;
    }
    /* _merge: ascending (stable: equal lengths keep the column order), an echo within
     * merge_m of the previous one merges, at most k */
    for (Py_ssize_t i = 1; i < m; i++) {
        Cand v = cand[i];
        Py_ssize_t j = i;
        while (j > 0 && cand[j - 1].len > v.len) {
            cand[j] = cand[j - 1];
            j--;
        }
        cand[j] = v;
    }
    Py_ssize_t r = 0;
    for (Py_ssize_t i = 0; i < m && r < k; i++) {
        if (i > 0 && !(cand[i].len - cand[i - 1].len > sc->merge_m)) continue;
        lo[r] = cand[i].len;
        fo[r] = cand[i].col;
        r++;
    }
    for (; r < k; r++) {
        lo[r] = NAN;
        fo[r] = -1;
    }
}

/* a path's transmitter and receiver heading cosines and sines, the transmitter's kept from
 * the previous path (a transmitter's paths are consecutive) */
typedef struct {
    int any;
    double last_th, tc, ts, rc, rs;
} Heading;

static void heading_of(Heading *h, double th, double rh) {
    if (!h->any || !same_bits(th, h->last_th)) {
        h->any = 1;
        h->last_th = th;
        h->tc = cos(th);
        h->ts = sin(th);
    }
    if (same_bits(rh, h->last_th)) {
        h->rc = h->tc;
        h->rs = h->ts;
    } else {
        h->rc = cos(rh);
        h->rs = sin(rh);
    }
}

enum {
    A_TPOS, A_RPOS, A_TH, A_RH, A_DIRECT,
    A_P1, A_D, A_SEGLEN, A_NRM, A_DT, A_DR, A_REFL, A_VIS,
    A_CP, A_BIS, A_HO, A_CSEG, A_CREFL,
    A_OCC, A_Q1, A_Q2,
    A_LEN_OUT, A_FEAT_OUT,
    N_ARR
};

static PyObject *simulate(PyObject *self, PyObject *args) {
    PyObject *o[N_ARR];
    Py_ssize_t np_, ns, nc, no, k;
    double half, lmax0, range_min, ka, merge_m;
    int attenuation;
    if (!PyArg_ParseTuple(args, "nnnnOOOOOOOOOOOOOOOOOOOOOOOdddpddn", &np_, &ns, &nc, &no,
                          &o[0], &o[1], &o[2], &o[3], &o[4], &o[5], &o[6], &o[7], &o[8],
                          &o[9], &o[10], &o[11], &o[12], &o[13], &o[14], &o[15], &o[16],
                          &o[17], &o[18], &o[19], &o[20], &o[21], &o[22], &half, &lmax0,
                          &range_min, &attenuation, &ka, &merge_m, &k))
        return NULL;
    if (np_ < 0 || ns < 0 || nc < 0 || no < 0 || k < 1) {
        PyErr_SetString(PyExc_ValueError, "negative sizes or k < 1");
        return NULL;
    }
    static const char *names[N_ARR] = {
        "tpos", "rpos", "th", "rh", "direct", "p1", "d", "seglen", "nrm", "dt", "dr", "refl",
        "visible", "corners", "bisector", "half_opening", "corner_segments",
        "corner_reflectivity", "occ", "q1", "q2", "length_out", "feature_out"};
    const Py_ssize_t item[N_ARR] = {8, 8, 8, 8, 1, 8, 8, 8, 8, 8, 8, 8, 1,
                                    8, 8, 8, 8, 8, 8, 8, 8, 8, 8};
    const Py_ssize_t count[N_ARR] = {
        2 * np_, 2 * np_, np_, np_, np_, 2 * ns, 2 * ns, ns, 2 * ns, np_ * ns, np_ * ns, ns, ns,
        2 * nc, nc, nc, 2 * nc, nc, no, 2 * no, 2 * no, np_ * k, np_ * k};
    Buf b[N_ARR];
    if (get_all(o, b, N_ARR, item, count, A_LEN_OUT, names) < 0) return NULL;
#define D(i) ((const double *)b[i].view.buf)
    const double *tpos = D(A_TPOS), *rpos = D(A_RPOS), *th = D(A_TH), *rh = D(A_RH);
    const uint8_t *direct = (const uint8_t *)b[A_DIRECT].view.buf;
    const double *dtm = D(A_DT), *drm = D(A_DR);
    Scene sc = {ns, nc, D(A_P1), D(A_D), D(A_SEGLEN), D(A_NRM), D(A_REFL),
                (const uint8_t *)b[A_VIS].view.buf, D(A_CP), D(A_BIS), D(A_HO), D(A_CREFL),
                (const int64_t *)b[A_CSEG].view.buf,
                {D(A_Q1), D(A_Q2), (const int64_t *)b[A_OCC].view.buf, no},
                NULL, 0.0, 0.0, 0.0, lmax0, ka, merge_m, attenuation, k};
    double *len_out = (double *)b[A_LEN_OUT].view.buf;
    int64_t *feat_out = (int64_t *)b[A_FEAT_OUT].view.buf;
#undef D
    Cand *cand = (Cand *)malloc(sizeof(Cand) * (size_t)(ns + nc + 1));
    if (!cand || scene_init(&sc, half, range_min) < 0) {
        free(cand);
        scene_free(&sc);
        release(b, N_ARR);
        return PyErr_NoMemory();
    }
    Heading hd = {0, 0.0, 1.0, 0.0, 1.0, 0.0};
    for (Py_ssize_t p = 0; p < np_; p++) {
        heading_of(&hd, th[p], rh[p]);
        sim_one(&sc, cand, tpos[2 * p], tpos[2 * p + 1], rpos[2 * p], rpos[2 * p + 1], th[p],
                rh[p], direct[p] != 0, hd.tc, hd.ts, hd.rc, hd.rs, dtm + p * ns, drm + p * ns,
                len_out + p * k, feat_out + p * k);
    }
    free(cand);
    scene_free(&sc);
    release(b, N_ARR);
    Py_RETURN_NONE;
}

/* The sensors' world poses of every path (acoustics._simulate's world()): the transmitter's
 * firing pose pp, tx and rx mounted on it: x = (pp.x + c m.x) - s m.y,
 * y = (pp.y + s m.x) + c m.y, heading m.heading + pp.theta. */
static PyObject *world(PyObject *self, PyObject *args) {
    PyObject *o[10];
    Py_ssize_t np_, nposes, nmounts;
    if (!PyArg_ParseTuple(args, "nnnOOOOOOOOOO", &np_, &nposes, &nmounts, &o[0], &o[1], &o[2],
                          &o[3], &o[4], &o[5], &o[6], &o[7], &o[8], &o[9]))
        return NULL;
    static const char *names[10] = {"poses", "positions", "headings", "tx", "rx",
                                    "tpos_out", "rpos_out", "th_out", "rh_out", "direct_out"};
    const Py_ssize_t item[10] = {8, 8, 8, 8, 8, 8, 8, 8, 8, 1};
    const Py_ssize_t count[10] = {3 * nposes, 2 * nmounts, nmounts, np_, np_,
                                  2 * np_, 2 * np_, np_, np_, np_};
    Buf b[10];
    if (get_all(o, b, 10, item, count, 5, names) < 0) return NULL;
    const double *poses = (const double *)b[0].view.buf;
    const double *pos = (const double *)b[1].view.buf, *head = (const double *)b[2].view.buf;
    const int64_t *tx = (const int64_t *)b[3].view.buf, *rx = (const int64_t *)b[4].view.buf;
    double *tpos = (double *)b[5].view.buf, *rpos = (double *)b[6].view.buf;
    double *th = (double *)b[7].view.buf, *rh = (double *)b[8].view.buf;
    uint8_t *direct = (uint8_t *)b[9].view.buf;
    double last = 0.0, c = 1.0, s = 0.0;
    for (Py_ssize_t p = 0; p < np_; p++) {
        int64_t t = tx[p], r = rx[p];
        if (t < 0 || t >= nposes || t >= nmounts || r < 0 || r >= nmounts) {
            release(b, 10);
            PyErr_Format(PyExc_IndexError, "path %zd: sensor index out of range", p);
            return NULL;
        }
        const double *pp = poses + 3 * t;
        if (p == 0 || !same_bits(pp[2], last)) { /* a transmitter's paths are consecutive */
            last = pp[2];
            c = cos(last);
            s = sin(last);
        }
        tpos[2 * p] = pp[0] + c * pos[2 * t] - s * pos[2 * t + 1];
        tpos[2 * p + 1] = pp[1] + s * pos[2 * t] + c * pos[2 * t + 1];
        rpos[2 * p] = pp[0] + c * pos[2 * r] - s * pos[2 * r + 1];
        rpos[2 * p + 1] = pp[1] + s * pos[2 * r] + c * pos[2 * r + 1];
        th[p] = head[t] + pp[2];
        rh[p] = head[r] + pp[2];
        direct[p] = t == r;
    }
    release(b, 10);
    Py_RETURN_NONE;
}

/* numpy's maximum / minimum of two doubles (NaN propagates from either) */
static double np_max(double a, double b) { return (a >= b || isnan(a)) ? a : b; }
static double np_min(double a, double b) { return (a <= b || isnan(a)) ? a : b; }
static double np_sign(double a) { return a > 0.0 ? 1.0 : (a < 0.0 ? -1.0 : (a == 0.0 ? 0.0 : a)); }

/* multipath._cone_interval for one (sensor, wall): [lo, hi] along the wall line (metres
 * from p1 along the unit direction e) of the points whose bearing from x lies within +-half
 * of h (empty: lo = inf, hi = -inf). */
static void cone_interval(double x0, double x1, double h, double half, double p10, double p11,
                          double e0, double e1, double n0, double n1, double off, double edge,
                          double *out_lo, double *out_hi) {
    double delta = (x0 * n0 + x1 * n1) - off;
    double dist = fabs(delta);
    double sg = -np_sign(delta);
    double tw0 = sg * n0, tw1 = sg * n1;
    double a0 = (x0 - delta * n0) - p10, a1 = (x1 - delta * n1) - p11;
    double t_foot = a0 * e0 + a1 * e1;
    double side = np_sign(tw0 * e1 - tw1 * e0);
    double c0 = wrap(h - atan2(tw1, tw0));
    double lo = np_max(c0 - half, -edge);
    double hi = np_min(c0 + half, edge);
    double t1 = t_foot + side * dist * tan(lo);
    double t2 = t_foot + side * dist * tan(hi);
    if (lo >= hi) {
        *out_lo = INFINITY;
        *out_hi = -INFINITY;
        return;
    }
    *out_lo = np_min(t1, t2);
    *out_hi = np_max(t1, t2);
}

enum {
    R_TPOS, R_RPOS, R_TH, R_RH, R_DIRECT, R_SPEC, R_SPECKLE,
    R_P1, R_P2, R_D, R_LEN, R_NRM, R_OFF, R_REFL, R_ROWS_OUT, R_LEN_OUT, N_ROUGH
};

/* multipath.rough_echoes after its draws: for every path p and sonar-visible wall k without
 * a specular echo on p (spec), the diffuse return from the nearest point of k inside both
 * cones, its amplitude test and the occlusion of both legs; the numpy code's operations in
 * its order, the (p, k) combinations in its (row-major) order. Returns how many it wrote. */
/* multipath's rough-wall return of segment k (normal n, offset off, from p1 along d of length
 * len, reflectivity refl) on the path tx -> rx (headings th, rh; direct: a direct path), the
 * speckle sp: its length, or -1 when there is none (the two ends on different sides, too weak
 * by the exact pre-test, no point of the segment inside both cones beyond the specular
 * condition, nearer than the dead time, too weak, occluded). Shared by rough() and
 * possible(), the numpy code's operations in its order. */
static double rough_return(double tx, double ty, double rx, double ry, double th, double rh,
                           int direct, double sp, double n0, double n1, double off, double p10,
                           double p11, double d0, double d1, double len, double refl,
                           const Occluders *occ, int64_t k, double rm2, double gain_,
                           double half, double range_min, double ka, double edge) {
    double dt = (tx * n0 + ty * n1) - off;
    double dr = (rx * n0 + ry * n1) - off;
    if (!(dt * dr > 0.0)) return -1.0;
    /* the exact pre-test: lt lr >= |dt| |dr|, every factor at most 1 */
    if (!(fabs(dt * dr) <= rm2 * refl * gain_ * sp)) return -1.0;
    double e0 = d0 / len, e1 = d1 / len;
    double m0 = rx - 2.0 * dr * n0, m1 = ry - 2.0 * dr * n1;
    double u = dt / (dt + dr);
    double q0 = tx + u * (m0 - tx), q1 = ty + u * (m1 - ty);
    double t_star = (q0 - p10) * e0 + (q1 - p11) * e1;
    double lo_t, hi_t, lo_r, hi_r;
    cone_interval(tx, ty, th, half, p10, p11, e0, e1, n0, n1, off, edge, &lo_t, &hi_t);
    cone_interval(rx, ry, rh, half, p10, p11, e0, e1, n0, n1, off, edge, &lo_r, &hi_r);
    double lo = np_max(np_max(lo_t, lo_r), 0.0);
    double hi = np_min(np_min(hi_t, hi_r), len);
    if (!(lo <= hi)) return -1.0;
    double t_c = np_min(np_max(t_star, np_min(lo, hi)), hi);
    if (!(fabs(t_c - t_star) > 1e-6)) return -1.0; /* beyond the specular condition */
    double pt0 = p10 + t_c * e0, pt1 = p11 + t_c * e1;
    double vt0 = pt0 - tx, vt1 = pt1 - ty, vr0 = pt0 - rx, vr1 = pt1 - ry;
    double lt = hypot(vt0, vt1), lr = hypot(vr0, vr1);
    double length = lt + lr;
    if (direct && length < 2.0 * range_min) return -1.0;
    double at = wrap(atan2(vt1, vt0) - th);
    double ar = wrap(atan2(vr1, vr0) - rh);
    double cos_in = sqrt(fabs(dt) / lt * fabs(dr) / lr);
    double amp = refl * gain_ * gain(ka, at) * gain(ka, ar) * cos_in * sp;
    if (!(lt * lr <= rm2 * amp)) return -1.0;
    if (blocked(occ, tx, ty, pt0, pt1, k, k)) return -1.0;
    if (blocked(occ, rx, ry, pt0, pt1, k, k)) return -1.0;
    return length;
}

static PyObject *rough(PyObject *self, PyObject *args) {
    PyObject *o[N_ROUGH];
    Py_ssize_t np_, ns;
    double rm2, gain_, half, range_min, ka, edge;
    if (!PyArg_ParseTuple(args, "nnOOOOOOOOOOOOOOOOdddddd", &np_, &ns, &o[0], &o[1], &o[2],
                          &o[3], &o[4], &o[5], &o[6], &o[7], &o[8], &o[9], &o[10], &o[11],
                          &o[12], &o[13], &o[14], &o[15], &rm2, &gain_, &half, &range_min,
                          &ka, &edge))
        return NULL;
    if (np_ < 0 || ns < 0) {
        PyErr_SetString(PyExc_ValueError, "negative sizes");
        return NULL;
    }
    static const char *names[N_ROUGH] = {
        "tpos", "rpos", "th", "rh", "direct", "spec", "speckle", "p1", "p2", "d", "length",
        "nrm", "off", "refl", "rows_out", "length_out"};
    const Py_ssize_t item[N_ROUGH] = {8, 8, 8, 8, 1, 1, 8, 8, 8, 8, 8, 8, 8, 8, 8, 8};
    const Py_ssize_t count[N_ROUGH] = {2 * np_, 2 * np_, np_, np_, np_, np_ * ns, np_ * ns,
                                       2 * ns, 2 * ns, 2 * ns, ns, 2 * ns, ns, ns,
                                       np_ * ns, np_ * ns};
    Buf b[N_ROUGH];
    if (get_all(o, b, N_ROUGH, item, count, R_ROWS_OUT, names) < 0) return NULL;
#define RB(i) ((const double *)b[i].view.buf)
    const double *tpos = RB(R_TPOS), *rpos = RB(R_RPOS), *th = RB(R_TH), *rh = RB(R_RH);
    const uint8_t *direct = (const uint8_t *)b[R_DIRECT].view.buf;
    const uint8_t *spec = (const uint8_t *)b[R_SPEC].view.buf;
    const double *speckle = RB(R_SPECKLE), *p1 = RB(R_P1), *d = RB(R_D), *len = RB(R_LEN);
    const double *nrm = RB(R_NRM), *off = RB(R_OFF), *refl = RB(R_REFL);
#undef RB
    int64_t *rows_out = (int64_t *)b[R_ROWS_OUT].view.buf;
    double *len_out = (double *)b[R_LEN_OUT].view.buf;
    int64_t *idx = (int64_t *)malloc((size_t)(ns > 0 ? ns : 1) * sizeof(int64_t));
    if (!idx) {
        release(b, N_ROUGH);
        return PyErr_NoMemory();
    }
    for (Py_ssize_t k = 0; k < ns; k++) idx[k] = (int64_t)k;
    Occluders occ = {p1, (const double *)b[R_P2].view.buf, idx, ns};
    Py_ssize_t m = 0;
    for (Py_ssize_t p = 0; p < np_; p++) {
        double tp0 = tpos[2 * p], tp1 = tpos[2 * p + 1];
        double rp0 = rpos[2 * p], rp1 = rpos[2 * p + 1];
        for (Py_ssize_t k = 0; k < ns; k++) {
            if (spec[p * ns + k]) continue;
            double length = rough_return(
                tp0, tp1, rp0, rp1, th[p], rh[p], direct[p], speckle[p * ns + k], nrm[2 * k],
                nrm[2 * k + 1], off[k], p1[2 * k], p1[2 * k + 1], d[2 * k], d[2 * k + 1], len[k],
                refl[k], &occ, (int64_t)k, rm2, gain_, half, range_min, ka, edge);
            if (length < 0.0) continue;
            rows_out[m] = (int64_t)p;
            len_out[m] = length;
            m++;
        }
    }
    free(idx);
    release(b, N_ROUGH);
    return PyLong_FromSsize_t(m);
}

/* multipath.crosstalk_sources for sensors m with their direct path's first echo (len, feat;
 * feat -1: none): the reflecting point Q_m, the foot of the perpendicular from the sensor's
 * position src on segment feat, or corner feat - nseg; ok whether it has one. */
static PyObject *xt_sources(PyObject *self, PyObject *args) {
    PyObject *o[8];
    Py_ssize_t nm, nseg, nc;
    if (!PyArg_ParseTuple(args, "nnnOOOOOOOO", &nm, &nseg, &nc, &o[0], &o[1], &o[2], &o[3],
                          &o[4], &o[5], &o[6], &o[7]))
        return NULL;
    static const char *names[8] = {"len", "feat", "src", "p1", "p2", "corners", "q_out",
                                   "ok_out"};
    const Py_ssize_t item[8] = {8, 8, 8, 8, 8, 8, 8, 1};
    const Py_ssize_t count[8] = {nm, nm, 2 * nm, 2 * nseg, 2 * nseg, 2 * nc, 2 * nm, nm};
    Buf b[8];
    if (get_all(o, b, 8, item, count, 6, names) < 0) return NULL;
    const double *len = (const double *)b[0].view.buf;
    const int64_t *feat = (const int64_t *)b[1].view.buf;
    const double *src = (const double *)b[2].view.buf, *p1 = (const double *)b[3].view.buf;
    const double *p2 = (const double *)b[4].view.buf, *cp = (const double *)b[5].view.buf;
    double *q = (double *)b[6].view.buf;
    uint8_t *ok = (uint8_t *)b[7].view.buf;
    for (Py_ssize_t i = 0; i < nm; i++) {
        int64_t f = feat[i];
        q[2 * i] = q[2 * i + 1] = NAN;
        ok[i] = isfinite(len[i]) && f >= 0 && f < nseg + nc;
        if (!ok[i]) continue;
        if (f < nseg) {
            double dx = p2[2 * f] - p1[2 * f], dy = p2[2 * f + 1] - p1[2 * f + 1];
            double h = hypot(dx, dy);
            double n0 = -dy / h, n1 = dx / h;
            double delta = (src[2 * i] - p1[2 * f]) * n0 + (src[2 * i + 1] - p1[2 * f + 1]) * n1;
            q[2 * i] = src[2 * i] - delta * n0;
            q[2 * i + 1] = src[2 * i + 1] - delta * n1;
        } else {
            q[2 * i] = cp[2 * (f - nseg)];
            q[2 * i + 1] = cp[2 * (f - nseg) + 1];
        }
    }
    release(b, 8);
    Py_RETURN_NONE;
}

/* multipath.crosstalk_pairs then crosstalk_heard: for member slot j (outer) and path rows[r]
 * (inner), member m = table[tx[rows[r]], j] (-1: none) with a source (ok[m]) is heard on the
 * path over L_mm/2 + |Q_m - rx| when that is within lmax. Returns how many it wrote. */
static PyObject *xt_heard(PyObject *self, PyObject *args) {
    PyObject *o[9];
    Py_ssize_t nr, nsens, g, npath;
    double lmax;
    if (!PyArg_ParseTuple(args, "nnnnOOOOOOOOOd", &nr, &nsens, &g, &npath, &o[0], &o[1],
                          &o[2], &o[3], &o[4], &o[5], &o[6], &o[7], &o[8], &lmax))
        return NULL;
    static const char *names[9] = {"rows", "table", "tx", "rpos", "len", "q", "ok",
                                   "rows_out", "length_out"};
    const Py_ssize_t item[9] = {8, 8, 8, 8, 8, 8, 1, 8, 8};
    const Py_ssize_t count[9] = {nr, nsens * g, npath, 2 * npath, nsens, 2 * nsens, nsens,
                                 nr * g, nr * g};
    Buf b[9];
    if (get_all(o, b, 9, item, count, 7, names) < 0) return NULL;
    const int64_t *rows = (const int64_t *)b[0].view.buf;
    const int64_t *table = (const int64_t *)b[1].view.buf;
    const int64_t *tx = (const int64_t *)b[2].view.buf;
    const double *rpos = (const double *)b[3].view.buf, *len = (const double *)b[4].view.buf;
    const double *q = (const double *)b[5].view.buf;
    const uint8_t *ok = (const uint8_t *)b[6].view.buf;
    int64_t *rows_out = (int64_t *)b[7].view.buf;
    double *len_out = (double *)b[8].view.buf;
    Py_ssize_t m = 0;
    for (Py_ssize_t j = 0; j < g; j++) {
        for (Py_ssize_t r = 0; r < nr; r++) {
            int64_t p = rows[r];
            if (p < 0 || p >= npath || tx[p] < 0 || tx[p] >= nsens) {
                release(b, 9);
                PyErr_Format(PyExc_IndexError, "row %zd: path or sensor out of range", r);
                return NULL;
            }
            int64_t k = table[tx[p] * g + j];
            if (k < 0 || k >= nsens || !ok[k]) continue;
            double length =
                0.5 * len[k] + hypot(q[2 * k] - rpos[2 * p], q[2 * k + 1] - rpos[2 * p + 1]);
            if (!(length <= lmax)) continue;
            rows_out[m] = p;
            len_out[m] = length;
            m++;
        }
    }
    release(b, 9);
    return PyLong_FromSsize_t(m);
}

/* eq. 4.94 as geometry.sound.cross_circle_radius computes it: r = sqrt((L/2)^2 - s^2), NaN
 * where (L/2)^2 < s^2 (and for a NaN length); sqrt is correctly rounded in C as in numpy */
static double circle_radius(double length, double s) {
    double half = 0.5 * length;
    double sq = half * half - s * s;
    return sq >= 0.0 ? sqrt(sq) : NAN;
}

/* acoustics.first_echo_distances: circle_radius of column col of each row of lengths
 * (rows, cols) with that row's half separation */
static PyObject *first_radius(PyObject *self, PyObject *args) {
    PyObject *o[3];
    Py_ssize_t rows, cols, col;
    if (!PyArg_ParseTuple(args, "nnnOOO", &rows, &cols, &col, &o[0], &o[1], &o[2]))
        return NULL;
    if (rows < 0 || cols < 1 || col < 0 || col >= cols) {
        PyErr_SetString(PyExc_ValueError, "first_radius: bad sizes");
        return NULL;
    }
    static const char *names[3] = {"lengths", "half_separation", "out"};
    const Py_ssize_t item[3] = {8, 8, 8};
    const Py_ssize_t count[3] = {rows * cols, rows, rows};
    Buf b[3];
    if (get_all(o, b, 3, item, count, 2, names) < 0) return NULL;
    const double *len = (const double *)b[0].view.buf, *hs = (const double *)b[1].view.buf;
    double *out = (double *)b[2].view.buf;
    for (Py_ssize_t r = 0; r < rows; r++) out[r] = circle_radius(len[r * cols + col], hs[r]);
    release(b, 3);
    Py_RETURN_NONE;
}

/* a scene's 15 arrays, in the order of acoustics._EnvTables' fields: p1, d, seglen, nrm, off,
 * refl, visible, corners, bisector, half_opening, corner_segments, corner_reflectivity,
 * occ, q1, q2 */
enum {
    E_P1, E_D, E_SEGLEN, E_NRM, E_OFF, E_REFL, E_VIS, E_CP, E_BIS, E_HO, E_CSEG, E_CREFL,
    E_OCC, E_Q1, E_Q2, N_ENV
};

static void env_spec(Py_ssize_t ns, Py_ssize_t nc, Py_ssize_t no, Py_ssize_t *item,
                     Py_ssize_t *count) {
    const Py_ssize_t it[N_ENV] = {8, 8, 8, 8, 8, 8, 1, 8, 8, 8, 8, 8, 8, 8, 8};
    const Py_ssize_t ct[N_ENV] = {2 * ns, 2 * ns, ns, 2 * ns, ns, ns, ns,
                                  2 * nc, nc, nc, 2 * nc, nc, no, 2 * no, 2 * no};
    memcpy(item, it, sizeof(it));
    memcpy(count, ct, sizeof(ct));
}

static Scene env_scene(const Buf *b, Py_ssize_t ns, Py_ssize_t nc, Py_ssize_t no, double lmax0,
                       double ka, double merge_m, Py_ssize_t k) {
#define D(i) ((const double *)b[i].view.buf)
    Scene sc = {ns, nc, D(E_P1), D(E_D), D(E_SEGLEN), D(E_NRM), D(E_REFL),
                (const uint8_t *)b[E_VIS].view.buf, D(E_CP), D(E_BIS), D(E_HO), D(E_CREFL),
                (const int64_t *)b[E_CSEG].view.buf,
                {D(E_Q1), D(E_Q2), (const int64_t *)b[E_OCC].view.buf, no},
                NULL, 0.0, 0.0, 0.0, lmax0, ka, merge_m, 1, k};
#undef D
    return sc;
}

/* the rows' arrays, then the widened scene's, the near scene's, the near scene's walls
 * (multipath._Walls), the crosstalk's and the output */
enum {
    Q_SEL, Q_TP, Q_RP, Q_TH, Q_RH, Q_DIRECT, Q_HS, Q_WDT, Q_WDR, Q_NDT, Q_NDR,
    Q_WENV, Q_NENV = Q_WENV + N_ENV,
    Q_WIDX = Q_NENV + N_ENV, Q_WP1, Q_WP2, Q_WD, Q_WLEN, Q_WNRM, Q_WOFF, Q_WREFL,
    Q_XTX, Q_XTABLE, Q_XLEN, Q_XQ, Q_XOK,
    Q_OUT, N_POSSIBLE
};

/* model.PossibleEchoes.table's rows in one pass: for each path sel[r] (its sensors' world
 * poses tp, rp, th, rh, direct; wdt / wdr and ndt / ndr the products of tp and rp with the
 * widened and the near scene's unit normals, numpy's, the offsets subtracted here as numpy
 * subtracts them) the widened cone's echoes (acoustics.simulate_pairs), every group member's
 * own echo heard on it (multipath.crosstalk_heard_by with the sources given), the near
 * scene's echoes in the configured cone and the diffuse returns of its walls without one
 * (multipath.rough_echoes with unit speckle), as distances (eq. 4.94) in the columns of
 * model._with_columns: the widened cone's k, then the crosstalk's (member slot ascending),
 * then the diffuse returns' (wall ascending); NaN padded to the output's width. Returns
 * the width used (k + the most extra entries of a row). */
static PyObject *possible(PyObject *self, PyObject *args) {
    PyObject *tup;
    Py_ssize_t n, npath, wns, wnc, wno, nns, nnc, nno, nw, nsens, g, width, k;
    double whalf, wka, half, ka, lmax0, range_min, merge_m, rm2, rgain, edge, xt_lmax;
    int has_near, has_xt;
    if (!PyArg_ParseTuple(args, "O!nnnnnnnnnnnnnddddddddddd" "pp", &PyTuple_Type, &tup, &n,
                          &npath, &wns, &wnc, &wno, &nns, &nnc, &nno, &nw, &nsens, &g, &width,
                          &k, &whalf, &wka, &half, &ka, &lmax0, &range_min, &merge_m, &rm2,
                          &rgain, &edge, &xt_lmax, &has_near, &has_xt))
        return NULL;
    if (PyTuple_GET_SIZE(tup) != N_POSSIBLE) {
        PyErr_Format(PyExc_ValueError, "possible: %d arrays expected", (int)N_POSSIBLE);
        return NULL;
    }
    if (n < 0 || npath < 0 || wns < 0 || wnc < 0 || wno < 0 || nns < 0 || nnc < 0 || nno < 0 ||
        nw < 0 || nsens < 0 || g < 0 || k < 1 || width < k + (has_xt ? g : 0) +
        (has_near ? nw : 0)) {
        PyErr_SetString(PyExc_ValueError, "possible: bad sizes");
        return NULL;
    }
    static const char *names[N_POSSIBLE] = {
        "sel", "tp", "rp", "th", "rh", "direct", "hs", "wdt", "wdr", "ndt", "ndr",
        "w.p1", "w.d", "w.seglen", "w.nrm", "w.off", "w.refl", "w.visible", "w.corners",
        "w.bisector", "w.half_opening", "w.corner_segments", "w.corner_reflectivity",
        "w.occ", "w.q1", "w.q2",
        "n.p1", "n.d", "n.seglen", "n.nrm", "n.off", "n.refl", "n.visible", "n.corners",
        "n.bisector", "n.half_opening", "n.corner_segments", "n.corner_reflectivity",
        "n.occ", "n.q1", "n.q2",
        "walls.idx", "walls.p1", "walls.p2", "walls.d", "walls.length", "walls.nrm",
        "walls.off", "walls.refl", "tx", "group_table", "src_length", "src_q", "src_ok",
        "out"};
    Py_ssize_t item[N_POSSIBLE], count[N_POSSIBLE];
    const Py_ssize_t it0[Q_WENV] = {8, 8, 8, 8, 8, 1, 8, 8, 8, 8, 8};
    const Py_ssize_t ct0[Q_WENV] = {n, 2 * n, 2 * n, n, n, n, npath,
                                    n * wns, n * wns, n * nns, n * nns};
    memcpy(item, it0, sizeof(it0));
    memcpy(count, ct0, sizeof(ct0));
    env_spec(wns, wnc, wno, item + Q_WENV, count + Q_WENV);
    env_spec(nns, nnc, nno, item + Q_NENV, count + Q_NENV);
    const Py_ssize_t it1[N_POSSIBLE - Q_WIDX] = {8, 8, 8, 8, 8, 8, 8, 8, 8, 8, 8, 8, 1, 8};
    const Py_ssize_t ct1[N_POSSIBLE - Q_WIDX] = {nw, 2 * nw, 2 * nw, 2 * nw, nw, 2 * nw, nw,
                                                 nw, npath, nsens * g, nsens, 2 * nsens,
                                                 nsens, n * width};
    memcpy(item + Q_WIDX, it1, sizeof(it1));
    memcpy(count + Q_WIDX, ct1, sizeof(ct1));
    PyObject *o[N_POSSIBLE];
    for (int i = 0; i < N_POSSIBLE; i++) o[i] = PyTuple_GET_ITEM(tup, i);
    Buf b[N_POSSIBLE];
    if (get_all(o, b, N_POSSIBLE, item, count, Q_OUT, names) < 0) return NULL;
#define D(i) ((const double *)b[i].view.buf)
    const int64_t *sel = (const int64_t *)b[Q_SEL].view.buf;
    const double *tp = D(Q_TP), *rp = D(Q_RP), *th = D(Q_TH), *rh = D(Q_RH), *hs = D(Q_HS);
    const uint8_t *direct = (const uint8_t *)b[Q_DIRECT].view.buf;
    const double *wdt = D(Q_WDT), *wdr = D(Q_WDR), *ndt = D(Q_NDT), *ndr = D(Q_NDR);
    const double *woff = D(Q_WENV + E_OFF), *noff = D(Q_NENV + E_OFF);
    const int64_t *widx = (const int64_t *)b[Q_WIDX].view.buf;
    const double *wp1 = D(Q_WP1), *wd = D(Q_WD), *wlen = D(Q_WLEN), *wnrm = D(Q_WNRM);
    const double *wof = D(Q_WOFF), *wrefl = D(Q_WREFL);
    const int64_t *xtx = (const int64_t *)b[Q_XTX].view.buf;
    const int64_t *table = (const int64_t *)b[Q_XTABLE].view.buf;
    const double *xlen = D(Q_XLEN), *xq = D(Q_XQ);
    const uint8_t *xok = (const uint8_t *)b[Q_XOK].view.buf;
    double *out = (double *)b[Q_OUT].view.buf;
    Occluders wocc = {wp1, D(Q_WP2), widx, nw}; /* rough_echoes: every wall, by local index */
#undef D
    Scene ws = env_scene(b + Q_WENV, wns, wnc, wno, lmax0, wka, merge_m, k);
    Scene nsc = env_scene(b + Q_NENV, nns, nnc, nno, lmax0, ka, merge_m, k);
    Py_ssize_t most = wns + wnc > nns + nnc ? wns + wnc : nns + nnc;
    Cand *cand = (Cand *)malloc(sizeof(Cand) * (size_t)(most + 1));
    double *row = (double *)malloc(sizeof(double) * (size_t)(2 * (wns > nns ? wns : nns) + 2 * k + 1));
    int64_t *feat = (int64_t *)malloc(sizeof(int64_t) * (size_t)(2 * k));
    int64_t *lidx = (int64_t *)malloc(sizeof(int64_t) * (size_t)(nw + 1));
    PyObject *res = NULL;
    int ok_mem = cand && row && feat && lidx;
    ok_mem = ok_mem && scene_init(&ws, whalf, range_min) == 0;
    ok_mem = ok_mem && scene_init(&nsc, half, range_min) == 0;
    if (!ok_mem) {
        PyErr_NoMemory();
        goto done;
    }
    for (Py_ssize_t j = 0; j < nw; j++) lidx[j] = (int64_t)j;
    wocc.idx = lidx;
    double *lens = row + 2 * (wns > nns ? wns : nns);
    Py_ssize_t used = k;
    Heading hd = {0, 0.0, 1.0, 0.0, 1.0, 0.0};
    for (Py_ssize_t r = 0; r < n; r++) {
        int64_t p = sel[r];
        if (p < 0 || p >= npath || xtx[p] < 0 || xtx[p] >= nsens) {
            PyErr_Format(PyExc_IndexError, "row %zd: path or sensor out of range", r);
            goto done;
        }
        const double tx = tp[2 * r], ty = tp[2 * r + 1], rx = rp[2 * r], ry = rp[2 * r + 1];
        const int dir = direct[r] != 0;
        double *o_r = out + r * width;
        for (Py_ssize_t c = 0; c < width; c++) o_r[c] = NAN;
        heading_of(&hd, th[r], rh[r]);
        /* the widened cone (acoustics._simulate_compiled: dt = tpos @ nrm.T - off) */
        for (Py_ssize_t s = 0; s < wns; s++) {
            row[s] = wdt[r * wns + s] - woff[s];
            row[wns + s] = wdr[r * wns + s] - woff[s];
        }
        sim_one(&ws, cand, tx, ty, rx, ry, th[r], rh[r], dir, hd.tc, hd.ts, hd.rc, hd.rs, row,
                row + wns, lens, feat);
        for (Py_ssize_t c = 0; c < k; c++) o_r[c] = circle_radius(lens[c], hs[p]);
        Py_ssize_t col = k;
        /* crosstalk: member slot j of the transmitter's group (multipath.xt_heard) */
        if (has_xt) {
            for (Py_ssize_t j = 0; j < g; j++) {
                int64_t mm = table[xtx[p] * g + j];
                if (mm < 0 || mm >= nsens || !xok[mm]) continue;
                double length =
                    0.5 * xlen[mm] + hypot(xq[2 * mm] - rx, xq[2 * mm + 1] - ry);
                if (!(length <= xt_lmax)) continue;
                o_r[col++] = circle_radius(length, hs[p]);
            }
        }
        /* the near walls' diffuse returns where the configured cone has no specular echo */
        if (has_near) {
            for (Py_ssize_t s = 0; s < nns; s++) {
                row[s] = ndt[r * nns + s] - noff[s];
                row[nns + s] = ndr[r * nns + s] - noff[s];
            }
            sim_one(&nsc, cand, tx, ty, rx, ry, th[r], rh[r], dir, hd.tc, hd.ts, hd.rc, hd.rs,
                    row, row + nns, lens + k, feat + k);
            for (Py_ssize_t kk = 0; kk < nw; kk++) {
                int spec = 0;
                for (Py_ssize_t c = 0; c < k; c++) {
                    int64_t f = feat[k + c];
                    if (f >= 0 && f < nns && f == widx[kk]) spec = 1;
                }
                if (spec) continue;
                double length = rough_return(
                    tx, ty, rx, ry, th[r], rh[r], dir, 1.0, wnrm[2 * kk], wnrm[2 * kk + 1],
                    wof[kk], wp1[2 * kk], wp1[2 * kk + 1], wd[2 * kk], wd[2 * kk + 1], wlen[kk],
                    wrefl[kk], &wocc, (int64_t)kk, rm2, rgain, half, range_min, ka, edge);
                if (length < 0.0) continue;
                o_r[col++] = circle_radius(length, hs[p]);
            }
        }
        if (col > used) used = col;
    }
    res = PyLong_FromSsize_t(used);
done: /* every way out frees the work space */
    free(cand);
    free(row);
    free(feat);
    free(lidx);
    scene_free(&ws);
    scene_free(&nsc);
    release(b, N_POSSIBLE);
    return res;
}

static PyObject *py_j1(PyObject *self, PyObject *arg) {
    double x = PyFloat_AsDouble(arg);
    if (x == -1.0 && PyErr_Occurred()) return NULL;
    return PyFloat_FromDouble(bessel_j1(x));
}

static PyObject *py_wrap(PyObject *self, PyObject *arg) {
    double x = PyFloat_AsDouble(arg);
    if (x == -1.0 && PyErr_Occurred()) return NULL;
    return PyFloat_FromDouble(wrap(x));
}

static PyMethodDef methods[] = {
    {"simulate", simulate, METH_VARARGS, "Echoes of every path (see acoustics._simulate)."},
    {"world", world, METH_VARARGS, "Sensor world poses of every path (acoustics._simulate)."},
    {"rough", rough, METH_VARARGS, "Diffuse returns of rough walls (multipath.rough_echoes)."},
    {"xt_sources", xt_sources, METH_VARARGS, "Crosstalk sources (multipath.crosstalk_sources)."},
    {"xt_heard", xt_heard, METH_VARARGS, "Crosstalk heard on paths (multipath.crosstalk_heard)."},
    {"possible", possible, METH_VARARGS, "What may be heard (model.PossibleEchoes.table)."},
    {"first_radius", first_radius, METH_VARARGS, "Eq. 4.94 of the first echoes."},
    {"j1", py_j1, METH_O, "Bessel J1 as scipy.special.j1 computes it."},
    {"wrap", py_wrap, METH_O, "(a + pi) % (2 pi) - pi as numpy computes it."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_acousticsc",
    "The compiled echo geometry (sonard.sim.acoustics).", -1, methods,
};

PyMODINIT_FUNC PyInit__acousticsc(void) { return PyModule_Create(&module); }
