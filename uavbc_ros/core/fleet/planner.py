"""BCD of the fleet: joint time split, eta and the UBs' trajectories (docs/model.md, Fleets).

:meth:`FleetPlanner.plan` for K = 1 is :meth:`..planner.Planner.plan` (the same call, the
same plan, bit for bit).  For K >= 2:

1. every UB is planned alone by the single-UB planner (its own q_I, q_F, sigma_k and
   buffer, the whole time; from :data:`SINGLE_START` when ``solver.initial_trajectory``
   is ``multi_start``); these plans are the start of the fleet BCD and the benchmark
   "best single UB";
2. where the start paths come closer than d_min, every UB but the best single one takes
   a separated trajectory step (:func:`.steps.separated_step`, without energy rows; the
   best single UB keeps its path, so the fleet starts at least at its value), which meets
   the separation by construction;
3. BCD: per iteration, one separated trajectory step per UB (Gauss-Seidel, the other
   paths fixed), each followed by the exact blocks on the new paths: the joint time split
   (:func:`.steps.time_split`, an LP) and eta (:meth:`..planner.Planner.eta_step`), and a
   line search judged by the TRUE constraints of :func:`.evaluate.evaluate_fleet`, so the
   objective never decreases.  It stops as the single-UB BCD (``solver.tolerance``,
   ``solver.patience``, ``solver.converged_tolerance``, ``solver.max_iterations``,
   ``solver.time_limit_s``).

The benchmark "independent" plans each UB alone with a fixed equal time split
(tau_{k,n} <= 1 / K in every slot; the same BCD with K = 1 and c_n = 1 / K, no separation)
and judges the K plans together (time sharing holds; the separation may not).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from .evaluate import evaluate_fleet, FleetEvaluation
from .scenario import FleetScenario
from .steps import separated_step, time_split
from ..config import Config, ConfigError
from ..errors import SubproblemError
from ..evaluate import evaluate_plan
from ..model import straight_line
from ..planning.planner import Planner, SolverOptions
from ..planning.result import Evaluated, PlanResult, PlanStatus, SCHEMA_VERSION
from ..planning.trajectory_step import caching_implied

#: Step multipliers of the line search (halvings) and of its extrapolation.
LINE_SEARCH_HALVINGS = 8
EXTRAPOLATION = (2.0,)
#: Start of the single-UB plans that start the fleet BCD when ``solver.initial_trajectory``
#: is ``multi_start``: one start instead of the portfolio of eight BCD runs.  Measured on
#: the default mission, K = 2 (CPU time, compiled step solver): multi_start 0.98 s for
#: 12.3700 Mbit, via_source 0.44 s for 12.3755 Mbit (scripts/bench_fleet.py, CHANGELOG.md).
SINGLE_START = 'via_source'
#: Separated steps tried to make the start paths keep d_min.
REPAIR_ROUNDS = 5


@dataclasses.dataclass
class FleetResult(Evaluated):
    """A fleet plan: one :class:`..result.PlanResult` per UB and the fleet's verdicts.

    ``plans[k].evaluation`` holds UB k's own constraints (no demand); ``evaluation`` the
    fleet's (:class:`.evaluate.FleetEvaluation`).  ``benchmarks`` maps a benchmark name
    (``best_single``, ``independent``) to its objective, feasibility and failed
    constraints, when asked for.
    """

    status: PlanStatus
    plans: list[PlanResult]
    evaluation: FleetEvaluation
    history_bits: list[float]
    iterations: int
    solve_time_s: float
    scenario: FleetScenario
    message: str = ''
    timings_s: dict[str, float] = dataclasses.field(default_factory=dict)
    benchmarks: dict[str, dict] = dataclasses.field(default_factory=dict)

    def to_json_dict(self) -> dict:
        """JSON of ``uavbc plan --out`` for K >= 2: the fleet fields and ``ubs`` per UB."""
        return {
            'schema_version': SCHEMA_VERSION,
            'fleet_size': self.scenario.size,
            'status': self.status.value,
            'feasible': bool(self.feasible),
            'scheme': 'fleet',
            'message': self.message,
            'objective_bits': float(self.objective_bits),
            'served_bits': float(self.served_bits),
            'iterations': int(self.iterations),
            'solve_time_s': float(self.solve_time_s),
            'timings_s': {k: float(v) for k, v in self.timings_s.items()},
            'history_bits': [float(v) for v in self.history_bits],
            'min_separation_m': float(self.scenario.min_separation_m),
            'closest_separation_m': float(self.evaluation.min_separation_m),
            'constraints': {k: c.as_dict() for k, c in self.evaluation.constraints.items()},
            'benchmarks': self.benchmarks,
            'ubs': [dict(plan.to_json_dict(), ub=k) for k, plan in enumerate(self.plans)],
        }


class _FleetRun:
    """State of one fleet BCD: the UBs' paths, their exact blocks and verdicts."""

    def __init__(self, fsc: FleetScenario, qs: list[np.ndarray], opts: SolverOptions,
                 share: float, t0: float, clock):
        self.fsc, self.opts, self.share, self.t0, self.clock = fsc, opts, share, t0, clock
        self.qs = [np.array(q, dtype=float) for q in qs]
        self.taus, self.etas, self.ev = self.blocks(self.qs)
        self.history = [self.ev.objective_bits]
        self.iterations = 0
        self.status = PlanStatus.MAX_ITERATIONS
        self.message = ''
        self.blocks_s = self.trajectory_s = 0.0

    def blocks(self, qs: list[np.ndarray]):
        """Exact time split and eta on paths ``qs``, with the fleet's verdicts (no demand)."""
        ubs = self.fsc.ubs
        etas = [np.full(sc.num_slots + 1, sc.eta_max) for sc in ubs]
        probs = [Planner.tau_problem(sc, q, eta) for sc, q, eta in zip(ubs, qs, etas)]
        taus = time_split(probs, self.share)
        etas = [Planner.eta_step(sc, q, tau, eta, 'exact')
                for sc, q, tau, eta in zip(ubs, qs, taus, etas)]
        evs = [evaluate_plan(sc, q, tau, eta, check_demand=False)
               for sc, q, tau, eta in zip(ubs, qs, taus, etas)]
        return taus, etas, evaluate_fleet(self.fsc, qs, taus, etas, False, evs)

    def out_of_time(self) -> bool:
        """Tell whether the plan's ``solver.time_limit_s`` has passed."""
        return self.clock() - self.t0 > self.opts.time_limit_s

    def _step(self, k: int, full: bool = False, tau: np.ndarray | None = None,
              among: list[int] | None = None):
        """Separated step of UB k; the accepted (qs, taus, etas, ev) or None.

        ``full``: the repair of a start (the whole step, no energy rows, weights ``tau``,
        kept apart from the UBs ``among`` only).
        """
        d_min = self.fsc.min_separation_m if self.fsc.size > 1 else 0.0
        others = [(j, q) for j, q in enumerate(self.qs)
                  if j != k and (among is None or j in among)]
        ts = time.perf_counter()
        try:
            q_new = separated_step(self.fsc.ubs[k], self.qs[k],
                                   self.taus[k] if tau is None else tau, self.etas[k],
                                   others, d_min, k, energy=not full)
        except SubproblemError:
            if not full:
                return None
            try:      # the half-planes of the violating slots only (the check judges)
                q_new = separated_step(self.fsc.ubs[k], self.qs[k], tau, self.etas[k],
                                       others, d_min, k, False, d_min * (1.0 + 1e-6))
            except SubproblemError:
                return None
        finally:
            self.trajectory_s += time.perf_counter() - ts
        ts = time.perf_counter()
        try:
            return self._line_search(k, q_new, full)
        finally:
            self.blocks_s += time.perf_counter() - ts

    def _candidate(self, k: int, q_k: np.ndarray):
        qs = list(self.qs)
        qs[k] = q_k
        taus, etas, ev = self.blocks(qs)
        return qs, taus, etas, ev

    def _line_search(self, k: int, q_new: np.ndarray, full: bool):
        if full:
            return self._candidate(k, q_new)
        best = None
        lam = 1.0
        for _ in range(LINE_SEARCH_HALVINGS):
            cand = self._candidate(k, self.qs[k] + lam * (q_new - self.qs[k]))
            if cand[3].feasible and cand[3].objective_bits >= \
                    self.ev.objective_bits * (1.0 - 1e-12):
                best = cand
                break
            lam *= 0.5
            if self.out_of_time():
                return None
        if best is not None and lam == 1.0:
            for factor in EXTRAPOLATION:
                longer = self._candidate(k, self.qs[k] + factor * (q_new - self.qs[k]))
                if not longer[3].feasible or \
                        longer[3].objective_bits <= best[3].objective_bits:
                    break
                best = longer
        return best

    def _take(self, found) -> None:
        self.qs, self.taus, self.etas, self.ev = found

    def repair(self, wishes: list[np.ndarray], fixed: int = 0) -> bool:
        """Separate start paths that come closer than d_min; True when the plan is feasible.

        ``wishes[k]``: the tau UB k would use alone (the weights of its repair step); UB
        ``fixed`` keeps its path (the best single UB: the fleet then starts at least at
        its value, the time split can give it all the time it used alone).
        """
        for _ in range(REPAIR_ROUNDS):
            if self.ev.feasible:
                break
            placed = [fixed]
            for k in range(self.fsc.size):
                if k == fixed:
                    continue
                # kept apart from the UBs placed so far only (the others move later)
                found = self._step(k, full=True, tau=wishes[k], among=placed)
                if found is not None:
                    self._take(found)
                placed.append(k)
        self.history = [self.ev.objective_bits]    # the BCD starts from the repaired plan
        return self.ev.feasible

    def iterate(self) -> None:
        """BCD sweeps until the stopping rule of the single-UB BCD holds."""
        opts = self.opts
        small = 0
        while self.iterations < opts.max_iterations:
            if self.out_of_time():
                self.status = PlanStatus.TIME_LIMIT
                self.message = 'time limit of {:g} s reached'.format(opts.time_limit_s)
                return
            self.iterations += 1
            before = self.ev.objective_bits
            for k in range(self.fsc.size):
                found = self._step(k)
                if found is not None:
                    self._take(found)
            self.history.append(self.ev.objective_bits)
            change = (self.ev.objective_bits - before) / max(abs(self.ev.objective_bits),
                                                             1e-300)
            small = small + 1 if change < opts.tolerance else 0
            if change < opts.converged_tolerance or small >= opts.patience:
                self.status = PlanStatus.OPTIMAL
                return


class FleetPlanner:
    """Plans fleets; holds one single-UB :class:`..planner.Planner` (its compiled steps)."""

    def __init__(self, planner: Planner | None = None, clock=time.perf_counter):
        """Fleet planner on ``planner`` (a new one by default)."""
        self.planner = planner or Planner(clock)
        self._clock = clock

    def plan(self, fsc: FleetScenario, options: SolverOptions | None = None,
             benchmarks: bool = False) -> FleetResult:
        """Plan the fleet; ``benchmarks`` also runs best-single and independent planning."""
        opts = options or SolverOptions()
        t0 = self._clock()
        if fsc.size == 1:
            plan = self.planner.plan(fsc.ubs[0], 'proposed', opts)
            ev = evaluate_fleet(fsc, [plan.q_xy_m], [plan.tau], [plan.eta], True,
                                [plan.evaluation])
            return FleetResult(plan.status, [plan], ev, list(plan.history_bits),
                               plan.iterations, plan.solve_time_s, fsc, plan.message,
                               dict(plan.timings_s))
        for key_sc in fsc.ubs:
            if not caching_implied(key_sc):
                raise ConfigError('fleet.size > 1 needs (P1:b) implied: set '
                                  'radio.uplink_noise_normalised = true (docs/model.md D1)')
        alone = dataclasses.replace(opts, initial_trajectory=SINGLE_START) \
            if opts.initial_trajectory == 'multi_start' else opts
        singles = [self.planner.plan(sc, 'proposed', alone) for sc in fsc.ubs]
        single_s = self._clock() - t0
        run = _FleetRun(fsc, [p.q_xy_m for p in singles], opts, 1.0, t0, self._clock)
        best = max(range(fsc.size),
                   key=lambda k: (singles[k].feasible, singles[k].objective_bits))
        separated = run.repair([p.tau for p in singles], best)
        if not separated:
            # second start: the best single UB's plan, the others on their straight lines
            qs = [p.q_xy_m if k == best else straight_line(sc)
                  for k, (sc, p) in enumerate(zip(fsc.ubs, singles))]
            second = _FleetRun(fsc, qs, opts, 1.0, t0, self._clock)
            if second.repair([p.tau for p in singles], best):
                run, separated = second, True
        if separated:
            run.iterate()
        result = self._result(fsc, run, t0, separated)
        result.timings_s.update({'single_plans_s': single_s, 'blocks_s': run.blocks_s,
                                 'trajectory_s': run.trajectory_s})
        if benchmarks:
            result.benchmarks = self.benchmarks(fsc, opts, singles)
        return result

    def benchmarks(self, fsc: FleetScenario, opts: SolverOptions,
                   singles: list[PlanResult]) -> dict[str, dict]:
        """Best single UB alone, and the K UBs planned independently at tau <= 1 / K.

        Each UB alone is planned with ``opts`` as given (the full multi-start portfolio by
        default), not from :data:`SINGLE_START` as the fleet's starts.
        """
        if opts.initial_trajectory == 'multi_start':
            singles = [self.planner.plan(sc, 'proposed', opts) for sc in fsc.ubs]
        best = max(range(fsc.size),
                   key=lambda k: (singles[k].feasible, singles[k].objective_bits))
        out = {'best_single': {'ub': best, 'objective_bits': singles[best].objective_bits,
                               'feasible': bool(singles[best].feasible)}}
        t0 = self._clock()
        qs, taus, etas = [], [], []
        for k, sc in enumerate(fsc.ubs):
            run = _FleetRun(FleetScenario((sc,), 0.0), [singles[k].q_xy_m], opts,
                            1.0 / fsc.size, t0, self._clock)
            run.iterate()
            qs.append(run.qs[0])
            taus.append(run.taus[0])
            etas.append(run.etas[0])
        ev = evaluate_fleet(fsc, qs, taus, etas, check_demand=True)
        out['independent'] = {'objective_bits': ev.objective_bits,
                              'feasible': bool(ev.feasible), 'failed': ev.failed(),
                              'closest_separation_m': ev.min_separation_m}
        return out

    def _result(self, fsc: FleetScenario, run: _FleetRun, t0: float, separated: bool
                ) -> FleetResult:
        final = evaluate_fleet(fsc, run.qs, run.taus, run.etas, True, run.ev.ubs)
        status, message = run.status, run.message
        if not final.feasible:
            status = PlanStatus.INFEASIBLE
            failed = final.failed()
            if not separated or 'separation' in failed:
                message = ('infeasible: no plan found that keeps fleet.min_separation_m = '
                           '{:g} m (closest {:.6g} m); best achievable delivery is {:.6g} '
                           'bit'.format(fsc.min_separation_m, final.min_separation_m,
                                        final.objective_bits))
            elif failed == ['demand']:
                message = ('infeasible: demand S = {:.6g} bit cannot be met by the fleet; '
                           'best achievable delivery is {:.6g} bit'.format(
                               fsc.demand_bits, final.objective_bits))
            else:
                message = 'infeasible: constraints {} do not hold'.format(', '.join(failed))
        elapsed = self._clock() - t0
        plans = [PlanResult(status=status, q_xy_m=q, tau=tau, eta=eta, evaluation=ev,
                            history_bits=[ev.objective_bits], iterations=run.iterations,
                            solve_time_s=elapsed, scheme='fleet', message=message,
                            scenario=sc)
                 for sc, q, tau, eta, ev in zip(fsc.ubs, run.qs, run.taus, run.etas,
                                                run.ev.ubs)]
        return FleetResult(status, plans, final, run.history, run.iterations, elapsed, fsc,
                           message)


def plan_fleet(cfg: Config, planner: FleetPlanner | None = None, benchmarks: bool = False
               ) -> FleetResult:
    """Plan the fleet of ``cfg`` (``fleet.*`` keys); K = 1 is :func:`..planner.plan_mission`."""
    return (planner or FleetPlanner()).plan(FleetScenario.from_config(cfg),
                                            SolverOptions.from_config(cfg), benchmarks)
