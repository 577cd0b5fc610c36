/*
 * psmeid_ros: the plant's steady-state sample map in C (the segment path of
 * psmeid_ros/model/segments.py, one sample after the other).
 *
 * Between contact changes one output sample of the plant (m fixed DP5 steps) is an
 * affine map on the augmented state y = [s; 1; f] (s the state, SI; 1 the affine part;
 * f = 1 while the pre-strained spring's switch holds). For one contact configuration the
 * caller (Python) precomputes, per sample, the rows applied to the sample's start state y:
 *
 *   rows [0, k)                    Q: the state one sample later
 *   rows [k, k + nc)               the signed contact gaps at y (positive: the assumed
 *                                  configuration holds), m
 *   rows [k + nc, k + nc + ne)     the m steps' embedded error estimates of (tip
 *                                  displacement, x, y, z), m
 *   rows [k + nc + ne, ... + 7)    the 7 outputs at the end state (SI, see OUTPUT_FIELDS)
 *
 * stored column-major (column c at Mt + c * R), so the product is a sum of scaled
 * columns: every row accumulates its terms in the same order (c = 0 .. k - 1) whatever
 * vector width the compiler picks, and the numbers are the same on every x86-64 build
 * (no FMA contraction: -ffp-contract=off).
 *
 * Certificate (as in the Python Segment): the sample keeps its contact configuration
 * through every DP5 stage when each signed gap exceeds bound_i . |y| + margin; where that
 * conservative bound fails, the exact signed gaps of every stage (gapsT) decide. A
 * sample that is not certified ends the call: the caller takes it on its per-sample path.
 *
 * Pure C99, no allocation, no library calls.
 */
#include <stddef.h>

#define N_OUT 7

/* Largest augmented state this kernel takes (the caller checks). */
#define MAX_K 512
#define MAX_R (3 * MAX_K + 64)

int psmeid_segment_max_k(void) { return MAX_K; }

static double absd(double v) { return v < 0.0 ? -v : v; }

/*
 * r = M y for M stored column-major (R x k, column c at Mt + c * R). Rows go in blocks
 * of BLOCK whose sums stay in registers; each row still sums its terms in the order
 * c = 0 .. k - 1, the same order as the plain loop, so blocking changes no bit.
 */
#define BLOCK 8
static void matvec(int k, int R, const double *Mt, const double *y, double *r)
{
    int i0, c, i;
    for (i0 = 0; i0 + BLOCK <= R; i0 += BLOCK) {
        double acc[BLOCK] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
        const double *col = Mt + i0;
        for (c = 0; c < k; ++c, col += R) {
            const double v = y[c];
            for (i = 0; i < BLOCK; ++i)
                acc[i] += col[i] * v;
        }
        for (i = 0; i < BLOCK; ++i)
            r[i0 + i] = acc[i];
    }
    for (i = i0; i < R; ++i) {
        double a = 0.0;
        const double *col = Mt + i;
        for (c = 0; c < k; ++c, col += R)
            a += *col * y[c];
        r[i] = a;
    }
}

/*
 * Integrate up to `count` samples from y, stopping at the first one not certified.
 *
 * Returns the number of samples done (0 .. count); y holds the last state reached.
 * states: count x k (row-major), outs: count x 7, errs: count (max |error estimate|).
 * Returns -1 when k or R exceed this build's limits.
 */
int psmeid_segment(int k, int R, const double *Mt, int nc, int ne, const double *bound,
                   int ng, const double *gapsT, double margin, int count, double *y,
                   double *states, double *outs, double *errs)
{
    double r[MAX_R];
    double ay[MAX_K];
    int j, c, i;
    if (k <= 0 || k > MAX_K || R > MAX_R || R < k + nc + ne + N_OUT)
        return -1;
    for (j = 0; j < count; ++j) {
        int ok = 1;
        double e = 0.0;
        matvec(k, R, Mt, y, r);
        for (c = 0; c < k; ++c)
            ay[c] = absd(y[c]);
        for (i = 0; i < nc && ok; ++i) {
            double b = 0.0;
            const double *row = bound + (size_t)i * (size_t)k;
            for (c = 0; c < k; ++c)
                b += row[c] * ay[c];
            /* written so that a NaN fails the test */
            if (!(r[k + i] - b > margin))
                ok = 0;
        }
        if (!ok) {
            /* the exact stage gaps: min over ng rows > margin */
            double g[MAX_R];
            int l, n_left = ng;
            ok = 1;
            while (n_left > 0 && ok) {
                int chunk = n_left < MAX_R ? n_left : MAX_R;
                int base = ng - n_left;
                for (l = 0; l < chunk; ++l)
                    g[l] = 0.0;
                for (c = 0; c < k; ++c) {
                    const double v = y[c];
                    const double *col = gapsT + (size_t)c * (size_t)ng + (size_t)base;
                    for (l = 0; l < chunk; ++l)
                        g[l] += col[l] * v;
                }
                for (l = 0; l < chunk; ++l)
                    if (!(g[l] > margin)) {
                        ok = 0;
                        break;
                    }
                n_left -= chunk;
            }
            if (!ok)
                return j;
        }
        for (i = k + nc; i < k + nc + ne; ++i) {
            double a = absd(r[i]);
            if (a > e || a != a)
                e = a;
        }
        errs[j] = e;
        for (i = 0; i < N_OUT; ++i)
            outs[(size_t)j * N_OUT + (size_t)i] = r[k + nc + ne + i];
        for (c = 0; c < k; ++c) {
            y[c] = r[c];
            states[(size_t)j * (size_t)k + (size_t)c] = r[c];
        }
    }
    return count;
}
