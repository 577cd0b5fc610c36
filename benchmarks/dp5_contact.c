/*
 * The compiled peer of psmeid_ros' fixed-step DP5: the same Dormand-Prince 5(4) step,
 * stage by stage, on the same piecewise-affine contact model (ds/dt = A_c s + b_c + f sw,
 * the contact configuration c chosen from each stage's own gaps, contact while gap <= 0,
 * exactly as Plant.rhs). Matrices come from psmeid_ros.model.plant.Plant.affine, so the
 * model is the library's; only the loop is compiled. Built by benchmarks/run.py with
 * gcc -O2 and called through ctypes.
 *
 * Per output sample of m steps it records the 7 SampleOutput values (rows of the
 * configuration the state is in) and the max embedded error estimate, as the library does.
 */
#include <math.h>
#include <string.h>

#define NST 7
#define MAXN 64

static const double A_[NST][NST] = {
    {0, 0, 0, 0, 0, 0, 0},
    {1.0 / 5, 0, 0, 0, 0, 0, 0},
    {3.0 / 40, 9.0 / 40, 0, 0, 0, 0, 0},
    {44.0 / 45, -56.0 / 15, 32.0 / 9, 0, 0, 0, 0},
    {19372.0 / 6561, -25360.0 / 2187, 64448.0 / 6561, -212.0 / 729, 0, 0, 0},
    {9017.0 / 3168, -355.0 / 33, 46732.0 / 5247, 49.0 / 176, -5103.0 / 18656, 0, 0},
    {35.0 / 384, 0, 500.0 / 1113, 125.0 / 192, -2187.0 / 6784, 11.0 / 84, 0},
};
/* 5th-order minus embedded 4th-order weights */
static const double E_[NST] = {
    35.0 / 384 - 5179.0 / 57600,      0,
    500.0 / 1113 - 7571.0 / 16695,    125.0 / 192 - 393.0 / 640,
    -2187.0 / 6784 + 92097.0 / 339200, 11.0 / 84 - 187.0 / 2100,
    -1.0 / 40,
};

static int config(int n, const double *G, const double *g0, int has_damper, const double *y)
{
    double gw = g0[0], gd = g0[1];
    for (int i = 0; i < n; i++) {
        gw += G[i] * y[i];
        gd += G[n + i] * y[i];
    }
    return 2 * (gw <= 0.0) + (has_damper && gd <= 0.0);
}

static void outputs_at(int n, const double *out_W, const double *out_w, int c, const double *y,
                       double *dst)
{
    for (int r = 0; r < 7; r++) {
        double v = out_w[c * 7 + r];
        const double *row = out_W + ((size_t)c * 7 + r) * n;
        for (int i = 0; i < n; i++) v += row[i] * y[i];
        dst[r] = v;
    }
}

/* Returns 0, or -1 when n is too large. */
int dp5_run(int n, int nsteps, int m, double h, long release_step, int psmeid,
            const double *A, const double *b, const double *sw, const double *G,
            const double *g0, int has_damper, const double *Dr, const double *out_W,
            const double *out_w, double *y, double *outputs, double *errors)
{
    double K[NST][MAXN], Y[MAXN];
    if (n > MAXN) return -1;
    outputs_at(n, out_W, out_w, config(n, G, g0, has_damper, y), y, outputs);
    errors[0] = 0.0;
    double emax = 0.0;
    for (int step = 0; step < nsteps; step++) {
        int closed = psmeid && (release_step < 0 || step < release_step);
        for (int j = 0; j < NST; j++) {
            for (int i = 0; i < n; i++) {
                double acc = 0.0;
                for (int l = 0; l < j; l++) acc += A_[j][l] * K[l][i];
                Y[i] = y[i] + h * acc;
            }
            int c = config(n, G, g0, has_damper, Y);
            const double *Ac = A + (size_t)c * n * n;
            for (int i = 0; i < n; i++) {
                double v = b[c * n + i] + (closed ? sw[i] : 0.0);
                const double *row = Ac + (size_t)i * n;
                for (int l = 0; l < n; l++) v += row[l] * Y[l];
                K[j][i] = v;
            }
        }
        memcpy(y, Y, sizeof(double) * n); /* FSAL: stage 6 is the 5th-order solution */
        for (int r = 0; r < 4; r++) {
            double e = 0.0;
            for (int i = 0; i < n; i++) {
                double ei = 0.0;
                for (int j = 0; j < NST; j++) ei += E_[j] * K[j][i];
                e += Dr[r * n + i] * h * ei;
            }
            if (fabs(e) > emax) emax = fabs(e);
        }
        if ((step + 1) % m == 0) {
            int k = (step + 1) / m;
            outputs_at(n, out_W, out_w, config(n, G, g0, has_damper, y), y, outputs + 7 * k);
            errors[k] = emax;
            emax = 0.0;
        }
    }
    return 0;
}

/*
 * The same DP5 step with a hand-written right-hand side: Plant.rhs's formula term by term
 * (diagonal modal oscillators, the two contact forces as scalars, the spring, the switch)
 * instead of a dense matrix product: what a C programmer would write for this model.
 * Parameters, in order, in P[]: k_cw c_cw m_w k_w c_w wave_gap k_cd c_cd m_c m_d k_d c_d
 * k_ps x_ps f_hold f_g g_damper wave_contact has_damper.
 */
enum { KCW, CCW, MW, KW, CW, WGAP, KCD, CCD, MC, MD, KD, CD, KPS, XPS, FHOLD, FG, GD, WAVE, DAMP };

static void rhs(int n, const double *P, const double *w2, const double *zw2, const double *phw,
                const double *phd, const double *phg, int closed, const double *s, double *ds)
{
    const double *q = s, *qd = s + n;
    int x = 2 * n, y = 2 * n + 2, z = 2 * n + 4;
    double uw = 0, vw = 0, ud = 0, vd = 0;
    for (int i = 0; i < n; i++) {
        uw += phw[i] * q[i];
        vw += phw[i] * qd[i];
        ud += phd[i] * q[i];
        vd += phd[i] * qd[i];
    }
    double gw = uw - s[x];
    double fw = (P[WAVE] != 0.0 && gw <= 0.0) ? P[KCW] * gw + P[CCW] * (vw - s[x + 1]) : 0.0;
    double fd = 0.0, fps = 0.0, ft = 0.0;
    if (P[DAMP] != 0.0) {
        double gd = s[y] - ud;
        fd = gd <= 0.0 ? P[KCD] * gd + P[CCD] * (s[y + 1] - vd) : 0.0;
        fps = P[KPS] * (s[z] - s[y] - P[XPS]);
        ft = closed ? P[FHOLD] : 0.0;
    }
    for (int i = 0; i < n; i++) {
        ds[i] = qd[i];
        ds[n + i] = -zw2[i] * qd[i] - w2[i] * q[i] + phd[i] * fd - phw[i] * fw - phg[i] * P[FG];
    }
    ds[x] = s[x + 1];
    ds[x + 1] = (-P[CW] * s[x + 1] - P[KW] * (s[x] + P[WGAP]) + fw) / P[MW];
    if (P[DAMP] != 0.0) {
        ds[y] = s[y + 1];
        ds[y + 1] = (-fd + fps + ft) / P[MC] - P[GD];
        ds[z] = s[z + 1];
        ds[z + 1] = (-P[CD] * s[z + 1] - P[KD] * s[z] - fps - ft) / P[MD] - P[GD];
    } else {
        ds[y] = ds[y + 1] = ds[z] = ds[z + 1] = 0.0;
    }
}

/* Tip outputs (displacement, velocity, acceleration, wave compression) per sample and the
 * max embedded error estimate of (tip displacement, x, y, z) over each sample's steps. */
int dp5_run_structured(int n, int nsteps, int m, double h, long release_step, int psmeid,
                       const double *P, const double *w2, const double *zw2, const double *phw,
                       const double *phd, const double *phg, const double *phtip, double *s,
                       double *outputs, double *errors)
{
    int N = 2 * n + 6;
    double K[NST][MAXN], Y[MAXN], ds[MAXN], e[MAXN];
    double emax = 0.0;
    if (N > MAXN) return -1;
    errors[0] = 0.0;
    for (int step = 0; step <= nsteps; step++) {
        int closed = psmeid && (release_step < 0 || step < release_step);
        if (step % m == 0) { /* record the sample at the start of this step */
            double *o = outputs + 4 * (step / m);
            rhs(n, P, w2, zw2, phw, phd, phg, closed, s, ds);
            double u = 0, v = 0, a = 0, uw = 0, vw = 0;
            for (int i = 0; i < n; i++) {
                u += phtip[i] * s[i];
                v += phtip[i] * s[n + i];
                a += phtip[i] * ds[n + i];
                uw += phw[i] * s[i];
                vw += phw[i] * s[n + i];
            }
            double gw = uw - s[2 * n];
            o[0] = u;
            o[1] = v;
            o[2] = a;
            o[3] = (P[WAVE] != 0.0 && gw <= 0.0) ? -(P[KCW] * gw + P[CCW] * (vw - s[2 * n + 1]))
                                                 : 0.0;
        }
        if (step == nsteps) break;
        for (int j = 0; j < NST; j++) {
            for (int i = 0; i < N; i++) {
                double acc = 0.0;
                for (int l = 0; l < j; l++) acc += A_[j][l] * K[l][i];
                Y[i] = s[i] + h * acc;
            }
            rhs(n, P, w2, zw2, phw, phd, phg, closed, Y, K[j]);
        }
        memcpy(s, Y, sizeof(double) * N);
        for (int i = 0; i < N; i++) {
            double acc = 0.0;
            for (int j = 0; j < NST; j++) acc += E_[j] * K[j][i];
            e[i] = h * acc;
        }
        double et = 0.0;
        for (int i = 0; i < n; i++) et += phtip[i] * e[i];
        double cand[4] = {fabs(et), fabs(e[2 * n]), fabs(e[2 * n + 2]), fabs(e[2 * n + 4])};
        for (int r = 0; r < 4; r++)
            if (cand[r] > emax) emax = cand[r];
        if ((step + 1) % m == 0) {
            errors[(step + 1) / m] = emax;
            emax = 0.0;
        }
    }
    return 0;
}
