"""Fleets of K UBs (issue 21).

The steps against independent solvers, the true constraints of every returned plan, K = 1
against the single-UB planner, and bad input via the CLI.
"""

import json
import subprocess

import numpy as np
import pytest

from uavbc_ros.cli import main as uavbc_main
from uavbc_ros.core.config import Config, ConfigError
from uavbc_ros.core.evaluate import evaluate_plan
from uavbc_ros.core.fleet import evaluate_fleet, FleetPlanner, FleetScenario, plan_fleet
from uavbc_ros.core.fleet.steps import separated_step, time_split
from uavbc_ros.core.model import Scenario, straight_line, via_point
from uavbc_ros.core.planner import plan_mission, Planner, SolverOptions
from uavbc_ros.core.tau_step import tau_exact
from uavbc_ros.core.trajectory_step import DirectTrajectoryStep

SHORT = {'scenario.duration_s': 10.0, 'cache.demand_bits': 5.0e5}     # N = 20


def _fleet(**sets):
    return FleetScenario.from_config(Config.from_flat({**SHORT, **sets}))


def _check_plan(result):
    """Every true constraint of a returned fleet plan, recomputed here from the arrays."""
    fsc = result.scenario
    qs = [p.q_xy_m for p in result.plans]
    taus = [p.tau for p in result.plans]
    etas = [p.eta for p in result.plans]
    for sc, plan in zip(fsc.ubs, result.plans):
        ev = evaluate_plan(sc, plan.q_xy_m, plan.tau, plan.eta, check_demand=False)
        assert ev.feasible, ev.failed()
        assert ev.objective_bits == pytest.approx(plan.objective_bits, rel=1e-12)
    assert np.max(np.sum(taus, axis=0)) <= 1.0 + 1e-9
    if fsc.size > 1:
        gaps = [np.linalg.norm(qs[i] - qs[j], axis=1) for i in range(fsc.size)
                for j in range(i)]
        assert np.min(gaps) >= fsc.min_separation_m - 1e-6
    again = evaluate_fleet(fsc, qs, taus, etas)
    assert again.feasible == result.feasible
    assert again.objective_bits == pytest.approx(result.objective_bits, rel=1e-12)


def test_k1_is_the_single_ub_planner_bit_for_bit():
    """fleet.size = 1 (the default) plans exactly what plan_mission plans."""
    cfg = Config.from_flat(SHORT)
    single = plan_mission(cfg)
    fleet = plan_fleet(cfg)
    assert fleet.scenario.size == 1
    plan = fleet.plans[0]
    for name in ('q_xy_m', 'tau', 'eta'):
        assert np.array_equal(getattr(plan, name), getattr(single, name)), name
    assert plan.objective_bits == single.objective_bits
    assert fleet.objective_bits == single.objective_bits
    assert plan.history_bits == single.history_bits
    assert FleetScenario.from_config(cfg).ubs[0].sigma == cfg.cache.sigma


def test_time_split_k1_matches_the_single_ub_greedy():
    """With one UB and share 1 the LP is P1^tau: same optimum as tau_exact."""
    sc = Scenario.from_config(Config.from_flat(SHORT))
    q = via_point(sc, 0.5 * (sc.source_xy_m + sc.destination_xy_m))
    prob = Planner.tau_problem(sc, q, np.full(sc.num_slots + 1, sc.eta_max))
    (tau,) = time_split([prob])
    assert prob.objective(tau) == pytest.approx(prob.objective(tau_exact(prob)), rel=1e-7)
    assert prob.is_feasible(tau, 0.0)


def test_time_split_against_an_independent_lp():
    """K = 2 time split against the LP written with cumulative sums (cvxpy, Clarabel)."""
    cvxpy = pytest.importorskip('cvxpy')
    fsc = _fleet(**{'fleet.size': 2})
    probs, qs = [], []
    for k, sc in enumerate(fsc.ubs):
        q = via_point(sc, sc.source_xy_m + np.array([2.0 + 3.0 * k, 0.0]))
        qs.append(q)
        probs.append(Planner.tau_problem(sc, q, np.full(sc.num_slots + 1, sc.eta_max)))
    taus = time_split(probs)
    n1 = fsc.num_slots + 1
    x = [cvxpy.Variable(n1) for _ in probs]
    cons = [sum(x) <= 1]
    for p, t in zip(probs, x):
        scale = float(np.max(p.harvest_j + p.circuit_j))
        cons += [t >= 0, t <= 1,
                 p.initial_j / scale + cvxpy.cumsum(cvxpy.multiply(
                     p.harvest_j / scale, 1 - t) - p.circuit_j / scale * t) >= 0]
    b = max(float(np.max(p.bits_per_tau)) for p in probs)
    obj = cvxpy.Maximize(sum(p.bits_per_tau / b @ t for p, t in zip(probs, x)))
    cvxpy.Problem(obj, cons).solve(solver='CLARABEL')
    mine = sum(p.objective(t) for p, t in zip(probs, taus))
    assert mine == pytest.approx(obj.value * b, rel=1e-6)
    assert np.max(taus[0] + taus[1]) <= 1.0 + 1e-12
    for p, t in zip(probs, taus):
        assert p.energy_margin_j(t).min() >= -1e-15


def test_separated_step_without_separation_is_the_single_ub_step():
    """d_min = 0: the fleet's step is the single-UB Clarabel step of trajectory_step."""
    sc = Scenario.from_config(Config.from_flat(SHORT))
    q = straight_line(sc)
    prob = Planner.tau_problem(sc, q, np.full(sc.num_slots + 1, sc.eta_max))
    tau = tau_exact(prob)
    eta = np.full(sc.num_slots + 1, sc.eta_max)
    ref = DirectTrajectoryStep(sc.num_slots, structured=False).solve(sc, q, tau, eta)
    mine = separated_step(sc, q, tau, eta, [], 0.0, 0)
    assert np.max(np.abs(mine - ref)) < 1e-5


def test_separated_step_meets_the_true_separation():
    """Two coincident paths: one step of UB 1 keeps d_min from UB 0 in every slot."""
    fsc = _fleet(**{'fleet.size': 2, 'fleet.start_xy_m': [[0.0, 10.0], [0.0, 6.0]],
                    'fleet.end_xy_m': [[20.0, 10.0], [20.0, 6.0]]})
    sc0, sc1 = fsc.ubs
    mid = 0.5 * (sc0.source_xy_m + sc0.destination_xy_m)
    q0, q1 = via_point(sc0, mid), via_point(sc1, mid)
    tau = np.full(fsc.num_slots + 1, 0.3)
    eta = np.full(fsc.num_slots + 1, sc1.eta_max)
    q_new = separated_step(sc1, q1, tau, eta, [(0, q0)], 2.0, 1, energy=False)
    assert np.min(np.linalg.norm(q_new - q0, axis=1)) >= 2.0 - 1e-6
    steps = np.linalg.norm(np.diff(q_new, axis=0), axis=1)
    assert steps.max() <= sc1.step_m + 1e-6


@pytest.mark.parametrize('size', [2, 3])
def test_fleet_plan_meets_every_true_constraint(size):
    """A fleet plan: feasible, checked here, at least the best single UB, never worse."""
    cfg = Config.from_flat({**SHORT, 'fleet.size': size})
    result = FleetPlanner().plan(FleetScenario.from_config(cfg),
                                 SolverOptions.from_config(cfg), benchmarks=True)
    assert result.feasible, result.message
    _check_plan(result)
    assert np.all(np.diff(result.history_bits) >= -1e-9 * result.objective_bits)
    best = result.benchmarks['best_single']['objective_bits']
    assert result.objective_bits >= best * (1.0 - 1e-9)
    assert result.benchmarks['independent']['objective_bits'] > 0.0


def test_fleet_json_per_ub(tmp_path, capsys):
    """Check that uavbc plan --set fleet.size=2 writes the fleet JSON with one entry per UB."""
    out = tmp_path / 'plan.json'
    proc = _cli(capsys, 'plan', '--set', 'fleet.size=2', '--set', 'scenario.duration_s=10',
                '--set', 'cache.demand_bits=5e5', '--out', str(out))
    assert proc.returncode == 0, proc.stderr
    data = json.loads(out.read_text())
    assert data['fleet_size'] == 2 and len(data['ubs']) == 2
    assert set(data['constraints']) == {'time_sharing', 'separation', 'demand'}
    assert all(c['holds'] for c in data['constraints'].values())
    assert data['objective_bits'] == pytest.approx(
        sum(ub['objective_bits'] for ub in data['ubs']))
    assert set(data['benchmarks']) == {'best_single', 'independent'}


def test_k1_json_is_unchanged(tmp_path, capsys):
    """The default (K = 1) JSON has exactly today's fields."""
    out = tmp_path / 'plan.json'
    proc = _cli(capsys, 'plan', '--set', 'scenario.duration_s=10',
                '--set', 'cache.demand_bits=5e5', '--out', str(out))
    assert proc.returncode == 0, proc.stderr
    data = json.loads(out.read_text())
    cfg = Config.from_flat(SHORT)
    expected = plan_mission(cfg).to_json_dict()
    assert set(data) == set(expected) | {'config', 'warnings'}
    assert data['q_xy_m'] == expected['q_xy_m'] and data['tau'] == expected['tau']


def _cli(capsys, *args):
    """Run ``uavbc ARGS`` in-process; its exit status and output as a CompletedProcess."""
    capsys.readouterr()
    code = uavbc_main(list(args))
    out, err = capsys.readouterr()
    return subprocess.CompletedProcess(args, code, out, err)


@pytest.mark.parametrize('sets,code,key', [
    (['fleet.size=0'], 2, 'fleet.size'),
    (['fleet.size=2', 'fleet.start_xy_m=[[0,10]]'], 2, 'fleet.start_xy_m'),
    (['fleet.size=2', 'fleet.start_xy_m=[[0,10],[0,11]]'], 2, 'fleet.start_xy_m'),
    (['fleet.size=2', 'fleet.end_xy_m=[[20,10],[20,10.5]]'], 2, 'fleet.end_xy_m'),
    (['fleet.size=2', 'fleet.cache_sigma=[0.6,0.6]'], 2, 'fleet.cache_sigma'),
    (['fleet.size=2', 'fleet.start_xy_m=[[0,10],[0,-10]]', 'fleet.end_xy_m=[[0,-10],[0,10]]',
      'fleet.min_separation_m=15', 'scenario.duration_s=2', 'scenario.max_speed_mps=10'],
     3, 'fleet.min_separation_m'),
])
def test_bad_fleet_input_exits_with_one_line_naming_the_key(sets, code, key, capsys):
    """K < 1, wrong list lengths, starts / ends too close, infeasible separation."""
    args = ['plan']
    for item in sets:
        args += ['--set', item]
    proc = _cli(capsys, *args)
    assert proc.returncode == code, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and key in lines[0], proc.stderr
    assert 'Traceback' not in proc.stderr


def test_fleet_scenario_lists_and_defaults():
    """Given lists set each UB; empty ones give the documented row and sigma / K."""
    one = _fleet(**{'fleet.start_xy_m': [[1.0, 2.0]], 'fleet.cache_sigma': [0.3]}).ubs[0]
    assert one.start_xy_m.tolist() == [1.0, 2.0] and one.sigma == 0.3
    fsc = _fleet(**{'fleet.size': 3})
    assert [sc.start_xy_m.tolist() for sc in fsc.ubs] == [[0.0, 10.0], [0.0, 6.0],
                                                          [0.0, 2.0]]
    assert [sc.end_xy_m.tolist() for sc in fsc.ubs] == [[20.0, 10.0], [20.0, 6.0],
                                                        [20.0, 2.0]]
    assert [sc.sigma for sc in fsc.ubs] == [0.5 / 3] * 3
    assert fsc.cached_bits == pytest.approx(0.5 * fsc.demand_bits)


def test_fleet_scenario_errors_name_the_key():
    """FleetScenario.from_config raises ConfigError naming the key."""
    with pytest.raises(ConfigError, match='fleet.cache_sigma'):
        _fleet(**{'fleet.size': 2, 'fleet.cache_sigma': [0.5]})


@pytest.mark.slow
def test_fleet_default_mission_k2():
    """K = 2 on the default 200-slot mission: feasible, at least the best single UB."""
    result = plan_fleet(Config.from_flat({'fleet.size': 2}), benchmarks=True)
    assert result.feasible
    _check_plan(result)
    assert result.objective_bits >= result.benchmarks['best_single']['objective_bits']


@pytest.mark.slow
@pytest.mark.parametrize('seed', [0, 1])
def test_fleet_bcd_reaches_the_ipopt_reference(seed):
    """K = 2, N = 20: BCD >= 99.5 % of the better feasible IPOPT value (two starts)."""
    pytest.importorskip('casadi')
    from uavbc_ros.core.fleet.reference import solve_fleet_reference
    rng = np.random.default_rng(seed)
    start = rng.uniform(-10, 0, 2)
    cfg = Config.from_flat({**SHORT, 'fleet.size': 2,
                            'scenario.source_xy_m': rng.uniform(0, 10, 2).tolist(),
                            'scenario.start_xy_m': start.tolist(),
                            'scenario.end_xy_m': (start + [25.0, 0.0]).tolist()})
    bcd = plan_fleet(cfg)
    assert bcd.feasible
    _check_plan(bcd)
    values = []
    for begin in ('straight', bcd):
        ev = solve_fleet_reference(bcd.scenario, begin)[3]
        if ev.feasible:
            values.append(ev.objective_bits)
    assert values
    assert bcd.objective_bits >= 0.995 * max(values)
