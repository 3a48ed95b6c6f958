"""The acceleration limit ``scenario.max_accel_mps2`` (docs/model.md D11) and vehicle_sim's.

Every returned plan meets |q_{n+1} - 2 q_n + q_{n-1}| <= a_max delta_t^2 and the rests
q_1 = q_0, q_{N-1} = q_N, checked here on the second differences themselves; a_max = 0
gives the plans of before the limit bit for bit (hashes in
fixtures/accel_zero_plans.json); the IPOPT reference agrees with the planner under the
limit; the simulated vehicle saturates its acceleration; bad values are refused.
"""

import hashlib
import json
import math
import os
from pathlib import Path
import subprocess
import sys

import numpy as np
from process_harness import NodeProcess
import pytest

from uavbc_ros.core.config import Config, ConfigError
from uavbc_ros.core.evaluate import evaluate_plan, POSITION_TOL_M
from uavbc_ros.core.model import acceleration
from uavbc_ros.core.model import Scenario
from uavbc_ros.core.model.kinematics import (blended_reference_at, KinematicVehicle, reference_at,
                                             TimedPath, VehicleParams)
from uavbc_ros.core.planning.planner import plan_mission, Planner, replan
from uavbc_ros.core.planning.result import PlanStatus
from uavbc_ros.core.reference.reference_ipopt import best_reference

pytestmark = pytest.mark.ros

FIXTURE = Path(__file__).parent / 'fixtures' / 'accel_zero_plans.json'
BIN = Path(sys.executable).parent
SHORT = {'scenario.duration_s': 15.0}          # N = 30


@pytest.fixture(scope='module')
def planner():
    """One planner for the module (compiled subproblems reused)."""
    return Planner()


def assert_accel_limited(sc, q):
    """Check the D11 constraint on the path itself (not through evaluate)."""
    q = np.asarray(q)
    bound = sc.max_accel_mps2 * sc.slot_s ** 2
    d2 = q[2:] - 2.0 * q[1:-1] + q[:-2]
    assert np.max(np.linalg.norm(d2, axis=1)) <= bound + POSITION_TOL_M
    assert np.linalg.norm(q[1] - q[0]) <= POSITION_TOL_M          # at rest at q_I
    assert np.linalg.norm(q[-1] - q[-2]) <= POSITION_TOL_M        # at rest at q_F


def plan_hash(result):
    h = hashlib.sha256()
    for a in (result.q_xy_m, result.tau, result.eta):
        h.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
    return h.hexdigest()


@pytest.mark.parametrize('overrides', [
    pytest.param({}, id='default-joint-slot_ipm'),
    pytest.param({'solver.method': 'bcd'}, id='bcd'),
    pytest.param({'harvest.model': 'nonlinear'}, id='nleh'),
    pytest.param({'solver.backend': 'cvxpy_clarabel'}, id='cvxpy'),
    pytest.param({'radio.uplink_noise_normalised': False, 'cache.demand_bits': 1.0e4},
                 id='capped-literal-uplink'),
    pytest.param({'solver.trust_region_m': 2.0, 'solver.backend': 'clarabel'},
                 id='trust-region-clarabel'),
])
@pytest.mark.parametrize('a_max', [0.5, 2.0, 5.0])
def test_every_plan_meets_the_acceleration_limit(planner, overrides, a_max):
    cfg = Config.from_flat({**SHORT, **overrides, 'scenario.max_accel_mps2': a_max})
    result = plan_mission(cfg, planner=planner)
    sc = result.scenario
    assert result.status != PlanStatus.SOLVER_ERROR, result.message
    assert_accel_limited(sc, result.q_xy_m)
    check = result.evaluation.constraints['acceleration']
    assert check.holds and check.unit == 'm/s^2'
    assert result.evaluation.failed() in ([], ['demand']), result.message
    again = evaluate_plan(sc, result.q_xy_m, result.tau, result.eta)
    assert again.constraints['acceleration'].max_violation == check.max_violation
    assert acceleration.peak_accel_mps2(sc, result.q_xy_m) <= a_max * (1 + 1e-5)


def test_default_mission_plan_is_limited_and_costs_a_little(planner):
    free = plan_mission(Config.from_flat(), planner=planner)
    limited = plan_mission(Config.from_flat({'scenario.max_accel_mps2': 2.0}), planner=planner)
    assert_accel_limited(limited.scenario, limited.q_xy_m)
    assert limited.feasible
    # the unlimited plan needs 40 m/s^2 (a V_max step from a hover); the limit costs bits
    assert acceleration.peak_accel_mps2(free.scenario, free.q_xy_m) > 30.0
    assert 0.9 * free.objective_bits < limited.objective_bits < free.objective_bits
    assert 'acceleration' not in free.evaluation.constraints          # a_max = 0: unlimited
    assert 'Clarabel' in limited.message                 # routed off the slot solver


@pytest.mark.parametrize('name', json.loads(FIXTURE.read_text())['plans'])
def test_zero_acceleration_gives_the_plans_of_before_bit_for_bit(planner, name):
    case = json.loads(FIXTURE.read_text())['plans'][name]
    from uavbc_ros.core.solvers import slot_ipm
    if not slot_ipm.available():     # (its candidate kernel serves every backend)
        pytest.skip('the fixture was computed with the compiled library built')
    cfg = Config.from_flat({**case['overrides'], 'scenario.max_accel_mps2': 0.0})
    result = plan_mission(cfg, planner=planner)
    assert result.evaluation.objective_bits == case['objective_bits']
    assert plan_hash(result) == case['sha256']


@pytest.mark.parametrize('overrides', [
    pytest.param({}, id='leh'),
    pytest.param({'harvest.model': 'nonlinear'}, id='nleh'),
])
def test_ipopt_reference_agrees_under_the_limit(planner, overrides):
    """Same rule as test_bcd_vs_ipopt: BCD >= 99.9 % of the best IPOPT local optimum."""
    cfg = Config.from_flat({**SHORT, **overrides, 'scenario.max_accel_mps2': 1.0})
    bcd = plan_mission(cfg, planner=planner)
    best, results = best_reference(cfg, starts=('straight', 'via_midpoint', bcd),
                                   check_demand=False)
    assert best.feasible, [r.summary() for r in results]
    assert best.evaluation.constraints['acceleration'].holds
    assert_accel_limited(bcd.scenario, best.q_xy_m)
    assert bcd.objective_bits / best.objective_bits >= 0.999
    # and the limit binds: without it both reach more
    free = plan_mission(Config.from_flat({**SHORT, **overrides}), planner=planner)
    assert free.objective_bits > bcd.objective_bits


def test_too_small_a_max_is_infeasible_with_the_needed_value(planner):
    sc = Scenario.from_config(Config.from_flat())
    need = acceleration.min_accel_mps2(sc, 20.0)
    result = plan_mission(Config.from_flat({'scenario.max_accel_mps2': 0.98 * need}),
                          planner=planner)
    assert result.status == PlanStatus.INFEASIBLE
    assert 'scenario.max_accel_mps2' in result.message and 'needs >=' in result.message
    ok = plan_mission(Config.from_flat({'scenario.max_accel_mps2': 1.02 * need}),
                      planner=planner)
    assert ok.evaluation.constraints['acceleration'].holds
    assert ok.evaluation.constraints['speed'].holds
    assert_accel_limited(ok.scenario, ok.q_xy_m)


def test_max_reach_is_the_one_dimensional_optimum():
    sc = Scenario.from_config(Config.from_flat({'scenario.duration_s': 5.0,
                                                'scenario.max_accel_mps2': 1.0}))
    # N = 10, A = 0.25 m, V delta_t = 10 m: steps 0, .25, .5, .75, 1, 1, .75, .5, .25, 0
    assert acceleration.max_reach_m(sc) == pytest.approx(5.0)
    assert acceleration.min_accel_mps2(sc, 5.0) == pytest.approx(1.0, rel=1e-9)
    assert math.isinf(acceleration.max_reach_m(sc, 0.0))


def test_replan_carries_the_velocity_and_keeps_the_limit(planner):
    cfg = Config.from_flat({'scenario.duration_s': 30.0, 'scenario.max_accel_mps2': 2.0})
    first = plan_mission(cfg, planner=planner)
    k = 4
    moved = first.q_xy_m[k] + np.array([0.3, -0.2])
    part = replan(cfg, first, k, moved, 0.0, planner=planner)
    sub = part.scenario
    assert sub.before_xy_m is not None
    np.testing.assert_allclose(sub.before_xy_m,
                               moved - (first.q_xy_m[k] - first.q_xy_m[k - 1]))
    assert part.evaluation.constraints['acceleration'].holds
    q = part.q_xy_m[k:]
    d2 = np.vstack([sub.before_xy_m, q[:2]])
    assert np.linalg.norm(d2[2] - 2 * d2[1] + d2[0]) <= sub.accel_step_m + POSITION_TOL_M


def test_config_refuses_bad_values():
    for bad in (-1.0, float('nan'), float('inf'), 'fast', 1.0e4):
        with pytest.raises(ConfigError) as err:
            Config.from_flat({'scenario.max_accel_mps2': bad})
        assert 'scenario.max_accel_mps2 must be a finite number >= 0 and <= 1000' in str(err.value)
    assert Config.from_flat().scenario.max_accel_mps2 == 0.0


def test_cli_exit_codes(tmp_path):
    env = dict(os.environ)
    for value in ('-1', '.nan', '.inf'):
        done = subprocess.run([str(BIN / 'uavbc'), 'plan', '--set',
                               'scenario.max_accel_mps2=' + value],
                              capture_output=True, text=True, timeout=120, env=env)
        assert done.returncode == 2, done.stderr
        assert 'scenario.max_accel_mps2 must be' in done.stderr
        assert 'Traceback' not in done.stderr
    out = tmp_path / 'plan.json'
    done = subprocess.run([str(BIN / 'uavbc'), 'plan', '--set', 'scenario.max_accel_mps2=0.001',
                           '--out', str(out)], capture_output=True, text=True, timeout=120,
                          env=env)
    assert done.returncode == 3, done.stdout + done.stderr
    assert 'needs >= 0.00808' in done.stderr
    data = json.loads(out.read_text())
    assert data['constraints']['acceleration']['holds'] is False


def test_multirotor_profile_plans_a_flyable_path(planner):
    from uavbc_ros.core.config import load_config
    cfg = load_config(Path(__file__).parents[1] / 'config' / 'multirotor.yaml')
    assert cfg.scenario.max_accel_mps2 == 2.5 and cfg.scenario.max_speed_mps == 10.0
    result = plan_mission(cfg, planner=planner)
    assert result.feasible, result.message
    assert_accel_limited(result.scenario, result.q_xy_m)


# --- vehicle_sim's follower (core) --------------------------------------------------------
def fly(q, slot_s, a_vehicle, t_end_s, dt_s=0.05):
    path = TimedPath.from_slots(1.0, slot_s, q)
    veh = KinematicVehicle(VehicleParams(max_speed_mps=20.0, max_accel_mps2=a_vehicle),
                           q[0], np.random.default_rng(0))
    veh.set_path(path)
    t, dev, air, max_change = 0.0, 0.0, veh.air_velocity_mps.copy(), 0.0
    while t < t_end_s:
        veh.step(t, dt_s)
        t += dt_s
        dev = max(dev, float(np.linalg.norm(veh.position_xy_m - reference_at(path, t)[0])))
        max_change = max(max_change, float(np.linalg.norm(veh.air_velocity_mps - air)) / dt_s)
        air = veh.air_velocity_mps.copy()
    return dev, max_change


def test_vehicle_sim_tracks_a_limited_plan_and_lags_behind_an_unlimited_one(planner):
    free = plan_mission(Config.from_flat(SHORT), planner=planner)
    limited = plan_mission(Config.from_flat({**SHORT, 'scenario.max_accel_mps2': 2.0}),
                           planner=planner)
    dev, change = fly(limited.q_xy_m, 0.5, 2.0, 18.0)
    assert dev <= 2.0 * 0.5 ** 2 / 8.0 + 1e-6      # the blend's a dt^2 / 8
    assert change <= 2.0 * (1 + 1e-9)
    dev_free, change_free = fly(free.q_xy_m, 0.5, 2.0, 18.0)
    assert dev_free > 2.0                           # lags by metres
    assert change_free <= 2.0 * (1 + 1e-9)          # saturated
    dev_unlimited, _ = fly(free.q_xy_m, 0.5, 0.0, 18.0)
    assert dev_unlimited < 1e-9                     # 0: the old follower, exact


def test_blended_reference_meets_the_plan_between_corners():
    q = np.array([[0.0, 0.0], [0.0, 0.0], [0.5, 0.0], [1.5, 0.0], [2.0, 0.0], [2.0, 0.0]])
    path = TimedPath.from_slots(0.0, 0.5, q)
    for t in (0.1, 0.25 + 1e-9, 0.75 - 1e-9, 1.25 + 1e-9, 2.25 - 1e-9, 2.4):
        ref, _ = reference_at(path, t)         # at the edges of the blend windows
        blend, _ = blended_reference_at(path, t)
        np.testing.assert_allclose(blend, ref, atol=1e-8)
    blend, vel = blended_reference_at(path, 1.0)    # the corner at q_2: cut by A / 8
    assert np.linalg.norm(blend - q[2]) == pytest.approx(0.5 / 8.0)
    np.testing.assert_allclose(vel, [1.5, 0.0])


def test_vehicle_params_refuse_a_negative_acceleration():
    with pytest.raises(ValueError, match='vehicle.max_accel_mps2 must be >= 0'):
        VehicleParams(max_speed_mps=10.0, max_accel_mps2=-1.0)
    with pytest.raises(ValueError, match='vehicle.max_accel_mps2'):
        VehicleParams(max_speed_mps=10.0, max_accel_mps2=float('nan'))


def test_vehicle_sim_node_refuses_a_bad_acceleration(tmp_path):
    proc = NodeProcess('vehicle_sim', tmp_path, {'vehicle.max_accel_mps2': -2.0}).start()
    try:
        code = proc.proc.wait(timeout=60.0)
    finally:
        proc.stop()
    assert code == 2, proc.log()
    assert 'vehicle.max_accel_mps2' in proc.log() and 'Traceback' not in proc.log()
