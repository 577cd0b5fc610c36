/*
 * psmeid_ros: the plant's step-by-step path in C (the per-step fallback of
 * psmeid_ros/model/stepper.py: Stepper._single_step, and located_step of
 * psmeid_ros/model/events.py).
 *
 * Where the sample map cannot be certified (a contact changes inside the sample, or the
 * switch releases), the sample's m DP5 steps are taken one at a time. For each step:
 *
 *   1. the contact configuration from the gaps at the step's start (none when a gap is
 *      within `margin` of 0);
 *   2. the single-step map of that configuration, when the signed gaps of all 7 stages
 *      keep their sign with a margin (the step is then the plain DP5 step up to rounding);
 *   3. else, when `locate` is set, the step with its contact changes located: within one
 *      configuration the plant is affine, so a DP5 step of any length tau is the
 *      polynomial sum_j g_j (tau Aa)^j applied to the augmented state, and so is every gap
 *      along it; the first tau at which a gap takes the wrong sign is found on that
 *      polynomial (a scan on 16 points, then Newton's method kept inside the bracket), the
 *      step is cut there, the contact flipped and the rest of the step integrated in the
 *      new configuration (at most 4 switches per step). At a zero gap the configuration
 *      follows the sign of the gap's first derivative that is not rounding.
 *   4. else (no location, or a sliding contact): the call returns, and the caller takes
 *      that step stage by stage in Python.
 *
 * The augmented state is y = [s; 1; f] (s the state, SI; 1 the affine part; f = 1 while
 * the switch holds). Maps are row-major; the four configurations are stored in the
 * order (wave, damper) = (0,0), (0,1), (1,0), (1,1), index 2 * wave + damper.
 *
 * Pure C99, no allocation; libm only for fabs and pow.
 */
#include <math.h>
#include <stddef.h>

#define NS 7 /* DP5 stages */
#define MAX_K 512
#define GRID 16      /* sub-intervals scanned for the first gap crossing */
#define MAX_EVENTS 4 /* contact switches one step may locate */

static double dotk(int k, const double *a, const double *b)
{
    double s = 0.0;
    int c;
    for (c = 0; c < k; ++c)
        s += a[c] * b[c];
    return s;
}

static void matvec(int rows, int k, const double *M, const double *y, double *r)
{
    int i;
    for (i = 0; i < rows; ++i)
        r[i] = dotk(k, M + (size_t)i * (size_t)k, y);
}

/* The root of the polynomial cs (n coefficients, highest power first) in [lo, hi], where
 * it is >= 0 at lo and < 0 at hi: Newton's method kept inside the shrinking bracket. */
static double first_root(const double *cs, int n, double lo, double hi)
{
    double x = 0.5 * (lo + hi);
    int it, j;
    for (it = 0; it < 60; ++it) {
        double v = 0.0, dv = 0.0, nx;
        for (j = 0; j < n; ++j) {
            dv = dv * x + v;
            v = v * x + cs[j];
        }
        if (v < 0.0)
            hi = x;
        else
            lo = x;
        nx = dv != 0.0 ? x - v / dv : 0.5 * (lo + hi);
        if (!(lo < nx && nx < hi))
            nx = 0.5 * (lo + hi);
        if (fabs(nx - x) <= 1e-15 || hi - lo <= 1e-15)
            return nx;
        x = nx;
    }
    return x;
}

/*
 * One step of length h with its contact changes located (located_step of events.py).
 * Returns 1 and updates y and err4 (the 4 error estimates, summed in absolute value over
 * the pieces), or 0 when more than MAX_EVENTS switches would be needed (y untouched).
 */
static int located(int k, int nc, double h, double margin, double rounding,
                   const double *aa, const double *ga, const double *d, const double *gpoly,
                   const double *epoly, double *y, double *err4)
{
    const int size = k - 2;
    double cur[MAX_K], pw[NS][MAX_K];
    double err[4] = {0.0, 0.0, 0.0, 0.0};
    int cfg[2], it, c, i, j;
    double left = h;
    for (c = 0; c < k; ++c)
        cur[c] = y[c];
    cfg[0] = dotk(k, ga, cur) <= 0.0;
    cfg[1] = nc > 1 && dotk(k, ga + k, cur) <= 0.0;
    for (it = 0; it <= MAX_EVENTS; ++it) {
        const double *A = aa + (size_t)(2 * cfg[0] + cfg[1]) * (size_t)k * (size_t)k;
        double taus[NS], coef[2][NS], noise[2][NS], tp[NS], cut = 1.0, tau;
        int which = -1;
        for (c = 0; c < k; ++c)
            pw[0][c] = cur[c];
        for (j = 1; j < NS; ++j)
            matvec(k, k, A, pw[j - 1], pw[j]);
        for (j = 0; j < NS; ++j)
            taus[j] = gpoly[j] * pow(left, (double)j);
        for (i = 0; i < nc; ++i) {
            const double *g = ga + (size_t)i * (size_t)k;
            const double sign = cfg[i] ? -1.0 : 1.0;
            for (j = 0; j < NS; ++j) {
                double a = 0.0, b = 0.0;
                for (c = 0; c < k; ++c) {
                    a += g[c] * pw[j][c];
                    b += fabs(g[c]) * fabs(pw[j][c]);
                }
                coef[i][j] = sign * (a * taus[j]);
                noise[i][j] = rounding * b * fabs(taus[j]);
            }
        }
        for (i = 0; i < nc; ++i) {
            double cs[NS]; /* highest power first */
            int l, bad = -1;
            for (j = 0; j < NS; ++j)
                cs[j] = coef[i][NS - 1 - j];
            if (fabs(coef[i][0]) <= margin) {
                /* a zero gap: the first derivative that is not rounding decides */
                int first = -1;
                for (j = 1; j < NS; ++j)
                    if (fabs(coef[i][j]) > noise[i][j]) {
                        first = j;
                        break;
                    }
                if (first >= 0 && coef[i][first] < 0.0) {
                    cut = 0.0;
                    which = i;
                    break;
                }
                cs[NS - 1] = 0.0;
            }
            for (l = 1; l <= GRID; ++l) {
                const double u = (double)l / GRID;
                double v = 0.0;
                for (j = 0; j < NS; ++j)
                    v = v * u + cs[j];
                if (v < -margin) {
                    bad = l;
                    break;
                }
            }
            if (bad > 0) {
                double hi = (double)bad / GRID;
                double lo = bad > 1 ? (double)(bad - 1) / GRID : 0.0;
                hi = first_root(cs, NS, lo, hi);
                if (hi < cut) {
                    cut = hi;
                    which = i;
                }
            }
        }
        tau = cut * left;
        for (j = 0; j < NS; ++j)
            tp[j] = pow(tau, (double)j);
        {
            double ev[MAX_K];
            for (c = 0; c < k; ++c) {
                double s = 0.0, e = 0.0;
                for (j = 0; j < NS; ++j) {
                    s += (gpoly[j] * tp[j]) * pw[j][c];
                    e += (epoly[j] * tp[j]) * pw[j][c];
                }
                cur[c] = s;
                ev[c] = e;
            }
            cur[k - 2] = 1.0;
            for (i = 0; i < 4; ++i)
                err[i] += fabs(dotk(size, d + (size_t)i * (size_t)size, ev));
        }
        left -= tau;
        if (which < 0 || left <= 0.0) {
            for (c = 0; c < k; ++c)
                y[c] = cur[c];
            for (i = 0; i < 4; ++i)
                err4[i] = err[i];
            return 1;
        }
        cfg[which] = !cfg[which];
    }
    return 0;
}

int psmeid_fallback_max_k(void) { return MAX_K; }

/*
 * Take up to `count` steps of one sample from y, one at a time (see the top of the file).
 *
 * k: augmented size; nc: gaps checked (1: wave only, 2: wave and damper); n_closed: steps
 * 0 .. n_closed - 1 of this call have the switch holding (f = 1), the rest f = 0.
 * aa: the 4 augmented generators (4 x k x k); single: the 4 single-step maps, each
 * (7 nc + 4 + k) x k: the signed gaps of the 7 stages (stage-major), the 4 error-estimate
 * rows, the step. ga: the augmented gap rows (2 x k, unsigned; contact while <= 0);
 * d: (tip displacement, x, y, z) rows on the state (4 x (k - 2)); gpoly, epoly: the DP5
 * step and error polynomials (7 each).
 *
 * Returns the number of steps done; a step that needs the stage-by-stage fallback ends
 * the call before it. *err_out: the largest error estimate of the steps done (m);
 * *located_out: how many of them were located. -1: sizes beyond this build's limits.
 */
int psmeid_fallback(int k, int nc, int count, int n_closed, int locate, double h, double margin,
                    double rounding, const double *aa, const double *single, const double *ga,
                    const double *d, const double *gpoly, const double *epoly, double *y,
                    double *err_out, int *located_out)
{
    const int ng = NS * nc;
    const int rs = ng + 4 + k;
    double r[3 * MAX_K + 2 * NS + 4];
    double worst = 0.0;
    int step, n_located = 0, c, i;
    *err_out = 0.0;
    *located_out = 0;
    if (k < 3 || k > MAX_K || nc < 1 || nc > 2)
        return -1;
    for (step = 0; step < count; ++step) {
        double gw, gd, e = -1.0;
        y[k - 1] = step < n_closed ? 1.0 : 0.0;
        gw = dotk(k, ga, y);
        gd = nc > 1 ? dotk(k, ga + k, y) : 1.0;
        if (fabs(gw) > margin && !(nc > 1 && fabs(gd) <= margin)) {
            const int w = gw < 0.0, dm = nc > 1 && gd < 0.0;
            const double *S = single + (size_t)(2 * w + dm) * (size_t)rs * (size_t)k;
            double gmin;
            matvec(rs, k, S, y, r);
            gmin = r[0];
            for (i = 1; i < ng; ++i)
                if (r[i] < gmin || r[i] != r[i])
                    gmin = r[i];
            if (gmin > margin) {
                e = 0.0;
                for (i = ng; i < ng + 4; ++i)
                    if (fabs(r[i]) > e)
                        e = fabs(r[i]);
                for (c = 0; c < k; ++c)
                    y[c] = r[ng + 4 + c];
            }
        }
        if (e < 0.0) {
            double err4[4];
            if (!locate || !located(k, nc, h, margin, rounding, aa, ga, d, gpoly, epoly, y, err4))
                break;
            e = err4[0];
            for (i = 1; i < 4; ++i)
                if (err4[i] > e)
                    e = err4[i];
            ++n_located;
        }
        if (e > worst)
            worst = e;
    }
    *err_out = worst;
    *located_out = n_located;
    return step;
}
