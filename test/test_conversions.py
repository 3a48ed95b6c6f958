"""Message conversions of the topic contract, built directly with no ROS runtime."""

import math

from diagnostic_msgs.msg import DiagnosticStatus
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension
from uavbc_interfaces.msg import BackscatterCommand, Float64Stamped
from uavbc_interfaces.msg import Schedule as ScheduleMsg

from uavbc_ros.core.execution.stamped import StampedSample
from uavbc_ros.nodes import conversions as cv
from uavbc_ros.nodes.plan_intake import path_arrays_from_cdr, plan_from_cdr

pytestmark = pytest.mark.ros


def _plan(n_slots=4, seed=3):
    rng = np.random.default_rng(seed)
    q = rng.uniform(-5.0, 25.0, size=(n_slots + 1, 2))
    tau = rng.uniform(0.0, 1.0, size=n_slots + 1)
    eta = rng.uniform(0.0, 0.5, size=n_slots + 1)
    return q, tau, eta


def test_time_round_trip_and_rejects_negative():
    for t in (0.0, 1.5, 1234567.123456789, 1.999999999):
        assert cv.time_from_msg(cv.time_to_msg(t)) == pytest.approx(t, abs=1e-9)
    msg = cv.time_to_msg(2.5)
    assert (msg.sec, msg.nanosec) == (2, 500_000_000)
    with pytest.raises(ValueError, match='>= 0'):
        cv.time_to_msg(-1.0)
    with pytest.raises(ValueError):
        cv.time_to_msg(float('nan'))


def test_plan_path_round_trip():
    q, _, _ = _plan()
    msg = cv.plan_to_path(q, 10.0, 100.0, 0.5)
    assert msg.header.frame_id == 'map'
    assert len(msg.poses) == 5
    assert [cv.time_from_msg(p.header.stamp) for p in msg.poses] == pytest.approx(
        [100.0, 100.5, 101.0, 101.5, 102.0])
    assert all(p.pose.position.z == 10.0 for p in msg.poses)
    back = cv.path_to_plan(msg)
    np.testing.assert_allclose(back.q_xy_m, q)
    assert back.altitude_m == 10.0
    assert back.start_time_s == pytest.approx(100.0)
    assert back.slot_s == pytest.approx(0.5)
    assert back.num_slots == 4


def test_path_validation():
    q, _, _ = _plan()
    msg = cv.plan_to_path(q, 10.0, 0.0, 0.5, frame_id='odom')
    with pytest.raises(ValueError, match="frame must be 'map'"):
        cv.path_to_plan(msg)
    assert cv.path_to_plan(msg, expected_frame=None).frame_id == 'odom'
    msg = cv.plan_to_path(q, 10.0, 0.0, 0.5)
    msg.poses[2].pose.position.x = float('nan')
    with pytest.raises(ValueError, match='finite'):
        cv.path_to_plan(msg)
    msg = cv.plan_to_path(q, 10.0, 0.0, 0.5)
    msg.poses[3].header.stamp = cv.time_to_msg(5.0)
    with pytest.raises(ValueError, match='equally spaced'):
        cv.path_to_plan(msg)
    msg = cv.plan_to_path(q, 10.0, 0.0, 0.5)
    msg.poses = msg.poses[:1]
    with pytest.raises(ValueError, match='>= 2 poses'):
        cv.path_to_plan(msg)
    with pytest.raises(ValueError, match='shape'):
        cv.plan_to_path(np.zeros((3,)), 10.0, 0.0, 0.5)
    with pytest.raises(ValueError, match='slot_s'):
        cv.plan_to_path(q, 10.0, 0.0, 0.0)


@pytest.mark.parametrize('path_frame', ['map', '', 'a', 'odom', 'world_frame_x'])
@pytest.mark.parametrize('pose_frame', ['path', ''])
@pytest.mark.parametrize('poses', [2, 3, 8, 101])
def test_plan_from_cdr_matches_rclpy_deserialization(path_frame, pose_frame, poses):
    # issue 20 D7: the plan intake reads the bytes of a uniform Path with numpy (rclpy's
    # deserialization took 1.1 s at N = 20 000); the result must be the same, bit for bit,
    # for every alignment the frame lengths make
    rng = np.random.default_rng(poses)
    msg = cv.plan_to_path(rng.normal(size=(poses, 2)) * 100.0, 12.5, 123.456, 0.37,
                          frame_id=path_frame)
    for pose in msg.poses:
        pose.header.frame_id = path_frame if pose_frame == 'path' else ''
    raw = serialize_message(msg)
    assert path_arrays_from_cdr(raw) is not None          # the fast reader is used
    fast = plan_from_cdr(raw, expected_frame=None)
    slow = cv.path_to_plan(deserialize_message(raw, cv.Path), expected_frame=None)
    assert np.array_equal(fast.q_xy_m, slow.q_xy_m)
    assert (fast.start_time_s, fast.slot_s, fast.altitude_m, fast.frame_id, fast.stamp_ns) == (
        slow.start_time_s, slow.slot_s, slow.altitude_m, slow.frame_id, slow.stamp_ns)


def test_plan_from_cdr_rejects_as_path_to_plan_does():
    q, _, _ = _plan()

    def reason(msg, expected='map'):
        with pytest.raises(ValueError) as fast:
            plan_from_cdr(serialize_message(msg), expected)
        with pytest.raises(ValueError) as slow:
            cv.path_to_plan(msg, expected)
        assert str(fast.value) == str(slow.value)
        return str(fast.value)
    assert "frame must be 'map'" in reason(cv.plan_to_path(q, 10.0, 0.0, 0.5, frame_id='odom'))
    msg = cv.plan_to_path(q, 10.0, 0.0, 0.5)
    msg.poses[2].pose.position.x = float('nan')
    assert 'finite' in reason(msg)
    msg = cv.plan_to_path(q, 10.0, 0.0, 0.5)
    msg.poses[3].header.stamp = cv.time_to_msg(5.0)
    assert 'equally spaced' in reason(msg)
    msg = cv.plan_to_path(q, 10.0, 0.0, 0.5)
    msg.poses[1].pose.position.z = 11.0
    assert 'one altitude' in reason(msg)
    msg = cv.plan_to_path(q, 10.0, 0.0, 0.5)
    msg.poses = msg.poses[:1]
    assert '>= 2 poses' in reason(msg)
    msg = cv.plan_to_path(q, 10.0, 0.0, 0.5)
    msg.poses[1].header.frame_id = 'odom'                 # mixed frames: rclpy's reader
    assert path_arrays_from_cdr(serialize_message(msg)) is None
    assert "pose frame 'odom' differs" in reason(msg)
    raw = serialize_message(cv.plan_to_path(q, 10.0, 0.0, 0.5))
    for cut in (raw[:3], raw[:30], raw[:-9], b'\x00\x07' + raw[2:]):
        with pytest.raises(ValueError):
            plan_from_cdr(cut)


def test_schedule_message_is_labelled_and_pairs_with_its_path():
    q, tau, eta = _plan(n_slots=3)
    stamp_ns = 1_700_000_000_123_456_789      # beyond float seconds' ns resolution
    msg = cv.schedule_to_msg(cv.Schedule(50.0, 0.5, 7, tau, eta, stamp_ns=stamp_ns,
                                         frame_id='map'))
    assert isinstance(msg, ScheduleMsg)
    assert (msg.plan_id, msg.slot_s, msg.header.frame_id) == (7, 0.5, 'map')
    assert cv.time_ns_from_msg(msg.header.stamp) == stamp_ns
    assert cv.time_from_msg(msg.start_time) == 50.0
    np.testing.assert_array_equal(msg.tau, tau)
    np.testing.assert_array_equal(msg.eta, eta)
    back = cv.schedule_from_msg(msg, eta_max=0.5, expected_slots=3)
    assert (back.start_time_s, back.slot_s, back.plan_id, back.stamp_ns, back.frame_id) == (
        50.0, 0.5, 7, stamp_ns, 'map')
    path = cv.plan_to_path(q, 10.0, 50.0, 0.5, stamp_ns=stamp_ns)
    plan = cv.path_to_plan(path)
    assert plan.stamp_ns == back.stamp_ns and plan.start_time_s == back.start_time_s
    # without a plan stamp, both are stamped with the mission start (the legacy stamps)
    assert cv.path_to_plan(cv.plan_to_path(q, 10.0, 50.0, 0.5)).stamp_ns == 50_000_000_000
    assert cv.schedule_from_msg(cv.schedule_to_msg(cv.Schedule(50.0, 0.5, 7, tau, eta))
                                ).stamp_ns == 50_000_000_000


@pytest.mark.parametrize('mutate, reason', [
    (lambda m: m.tau.__setitem__(1, math.nan), 'tau must be finite'),
    (lambda m: setattr(m, 'eta', list(m.eta)[:-1]), 'same length'),
    (lambda m: setattr(m, 'tau', []), 'same length'),
    (lambda m: m.tau.__setitem__(1, 1.5), r'tau\[1\]'),
    (lambda m: m.eta.__setitem__(1, -0.1), r'eta\[1\]'),
    (lambda m: setattr(m, 'slot_s', 0.0), 'slot_s'),
    (lambda m: setattr(m, 'slot_s', math.inf), 'slot_s'),
])
def test_labelled_schedule_rejects_bad_messages(mutate, reason):
    _, tau, eta = _plan(n_slots=3, seed=5)
    msg = cv.schedule_to_msg(cv.Schedule(10.0, 0.5, 0, tau, eta, stamp_ns=11))
    mutate(msg)
    with pytest.raises(ValueError, match=reason):
        cv.schedule_from_msg(msg)


def test_legacy_schedule_layout_still_parses():
    _, tau, eta = _plan(n_slots=3)
    msg = cv.schedule_to_array_msg(cv.Schedule(50.0, 0.5, 7, tau, eta))
    dims = msg.layout.dim
    assert [(d.label, d.size, d.stride) for d in dims] == [('tau_eta', 2, 8), ('slot', 4, 4)]
    assert msg.layout.data_offset == 3
    assert len(msg.data) == 3 + 8
    assert list(msg.data[:3]) == [50.0, 0.5, 7.0]
    np.testing.assert_allclose(msg.data[3:7], tau)
    np.testing.assert_allclose(msg.data[7:], eta)
    back = cv.schedule_from_msg(msg, eta_max=0.5, expected_slots=3)
    assert (back.start_time_s, back.slot_s, back.plan_id) == (50.0, 0.5, 7)
    np.testing.assert_allclose(back.tau, tau)
    np.testing.assert_allclose(back.eta, eta)
    assert back.num_slots == 3
    assert back.end_time_s == pytest.approx(52.0)
    assert back.slot_index(49.9) is None
    assert back.slot_index(50.0) == 0
    assert back.slot_index(51.75) == 3
    assert back.slot_index(52.0) is None
    assert back.stamp_ns is None    # the legacy layout has no plan stamp


def _good_schedule_msg():
    _, tau, eta = _plan(n_slots=3, seed=5)
    return cv.schedule_to_array_msg(cv.Schedule(10.0, 0.5, 0, tau, eta))


@pytest.mark.parametrize('mutate, reason', [
    (lambda m: m.data.__setitem__(5, math.nan), 'finite'),
    (lambda m: setattr(m, 'data', list(m.data)[:-1]), 'values'),
    (lambda m: m.data.__setitem__(4, 1.5), r'tau\[1\]'),
    (lambda m: m.data.__setitem__(8, -0.1), r'eta\[1\]'),
    (lambda m: m.data.__setitem__(1, 0.0), 'slot_s'),
    (lambda m: m.data.__setitem__(2, 1.5), 'plan_id'),
    (lambda m: m.data.__setitem__(0, -3.0), 'start time'),
    (lambda m: setattr(m.layout, 'data_offset', 0), 'data_offset'),
    (lambda m: m.layout.dim.__setitem__(0, MultiArrayDimension(label='x', size=2, stride=8)),
     'labelled'),
    (lambda m: m.layout.dim.__setitem__(1, MultiArrayDimension(label='slot', size=4, stride=3)),
     'strides'),
])
def test_legacy_schedule_rejects_bad_messages(mutate, reason):
    msg = _good_schedule_msg()
    data = list(msg.data)
    msg.data = data
    mutate(msg)
    with pytest.raises(ValueError, match=reason):
        cv.schedule_from_msg(msg)


def test_schedule_checks_eta_max_and_slot_count():
    msg = _good_schedule_msg()
    with pytest.raises(ValueError, match='eta'):
        cv.schedule_from_msg(msg, eta_max=0.01)
    with pytest.raises(ValueError, match='N \\+ 1 = 11'):
        cv.schedule_from_msg(msg, expected_slots=10)
    with pytest.raises(ValueError, match='same length'):
        cv.schedule_to_msg(cv.Schedule(0.0, 0.5, 0, np.zeros(3), np.zeros(4)))
    with pytest.raises(ValueError, match='eta'):
        cv.schedule_to_msg(cv.Schedule(0.0, 0.5, 0, np.zeros(3), np.ones(3)))


def test_command_round_trip_and_validation():
    cmd = cv.Command(cv.Mode.BACKSCATTER, 0.42, 17)
    msg = cv.command_to_msg(cmd, stamp_s=12.5, plan_id=3)
    assert isinstance(msg, BackscatterCommand)
    assert (msg.mode, msg.eta, msg.slot, msg.plan_id) == (BackscatterCommand.MODE_BACKSCATTER,
                                                          0.42, 17, 3)
    assert cv.time_from_msg(msg.header.stamp) == 12.5
    assert cv.command_from_msg(msg) == cv.Command(cv.Mode.BACKSCATTER, 0.42, 17, 12.5, 3)
    for field, value, reason in (('mode', 2, 'mode'), ('eta', 1.0, 'eta'),
                                 ('eta', math.nan, 'eta'), ('slot', -1, 'slot_index')):
        bad = cv.command_to_msg(cmd, stamp_s=1.0)
        setattr(bad, field, value)
        with pytest.raises(ValueError, match=reason):
            cv.command_from_msg(bad)
    with pytest.raises(ValueError, match='eta'):
        cv.command_to_msg(cv.Command(cv.Mode.HARVEST, -0.1, 0))


def test_legacy_command_layout_is_still_read():
    # Float64MultiArray [mode, eta, slot]: the layout of backscatter/command in older bags
    cmd = cv.Command(cv.Mode.BACKSCATTER, 0.42, 17)
    msg = cv.command_to_array_msg(cmd)
    assert msg.layout.dim[0].label == 'mode_eta_slot' and msg.layout.dim[0].size == 3
    assert list(msg.data) == [1.0, 0.42, 17.0]
    assert cv.command_from_msg(msg) == cmd
    bad = Float64MultiArray()
    bad.layout.dim = [MultiArrayDimension(label='mode_eta_slot', size=3, stride=3)]
    for data, reason in (([2.0, 0.1, 0.0], 'mode'), ([0.0, 1.0, 0.0], 'eta'),
                         ([0.0, 0.1, 1.5], 'slot_index'), ([0.0, math.nan, 0.0], 'finite'),
                         ([0.0, 0.1], '3 finite')):
        bad.data = data
        with pytest.raises(ValueError, match=reason):
            cv.command_from_msg(bad)


def test_stamped_samples_carry_the_time_they_refer_to():
    msg = cv.stamped_msg(2.5, 7.25)
    assert isinstance(msg, Float64Stamped)
    assert cv.sample_from_msg(msg, 'rate_bps') == StampedSample(7.25, 2.5)
    with pytest.raises(ValueError, match='rate_bps must be >= 0'):
        cv.sample_from_msg(cv.stamped_msg(-1.0, 1.0), 'rate_bps')
    with pytest.raises(ValueError, match='finite'):
        cv.sample_from_msg(cv.stamped_msg(math.inf, 1.0), 'rate_bps')
    # a std_msgs/Float64 has no stamp: only with the receiver's
    assert cv.sample_from_msg(Float64(data=1.0), stamp_s=3.0) == StampedSample(3.0, 1.0)
    with pytest.raises(ValueError, match='stamp'):
        cv.sample_from_msg(Float64(data=1.0))
    ack = cv.lockstep_ack('channel_sim', 4.5)
    assert cv.lockstep_ack_from_msg(ack) == ('channel_sim', 4.5)


def test_pose_and_float_validation():
    msg = cv.pose_to_msg([1.0, 2.0, 3.0], 4.25)
    stamp, pos = cv.pose_from_msg(msg)
    assert stamp == pytest.approx(4.25)
    np.testing.assert_allclose(pos, [1.0, 2.0, 3.0])
    msg.header.frame_id = 'odom'
    with pytest.raises(ValueError, match='frame'):
        cv.pose_from_msg(msg)
    msg.header.frame_id = 'map'
    msg.pose.position.y = math.inf
    with pytest.raises(ValueError, match='finite'):
        cv.pose_from_msg(msg)
    assert cv.float_from_msg(cv.float_msg(2.5)) == 2.5
    with pytest.raises(ValueError, match='energy_j must be >= 0'):
        cv.float_from_msg(Float64(data=-1.0), 'energy_j', low=0.0)
    with pytest.raises(ValueError, match='finite'):
        cv.float_from_msg(Float64(data=math.nan))


def test_timeline_helpers():
    q = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 2.0]])
    np.testing.assert_allclose(cv.planned_xy_at(q, 0.5, -1.0), [0.0, 0.0])
    np.testing.assert_allclose(cv.planned_xy_at(q, 0.5, 0.25), [0.5, 0.0])
    np.testing.assert_allclose(cv.planned_xy_at(q, 0.5, 0.75), [1.0, 1.0])
    np.testing.assert_allclose(cv.planned_xy_at(q, 0.5, 1.2), [1.0, 2.0])
    assert cv.slot_index_at(10.0 + 3 * 0.1, 10.0, 0.1, 5) == 3
    assert cv.slot_index_at(math.nan, 0.0, 0.1, 5) is None


def test_diagnostics_helpers():
    status = cv.diagnostic_status('planner', DiagnosticStatus.WARN, 'replan failed',
                                  {'objective_bits': 1.5e6, 'feasible': False, 'n': 3})
    assert cv.diagnostic_level(status) == DiagnosticStatus.WARN[0]
    assert cv.diagnostic_values(status) == {'objective_bits': '1500000.0', 'feasible': 'false',
                                            'n': '3'}
    arr = cv.diagnostic_array(12.5, [status])
    assert cv.time_from_msg(arr.header.stamp) == 12.5 and len(arr.status) == 1
