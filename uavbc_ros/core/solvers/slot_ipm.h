/*
 * Slot-structured convex QCQP solver (uavbc_ros/core/_slot_ipm.c): the C API.
 *
 * The problem over slots n = 0..N (k variables x_n per slot, m constraints per slot):
 *
 *   min   sum_n 1/2 x_n' P_n x_n + c_n' x_n
 *   s.t.  sum_{t<2} (qd_nit' x_n + qe_nit)^2 + qa_ni' x_n + qf_ni' x_{n-1} + qb_ni <= 0
 *                                                        (where active_ni; qf_0i unused)
 *         (x_{n+1}[ix] - x_n[ix])^2 + (x_{n+1}[iy] - x_n[iy])^2 <= step2      (has_speed)
 *         ee_n' x_n + ef_n' x_{n-1} = eh_n                                      (has_eq)
 *         x_n[i] = its start value where fixed_ni
 *
 * Use, in the manner of HPIPM's ocp_qp_ipm: fill a slot_qcqp_dims, allocate
 * slot_qcqp_ws_memsize(&dims) bytes once per size, slot_qcqp_ws_create on them, then call
 * slot_qcqp_solve for every program of that size; the solver allocates nothing itself.
 * A workspace is used by one thread at a time.  All arrays are C-contiguous, row-major.
 */

#ifndef UAVBC_SLOT_IPM_H
#define UAVBC_SLOT_IPM_H

#include <stddef.h>

/* largest block k + has_eq and largest m */
#define SLOT_QCQP_MAX_BLOCK 12
#define SLOT_QCQP_MAX_CONSTRAINTS 16

typedef struct {
    int n1;          /* slots: N + 1 >= 1 */
    int k;           /* variables per slot, 1 <= k < SLOT_QCQP_MAX_BLOCK */
    int m;           /* constraints per slot, 0 <= m <= SLOT_QCQP_MAX_CONSTRAINTS */
    int has_eq;      /* 1: one equality row per slot */
    int has_speed;   /* 1: the speed constraints between neighbouring slots (step2 >= 0) */
    int ix, iy;      /* the variables of x_n that the speed constraints take */
} slot_qcqp_dims;

typedef struct {
    const double *P;              /* (n1, k, k) */
    const double *c;              /* (n1, k) */
    const double *qd;             /* (n1, m, 2, k) */
    const double *qe;             /* (n1, m, 2) */
    const double *qa;             /* (n1, m, k) */
    const double *qb;             /* (n1, m) */
    const double *qf;             /* (n1, m, k), or NULL: no terms in x_{n-1} */
    const unsigned char *active;  /* (n1, m) */
    const double *ee;             /* (n1, k) */
    const double *ef;             /* (n1, k) */
    const double *eh;             /* (n1) */
    const unsigned char *fixed;   /* (n1, k) */
    double step2;                 /* squared step limit; < 0 without speed constraints */
} slot_qcqp_problem;

/* ncon = n1 m + (has_speed and n1 > 1 ? n1 - 1 : 0) multipliers, per-slot ones first */
typedef struct {
    double *x;                /* (n1, k): start point on entry (fixed entries kept), result */
    const double *lam_warm;   /* (ncon) multipliers to start from, or NULL: cold start */
    double *lam;              /* (ncon) receives the final multipliers, or NULL */
} slot_qcqp_sol;

typedef struct {
    int max_iter;       /* iteration limit of one attempt */
    double tol_feas;    /* relative primal and dual residual */
    double tol_gap;     /* relative s' lam */
    double warm_mu;     /* complementarity s lam of a warm start */
    int verbose;        /* 1: one line per iteration on stderr */
} slot_qcqp_settings;

typedef enum {
    SLOT_QCQP_SOLVED = 0,           /* the tolerances are met */
    SLOT_QCQP_MAX_ITER = 1,         /* iteration limit */
    SLOT_QCQP_NUMERICAL = 2,        /* non-finite residuals */
    SLOT_QCQP_BAD_SIZES = 3,        /* dims out of range or not those of the workspace */
    SLOT_QCQP_ALMOST_SOLVED = 4     /* only 1e-6 met: the best iterate is returned */
} slot_qcqp_status;

typedef enum {
    SLOT_QCQP_COLD = 0,             /* started from s lam = 1 */
    SLOT_QCQP_WARM = 1,             /* started from lam_warm */
    SLOT_QCQP_WARM_RETRIED_COLD = 2 /* the warm start failed; solved again cold */
} slot_qcqp_start;

typedef struct {
    int status;                   /* slot_qcqp_status */
    int start;                    /* slot_qcqp_start */
    int iterations;               /* over all attempts */
    double primal_residual;       /* max |g + s| and |equality residual| */
    double dual_residual;         /* max |gradient of the Lagrangian| */
    double mean_complementarity;  /* s' lam / active constraints */
    double objective;
} slot_qcqp_info;

typedef struct slot_qcqp_ws slot_qcqp_ws;

void slot_qcqp_settings_default(slot_qcqp_settings *set);

/* Bytes of a workspace for dims (alignment included), or 0 when dims are out of range. */
size_t slot_qcqp_ws_memsize(const slot_qcqp_dims *dims);

/* Lay out a workspace in mem (memsize bytes, any alignment); NULL when too small or the
 * dims are out of range.  The workspace lives in mem: freeing mem frees it. */
slot_qcqp_ws *slot_qcqp_ws_create(const slot_qcqp_dims *dims, void *mem, size_t memsize);

/* Solve qp (of the workspace's dims) from sol->x; a warm start that fails is retried cold.
 * Fills info and returns info->status. */
slot_qcqp_status slot_qcqp_solve(const slot_qcqp_problem *qp, slot_qcqp_sol *sol,
                                 const slot_qcqp_settings *set, slot_qcqp_ws *ws,
                                 slot_qcqp_info *info);

/* sizeof of slot_qcqp_dims, _problem, _sol, _settings and _info, in this order: the
 * ctypes side checks its mirror of these structures against them when it loads. */
void slot_qcqp_struct_sizes(size_t sizes[5]);

/* Polymatroid greedy of the tau step (tau_step.tau_greedy): slots in the given order each
 * take the largest tau that keeps every later prefix energy slack >= 0.  slack (n1) holds
 * E_0 + prefix sums of the harvest on entry and is updated; tau (n1) must be zero. */
void tau_greedy_fill(int n1, const double *r, const double *w, const long long *order,
                     double *slack, double *tau);

#endif
