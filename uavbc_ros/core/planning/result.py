"""Result object of the planner (Algorithms 1 and 2)."""

from __future__ import annotations

import dataclasses
import enum
import typing

import numpy as np

from ..evaluate import delivered_bits_per_slot, PlanEvaluation
from ..model import downlink_rate_bps, energy_margin_j, harvested_energy_j

if typing.TYPE_CHECKING:   # pragma: no cover
    from ..model import Scenario

#: Version of the ``uavbc plan --out`` JSON layout (:meth:`PlanResult.to_json_dict`).
#: 2 added ``schema_version``, ``slot_start_s`` and the per-slot arrays ``harvested_energy_j``,
#: ``stored_energy_j``, ``backscatter_rate_bps`` and ``bits_per_slot``; every field of
#: version 1 is unchanged.
SCHEMA_VERSION = 2


class PlanStatus(str, enum.Enum):
    """Outcome of a plan.

    * ``optimal``: BCD converged (relative change below ``solver.tolerance``) and every true
      constraint holds.
    * ``max_iterations`` / ``time_limit`` / ``cancelled``: stopped early (iteration budget,
      ``solver.time_limit_s``, or a :class:`.cancel.CancelToken`); the plan returned still
      meets every true constraint.
    * ``infeasible``: no plan meeting every true constraint was found (usually the demand S
      cannot be met, or the end point cannot be reached in time); ``best_objective_bits`` is
      the best value achieved while relaxing the violated constraints.
    * ``solver_error``: a subproblem failed on every backend.
    """

    OPTIMAL = 'optimal'
    MAX_ITERATIONS = 'max_iterations'
    TIME_LIMIT = 'time_limit'
    CANCELLED = 'cancelled'
    INFEASIBLE = 'infeasible'
    SOLVER_ERROR = 'solver_error'


class Evaluated:
    """The verdict of a plan (one UB or a fleet), read from its ``evaluation``."""

    evaluation: typing.Any

    @property
    def feasible(self) -> bool:
        """Every true constraint holds (P1/P2; for a fleet also time sharing, separation)."""
        return self.evaluation.feasible

    @property
    def objective_bits(self) -> float:
        """Bits delivered over the backscatter link (P1:a; for a fleet the sum over UBs)."""
        return self.evaluation.objective_bits

    @property
    def served_bits(self) -> float:
        """Objective plus the cached part: the paper's 'total throughput' (docs/model.md D2)."""
        return self.evaluation.served_bits


@dataclasses.dataclass
class PlanResult(Evaluated):
    """Plan (q, tau, eta) with its objective, history and true-constraint verdicts.

    Shapes: ``q_xy_m`` (N + 1, 2), ``tau`` and ``eta`` (N + 1,).  ``history_bits[j]`` is the
    true objective (P1:a) after BCD iteration j (index 0: the initial plan); it never
    decreases.  ``solve_time_s`` counts planning only.  ``scenario`` is the scenario that
    was planned (after the scheme's change, e.g. sigma = 0 for ``no-cache``); the per-slot
    arrays (:attr:`harvested_energy_j`, :attr:`stored_energy_j`,
    :attr:`backscatter_rate_bps`, :attr:`bits_per_slot`, shape (N + 1,)) are computed from
    it.  For a re-plan (``first_slot`` = k > 0) they cover the re-planned slots k..N.
    """

    status: PlanStatus
    q_xy_m: np.ndarray
    tau: np.ndarray
    eta: np.ndarray
    evaluation: PlanEvaluation
    history_bits: list[float]
    iterations: int
    solve_time_s: float
    scheme: str = 'proposed'
    message: str = ''
    timings_s: dict[str, float] = dataclasses.field(default_factory=dict)
    first_slot: int = 0
    scenario: 'Scenario | None' = dataclasses.field(default=None, repr=False, compare=False)

    def _planned(self) -> tuple['Scenario', np.ndarray, np.ndarray, np.ndarray]:
        """Scenario and the (q, tau, eta) it was planned for (slots first_slot..N)."""
        if self.scenario is None:
            raise ValueError('this PlanResult has no scenario: the per-slot arrays need one '
                             '(plans from plan_mission and Planner.plan have it)')
        k = self.first_slot
        return self.scenario, self.q_xy_m[k:], self.tau[k:], self.eta[k:]

    @property
    def slot_start_s(self) -> np.ndarray:
        """Mission time at the start of each slot, n delta_t [s]."""
        sc = self._planned()[0]
        return (self.first_slot + np.arange(sc.num_slots + 1)) * sc.slot_s

    @property
    def harvested_energy_j(self) -> np.ndarray:
        """Energy harvested in each slot, (1 - tau_n) delta_t P_h(q_n) [J] (eq. 7)."""
        sc, q, tau, _ = self._planned()
        return harvested_energy_j(sc, q, tau)

    @property
    def stored_energy_j(self) -> np.ndarray:
        """Energy stored at the end of each slot [J]: E_0 + harvested - used (eq. 8).

        The plan's energy-causality margin (P1:d / P2:c holds when every entry is >= 0).
        The planning model has no buffer capacity; the executed buffer also spills above
        ``buffer.capacity_j``.
        """
        sc, q, tau, _ = self._planned()
        return energy_margin_j(sc, q, tau)

    @property
    def backscatter_rate_bps(self) -> np.ndarray:
        """Backscatter rate R_d^n while backscattering in each slot [bit/s] (Lemma 1)."""
        sc, q, _, eta = self._planned()
        return downlink_rate_bps(sc, q, eta)

    @property
    def bits_per_slot(self) -> np.ndarray:
        """Bits delivered in each slot, tau_n delta_t R_d^n [bit] (the terms of P1:a)."""
        sc, q, tau, eta = self._planned()
        return delivered_bits_per_slot(sc, q, tau, eta)

    def to_json_dict(self) -> dict:
        """JSON-ready dictionary with the fields of ``uavbc plan --out``.

        ``schema_version`` is :data:`SCHEMA_VERSION`; the per-slot arrays are present when
        the result has its scenario.
        """
        data = {
            'schema_version': SCHEMA_VERSION,
            'status': self.status.value,
            'feasible': bool(self.feasible),
            'scheme': self.scheme,
            'message': self.message,
            'objective_bits': float(self.objective_bits),
            'served_bits': float(self.served_bits),
            'uplink_bits': float(self.evaluation.uplink_bits),
            'iterations': int(self.iterations),
            'first_slot': int(self.first_slot),
            'solve_time_s': float(self.solve_time_s),
            'timings_s': {k: float(v) for k, v in self.timings_s.items()},
            'history_bits': [float(v) for v in self.history_bits],
            'q_xy_m': [[float(x), float(y)] for x, y in self.q_xy_m],
            'tau': [float(v) for v in self.tau],
            'eta': [float(v) for v in self.eta],
            'constraints': {k: c.as_dict() for k, c in self.evaluation.constraints.items()},
        }
        if self.scenario is not None:
            for name in ('slot_start_s', 'harvested_energy_j', 'stored_energy_j',
                         'backscatter_rate_bps', 'bits_per_slot'):
                data[name] = [float(v) for v in getattr(self, name)]
        return data
