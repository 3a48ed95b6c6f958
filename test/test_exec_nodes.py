"""In-process tests of backscatter_controller, channel_sim, vehicle_sim and setpoint_bridge.

Each node runs in one rclpy executor with parameter overrides and ``use_sim_time``; a
harness node publishes ``/clock`` and the inputs, and the tests read the real output
messages over DDS (domain from UAVBC_TEST_DOMAIN_ID, localhost only).
"""

import importlib
import math
from pathlib import Path
import threading

from diagnostic_msgs.msg import DiagnosticArray
from exec_harness import overrides, SimHarness
from geometry_msgs.msg import PoseStamped, TwistStamped
import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from std_msgs.msg import Header
from uavbc_interfaces.msg import BackscatterCommand, Float64Stamped
from uavbc_interfaces.msg import Schedule as ScheduleMsg

from uavbc_ros.core.config import ConfigError, load_config
from uavbc_ros.core.model import (downlink_rate_bps, harvest_power_w, Scenario,
                                  uplink_rate_bps)
from uavbc_ros.nodes import conversions as cv
from uavbc_ros.nodes.backscatter_controller import BackscatterController
from uavbc_ros.nodes.channel_sim import ChannelSim
from uavbc_ros.nodes.lockstep import (ack_qos, clear_report, clear_report_from_msg, plan_report,
                                      plan_report_from_msg)
from uavbc_ros.nodes.qos import latched_qos, reliable_pose_qos, sensor_qos, stream_qos
from uavbc_ros.nodes.setpoint_bridge import SetpointBridge
from uavbc_ros.nodes.vehicle_sim import VehicleSim

pytestmark = pytest.mark.ros

START_S = 100.0


@pytest.fixture
def harness():
    h = SimHarness(start_s=50.0)
    yield h
    h.close()


class Recorder:
    """Keeps every message of some topics of the harness node."""

    def __init__(self, node, topics):
        self.msgs = {name: [] for name, _, _ in topics}
        for name, msg_type, qos in topics:
            node.create_subscription(msg_type, name, self._store(name), qos)

    def _store(self, name):
        return lambda msg: self.msgs[name].append(msg)

    def last(self, name):
        return self.msgs[name][-1] if self.msgs[name] else None


def _latched_inputs(h, q, tau, eta, start_s=START_S, slot_s=0.5, plan_id=0, altitude_m=10.0):
    plan_pub = h.node.create_publisher(cv.Path, 'plan', latched_qos())
    sched_pub = h.node.create_publisher(ScheduleMsg, 'schedule', latched_qos())
    plan_pub.publish(cv.plan_to_path(np.asarray(q, dtype=float), altitude_m, start_s, slot_s))
    sched_pub.publish(cv.schedule_to_msg(cv.Schedule(start_s, slot_s, plan_id,
                                                     np.asarray(tau, dtype=float),
                                                     np.asarray(eta, dtype=float))))
    return plan_pub, sched_pub


def _diag_values(msg):
    return cv.diagnostic_values(msg.status[0])


# --- backscatter_controller ---------------------------------------------------------------
def _controller(h, **params):
    base = {'buffer__capacity_j': 1.0, 'buffer__initial_energy_j': 2e-6,
            'backscatter__circuit_power_w': 1e-6, 'rate_hz': 50.0, 'pose_timeout_s': 0.5,
            'diagnostics_period_s': 0.1}
    base.update(params)
    return h.add(BackscatterController, parameter_overrides=overrides(**base))


def _controller_io(h):
    rec = Recorder(h.node, [('backscatter/command', BackscatterCommand, stream_qos()),
                            ('energy_j', Float64Stamped, stream_qos()),
                            ('delivered_bits', Float64Stamped, stream_qos()),
                            ('diagnostics', DiagnosticArray, stream_qos())])
    pose_pub = h.node.create_publisher(PoseStamped, 'pose', sensor_qos())
    harvest_pub = h.node.create_publisher(Float64Stamped, 'harvested_power_w', stream_qos())
    rate_pub = h.node.create_publisher(Float64Stamped, 'rate_bps', stream_qos())
    return rec, pose_pub, harvest_pub, rate_pub


def test_controller_executes_schedule_and_integrates_bits(harness):
    h = harness
    ctrl = _controller(h)
    rec, pose_pub, harvest_pub, rate_pub = _controller_io(h)
    q = np.array([[0.0, 10.0], [1.0, 10.0], [2.0, 10.0], [3.0, 10.0]])
    tau, eta = [0.5, 0.5, 1.0, 0.0], [0.1, 0.2, 0.3, 0.4]
    _latched_inputs(h, q, tau, eta)
    h.settle()
    assert h.wait_for(lambda: ctrl.slot_executor.schedule is not None)

    def inputs(t):
        pose_pub.publish(cv.pose_to_msg((0.0, 10.0, 10.0), t))
        harvest_pub.publish(cv.stamped_msg(1e-5, t))
        rate_pub.publish(cv.stamped_msg(1000.0, t))
    h.run_until(START_S - 1.0, step_s=0.1, before_step=inputs)
    commands = len(rec.msgs['backscatter/command'])
    h.run_until(START_S + 2.5, before_step=inputs)
    cmds = [cv.command_from_msg(m) for m in rec.msgs['backscatter/command'][commands:]]
    modes = [(c.mode, c.eta, c.slot_index) for c in cmds]
    assert (cv.Mode.BACKSCATTER, 0.1, 0) in modes and (cv.Mode.HARVEST, 0.0, 0) in modes
    assert (cv.Mode.BACKSCATTER, 0.3, 2) in modes
    assert all(c.mode == cv.Mode.HARVEST for c in cmds if c.slot_index == 3)
    # 0.25 + 0.25 + 0.5 + 0 s of backscatter at 1000 bit/s
    bits = rec.last('delivered_bits').data
    assert bits == pytest.approx(1000.0, rel=0.05)
    assert ctrl.slot_executor.bits.bits == pytest.approx(1000.0, rel=1e-6)
    assert min(m.data for m in rec.msgs['energy_j']) >= 0.0
    values = _diag_values(rec.last('diagnostics'))
    assert values['plan_id'] == '0' and values['pose_fresh'] == 'true'
    assert float(values['plan_deviation_m']) == pytest.approx(3.0, abs=0.1)


def test_controller_shortens_backscatter_on_empty_buffer(harness):
    h = harness
    ctrl = _controller(h, buffer__initial_energy_j=0.0)
    rec, pose_pub, harvest_pub, rate_pub = _controller_io(h)
    _latched_inputs(h, np.zeros((2, 2)), [0.5, 0.5], [0.2, 0.2])
    h.now_s = START_S - 0.02
    h.settle()
    assert h.wait_for(lambda: ctrl.slot_executor.schedule is not None)

    def inputs(t):
        pose_pub.publish(cv.pose_to_msg((0.0, 0.0, 10.0), t))
        harvest_pub.publish(cv.stamped_msg(1e-7, t))  # 0.25 s harvest pays 0.025 s backscatter
        rate_pub.publish(cv.stamped_msg(100.0, t))
    h.run_until(START_S + 1.2, before_step=inputs)
    ex = ctrl.slot_executor
    assert ex.shortened_total_s > 0.3
    assert ex.buffer.min_energy_j >= 0.0
    assert min(m.data for m in rec.msgs['energy_j']) >= 0.0
    shortened = [float(_diag_values(m)['shortened_total_s']) for m in rec.msgs['diagnostics']]
    assert max(shortened) > 0.3


def test_controller_pose_timeout_falls_back_and_resumes(harness):
    h = harness
    ctrl = _controller(h, pose_timeout_s=0.3)
    rec, pose_pub, harvest_pub, rate_pub = _controller_io(h)
    n = 12
    _latched_inputs(h, np.zeros((n, 2)), np.ones(n), np.full(n, 0.25))
    h.now_s = START_S - 0.5
    h.settle()
    assert h.wait_for(lambda: ctrl.slot_executor.schedule is not None)
    poses_on = {'on': True}

    def inputs(t):
        if poses_on['on']:
            pose_pub.publish(cv.pose_to_msg((0.0, 0.0, 10.0), t))
        harvest_pub.publish(cv.stamped_msg(1e-4, t))
        rate_pub.publish(cv.stamped_msg(100.0, t))
    h.run_until(START_S + 1.0, before_step=inputs)
    assert cv.command_from_msg(rec.last('backscatter/command')).mode == cv.Mode.BACKSCATTER
    poses_on['on'] = False
    h.run_until(START_S + 2.0, before_step=inputs)
    assert not ctrl.pose_fresh
    assert cv.command_from_msg(rec.last('backscatter/command')).mode == cv.Mode.HARVEST
    bits_during_gap = ctrl.slot_executor.bits.bits
    diag = rec.last('diagnostics')
    assert 'fallback' in diag.status[0].message and diag.status[0].level == b'\x01'
    assert float(_diag_values(diag)['pose_age_s']) > 0.3
    h.run_until(START_S + 2.5, before_step=inputs)
    assert ctrl.slot_executor.bits.bits == pytest.approx(bits_during_gap)
    assert ctrl.slot_executor.held_total_s > 0.5
    poses_on['on'] = True
    h.run_until(START_S + 3.2, before_step=inputs)
    assert ctrl.pose_fresh
    assert cv.command_from_msg(rec.last('backscatter/command')).mode == cv.Mode.BACKSCATTER
    assert ctrl.slot_executor.bits.bits > bits_during_gap + 30.0


def test_controller_credits_no_bits_while_the_channel_is_stale(harness):
    # issue 20 D5: bits only for time covered by fresh rate samples; a stale channel is a
    # WARN; when the channel returns, the outage is not credited afterwards
    h = harness
    ctrl = _controller(h, channel_timeout_s=0.3)
    rec, pose_pub, harvest_pub, rate_pub = _controller_io(h)
    n = 12
    _latched_inputs(h, np.zeros((n, 2)), np.ones(n), np.full(n, 0.25))
    h.now_s = START_S - 0.5
    h.settle()
    assert h.wait_for(lambda: ctrl.slot_executor.schedule is not None)
    channel = {'on': True}

    def inputs(t):
        pose_pub.publish(cv.pose_to_msg((0.0, 0.0, 10.0), t))
        if channel['on']:
            harvest_pub.publish(cv.stamped_msg(1e-4, t))
            rate_pub.publish(cv.stamped_msg(100.0, t))
    h.run_until(START_S + 1.0, before_step=inputs)
    bits = ctrl.slot_executor.bits
    assert 50.0 < bits.bits <= 100.0 + 1e-9   # the free clock: the controller may lag
    at_stop = bits.bits
    channel['on'] = False
    h.run_until(START_S + 2.0, before_step=inputs)
    # the last sample (stamped at the stop) is held for channel_timeout_s, then nothing
    at_gap_middle = bits.bits
    assert at_gap_middle < at_stop + 100.0 * 0.8
    h.run_until(START_S + 3.0, before_step=inputs)
    assert bits.bits == at_gap_middle          # nothing credited while stale
    at_gap_end = bits.bits
    assert ctrl.slot_executor.uncovered_total_s > 1.0
    assert h.wait_for(lambda: rec.last('diagnostics') is not None and 'channel stale' in
                      rec.last('diagnostics').status[0].message)
    diag = rec.last('diagnostics')
    assert diag.status[0].level == b'\x01'
    assert float(_diag_values(diag)['uncovered_total_s']) > 1.0
    channel['on'] = True
    h.run_until(START_S + 4.0, before_step=inputs)
    # 1 s of fresh samples (and at most channel_timeout_s held after the last): the 2 s
    # outage (200 bit) is not credited when the rate comes back
    assert 50.0 < bits.bits - at_gap_end < 100.0 * (1.0 + 0.3) + 1e-9
    assert min(m.data for m in rec.msgs['energy_j']) >= 0.0


def test_controller_warns_about_a_schedule_from_another_planner(harness):
    # issue 20 D12: a second planner took over the controller with an INFO line only.  A
    # replan (same start, next plan_id) is not foreign; a jumping start or a plan_id going
    # back while the mission runs is a WARN diagnostic, counted, and a warning line.
    h = harness
    ctrl = _controller(h)
    rec, pose_pub, harvest_pub, rate_pub = _controller_io(h)
    n = 40
    q, tau, eta = np.zeros((n, 2)), np.ones(n), np.full(n, 0.2)
    plan_pub, sched_pub = _latched_inputs(h, q, tau, eta, plan_id=3)
    h.now_s = START_S + 1.0
    h.settle()
    assert h.wait_for(lambda: ctrl.slot_executor.schedule is not None)

    def publish_pair(start_s, plan_id):
        plan_pub.publish(cv.plan_to_path(q, 10.0, start_s, 0.5))
        sched_pub.publish(cv.schedule_to_msg(cv.Schedule(start_s, 0.5, plan_id, tau, eta)))
        assert h.wait_for(lambda: (ctrl.slot_executor.schedule.plan_id == plan_id
                                   and ctrl.slot_executor.schedule.start_time_s == start_s))

    def last_values():
        h.run_until(h.now_s + 0.3)
        return _diag_values(rec.last('diagnostics')), rec.last('diagnostics').status[0]

    publish_pair(START_S, 4)                  # a replan of the same mission
    values, status = last_values()
    assert int(values['foreign_schedules']) == 0 and 'foreign' not in status.message
    assert int(values['schedule_publishers']) == 1
    publish_pair(START_S + 7.0, 0)            # another planner's mission start
    values, status = last_values()
    assert int(values['foreign_schedules']) == 1
    assert status.level == b'\x01' and status.message.startswith('foreign schedule: ')
    assert 'mission start jumped' in values['last_foreign_schedule']
    publish_pair(START_S + 7.0, 5)
    publish_pair(START_S + 7.0, 2)            # plan_id goes back, same start
    values, status = last_values()
    assert int(values['foreign_schedules']) == 2
    assert 'plan_id went back from 5 to 2' in values['last_foreign_schedule']
    # after the mission's end a new mission may start: not foreign
    h.run_until(START_S + 7.0 + n * 0.5 + 0.1, step_s=0.5)
    publish_pair(START_S + 100.0, 0)
    values, status = last_values()
    assert int(values['foreign_schedules']) == 2 and 'foreign' not in status.message


def test_controller_rejects_non_finite_and_absurd_samples(harness):
    # issue 20 D6 / D13: a rate of 1.7e308 made delivered_bits inf; NaN or negative power
    # was dropped silently.  Every bad sample is counted and nothing published is inf.
    h = harness
    ctrl = _controller(h)
    rec, pose_pub, harvest_pub, rate_pub = _controller_io(h)
    n = 6
    _latched_inputs(h, np.zeros((n, 2)), np.ones(n), np.full(n, 0.2))
    h.now_s = START_S
    h.settle()
    assert h.wait_for(lambda: ctrl.slot_executor.schedule is not None)
    bad = [(rate_pub, 1.7e308), (rate_pub, math.inf), (harvest_pub, math.nan),
           (harvest_pub, -1e-3)]

    def inputs(t):
        pose_pub.publish(cv.pose_to_msg((0.0, 0.0, 10.0), t))
        if bad:
            pub, value = bad.pop()
            pub.publish(cv.stamped_msg(value, t))
        else:
            harvest_pub.publish(cv.stamped_msg(1e-5, t))
            rate_pub.publish(cv.stamped_msg(100.0, t))
    h.run_until(START_S + 1.0, before_step=inputs)
    assert h.wait_for(lambda: rec.last('diagnostics') is not None and int(_diag_values(
        rec.last('diagnostics'))['rejected_samples']) >= 4)
    assert 'must be' in _diag_values(rec.last('diagnostics'))['last_sample_rejection']
    for name in ('energy_j', 'delivered_bits'):
        assert all(math.isfinite(m.data) for m in rec.msgs[name]), name
    assert 0.0 < ctrl.slot_executor.bits.bits < 100.0


def test_channel_never_publishes_non_finite_values(harness):
    # issue 20 D14: a pose at z = 1e-160 made channel_sim publish inf harvest and rates
    h = harness
    chan = _channel(h)
    rec, pose_pub, cmd_pub = _channel_io(h)
    h.settle()
    command = cv.Command(cv.Mode.BACKSCATTER, 0.3, 0)

    def inputs(t):
        pose_pub.publish(cv.pose_to_msg((5.0, 0.0, 1e-160), t))   # on the source
        cmd_pub.publish(cv.command_to_msg(command, stamp_s=t))
    h.run_until(h.now_s + 1.5, before_step=inputs)   # past one diagnostics period
    assert h.wait_for(lambda: chan._non_finite > 0)
    for name in ('harvested_power_w', 'rate_bps', 'uplink_rate_bps'):
        assert all(math.isfinite(m.data) for m in rec.msgs[name]), name
    assert h.wait_for(lambda: rec.last('diagnostics') is not None and int(_diag_values(
        rec.last('diagnostics')).get('non_finite_samples', 0)) > 0)


def test_controller_lockstep_waits_for_the_channel_and_reports(harness):
    h = harness
    ctrl = _controller(h, lockstep=True)
    rec, pose_pub, harvest_pub, rate_pub = _controller_io(h)
    acks, reports = [], []

    def on_ack(msg):
        # step reports; the controller also reports the plan it executes (NAME/plan)
        report = plan_report_from_msg(msg)
        if report is None:
            acks.append(cv.lockstep_ack_from_msg(msg))
        else:
            reports.append(report)
    h.node.create_subscription(Header, 'lockstep/ack', on_ack, ack_qos())
    n = 4
    _latched_inputs(h, np.zeros((n, 2)), np.ones(n), np.full(n, 0.2))
    h.now_s = START_S
    h.settle()
    assert h.wait_for(lambda: ('backscatter_controller', START_S) in acks)
    assert h.wait_for(lambda: ctrl.slot_executor.schedule is not None)
    # the pair adopted is reported by its plan stamp, to the nanosecond
    assert h.wait_for(lambda: ctrl._plan is not None and (
        'backscatter_controller', ctrl._plan.stamp_ns) in reports)
    pose_pub.publish(cv.pose_to_msg((0.0, 0.0, 10.0), START_S))
    assert h.wait_for(lambda: ctrl.pose_fresh or ctrl._pose_xy is not None)
    # the next step is not processed before the channel's samples of the last one
    h.publish_clock(START_S + 0.1)
    # the step is seen (waited for: on a loaded machine 0.5 s of spinning was not always
    # enough to take the clock sample), then given time in which it must not be processed
    assert h.wait_for(lambda: ctrl.lockstep.waiting_for_s() == pytest.approx(START_S + 0.1),
                      60.0)
    h.spin_wall(0.5)
    assert ctrl.lockstep.waiting_for_s() == pytest.approx(START_S + 0.1)
    assert max(t for _, t in acks) == pytest.approx(START_S)
    commands = len(rec.msgs['backscatter/command'])
    assert commands >= 1    # one command per processed step, none while waiting
    harvest_pub.publish(cv.stamped_msg(1e-5, START_S))
    rate_pub.publish(cv.stamped_msg(1000.0, START_S))
    assert h.wait_for(lambda: max(t for _, t in acks) == pytest.approx(START_S + 0.1))
    # [START_S, START_S + 0.1) backscattered at the samples of START_S: exactly 100 bit
    assert ctrl.slot_executor.bits.bits == pytest.approx(100.0, rel=1e-9)
    assert h.wait_for(lambda: len(rec.msgs['backscatter/command']) == commands + 1)
    # a step already processed is answered with its ack again
    before = len(acks)
    h.publish_clock(START_S + 0.1)
    assert h.wait_for(lambda: len(acks) > before)
    assert acks[-1] == ('backscatter_controller', pytest.approx(START_S + 0.1))


def test_controller_pairs_plan_and_schedule_by_plan_stamp(harness):
    """A replan's schedule waits for the Path with its plan stamp, in either order."""
    h = harness
    ctrl = _controller(h)
    n = 4
    plan_pub = h.node.create_publisher(cv.Path, 'plan', latched_qos())
    sched_pub = h.node.create_publisher(ScheduleMsg, 'schedule', latched_qos())
    start_ns = int(round(START_S * 1e9))

    def pair(plan_id, stamp_ns, tau):
        return (cv.plan_to_path(np.zeros((n, 2)), 10.0, START_S, 0.5, stamp_ns=stamp_ns),
                cv.schedule_to_msg(cv.Schedule(START_S, 0.5, plan_id, np.full(n, tau),
                                               np.full(n, 0.1), stamp_ns=stamp_ns,
                                               frame_id='map')))
    plan0, sched0 = pair(0, start_ns, 0.5)
    plan_pub.publish(plan0)
    sched_pub.publish(sched0)
    h.settle()
    assert h.wait_for(lambda: ctrl.slot_executor.schedule is not None)
    assert ctrl.slot_executor.schedule.plan_id == 0
    # plan 1 (same t0, slot_s and N as plan 0: the old pairing could not tell them apart)
    plan1, sched1 = pair(1, start_ns + 7, 0.25)
    sched_pub.publish(sched1)           # the schedule first: it waits for its Path
    h.spin_wall(0.3)
    assert ctrl.slot_executor.schedule.plan_id == 0 and ctrl.rejections == 0
    plan_pub.publish(plan1)
    assert h.wait_for(lambda: ctrl.slot_executor.schedule.plan_id == 1)
    # plan 2: the Path first, then the schedule
    plan2, sched2 = pair(2, start_ns + 9, 0.75)
    plan_pub.publish(plan2)
    h.spin_wall(0.3)
    assert ctrl.slot_executor.schedule.plan_id == 1
    sched_pub.publish(sched2)
    assert h.wait_for(lambda: ctrl.slot_executor.schedule.plan_id == 2)
    np.testing.assert_allclose(ctrl.slot_executor.schedule.tau, 0.75)
    assert ctrl.rejections == 0, ctrl.last_rejection


def test_controller_rejects_malformed_schedules_and_keeps_last_good(harness):
    h = harness
    ctrl = _controller(h)
    n = 4
    _, sched_pub = _latched_inputs(h, np.zeros((n, 2)), np.full(n, 0.5), np.full(n, 0.2),
                                   plan_id=3)
    h.settle()
    assert h.wait_for(lambda: ctrl.slot_executor.schedule is not None)
    good = ctrl.slot_executor.schedule
    assert good.plan_id == 3

    def send(tau, eta, plan_id=4, mutate=None):
        msg = cv.schedule_to_msg(cv.Schedule(START_S, 0.5, plan_id, np.asarray(tau, float),
                                             np.asarray(eta, float)))
        if mutate is not None:
            mutate(msg)
        before = ctrl.rejections
        sched_pub.publish(msg)
        assert h.wait_for(lambda: ctrl.rejections > before)
        assert ctrl.slot_executor.schedule is good
        return ctrl.last_rejection

    def set_nan(msg):
        msg.tau[1] = math.nan

    def set_tau(msg):
        msg.tau[0] = 1.5
    assert 'finite' in send(np.full(n, 0.5), np.full(n, 0.2), mutate=set_nan)
    assert 'tau' in send(np.full(n, 0.5), np.full(n, 0.2), mutate=set_tau)
    assert 'eta' in send(np.full(n, 0.5), np.full(n, 0.2), mutate=lambda m: m.eta.__setitem__(
        0, 0.6))
    assert '5 tau/eta entries but the plan has 4 poses' in send(np.full(5, 0.5), np.full(5, 0.2))
    plan_pub = h.node.create_publisher(cv.Path, 'plan', latched_qos())
    before = ctrl.rejections
    plan_pub.publish(cv.plan_to_path(np.zeros((n, 2)), 10.0, START_S, 0.5, frame_id='odom'))
    assert h.wait_for(lambda: ctrl.rejections > before)
    assert "frame must be 'map'" in ctrl.last_rejection
    assert ctrl.slot_executor.schedule is good
    # a good replan is adopted
    sched_pub.publish(cv.schedule_to_msg(cv.Schedule(START_S, 0.5, 5, np.full(n, 0.4),
                                                     np.full(n, 0.1))))
    assert h.wait_for(lambda: ctrl.slot_executor.schedule.plan_id == 5)


def test_controller_rejects_bad_parameters():
    h = SimHarness()
    try:
        with pytest.raises(ConfigError, match='initial_energy_j'):
            _controller(h, buffer__capacity_j=1e-3, buffer__initial_energy_j=1.0)
        with pytest.raises(ConfigError, match='pose_qos'):
            _controller(h, pose_qos='fast')
    finally:
        h.close()


# --- channel_sim ---------------------------------------------------------------------------
def _channel(h, **params):
    base = {'rate_hz': 50.0}
    base.update(params)
    return h.add(ChannelSim, parameter_overrides=overrides(**base))


def _channel_io(h):
    rec = Recorder(h.node, [('harvested_power_w', Float64Stamped, stream_qos()),
                            ('rate_bps', Float64Stamped, stream_qos()),
                            ('uplink_rate_bps', Float64Stamped, stream_qos()),
                            ('diagnostics', DiagnosticArray, stream_qos())])
    pose_pub = h.node.create_publisher(PoseStamped, 'pose', sensor_qos())
    cmd_pub = h.node.create_publisher(BackscatterCommand, 'backscatter/command', stream_qos())
    return rec, pose_pub, cmd_pub


@pytest.mark.parametrize('model', ['linear', 'nonlinear'])
def test_channel_none_gives_lemma1_rates(harness, model):
    h = harness
    chan = _channel(h, harvest__model=model, radio__source_power_w=8.0)
    rec, pose_pub, cmd_pub = _channel_io(h)
    h.settle()
    xyz = (7.0, 3.0, 10.0)
    command = {'cmd': cv.Command(cv.Mode.HARVEST, 0.0, 0)}

    def inputs(t):
        pose_pub.publish(cv.pose_to_msg(xyz, t))
        cmd_pub.publish(cv.command_to_msg(command['cmd']))
    h.run_until(h.now_s + 0.5, before_step=inputs)
    assert rec.last('rate_bps').data == 0.0
    command['cmd'] = cv.Command(cv.Mode.BACKSCATTER, 0.3, 1)
    h.run_until(h.now_s + 0.5, before_step=inputs)
    sc = Scenario.from_config(load_config(overrides={'harvest.model': model,
                                                     'radio.source_power_w': 8.0}))
    q = np.array(xyz[:2])
    assert rec.last('rate_bps').data == pytest.approx(float(downlink_rate_bps(sc, q, 0.3)),
                                                      rel=1e-12)
    assert rec.last('harvested_power_w').data == pytest.approx(float(harvest_power_w(sc, q)),
                                                               rel=1e-12)
    assert rec.last('uplink_rate_bps').data == pytest.approx(float(uplink_rate_bps(sc, q)),
                                                             rel=1e-12)
    values = _diag_values(rec.last('diagnostics'))
    assert values['simulated'] == 'true' and 'SIMULATED' in rec.last(
        'diagnostics').status[0].message
    assert chan.last_sample.gain_su == 1.0


def test_channel_lockstep_uses_the_inputs_of_each_step_when_the_next_is_out(harness):
    # Pipelined lockstep: the runner publishes step t2 before the channel has reported t1,
    # so the vehicle's pose of t2 can arrive before the controller's command of t1.  The
    # samples of t1 must still be those at the pose of t1, then t2 at the pose of t2.
    h = harness
    _channel(h, lockstep=True, pose_qos='reliable')
    rec, _, cmd_pub = _channel_io(h)
    pose_pub = h.node.create_publisher(PoseStamped, 'pose', reliable_pose_qos())
    acks = []
    h.node.create_subscription(Header, 'lockstep/ack',
                               lambda m: acks.append(cv.lockstep_ack_from_msg(m)), ack_qos())
    h.settle()
    t0 = h.now_s
    t1, t2 = t0 + 0.05, t0 + 0.1
    eta = 0.3
    xyz = {t0: (1.0, 2.0, 10.0), t1: (40.0, -5.0, 10.0), t2: (90.0, 20.0, 10.0)}

    def command(t_s):
        cmd_pub.publish(cv.command_to_msg(cv.Command(cv.Mode.BACKSCATTER, eta, 0),
                                          stamp_s=t_s))
    pose_pub.publish(cv.pose_to_msg(xyz[t0], t0))
    command(t0)
    assert h.wait_for(lambda: ('channel_sim', t0) in acks)
    h.publish_clock(t1)
    h.publish_clock(t2)
    pose_pub.publish(cv.pose_to_msg(xyz[t1], t1))
    pose_pub.publish(cv.pose_to_msg(xyz[t2], t2))
    h.spin_wall(0.3)
    assert max(t for _, t in acks) == pytest.approx(t0)   # no command of t1 yet
    command(t1)
    assert h.wait_for(lambda: any(t == pytest.approx(t1) for _, t in acks))
    command(t2)
    assert h.wait_for(lambda: any(t == pytest.approx(t2) for _, t in acks))
    times = [t for _, t in acks]    # t0 more than once: settle() repeats its clock
    assert times == sorted(times) and sorted(set(times)) == pytest.approx([t0, t1, t2])
    sc = Scenario.from_config(load_config())
    rates = {cv.time_from_msg(m.header.stamp): m.data for m in rec.msgs['rate_bps']}
    for t_s in (t0, t1, t2):
        stamp = min(rates, key=lambda s: abs(s - t_s))
        assert stamp == pytest.approx(t_s)
        assert rates[stamp] == pytest.approx(
            float(downlink_rate_bps(sc, np.array(xyz[t_s][:2]), eta)), rel=1e-12)


def test_channel_rician_is_seeded_and_fluctuates(harness):
    h = harness
    _channel(h, channel__fading='rician', channel__rician_k_db=0.0, channel__seed=11)
    rec, pose_pub, cmd_pub = _channel_io(h)
    h.settle()

    def inputs(t):
        pose_pub.publish(cv.pose_to_msg((10.0, 5.0, 10.0), t))
        cmd_pub.publish(cv.command_to_msg(cv.Command(cv.Mode.BACKSCATTER, 0.5, 0)))
    h.run_until(h.now_s + 3.0, before_step=inputs)
    rates = np.array([m.data for m in rec.msgs['rate_bps'] if m.data > 0.0])
    harvests = np.array([m.data for m in rec.msgs['harvested_power_w']])
    assert rates.size > 50 and np.std(rates) > 0.05 * np.mean(rates)
    sc = Scenario.from_config(load_config())
    mean_harvest = float(harvest_power_w(sc, np.array([10.0, 5.0])))
    # LEH is linear in |h|^2 with unit mean: the sample mean is near the mean-power value.
    assert np.mean(harvests) == pytest.approx(mean_harvest, rel=0.3)
    assert np.std(harvests) > 0.2 * mean_harvest


def test_channel_parameter_service_applies_valid_and_rejects_invalid(harness):
    h = harness
    _channel(h, radio__source_power_w=5.0)
    rec, pose_pub, cmd_pub = _channel_io(h)
    client = AsyncParameterClient(h.node, 'channel_sim')
    h.settle()
    assert h.wait_for(lambda: client.services_are_ready())

    def inputs(t):
        pose_pub.publish(cv.pose_to_msg((5.0, 5.0, 10.0), t))
    h.run_until(h.now_s + 0.3, before_step=inputs)
    before = rec.last('harvested_power_w').data

    def set_power(value):
        future = client.set_parameters([Parameter('radio.source_power_w', value=value)])
        assert h.wait_for(future.done)
        return future.result().results[0]
    bad = set_power(-1.0)
    assert not bad.successful and 'radio.source_power_w' in bad.reason
    h.run_until(h.now_s + 0.3, before_step=inputs)
    assert rec.last('harvested_power_w').data == pytest.approx(before, rel=1e-12)
    good = set_power(10.0)
    assert good.successful, good.reason
    h.run_until(h.now_s + 0.3, before_step=inputs)
    assert rec.last('harvested_power_w').data == pytest.approx(2.0 * before, rel=1e-12)


# --- vehicle_sim ---------------------------------------------------------------------------
def _poses(rec):
    return [(cv.time_from_msg(m.header.stamp), np.array([m.pose.position.x, m.pose.position.y,
                                                         m.pose.position.z]))
            for m in rec.msgs['pose']]


def test_vehicle_holds_then_follows_plan_within_speed_limit(harness):
    h = harness
    veh = h.add(VehicleSim, parameter_overrides=overrides(
        scenario__start_xy_m=[1.0, 2.0], scenario__max_speed_mps=4.0, rate_hz=20.0,
        vehicle__max_accel_mps2=0.0))       # unlimited: the plan is followed exactly
    rec = Recorder(h.node, [('pose', PoseStamped, sensor_qos())])
    h.settle()
    h.run_until(h.now_s + 0.5, step_s=0.05)
    first = _poses(rec)
    assert first and all(np.allclose(p, [1.0, 2.0, 10.0]) for _, p in first)
    assert rec.msgs['pose'][-1].header.frame_id == 'map'
    q = np.array([[1.0, 2.0], [2.5, 2.0], [4.0, 2.0], [4.0, 3.5], [4.0, 3.5]])
    start = h.now_s + 0.5
    _latched_inputs(h, q, np.zeros(5), np.zeros(5), start_s=start, altitude_m=8.0)
    assert h.wait_for(lambda: veh.vehicle.path is not None)
    n0 = len(rec.msgs['pose'])
    h.run_until(start + 3.0, step_s=0.05)
    poses = _poses(rec)[n0:]
    for (t0, p0), (t1, p1) in zip(poses, poses[1:]):
        assert np.linalg.norm(p1[:2] - p0[:2]) <= 4.0 * (t1 - t0) + 1e-9
    for t, p in poses:
        ref = cv.planned_xy_at(q, 0.5, t - start)
        assert np.linalg.norm(p[:2] - ref) < 1e-6 and p[2] == 8.0


def test_vehicle_wind_pushes_off_plan_but_respects_speed(harness):
    h = harness
    h.add(VehicleSim, parameter_overrides=overrides(
        scenario__start_xy_m=[0.0, 0.0], scenario__max_speed_mps=3.0,
        vehicle__wind_mps=[2.0, -1.0], vehicle__gust_std_mps=0.5, vehicle__seed=3))
    rec = Recorder(h.node, [('pose', PoseStamped, sensor_qos())])
    h.settle()
    h.run_until(h.now_s + 6.0, step_s=0.05)
    poses = _poses(rec)
    for (t0, p0), (t1, p1) in zip(poses, poses[1:]):
        assert np.linalg.norm(p1[:2] - p0[:2]) <= 3.0 * (t1 - t0) + 1e-9
    assert np.linalg.norm(poses[-1][1][:2]) > 1.0  # held against the wind with P feedback


def test_vehicle_rejects_bad_wind():
    h = SimHarness()
    try:
        with pytest.raises(ConfigError, match='vehicle.wind_mps'):
            h.add(VehicleSim, parameter_overrides=overrides(vehicle__wind_mps=[1.0]))
    finally:
        h.close()


# --- setpoint_bridge -----------------------------------------------------------------------
def test_setpoint_bridge_enu_pose_and_velocity_with_feedback(harness):
    h = harness
    h.add(SetpointBridge, parameter_overrides=overrides(
        rate_hz=20.0, output='both', position_gain_per_s=2.0, scenario__max_speed_mps=20.0))
    rec = Recorder(h.node, [('setpoint/pose', PoseStamped, stream_qos()),
                            ('setpoint/velocity', TwistStamped, stream_qos())])
    pose_pub = h.node.create_publisher(PoseStamped, 'pose', sensor_qos())
    h.settle()
    h.run_until(h.now_s + 0.3, step_s=0.05)
    assert not rec.msgs['setpoint/pose']  # nothing before a plan
    start = h.now_s + 0.2
    q = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 2.0]])
    _latched_inputs(h, q, np.zeros(3), np.zeros(3), start_s=start, slot_s=1.0, altitude_m=5.0)
    h.run_until(start + 1.5, step_s=0.05,
                before_step=lambda t: pose_pub.publish(cv.pose_to_msg((1.0, 0.5, 4.0), t)))
    sp, vel = rec.last('setpoint/pose'), rec.last('setpoint/velocity')
    t = cv.time_from_msg(sp.header.stamp)
    assert sp.header.frame_id == 'map' and vel.header.frame_id == 'map'
    ref = cv.planned_xy_at(q, 1.0, t - start)
    assert [sp.pose.position.x, sp.pose.position.y, sp.pose.position.z] == pytest.approx(
        [ref[0], ref[1], 5.0])
    expected = np.array([0.0, 2.0, 0.0]) + 2.0 * (np.array([ref[0], ref[1], 5.0])
                                                  - np.array([1.0, 0.5, 4.0]))
    assert [vel.twist.linear.x, vel.twist.linear.y, vel.twist.linear.z] == pytest.approx(
        list(expected), abs=0.25)
    stamps = [cv.time_from_msg(m.header.stamp) for m in rec.msgs['setpoint/pose']]
    assert np.max(np.diff(stamps)) <= 0.1 + 1e-9  # >= 10 Hz in ROS time


def test_setpoint_bridge_ned_velocity_only(harness):
    h = harness
    h.add(SetpointBridge, parameter_overrides=overrides(
        output='velocity', frame_convention='ned', position_gain_per_s=0.0))
    rec = Recorder(h.node, [('setpoint/pose', PoseStamped, stream_qos()),
                            ('setpoint/velocity', TwistStamped, stream_qos())])
    h.settle()
    start = h.now_s + 0.2
    _latched_inputs(h, np.array([[0.0, 0.0], [3.0, 1.0]]), np.zeros(2), np.zeros(2),
                    start_s=start, slot_s=1.0)
    h.run_until(start + 0.5, step_s=0.05)
    vel = rec.last('setpoint/velocity')
    assert not rec.msgs['setpoint/pose']
    # ENU (3, 1, 0) m/s -> NED (1, 3, -0)
    assert [vel.twist.linear.x, vel.twist.linear.y, vel.twist.linear.z] == pytest.approx(
        [1.0, 3.0, 0.0])


def test_setpoint_bridge_rejects_slow_rate():
    h = SimHarness()
    try:
        with pytest.raises(ConfigError, match='rate_hz'):
            h.add(SetpointBridge, parameter_overrides=overrides(rate_hz=5.0))
    finally:
        h.close()


# --- documentation -------------------------------------------------------------------------
@pytest.mark.parametrize('module', [BackscatterController, ChannelSim, VehicleSim,
                                    SetpointBridge])
def test_every_node_parameter_is_documented(module):
    mod = importlib.import_module(module.__module__)
    text = (Path(__file__).resolve().parents[1] / 'docs' / 'execution.md').read_text()
    section = text.split('## ' + mod.NODE_NAME, 1)[1].split('\n## ', 1)[0]
    for name, field in mod.NODE_PARAMETERS.items():
        assert '| `{}` |'.format(name) in section, name
        assert field.description in section, name


# --- big plans (issue 20 D7) ---------------------------------------------------------------
def test_big_plans_are_converted_off_the_control_thread(harness):
    # Before: a valid plan of N = 20 000 was deserialized and converted inside the plan
    # callback, on the executor's only thread: the controller's loop stalled 1.23 s and
    # setpoint_bridge was silent.  Now the executor only copies the bytes; a worker thread
    # converts them, and every loop goes on ticking meanwhile.  Judged by counts, not by
    # wall time: while a node's plan is in conversion its loop keeps publishing.  (The
    # uniform plans of our planner are read from the bytes in milliseconds, see
    # test_conversions.py::test_plan_from_cdr_matches_rclpy_deserialization.)
    h = harness
    ctrl = _controller(h)
    bridge = h.add(SetpointBridge, parameter_overrides=overrides(rate_hz=50.0))
    veh = h.add(VehicleSim, parameter_overrides=overrides(rate_hz=50.0))
    nodes = {'backscatter_controller': ctrl, 'setpoint_bridge': bridge, 'vehicle_sim': veh}
    rec = Recorder(h.node, [('backscatter/command', BackscatterCommand, stream_qos()),
                            ('pose', PoseStamped, sensor_qos()),
                            ('setpoint/pose', PoseStamped, stream_qos())])
    outputs = {'backscatter_controller': 'backscatter/command',
               'setpoint_bridge': 'setpoint/pose', 'vehicle_sim': 'pose'}
    n = 5
    plan_pub, sched_pub = _latched_inputs(h, np.zeros((n, 2)), np.full(n, 0.5),
                                          np.full(n, 0.2), plan_id=0)
    h.now_s = START_S - 5.0
    h.settle()
    assert h.wait_for(lambda: ctrl.slot_executor.schedule is not None
                      and ctrl.plan_intake.converted == 1
                      and bridge.plan_intake.converted == 1 and veh.plan_intake.converted == 1)
    h.run_until(h.now_s + 0.2)
    assert all(rec.msgs[topic] for topic in outputs.values())
    big = 20000
    q = np.zeros((big + 1, 2))
    q[:, 0] = np.linspace(0.0, 1.0, big + 1)
    plan = cv.plan_to_path(q, 10.0, START_S, 0.5)
    for pose in plan.poses[::2]:
        # valid, but not the uniform layout read straight from the bytes: rclpy's own
        # deserialization (seconds at this N) runs, as it did in the callback before
        pose.header.frame_id = ''
    plan_pub.publish(plan)
    sched_pub.publish(cv.schedule_to_msg(cv.Schedule(START_S, 0.5, 1, np.full(big + 1, 0.5),
                                                     np.full(big + 1, 0.2))))
    during = dict.fromkeys(nodes, 0)    # outputs published while the plan converts
    counts = {name: len(rec.msgs[topic]) for name, topic in outputs.items()}

    def watch(t):
        for name, node in nodes.items():
            now = len(rec.msgs[outputs[name]])
            if node.plan_intake.busy and now > counts[name]:
                during[name] += now - counts[name]
            counts[name] = now

    end = h.now_s + 600.0
    while h.now_s < end and not all(node.plan_intake.converted == 2 for node in nodes.values()):
        h.run_until(h.now_s + 0.02, before_step=watch)
    assert all(node.plan_intake.converted == 2 for node in nodes.values()), 'not converted'
    assert h.wait_for(lambda: ctrl.slot_executor.schedule.plan_id == 1)
    assert ctrl.slot_executor.schedule.num_slots == big
    assert veh.vehicle.path is not None and bridge._path is not None
    assert ctrl.rejections == 0
    for name, node in nodes.items():
        # the conversion ran on the intake's worker, never on the executor's thread (this
        # test's), and the loop published while it ran
        assert node.plan_intake.converter_threads, name
        assert threading.get_ident() not in node.plan_intake.converter_threads, name
        assert during[name] > 0, (name, during)


def test_clear_reports_are_told_apart_from_acks_and_plan_reports():
    # lockstep/ack carries three kinds of report: a step's ack, a plan stamp and a clear
    # report (the step after t needs only the node's ack: the runner does not wait for it)
    msg = clear_report('planner', 12.35)
    assert clear_report_from_msg(msg) == ('planner', pytest.approx(12.35, abs=1e-9))
    assert plan_report_from_msg(msg) is None
    assert clear_report_from_msg(cv.lockstep_ack('planner', 12.35)) is None
    assert clear_report_from_msg(plan_report('planner', 5)) is None
