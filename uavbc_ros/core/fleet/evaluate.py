"""True constraints of the fleet problem, per UB and for the fleet (docs/model.md, Fleets).

Per UB: every verdict of :func:`..evaluate.evaluate_plan` except the demand (speed, end
points, acceleration, energy causality of its own buffer, its caching constraint
D_k <= U_k + sigma_k S, tau and eta bounds).  For the fleet: ``time_sharing``
(sum_k tau_{k,n} <= 1 in every slot), ``separation`` (|q_{k,n} - q_{j,n}| >= d_min for
every pair and slot) and ``demand`` (sum_k D_k >= S).
"""

from __future__ import annotations

import dataclasses
import itertools
from typing import Sequence

import numpy as np

from .scenario import FleetScenario
from ..evaluate import (BITS_TOL, ConstraintCheck, evaluate_plan, PlanEvaluation,
                        POSITION_TOL_M, RATIO_TOL)


@dataclasses.dataclass(frozen=True)
class FleetEvaluation:
    """Objective sum_k D_k and the verdicts of every true constraint of the fleet.

    ``ubs[k]`` is UB k's :class:`..evaluate.PlanEvaluation` (without the demand);
    ``constraints`` the fleet's own verdicts.  ``min_separation_m`` is the smallest
    distance between two UBs over all slots (inf for K = 1).
    """

    ubs: tuple[PlanEvaluation, ...]
    constraints: dict[str, ConstraintCheck]
    cached_bits: float
    min_separation_m: float

    @property
    def objective_bits(self) -> float:
        """Bits the fleet delivers over the backscatter links, sum_k D_k."""
        return float(sum(ev.objective_bits for ev in self.ubs))

    @property
    def served_bits(self) -> float:
        """Delivered plus the cached parts sum_k sigma_k S (docs/model.md D2)."""
        return self.objective_bits + self.cached_bits

    @property
    def feasible(self) -> bool:
        """Every per-UB and every fleet constraint holds."""
        return all(ev.feasible for ev in self.ubs) and all(
            c.holds for c in self.constraints.values())

    def failed(self) -> list[str]:
        """Names of the violated constraints, ``ub<k>.<name>`` for per-UB ones."""
        out = ['ub{}.{}'.format(k, name) for k, ev in enumerate(self.ubs)
               for name in ev.failed()]
        return out + [name for name, c in self.constraints.items() if not c.holds]


def separation_m(q_list: Sequence[np.ndarray]) -> np.ndarray:
    """Smallest distance to another UB at each slot, shape (N + 1,) (inf for K = 1)."""
    n1 = q_list[0].shape[0]
    out = np.full(n1, np.inf)
    for i, j in itertools.combinations(range(len(q_list)), 2):
        out = np.minimum(out, np.linalg.norm(q_list[i] - q_list[j], axis=1))
    return out


def evaluate_fleet(fsc: FleetScenario, q_list: Sequence[np.ndarray],
                   tau_list: Sequence[np.ndarray], eta_list: Sequence[np.ndarray],
                   check_demand: bool = True, ubs: Sequence[PlanEvaluation] | None = None
                   ) -> FleetEvaluation:
    """Judge a fleet plan (one (q, tau, eta) per UB) by the true constraints.

    ``ubs``: the per-UB evaluations when the caller has them (same result).
    """
    if ubs is None:
        ubs = [evaluate_plan(sc, q, tau, eta, check_demand=False)
               for sc, q, tau, eta in zip(fsc.ubs, q_list, tau_list, eta_list)]
    checks: dict[str, ConstraintCheck] = {}
    total_tau = np.sum(np.asarray(tau_list, dtype=float), axis=0)
    share_v = float((total_tau - 1.0).max())
    checks['time_sharing'] = ConstraintCheck(share_v <= RATIO_TOL, share_v, '',
                                             'sum_k tau_k,n <= 1 (fleet)')
    gap = separation_m(q_list)
    closest = float(gap.min())
    if fsc.size > 1:
        sep_v = fsc.min_separation_m - closest
        checks['separation'] = ConstraintCheck(sep_v <= POSITION_TOL_M, sep_v, 'm',
                                               '|q_k,n - q_j,n| >= d_min (fleet)')
    delivered = float(sum(ev.objective_bits for ev in ubs))
    if check_demand:
        demand_v = fsc.demand_bits - delivered
        checks['demand'] = ConstraintCheck(demand_v <= BITS_TOL + 1e-9 * fsc.demand_bits,
                                           demand_v, 'bit', 'sum_k D_k >= S (P1:c, fleet)')
    return FleetEvaluation(tuple(ubs), checks, fsc.cached_bits, closest)
