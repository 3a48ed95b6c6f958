"""Bad messages and run-time parameter sets against the execution nodes (docs/reliability.md).

In-process node tests with real messages over DDS (exec_harness, sim time): NaN and
wrong-frame poses, stale, future and out-of-order stamps, empty and malformed paths and
schedules, schedule length not matching the plan, and out-of-range or read-only parameter
sets.  Each bad input is rejected with a reason (counted, kept as the last reason and
logged) and the node keeps running on its last good data.
"""

import math

from exec_harness import overrides, SimHarness
from geometry_msgs.msg import PoseStamped, TwistStamped
import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from uavbc_interfaces.msg import BackscatterCommand, Float64Stamped
from uavbc_interfaces.msg import Schedule as ScheduleMsg

from uavbc_ros.core.execution.pose_gate import PoseGate
from uavbc_ros.nodes import conversions as cv
from uavbc_ros.nodes.backscatter_controller import BackscatterController
from uavbc_ros.nodes.channel_sim import ChannelSim
from uavbc_ros.nodes.qos import latched_qos, sensor_qos, stream_qos
from uavbc_ros.nodes.setpoint_bridge import SetpointBridge
from uavbc_ros.nodes.vehicle_sim import VehicleSim

pytestmark = pytest.mark.ros

START_S = 60.0


@pytest.fixture
def harness():
    h = SimHarness(start_s=50.0)
    yield h
    h.close()


def pose_msg(xyz, stamp_s, frame='map'):
    return cv.pose_to_msg(tuple(xyz), stamp_s, frame_id=frame)


def bad_poses(now_s):
    """(message, reason fragment) for every kind of bad pose at ROS time ``now_s``."""
    return [
        (pose_msg((math.nan, 0.0, 10.0), now_s), 'finite'),
        (pose_msg((0.0, math.inf, 10.0), now_s), 'finite'),
        (pose_msg((0.0, 0.0, 10.0), now_s, frame='odom'), "frame must be 'map'"),
        (pose_msg((0.0, 0.0, 10.0), now_s - 5.0), 'stale'),
        (pose_msg((0.0, 0.0, 10.0), now_s + 5.0), 'future'),
    ]


def send_and_wait(h, pub, msg, counter, before):
    pub.publish(msg)
    # a deadline (the wait ends when the count grows), generous for a loaded machine
    assert h.wait_for(lambda: counter() > before, 30.0), 'message was not rejected'


def set_parameter(h, node_name, name, value):
    client = AsyncParameterClient(h.node, node_name)
    assert h.wait_for(client.services_are_ready, 30.0)
    future = client.set_parameters([Parameter(name, value=value)])
    assert h.wait_for(future.done, 30.0)
    return future.result().results[0]


# --- pose gate (core, no ROS) ----------------------------------------------------------------
def test_pose_gate_rules():
    gate = PoseGate(max_age_s=1.0, max_future_s=0.5)
    assert gate.check(10.0, 10.2) is None
    assert 'stale' in gate.check(8.0, 10.2)
    assert 'future' in gate.check(11.0, 10.2)
    assert 'out of order' in gate.check(9.9, 10.3)
    assert gate.check(10.1, 10.3) is None
    assert 'finite' in gate.check(math.nan, 10.3)
    assert gate.rejected == 4 and gate.last_stamp_s == 10.1
    # the clock jumps back: the ordering history is dropped, the new time line accepted
    assert gate.check(2.0, 2.1) is None and gate.clock_jumps == 1
    # no clock yet (sim time before /clock): only the ordering is checked
    fresh = PoseGate(max_age_s=1.0)
    assert fresh.check(100.0, 0.0) is None and 'out of order' in fresh.check(99.0, 0.0)
    with pytest.raises(ValueError, match='max_age_s'):
        PoseGate(max_age_s=0.0)


# --- backscatter_controller -------------------------------------------------------------------
def test_controller_rejects_bad_poses_and_keeps_backscattering_on_good_ones(harness):
    h = harness
    ctrl = h.add(BackscatterController, parameter_overrides=overrides(
        buffer__capacity_j=1.0, buffer__initial_energy_j=1e-3, pose_timeout_s=0.5,
        diagnostics_period_s=0.1))
    n = 40
    plan_pub = h.node.create_publisher(cv.Path, 'plan', latched_qos())
    sched_pub = h.node.create_publisher(ScheduleMsg, 'schedule', latched_qos())
    plan_pub.publish(cv.plan_to_path(np.zeros((n, 2)), 10.0, START_S, 0.5))
    sched_pub.publish(cv.schedule_to_msg(cv.Schedule(START_S, 0.5, 0, np.ones(n),
                                                     np.full(n, 0.2))))
    pose_pub = h.node.create_publisher(PoseStamped, 'pose', sensor_qos())
    rate_pub = h.node.create_publisher(Float64Stamped, 'rate_bps', stream_qos())
    commands = []
    h.node.create_subscription(BackscatterCommand, 'backscatter/command',
                               lambda m: commands.append(cv.command_from_msg(m)), stream_qos())
    h.now_s = START_S + 0.5
    h.settle()
    assert h.wait_for(lambda: ctrl.slot_executor.schedule is not None)

    def good(t):
        pose_pub.publish(pose_msg((0.0, 0.0, 10.0), t))
        rate_pub.publish(cv.stamped_msg(100.0, t))
    h.run_until(START_S + 1.0, before_step=good)
    assert ctrl.pose_fresh and commands[-1].mode == cv.Mode.BACKSCATTER
    for msg, fragment in bad_poses(h.now_s) + [
            (pose_msg((0.0, 0.0, 10.0), h.now_s - 0.3), 'out of order')]:
        send_and_wait(h, pose_pub, msg, lambda: ctrl.pose_rejections, ctrl.pose_rejections)
        assert fragment in ctrl.last_pose_rejection, ctrl.last_pose_rejection
    # the bad poses did not move the UB: the deviation from the plan (0, 0) stays 0
    assert ctrl.plan_deviation_m(h.now_s) == pytest.approx(0.0)
    h.run_until(START_S + 1.5, before_step=good)
    assert ctrl.pose_fresh and commands[-1].mode == cv.Mode.BACKSCATTER
    # only bad poses: after pose_timeout_s the controller falls back to harvest-only
    h.run_until(START_S + 2.5, before_step=lambda t: pose_pub.publish(
        pose_msg((math.nan, 0.0, 10.0), t)))
    assert not ctrl.pose_fresh and commands[-1].mode == cv.Mode.HARVEST


def test_controller_rejects_empty_and_malformed_paths_and_schedules(harness):
    h = harness
    ctrl = h.add(BackscatterController, parameter_overrides=overrides(
        buffer__capacity_j=1.0, buffer__initial_energy_j=1e-6))
    n = 4
    plan_pub = h.node.create_publisher(cv.Path, 'plan', latched_qos())
    sched_pub = h.node.create_publisher(ScheduleMsg, 'schedule', latched_qos())
    plan_pub.publish(cv.plan_to_path(np.zeros((n, 2)), 10.0, START_S, 0.5))
    sched_pub.publish(cv.schedule_to_msg(cv.Schedule(START_S, 0.5, 7, np.full(n, 0.5),
                                                     np.full(n, 0.2))))
    h.settle()
    assert h.wait_for(lambda: ctrl.slot_executor.schedule is not None)
    good = ctrl.slot_executor.schedule

    def rejected(pub, msg, fragment):
        send_and_wait(h, pub, msg, lambda: ctrl.rejections, ctrl.rejections)
        assert fragment in ctrl.last_rejection, ctrl.last_rejection
        assert ctrl.slot_executor.schedule is good

    empty = cv.Path()
    empty.header.frame_id = 'map'
    rejected(plan_pub, empty, 'N + 1 >= 2 poses')
    nan_plan = cv.plan_to_path(np.zeros((n, 2)), 10.0, START_S, 0.5)
    nan_plan.poses[1].pose.position.x = math.nan
    rejected(plan_pub, nan_plan, 'finite')
    uneven = cv.plan_to_path(np.zeros((n, 2)), 10.0, START_S, 0.5)
    uneven.poses[2].header.stamp = cv.time_to_msg(START_S + 5.0)
    rejected(plan_pub, uneven, 'equally spaced')
    rejected(sched_pub, ScheduleMsg(), 'schedule')
    short = cv.schedule_to_msg(cv.Schedule(START_S, 0.5, 8, np.full(n, 0.5), np.full(n, 0.2)))
    short.eta = list(short.eta)[:-2]
    rejected(sched_pub, short, 'same length')
    nan_tau = cv.schedule_to_msg(cv.Schedule(START_S, 0.5, 8, np.full(n, 0.5),
                                             np.full(n, 0.2)))
    nan_tau.tau = [0.5, math.nan, 0.5, 0.5]
    rejected(sched_pub, nan_tau, 'tau must be finite')
    longer = cv.schedule_to_msg(cv.Schedule(START_S, 0.5, 8, np.full(n + 3, 0.5),
                                            np.full(n + 3, 0.2)))
    rejected(sched_pub, longer, '7 tau/eta entries but the plan has 4 poses')
    # stamped as the plan's (same plan stamp) but with another start: inconsistent pair
    shifted = cv.schedule_to_msg(cv.Schedule(START_S + 0.3, 0.5, 8, np.full(n, 0.5),
                                             np.full(n, 0.2),
                                             stamp_ns=int(round(START_S * 1e9))))
    rejected(sched_pub, shifted, 'differ from the plan stamps')
    negative_slot = cv.schedule_to_msg(cv.Schedule(START_S, 0.5, 8, np.full(n, 0.5),
                                                   np.full(n, 0.2)))
    negative_slot.slot_s = -0.5
    rejected(sched_pub, negative_slot, 'slot')
    # the node still runs on the last good schedule and accepts a good one
    sched_pub.publish(cv.schedule_to_msg(cv.Schedule(START_S, 0.5, 9, np.full(n, 0.1),
                                                     np.full(n, 0.1))))
    assert h.wait_for(lambda: ctrl.slot_executor.schedule.plan_id == 9)


@pytest.mark.parametrize('name, value, fragment', [
    ('pose_timeout_s', -1.0, 'read-only'),
    ('buffer.capacity_j', 0.0, 'read-only'),
    ('rate_hz', 1e9, 'read-only'),
])
def test_controller_run_time_parameter_set_is_rejected(harness, name, value, fragment):
    h = harness
    ctrl = h.add(BackscatterController)
    before = ctrl.get_parameter(name).value
    result = set_parameter(h, 'backscatter_controller', name, value)
    assert not result.successful and fragment in result.reason
    assert ctrl.get_parameter(name).value == before


# --- channel_sim ------------------------------------------------------------------------------
def test_channel_keeps_last_good_position_on_bad_poses_and_commands(harness):
    h = harness
    chan = h.add(ChannelSim, parameter_overrides=overrides(rate_hz=50.0))
    pose_pub = h.node.create_publisher(PoseStamped, 'pose', sensor_qos())
    cmd_pub = h.node.create_publisher(BackscatterCommand, 'backscatter/command', stream_qos())
    h.settle()
    h.run_until(h.now_s + 0.3, before_step=lambda t: pose_pub.publish(
        pose_msg((5.0, 5.0, 10.0), t)))
    assert h.wait_for(lambda: chan.last_sample is not None)
    harvest = chan.last_sample.harvested_power_w
    now = h.now_s
    for msg, fragment in [(pose_msg((math.nan, 0.0, 10.0), now), 'finite'),
                          (pose_msg((1.0, 1.0, 10.0), now, frame='base_link'), 'frame'),
                          (pose_msg((1.0, 1.0, 10.0), now - 1.0), 'out of order')]:
        send_and_wait(h, pose_pub, msg, lambda: chan.pose_rejections, chan.pose_rejections)
        assert fragment in chan.last_pose_rejection
    cmd_pub.publish(BackscatterCommand(mode=5, eta=0.3, slot=0))
    cmd_pub.publish(BackscatterCommand(mode=1, eta=math.nan, slot=0))
    h.run_until(h.now_s + 0.3)
    assert chan.last_sample.harvested_power_w == pytest.approx(harvest, rel=1e-12)
    assert chan.last_sample.rate_bps == 0.0  # still harvest mode
    result = set_parameter(h, 'channel_sim', 'cache.sigma', 2.0)
    assert not result.successful and 'cache.sigma' in result.reason
    result = set_parameter(h, 'channel_sim', 'rate_hz', 1.0)
    assert not result.successful and 'read-only' in result.reason


# --- vehicle_sim ------------------------------------------------------------------------------
def test_vehicle_rejects_bad_plans_and_keeps_following_the_last_good_one(harness):
    h = harness
    veh = h.add(VehicleSim, parameter_overrides=overrides(scenario__start_xy_m=[0.0, 0.0],
                                                          vehicle__max_accel_mps2=0.0))
    plan_pub = h.node.create_publisher(cv.Path, 'plan', latched_qos())
    h.settle()
    q = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0]])
    plan_pub.publish(cv.plan_to_path(q, 10.0, h.now_s + 0.2, 0.5))
    assert h.wait_for(lambda: veh.vehicle.path is not None)
    path = veh.vehicle.path
    empty = cv.Path()
    empty.header.frame_id = 'map'
    odom = cv.plan_to_path(q + 5.0, 10.0, h.now_s, 0.5, frame_id='odom')
    nan = cv.plan_to_path(q, 10.0, h.now_s, 0.5)
    nan.poses[2].pose.position.y = math.inf
    for msg, fragment in [(empty, 'N + 1 >= 2'), (odom, "frame must be 'map'"),
                          (nan, 'finite')]:
        send_and_wait(h, plan_pub, msg, lambda: veh.plan_rejections, veh.plan_rejections)
        assert fragment in veh.last_plan_rejection
        assert veh.vehicle.path is path
    h.run_until(h.now_s + 1.0, step_s=0.05)
    assert np.all(np.isfinite(veh.vehicle.position_xy_m))
    assert veh.tracking_error_m() < 1e-6
    result = set_parameter(h, 'vehicle_sim', 'scenario.max_speed_mps', -1.0)
    assert not result.successful and 'read-only' in result.reason


# --- setpoint_bridge --------------------------------------------------------------------------
def test_setpoint_bridge_ignores_bad_poses_and_plans(harness):
    h = harness
    bridge = h.add(SetpointBridge, parameter_overrides=overrides(position_gain_per_s=1.0,
                                                                 pose_timeout_s=0.5))
    plan_pub = h.node.create_publisher(cv.Path, 'plan', latched_qos())
    pose_pub = h.node.create_publisher(PoseStamped, 'pose', sensor_qos())
    vels = []
    h.node.create_subscription(TwistStamped, 'setpoint/velocity', vels.append, stream_qos())
    h.settle()
    q = np.zeros((20, 2))
    plan_pub.publish(cv.plan_to_path(q, 10.0, h.now_s, 0.5))
    h.run_until(h.now_s + 0.3, step_s=0.05, before_step=lambda t: pose_pub.publish(
        pose_msg((0.0, 0.0, 10.0), t)))
    assert vels
    for msg, fragment in bad_poses(h.now_s):
        send_and_wait(h, pose_pub, msg, lambda: bridge.pose_rejections, bridge.pose_rejections)
        assert fragment in bridge.last_pose_rejection
    empty = cv.Path()
    empty.header.frame_id = 'map'
    send_and_wait(h, plan_pub, empty, lambda: bridge.plan_rejections, bridge.plan_rejections)
    count = len(vels)
    h.run_until(h.now_s + 0.3, step_s=0.05)
    # still streaming the good plan, with no correction from the rejected poses
    assert len(vels) > count
    v = vels[-1].twist.linear
    assert [v.x, v.y, v.z] == pytest.approx([0.0, 0.0, 0.0], abs=1e-9)
    result = set_parameter(h, 'setpoint_bridge', 'position_gain_per_s', -1.0)
    assert not result.successful and 'read-only' in result.reason
