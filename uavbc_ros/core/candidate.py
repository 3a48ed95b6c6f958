"""Exact tau and eta steps and the true-constraint check of one candidate path, compiled.

The planner's line search (and its transit-slot snapping) evaluates every candidate
trajectory q the same way: the exact tau step (P1^tau / P2^tau, eqs. 19-22, by the
polymatroid greedy of :func:`.tau_step.tau_greedy`), the exact eta step (P1^eta, eqs.
33-35, :func:`.eta_step.eta_exact`), one or two rounds as :meth:`.planner.Planner._polish`
decides, then :func:`.evaluate.evaluate_plan`.  ``_plan_candidate.c`` does all of it in one
call with the same operations in the same order as that Python code (the same bits,
test_candidate.py), about 60 instead of 250 microseconds per candidate at N = 200.

It covers the planner's default case only: (P1:b) implied (:func:`.trajectory_step.
caching_implied`), ``solver.tau_method`` and ``solver.eta_method`` both ``exact``, tau
free (not the fixed-tau benchmark).  :func:`scenario_parameters` returns None otherwise,
and :func:`evaluate_candidate` returns None when the compiled greedy's tau breaks (P1:b)
(the LP is then needed); the caller then runs the Python code.
"""

from __future__ import annotations

import numpy as np

from . import slot_ipm
from .evaluate import plan_verdicts, PlanEvaluation, PlanNumbers
from .model import Scenario
from .trajectory_step import caching_implied


def scenario_parameters(sc: Scenario, tau_method: str = 'exact', eta_method: str = 'exact',
                        fixed_tau: bool = False) -> np.ndarray | None:
    """Return the scalars ``_plan_candidate.c`` reads (its P_* layout), or None.

    None when the compiled evaluation does not apply (see the module docstring).

    Each is computed with the Python expression the numpy code evaluates, so that the
    compiled arithmetic starts from the same bits.
    """
    if (slot_ipm.PLAN_CANDIDATE is None or fixed_tau or tau_method != 'exact'
            or eta_method != 'exact' or not caching_implied(sc)):
        return None
    sigmoid = sc.harvest_model != 'linear'
    phi = sc.sigmoid_phi if sigmoid else 0.0
    values = [
        sc.altitude_m ** 2, sc.source_xy_m[0], sc.source_xy_m[1],
        sc.destination_xy_m[0], sc.destination_xy_m[1],
        sc.path_loss_exponent / 2.0, -sc.path_loss_exponent / 2.0, sc.ref_gain,
        sc.source_power_w, sc.uplink_noise_w, sc.bandwidth_hz, sc.slot_s,
        sc.slot_s * sc.bandwidth_hz, 1.0 if sigmoid else 0.0,
        sc.efficiency, -sc.beta_per_w, sc.beta_per_w * sc.nu_w,
        sc.max_harvest_w / (1.0 - phi) if sigmoid else 0.0, phi,
        sc.slot_s * sc.circuit_power_w, sc.circuit_power_w,
        sc.initial_energy_j, sc.cache_budget_bits, sc.theta, sc.theta * 1.0 * sc.source_power_w,
        sc.eta_max, sc.step_m, sc.start_xy_m[0], sc.start_xy_m[1],
        sc.end_xy_m[0], sc.end_xy_m[1]]
    return np.array(values, dtype=np.float64)


def evaluate_candidate(sc: Scenario, params: np.ndarray, q: np.ndarray, eta: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray, PlanEvaluation] | None:
    """Exact (tau, eta) on path ``q`` from the run's coefficients ``eta``, and their verdicts.

    Equal to ``Planner._polish`` followed by ``evaluate_plan(..., check_demand=False)``;
    None when the Python code must decide (see the module docstring).  ``params`` from
    :func:`scenario_parameters`; ``q`` shape (N + 1, 2), ``eta`` shape (N + 1,).
    """
    n1 = sc.num_slots + 1
    q = slot_ipm._contiguous(q, np.float64)
    eta = slot_ipm._contiguous(eta, np.float64)
    if q.shape != (n1, 2) or eta.shape != (n1,):
        raise ValueError('candidate shapes must be q ({0}, 2), eta ({0},); got {1}, {2}'
                         .format(n1, q.shape, eta.shape))
    tau_out = np.empty(n1)
    eta_out = np.empty(n1)
    out = np.empty(8)
    status = slot_ipm.PLAN_CANDIDATE(n1, params.ctypes.data, q.ctypes.data, eta.ctypes.data,
                                     tau_out.ctypes.data, eta_out.ctypes.data,
                                     out.ctypes.data)
    if status != 0:
        return None
    return tau_out, eta_out, plan_verdicts(sc, PlanNumbers(*out.tolist()), False)
