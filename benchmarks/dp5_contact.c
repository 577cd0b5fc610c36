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
