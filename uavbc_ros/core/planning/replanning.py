"""Replanning: the rest of a mission from the slot and position reached (online use).

:func:`remaining_scenario` shortens the scenario to the slots left, with the demand and
the cache credit reduced by what the previous plan delivered; :func:`replan` warm-starts
the BCD from the remaining part of the previous plan.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .planner import Planner, SolverOptions
from .result import PlanResult
from .trajectory_step import enforce_speed
from ..config import Config
from ..model import downlink_snr, Scenario, straight_line, uplink_rate_bps


def remaining_scenario(sc: Scenario, previous: PlanResult, slot_index: int,
                       position_xy_m, energy_j: float) -> Scenario:
    """Scenario of the rest of the mission from slot ``slot_index`` at ``position_xy_m``.

    The demand still to deliver and the cache credit of (P1:b) are reduced by what the
    previous plan delivered (and received) in the slots already flown.  With an
    acceleration limit the UB is taken to move at the previous plan's velocity of slot
    k - 1 (``before_xy_m``, docs/model.md D11), not at rest.
    """
    k = int(slot_index)
    past = slice(0, k)
    q_past = previous.q_xy_m[past]
    delivered = float(np.sum(previous.tau[past] * sc.slot_s * sc.bandwidth_hz
                             * np.log2(1.0 + downlink_snr(sc, q_past, previous.eta[past]))))
    uplink = float(np.sum(previous.tau[past] * sc.slot_s * uplink_rate_bps(sc, q_past)))
    credit = sc.cache_budget_bits + uplink - delivered
    position = np.asarray(position_xy_m, dtype=float)
    before = None
    if sc.accel_step_m > 0.0 and k >= 1:
        # the UB flies on at the previous plan's velocity of slot k - 1 (D11): q_{-1}
        before = position - (previous.q_xy_m[k] - previous.q_xy_m[k - 1])
    return sc.replace(start_xy_m=position, before_xy_m=before,
                      num_slots=sc.num_slots - k,
                      initial_energy_j=max(float(energy_j), 0.0),
                      demand_bits=max(sc.demand_bits - delivered, 0.0),
                      cache_credit_bits=max(credit, 0.0))


def replan(cfg: Config, previous: PlanResult, slot_index: int, position_xy_m,
           energy_j: float, planner: Planner | None = None) -> PlanResult:
    """Re-optimise slots ``slot_index``..N from the current position and stored energy.

    Returns a FULL-horizon plan (slots 0..N, same mission start): slots before
    ``slot_index`` are copied from ``previous``, the rest are re-planned, warm-started from
    the remaining part of ``previous``, with ``solver.replan_patience`` and
    ``solver.replan_method`` instead of ``solver.patience`` and ``solver.method``.
    ``evaluation``, ``status`` and ``objective_bits`` refer to the re-planned part;
    ``first_slot`` says where it starts.
    """
    sc = Scenario.from_config(cfg)
    k = int(slot_index)
    if not 0 <= k < sc.num_slots:
        raise ValueError('slot_index must be in [0, {}), got {}'.format(sc.num_slots, k))
    if previous.q_xy_m.shape != (sc.num_slots + 1, 2):
        raise ValueError('previous plan has {} positions, the configuration needs {}'.format(
            previous.q_xy_m.shape[0], sc.num_slots + 1))
    sub = remaining_scenario(sc, previous, k, position_xy_m, energy_j)
    warm = _feasible_warm_start(sub, previous.q_xy_m[k:])
    opts = dataclasses.replace(SolverOptions.from_config(cfg),
                               patience=cfg.solver.replan_patience,
                               method=cfg.solver.replan_method)
    part = (planner or Planner()).plan(sub, 'proposed', opts, initial_q=warm)
    part.q_xy_m = np.concatenate([previous.q_xy_m[:k], part.q_xy_m])
    part.tau = np.concatenate([previous.tau[:k], part.tau])
    part.eta = np.concatenate([previous.eta[:k], part.eta])
    part.first_slot = k
    part.history_bits = list(part.history_bits)
    return part


def _feasible_warm_start(sc: Scenario, planned: np.ndarray) -> np.ndarray:
    """Make the rest of the previous plan a flyable warm start from the new position.

    The previous plan's remaining waypoints start where the UB should have been; the offset
    to where it is fades out linearly over the next slots.  Where that (or the solver
    round-off a plan may carry, within the tolerance of the true-constraint check) makes a
    step longer than V_max delta_t, the path is blended with the straight line to q_F just
    enough to fly (:func:`enforce_speed`); the straight line itself only when nothing else
    is flyable.
    """
    offset = sc.start_xy_m - planned[0]
    dist = float(np.linalg.norm(offset))
    n1 = planned.shape[0]
    m = min(int(math.ceil(dist / max(0.5 * sc.step_m, 1e-9))) + 1, n1 - 1)
    fade = np.clip(1.0 - np.arange(n1) / max(m, 1), 0.0, 1.0)[:, None]
    warm = planned + fade * offset[None, :]
    warm[0] = sc.start_xy_m
    warm[-1] = sc.end_xy_m
    warm = enforce_speed(warm, sc.step_m)
    steps = np.linalg.norm(np.diff(warm, axis=0), axis=1)
    if steps.size and np.max(steps) <= sc.step_m:
        return warm
    return straight_line(sc)
