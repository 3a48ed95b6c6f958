"""Replan one UB of a fleet against the others' fixed plans (docs/model.md, Fleets).

UB k is replanned from slot m, its position p and stored energy E (the single-UB
:func:`..planning.replanning.remaining_scenario`); the other UBs keep their plans.  UB k
then may use in slot n only what the others leave of it, the per-slot share
c_n = 1 - sum_{j != k} tau_{j,n} (:func:`.steps.time_split` with K = 1 and that share), and
keeps d_min from the others' fixed paths (:func:`.steps.separated_step` against them).
The BCD is the fleet's with one UB: separated trajectory step, then the exact time split
and eta on the new path, accepted by a line search judged by the true constraints of the
remaining mission (UB k's own constraints from p and E, the time sharing with the others'
taus, the separation from their paths), so the plan never gets worse than its warm start.
Slots before m are copied from the previous plan, as the single-UB replan does; the new
plan's ``scenario`` is UB k's whole-mission scenario (its arrays are the whole horizon),
its ``evaluation`` that of the remaining slots.
"""

from __future__ import annotations

import dataclasses
from typing import Sequence

import numpy as np

from .evaluate import evaluate_fleet, FleetEvaluation
from .planner import LINE_SEARCH_HALVINGS, REPAIR_ROUNDS
from .scenario import FleetScenario
from .steps import separated_step, time_split
from ..errors import SubproblemError
from ..evaluate import evaluate_plan
from ..planning.planner import Planner, SolverOptions
from ..planning.replanning import _feasible_warm_start, remaining_scenario
from ..planning.result import PlanResult, PlanStatus


@dataclasses.dataclass
class UbReplan:
    """The result of :func:`replan_ub`.

    ``plans``: the fleet's full-horizon plans (UB ``ub`` replanned from ``first_slot``, the
    others unchanged); ``evaluation``: the fleet's true constraints on the remaining
    slots m..N (UB ``ub`` judged from its position and energy, the others on their plans);
    ``feasible`` says whether every one of them holds (else keep the previous plans).
    The others' own verdicts are those of their last planning (``plans[j].evaluation``).
    """

    plans: list[PlanResult]
    ub: int
    first_slot: int
    evaluation: FleetEvaluation
    share: np.ndarray
    iterations: int
    message: str = ''

    @property
    def feasible(self) -> bool:
        """Every per-UB and fleet constraint of the remaining mission holds."""
        return self.evaluation.feasible


def replan_ub(fsc: FleetScenario, plans: Sequence[PlanResult], ub: int, slot_index: int,
              position_xy_m, energy_j: float, options: SolverOptions | None = None
              ) -> UbReplan:
    """Replan UB ``ub`` from slot ``slot_index`` at ``position_xy_m`` with ``energy_j``.

    The other UBs' plans are fixed: UB ``ub`` gets the per-slot share they leave and keeps
    ``fleet.min_separation_m`` from their paths (module docstring).
    """
    opts = options or SolverOptions()
    k, m = int(ub), int(slot_index)
    n_slots = fsc.num_slots
    if not 0 <= k < fsc.size:
        raise ValueError('ub must be in [0, {}), got {}'.format(fsc.size, k))
    if not 0 <= m < n_slots:
        raise ValueError('slot_index must be in [0, {}), got {}'.format(n_slots, m))
    sc = remaining_scenario(fsc.ubs[k], plans[k], m, position_xy_m, energy_j)
    others = [(j, np.asarray(plans[j].q_xy_m[m:], dtype=float))
              for j in range(fsc.size) if j != k]
    used = np.zeros(n_slots + 1 - m)
    for j in range(fsc.size):
        if j != k:
            used += np.asarray(plans[j].tau[m:], dtype=float)
    share = np.clip(1.0 - used, 0.0, 1.0)
    d_min = fsc.min_separation_m if fsc.size > 1 else 0.0
    # the others' plans do not change, nor do their own verdicts (those of their last
    # planning: each plan is judged from the state it was planned from)
    rest = FleetScenario(tuple(sc if j == k else fsc.ubs[j] for j in range(fsc.size)),
                         fsc.min_separation_m)
    fixed = {j: plans[j].evaluation for j in range(fsc.size) if j != k}

    def blocks(q: np.ndarray):
        eta = np.full(sc.num_slots + 1, sc.eta_max)
        tau = time_split([Planner.tau_problem(sc, q, eta)], share)[0]
        eta = Planner.eta_step(sc, q, tau, eta, 'exact')
        own = evaluate_plan(sc, q, tau, eta, check_demand=False)
        qs = [q if j == k else plans[j].q_xy_m[m:] for j in range(fsc.size)]
        taus = [tau if j == k else plans[j].tau[m:] for j in range(fsc.size)]
        etas = [eta if j == k else plans[j].eta[m:] for j in range(fsc.size)]
        evs = [own if j == k else fixed[j] for j in range(fsc.size)]
        return q, tau, eta, evaluate_fleet(rest, qs, taus, etas, False, evs)

    state = blocks(_feasible_warm_start(sc, plans[k].q_xy_m[m:]))
    for _ in range(REPAIR_ROUNDS):          # a warm start closer than d_min: separate it
        if state[3].feasible:
            break
        try:
            q_sep = separated_step(sc, state[0], state[1], state[2], others, d_min, k,
                                   energy=False)
        except SubproblemError:
            break
        state = blocks(q_sep)
    iterations = 0
    small = 0
    while state[3].feasible and iterations < opts.max_iterations:
        iterations += 1
        before = state[3].objective_bits
        try:
            q_new = separated_step(sc, state[0], state[1], state[2], others, d_min, k)
        except SubproblemError:
            break
        lam = 1.0
        for _ in range(LINE_SEARCH_HALVINGS):
            cand = blocks(state[0] + lam * (q_new - state[0]))
            if cand[3].feasible and cand[3].objective_bits >= before * (1.0 - 1e-12):
                state = cand
                break
            lam *= 0.5
        change = (state[3].objective_bits - before) / max(abs(state[3].objective_bits),
                                                          1e-300)
        small = small + 1 if change < opts.tolerance else 0
        if change < opts.converged_tolerance or small >= opts.patience:
            break
    q, tau, eta, ev = state
    message = '' if ev.feasible else 'replan of UB {} infeasible: {} do not hold'.format(
        k, ', '.join(ev.failed()))
    prev = plans[k]
    new = PlanResult(status=PlanStatus.OPTIMAL if ev.feasible else PlanStatus.INFEASIBLE,
                     q_xy_m=np.concatenate([prev.q_xy_m[:m], q]),
                     tau=np.concatenate([prev.tau[:m], tau]),
                     eta=np.concatenate([prev.eta[:m], eta]),
                     evaluation=ev.ubs[k], history_bits=[ev.ubs[k].objective_bits],
                     iterations=iterations, solve_time_s=0.0, scheme='fleet',
                     message=message, first_slot=m, scenario=fsc.ubs[k])
    out = [new if j == k else plans[j] for j in range(fsc.size)]
    return UbReplan(out, k, m, ev, share, iterations, message)
