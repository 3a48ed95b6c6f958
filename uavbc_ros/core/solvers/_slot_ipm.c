/*
 * Primal-dual interior-point solver for slot-structured convex QCQPs (uavbc_ros).
 *
 * The trajectory and joint SCA steps (trajectory_step.py, joint_step.py) are convex
 * quadratically constrained programs whose variables come in slots n = 0..N (k per slot)
 * and whose constraints couple at most two neighbouring slots; slot_ipm.h states the
 * program and the API (dims, settings, a workspace made once per size, solve, status,
 * info).  The speed limit is eq. 1, the fixed end points eq. 2.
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
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "slot_ipm.h"

/* The block kernels (ldl_*, kkt_*) are written for any block size and inlined only into a
 * few noinline variants with the sizes of the trajectory and joint steps as constants
 * (kkt_variant), so that their loops have constant trip counts; everything else is
 * compiled once.  The operations and their order are the same in every variant. */
#define HOT static inline __attribute__((always_inline))
#define NOINLINE static __attribute__((noinline))

/* fmin / fmax for a first argument that is never NaN (a NaN second argument leaves it), as
 * compare-and-select instead of the library calls that -O3 emits for fmin / fmax */
#define MIN_OF(a, v) ((v) < (a) ? (v) : (a))
#define MAX_OF(a, v) ((v) > (a) ? (v) : (a))

#define MAXB SLOT_QCQP_MAX_BLOCK
#define MAXC SLOT_QCQP_MAX_CONSTRAINTS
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
    int n1, b, nx, ncpl, nrow;   /* nx: the positive pivots (the variables) */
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

/* The kkt_* kernels for one block pattern, as constants: noinline, one copy each. */
typedef struct {
    void (*factor)(kkt_t *K, const double *D);
    void (*solve)(const kkt_t *K, double *r, double *w);
    void (*matvec)(const kkt_t *K, const double *D, const double *v, double *out);
} kkt_ops_t;

#define KKT_VARIANT(NAME, B_, NX_, NC_, NR_)                                               \
    NOINLINE void kkt_factor_##NAME(kkt_t *K, const double *D)                             \
    {                                                                                      \
        kkt_factor(K, B_, NX_, D, NC_, NR_);                                               \
    }                                                                                      \
    NOINLINE void kkt_solve_##NAME(const kkt_t *K, double *r, double *w)                   \
    {                                                                                      \
        kkt_solve(K, B_, r, w, NC_, NR_);                                                  \
    }                                                                                      \
    NOINLINE void kkt_matvec_##NAME(const kkt_t *K, const double *D, const double *v,      \
                                    double *out)                                           \
    {                                                                                      \
        kkt_matvec(K, B_, D, v, out, NC_, NR_);                                            \
    }                                                                                      \
    static const kkt_ops_t KKT_##NAME = {kkt_factor_##NAME, kkt_solve_##NAME,              \
                                         kkt_matvec_##NAME};

/* joint step: k = 6 without an equality row, couplings in 3 columns and 5 rows;
 * trajectory step: k = 4 with the equality row (b = 5), 3 columns and 3 rows */
KKT_VARIANT(joint, 6, 6, 3, 5)
KKT_VARIANT(trajectory, 5, 4, 3, 3)
KKT_VARIANT(any, K->b, K->nx, K->ncpl, K->nrow)

static const kkt_ops_t *kkt_variant(const kkt_t *K)
{
    if (K->b == 6 && K->nx == 6 && K->ncpl == 3 && K->nrow == 5)
        return &KKT_joint;
    if (K->b == 5 && K->nx == 4 && K->ncpl == 3 && K->nrow == 3)
        return &KKT_trajectory;
    return &KKT_any;
}

/* Structural nonzeros of one program: those of each per-slot constraint (union over the
 * slots), of P and of the terms qf in the previous slot's variables. */
typedef struct {
    int nzc[MAXC][MAXB], nnzc[MAXC];       /* variables of constraint i (qa or qd) */
    int nzd[MAXC][2][MAXB], nnzd[MAXC][2]; /* variables of its squares t */
    int nzp[MAXB * MAXB][2], nnzp;         /* entries of P */
    int nzf[MAXC][MAXB], nnzf[MAXC];       /* variables of x_{n-1} in its qf */
    int nact;                              /* active constraints (at least 1) */
} pattern_t;

/* The iteration's residuals and their scales. */
typedef struct {
    double pres, dres, sl, mu, fobj;
} residuals_t;

struct slot_qcqp_ws {
    slot_qcqp_dims dims;
    int b, nsp, ncon;
    size_t nb;
    /* per constraint (ncon): slack, multiplier, value, steps (corrector, predictor), rc */
    double *s, *lam, *g, *ds, *dl, *dsa, *dla, *rc;
    double *grad;     /* ncon * 4: gradients of the speed constraints (2 used) */
    double *gfull;    /* n1 * m * k: gradients of the per-slot constraints */
    double *y, *re;   /* n1: equality multipliers and residuals */
    double *rd;       /* n1 * k: dual residual */
    double *xbest;    /* n1 * k: the best iterate */
    double *xstart;   /* n1 * k: the start point, for the cold retry of a warm start */
    double *rhs, *sol, *w, *res;   /* nb: Newton right-hand side, solution, scratch */
    double *D, *Bk, *S0;           /* nb * b: KKT blocks, their factors */
    double *Mc;                    /* nb * MAXB: columns of the inverses (kkt_t.M) */
    pattern_t pat;
    kkt_t K;
    const kkt_ops_t *ops;
};

#define WS_ALIGN 64

static int dims_valid(const slot_qcqp_dims *d)
{
    int b = d->k + (d->has_eq ? 1 : 0);
    if (d->n1 < 1 || d->k < 1 || d->k + 1 > MAXB || d->m < 0 || d->m > MAXC || b > MAXB)
        return 0;
    if (d->has_speed && (d->ix < 0 || d->ix >= d->k || d->iy < 0 || d->iy >= d->k
                         || d->ix == d->iy))
        return 0;
    return 1;
}

static size_t round_up(size_t v)
{
    return (v + WS_ALIGN - 1) / WS_ALIGN * WS_ALIGN;
}

/* Sizes in doubles of the workspace arrays, in the order slot_qcqp_ws_create lays them out
 * (ncon 8 times, then grad, gfull, y, re, rd, xbest, xstart, rhs, sol, w, res, D, Bk, S0,
 * Mc); returns the count. */
static int ws_array_sizes(const slot_qcqp_dims *d, size_t *sizes)
{
    int b = d->k + (d->has_eq ? 1 : 0);
    size_t n1 = (size_t)d->n1, k = (size_t)d->k, nb = n1 * b;
    size_t ncon = n1 * d->m + (d->has_speed && d->n1 > 1 ? n1 - 1 : 0);
    int c = 0;
    for (int i = 0; i < 8; i++)
        sizes[c++] = ncon;
    sizes[c++] = ncon * 4;
    sizes[c++] = n1 * d->m * k;
    sizes[c++] = n1;
    sizes[c++] = n1;
    for (int i = 0; i < 3; i++)
        sizes[c++] = n1 * k;
    for (int i = 0; i < 4; i++)
        sizes[c++] = nb;
    for (int i = 0; i < 3; i++)
        sizes[c++] = nb * b;
    sizes[c++] = nb * MAXB;
    return c;
}

#define WS_ARRAYS 24

void slot_qcqp_settings_default(slot_qcqp_settings *set)
{
    set->max_iter = 80;
    set->tol_feas = 1e-8;
    set->tol_gap = 1e-8;
    set->warm_mu = 1e-4;
    set->verbose = 0;
}

size_t slot_qcqp_ws_memsize(const slot_qcqp_dims *dims)
{
    if (!dims_valid(dims))
        return 0;
    size_t sizes[WS_ARRAYS], total = WS_ALIGN + round_up(sizeof(struct slot_qcqp_ws));
    int count = ws_array_sizes(dims, sizes);
    for (int i = 0; i < count; i++)
        total += round_up(sizes[i] * sizeof(double));
    return total;
}

slot_qcqp_ws *slot_qcqp_ws_create(const slot_qcqp_dims *dims, void *mem, size_t memsize)
{
    size_t need = slot_qcqp_ws_memsize(dims);
    if (need == 0 || memsize < need || !mem)
        return NULL;
    char *p = (char *)mem;
    p += (WS_ALIGN - (uintptr_t)p % WS_ALIGN) % WS_ALIGN;
    slot_qcqp_ws *ws = (slot_qcqp_ws *)p;
    memset(ws, 0, sizeof(*ws));
    p += round_up(sizeof(*ws));
    ws->dims = *dims;
    ws->b = dims->k + (dims->has_eq ? 1 : 0);
    ws->nsp = dims->has_speed && dims->n1 > 1 ? dims->n1 - 1 : 0;
    ws->ncon = dims->n1 * dims->m + ws->nsp;
    ws->nb = (size_t)dims->n1 * ws->b;
    double **arrays[WS_ARRAYS] = {
        &ws->s, &ws->lam, &ws->g, &ws->ds, &ws->dl, &ws->dsa, &ws->dla, &ws->rc,
        &ws->grad, &ws->gfull, &ws->y, &ws->re, &ws->rd, &ws->xbest, &ws->xstart,
        &ws->rhs, &ws->sol, &ws->w, &ws->res, &ws->D, &ws->Bk, &ws->S0, &ws->Mc};
    size_t sizes[WS_ARRAYS];
    int count = ws_array_sizes(dims, sizes);
    for (int i = 0; i < count; i++) {
        *arrays[i] = (double *)p;
        p += round_up(sizes[i] * sizeof(double));
    }
    ws->K.n1 = dims->n1;
    ws->K.b = ws->b;
    ws->K.nx = dims->k;
    ws->K.S = ws->S0;
    ws->K.B = ws->Bk;
    ws->K.M = ws->Mc;
    return ws;
}

/* The structural nonzeros (pattern_t), the active count and the coupling pattern of the
 * KKT blocks (the columns of block n-1 in block n's rows, and those rows). */
static void analyse_pattern(slot_qcqp_ws *ws, const slot_qcqp_problem *qp)
{
    const int n1 = ws->dims.n1, k = ws->dims.k, m = ws->dims.m, b = ws->b;
    const int has_eq = ws->dims.has_eq, ix = ws->dims.ix, iy = ws->dims.iy;
    const double *qa = qp->qa, *qd = qp->qd, *qf = qp->qf, *P = qp->P, *ef = qp->ef;
    pattern_t *pt = &ws->pat;
    kkt_t *K = &ws->K;
    pt->nact = ws->nsp;
    for (int n = 0; n < n1 * m; n++)
        pt->nact += qp->active[n] ? 1 : 0;
    if (pt->nact == 0)
        pt->nact = 1;
    for (int i = 0; i < m; i++) {
        pt->nnzc[i] = pt->nnzd[i][0] = pt->nnzd[i][1] = 0;
        for (int p = 0; p < k; p++) {
            int in_a = 0, in_d[2] = {0, 0};
            for (int n = 0; n < n1; n++) {
                size_t j = (size_t)n * m + i;
                in_a |= qa[j * k + p] != 0.0;
                for (int t = 0; t < 2; t++)
                    in_d[t] |= qd[(j * 2 + t) * k + p] != 0.0;
            }
            for (int t = 0; t < 2; t++)
                if (in_d[t]) pt->nzd[i][t][pt->nnzd[i][t]++] = p;
            if (in_a || in_d[0] || in_d[1]) pt->nzc[i][pt->nnzc[i]++] = p;
        }
    }
    pt->nnzp = 0;
    for (int a_ = 0; a_ < k; a_++)
        for (int p = 0; p < k; p++) {
            int nz = 0;
            for (int n = 0; n < n1 && !nz; n++)
                nz = P[(size_t)n * k * k + a_ * k + p] != 0.0;
            if (nz) { pt->nzp[pt->nnzp][0] = a_; pt->nzp[pt->nnzp][1] = p; pt->nnzp++; }
        }
    for (int i = 0; i < m; i++) {
        pt->nnzf[i] = 0;
        for (int p = 0; qf && p < k; p++)
            for (int n = 1; n < n1; n++)
                if (qf[((size_t)n * m + i) * k + p] != 0.0) {
                    pt->nzf[i][pt->nnzf[i]++] = p;
                    break;
                }
    }
    /* coupling columns of block n-1 in block n's rows: the speed variables, the variables
     * of x_{n-1} in the equality rows and in the constraints' terms qf */
    K->ncpl = 0;
    int in_cpl[MAXB] = {0};
    if (ws->nsp) {
        K->cpl[K->ncpl++] = ix;
        K->cpl[K->ncpl++] = iy;
        in_cpl[ix] = in_cpl[iy] = 1;
    }
    if (has_eq)
        for (int i = 0; i < k; i++) {
            if (in_cpl[i])
                continue;
            for (int n = 1; n < n1; n++)
                if (ef[(size_t)n * k + i] != 0.0) {
                    K->cpl[K->ncpl++] = i;
                    in_cpl[i] = 1;
                    break;
                }
        }
    for (int i = 0; i < m; i++)
        for (int u = 0; u < pt->nnzf[i]; u++)
            if (!in_cpl[pt->nzf[i][u]]) {
                K->cpl[K->ncpl++] = pt->nzf[i][u];
                in_cpl[pt->nzf[i][u]] = 1;
            }
    /* rows of the coupling blocks, ascending: the speed variables, the equality row and
     * the variables of constraints with terms in the previous slot */
    int in_row[MAXB] = {0};
    if (ws->nsp)
        in_row[ix] = in_row[iy] = 1;
    if (has_eq)
        in_row[k] = 1;
    for (int i = 0; i < m; i++)
        if (pt->nnzf[i])
            for (int u = 0; u < pt->nnzc[i]; u++)
                in_row[pt->nzc[i][u]] = 1;
    K->nrow = 0;
    for (int i = 0; i < b; i++)
        if (in_row[i])
            K->row[K->nrow++] = i;
    ws->ops = kkt_variant(K);
}

/* Constraint values g and gradients (gfull, grad) at x. */
static void eval_constraints(slot_qcqp_ws *ws, const slot_qcqp_problem *qp, const double *x)
{
    const int n1 = ws->dims.n1, k = ws->dims.k, m = ws->dims.m, nsp = ws->nsp;
    const int ix = ws->dims.ix, iy = ws->dims.iy;
    const pattern_t *pt = &ws->pat;
    const double *qa = qp->qa, *qb = qp->qb, *qf = qp->qf, *qd = qp->qd, *qe = qp->qe;
    const unsigned char *active = qp->active;
    double *g = ws->g, *gfull = ws->gfull, *grad = ws->grad;
    for (int n = 0; n < n1; n++) {
        const double *xn = x + (size_t)n * k;
        for (int i = 0; i < m; i++) {
            size_t j = (size_t)n * m + i;
            double *gr = gfull + j * k;
            if (!active[j]) { g[j] = -1.0; continue; }
            const double *a = qa + j * k;
            double v = qb[j];
            for (int u = 0; u < pt->nnzc[i]; u++) {
                int p = pt->nzc[i][u];
                v += a[p] * xn[p];
                gr[p] = a[p];
            }
            if (n > 0)   /* xn - k: the previous slot's x */
                for (int u = 0; u < pt->nnzf[i]; u++)
                    v += qf[j * k + pt->nzf[i][u]] * xn[pt->nzf[i][u] - k];
            for (int t = 0; t < 2; t++) {
                const double *d = qd + (j * 2 + t) * k;
                const int *nz = pt->nzd[i][t], nnz = pt->nnzd[i][t];
                double lin = qe[j * 2 + t];
                for (int u = 0; u < nnz; u++)
                    lin += d[nz[u]] * xn[nz[u]];
                v += lin * lin;
                for (int u = 0; u < nnz; u++)
                    gr[nz[u]] += 2.0 * lin * d[nz[u]];
            }
            g[j] = v;
        }
    }
    for (int n = 0; n < nsp; n++) {
        size_t j = (size_t)n1 * m + n;
        double dx_ = x[(size_t)(n + 1) * k + ix] - x[(size_t)n * k + ix];
        double dy_ = x[(size_t)(n + 1) * k + iy] - x[(size_t)n * k + iy];
        g[j] = dx_ * dx_ + dy_ * dy_ - qp->step2;
        grad[j * 4 + 0] = 2.0 * dx_;
        grad[j * 4 + 1] = 2.0 * dy_;
    }
}

static int is_active(const slot_qcqp_ws *ws, const slot_qcqp_problem *qp, int j)
{
    return j >= ws->dims.n1 * ws->dims.m || qp->active[j];
}

/* Slacks and multipliers of the start: s lam = 1 (centred), or from lam_warm: the slacks
 * of x (at least sqrt(warm_mu)), the multipliers of the previous program (at least
 * warm_mu / s), so that every pair has s lam >= warm_mu.  Consecutive SCA steps differ
 * little, so a warm start takes fewer iterations. */
static void start_point(slot_qcqp_ws *ws, const slot_qcqp_problem *qp,
                        const double *lam_warm, double warm_mu)
{
    double *s = ws->s, *lam = ws->lam;
    const double *g = ws->g;
    for (int j = 0; j < ws->ncon; j++) {
        int act = is_active(ws, qp, j);
        s[j] = act ? fmax(-g[j], 1.0) : 1.0;
        lam[j] = act ? 1.0 / s[j] : 0.0;
    }
    if (!lam_warm)
        return;
    double floor_s = sqrt(warm_mu);
    for (int j = 0; j < ws->ncon; j++) {
        if (!is_active(ws, qp, j))
            continue;
        s[j] = -g[j] > floor_s ? -g[j] : floor_s;
        double floor_l = warm_mu / s[j];
        lam[j] = lam_warm[j] > floor_l ? lam_warm[j] : floor_l;
    }
}

/* Scales of the relative tolerances: primal to 1 + the largest constant of a constraint,
 * dual to 1 + the largest |c|. */
static void tolerance_scales(const slot_qcqp_ws *ws, const slot_qcqp_problem *qp,
                             double *pscale, double *dscale)
{
    const int n1 = ws->dims.n1, k = ws->dims.k, m = ws->dims.m;
    double ps = 1.0, dsc = 1.0;
    for (int j = 0; j < n1 * m; j++)
        if (qp->active[j] && fabs(qp->qb[j]) + 1.0 > ps) ps = fabs(qp->qb[j]) + 1.0;
    for (int n = 0; n < n1; n++)
        if (fabs(qp->eh[n]) + 1.0 > ps) ps = fabs(qp->eh[n]) + 1.0;
    if (qp->step2 + 1.0 > ps) ps = qp->step2 + 1.0;
    for (size_t i = 0; i < (size_t)n1 * k; i++)
        if (fabs(qp->c[i]) + 1.0 > dsc) dsc = fabs(qp->c[i]) + 1.0;
    *pscale = ps;
    *dscale = dsc;
}

/* Dual residual rd (the gradient of the Lagrangian, 0 at fixed variables), the equality
 * residuals re, the objective and the residual norms at x. */
static residuals_t residuals(slot_qcqp_ws *ws, const slot_qcqp_problem *qp, const double *x)
{
    const int n1 = ws->dims.n1, k = ws->dims.k, m = ws->dims.m, nsp = ws->nsp;
    const int has_eq = ws->dims.has_eq, ix = ws->dims.ix, iy = ws->dims.iy;
    const pattern_t *pt = &ws->pat;
    const double *P = qp->P, *c = qp->c, *qf = qp->qf, *ee = qp->ee, *ef = qp->ef;
    const unsigned char *active = qp->active;
    const double *gfull = ws->gfull, *grad = ws->grad, *lam = ws->lam, *s = ws->s;
    const double *g = ws->g, *y = ws->y;
    double *rd = ws->rd, *re = ws->re;
    residuals_t out;
    double fobj = 0.0;
    for (int n = 0; n < n1; n++) {
        const double *xn = x + (size_t)n * k, *Pn = P + (size_t)n * k * k;
        double *r = rd + (size_t)n * k;
        for (int i = 0; i < k; i++)
            r[i] = 0.0;
        for (int u = 0; u < pt->nnzp; u++)
            r[pt->nzp[u][0]] += Pn[pt->nzp[u][0] * k + pt->nzp[u][1]] * xn[pt->nzp[u][1]];
        for (int i = 0; i < k; i++) {
            double ci = c[(size_t)n * k + i];
            fobj += (0.5 * r[i] + ci) * xn[i];
            r[i] += ci;
        }
        for (int i = 0; i < m; i++) {
            size_t j = (size_t)n * m + i;
            if (!active[j]) continue;
            const double *gr = gfull + j * k;
            for (int u = 0; u < pt->nnzc[i]; u++)
                r[pt->nzc[i][u]] += lam[j] * gr[pt->nzc[i][u]];
            if (n > 0)   /* r - k: the previous slot's entries */
                for (int u = 0; u < pt->nnzf[i]; u++)
                    r[pt->nzf[i][u] - k] += lam[j] * qf[j * k + pt->nzf[i][u]];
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
    double dres = 0.0;
    for (size_t i = 0; i < (size_t)n1 * k; i++) {
        if (qp->fixed[i]) { rd[i] = 0.0; continue; }
        if (fabs(rd[i]) > dres) dres = fabs(rd[i]);
    }
    double pres = 0.0, sl = 0.0;
    for (int j = 0; j < ws->ncon; j++) {
        if (j < n1 * m && !active[j]) continue;
        double v = fabs(g[j] + s[j]);
        if (v > pres) pres = v;
        sl += s[j] * lam[j];
    }
    if (has_eq)
        for (int n = 0; n < n1; n++) {
            double v = -qp->eh[n];
            for (int p = 0; p < k; p++) {
                v += ee[(size_t)n * k + p] * x[(size_t)n * k + p];
                if (n > 0) v += ef[(size_t)n * k + p] * x[(size_t)(n - 1) * k + p];
            }
            re[n] = v;
            if (fabs(v) > pres) pres = fabs(v);
        }
    out.pres = pres;
    out.dres = dres;
    out.sl = sl;
    out.mu = sl / pt->nact;
    out.fobj = fobj;
    return out;
}

/* Add constraint j = (n, i) to the KKT blocks: sig g g' + 2 lam sum_t d_t d_t' into D_n, and
 * its terms in x_{n-1} into D_{n-1} and the coupling block B_n. */
static void add_constraint_terms(slot_qcqp_ws *ws, const slot_qcqp_problem *qp, int n, int i)
{
    const int k = ws->dims.k, m = ws->dims.m, b = ws->b;
    const size_t j = (size_t)n * m + i;
    const pattern_t *pt = &ws->pat;
    const double *gr = ws->gfull + j * k, *lam = ws->lam;
    const int *nzc = pt->nzc[i], nnzc = pt->nnzc[i];
    const int *nzf = pt->nzf[i], nnzf = pt->nnzf[i];
    double *Dn = ws->D + (size_t)n * b * b;
    double sig = lam[j] / ws->s[j];
    for (int u = 0; u < nnzc; u++) {
        int a_ = nzc[u];
        double ga = sig * gr[a_];
        for (int w_ = 0; w_ < nnzc; w_++)
            Dn[a_ * b + nzc[w_]] += ga * gr[nzc[w_]];
    }
    if (n > 0 && nnzf) {
        const double *f = qp->qf + j * k;
        double *Dp = ws->D + (size_t)(n - 1) * b * b, *Bn = ws->Bk + (size_t)n * b * b;
        for (int u = 0; u < nnzf; u++) {
            int a_ = nzf[u];
            double fa = sig * f[a_];
            for (int w_ = 0; w_ < nnzf; w_++)
                Dp[a_ * b + nzf[w_]] += fa * f[nzf[w_]];
        }
        for (int u = 0; u < nnzc; u++) {
            int a_ = nzc[u];
            double ga = sig * gr[a_];
            for (int w_ = 0; w_ < nnzf; w_++)
                Bn[a_ * b + nzf[w_]] += ga * f[nzf[w_]];
        }
    }
    for (int t = 0; t < 2; t++) {
        const double *d = qp->qd + (j * 2 + t) * k;
        const int *nzd = pt->nzd[i][t], nnzd = pt->nnzd[i][t];
        for (int u = 0; u < nnzd; u++) {
            int a_ = nzd[u];
            double da = 2.0 * lam[j] * d[a_];
            for (int w_ = 0; w_ < nnzd; w_++)
                Dn[a_ * b + nzd[w_]] += da * d[nzd[w_]];
        }
    }
}

/* The speed constraints between slots n and n + 1: into D_n, D_{n+1} and B_{n+1}. */
static void add_speed_terms(slot_qcqp_ws *ws)
{
    const int n1 = ws->dims.n1, m = ws->dims.m, b = ws->b;
    const int id[2] = {ws->dims.ix, ws->dims.iy};
    const double *grad = ws->grad, *lam = ws->lam, *s = ws->s;
    for (int n = 0; n < ws->nsp; n++) {
        size_t j = (size_t)n1 * m + n;
        double gv[2] = {grad[j * 4], grad[j * 4 + 1]};
        double sig = lam[j] / s[j];
        double *Da = ws->D + (size_t)n * b * b, *Db = ws->D + (size_t)(n + 1) * b * b;
        double *Bn = ws->Bk + (size_t)(n + 1) * b * b;
        for (int a_ = 0; a_ < 2; a_++)
            for (int p = 0; p < 2; p++) {
                double v = sig * gv[a_] * gv[p] + (a_ == p ? 2.0 * lam[j] : 0.0);
                Da[id[a_] * b + id[p]] += v;
                Db[id[a_] * b + id[p]] += v;
                Bn[id[a_] * b + id[p]] -= v;
            }
    }
}

/* Fixed variables: identity rows and columns, no couplings. */
static void fix_variables(slot_qcqp_ws *ws, const slot_qcqp_problem *qp)
{
    const int n1 = ws->dims.n1, k = ws->dims.k, b = ws->b;
    for (int n = 0; n < n1; n++)
        for (int i = 0; i < k; i++) {
            if (!qp->fixed[(size_t)n * k + i]) continue;
            double *Dn = ws->D + (size_t)n * b * b;
            for (int p = 0; p < b; p++) { Dn[i * b + p] = 0.0; Dn[p * b + i] = 0.0; }
            Dn[i * b + i] = 1.0;
            double *Bn = ws->Bk + (size_t)n * b * b;
            for (int p = 0; p < b; p++) Bn[i * b + p] = 0.0;
            if (n + 1 < n1) {
                double *Bq = ws->Bk + (size_t)(n + 1) * b * b;
                for (int p = 0; p < b; p++) Bq[p * b + i] = 0.0;
            }
        }
}

/* The KKT blocks of the reduced Newton system: D_n (diagonal, both triangles) and B_n
 * (rows of n, columns of n-1), then their statically regularised copy in S0, which the
 * factorisation overwrites. */
static void assemble_kkt(slot_qcqp_ws *ws, const slot_qcqp_problem *qp)
{
    const int n1 = ws->dims.n1, k = ws->dims.k, m = ws->dims.m, b = ws->b;
    const int has_eq = ws->dims.has_eq;
    const size_t nb = ws->nb;
    const pattern_t *pt = &ws->pat;
    const double *P = qp->P, *ee = qp->ee, *ef = qp->ef;
    double *D = ws->D, *Bk = ws->Bk, *S0 = ws->S0;
    memset(D, 0, sizeof(double) * nb * b);
    memset(Bk, 0, sizeof(double) * nb * b);
    for (int n = 0; n < n1; n++) {
        double *Dn = D + (size_t)n * b * b;
        const double *Pn = P + (size_t)n * k * k;
        for (int u = 0; u < pt->nnzp; u++)
            Dn[pt->nzp[u][0] * b + pt->nzp[u][1]] = Pn[pt->nzp[u][0] * k + pt->nzp[u][1]];
        for (int i = 0; i < m; i++)
            if (qp->active[(size_t)n * m + i])
                add_constraint_terms(ws, qp, n, i);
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
    add_speed_terms(ws);
    fix_variables(ws, qp);
    memcpy(S0, D, sizeof(double) * nb * b);
    for (int n = 0; n < n1; n++) {
        double *Sn = S0 + (size_t)n * b * b;
        for (int i = 0; i < k; i++)
            Sn[i * b + i] += STATIC_REG;
        if (has_eq)
            Sn[k * b + k] -= STATIC_REG;
    }
}

/* The complementarity target rc: s lam for the predictor (pass 0); for the corrector,
 * Mehrotra's s lam + ds_a dlam_a - sigma mu with sigma = (mu_a / mu)^3 of the affine
 * step (dsa, dla) taken to the boundary. */
static void complementarity_rhs(slot_qcqp_ws *ws, const slot_qcqp_problem *qp, int pass,
                                double mu)
{
    const int ncon = ws->ncon;
    const double *s = ws->s, *lam = ws->lam, *dsa = ws->dsa, *dla = ws->dla;
    double *rc = ws->rc;
    if (pass == 0) {
        for (int j = 0; j < ncon; j++)
            rc[j] = s[j] * lam[j];
        return;
    }
    double aa = 1.0;
    for (int j = 0; j < ncon; j++) {
        if (dsa[j] < 0) aa = MIN_OF(aa, -s[j] / dsa[j]);
        if (dla[j] < 0) aa = MIN_OF(aa, -lam[j] / dla[j]);
    }
    double sa = 0.0;
    for (int j = 0; j < ncon; j++)
        if (is_active(ws, qp, j))
            sa += (s[j] + aa * dsa[j]) * (lam[j] + aa * dla[j]);
    double sigma = sa / (mu * ws->pat.nact);
    sigma = sigma * sigma * sigma;
    if (sigma > 1.0) sigma = 1.0;
    for (int j = 0; j < ncon; j++)
        rc[j] = is_active(ws, qp, j) ? s[j] * lam[j] + dsa[j] * dla[j] - sigma * mu : 0.0;
}

/* rhs_x = -rd - J' (lam * rp - rc) / s ; rhs_y = -re; zero at fixed variables. */
static void newton_rhs(slot_qcqp_ws *ws, const slot_qcqp_problem *qp)
{
    const int n1 = ws->dims.n1, k = ws->dims.k, m = ws->dims.m, nsp = ws->nsp, b = ws->b;
    const int ix = ws->dims.ix, iy = ws->dims.iy;
    const pattern_t *pt = &ws->pat;
    const double *qf = qp->qf;
    const unsigned char *active = qp->active;
    const double *gfull = ws->gfull, *grad = ws->grad, *lam = ws->lam, *s = ws->s;
    const double *g = ws->g, *rc = ws->rc, *rd = ws->rd, *re = ws->re;
    double *rhs = ws->rhs;
    for (int n = 0; n < n1; n++) {
        double *rh = rhs + (size_t)n * b;
        for (int p = 0; p < k; p++)
            rh[p] = -rd[(size_t)n * k + p];
        for (int i = 0; i < m; i++) {
            size_t j = (size_t)n * m + i;
            if (!active[j]) continue;
            double f = (lam[j] * (g[j] + s[j]) - rc[j]) / s[j];
            const double *gr = gfull + j * k;
            for (int u = 0; u < pt->nnzc[i]; u++)
                rh[pt->nzc[i][u]] -= gr[pt->nzc[i][u]] * f;
            if (n > 0)   /* rh - b: the previous slot's block */
                for (int u = 0; u < pt->nnzf[i]; u++)
                    rh[pt->nzf[i][u] - b] -= qf[j * k + pt->nzf[i][u]] * f;
        }
        if (ws->dims.has_eq)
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
            if (qp->fixed[(size_t)n * k + i]) rhs[(size_t)n * b + i] = 0.0;
}

/* sol = K^-1 rhs with the regularised factor, then (once mu < REFINE_BELOW_MU; earlier the
 * regularisation's error does not matter) iterative refinement against the unregularised
 * matrix (D, Bk) until accurate enough or no longer improving. */
static void solve_refined(slot_qcqp_ws *ws, double mu)
{
    const size_t nb = ws->nb;
    const kkt_ops_t *ops = ws->ops;
    double *sol = ws->sol, *res = ws->res;
    const double *rhs = ws->rhs;
    memcpy(sol, rhs, sizeof(double) * nb);
    ops->solve(&ws->K, sol, ws->w);
    double rnorm0 = 0.0, rprev = INFINITY;
    for (size_t i = 0; i < nb; i++) rnorm0 = MAX_OF(rnorm0, fabs(rhs[i]));
    int refine = mu < REFINE_BELOW_MU ? REFINE_STEPS : 0;
    for (int rs = 0; rs < refine; rs++) {
        ops->matvec(&ws->K, ws->D, sol, res);
        double rn = 0.0;
        for (size_t i = 0; i < nb; i++) {
            res[i] = rhs[i] - res[i];
            rn = MAX_OF(rn, fabs(res[i]));
        }
        if (rn <= REFINE_TOL * (1.0 + rnorm0) || rn > 0.5 * rprev) break;
        rprev = rn;
        ops->solve(&ws->K, res, ws->w);
        for (size_t i = 0; i < nb; i++) sol[i] += res[i];
    }
}

/* From the Newton step sol = (dx, dy): ds = -rp - J dx, dlam = (-rc - lam ds) / s. */
static void slack_steps(slot_qcqp_ws *ws, const slot_qcqp_problem *qp, double *dsx,
                        double *dlx)
{
    const int n1 = ws->dims.n1, k = ws->dims.k, m = ws->dims.m, nsp = ws->nsp, b = ws->b;
    const int ix = ws->dims.ix, iy = ws->dims.iy;
    const pattern_t *pt = &ws->pat;
    const double *qf = qp->qf;
    const unsigned char *active = qp->active;
    const double *gfull = ws->gfull, *grad = ws->grad, *lam = ws->lam, *s = ws->s;
    const double *g = ws->g, *rc = ws->rc, *sol = ws->sol;
    for (int n = 0; n < n1; n++)
        for (int i = 0; i < m; i++) {
            size_t j = (size_t)n * m + i;
            if (!active[j]) { dsx[j] = 0.0; dlx[j] = 0.0; continue; }
            const double *gr = gfull + j * k;
            double jd = 0.0;
            for (int u = 0; u < pt->nnzc[i]; u++)
                jd += gr[pt->nzc[i][u]] * sol[(size_t)n * b + pt->nzc[i][u]];
            if (n > 0)
                for (int u = 0; u < pt->nnzf[i]; u++)
                    jd += qf[j * k + pt->nzf[i][u]] * sol[(size_t)(n - 1) * b + pt->nzf[i][u]];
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

/* Step to the boundary with fraction 0.99; *limit = the constraint that limited it. */
static double step_length(const slot_qcqp_ws *ws, int *limit)
{
    const double *s = ws->s, *lam = ws->lam, *ds = ws->ds, *dl = ws->dl;
    double alpha = 1.0;
    *limit = -1;
    for (int j = 0; j < ws->ncon; j++) {
        if (ds[j] < 0 && -0.99 * s[j] / ds[j] < alpha) {
            alpha = -0.99 * s[j] / ds[j];
            *limit = j;
        }
        if (dl[j] < 0 && -0.99 * lam[j] / dl[j] < alpha) {
            alpha = -0.99 * lam[j] / dl[j];
            *limit = j;
        }
    }
    return alpha;
}

static void print_iteration(const slot_qcqp_ws *ws, const slot_qcqp_problem *qp, int iter,
                            const residuals_t *r, double alpha, int limit)
{
    int wj = -1;
    double wv = 0.0;
    for (int j = 0; j < ws->ncon; j++) {
        if (!is_active(ws, qp, j)) continue;
        if (fabs(ws->g[j] + ws->s[j]) > wv) { wv = fabs(ws->g[j] + ws->s[j]); wj = j; }
    }
    fprintf(stderr, "slot_ipm %3d pres %.2e dres %.2e mu %.2e f %.10e alpha %.2e "
            "(limited by constraint %d) worst primal residual: constraint %d\n",
            iter, r->pres, r->dres, r->mu, r->fobj, alpha, limit, wj);
}

/* x, y, s, lam += alpha (dx, dy, ds, dlam); s and lam kept >= 1e-300. */
static void take_step(slot_qcqp_ws *ws, const slot_qcqp_problem *qp, double *x, double alpha)
{
    const int n1 = ws->dims.n1, k = ws->dims.k, b = ws->b;
    const double *sol = ws->sol, *ds = ws->ds, *dl = ws->dl;
    double *s = ws->s, *lam = ws->lam, *y = ws->y;
    for (int n = 0; n < n1; n++) {
        for (int i = 0; i < k; i++)
            if (!qp->fixed[(size_t)n * k + i])
                x[(size_t)n * k + i] += alpha * sol[(size_t)n * b + i];
        if (ws->dims.has_eq)
            y[n] += alpha * sol[(size_t)n * b + k];
    }
    for (int j = 0; j < ws->ncon; j++) {
        if (!is_active(ws, qp, j)) continue;
        s[j] += alpha * ds[j];
        lam[j] += alpha * dl[j];
        if (s[j] < 1e-300) s[j] = 1e-300;
        if (lam[j] < 1e-300) lam[j] = 1e-300;
    }
}

/* One interior-point solve from x (and lam_warm, or cold); fills info except start.
 * Residuals are relative (tolerance_scales), the gap s' lam to max(1, |objective|). */
static slot_qcqp_status solve_attempt(slot_qcqp_ws *ws, const slot_qcqp_problem *qp,
                                      double *x, const double *lam_warm, double *lam_out,
                                      const slot_qcqp_settings *set, slot_qcqp_info *info)
{
    const size_t nx = (size_t)ws->dims.n1 * ws->dims.k;
    analyse_pattern(ws, qp);
    memset(ws->y, 0, sizeof(double) * ws->dims.n1);
    memset(ws->gfull, 0, sizeof(double) * (size_t)ws->dims.n1 * ws->dims.m * ws->dims.k);
    eval_constraints(ws, qp, x);
    start_point(ws, qp, lam_warm, set->warm_mu);
    double pscale, dscale;
    tolerance_scales(ws, qp, &pscale, &dscale);
    double best = INFINITY;
    residuals_t r = {0, 0, 0, 0, 0}, rbest = {0, 0, 0, 0, 0};
    int since_best = 0, iter;
    slot_qcqp_status status = SLOT_QCQP_MAX_ITER;
    for (iter = 0; iter <= set->max_iter; iter++) {
        r = residuals(ws, qp, x);
        if (!isfinite(r.pres) || !isfinite(r.dres) || !isfinite(r.mu)) {
            status = SLOT_QCQP_NUMERICAL;
            break;
        }
        double gscale = fmax(1.0, fabs(r.fobj));
        if (r.pres <= set->tol_feas * pscale && r.dres <= set->tol_feas * dscale
            && r.sl <= set->tol_gap * gscale) {
            status = SLOT_QCQP_SOLVED;
            break;
        }
        /* keep the best iterate: interior-point steps can break down once the
         * complementarity reaches round-off, before the residuals meet tight tolerances */
        double merit = fmax(fmax(r.pres / pscale, r.dres / dscale), r.sl / gscale);
        if (merit < best) {
            best = merit;
            memcpy(ws->xbest, x, sizeof(double) * nx);
            rbest = r;
            since_best = 0;
        } else if (++since_best >= STALL_ITERATIONS && best <= STALL_BELOW) {
            break;
        }
        if (iter == set->max_iter) break;

        assemble_kkt(ws, qp);
        ws->ops->factor(&ws->K, ws->D);
        /* predictor (affine) and corrector */
        for (int pass = 0; pass < 2; pass++) {
            complementarity_rhs(ws, qp, pass, r.mu);
            newton_rhs(ws, qp);
            solve_refined(ws, r.mu);
            slack_steps(ws, qp, pass == 0 ? ws->dsa : ws->ds, pass == 0 ? ws->dla : ws->dl);
        }
        int limit;
        double alpha = step_length(ws, &limit);
        if (set->verbose)
            print_iteration(ws, qp, iter, &r, alpha, limit);
        take_step(ws, qp, x, alpha);
        eval_constraints(ws, qp, x);
    }
    if (status != SLOT_QCQP_SOLVED && best <= ALMOST) {
        /* no progress or a breakdown after reaching the reduced tolerance: the best iterate */
        memcpy(x, ws->xbest, sizeof(double) * nx);
        r = rbest;
        status = SLOT_QCQP_ALMOST_SOLVED;
    }
    if (lam_out)
        memcpy(lam_out, ws->lam, sizeof(double) * ws->ncon);
    info->status = status;
    info->iterations = iter;
    info->primal_residual = r.pres;
    info->dual_residual = r.dres;
    info->mean_complementarity = r.mu;
    info->objective = r.fobj;
    return status;
}

static int converged(slot_qcqp_status status)
{
    return status == SLOT_QCQP_SOLVED || status == SLOT_QCQP_ALMOST_SOLVED;
}

/* A warm start that does not converge is retried cold from the same x (ws->xstart). */
slot_qcqp_status slot_qcqp_solve(const slot_qcqp_problem *qp, slot_qcqp_sol *sol,
                                 const slot_qcqp_settings *set, slot_qcqp_ws *ws,
                                 slot_qcqp_info *info)
{
    memset(info, 0, sizeof(*info));
    info->status = SLOT_QCQP_BAD_SIZES;
    if (!ws || !qp || !sol || !sol->x || !set || (qp->step2 >= 0.0) != (ws->dims.has_speed != 0))
        return SLOT_QCQP_BAD_SIZES;
    info->start = SLOT_QCQP_COLD;
    if (!sol->lam_warm)
        return solve_attempt(ws, qp, sol->x, NULL, sol->lam, set, info);
    const size_t nx = (size_t)ws->dims.n1 * ws->dims.k;
    memcpy(ws->xstart, sol->x, sizeof(double) * nx);
    slot_qcqp_status status = solve_attempt(ws, qp, sol->x, sol->lam_warm, sol->lam, set, info);
    if (converged(status)) {
        info->start = SLOT_QCQP_WARM;
        return status;
    }
    int used = info->iterations;
    memcpy(sol->x, ws->xstart, sizeof(double) * nx);
    status = solve_attempt(ws, qp, sol->x, NULL, sol->lam, set, info);
    info->iterations += used;
    info->start = SLOT_QCQP_WARM_RETRIED_COLD;
    return status;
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

void slot_qcqp_struct_sizes(size_t sizes[5])
{
    sizes[0] = sizeof(slot_qcqp_dims);
    sizes[1] = sizeof(slot_qcqp_problem);
    sizes[2] = sizeof(slot_qcqp_sol);
    sizes[3] = sizeof(slot_qcqp_settings);
    sizes[4] = sizeof(slot_qcqp_info);
}
