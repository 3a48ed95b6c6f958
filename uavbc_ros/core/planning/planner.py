"""Block coordinate descent planner: Algorithm 1 (LEH, P1) and Algorithm 2 (NLEH, P2).

One BCD iteration (Sec. III): trajectory step (P1.2^q / P2.2^q) from the current plan, then
the tau step (P1^tau, Theorem 1 or exact) and the eta step (P1^eta, Theorem 2 or exact) on
the new trajectory.  Every iterate is evaluated against the TRUE constraints
(:mod:`.evaluate`); a trajectory step whose re-optimised plan is worse or infeasible is
shortened (convex combination with the previous trajectory, which keeps the speed and
end-point constraints) so the objective history never decreases.  The loop stops when the
relative objective change is below ``solver.tolerance`` (epsilon of Sec. V).

The demand (P1:c) is not imposed inside the steps: they maximise the delivered bits, which
is the quantity the demand bounds from below, so a plan meets the demand exactly when the
maximum found does.  Otherwise the result is ``infeasible`` with the best achievable value.

Benchmarks of Table II: ``no-cache`` (sigma = 0), ``fixed-tau`` (tau_n = 0.5),
``fixed-trajectory`` (start -> source-destination midpoint -> end, the path of
``benchmark.fixed_path``: :func:`.model.fixed_trajectory`).  What each scheme changes
is declared in the registry of :mod:`.schemes`; the planner only reads it.
"""

from __future__ import annotations

import collections
import concurrent.futures
import dataclasses
import threading
import time

import numpy as np

from .bcd_run import BcdRun, FIXED_TAU  # noqa: F401  (FIXED_TAU re-exported)
from .cancel import CancelToken
from .eta_step import eta_closed_form, eta_exact
from .joint_step import DirectJointStep
from .result import PlanResult, PlanStatus
from .schemes import get_scheme, SCHEMES  # noqa: F401  (SCHEMES: the registry, re-exported)
from .starts import best_rate_point, distinct_paths, initial_paths  # noqa: F401
from .tau_step import tau_closed_form, tau_exact, tau_lp_capped, TauProblem
from .trajectory_step import caching_implied, DirectTrajectoryStep
from ..config import Config, ConfigError, SolverOptions  # noqa: F401  (the solver section)
from ..errors import SubproblemError
from ..evaluate import evaluate_plan, PlanEvaluation
from ..model import downlink_snr_at, harvest_power_at, Scenario, straight_line, uplink_rate_at
from ..model.acceleration import max_reach_m, min_accel_mps2, mode as accel_mode, project_path

#: Backends that assemble the steps directly (thread-safe, GIL released while solving):
#: the slot-structured solver (with Clarabel as its fallback) and Clarabel alone.
DIRECT_BACKENDS = ('slot_ipm', 'clarabel')


class _StepCache:
    """Trajectory-step SOCPs by (horizon, backend, trust region), built once, re-solved."""

    def __init__(self):
        self._steps: dict[tuple, object] = {}
        self._joint: dict[tuple, object] = {}
        self._lock = threading.Lock()     # runs of a portfolio may share it from threads

    def joint(self, num_slots: int, backend: str, accel: int = 0):
        key = (num_slots, backend, accel)
        with self._lock:
            if key not in self._joint:
                if len(self._joint) > 4:
                    self._joint.pop(next(iter(self._joint)))
                if backend in DIRECT_BACKENDS:
                    self._joint[key] = DirectJointStep(num_slots, backend == 'slot_ipm')
                else:
                    from ..reference.cvxpy_steps import JointStep
                    self._joint[key] = JointStep(num_slots, backend, accel)
            return self._joint[key]

    def get(self, num_slots: int, backend: str, trust: bool, capped: bool = False,
            accel: int = 0):
        key = (num_slots, backend, trust, capped, accel)
        with self._lock:
            if key not in self._steps:
                if len(self._steps) > 8:
                    self._steps.pop(next(iter(self._steps)))
                if backend in DIRECT_BACKENDS:
                    self._steps[key] = DirectTrajectoryStep(num_slots, trust, capped,
                                                            backend == 'slot_ipm')
                else:
                    from ..reference.cvxpy_steps import TrajectoryStep   # cvxpy only if asked
                    self._steps[key] = TrajectoryStep(num_slots, backend, trust, capped,
                                                      accel)
            return self._steps[key]


class Planner:
    """BCD planner for one scenario family; reuses compiled subproblems across calls.

    Create one per process (a node keeps one) and call :meth:`plan` repeatedly.
    """

    def __init__(self, clock=time.perf_counter):
        """Planner whose ``solver.time_limit_s`` is measured by ``clock()`` [s]."""
        self._cache = _StepCache()
        self._shutdown = threading.Event()
        self._active: set[CancelToken] = set()
        self._active_lock = threading.Lock()
        self._clock = clock

    def cancel(self) -> None:
        """Cancel every :meth:`plan` running now; later calls run normally.

        Each running plan returns at its next BCD iteration with status ``cancelled`` and
        the best plan found so far, which still meets every true constraint it met when it
        stopped.  To cancel one call only, pass it a :class:`.cancel.CancelToken`.
        """
        with self._active_lock:
            for token in self._active:
                token.cancel()

    def shutdown(self) -> None:
        """Cancel every running plan and every later one (process shutdown)."""
        self._shutdown.set()
        self.cancel()

    @property
    def steps(self) -> '_StepCache':
        """Return the compiled subproblems of this planner, per slot count and backend."""
        return self._cache

    def now_s(self) -> float:
        """Read the clock that ``solver.time_limit_s`` is measured by [s]."""
        return self._clock()

    def stopping(self, token: CancelToken) -> bool:
        """Tell whether a plan holding ``token`` must stop (cancelled or shut down)."""
        return token.cancelled or self._shutdown.is_set()

    # --- the three blocks ---------------------------------------------------------------
    @staticmethod
    def tau_problem(sc: Scenario, q: np.ndarray, eta: np.ndarray,
                    d2: tuple[np.ndarray, np.ndarray] | None = None) -> TauProblem:
        """Build the data of P1^tau / P2^tau at trajectory q and coefficients eta.

        ``d2``: ``squared_distances(sc, q)`` when the caller has them (same result).
        """
        r = sc.slot_s * sc.bandwidth_hz * np.log2(1.0 + downlink_snr_at(sc, q, eta, d2))
        return TauProblem(bits_per_tau=r,
                          uplink_bits_per_tau=sc.slot_s * uplink_rate_at(sc, q, d2),
                          harvest_j=sc.slot_s * harvest_power_at(sc, q, d2),
                          circuit_j=sc.slot_s * sc.circuit_power_w,
                          initial_j=sc.initial_energy_j,
                          cached_bits=sc.cache_budget_bits)

    def tau_step(self, sc: Scenario, q: np.ndarray, eta: np.ndarray, method: str,
                 d2: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """Solve P1^tau / P2^tau: ``exact`` (LP optimum) or ``closed_form`` (eq. 23/56)."""
        if method == 'closed_form':
            return tau_closed_form(self.tau_problem(sc, q, eta, d2), sc.num_slots, sc.slot_s)
        try:
            if not caching_implied(sc):
                # (P1:b) may bind: the tau and eta blocks jointly and exactly (tau_lp_capped)
                return tau_lp_capped(self.tau_problem(sc, q, np.full_like(eta, sc.eta_max),
                                                      d2))
            return tau_exact(self.tau_problem(sc, q, eta, d2))
        except SubproblemError:
            # the LP solver failed: Theorem 1's candidates are always feasible (fallback)
            return tau_closed_form(self.tau_problem(sc, q, eta, d2), sc.num_slots, sc.slot_s)

    @staticmethod
    def eta_step(sc: Scenario, q: np.ndarray, tau: np.ndarray, eta_prev: np.ndarray,
                 method: str, d2: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """Solve P1^eta: ``exact`` or ``closed_form`` (Theorem 2, eq. 45)."""
        weights = sc.bandwidth_hz * tau * sc.slot_s
        phi1 = downlink_snr_at(sc, q, 1.0, d2)
        uplink = float(np.sum(tau * sc.slot_s * uplink_rate_at(sc, q, d2)))
        if method == 'closed_form':
            return eta_closed_form(weights, phi1, uplink, sc.cache_budget_bits, sc.eta_max,
                                   eta_prev)
        return eta_exact(weights, phi1, uplink, sc.cache_budget_bits, sc.eta_max)

    def polish(self, sc: Scenario, q: np.ndarray, tau: np.ndarray, eta: np.ndarray,
               opts: SolverOptions, fixed_tau: bool,
               d2: tuple[np.ndarray, np.ndarray] | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
        """Run the tau and eta steps at a fixed trajectory.

        Two alternations; one suffices when (P1:b) is implied, since eta = eta_max then
        whatever tau is (docs/model.md D5) and the tau step already used it.  ``d2``:
        ``squared_distances(sc, q)`` when the caller has them (same result).
        """
        rounds = 1 if caching_implied(sc) and opts.eta_method == 'exact' \
            and bool((eta == sc.eta_max).all()) else 2
        for _ in range(rounds):
            if not fixed_tau:
                tau = self.tau_step(sc, q, eta, opts.tau_method, d2)
            eta = self.eta_step(sc, q, tau, eta, opts.eta_method, d2)
        return tau, eta

    # --- Algorithm 1 / 2 ----------------------------------------------------------------
    def plan(self, sc: Scenario, scheme: str = 'proposed',
             options: SolverOptions | None = None,
             initial_q: np.ndarray | None = None,
             cancel: CancelToken | None = None) -> PlanResult:
        """Run the BCD for ``scheme`` on scenario ``sc``; never raises on infeasibility.

        ``initial_q`` (shape (N + 1, 2)) warm-starts the trajectory, e.g. the remaining part
        of the previous plan when replanning; otherwise ``solver.initial_trajectory`` decides.
        With ``multi_start`` the BCD runs from every candidate start of
        :func:`initial_paths`, with the joint trajectory block and with the paper's, and the
        best plan is kept.  ``cancel`` stops this call at its next BCD iteration (status
        ``cancelled``), from any thread.
        """
        spec = get_scheme(scheme)
        opts = options or SolverOptions()
        check_time_limit(sc.num_slots, opts.time_limit_s)
        token = cancel if cancel is not None else CancelToken()
        with self._active_lock:
            self._active.add(token)
        try:
            return self._plan(sc, scheme, spec, opts, initial_q, token)
        finally:
            with self._active_lock:
                self._active.discard(token)

    def _plan(self, sc: Scenario, scheme: str, spec, opts: SolverOptions,
              initial_q: np.ndarray | None, token: CancelToken) -> PlanResult:
        t0 = self._clock()
        if spec.scenario is not None:
            sc = spec.scenario(sc)
        reach = float(np.linalg.norm(sc.end_xy_m - sc.start_xy_m))
        if reach > sc.num_slots * sc.step_m * (1.0 + 1e-12):
            return self._unreachable(sc, scheme, reach, self._clock() - t0)
        if sc.accel_step_m > 0.0 and sc.before_xy_m is None \
                and reach > max_reach_m(sc) * (1.0 + 1e-9):
            need = min_accel_mps2(sc, reach)
            return self._infeasible(sc, scheme, self._clock() - t0, (
                'infeasible: the end point is {:.6g} m from the start but at most {:.6g} m '
                'can be flown in {:g} s from rest to rest (docs/model.md D11) at '
                'scenario.max_accel_mps2 = {:g} m/s^2 and {:g} m/s ({}); best achievable '
                'delivery is 0 bit'.format(
                    reach, max_reach_m(sc), sc.duration_s, sc.max_accel_mps2,
                    sc.max_speed_mps, 'needs >= {:.6g} m/s^2'.format(need) if need < 1e11
                    else 'no acceleration suffices: the two rest slots leave N - 2 slots')))
        try:
            best, all_runs = self._portfolio(sc, scheme, opts, initial_q, t0, token)
        except _NoFlyablePath:
            return self._infeasible(sc, scheme, self._clock() - t0, (
                'infeasible: no path from the start (with its velocity) to the end point '
                'meets scenario.max_accel_mps2 = {:g} m/s^2 and the speed limit in {:g} s; '
                'best achievable delivery is 0 bit'.format(sc.max_accel_mps2,
                                                           sc.duration_s)))
        timings = {'tau_eta_s': sum(r.tau_eta_s for r in all_runs),
                   'trajectory_s': sum(r.trajectory_s for r in all_runs)}
        final = evaluate_plan(sc, best.q, best.tau, best.eta, check_demand=True)
        status, message = self._final_status(sc, final, best.status, best.message)
        if sc.accel_step_m > 0.0 and opts.backend == 'slot_ipm':
            message = (message + '; ' if message else '') + ACCEL_BACKEND_INFO
        return PlanResult(status=status, q_xy_m=best.q, tau=best.tau, eta=best.eta,
                          evaluation=final, history_bits=best.history,
                          iterations=best.iterations,
                          solve_time_s=self._clock() - t0, scheme=scheme,
                          message=message, timings_s=timings, scenario=sc)

    def _portfolio(self, sc: Scenario, scheme: str, opts: SolverOptions,
                   initial_q: np.ndarray | None, t0: float, token: CancelToken
                   ) -> tuple['BcdRun', list['BcdRun']]:
        """Run the BCD from every start of :meth:`plan`; the best run and all of them."""
        spec = get_scheme(scheme)
        fixed_tau = spec.fixed_tau
        fixed_path = spec.trajectory is not None
        if fixed_path:
            starts = [np.array(spec.trajectory(sc, **_path_options(spec, opts)),
                               dtype=float)]
        elif initial_q is not None:
            q = np.array(initial_q, dtype=float)
            q[0], q[-1] = sc.start_xy_m, sc.end_xy_m
            starts = [q]
        elif (opts.initial_trajectory == 'multi_start'
              and sc.num_slots > MULTI_START_MAX_SLOTS):
            starts = self._coarse_starts(sc, scheme, opts, t0, token)
        else:
            starts = distinct_paths(initial_paths(sc, opts.initial_trajectory))
        if sc.accel_step_m > 0.0:
            # the nearest path that meets the acceleration limit (docs/model.md D11): the
            # line search keeps every iterate feasible only from a feasible start
            starts = [q for q in (project_path(sc, q) for q in starts) if q is not None]
            if not starts:
                raise _NoFlyablePath()
        runs = [BcdRun(self, sc, q, opts, fixed_tau, t0, token) for q in starts]
        if opts.initial_trajectory == 'multi_start' and initial_q is None \
                and opts.method == 'joint' and not fixed_path \
                and sc.num_slots <= MULTI_START_MAX_SLOTS:
            # the paper's BCD from the same starts reaches other local optima: keep both
            bcd = dataclasses.replace(opts, method='bcd')
            runs += [BcdRun(self, sc, q, bcd, fixed_tau, t0, token) for q in starts]
        all_runs = list(runs)
        if fixed_path:
            best = runs[0]
            best.begin()
            best.status = PlanStatus.OPTIMAL
        else:
            key = (lambda r: (r.ev.feasible, r.ev.objective_bits))
            # every run to convergence: racing (a few iterations each, then only the leaders)
            # halves the time but lost 0.3 % on 2 of the 33 reference scenarios
            self._iterate_all(runs, opts)
            ranked = sorted(runs, key=key, reverse=True)
            # rounds of transit-slot snapping, each followed by SCA to convergence again
            snapping = ranked[:SNAP_RUNS if sc.num_slots <= MULTI_START_MAX_SLOTS else 0]
            for _ in range(SNAP_PASSES):
                snapping = [run for run in snapping
                            if not run.out_of_time() and not self.stopping(token)
                            and run.snap_transit_slots()]
                for run in snapping:
                    run.done = False
                self._iterate_all(snapping, opts,
                                  [opts.max_iterations - run.iterations for run in snapping])
            best = max(runs, key=key)
        return best, all_runs

    @staticmethod
    def _iterate_all(runs: list['BcdRun'], opts: SolverOptions,
                     budgets: list[int] | None = None) -> None:
        """Run ``run.iterate(budget)`` for every run, on ``opts.threads`` threads.

        ``budget`` is ``opts.max_iterations``, or the run's entry of ``budgets``.
        The runs are advanced round robin, one BCD iteration per turn, each turn on any free
        thread, so that the threads stay busy until the last iterations (whole runs as the
        unit of work left one thread idle for 12 ms of a 96 ms default plan: the runs take 7
        to 13 iterations of different costs).  Measured and not kept: this thread doing all
        the Python work with the compiled solves on solver threads (86 ms against 78 ms
        round robin; three threads on two cores, CHANGELOG.md performance item 24).  Each run
        goes through the same calls as on one thread, so the result does not depend on the
        threads.
        """
        if budgets is None:
            budgets = [opts.max_iterations] * len(runs)
        threads = min(opts.threads, len(runs)) if opts.backend in DIRECT_BACKENDS else 1
        if threads <= 1:
            for run, budget in zip(runs, budgets):
                run.iterate(budget)
            return
        # (a run without budget left takes no turn, as run.iterate(0) does nothing)
        pending = collections.deque((run, left) for run, left in zip(runs, budgets) if left > 0)
        busy = [0]
        ready = threading.Condition()

        def worker() -> None:
            while True:
                with ready:
                    while not pending and busy[0]:
                        ready.wait()
                    if not pending:
                        return
                    run, left = pending.popleft()
                    busy[0] += 1
                try:
                    run.iterate(1)
                finally:
                    with ready:
                        busy[0] -= 1
                        if not run.done and left > 1:
                            pending.append((run, left - 1))
                        ready.notify_all()

        with concurrent.futures.ThreadPoolExecutor(threads, thread_name_prefix='bcd') as pool:
            for future in [pool.submit(worker) for _ in range(threads)]:
                future.result()

    def _coarse_starts(self, sc: Scenario, scheme: str, opts: SolverOptions, t0: float,
                       token: CancelToken) -> list[np.ndarray]:
        """Multi-start on a coarser slot grid, interpolated to the full one (long missions).

        The same mission with MULTI_START_MAX_SLOTS slots of T / N_c each is planned with the
        full portfolio; a coarse trajectory, linearly interpolated in time, is a flyable warm
        start of the fine problem (an interpolated step is a fraction of a coarse step, so
        the speed limit holds).  The fine level refines the best coarse plan and the best
        coarse run from the straight line (the basin of the paper's single start: the best
        coarse plan alone lost 4.5e-5 at N = 240 against the BCD from the straight line,
        test_long_mission_...).  Refining the coarse straight-line run instead of flying the
        straight line again at full resolution takes 5 instead of 8 SCA iterations at
        N = 2000 (CHANGELOG.md, performance item 17).  The coarse portfolio counts against
        the plan's time limit (``t0``: the plan's start).
        """
        n_c = MULTI_START_MAX_SLOTS
        coarse = sc.replace(num_slots=n_c, slot_s=sc.duration_s / n_c)
        best, runs = self._portfolio(coarse, scheme, opts, None, t0, token)
        line = straight_line(coarse)
        key = (lambda r: (r.ev.feasible, r.ev.objective_bits))
        from_line = [r for r in runs if np.array_equal(r.start, line)]
        picked = [best] + ([max(from_line, key=key)] if from_line else [])
        t_c = np.linspace(0.0, sc.duration_s, n_c + 1)
        t_f = np.linspace(0.0, sc.duration_s, sc.num_slots + 1)
        return distinct_paths([np.column_stack([np.interp(t_f, t_c, r.q[:, 0]),
                                                np.interp(t_f, t_c, r.q[:, 1])])
                               for r in picked])

    def fallback_step(self, sc, q, tau, eta, radius, opts, err):
        """Retry a failed trajectory step with the other conic backend."""
        other = 'cvxpy_ecos' if opts.backend != 'cvxpy_ecos' else 'clarabel'
        try:
            return self._cache.get(sc.num_slots, other, radius > 0.0,
                                   not caching_implied(sc), accel_mode(sc)).solve(
                sc, q, tau, eta, radius)
        except SubproblemError:
            return None

    @staticmethod
    def _final_status(sc: Scenario, final: PlanEvaluation, status: PlanStatus,
                      message: str) -> tuple[PlanStatus, str]:
        if final.feasible:
            return status, message
        failed = final.failed()
        if failed == ['demand']:
            return PlanStatus.INFEASIBLE, (
                'infeasible: demand S = {:.6g} bit cannot be met; best achievable delivery '
                'is {:.6g} bit'.format(sc.demand_bits, final.objective_bits))
        return PlanStatus.INFEASIBLE, 'infeasible: constraints {} do not hold{}'.format(
            ', '.join(failed), '; ' + message if message else '')

    @staticmethod
    def _unreachable(sc: Scenario, scheme: str, reach_m: float, elapsed: float
                     ) -> PlanResult:
        need = reach_m / sc.duration_s
        return Planner._infeasible(
            sc, scheme, elapsed,
            'infeasible: the end point is {:.6g} m from the start but at most '
            '{:.6g} m can be flown in {:g} s at {:g} m/s (needs >= {:.6g} m/s); '
            'best achievable delivery is 0 bit'.format(
                reach_m, sc.num_slots * sc.step_m, sc.duration_s, sc.max_speed_mps, need))

    @staticmethod
    def _infeasible(sc: Scenario, scheme: str, elapsed: float, message: str) -> PlanResult:
        """Return the straight line with tau = eta = 0, status infeasible, and ``message``."""
        q = straight_line(sc)
        n1 = sc.num_slots + 1
        tau = np.zeros(n1)
        eta = np.zeros(n1)
        ev = evaluate_plan(sc, q, tau, eta)
        return PlanResult(
            status=PlanStatus.INFEASIBLE, q_xy_m=q, tau=tau, eta=eta, evaluation=ev,
            history_bits=[0.0], iterations=0, solve_time_s=elapsed, scheme=scheme, scenario=sc,
            message=message)


class _NoFlyablePath(Exception):
    """No start path can be made to meet the acceleration limit (the plan is infeasible)."""


#: Appended to the message of a plan with a_max > 0 on the slot_ipm backend: its compiled
#: solver has no acceleration rows (they couple three slots), Clarabel solves those steps.
ACCEL_BACKEND_INFO = ('scenario.max_accel_mps2 > 0: trajectory steps solved by Clarabel '
                      '(slot_ipm has no acceleration rows)')

#: Longest horizon planned with the full multi-start portfolio; longer missions run it on a
#: grid of this many slots and refine its plan at full resolution (Planner._coarse_starts).
MULTI_START_MAX_SLOTS = 200

#: Rounds of transit-slot snapping (then SCA again) after the best run converged, and the
#: most slots tried per round.
SNAP_PASSES = 2
#: Number of best runs of a multi-start that get the snapping rounds (snapping every run
#: on its own thread, without the barrier, made the default plan 12 % slower: the other
#: runs' snaps start more SCA iterations).
SNAP_RUNS = 3

#: Lower bound of the wall time of the work before the first time-limit check, per slot:
#: the exact tau and eta of a start path (Planner.plan cannot return a plan without it).
#: Measured here (2-core Xeon, shared): 65 us per slot at N = 20 000 (1.3 s per start
#: path); the bound is a sixth of that, so that a faster machine is not refused.
MIN_START_S_PER_SLOT = 10e-6
#: A limit is held when the plan returns within TIME_LIMIT_SLACK x the limit plus the step
#: that was running when it passed (a compiled step is not interrupted), plus this margin.
TIME_LIMIT_SLACK = 1.1
TIME_LIMIT_MARGIN_S = 0.1


def _path_options(spec, opts: SolverOptions) -> dict:
    """Keyword arguments for a scheme's trajectory function.

    A trajectory function that takes a ``fixed_path`` keyword (the built-in
    ``fixed-trajectory``: :func:`.model.fixed_trajectory`) receives ``benchmark.fixed_path``;
    any other is called with the scenario alone.
    """
    import inspect
    try:
        params = inspect.signature(spec.trajectory).parameters
    except (TypeError, ValueError):
        return {}
    return {'fixed_path': opts.fixed_path} if 'fixed_path' in params else {}


def check_time_limit(num_slots: int, time_limit_s: float) -> None:
    """Refuse a ``solver.time_limit_s`` that cannot be held at ``num_slots`` slots.

    The limit is checked before every step of the BCD and between the candidates of its
    line search, so a plan returns within the limit plus the step that was running.  Before
    the first check, though, the exact tau and eta of a start path must be computed, which
    takes at least ``MIN_START_S_PER_SLOT`` per slot: when that alone is more than
    ``TIME_LIMIT_SLACK`` x the limit + ``TIME_LIMIT_MARGIN_S``, the limit cannot be held
    and :class:`ConfigError` is raised (one line, with the smallest limit and the largest
    N).  Tiny limits at small N (``1e-6`` s at N = 40) stay allowed: they return the start
    plan with status ``time_limit``.
    """
    need_s = MIN_START_S_PER_SLOT * num_slots
    if need_s > TIME_LIMIT_SLACK * time_limit_s + TIME_LIMIT_MARGIN_S:
        smallest = (need_s - TIME_LIMIT_MARGIN_S) / TIME_LIMIT_SLACK
        largest_n = int((TIME_LIMIT_SLACK * time_limit_s + TIME_LIMIT_MARGIN_S)
                        / MIN_START_S_PER_SLOT)
        raise ConfigError(
            'solver.time_limit_s = {:g} s cannot be held at N = {} slots: computing the '
            'first plan alone takes at least {:.3g} s there; allowed: solver.time_limit_s '
            '>= {:.3g} s, or N <= {}'.format(time_limit_s, num_slots, need_s, smallest,
                                             largest_n))


def plan_mission(cfg: Config, scheme: str = 'proposed', planner: Planner | None = None
                 ) -> PlanResult:
    """Plan the whole mission described by ``cfg`` (Algorithm 1 or 2 by harvest.model)."""
    return (planner or Planner()).plan(Scenario.from_config(cfg), scheme,
                                       SolverOptions.from_config(cfg))


def __getattr__(name: str):
    """Load ``replan`` and ``remaining_scenario`` from :mod:`.replanning` on first use.

    That module builds on this one, so it cannot be imported at the top of this module.
    """
    if name in ('replan', 'remaining_scenario'):
        from . import replanning
        return getattr(replanning, name)
    raise AttributeError('module {!r} has no attribute {!r}'.format(__name__, name))
