/*
 * Exact tau and eta steps and the true-constraint check of one candidate trajectory
 * (uavbc_ros/core/candidate.py loads it with ctypes; linked into the _slot_ipm library).
 *
 * The planner's line search and transit-slot snapping evaluate about 130 candidate paths
 * per default plan, each with Planner.polish (tau step P1^tau by the polymatroid greedy,
 * eta step P1^eta) and evaluate.evaluate_plan.  In numpy each candidate costs about 50
 * small array operations; here it is one call (plan_candidate.h is the API).  The
 * arithmetic follows the Python code operation by operation (pairwise summation as numpy's
 * add.reduce, numpy's fast paths of x ** e for e in {0, 0.5, 1, 2, -1}, a stable sort for
 * argsort), so that a build without floating-point contraction gives the same plans as
 * numpy; test_candidate.py holds it against the Python definitions with tolerances, which
 * a build with FMA contraction also meets.
 *
 * Only the case the planner runs by default is handled: (P1:b) implied (R_u >= R_d, so
 * the greedy's tau is the LP optimum unless round-off says otherwise), exact tau and eta
 * methods, tau free, the linear or sigmoid harvest model.  A greedy plan that breaks
 * (P1:b) returns PLAN_CANDIDATE_DECLINED and the caller evaluates the candidate in Python.
 */

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "plan_candidate.h"
#include "slot_ipm.h"

/* Indices into the scenario parameters, in the order of PLAN_CANDIDATE_PARAMETERS. */
#define PARAMETER_INDEX(ID, NAME) ID,
enum { PLAN_CANDIDATE_PARAMETERS(PARAMETER_INDEX) P_COUNT };
#undef PARAMETER_INDEX

const char *plan_candidate_parameter_names(void)
{
#define PARAMETER_NAME(ID, NAME) "," NAME
    static const char names[] = PLAN_CANDIDATE_PARAMETERS(PARAMETER_NAME);
#undef PARAMETER_NAME
    return names + 1;
}

/* Layout of the results. */
enum {
    R_DELIVERED, R_UPLINK, R_SPEED, R_END, R_ENERGY, R_USED, R_TAU, R_ETA, R_COUNT
};

/* x ** e as numpy computes it for an array and a Python float (its scalar fast paths). */
static double np_power(double x, double e)
{
    if (e == 1.0) return x;
    if (e == -1.0) return 1.0 / x;
    if (e == 2.0) return x * x;
    if (e == 0.5) return sqrt(x);
    if (e == 0.0) return 1.0;
    return pow(x, e);
}

/* numpy's pairwise summation (add.reduce of a contiguous float64 array): the identity 0
 * plus the pairwise sum in blocks of at most 128, eight partial sums per block. */
static double pairwise(const double *a, long n)
{
    if (n < 8) {
        double res = 0.0;
        for (long i = 0; i < n; i++)
            res += a[i];
        return res;
    }
    if (n <= 128) {
        double r[8];
        long i;
        for (int j = 0; j < 8; j++)
            r[j] = a[j];
        for (i = 8; i < n - (n % 8); i += 8)
            for (int j = 0; j < 8; j++)
                r[j] += a[i + j];
        double res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        for (; i < n; i++)
            res += a[i];
        return res;
    }
    long n2 = n / 2;
    n2 -= n2 % 8;
    return pairwise(a, n2) + pairwise(a + n2, n - n2);
}

static double np_sum(const double *a, long n)
{
    return 0.0 + pairwise(a, n);
}

/* a < b in numpy's sort order (NaN last) */
static int sort_less(double a, double b)
{
    return a < b || (b != b && a == a);
}

/* Stable merge sort of the indices idx[0..n) by key (numpy argsort(kind='stable')). */
static void stable_argsort(const double *key, long long *idx, long long *tmp, long n)
{
    for (long i = 0; i < n; i++)
        idx[i] = i;
    for (long width = 1; width < n; width *= 2) {
        for (long lo = 0; lo < n; lo += 2 * width) {
            long mid = lo + width < n ? lo + width : n;
            long hi = lo + 2 * width < n ? lo + 2 * width : n;
            long a = lo, b = mid, o = lo;
            while (a < mid && b < hi)
                tmp[o++] = sort_less(key[idx[b]], key[idx[a]]) ? idx[b++] : idx[a++];
            while (a < mid)
                tmp[o++] = idx[a++];
            while (b < hi)
                tmp[o++] = idx[b++];
        }
        memcpy(idx, tmp, (size_t)n * sizeof(long long));
    }
}

static double clip01(double x)
{
    return x < 0.0 ? 0.0 : (x > 1.0 ? 1.0 : x);
}

/* F(s eta_top) of eta_step.delivered_bits with eta_top = eta_max everywhere. */
static double delivered_at(const double *weights, const double *phi1, double eta_value,
                           double *scratch, int n1)
{
    for (int n = 0; n < n1; n++)
        scratch[n] = weights[n] * log2(1.0 + phi1[n] * eta_value);
    return np_sum(scratch, n1);
}

/* The physics of the candidate kernel, per slot of path q: the squared distances (eq. 3),
 * the uplink rate R_u (Lemma 1), the harvested power (eq. 7a linear, eq. 7b sigmoid) and
 * the path-loss product d_su^alpha d_ud^alpha, as model.SlotDistances.  The harvest model
 * code has been checked (known_parameters). */
static void slot_terms(int n1, const double *p, const double *q, double *ru, double *ph,
                       double *path)
{
    for (int n = 0; n < n1; n++) {
        double xs = q[2 * n] - p[P_SX], ys = q[2 * n + 1] - p[P_SY];
        double xd = q[2 * n] - p[P_DX], yd = q[2 * n + 1] - p[P_DY];
        double d2s = p[P_ALT2] + (xs * xs + ys * ys);
        double d2d = p[P_ALT2] + (xd * xd + yd * yd);
        double p_in = p[P_SOURCE_POWER] * (p[P_REF_GAIN] * np_power(d2s, p[P_NEG_HALF_ALPHA]));
        ru[n] = p[P_BANDWIDTH] * log2(1.0 + p_in / p[P_UPLINK_NOISE]);
        if (p[P_HARVEST_MODEL] == PLAN_CANDIDATE_HARVEST_SIGMOID) {
            double logistic = 1.0 / (1.0 + exp(p[P_NEG_BETA] * p_in + p[P_BETA_NU]));
            ph[n] = p[P_H_SCALE] * (logistic - p[P_PHI]);
        } else {
            ph[n] = p[P_EFFICIENCY] * p_in;
        }
        path[n] = np_power(d2s, p[P_HALF_ALPHA]) * np_power(d2d, p[P_HALF_ALPHA]);
    }
}

/* The parameters are those this kernel reads (their count) with a harvest model it has. */
static int known_parameters(int nparams, const double *p)
{
    return nparams == P_COUNT && (p[P_HARVEST_MODEL] == PLAN_CANDIDATE_HARVEST_LINEAR
                                  || p[P_HARVEST_MODEL] == PLAN_CANDIDATE_HARVEST_SIGMOID);
}

int plan_candidate_slot_terms(int n1, int nparams, const double *p, const double *q,
                              double *ru, double *ph, double *path)
{
    if (n1 < 1)
        return PLAN_CANDIDATE_NO_MEMORY;
    if (!known_parameters(nparams, p))
        return PLAN_CANDIDATE_BAD_PARAMETERS;
    slot_terms(n1, p, q, ru, ph, path);
    return PLAN_CANDIDATE_OK;
}

/*
 * Evaluate one candidate path q (n1 x 2, row-major) from the run's current eta_in: the
 * rounds of Planner.polish (one when eta_in is eta_max everywhere, else two; each the
 * exact tau step, then the exact eta step), then the numbers of evaluate_plan.  Writes
 * tau, eta (n1) and out[R_COUNT]; returns 0, or 1 when the caller must evaluate the
 * candidate in Python (the greedy tau breaks (P1:b)), or 2 when memory ran out.
 */
int plan_candidate(int n1, int nparams, const double *p, const double *q,
                   const double *eta_in, double *tau, double *eta, double *out)
{
    if (n1 < 1)
        return PLAN_CANDIDATE_NO_MEMORY;
    if (!known_parameters(nparams, p))
        return PLAN_CANDIDATE_BAD_PARAMETERS;
    double *buf = malloc((size_t)n1 * 11 * sizeof(double));
    long long *order = malloc((size_t)n1 * 2 * sizeof(long long));
    if (!buf || !order) {
        free(buf);
        free(order);
        return PLAN_CANDIDATE_NO_MEMORY;
    }
    double *path = buf, *ru = buf + n1, *ph = buf + 2 * n1, *r = buf + 3 * n1;
    double *u = buf + 4 * n1, *e = buf + 5 * n1, *w = buf + 6 * n1;
    double *slack = buf + 7 * n1, *key = buf + 8 * n1, *scratch = buf + 9 * n1;
    double *phi1 = buf + 10 * n1;
    int status = PLAN_CANDIDATE_OK;

    slot_terms(n1, p, q, ru, ph, path);

    /* Planner.polish: one round when eta is eta_max everywhere, else two */
    int rounds = 1;
    for (int n = 0; n < n1; n++)
        if (eta_in[n] != p[P_ETA_MAX])
            rounds = 2;
    memcpy(eta, eta_in, (size_t)n1 * sizeof(double));
    for (int round = 0; round < rounds && status == PLAN_CANDIDATE_OK; round++) {
        /* Planner.tau_problem at the current eta */
        double cum = 0.0;
        for (int n = 0; n < n1; n++) {
            r[n] = p[P_SLOT_B] * log2(1.0 + p[P_THETA] * eta[n] * p[P_SOURCE_POWER] / path[n]);
            u[n] = p[P_SLOT] * ru[n];
            e[n] = p[P_SLOT] * ph[n];
            w[n] = e[n] + p[P_SLOT_PC];
            cum = n ? cum + e[n] : e[n];
            slack[n] = p[P_INITIAL] + cum;
            key[n] = -(r[n] / (w[n] > 0.0 ? w[n] : INFINITY));
            tau[n] = 0.0;
        }
        /* tau_step.tau_greedy, then tau_exact's check of (P1t:b) */
        stable_argsort(key, order, order + n1, n1);
        tau_greedy_fill(n1, r, w, order, slack, tau);
        double objective = 0.0, caching = 0.0;
        for (int n = 0; n < n1; n++) {
            tau[n] = clip01(tau[n]);
            objective += r[n] * tau[n];
            caching += (r[n] - u[n]) * tau[n];
        }
        if (!(p[P_CACHE] - caching >= 0.0) || !(objective == objective)) {
            status = PLAN_CANDIDATE_DECLINED;
            break;
        }
        /* tau_step._repair_energy */
        double margin_min = INFINITY;
        cum = 0.0;
        for (int n = 0; n < n1; n++) {
            double d = e[n] - w[n] * tau[n];
            cum = n ? cum + d : d;
            double m = p[P_INITIAL] + cum;
            margin_min = m < margin_min ? m : margin_min;
            scratch[n] = m;
        }
        if (!(margin_min >= 0.0)) {
            memcpy(key, scratch, (size_t)n1 * sizeof(double));     /* the margins at entry */
            for (int n = 0; n < n1; n++) {
                if (!(key[n] < 0.0))
                    continue;
                cum = 0.0;
                for (int i = 0; i <= n; i++) {
                    double d = e[i] - w[i] * tau[i];
                    cum = i ? cum + d : d;
                }
                double deficit = -(p[P_INITIAL] + cum);
                if (deficit <= 0.0)
                    continue;
                for (int i = n; i >= 0; i--) {
                    if (tau[i] > 0.0) {
                        double cut = deficit * (1.0 + 1e-12) / w[i] + 1e-15;
                        cut = tau[i] < cut ? tau[i] : cut;
                        tau[i] -= cut;
                        deficit -= cut * w[i];
                        if (deficit <= 0.0)
                            break;
                    }
                }
            }
            for (int n = 0; n < n1; n++)
                tau[n] = clip01(tau[n]);
        }
        /* Planner.eta_step, eta_step.eta_exact */
        double *weights = key;
        for (int n = 0; n < n1; n++) {
            weights[n] = p[P_BANDWIDTH] * tau[n] * p[P_SLOT];
            phi1[n] = p[P_THETA_PS] / path[n];
            scratch[n] = tau[n] * p[P_SLOT] * ru[n];
        }
        double cap = np_sum(scratch, n1) + p[P_CACHE];
        double scale = 1.0;
        if (!(delivered_at(weights, phi1, p[P_ETA_MAX], scratch, n1) <= cap)) {
            if (cap <= 0.0) {
                scale = 0.0;
            } else {
                double lo = 0.0, hi = 1.0;
                for (int it = 0; it < 60; it++) {
                    double mid = 0.5 * (lo + hi);
                    if (delivered_at(weights, phi1, mid * p[P_ETA_MAX], scratch, n1) <= cap)
                        lo = mid;
                    else
                        hi = mid;
                }
                scale = lo;
            }
        }
        for (int n = 0; n < n1; n++)
            eta[n] = scale == 1.0 ? p[P_ETA_MAX] : scale * p[P_ETA_MAX];
    }

    if (status == PLAN_CANDIDATE_OK) {
        /* evaluate.evaluate_plan (the numbers; candidate.py turns them into verdicts) */
        for (int n = 0; n < n1; n++)
            scratch[n] = tau[n] * p[P_SLOT]
                * (p[P_BANDWIDTH] * log2(1.0 + p[P_THETA] * eta[n] * p[P_SOURCE_POWER] / path[n]));
        out[R_DELIVERED] = np_sum(scratch, n1);
        for (int n = 0; n < n1; n++)
            scratch[n] = tau[n] * p[P_SLOT] * ru[n];
        out[R_UPLINK] = np_sum(scratch, n1);
        double speed = -INFINITY;
        for (int n = 0; n + 1 < n1; n++) {
            double hx = q[2 * n + 2] - q[2 * n], hy = q[2 * n + 3] - q[2 * n + 1];
            double v = sqrt(hx * hx + hy * hy) - p[P_STEP];
            speed = (v > speed || v != v) ? v : speed;
        }
        out[R_SPEED] = n1 > 1 ? speed : 0.0;
        double x0 = q[0] - p[P_START_X], y0 = q[1] - p[P_START_Y];
        double x1 = q[2 * n1 - 2] - p[P_END_X], y1 = q[2 * n1 - 1] - p[P_END_Y];
        double end0 = sqrt(x0 * x0 + y0 * y0), end1 = sqrt(x1 * x1 + y1 * y1);
        out[R_END] = end0 > end1 ? end0 : end1;
        double cum = 0.0, energy = -INFINITY;
        for (int n = 0; n < n1; n++) {
            double d = (1.0 - tau[n]) * p[P_SLOT] * ph[n] - tau[n] * p[P_SLOT] * p[P_CIRCUIT];
            cum = n ? cum + d : d;
            double v = -(p[P_INITIAL] + cum);
            energy = (v > energy || v != v) ? v : energy;
        }
        out[R_ENERGY] = energy;
        out[R_USED] = np_sum(tau, n1) * p[P_SLOT] * p[P_CIRCUIT];
        double tau_v = -INFINITY, tau_hi = -INFINITY, eta_v = -INFINITY, eta_hi = -INFINITY;
        for (int n = 0; n < n1; n++) {
            tau_v = -tau[n] > tau_v ? -tau[n] : tau_v;
            tau_hi = tau[n] - 1.0 > tau_hi ? tau[n] - 1.0 : tau_hi;
            eta_v = -eta[n] > eta_v ? -eta[n] : eta_v;
            eta_hi = eta[n] - p[P_ETA_MAX] > eta_hi ? eta[n] - p[P_ETA_MAX] : eta_hi;
        }
        out[R_TAU] = tau_v > tau_hi ? tau_v : tau_hi;
        out[R_ETA] = eta_v > eta_hi ? eta_v : eta_hi;
    }
    free(buf);
    free(order);
    return status;
}
