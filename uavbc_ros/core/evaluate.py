"""Evaluate any plan (q, tau, eta) against the TRUE constraints of P1 / P2.

Every plan the planner returns is re-checked here in SI units (docs/model.md D6 and 3.8):
the convex subproblems are approximations, so only this check decides whether a plan may
be flown.
"""

from __future__ import annotations

import dataclasses
import math
import typing

import numpy as np

from .model import (downlink_rate_bps, energy_margin_j, harvest_power_at, Scenario,
                    SlotDistances, uplink_rate_at)
from .model.acceleration import excess_m as accel_excess_m

#: Absolute tolerances of the true-constraint checks, in the constraint's own unit.
POSITION_TOL_M = 1e-6
ENERGY_TOL_J = 1e-12
BITS_TOL = 1e-3
RATIO_TOL = 1e-9
#: Energy causality (eq. 8) also tolerates, at slot n, this many machine epsilons of
#: sum_{i<=n} delta_t (P_h,i + P_c): the energy a slot could harvest or use.  A schedule's
#: tau is a float: near 1 its spacing is eps / 2, so the energy (1 - tau_i) delta_t P_h,i
#: of a slot is defined only to eps / 2 of delta_t P_h,i.  Close to the source at a
#: micro-metre altitude P_h is 4.5e9 W, one such step is 2.5e-7 J, and no schedule can be
#: exact to ENERGY_TOL_J; at ordinary geometry (10 m altitude) the term is below 1e-19 J
#: per slot and the judge is unchanged.  Margins short by more than what the schedule's
#: floats can express stay violations.
ENERGY_EPS_TOL = 4.0
_EPS = float(np.finfo(float).eps)


@dataclasses.dataclass(frozen=True)
class ConstraintCheck:
    """Verdict of one true constraint: does it hold, and by how much is it violated.

    ``max_violation`` is in ``unit`` and is <= 0 when the constraint holds with margin.
    """

    holds: bool
    max_violation: float
    unit: str
    equation: str

    def as_dict(self) -> dict:
        """JSON-ready form."""
        return {'holds': bool(self.holds), 'max_violation': float(self.max_violation),
                'unit': self.unit, 'equation': self.equation}


@dataclasses.dataclass(frozen=True)
class PlanEvaluation:
    """Objective and true-constraint verdicts of a plan.

    ``objective_bits`` is (P1:a): B sum_n tau_n delta_t log2(1 + ...), the bits delivered
    over the backscatter link.  ``served_bits`` adds the cached sigma S bits (the metric the
    paper plots, docs/model.md D2).
    """

    objective_bits: float
    served_bits: float
    uplink_bits: float
    constraints: dict[str, ConstraintCheck]

    @property
    def feasible(self) -> bool:
        """Return True when every true constraint holds."""
        return all(c.holds for c in self.constraints.values())

    def failed(self) -> list[str]:
        """Names of the constraints that do not hold."""
        return [name for name, c in self.constraints.items() if not c.holds]


def _norm(v: np.ndarray) -> float:
    """np.linalg.norm of a 1-D vector (its computation: the square root of v . v)."""
    return math.sqrt(float(v.dot(v)))


def delivered_bits_per_slot(sc: Scenario, q: np.ndarray, tau: np.ndarray, eta: np.ndarray,
                            d2: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """tau_n delta_t R_d^n: bits delivered in each slot (terms of P1:a); shape (N + 1,)."""
    if isinstance(d2, SlotDistances):
        return np.asarray(tau) * sc.slot_s * (sc.bandwidth_hz
                                              * np.log2(1.0 + d2.downlink_snr(eta)))
    d2s, d2d = d2 if d2 is not None else (None, None)
    return np.asarray(tau) * sc.slot_s * downlink_rate_bps(sc, q, eta, d2s, d2d)


def evaluate_plan(sc: Scenario, q: np.ndarray, tau: np.ndarray, eta: np.ndarray,
                  check_demand: bool = True,
                  d2: tuple[np.ndarray, np.ndarray] | None = None) -> PlanEvaluation:
    """Objective and every true constraint of P1 (linear EH) or P2 (sigmoid EH).

    Parameters
    ----------
    sc : Scenario
        Scenario parameters (geometry, radio, energy harvesting, caching).
    q : ndarray, shape (N + 1, 2)
        Horizontal positions q_0..q_N [m].
    tau, eta : ndarray, shape (N + 1,)
        Time-splitting ratios and reflection coefficients per slot.
    check_demand : bool
        Include (P1:c) delivered >= S.
    d2 : (ndarray, ndarray), optional
        ``model.squared_distances(sc, q)`` when the caller has them (same result).

    """
    q = np.asarray(q, dtype=float)
    tau = np.asarray(tau, dtype=float)
    eta = np.asarray(eta, dtype=float)
    n1 = sc.num_slots + 1
    if q.shape != (n1, 2) or tau.shape != (n1,) or eta.shape != (n1,):
        raise ValueError('plan shapes must be q ({0}, 2), tau ({0},), eta ({0},); got {1}, '
                         '{2}, {3}'.format(n1, q.shape, tau.shape, eta.shape))
    d2s = d2[0] if d2 is not None else None
    # ndarray methods rather than np.sum / np.max / np.linalg.norm: the same reductions
    # without the dispatch (this runs for every line-search candidate of the planner)
    delivered = float(delivered_bits_per_slot(sc, q, tau, eta, d2).sum())
    uplink = float((tau * sc.slot_s * uplink_rate_at(sc, q, d2)).sum())
    if n1 > 1:
        hop = q[1:] - q[:-1]
        step = np.sqrt(np.add.reduce(hop * hop, axis=1))     # np.linalg.norm(..., axis=1)
    else:
        step = np.zeros(0)
    speed_v = float((step - sc.step_m).max()) if step.size else 0.0
    end_v = max(_norm(q[0] - sc.start_xy_m), _norm(q[-1] - sc.end_xy_m))
    power = harvest_power_at(sc, q, d2)
    margin = energy_margin_j(sc, q, tau, d2s, power)
    used = float(tau.sum() * sc.slot_s * sc.circuit_power_w)
    energy_v = float((-margin).max())
    resolution = (ENERGY_EPS_TOL * _EPS * sc.slot_s) * np.cumsum(
        power + sc.circuit_power_w)
    energy_beyond = float((-margin - resolution).max())
    tau_v = float(max((-tau).max(), (tau - 1.0).max()))
    eta_v = float(max((-eta).max(), (eta - sc.eta_max).max()))
    accel_v = accel_excess_m(sc, q) if sc.max_accel_mps2 > 0.0 else 0.0
    return plan_verdicts(sc, PlanNumbers(delivered, uplink, speed_v, end_v, energy_v, used,
                                         tau_v, eta_v, accel_v), check_demand, energy_beyond)


class PlanNumbers(typing.NamedTuple):
    """The quantities the true-constraint verdicts of :func:`evaluate_plan` are made of.

    ``delivered_bits`` (P1:a) and ``uplink_bits``; the largest violations ``speed_m`` (step
    minus V_max delta_t, eq. 1), ``endpoints_m`` (eq. 2), ``energy_j`` (minus the smallest
    energy margin, eq. 8), ``tau_bounds``, ``eta_bounds`` and ``acceleration_m`` (largest
    |q_{n+1} - 2 q_n + q_{n-1}| minus a_max delta_t^2, docs/model.md D11; 0 when a_max =
    0, and then no ``acceleration`` verdict); ``circuit_energy_j`` the
    energy the schedule uses (the scale of the energy tolerance).  Also computed compiled
    for the planner's line-search candidates (:mod:`.candidate`).
    """

    delivered_bits: float
    uplink_bits: float
    speed_m: float
    endpoints_m: float
    energy_j: float
    circuit_energy_j: float
    tau_bounds: float
    eta_bounds: float
    acceleration_m: float = 0.0


def plan_verdicts(sc: Scenario, x: PlanNumbers, check_demand: bool = True,
                  energy_beyond_j: float | None = None) -> PlanEvaluation:
    """Objective and the verdict of every true constraint from a plan's numbers.

    ``energy_beyond_j`` is the largest energy shortfall beyond the float resolution of the
    schedule (:data:`ENERGY_EPS_TOL`), computed by :func:`evaluate_plan`; without it
    (the compiled line-search candidates) the raw shortfall ``x.energy_j`` is judged,
    which is never more lenient.  ``max_violation`` is always the raw shortfall.
    """
    delivered = x.delivered_bits
    beyond = x.energy_j if energy_beyond_j is None else energy_beyond_j
    checks: dict[str, ConstraintCheck] = {}
    checks['speed'] = ConstraintCheck(x.speed_m <= POSITION_TOL_M, x.speed_m, 'm',
                                      'P1:e / eq. 1')
    checks['endpoints'] = ConstraintCheck(x.endpoints_m <= POSITION_TOL_M, x.endpoints_m,
                                          'm', 'P1:f / eq. 2')
    if sc.max_accel_mps2 > 0.0:
        # judged in metres of second difference (as speed), reported in m/s^2
        checks['acceleration'] = ConstraintCheck(
            x.acceleration_m <= POSITION_TOL_M, x.acceleration_m / sc.slot_s ** 2, 'm/s^2',
            'docs/model.md D11, |q_{n+1} - 2 q_n + q_{n-1}| <= a_max delta_t^2, at rest at '
            'the ends')
    checks['energy_causality'] = ConstraintCheck(
        beyond <= ENERGY_TOL_J + 1e-9 * x.circuit_energy_j, x.energy_j, 'J',
        'P1:d / P2:c / eq. 8, one per slot')
    cache_v = delivered - (x.uplink_bits + sc.cache_budget_bits)
    checks['caching'] = ConstraintCheck(cache_v <= BITS_TOL + 1e-9 * delivered, cache_v, 'bit',
                                        'P1:b')
    if check_demand:
        demand_v = sc.demand_bits - delivered
        checks['demand'] = ConstraintCheck(demand_v <= BITS_TOL + 1e-9 * sc.demand_bits,
                                           demand_v, 'bit', 'P1:c')
    checks['tau_bounds'] = ConstraintCheck(x.tau_bounds <= RATIO_TOL, x.tau_bounds, '',
                                           'P1:g')
    checks['eta_bounds'] = ConstraintCheck(x.eta_bounds <= RATIO_TOL, x.eta_bounds, '',
                                           'P1:h')
    return PlanEvaluation(objective_bits=delivered, served_bits=delivered + sc.cached_bits,
                          uplink_bits=x.uplink_bits, constraints=checks)
