"""BCD planner (Algorithms 1 and 2): true constraints, monotone history, golden numbers."""

import threading

import numpy as np
import pytest

from uavbc_ros.core.config import load_config
from uavbc_ros.core.model import energy_margin_j, Scenario
from uavbc_ros.core.planning.cancel import CancelToken
from uavbc_ros.core.planning.planner import plan_mission, Planner, replan, SCHEMES, SolverOptions
from uavbc_ros.core.planning.result import PlanStatus
from uavbc_ros.core.planning.trajectory_step import caching_implied
from uavbc_ros.core.reference.cvxpy_steps import JointStep, TrajectoryStep

PLANNER = Planner()


def cfg_with(**sets):
    """Build the default config with dotted-key overrides."""
    return load_config(overrides=sets)


SHORT = {'scenario.duration_s': 20.0}


def assert_true_constraints(result):
    """Every true constraint holds, re-checked in SI units."""
    failed = [name for name, c in result.evaluation.constraints.items() if not c.holds]
    assert not failed, (failed, result.message)


def test_default_scenario_golden_number():
    """docs/model.md, reference measurements: LEH, alpha=2, sigma=0.5, S=2 Mbit -> 12.10 Mbit.

    Reference values measured independently on this machine kind: BCD prototype 12.100,
    IPOPT on the full P1 12.1037 Mbit.  The UB flies to (10, 0) and hovers.
    """
    r = plan_mission(cfg_with(), planner=PLANNER)
    assert r.status == PlanStatus.OPTIMAL
    assert_true_constraints(r)
    assert r.objective_bits == pytest.approx(12.10e6, rel=1e-3)
    assert r.objective_bits >= 0.999 * 12.1037e6
    assert r.served_bits == pytest.approx(r.objective_bits + 0.5 * 2e6)
    mid = r.q_xy_m[r.q_xy_m.shape[0] // 2]
    assert np.linalg.norm(mid - [10.0, 0.0]) < 0.05


@pytest.mark.parametrize('model', ['linear', 'nonlinear'])
@pytest.mark.parametrize('tau_method', ['exact', 'closed_form'])
def test_history_never_decreases(model, tau_method):
    """Proposition 1 (convergence): the true objective is non-decreasing over iterations."""
    r = plan_mission(cfg_with(**{'harvest.model': model, 'solver.tau_method': tau_method,
                                 'solver.eta_method': tau_method, **SHORT}), planner=PLANNER)
    h = np.array(r.history_bits)
    assert h.size == r.iterations + 1 or r.status != PlanStatus.MAX_ITERATIONS
    assert np.all(np.diff(h) >= -1e-9 * h[-1])
    assert_true_constraints(r)


@pytest.mark.parametrize('model', ['linear', 'nonlinear'])
def test_proposed_beats_every_benchmark(model):
    """Table II: proposed >= LNC, LFTau, LFTra in served bits (paper's metric)."""
    cfg = cfg_with(**{'harvest.model': model})
    results = {s: plan_mission(cfg, s, planner=PLANNER) for s in SCHEMES}
    for s, r in results.items():
        assert_true_constraints(r)
        assert r.served_bits <= results['proposed'].served_bits * (1 + 1e-9), s
    # no cache: the same delivered bits, minus sigma S served (docs/model.md D2, Fig. 4)
    gap = results['proposed'].served_bits - results['no-cache'].served_bits
    assert gap == pytest.approx(0.5 * 2e6, rel=1e-3)
    assert np.allclose(results['fixed-tau'].tau, 0.5)


def test_exact_tau_never_worse_than_closed_form_in_bcd():
    """solver.tau_method=exact >= closed_form (Theorem 1) over the whole BCD."""
    exact = plan_mission(cfg_with(**SHORT), planner=PLANNER)
    closed = plan_mission(cfg_with(**{'solver.tau_method': 'closed_form', **SHORT}),
                          planner=PLANNER)
    assert exact.objective_bits >= closed.objective_bits * (1 - 1e-9)


def test_leh_at_least_nleh():
    """The linear EH model harvests more at these powers, so LEH >= NLEH."""
    leh = plan_mission(cfg_with(), planner=PLANNER)
    nleh = plan_mission(cfg_with(**{'harvest.model': 'nonlinear'}), planner=PLANNER)
    assert leh.objective_bits >= nleh.objective_bits


@pytest.mark.parametrize('sets', [
    {'radio.path_loss_exponent': 2.2},
    {'radio.path_loss_exponent': 3.0, 'scenario.altitude_m': 6.0},
    {'scenario.source_xy_m': [-10.0, 5.0], 'scenario.destination_xy_m': [25.0, -8.0]},
    {'scenario.slot_s': 0.2, 'scenario.duration_s': 6.0, 'radio.source_power_w': 1.0},
    {'harvest.model': 'nonlinear', 'scenario.max_speed_mps': 10.0,
     'scenario.altitude_m': 8.0},
    {'solver.initial_trajectory': 'via_midpoint'},
    {'solver.backend': 'cvxpy_ecos', **SHORT},
    {'solver.backend': 'cvxpy_clarabel', **SHORT},
    {'solver.trust_region_m': 2.0, **SHORT},
])
def test_varied_scenarios_meet_true_constraints(sets):
    """Other geometry, alpha, altitude, slots, backends: plans are feasible and improve.

    The demand is lowered to 0.1 Mbit so that it can be met in every geometry.
    """
    r = plan_mission(cfg_with(**{'cache.demand_bits': 1e5, **sets}), planner=PLANNER)
    assert r.status in (PlanStatus.OPTIMAL, PlanStatus.MAX_ITERATIONS)
    assert_true_constraints(r)
    assert r.history_bits[-1] >= r.history_bits[0]


def test_demand_that_cannot_be_met_is_infeasible_with_best_value():
    """S above what any plan delivers -> status infeasible, best value in the message."""
    r = plan_mission(cfg_with(**{'cache.demand_bits': 5e7}), planner=PLANNER)
    assert r.status == PlanStatus.INFEASIBLE
    assert 'infeasible' in r.message and 'best achievable' in r.message
    assert r.evaluation.failed() == ['demand']
    assert r.objective_bits == pytest.approx(12.10e6, rel=1e-3)


def test_straight_line_short_of_demand_but_better_path_feasible():
    """The straight line misses S; the BCD finds a path that meets it (phase 1 = max)."""
    cfg = cfg_with(**{'cache.demand_bits': 6e6, 'scenario.duration_s': 60.0})
    straight = plan_mission(cfg, 'fixed-trajectory', planner=PLANNER)
    sc = Scenario.from_config(cfg)
    start = PLANNER.plan(sc, options=SolverOptions(initial_trajectory='straight'))
    assert start.history_bits[0] < 6e6   # the straight-line start does not meet S
    assert start.feasible and start.objective_bits >= 6e6
    assert straight.objective_bits >= 6e6 or not straight.feasible


def test_unreachable_end_point_is_infeasible():
    """q_F farther than N V_max delta_t -> infeasible, with the speed needed."""
    r = plan_mission(cfg_with(**{'scenario.max_speed_mps': 0.1}), planner=PLANNER)
    assert r.status == PlanStatus.INFEASIBLE
    assert 'infeasible' in r.message and 'm/s' in r.message


@pytest.mark.slow
def test_literal_uplink_caching_binds_and_is_respected():
    """docs/model.md D1: literal gamma_u caps delivery at about sigma S; plan stays within."""
    cfg = cfg_with(**{'radio.uplink_noise_normalised': False, 'cache.demand_bits': 1e6,
                      'cache.sigma': 1.0, **SHORT})
    assert not caching_implied(Scenario.from_config(cfg))
    r = plan_mission(cfg, planner=PLANNER)
    assert r.evaluation.constraints['caching'].holds
    assert r.objective_bits <= 1e6 + r.evaluation.uplink_bits + 1.0


def test_trajectory_subproblem_is_dpp():
    """The cvxpy reference models are built once and re-solved with parameters (DPP)."""
    assert TrajectoryStep(50).problem.is_dcp(dpp=True)
    assert TrajectoryStep(50, trust_region=True).problem.is_dcp(dpp=True)
    assert TrajectoryStep(50, capped=True).problem.is_dcp(dpp=True)
    assert JointStep(50).problem.is_dcp(dpp=True)


def test_replan_after_deviation_keeps_past_and_meets_constraints():
    """Replanning from a deviated position at slot 50 gives a feasible remaining plan."""
    cfg = cfg_with()
    first = plan_mission(cfg, planner=PLANNER)
    k = 50
    pos = first.q_xy_m[k] + np.array([2.0, 0.0])
    sc = Scenario.from_config(cfg)
    energy = float(energy_margin_j(sc, first.q_xy_m, first.tau)[k - 1])
    r = replan(cfg, first, k, pos, energy, planner=PLANNER)
    assert r.q_xy_m.shape == first.q_xy_m.shape
    np.testing.assert_array_equal(r.q_xy_m[:k], first.q_xy_m[:k])
    np.testing.assert_allclose(r.q_xy_m[k], pos)
    assert r.first_slot == k
    assert_true_constraints(r)
    assert np.max(np.linalg.norm(np.diff(r.q_xy_m[k:], axis=0), axis=1)) <= sc.step_m + 1e-6


@pytest.mark.parametrize('model', ['linear', 'nonlinear'])
def test_replan_method_bcd_matches_the_joint_replan(model):
    """solver.replan_method: the paper's q step (default) replans as well as the joint one.

    Measured on 297 replans of the 33 IPOPT reference scenarios (CHANGELOG.md, performance
    item 16): the worst gap was 2.5e-6.  Here both run on the default mission after deviations
    of 0.5 and 5 m at two slots; the bcd replan never builds a joint step (fresh planners).
    """
    cfg = cfg_with(**{'harvest.model': model})
    first = plan_mission(cfg, planner=PLANNER)
    sc = Scenario.from_config(cfg)
    for k, dev in ((50, 5.0), (120, 0.5)):
        pos = first.q_xy_m[k] + np.array([0.0, dev])
        energy = float(energy_margin_j(sc, first.q_xy_m, first.tau)[k - 1])
        got = {}
        for method in ('bcd', 'joint'):
            planner = Planner()
            got[method] = replan(cfg.updated({'solver.replan_method': method}), first, k, pos,
                                 energy, planner=planner)
            assert_true_constraints(got[method])
            assert bool(planner._cache._joint) == (method == 'joint')
        assert got['bcd'].objective_bits >= got['joint'].objective_bits * (1 - 1e-5), (k, dev)


def test_warm_start_survives_solver_round_off_in_the_previous_plan():
    """A previous plan whose steps exceed V_max delta_t by round-off is still the warm start.

    Plans meet the speed limit to the 1e-6 m tolerance of the true-constraint check; a warm
    start that required it exactly fell back to the straight line (a 3.5x slower replan
    from a worse start, seen after a change of solver settings moved the round-off); so
    did a deviation whose fade-out lengthened a V_max step.  Now the path is blended with
    the straight line just enough to fly.
    """
    from uavbc_ros.core.model import straight_line
    from uavbc_ros.core.planning.replanning import _feasible_warm_start
    cfg = cfg_with(**SHORT)
    sc = Scenario.from_config(cfg)
    planned = plan_mission(cfg, planner=PLANNER).q_xy_m.copy()
    steps = np.linalg.norm(np.diff(planned, axis=0), axis=1)
    i = int(np.argmax(steps))
    assert steps[i] >= sc.step_m * (1 - 1e-6)         # the plan has a transit at V_max
    planned[i + 1] += (planned[i + 1] - planned[i]) / steps[i] * (sc.step_m - steps[i] + 1e-9)
    assert np.max(np.linalg.norm(np.diff(planned, axis=0), axis=1)) > sc.step_m
    moved = sc.replace(start_xy_m=planned[0] + np.array([0.0, 0.5]))
    warm = _feasible_warm_start(moved, planned)
    assert np.max(np.linalg.norm(np.diff(warm, axis=0), axis=1)) <= sc.step_m
    line = straight_line(moved)
    spread = np.max(np.linalg.norm(planned - line, axis=1))
    assert np.max(np.linalg.norm(warm - planned, axis=1)) <= 0.5 + 0.05 * spread


def test_replan_rejects_bad_slot_index():
    """A slot index outside the mission is a ValueError naming the range."""
    cfg = cfg_with(**SHORT)
    first = plan_mission(cfg, planner=PLANNER)
    with pytest.raises(ValueError, match='slot_index'):
        replan(cfg, first, 999, [0.0, 0.0], 0.0, planner=PLANNER)


@pytest.mark.parametrize('model', ['linear', 'nonlinear'])
def test_long_mission_multi_start_runs_on_a_coarse_grid_and_refines(model):
    """N > 200: the portfolio runs on 200 slots, then refines its plan at full resolution.

    The refined plan meets every true constraint and is at least as good as single-start
    runs from the straight line at full resolution: the paper's BCD and the joint block.
    """
    cfg = cfg_with(**{'scenario.duration_s': 120.0, 'harvest.model': model})   # N = 240
    fine = plan_mission(cfg, planner=PLANNER)
    assert fine.q_xy_m.shape == (241, 2)
    assert_true_constraints(fine)
    for method in ('bcd', 'joint'):
        single = plan_mission(cfg.updated({'solver.method': method,
                                           'solver.initial_trajectory': 'straight'}),
                              planner=PLANNER)
        assert fine.objective_bits >= single.objective_bits * (1 - 1e-6), method


@pytest.mark.parametrize('model,limit', [('linear', 50), ('nonlinear', 50), ('nonlinear', 2)])
def test_threaded_portfolio_gives_the_same_plan_as_serial(model, limit):
    """solver.threads only changes where the runs are solved, never the plan.

    With an iteration limit of 2 the runs stop at the limit and are then snapped: a run
    without budget left must not take another iteration on the threads either.
    """
    sets = dict(SHORT, **{'harvest.model': model, 'solver.max_iterations': limit})
    serial = plan_mission(cfg_with(**sets, **{'solver.threads': 1}), planner=Planner())
    threaded = plan_mission(cfg_with(**sets, **{'solver.threads': 2}), planner=Planner())
    np.testing.assert_array_equal(threaded.q_xy_m, serial.q_xy_m)
    np.testing.assert_array_equal(threaded.tau, serial.tau)
    np.testing.assert_array_equal(threaded.eta, serial.eta)
    assert threaded.objective_bits == serial.objective_bits
    assert threaded.iterations == serial.iterations


@pytest.mark.parametrize('model', ['linear', 'nonlinear'])
def test_converged_tolerance_stops_at_once_without_changing_the_plan_much(model):
    """solver.converged_tolerance ends a run at its first change below it.

    With it (1e-6, the default) no run takes more iterations than without it (0), and the
    plan differs by at most a few times that tolerance; every iteration it saves is one
    whose objective change was below it.
    """
    sets = dict(SHORT, **{'harvest.model': model, 'solver.threads': 1})
    planner = Planner()
    full = plan_mission(cfg_with(**sets, **{'solver.converged_tolerance': 0.0}),
                        planner=planner)
    quick = plan_mission(cfg_with(**sets), planner=planner)
    assert_true_constraints(quick)
    assert quick.iterations <= full.iterations
    assert quick.objective_bits == pytest.approx(full.objective_bits, rel=1e-5)
    history = np.asarray(quick.history_bits)
    changes = np.diff(history) / np.maximum(np.abs(history[1:]), 1e-300)
    if quick.iterations < full.iterations:
        assert changes[-1] < 1e-6


def test_repeated_initial_paths_are_run_once():
    """d_sd <= 2 H: the best-rate point is the midpoint, so via_best_rate == via_midpoint.

    ((H^2 + x^2)(H^2 + (D - x)^2) has its minimum at x = D / 2 exactly when
    D <= 2 H.)  The default scenario (D = 10 m, H = 10 m) has three distinct starts; with
    H = 3 m the best-rate point moves towards the source and all four are distinct.
    """
    from uavbc_ros.core.planning.starts import distinct_paths, initial_paths
    sc = Scenario.from_config(cfg_with())
    paths = initial_paths(sc, 'multi_start')
    assert len(paths) == 4 and len(distinct_paths(paths)) == 3
    low = Scenario.from_config(cfg_with(**{'scenario.altitude_m': 3.0}))
    assert len(distinct_paths(initial_paths(low, 'multi_start'))) == 4
    again = distinct_paths([paths[0], paths[0] + 5e-5, paths[0] + 1e-3])
    assert len(again) == 2 and np.array_equal(again[1], paths[0] + 1e-3)


class _RunningToken(CancelToken):
    """A token that tells when its plan first checks it (a BCD iteration has begun)."""

    def __init__(self):
        super().__init__()
        self.checked = threading.Event()

    @property
    def cancelled(self) -> bool:
        self.checked.set()
        return super().cancelled


class _CancelAfter(CancelToken):
    """A token that reads as cancelled from its k-th check on (deterministic cancel)."""

    def __init__(self, k):
        super().__init__()
        self.checks, self.k = 0, k

    @property
    def cancelled(self) -> bool:
        self.checks += 1
        return self.checks >= self.k


def test_cancel_stops_a_running_plan_and_not_later_ones():
    """Planner.cancel ends a running N = 8000 plan (status cancelled); the next plan runs.

    No wall-time bound: the plan is known to be running (its token was checked) when it is
    cancelled, and it must return with ``cancelled``, not finish its iterations.
    """
    planner = Planner()
    cfg = cfg_with(**{'scenario.duration_s': 4000.0})          # N = 8000, seconds to plan
    sc, opts = Scenario.from_config(cfg), SolverOptions.from_config(cfg)
    token = _RunningToken()
    out = {}
    worker = threading.Thread(
        target=lambda: out.setdefault('r', planner.plan(sc, options=opts, cancel=token)))
    worker.start()
    assert token.checked.wait(timeout=120.0)
    planner.cancel()
    worker.join(timeout=120.0)
    assert not worker.is_alive()
    result = out['r']
    assert result.status == PlanStatus.CANCELLED and result.message == 'cancelled'
    assert result.q_xy_m.shape == (8001, 2)
    assert result.evaluation.constraints['speed'].holds
    assert result.evaluation.constraints['energy_causality'].holds
    # cancel() is not permanent: the same planner plans the next call to the end
    again = planner.plan(Scenario.from_config(cfg_with()), options=SolverOptions.from_config(
        cfg_with()))
    assert again.status == PlanStatus.OPTIMAL


def test_cancel_token_stops_only_its_own_call_and_shutdown_stops_all():
    cfg = cfg_with()
    sc, opts = Scenario.from_config(cfg), SolverOptions.from_config(cfg)
    planner = Planner()
    full = planner.plan(sc, options=opts)
    early = planner.plan(sc, options=opts, cancel=_CancelAfter(3))
    assert full.status == PlanStatus.OPTIMAL
    assert early.status == PlanStatus.CANCELLED
    assert early.iterations < full.iterations
    # the best plan so far: every true constraint of the start still holds, objective kept
    assert early.evaluation.constraints['speed'].holds
    assert early.objective_bits <= full.objective_bits * (1 + 1e-12)
    assert early.history_bits == sorted(early.history_bits)
    before = CancelToken()
    before.cancel()
    at_once = planner.plan(sc, options=opts, cancel=before)
    assert at_once.status == PlanStatus.CANCELLED and at_once.iterations == 0
    planner.shutdown()
    assert planner.plan(sc, options=opts).status == PlanStatus.CANCELLED


def test_solver_options_defaults_are_the_schema_defaults():
    """One set of defaults: SolverOptions() is what `uavbc plan` uses on the defaults."""
    assert SolverOptions() == SolverOptions.from_config(load_config())
    cfg = load_config(overrides={'solver.initial_trajectory': 'straight',
                                 'solver.patience': 7, 'benchmark.fixed_path': 'evenly_spaced'})
    opts = SolverOptions.from_config(cfg)
    assert (opts.initial_trajectory, opts.patience, opts.fixed_path) == (
        'straight', 7, 'evenly_spaced')
