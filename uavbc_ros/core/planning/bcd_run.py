"""One BCD run of Algorithm 1 / 2 that can be advanced a few iterations at a time.

A run holds one start path and its iterates: the trajectory step (P1.2^q / P2.2^q, or the
joint (q, tau) step), the exact tau and eta blocks on the new path, the line search and
the transit-slot snapping, each iterate judged by the TRUE constraints (:mod:`.evaluate`).
:class:`.planner.Planner` creates the runs of a plan (its portfolio of starts) and
advances them, on one or more threads; the run reaches back only to the planner's
subproblem cache, block steps, clock and cancellation.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np

from .cancel import CancelToken
from .result import PlanStatus
from .trajectory_step import caching_implied
from ..errors import SubproblemError
from ..evaluate import evaluate_plan
from ..model import Scenario, squared_distances
from ..model.acceleration import mode as accel_mode
from ..solvers import slot_ipm
from ..solvers.candidate import evaluate_candidate, scenario_parameters

if TYPE_CHECKING:   # annotations only: the planner imports this module
    from .planner import Planner, SolverOptions

#: tau of every slot in the fixed-tau benchmark (Table II).
FIXED_TAU = 0.5
SNAP_MAX_SLOTS = 40
#: Step multipliers tried after an improving full SCA step (see BcdRun._line_search).
EXTRAPOLATION = (2.0, 4.0)


class BcdRun:
    """State of one BCD run (Algorithm 1 / 2) that can be advanced a few iterations."""

    def __init__(self, planner: Planner, sc: Scenario, q: np.ndarray, opts: SolverOptions,
                 fixed_tau: bool, t0: float, token: CancelToken):
        self.planner, self.sc, self.opts = planner, sc, opts
        self.fixed_tau, self.t0, self.token = fixed_tau, t0, token
        self.q = self.start = q
        self.tau_eta_s = self.trajectory_s = 0.0
        self.tau = self.eta = self.ev = None
        self.history: list[float] = []
        self.iterations = 0
        self.status = PlanStatus.MAX_ITERATIONS
        self.message = ''
        self.done = False
        self.step = planner.steps.get(sc.num_slots, opts.backend, opts.trust_region_m > 0.0,
                                      not caching_implied(sc), accel_mode(sc))
        # solver.method = joint widens the trajectory block to (q, tau) (joint_step.py);
        # it needs (P1:b) implied and tau free, else the paper's q-only step is used
        self.small_steps = 0
        self.phase = 'joint' if (opts.method == 'joint' and not fixed_tau
                                 and caching_implied(sc)) else 'bcd'
        # the compiled evaluation of candidate paths, where it applies (candidate.py)
        self.compiled = scenario_parameters(sc, opts.tau_method, opts.eta_method, fixed_tau)
        # the slot solver's multipliers, kept from each joint step for the run's next one
        # (the paper's q step is not warm-started: its optimum is not unique in slots
        # without weight, and from warm starts the BCD runs took up to 2.5x as many
        # iterations on some of the 33 reference scenarios, CHANGELOG.md performance item 29)
        self.warm = ({'joint': slot_ipm.WarmStart(), 'bcd': None}
                     if opts.backend == 'slot_ipm' and opts.warm_start else None)

    def begin(self) -> None:
        """Compute the exact tau and eta on the start path (once; by the first iterate)."""
        if self.ev is not None:
            return
        sc, q = self.sc, self.q
        n1 = sc.num_slots + 1
        tau = np.full(n1, FIXED_TAU) if self.fixed_tau else np.zeros(n1)
        ts = time.perf_counter()
        self.tau, self.eta, self.ev = self._exact_blocks(q, tau, np.full(n1, sc.eta_max))
        self.tau_eta_s += time.perf_counter() - ts
        self.history.append(self.ev.objective_bits)

    def _exact_blocks(self, q: np.ndarray, tau: np.ndarray, eta: np.ndarray):
        """Exact tau and eta on path q from the run's (tau, eta), with their verdicts.

        As Planner.polish followed by evaluate_plan without the demand: compiled
        (candidate.py, the same bits) where that applies, else in numpy.
        """
        if self.compiled is not None:
            found = evaluate_candidate(self.sc, self.compiled, q, eta)
            if found is not None:
                return found
        d2 = squared_distances(self.sc, q)       # once for the steps and the check
        tau, eta = self.planner.polish(self.sc, q, tau, eta, self.opts, self.fixed_tau, d2)
        return tau, eta, evaluate_plan(self.sc, q, tau, eta, check_demand=False, d2=d2)

    def _converged(self, message: str = '') -> None:
        """Stop: converged, or no improving step."""
        self.status = PlanStatus.OPTIMAL
        self.message = message
        self.done = True

    def iterate(self, budget: int) -> None:
        """Advance by at most ``budget`` iterations (stops early on convergence)."""
        for _ in range(max(budget, 0)):
            if not self._iterate_once():
                return

    def _iterate_once(self) -> bool:
        """One BCD iteration; False when the run has stopped (done, cancelled, timed out)."""
        sc, opts = self.sc, self.opts
        self.begin()
        if self.done:
            return False
        if self.planner.stopping(self.token):
            self.status = PlanStatus.CANCELLED
            self.message = 'cancelled'
            self.done = True
            return False
        if self.out_of_time():
            self._time_up()
            return False
        self.iterations += 1
        ts = time.perf_counter()
        if self.phase == 'joint':
            step = self.planner.steps.joint(sc.num_slots, opts.backend, accel_mode(sc))
            try:
                q_new = step.solve(sc, self.q, self.tau, self.eta,
                                   **self._warm_start('joint'))[0]
            except SubproblemError as err:
                # fall back to the paper's trajectory step for the rest of the run
                self.iterations -= 1
                self.phase = 'bcd'
                self.message = 'joint step failed ({}); continued with BCD'.format(err)
                return True
            self._step_taken(q_new, time.perf_counter() - ts, '')
            return True
        try:
            q_new = self.step.solve(sc, self.q, self.tau, self.eta, opts.trust_region_m,
                                    **self._warm_start('bcd'))
        except SubproblemError as err:
            q_new = self.planner.fallback_step(sc, self.q, self.tau, self.eta,
                                               opts.trust_region_m, opts, err)
            if q_new is None:
                self.message = ('trajectory step failed on {} and on the fallback backend '
                                '({}); kept the best plan found'.format(opts.backend, err))
                if self.iterations == 1 and not self.ev.feasible:
                    self.status = PlanStatus.SOLVER_ERROR
                self.done = True
                return False
        self._step_taken(q_new, time.perf_counter() - ts,
                         'no improving trajectory step (local optimum)')
        return True

    def out_of_time(self) -> bool:
        """Tell whether the plan's ``time_limit_s`` (from its start ``t0``) has passed."""
        return self.planner.now_s() - self.t0 > self.opts.time_limit_s

    def _time_up(self) -> None:
        self.status = PlanStatus.TIME_LIMIT
        self.message = 'time limit of {:g} s reached'.format(self.opts.time_limit_s)
        self.done = True

    def _warm_start(self, phase: str) -> dict:
        """Keyword of the direct steps' solve: the run's warm start of that step kind."""
        return {'warm': self.warm[phase]} if self.warm is not None and self.warm[phase] \
            else {}

    def _step_taken(self, q_new: np.ndarray, step_s: float, no_step_message: str) -> None:
        """Line search towards the step's trajectory ``q_new``, then the stopping rule.

        ``step_s`` is the step's time (for the timings); ``no_step_message`` the run's
        message when no candidate improves (it has then converged).
        """
        self.trajectory_s += step_s
        ts = time.perf_counter()
        accepted = self._line_search(q_new)
        self.tau_eta_s += time.perf_counter() - ts
        if self.done:                # the time limit passed during the line search
            if accepted is not None:
                self._accept(accepted)
            return
        if accepted is None:
            self.history.append(self.ev.objective_bits)
            self._converged(no_step_message)
            return
        if self._small_change(self._accept(accepted)):
            self._converged()

    def _small_change(self, change: float) -> bool:
        """Count small relative changes; True (stop) after ``patience`` in a row.

        A change below ``converged_tolerance`` stops at once.
        """
        if change < self.opts.converged_tolerance:
            return True
        self.small_steps = self.small_steps + 1 if change < self.opts.tolerance else 0
        return self.small_steps >= self.opts.patience

    def _accept(self, accepted) -> float:
        """Take an accepted candidate; return the relative objective change."""
        q, tau, eta, ev_new = accepted
        change = (ev_new.objective_bits - self.ev.objective_bits) / max(
            abs(ev_new.objective_bits), 1e-300)
        self.q, self.tau, self.eta, self.ev = q, tau, eta, ev_new
        self.history.append(ev_new.objective_bits)
        return change

    def snap_transit_slots(self) -> bool:
        """Move single 'transit' slots onto a neighbour's position when that pays.

        SCA moves continuously, so a slot flown between two hover points (a harvesting point
        and a backscattering point, say) stays a compromise even when the hop fits in one
        step and the slot would be worth more at either end.  Each slot that hovers with
        neither neighbour is tried at q_{n-1} and at q_{n+1} (when the speed limit allows),
        with tau and eta re-optimised exactly; improvements are kept.  Returns True if the
        plan changed.
        """
        if self.fixed_tau:
            return False
        sc, q = self.sc, self.q
        n1 = q.shape[0]
        if n1 < 3:
            return False
        gap_prev = np.linalg.norm(q[1:-1] - q[:-2], axis=1)
        gap_next = np.linalg.norm(q[1:-1] - q[2:], axis=1)
        hop = np.linalg.norm(q[2:] - q[:-2], axis=1)
        transit = np.nonzero((gap_prev > 1e-3) & (gap_next > 1e-3)
                             & (hop <= sc.step_m * (1.0 - 1e-9)))[0] + 1
        changed = False
        ts = time.perf_counter()
        for n in transit[:SNAP_MAX_SLOTS]:
            if self.out_of_time():
                break
            best = None
            for neighbour in (n - 1, n + 1):
                q_try = self.q.copy()
                q_try[n] = q_try[neighbour]
                tau, eta, ev = self._exact_blocks(q_try, self.tau, self.eta)
                if ev.feasible and ev.objective_bits > (best[3].objective_bits if best
                                                        else self.ev.objective_bits):
                    best = (q_try, tau, eta, ev)
            if best is not None:
                self._accept(best)
                changed = True
        self.tau_eta_s += time.perf_counter() - ts
        return changed

    def _line_search(self, q_new: np.ndarray):
        """Accept q_new, or a convex combination with the current path, if it improves.

        When the full step improves, longer steps along the same direction (x2, x4) are tried
        too: SCA steps shrink near the optimum because the minorants are conservative, and
        extrapolation recovers much of that (every candidate is checked against the true
        constraints, including the speed limit, before it is kept).  Not once the last step
        changed the objective by less than ``tolerance``: the run is then stopping and the
        longer steps rarely pay (CHANGELOG.md, performance item 25).
        Once the time limit has passed, no further candidate is tried (the run stops with
        the best candidate so far, or with its current plan).
        """
        lam = 1.0
        for _ in range(12):
            found = self._try(self.q + lam * (q_new - self.q) if lam != 1.0 else q_new)
            if found is not None:
                break
            lam *= 0.5
            if self.out_of_time():
                self._time_up()
                return None
        else:
            return None
        if lam == 1.0 and self.small_steps == 0:
            for factor in EXTRAPOLATION:
                if self.out_of_time():
                    self._time_up()
                    break
                longer = self._try(self.q + factor * (q_new - self.q))
                if longer is None or longer[3].objective_bits <= found[3].objective_bits:
                    break
                found = longer
        return found

    def _try(self, q_try: np.ndarray):
        """Exact tau/eta on q_try; the candidate if feasible and no worse, else None."""
        tau, eta, ev = self._exact_blocks(q_try, self.tau, self.eta)
        if ev.feasible and ev.objective_bits >= self.ev.objective_bits * (1.0 - 1e-12):
            return q_try, tau, eta, ev
        return None
