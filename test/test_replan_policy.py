"""The planner node's replan policy (uavbc_ros/nodes/replan_policy.py): pure, no rclpy."""

import math
import subprocess
import sys

import numpy as np
from package_info import REPO_ROOT
import pytest
from uavbc_ros.nodes import replan_policy as policy

SETTINGS = policy.ReplanSettings(deviation_m=2.0, min_interval_s=2.0, min_lookahead_slots=1)


def test_the_policy_imports_without_rclpy():
    code = ('import sys\n'
            'import uavbc_ros.nodes.replan_policy\n'
            'bad = sorted(m for m in sys.modules if m.split(".")[0] in ("rclpy", "rosidl_parser",'
            ' "std_msgs", "geometry_msgs"))\n'
            'print(bad)\n'
            'sys.exit(1 if bad else 0)\n')
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          cwd=str(REPO_ROOT), timeout=60)
    assert done.returncode == 0, done.stdout + done.stderr


def test_a_deviation_above_the_threshold_requests_one_replan_per_interval():
    p = policy.ReplanPolicy()
    assert p.observe(policy.Deviation(10.0, 1.0, 1.9), SETTINGS, busy=False) is None
    reason = p.observe(policy.Deviation(10.5, 1.5, 2.5), SETTINGS, busy=False)
    assert reason == 'deviation 2.5 m at mission time 1.500 s'
    # rate limit: counted from the request, in ROS time
    assert p.observe(policy.Deviation(12.4, 3.4, 3.0), SETTINGS, busy=False) is None
    assert p.observe(policy.Deviation(12.5, 3.5, 3.0), SETTINGS, busy=False) is not None
    # and from the adoption of a replan
    p.adopted(20.0)
    assert p.observe(policy.Deviation(21.0, 12.0, 9.0), SETTINGS, busy=False) is None
    assert p.observe(policy.Deviation(22.0, 13.0, 9.0), SETTINGS, busy=False) is not None
    assert p.samples == 6
    assert p.max_deviation_m == 9.0 and p.deviation_m == 9.0
    assert p.mean_deviation_m == pytest.approx((1.9 + 2.5 + 3.0 + 3.0 + 9.0 + 9.0) / 6)


def test_no_request_while_a_solve_runs_and_the_rate_limit_is_not_consumed():
    p = policy.ReplanPolicy()
    assert p.observe(policy.Deviation(5.0, 1.0, 5.0), SETTINGS, busy=True) is None
    assert p.last_replan_s == -math.inf
    assert p.observe(policy.Deviation(5.1, 1.1, 5.0), SETTINGS, busy=False) is not None


def test_mission_time_range_includes_the_final_hover_slot():
    assert policy.mission_time_in_range(0.0, 0.5, 10)
    assert policy.mission_time_in_range(5.5, 0.5, 10)
    assert not policy.mission_time_in_range(5.5001, 0.5, 10)
    assert not policy.mission_time_in_range(-1e-6, 0.5, 10)


def test_lookahead_covers_the_solve_time_only_in_free_running_time():
    # 1.5 x 0.5 s x 10 (speed-up) = 7.5 s of ROS time = 15 slots of 0.5 s, plus one
    assert policy.lookahead_slots(SETTINGS, 0.5, 0.5, 10.0, lockstep=False) == 16
    assert policy.lookahead_slots(SETTINGS, 0.5, 0.5, 10.0, lockstep=True) == 1
    more = policy.ReplanSettings(min_lookahead_slots=20)
    assert policy.lookahead_slots(more, 0.5, 0.5, 10.0, lockstep=False) == 20


def test_planned_position_is_linear_within_a_slot_and_holds_at_the_ends():
    q = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])
    assert np.array_equal(policy.planned_position(q, 1.0, -1.0), q[0])
    assert np.allclose(policy.planned_position(q, 1.0, 0.25), [2.5, 0.0])
    assert np.allclose(policy.planned_position(q, 1.0, 1.5), [10.0, 5.0])
    assert np.array_equal(policy.planned_position(q, 1.0, 7.0), q[2])


def test_replan_state_shifts_the_plan_by_the_deviation_and_predicts_the_energy():
    q = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0], [4.0, 0.0]])
    stored = np.array([0.0, 1.0, 2.0, 3.0, 4.0, 5.0])     # at n slot_s, n = 0..N + 1
    # at t = 1.25 s (slot 1), lookahead 1: from slot 2; the UB is 0.5 m north of the plan
    k, position, energy = policy.replan_state(
        q, stored, 1.0, 100.0, 1.25, 1, pose=(1.25, np.array([1.25, 0.5, 10.0])),
        energy=(1.0, 0.4))
    assert k == 2
    assert np.allclose(position, [2.0, 0.5])
    # measured 0.4 J at t = 1 s where the plan had 1 J: 0.6 J short at slot 2 too
    assert energy == pytest.approx(2.0 - 0.6)
    # unknown pose and energy: the plan's values; the energy is clipped to the capacity
    k, position, energy = policy.replan_state(q, stored, 1.0, 1.5, 0.0, 2)
    assert (k, energy) == (2, 1.5) and np.array_equal(position, q[2])


def test_no_replan_state_when_no_slot_is_left():
    q = np.zeros((5, 2))
    stored = np.zeros(6)
    assert policy.replan_state(q, stored, 1.0, 1.0, 3.0, 1) is None
    assert policy.replan_state(q, stored, 1.0, 1.0, 2.999, 1) is not None
