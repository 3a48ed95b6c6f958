/*
 * Primal-dual interior-point solver for slot-structured convex QCQPs (uavbc_ros).
 *
 * The trajectory and joint SCA steps (trajectory_step.py, joint_step.py) are convex
 * quadratically constrained programs whose variables come in slots n = 0..N (k per slot)
 * and whose constraints couple at most two neighbouring slots:
 *
 *   min   sum_n 1/2 x_n' P_n x_n + c_n' x_n
 *   s.t.  sum_{t<2} (d_nit' x_n + e_nit)^2 + a_ni' x_n + f_ni' x_{n-1} + b_ni <= 0
 *                                                          (per slot, i < m; f_0i unused)
 *         (x_{n+1}[ix] - x_n[ix])^2 + (x_{n+1}[iy] - x_n[iy])^2 <= step2   (speed, eq. 1)
 *         ee_n' x_n + ef_n' x_{n-1} = eh_n      (has_eq: one row per slot, an energy state)
 *         x_n[i] = its start value where fixed[n, i]          (end points, eq. 2)
 *
 * Method: infeasible-start primal-dual interior point with slacks (g(x) + s = 0, s, lam > 0)
 * and Mehrotra's predictor-corrector.  The Newton system, reduced to (dx, dy), is block
 * tridiagonal with blocks [x_n, y_n] of size k + 1 and quasi-definite, so it is factorised
 * by a block LDL' recursion over the slots without pivoting: O(N k^3) per iteration
 * instead of a general sparse factorisation.  The couplings between neighbouring blocks
 * only involve the speed variables and the energy state, which the recursion exploits.
 *
 * Plain C99, no Python API: loaded with ctypes (uavbc_ros/core/slot_ipm.py).
 */

#ifdef SLOT_IPM_PYTHON_MODULE
/* Built by setup.py as an (empty) extension module so that it is importable like any other
 * module of the package; the solver itself is called through ctypes. */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
static struct PyModuleDef slot_ipm_module = {
    PyModuleDef_HEAD_INIT, "_slot_ipm",
    "Compiled slot-structured QCQP solver; called through ctypes by uavbc_ros.core.slot_ipm.",
    -1, NULL, NULL, NULL, NULL, NULL};
PyMODINIT_FUNC PyInit__slot_ipm(void) { return PyModule_Create(&slot_ipm_module); }
#endif

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* the hot functions are inlined into solver bodies specialised for the block sizes of the
 * trajectory and joint steps (slot_qcqp_solve), so their loops have constant trip counts;
 * the operations and their order are those of the generic body (same results) */
#define HOT static inline __attribute__((always_inline))

/* fmin / fmax for a first argument that is never NaN (a NaN second argument leaves it), as
 * compare-and-select instead of the library calls that -O3 emits for fmin / fmax */
#define MIN_OF(a, v) ((v) < (a) ? (v) : (a))
#define MAX_OF(a, v) ((v) > (a) ? (v) : (a))

#define MAXB 12
#define MAXC 16
/* relative residual accepted when the tight tolerances cannot be met ("almost solved") */
#define ALMOST 1e-6
/* regularisation of the KKT factorisation (as Clarabel's defaults): a static shift of the
 * diagonal, and pivots below PIVOT_EPS in magnitude replaced by PIVOT_DELTA with the sign
 * of their part; iterative refinement against the unshifted matrix recovers the accuracy */
#define STATIC_REG 1e-8
#define PIVOT_EPS 1e-13
#define PIVOT_DELTA 2e-7
#define REFINE_STEPS 5
#define REFINE_TOL 1e-12
#define REFINE_BELOW_MU 1e-4
/* iterations without a better iterate after which the solve stops, once the best iterate
 * is within STALL_BELOW (earlier, residuals may rise for a while); the best iterate is
 * returned if it meets ALMOST, else the solve failed (the caller falls back to Clarabel):
 * the residuals of the reduced Newton systems have a floor of about lam / s times the
 * machine precision, which constraints active to round-off can lift above the tolerance */
#define STALL_ITERATIONS 3
#define STALL_BELOW 1e-3

/* Dense LDL' of the symmetric b x b matrix a (row-major, lower part used), in place:
 * unit lower L below the diagonal, 1 / D on the diagonal.  The first nx pivots must be
 * positive and the rest negative (quasi-definite).  A pivot of the wrong sign or below
 * PIVOT_EPS lost its digits to cancellation (constraints active to round-off make entries
 * of 1e13 whose differences are O(1)); it is replaced by the magnitude of the block's own
 * diagonal entry ``diag[j]`` (at least PIVOT_DELTA): a too stiff pivot damps the step in
 * that direction, where a tiny one would blow up the Schur complements of later slots. */
HOT void ldl_factor(double *a, int b, int nx, const double *diag)
{
    double dd[MAXB];
    for (int j = 0; j < b; j++) {
        double d = a[j * b + j];
        for (int p = 0; p < j; p++)
            d -= a[j * b + p] * a[j * b + p] * dd[p];
        /* (the repair value only when a pivot needs it: fmax is a library call) */
        if (j < nx) {
            if (d < PIVOT_EPS) d = fmax(fabs(diag[j]), PIVOT_DELTA);
        } else {
            if (d > -PIVOT_EPS) d = -fmax(fabs(diag[j]), PIVOT_DELTA);
        }
        double dinv = 1.0 / d;
        dd[j] = d;
        a[j * b + j] = dinv;
        /* w[p] = L[j, p] d_p, so that the row updates are plain dot products */
        double wj[MAXB];
        for (int p = 0; p < j; p++)
            wj[p] = a[j * b + p] * dd[p];
        for (int i = j + 1; i < b; i++) {
            double v = a[i * b + j];
            const double *ai = a + i * b;
            for (int p = 0; p < j; p++)
                v -= ai[p] * wj[p];
            a[i * b + j] = v * dinv;
        }
    }
}

/* Solve (L D L') x = r in place with the factor of ldl_factor, where r[i] = 0 for i < j0:
 * the forward substitution skips those leading zeros, whose terms are exact zeros (j0 = 0
 * is the plain solve; the recursion solves for unit vectors e_j0). */
HOT void ldl_solve_from(const double *f, int b, int j0, double *r)
{
    for (int i = j0 + 1; i < b; i++)
        for (int p = j0; p < i; p++)
            r[i] -= f[i * b + p] * r[p];
    for (int i = 0; i < b; i++)
        r[i] *= f[i * b + i];
    for (int i = b - 1; i >= 0; i--)
        for (int p = i + 1; p < b; p++)
            r[i] -= f[p * b + i] * r[p];
}

/* Solve (L D L') x = r in place with the factor of ldl_factor. */
HOT void ldl_solve(const double *f, int b, double *r)
{
    ldl_solve_from(f, b, 0, r);
}

typedef struct {
    int n1, b, ncpl, nrow;
    int cpl[MAXB];
    int row[MAXB];    /* the rows of block n that the couplings can reach (others are 0) */
    double *S;    /* n1 * b * b: factors of the Schur complements */
    double *B;    /* n1 * b * b: coupling blocks K[n, n-1] (rows of n, cols of n-1) */
    double *M;    /* n1 * b * ncpl: S_n^-1 restricted to the columns cpl (back substitution) */
} kkt_t;

/* Factorise the block tridiagonal K in place: K->S holds the diagonal blocks on entry and
 * the LDL' factors of the Schur complements S_n = D_n - B_n S_{n-1}^-1 B_n' on return; only
 * the columns cpl of block n-1 couple into block n. */
HOT void kkt_factor(kkt_t *K, int b, int nx, const double *D, int nc, int nrow)
{
    double X[MAXB * MAXB], Z[MAXB * MAXB], col[MAXB];
    for (int n = 0; n < K->n1; n++) {
        double *S = K->S + (size_t)n * b * b;
        if (n > 0) {
            const double *Sp = K->S + (size_t)(n - 1) * b * b;
            const double *Bn = K->B + (size_t)n * b * b;
            for (int c = 0; c < nc; c++) {
                memset(col, 0, sizeof(double) * b);
                col[K->cpl[c]] = 1.0;
                ldl_solve_from(Sp, b, K->cpl[c], col);
                for (int r = 0; r < nc; r++)
                    Z[r * nc + c] = col[K->cpl[r]];
                double *Mp = K->M + (size_t)(n - 1) * b * nc;
                for (int i = 0; i < b; i++)
                    Mp[i * nc + c] = col[i];
            }
            /* rows of B_n outside K->row are zero: their terms are exact zeros */
            for (int ii = 0; ii < nrow; ii++) {
                int i = K->row[ii];
                for (int c = 0; c < nc; c++) {
                    double v = 0.0;
                    for (int r = 0; r < nc; r++)
                        v += Bn[i * b + K->cpl[r]] * Z[r * nc + c];
                    X[i * nc + c] = v;
                }
            }
            for (int ii = 0; ii < nrow; ii++) {
                int i = K->row[ii];
                for (int jj = 0; jj < nrow; jj++) {
                    int j = K->row[jj];
                    if (j > i) continue;
                    double v = 0.0;
                    for (int c = 0; c < nc; c++)
                        v += X[i * nc + c] * Bn[j * b + K->cpl[c]];
                    S[i * b + j] -= v;
                }
            }
        }
        double diag[MAXB];
        for (int i = 0; i < b; i++)
            diag[i] = D[(size_t)n * b * b + i * b + i];
        ldl_factor(S, b, nx, diag);
    }
}

/* Solve K x = r (r: n1 * b, overwritten by x); w is workspace of n1 * b. */
HOT void kkt_solve(const kkt_t *K, int b, double *r, double *w, int nc, int nrow)
{
    /* forward: z_n = r_n - B_n (S_{n-1}^-1 z_{n-1}); w_n = S_n^-1 z_n */
    for (int n = 0; n < K->n1; n++) {
        double *rn = r + (size_t)n * b;
        if (n > 0) {
            const double *Bn = K->B + (size_t)n * b * b;
            const double *wp = w + (size_t)(n - 1) * b;
            for (int ii = 0; ii < nrow; ii++) {
                int i = K->row[ii];
                double v = 0.0;
                for (int c = 0; c < nc; c++)
                    v += Bn[i * b + K->cpl[c]] * wp[K->cpl[c]];
                rn[i] -= v;
            }
        }
        double *wn = w + (size_t)n * b;
        memcpy(wn, rn, sizeof(double) * b);
        ldl_solve(K->S + (size_t)n * b * b, b, wn);
    }
    /* backward: x_N = w_N; x_n = w_n - S_n^-1 (B_{n+1}' x_{n+1}) */
    memcpy(r + (size_t)(K->n1 - 1) * b, w + (size_t)(K->n1 - 1) * b, sizeof(double) * b);
    for (int n = K->n1 - 2; n >= 0; n--) {
        const double *Bq = K->B + (size_t)(n + 1) * b * b;
        const double *xq = r + (size_t)(n + 1) * b;
        double u[MAXB];
        for (int c = 0; c < nc; c++) {
            double v = 0.0;
            for (int ii = 0; ii < nrow; ii++)
                v += Bq[K->row[ii] * b + K->cpl[c]] * xq[K->row[ii]];
            u[c] = v;
        }
        /* S_n^-1 (E u) = M_n u: the columns cpl of S_n^-1, kept by kkt_factor */
        const double *Mn = K->M + (size_t)n * b * nc;
        double *xn = r + (size_t)n * b;
        const double *wn = w + (size_t)n * b;
        for (int i = 0; i < b; i++) {
            double v = 0.0;
            for (int c = 0; c < nc; c++)
                v += Mn[i * nc + c] * u[c];
            xn[i] = wn[i] - v;
        }
    }
}

/* out = K v for the block tridiagonal K with diagonal blocks D (both triangles stored)
 * and couplings B (block n's rows, block n-1's columns, nonzero only in the columns
 * K->cpl). */
HOT void kkt_matvec(const kkt_t *K, int b, const double *D, const double *v, double *out,
                    int nc, int nrow)
{
    int n1 = K->n1;
    const double *B = K->B;
    for (int n = 0; n < n1; n++) {
        const double *Dn = D + (size_t)n * b * b, *vn = v + (size_t)n * b;
        double *on = out + (size_t)n * b;
        for (int i = 0; i < b; i++) {
            double acc = 0.0;
            for (int p = 0; p < b; p++)
                acc += Dn[i * b + p] * vn[p];
            on[i] = acc;
        }
        if (n > 0) {
            const double *Bn = B + (size_t)n * b * b, *vp = v + (size_t)(n - 1) * b;
            for (int ii = 0; ii < nrow; ii++) {
                int i = K->row[ii];
                double acc = 0.0;
                for (int c = 0; c < nc; c++)
                    acc += Bn[i * b + K->cpl[c]] * vp[K->cpl[c]];
                on[i] += acc;
            }
        }
        if (n + 1 < n1) {
            const double *Bq = B + (size_t)(n + 1) * b * b, *vq = v + (size_t)(n + 1) * b;
            for (int c = 0; c < nc; c++) {
                int p = K->cpl[c];
                double acc = 0.0;
                for (int ii = 0; ii < nrow; ii++)
                    acc += Bq[K->row[ii] * b + p] * vq[K->row[ii]];
                on[p] += acc;
            }
        }
    }
}

/* Call a kkt_* function with the coupling sizes (K.ncpl, K.nrow) as constants for the
 * patterns of the joint step (3 coupling columns, 5 rows) and the trajectory step (3, 3),
 * so that its loops have constant trip counts once inlined (the same operations). */
#define KKT_CALL(FN, ...)                                                              \
    do {                                                                               \
        if (K.ncpl == 3 && K.nrow == 5) FN(__VA_ARGS__, 3, 5);                         \
        else if (K.ncpl == 3 && K.nrow == 3) FN(__VA_ARGS__, 3, 3);                    \
        else FN(__VA_ARGS__, K.ncpl, K.nrow);                                          \
    } while (0)

/*
 * Solve the problem described above.  Arrays are C-contiguous, row-major:
 *   P (n1, k, k), c (n1, k), qd (n1, m, 2, k), qe (n1, m, 2), qa (n1, m, k), qb (n1, m),
 *   active (n1, m), ee (n1, k), ef (n1, k), eh (n1), fixed (n1, k);
 *   x (n1, k) holds the start point on entry (fixed entries are kept) and the solution on
 *   return.  info[0] = iterations, info[1] = primal residual, info[2] = dual residual,
 *   info[3] = mean complementarity, info[4] = objective.
 *   warm_lam (ncon = n1 m + speed constraints, or NULL): multipliers of a similar program
 *   (the previous SCA step of the same run) to start from, with complementarity about
 *   warm_mu (see the start below); out_lam (ncon, or NULL) receives the final ones.
 * Returns 0 when solved to the tolerances, 4 when only the reduced tolerance ALMOST was met
 * (the best iterate is returned), 1 at the iteration limit, 2 on a numerical failure
 * (non-finite values), 3 on bad sizes or no memory.  Residuals are relative: primal to
 * 1 + the largest constant of a constraint, dual to 1 + the largest |c|, the gap
 * s' lam to max(1, |objective|).
 */
HOT int solve_body(int n1, int k, int m, int has_eq, int ix, int iy, double step2,
                    const double *P, const double *c, const double *qd, const double *qe,
                    const double *qa, const double *qb, const double *qf,
                    const unsigned char *active,
                    const double *ee, const double *ef, const double *eh,
                    const unsigned char *fixed, double *x, int max_iter, double tol_feas,
                    double tol_gap, int verbose, double *info, const double *warm_lam,
                    double warm_mu, double *out_lam)
{
    int b = k + (has_eq ? 1 : 0);
    if (n1 < 1 || k < 1 || k + 1 > MAXB || m < 0 || m > MAXC || b > MAXB)
        return 3;
    int nsp = (step2 >= 0.0 && n1 > 1) ? n1 - 1 : 0;   /* speed constraints */
    int ncon = n1 * m + nsp;
    size_t nb = (size_t)n1 * b;
    /* workspace */
    double *s = malloc(sizeof(double) * ncon), *lam = malloc(sizeof(double) * ncon);
    double *g = malloc(sizeof(double) * ncon), *grad = malloc(sizeof(double) * (size_t)ncon * 4);
    double *gfull = malloc(sizeof(double) * (size_t)n1 * m * k);
    double *ds = malloc(sizeof(double) * ncon), *dl = malloc(sizeof(double) * ncon);
    double *dsa = malloc(sizeof(double) * ncon), *dla = malloc(sizeof(double) * ncon);
    double *rc = malloc(sizeof(double) * ncon);
    double *y = calloc(n1, sizeof(double));
    double *rd = malloc(sizeof(double) * (size_t)n1 * k), *re = malloc(sizeof(double) * n1);
    double *rhs = malloc(sizeof(double) * nb), *sol = malloc(sizeof(double) * nb);
    double *w = malloc(sizeof(double) * nb);
    double *D = malloc(sizeof(double) * nb * b), *Bk = malloc(sizeof(double) * nb * b);
    double *S0 = malloc(sizeof(double) * nb * b), *res = malloc(sizeof(double) * nb);
    double *xbest = malloc(sizeof(double) * (size_t)n1 * k);
    double *Mc = malloc(sizeof(double) * nb * MAXB);
    int status = 3;
    if (!s || !lam || !g || !grad || !gfull || !ds || !dl || !dsa || !dla || !rc || !y ||
        !rd || !re || !rhs || !sol || !w || !D || !Bk || !S0 || !xbest || !res || !Mc)
        goto done;

    kkt_t K;
    K.n1 = n1;
    K.b = b;
    K.S = S0;
    K.B = Bk;
    K.M = Mc;
    int nact = nsp;
    for (int n = 0; n < n1 * m; n++)
        nact += active[n] ? 1 : 0;
    if (nact == 0)
        nact = 1;
    /* structural nonzeros of each per-slot constraint (union over the slots) and of P */
    int nzc[MAXC][MAXB], nnzc[MAXC], nzd[MAXC][2][MAXB], nnzd[MAXC][2];
    int nzp[MAXB * MAXB][2], nnzp = 0;
    for (int i = 0; i < m; i++) {
        nnzc[i] = nnzd[i][0] = nnzd[i][1] = 0;
        for (int p = 0; p < k; p++) {
            int in_a = 0, in_d[2] = {0, 0};
            for (int n = 0; n < n1; n++) {
                size_t j = (size_t)n * m + i;
                in_a |= qa[j * k + p] != 0.0;
                for (int t = 0; t < 2; t++)
                    in_d[t] |= qd[(j * 2 + t) * k + p] != 0.0;
            }
            for (int t = 0; t < 2; t++)
                if (in_d[t]) nzd[i][t][nnzd[i][t]++] = p;
            if (in_a || in_d[0] || in_d[1]) nzc[i][nnzc[i]++] = p;
        }
    }
    for (int a_ = 0; a_ < k; a_++)
        for (int p = 0; p < k; p++) {
            int nz = 0;
            for (int n = 0; n < n1 && !nz; n++)
                nz = P[(size_t)n * k * k + a_ * k + p] != 0.0;
            if (nz) { nzp[nnzp][0] = a_; nzp[nnzp][1] = p; nnzp++; }
        }
    /* linear terms of the constraints in the previous slot's variables (qf, slots n >= 1;
     * NULL when there are none) */
    int nzf[MAXC][MAXB], nnzf[MAXC];
    for (int i = 0; i < m; i++) {
        nnzf[i] = 0;
        for (int p = 0; qf && p < k; p++)
            for (int n = 1; n < n1; n++)
                if (qf[((size_t)n * m + i) * k + p] != 0.0) {
                    nzf[i][nnzf[i]++] = p;
                    break;
                }
    }
    /* coupling columns of block n-1 in block n's rows: the speed variables, the variables
     * of x_{n-1} in the equality rows and in the constraints' terms qf */
    K.ncpl = 0;
    int in_cpl[MAXB] = {0};
    if (nsp) {
        K.cpl[K.ncpl++] = ix;
        K.cpl[K.ncpl++] = iy;
        in_cpl[ix] = in_cpl[iy] = 1;
    }
    if (has_eq)
        for (int i = 0; i < k; i++) {
            if (in_cpl[i])
                continue;
            for (int n = 1; n < n1; n++)
                if (ef[(size_t)n * k + i] != 0.0) {
                    K.cpl[K.ncpl++] = i;
                    in_cpl[i] = 1;
                    break;
                }
        }
    for (int i = 0; i < m; i++)
        for (int u = 0; u < nnzf[i]; u++)
            if (!in_cpl[nzf[i][u]]) {
                K.cpl[K.ncpl++] = nzf[i][u];
                in_cpl[nzf[i][u]] = 1;
            }
    /* rows of the coupling blocks, ascending: the speed variables, the equality row and
     * the variables of constraints with terms in the previous slot */
    int in_row[MAXB] = {0};
    if (nsp)
        in_row[ix] = in_row[iy] = 1;
    if (has_eq)
        in_row[k] = 1;
    for (int i = 0; i < m; i++)
        if (nnzf[i])
            for (int u = 0; u < nnzc[i]; u++)
                in_row[nzc[i][u]] = 1;
    K.nrow = 0;
    for (int i = 0; i < b; i++)
        if (in_row[i])
            K.row[K.nrow++] = i;
    memset(gfull, 0, sizeof(double) * (size_t)n1 * m * k);

    /* constraint values and gradients at x */
#define EVAL_CONSTRAINTS()                                                                \
    do {                                                                                  \
        for (int n = 0; n < n1; n++) {                                                    \
            const double *xn = x + (size_t)n * k;                                         \
            for (int i = 0; i < m; i++) {                                                 \
                size_t j = (size_t)n * m + i;                                             \
                double *gr = gfull + j * k;                                               \
                if (!active[j]) { g[j] = -1.0; continue; }                                \
                const double *a = qa + j * k;                                             \
                double v = qb[j];                                                         \
                for (int u = 0; u < nnzc[i]; u++) {                                       \
                    int p = nzc[i][u];                                                    \
                    v += a[p] * xn[p]; gr[p] = a[p];                                      \
                }                                                                         \
                if (n > 0)                                                                \
                    for (int u = 0; u < nnzf[i]; u++)                                     \
                        v += qf[j * k + nzf[i][u]] * xn[nzf[i][u] - k];                   \
                for (int t = 0; t < 2; t++) {                                             \
                    const double *d = qd + (j * 2 + t) * k;                               \
                    double lin = qe[j * 2 + t];                                           \
                    for (int u = 0; u < nnzd[i][t]; u++) lin += d[nzd[i][t][u]] * xn[nzd[i][t][u]]; \
                    v += lin * lin;                                                       \
                    for (int u = 0; u < nnzd[i][t]; u++) gr[nzd[i][t][u]] += 2.0 * lin * d[nzd[i][t][u]]; \
                }                                                                         \
                g[j] = v;                                                                 \
            }                                                                             \
        }                                                                                 \
        for (int n = 0; n < nsp; n++) {                                                   \
            size_t j = (size_t)n1 * m + n;                                                \
            double dx_ = x[(size_t)(n + 1) * k + ix] - x[(size_t)n * k + ix];             \
            double dy_ = x[(size_t)(n + 1) * k + iy] - x[(size_t)n * k + iy];             \
            g[j] = dx_ * dx_ + dy_ * dy_ - step2;                                         \
            grad[j * 4 + 0] = 2.0 * dx_;                                                  \
            grad[j * 4 + 1] = 2.0 * dy_;                                                  \
        }                                                                                 \
    } while (0)

    EVAL_CONSTRAINTS();
    for (int j = 0; j < ncon; j++) {
        int is_active = j >= n1 * m || active[j];
        s[j] = is_active ? fmax(-g[j], 1.0) : 1.0;
        lam[j] = is_active ? 1.0 / s[j] : 0.0;      /* s lam = 1: a centred start */
    }
    if (warm_lam) {
        /* warm start: the slacks of x (at least sqrt(mu)), the multipliers of the previous
         * program (at least mu / s), so that every pair has s lam >= mu.  Consecutive SCA
         * steps differ little: about 40 % fewer iterations than from s lam = 1
         * (docs/performance.md item 29) */
        double floor_s = sqrt(warm_mu);
        for (int j = 0; j < ncon; j++) {
            if (!(j >= n1 * m || active[j]))
                continue;
            s[j] = -g[j] > floor_s ? -g[j] : floor_s;
            double floor_l = warm_mu / s[j];
            lam[j] = warm_lam[j] > floor_l ? warm_lam[j] : floor_l;
        }
    }
    /* scales of the relative tolerances */
    double pscale = 1.0, dscale = 1.0;
    for (int j = 0; j < n1 * m; j++)
        if (active[j] && fabs(qb[j]) + 1.0 > pscale) pscale = fabs(qb[j]) + 1.0;
    for (int n = 0; n < n1; n++)
        if (fabs(eh[n]) + 1.0 > pscale) pscale = fabs(eh[n]) + 1.0;
    if (step2 + 1.0 > pscale) pscale = step2 + 1.0;
    for (size_t i = 0; i < (size_t)n1 * k; i++)
        if (fabs(c[i]) + 1.0 > dscale) dscale = fabs(c[i]) + 1.0;
    double best = INFINITY, binfo[4] = {0, 0, 0, 0};
    int since_best = 0;
    int iter;
    status = 1;
    double pres = 0, dres = 0, mu = 0, fobj = 0;
    for (iter = 0; iter <= max_iter; iter++) {
        /* residuals */
        fobj = 0.0;
        for (int n = 0; n < n1; n++) {
            const double *xn = x + (size_t)n * k, *Pn = P + (size_t)n * k * k;
            double *r = rd + (size_t)n * k;
            for (int i = 0; i < k; i++)
                r[i] = 0.0;
            for (int u = 0; u < nnzp; u++)
                r[nzp[u][0]] += Pn[nzp[u][0] * k + nzp[u][1]] * xn[nzp[u][1]];
            for (int i = 0; i < k; i++) {
                double ci = c[(size_t)n * k + i];
                fobj += (0.5 * r[i] + ci) * xn[i];
                r[i] += ci;
            }
            for (int i = 0; i < m; i++) {
                size_t j = (size_t)n * m + i;
                if (!active[j]) continue;
                const double *gr = gfull + j * k;
                for (int u = 0; u < nnzc[i]; u++)
                    r[nzc[i][u]] += lam[j] * gr[nzc[i][u]];
                if (n > 0)   /* r - k: the previous slot's entries */
                    for (int u = 0; u < nnzf[i]; u++)
                        r[nzf[i][u] - k] += lam[j] * qf[j * k + nzf[i][u]];
            }
            if (has_eq) {
                const double *e = ee + (size_t)n * k;
                for (int p = 0; p < k; p++)
                    r[p] += e[p] * y[n];
                if (n + 1 < n1) {
                    const double *f = ef + (size_t)(n + 1) * k;
                    for (int p = 0; p < k; p++)
                        r[p] += f[p] * y[n + 1];
                }
            }
        }
        for (int n = 0; n < nsp; n++) {
            size_t j = (size_t)n1 * m + n;
            double gx = grad[j * 4], gy = grad[j * 4 + 1];
            rd[(size_t)(n + 1) * k + ix] += lam[j] * gx;
            rd[(size_t)(n + 1) * k + iy] += lam[j] * gy;
            rd[(size_t)n * k + ix] -= lam[j] * gx;
            rd[(size_t)n * k + iy] -= lam[j] * gy;
        }
        dres = 0.0;
        for (size_t i = 0; i < (size_t)n1 * k; i++) {
            if (fixed[i]) { rd[i] = 0.0; continue; }
            if (fabs(rd[i]) > dres) dres = fabs(rd[i]);
        }
        pres = 0.0;
        double sl = 0.0;
        for (int j = 0; j < ncon; j++) {
            if (j < n1 * m && !active[j]) continue;
            double v = fabs(g[j] + s[j]);
            if (v > pres) pres = v;
            sl += s[j] * lam[j];
        }
        if (has_eq)
            for (int n = 0; n < n1; n++) {
                double v = -eh[n];
                for (int p = 0; p < k; p++) {
                    v += ee[(size_t)n * k + p] * x[(size_t)n * k + p];
                    if (n > 0) v += ef[(size_t)n * k + p] * x[(size_t)(n - 1) * k + p];
                }
                re[n] = v;
                if (fabs(v) > pres) pres = fabs(v);
            }
        mu = sl / nact;
        if (!isfinite(pres) || !isfinite(dres) || !isfinite(mu)) { status = 2; break; }
        double gscale = fmax(1.0, fabs(fobj));
        if (pres <= tol_feas * pscale && dres <= tol_feas * dscale && sl <= tol_gap * gscale) {
            status = 0;
            break;
        }
        /* keep the best iterate: interior-point steps can break down once the
         * complementarity reaches round-off, before the residuals meet tight tolerances */
        double merit = fmax(fmax(pres / pscale, dres / dscale), sl / gscale);
        if (merit < best) {
            best = merit;
            memcpy(xbest, x, sizeof(double) * (size_t)n1 * k);
            binfo[0] = pres; binfo[1] = dres; binfo[2] = mu; binfo[3] = fobj;
            since_best = 0;
        } else if (++since_best >= STALL_ITERATIONS && best <= STALL_BELOW) {
            break;
        }
        if (iter == max_iter) break;

        /* KKT blocks: D_n (diagonal) and B_n (n, n-1) */
        memset(D, 0, sizeof(double) * nb * b);
        memset(Bk, 0, sizeof(double) * nb * b);
        for (int n = 0; n < n1; n++) {
            double *Dn = D + (size_t)n * b * b;
            const double *Pn = P + (size_t)n * k * k;
            for (int u = 0; u < nnzp; u++)
                Dn[nzp[u][0] * b + nzp[u][1]] = Pn[nzp[u][0] * k + nzp[u][1]];
            for (int i = 0; i < m; i++) {
                size_t j = (size_t)n * m + i;
                if (!active[j]) continue;
                const double *gr = gfull + j * k;
                double sig = lam[j] / s[j];
                for (int u = 0; u < nnzc[i]; u++) {
                    int a_ = nzc[i][u];
                    double ga = sig * gr[a_];
                    for (int w_ = 0; w_ < nnzc[i]; w_++)
                        Dn[a_ * b + nzc[i][w_]] += ga * gr[nzc[i][w_]];
                }
                if (n > 0 && nnzf[i]) {
                    /* the terms in x_{n-1}: into D_{n-1} and the coupling block B_n */
                    const double *f = qf + j * k;
                    double *Dp = D + (size_t)(n - 1) * b * b, *Bn = Bk + (size_t)n * b * b;
                    for (int u = 0; u < nnzf[i]; u++) {
                        int a_ = nzf[i][u];
                        double fa = sig * f[a_];
                        for (int w_ = 0; w_ < nnzf[i]; w_++)
                            Dp[a_ * b + nzf[i][w_]] += fa * f[nzf[i][w_]];
                    }
                    for (int u = 0; u < nnzc[i]; u++) {
                        int a_ = nzc[i][u];
                        double ga = sig * gr[a_];
                        for (int w_ = 0; w_ < nnzf[i]; w_++)
                            Bn[a_ * b + nzf[i][w_]] += ga * f[nzf[i][w_]];
                    }
                }
                for (int t = 0; t < 2; t++) {
                    const double *d = qd + (j * 2 + t) * k;
                    for (int u = 0; u < nnzd[i][t]; u++) {
                        int a_ = nzd[i][t][u];
                        double da = 2.0 * lam[j] * d[a_];
                        for (int w_ = 0; w_ < nnzd[i][t]; w_++)
                            Dn[a_ * b + nzd[i][t][w_]] += da * d[nzd[i][t][w_]];
                    }
                }
            }
            if (has_eq) {
                for (int p = 0; p < k; p++) {
                    Dn[k * b + p] = ee[(size_t)n * k + p];
                    Dn[p * b + k] = ee[(size_t)n * k + p];
                }
                Dn[k * b + k] = 0.0;
                if (n > 0) {
                    double *Bn = Bk + (size_t)n * b * b;
                    for (int p = 0; p < k; p++)
                        Bn[k * b + p] = ef[(size_t)n * k + p];
                }
            }
        }
        for (int n = 0; n < nsp; n++) {
            size_t j = (size_t)n1 * m + n;
            double gv[2] = {grad[j * 4], grad[j * 4 + 1]};
            double sig = lam[j] / s[j];
            int id[2] = {ix, iy};
            double *Da = D + (size_t)n * b * b, *Db = D + (size_t)(n + 1) * b * b;
            double *Bn = Bk + (size_t)(n + 1) * b * b;
            for (int a_ = 0; a_ < 2; a_++)
                for (int p = 0; p < 2; p++) {
                    double v = sig * gv[a_] * gv[p] + (a_ == p ? 2.0 * lam[j] : 0.0);
                    Da[id[a_] * b + id[p]] += v;
                    Db[id[a_] * b + id[p]] += v;
                    Bn[id[a_] * b + id[p]] -= v;
                }
        }
        /* fixed variables: identity rows and columns */
        for (int n = 0; n < n1; n++)
            for (int i = 0; i < k; i++) {
                if (!fixed[(size_t)n * k + i]) continue;
                double *Dn = D + (size_t)n * b * b;
                for (int p = 0; p < b; p++) { Dn[i * b + p] = 0.0; Dn[p * b + i] = 0.0; }
                Dn[i * b + i] = 1.0;
                double *Bn = Bk + (size_t)n * b * b;
                for (int p = 0; p < b; p++) Bn[i * b + p] = 0.0;
                if (n + 1 < n1) {
                    double *Bq = Bk + (size_t)(n + 1) * b * b;
                    for (int p = 0; p < b; p++) Bq[p * b + i] = 0.0;
                }
            }
        memcpy(S0, D, sizeof(double) * nb * b);
        for (int n = 0; n < n1; n++) {
            double *Sn = S0 + (size_t)n * b * b;
            for (int i = 0; i < k; i++)
                Sn[i * b + i] += STATIC_REG;
            if (has_eq)
                Sn[k * b + k] -= STATIC_REG;
        }
        KKT_CALL(kkt_factor, &K, b, k, D);

        /* predictor (affine) and corrector */
        double alpha = 0.0;
        for (int pass = 0; pass < 2; pass++) {
            if (pass == 0) {
                for (int j = 0; j < ncon; j++)
                    rc[j] = s[j] * lam[j];
            } else {
                double aa = 1.0;
                for (int j = 0; j < ncon; j++) {
                    if (dsa[j] < 0) aa = MIN_OF(aa, -s[j] / dsa[j]);
                    if (dla[j] < 0) aa = MIN_OF(aa, -lam[j] / dla[j]);
                }
                double sa = 0.0;
                for (int j = 0; j < ncon; j++)
                    if (j >= n1 * m || active[j])
                        sa += (s[j] + aa * dsa[j]) * (lam[j] + aa * dla[j]);
                double sigma = sa / (mu * nact);
                sigma = sigma * sigma * sigma;
                if (sigma > 1.0) sigma = 1.0;
                for (int j = 0; j < ncon; j++)
                    rc[j] = (j >= n1 * m || active[j])
                        ? s[j] * lam[j] + dsa[j] * dla[j] - sigma * mu : 0.0;
            }
            /* rhs_x = -rd - J' (lam * rp - rc) / s ; rhs_y = -re */
            for (int n = 0; n < n1; n++) {
                double *rh = rhs + (size_t)n * b;
                for (int p = 0; p < k; p++)
                    rh[p] = -rd[(size_t)n * k + p];
                for (int i = 0; i < m; i++) {
                    size_t j = (size_t)n * m + i;
                    if (!active[j]) continue;
                    double f = (lam[j] * (g[j] + s[j]) - rc[j]) / s[j];
                    const double *gr = gfull + j * k;
                    for (int u = 0; u < nnzc[i]; u++)
                        rh[nzc[i][u]] -= gr[nzc[i][u]] * f;
                    if (n > 0)   /* rh - b: the previous slot's block */
                        for (int u = 0; u < nnzf[i]; u++)
                            rh[nzf[i][u] - b] -= qf[j * k + nzf[i][u]] * f;
                }
                if (has_eq)
                    rh[k] = -re[n];
            }
            for (int n = 0; n < nsp; n++) {
                size_t j = (size_t)n1 * m + n;
                double f = (lam[j] * (g[j] + s[j]) - rc[j]) / s[j];
                rhs[(size_t)(n + 1) * b + ix] -= grad[j * 4] * f;
                rhs[(size_t)(n + 1) * b + iy] -= grad[j * 4 + 1] * f;
                rhs[(size_t)n * b + ix] += grad[j * 4] * f;
                rhs[(size_t)n * b + iy] += grad[j * 4 + 1] * f;
            }
            for (int n = 0; n < n1; n++)
                for (int i = 0; i < k; i++)
                    if (fixed[(size_t)n * k + i]) rhs[(size_t)n * b + i] = 0.0;
            memcpy(sol, rhs, sizeof(double) * nb);
            KKT_CALL(kkt_solve, &K, b, sol, w);
            /* iterative refinement against the unregularised matrix (D, Bk) */
            double rnorm0 = 0.0, rprev = INFINITY;
            for (size_t i = 0; i < nb; i++) rnorm0 = MAX_OF(rnorm0, fabs(rhs[i]));
            /* early on (mu large) the static regularisation's error does not matter */
            int refine = mu < REFINE_BELOW_MU ? REFINE_STEPS : 0;
            for (int rs = 0; rs < refine; rs++) {
                KKT_CALL(kkt_matvec, &K, b, D, sol, res);
                double rn = 0.0;
                for (size_t i = 0; i < nb; i++) {
                    res[i] = rhs[i] - res[i];
                    rn = MAX_OF(rn, fabs(res[i]));
                }
                /* accurate enough, or no longer improving */
                if (rn <= REFINE_TOL * (1.0 + rnorm0) || rn > 0.5 * rprev) break;
                rprev = rn;
                KKT_CALL(kkt_solve, &K, b, res, w);
                for (size_t i = 0; i < nb; i++) sol[i] += res[i];
            }
            /* ds = -rp - J dx ; dlam = (-rc - lam ds) / s */
            double *dsx = pass == 0 ? dsa : ds, *dlx = pass == 0 ? dla : dl;
            for (int n = 0; n < n1; n++)
                for (int i = 0; i < m; i++) {
                    size_t j = (size_t)n * m + i;
                    if (!active[j]) { dsx[j] = 0.0; dlx[j] = 0.0; continue; }
                    const double *gr = gfull + j * k;
                    double jd = 0.0;
                    for (int u = 0; u < nnzc[i]; u++)
                        jd += gr[nzc[i][u]] * sol[(size_t)n * b + nzc[i][u]];
                    if (n > 0)
                        for (int u = 0; u < nnzf[i]; u++)
                            jd += qf[j * k + nzf[i][u]] * sol[(size_t)(n - 1) * b + nzf[i][u]];
                    dsx[j] = -(g[j] + s[j]) - jd;
                    dlx[j] = (-rc[j] - lam[j] * dsx[j]) / s[j];
                }
            for (int n = 0; n < nsp; n++) {
                size_t j = (size_t)n1 * m + n;
                double jd = grad[j * 4] * (sol[(size_t)(n + 1) * b + ix] - sol[(size_t)n * b + ix])
                          + grad[j * 4 + 1] * (sol[(size_t)(n + 1) * b + iy] - sol[(size_t)n * b + iy]);
                dsx[j] = -(g[j] + s[j]) - jd;
                dlx[j] = (-rc[j] - lam[j] * dsx[j]) / s[j];
            }
        }
        /* step to the boundary, fraction 0.99 */
        alpha = 1.0;
        int limit = -1;
        for (int j = 0; j < ncon; j++) {
            if (ds[j] < 0 && -0.99 * s[j] / ds[j] < alpha) {
                alpha = -0.99 * s[j] / ds[j];
                limit = j;
            }
            if (dl[j] < 0 && -0.99 * lam[j] / dl[j] < alpha) {
                alpha = -0.99 * lam[j] / dl[j];
                limit = j;
            }
        }
        if (verbose) {
            int wj = -1;
            double wv = 0.0;
            for (int j = 0; j < ncon; j++) {
                if (j < n1 * m && !active[j]) continue;
                if (fabs(g[j] + s[j]) > wv) { wv = fabs(g[j] + s[j]); wj = j; }
            }
            fprintf(stderr, "slot_ipm %3d pres %.2e dres %.2e mu %.2e f %.10e alpha %.2e "
                    "(limited by constraint %d) worst primal residual: constraint %d\n",
                    iter, pres, dres, mu, fobj, alpha, limit, wj);
        }
        for (int n = 0; n < n1; n++) {
            for (int i = 0; i < k; i++)
                if (!fixed[(size_t)n * k + i])
                    x[(size_t)n * k + i] += alpha * sol[(size_t)n * b + i];
            if (has_eq)
                y[n] += alpha * sol[(size_t)n * b + k];
        }
        for (int j = 0; j < ncon; j++) {
            if (j < n1 * m && !active[j]) continue;
            s[j] += alpha * ds[j];
            lam[j] += alpha * dl[j];
            if (s[j] < 1e-300) s[j] = 1e-300;
            if (lam[j] < 1e-300) lam[j] = 1e-300;
        }
        EVAL_CONSTRAINTS();
    }
    if (status != 0 && best <= ALMOST) {
        /* no progress or a breakdown after reaching the reduced tolerance: the best iterate */
        memcpy(x, xbest, sizeof(double) * (size_t)n1 * k);
        pres = binfo[0]; dres = binfo[1]; mu = binfo[2]; fobj = binfo[3];
        status = 4;
    }
    if (out_lam)
        memcpy(out_lam, lam, sizeof(double) * ncon);
    info[0] = iter;
    info[1] = pres;
    info[2] = dres;
    info[3] = mu;
    info[4] = fobj;
done:
    free(s); free(lam); free(g); free(grad); free(gfull); free(ds); free(dl); free(dsa);
    free(dla); free(rc); free(y); free(rd); free(re); free(rhs); free(sol); free(w); free(D);
    free(Bk); free(S0); free(xbest); free(res); free(Mc);
    return status;
}

/* The exported solver: solve_body specialised for the trajectory step (k = 4, m = 3 or 4,
 * with the equality row) and the joint step (k = 6, m = 6, its energy state in a
 * constraint with a term in the previous slot), generic otherwise.  (The parameter list is
 * solve_body's: the body is inlined into each specialisation.) */
int slot_qcqp_solve(int n1, int k, int m, int has_eq, int ix, int iy, double step2,
                    const double *P, const double *c, const double *qd, const double *qe,
                    const double *qa, const double *qb, const double *qf,
                    const unsigned char *active,
                    const double *ee, const double *ef, const double *eh,
                    const unsigned char *fixed, double *x, int max_iter, double tol_feas,
                    double tol_gap, int verbose, double *info, const double *warm_lam,
                    double warm_mu, double *out_lam)
{
#define SLOT_SOLVE(K_, M_, E_, W_) solve_body(n1, K_, M_, E_, ix, iy, step2, P, c, qd, qe, \
                                              qa, qb, qf, active, ee, ef, eh, fixed, x,       \
                                              max_iter, tol_feas, tol_gap, verbose, info,     \
                                              W_, warm_mu, out_lam)
#define SLOT_DISPATCH(W_)                                                                \
    (!has_eq && k == 6 && m == 6 ? SLOT_SOLVE(6, 6, 0, W_)                               \
     : has_eq && k == 4 && m == 3 ? SLOT_SOLVE(4, 3, 1, W_)                              \
     : has_eq && k == 4 && m == 4 ? SLOT_SOLVE(4, 4, 1, W_) : SLOT_SOLVE(k, m, has_eq, W_))
    if (!warm_lam)
        return SLOT_DISPATCH(NULL);
    /* a warm start that does not converge is retried from the cold start (the same x) */
    size_t nx = (size_t)(n1 > 0 ? n1 : 0) * (size_t)(k > 0 ? k : 0);
    double *x0 = malloc(sizeof(double) * (nx ? nx : 1));
    if (!x0)
        return 3;
    memcpy(x0, x, sizeof(double) * nx);
    int status = SLOT_DISPATCH(warm_lam);
    if (status != 0 && status != 4) {
        double used = info[0];
        memcpy(x, x0, sizeof(double) * nx);
        status = SLOT_DISPATCH(NULL);
        info[0] += used;
        info[5] = 2.0;          /* warm start failed, cold start used */
    } else {
        info[5] = 1.0;          /* warm start used */
    }
    free(x0);
    return status;
#undef SLOT_DISPATCH
#undef SLOT_SOLVE
}

/*
 * Polymatroid greedy of P1^tau (tau_step.tau_greedy, same operations in the same order, so
 * the same result): slots in the given order each take the largest tau that keeps every
 * later prefix energy slack >= 0.  slack (n1) holds E_0 + prefix sums of the harvest on
 * entry and is updated; tau (n1) must be zero on entry.
 */
void tau_greedy_fill(int n1, const double *r, const double *w, const long long *order,
                     double *slack, double *tau)
{
    long long dead_upto = -1;
    for (int o = 0; o < n1; o++) {
        long long i = order[o];
        double wi = w[i];
        if (i <= dead_upto || r[i] <= 0.0 || wi <= 0.0)
            continue;
        /* room = the smallest slack at or after i, j = its first index.  The minimum is
         * taken over four interleaved lanes (comparisons are exact, so the order does not
         * matter), then j is the first index holding that value: the same j and room as
         * the plain scan "if (slack[t] < room)" of tau_step.tau_greedy. */
        long long t = i, end = n1;
        double m0 = slack[i], m1 = m0, m2 = m0, m3 = m0;
        for (; t + 4 <= end; t += 4) {
            m0 = slack[t] < m0 ? slack[t] : m0;
            m1 = slack[t + 1] < m1 ? slack[t + 1] : m1;
            m2 = slack[t + 2] < m2 ? slack[t + 2] : m2;
            m3 = slack[t + 3] < m3 ? slack[t + 3] : m3;
        }
        for (; t < end; t++)
            m0 = slack[t] < m0 ? slack[t] : m0;
        double room = m0 < m1 ? m0 : m1;
        double m23 = m2 < m3 ? m2 : m3;
        room = room < m23 ? room : m23;
        long long j = i;
        while (j + 1 < end && !(slack[j] <= room))   /* bounded: a NaN slack stops at the end */
            j++;
        room = slack[j];
        if (room <= 0.0) {
            if (j > dead_upto) dead_upto = j;
            continue;
        }
        double cut = wi < room ? wi : room;
        tau[i] = wi < room ? 1.0 : room / wi;
        for (t = i; t + 4 <= end; t += 4) {
            slack[t] -= cut;
            slack[t + 1] -= cut;
            slack[t + 2] -= cut;
            slack[t + 3] -= cut;
        }
        for (; t < end; t++)
            slack[t] -= cut;
        if (!(wi < room) && j > dead_upto)
            dead_upto = j;
    }
}
