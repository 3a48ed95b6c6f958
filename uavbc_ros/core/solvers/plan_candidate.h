/*
 * Compiled evaluation of one line-search candidate (uavbc_ros/core/_plan_candidate.c):
 * the C API that uavbc_ros/core/candidate.py calls with ctypes.
 *
 * The scenario parameters are one array of doubles in the order of
 * PLAN_CANDIDATE_PARAMETERS, which is generated (with the harvest model codes) from its one
 * definition, uavbc_ros/core/physics/kernel_layout.py, by scripts/gen_kernel_layout.py;
 * plan_candidate_parameter_names() returns their names (comma separated) so that the
 * caller checks them, and every call passes their count, which the kernel checks.  A
 * harvest model the kernel does not implement is refused (PLAN_CANDIDATE_BAD_PARAMETERS),
 * never computed as another one.
 */

#ifndef UAVBC_PLAN_CANDIDATE_H
#define UAVBC_PLAN_CANDIDATE_H

/* BEGIN generated from uavbc_ros/core/physics/kernel_layout.py */
/* X(index, name): the parameters in the order of the array */
#define PLAN_CANDIDATE_PARAMETERS(X)                                                    \
    X(P_ALT2, "altitude_m2")                                                            \
    X(P_SX, "source_x_m")                                                               \
    X(P_SY, "source_y_m")                                                               \
    X(P_DX, "destination_x_m")                                                          \
    X(P_DY, "destination_y_m")                                                          \
    X(P_HALF_ALPHA, "half_alpha")                                                       \
    X(P_NEG_HALF_ALPHA, "neg_half_alpha")                                               \
    X(P_REF_GAIN, "ref_gain")                                                           \
    X(P_SOURCE_POWER, "source_power_w")                                                 \
    X(P_UPLINK_NOISE, "uplink_noise_w")                                                 \
    X(P_BANDWIDTH, "bandwidth_hz")                                                      \
    X(P_SLOT, "slot_s")                                                                 \
    X(P_SLOT_B, "slot_bandwidth")                                                       \
    X(P_HARVEST_MODEL, "harvest_model")                                                 \
    X(P_EFFICIENCY, "efficiency")                                                       \
    X(P_NEG_BETA, "neg_beta_per_w")                                                     \
    X(P_BETA_NU, "beta_nu")                                                             \
    X(P_H_SCALE, "harvest_scale_w")                                                     \
    X(P_PHI, "sigmoid_phi")                                                             \
    X(P_SLOT_PC, "slot_circuit_j")                                                      \
    X(P_CIRCUIT, "circuit_power_w")                                                     \
    X(P_INITIAL, "initial_energy_j")                                                    \
    X(P_CACHE, "cache_budget_bits")                                                     \
    X(P_THETA, "theta")                                                                 \
    X(P_THETA_PS, "theta_source_power_w")                                               \
    X(P_ETA_MAX, "eta_max")                                                             \
    X(P_STEP, "step_m")                                                                 \
    X(P_START_X, "start_x_m")                                                           \
    X(P_START_Y, "start_y_m")                                                           \
    X(P_END_X, "end_x_m")                                                               \
    X(P_END_Y, "end_y_m")

/* values of the parameter harvest_model (HarvestModel.kernel_code) */
#define PLAN_CANDIDATE_HARVEST_LINEAR 0.0   /* harvest.model: linear */
#define PLAN_CANDIDATE_HARVEST_SIGMOID 1.0  /* harvest.model: nonlinear */
/* END generated */

/* return codes */
enum {
    PLAN_CANDIDATE_OK = 0,
    PLAN_CANDIDATE_DECLINED = 1,          /* the greedy's tau breaks (P1:b): Python decides */
    PLAN_CANDIDATE_NO_MEMORY = 2,         /* or n1 < 1 */
    PLAN_CANDIDATE_BAD_PARAMETERS = 3     /* wrong count, or a harvest model it lacks */
};

const char *plan_candidate_parameter_names(void);

/* Exact (tau, eta) of candidate path q (n1 x 2) from the run's eta_in, and the numbers of
 * evaluate_plan in out[8] (delivered, uplink, speed, end, energy, used, tau, eta). */
int plan_candidate(int n1, int nparams, const double *p, const double *q,
                   const double *eta_in, double *tau, double *eta, double *out);

/* The per-slot physics the kernel evaluates itself: uplink rate ru (bit/s), harvested
 * power ph (W) and the path-loss product (n1 each), for the tests against the Python
 * definitions. */
int plan_candidate_slot_terms(int n1, int nparams, const double *p, const double *q,
                              double *ru, double *ph, double *path);

#endif
