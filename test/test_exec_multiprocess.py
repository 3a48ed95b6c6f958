"""Multi-process test over real DDS: vehicle_sim + channel_sim + backscatter_controller.

The three console scripts run as separate processes (ROS time = wall time); the test plans
a short mission with the real planner, publishes plan and schedule latched, and checks the
executed mission: energy never negative, delivered bits grow while backscattering and end
near the planned objective, the vehicle keeps the speed limit, and all nodes exit cleanly
on SIGINT.  The same three processes then run in lockstep (the test drives /clock), where
the delivered bits equal the model's bits on the flown poses.
"""

import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
import numpy as np
from process_harness import LockstepClock, NodeProcess, Probe
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile
from uavbc_interfaces.msg import BackscatterCommand, Float64Stamped
from uavbc_interfaces.msg import Schedule as ScheduleMsg

from uavbc_ros.core.config import load_config
from uavbc_ros.core.execution.stamped import as_flown_bits, phase_boundaries_s
from uavbc_ros.core.model import downlink_rate_bps, Scenario
from uavbc_ros.core.planning.planner import plan_mission
from uavbc_ros.nodes import conversions as cv
from uavbc_ros.nodes.qos import (diagnostics_qos, DIAGNOSTICS_TOPIC, latched_qos, sensor_qos,
                                 stream_qos)

pytestmark = pytest.mark.ros

VENV_BIN = Path(sys.executable).parent
CONFIG = {'scenario.duration_s': 3.0, 'cache.demand_bits': 1.0e5}


def _ros_args(params):
    out = ['--ros-args']
    for key, value in params.items():
        out += ['-p', '{}:={}'.format(key, value)]
    return out


def _spawn(name, params, log_dir):
    log = open(log_dir / '{}.log'.format(name), 'w')
    proc = subprocess.Popen([str(VENV_BIN / name)] + _ros_args(params), env=os.environ.copy(),
                            stdout=log, stderr=subprocess.STDOUT)
    return proc, log


@pytest.fixture
def processes(tmp_path):
    durations = {'scenario.duration_s': CONFIG['scenario.duration_s']}
    started = [
        # unlimited acceleration: the (unlimited) plan is flown as planned
        _spawn('vehicle_sim', {**durations, 'vehicle.max_accel_mps2': 0.0}, tmp_path),
        _spawn('channel_sim', durations, tmp_path),
        _spawn('backscatter_controller', {'rate_hz': 50.0}, tmp_path),
    ]
    yield started, tmp_path
    for proc, log in started:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    for proc, log in started:
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        log.close()


def test_vehicle_channel_controller_execute_plan(processes):
    started, log_dir = processes
    cfg = load_config(overrides=CONFIG)
    result = plan_mission(cfg)
    assert result.feasible, result.message
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('mp_test', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    got = {'energy_j': [], 'delivered_bits': [], 'pose': [], 'command': [], 'adopted': [],
           'rate_bps': [], 'stamped_bits': []}

    def now():
        return node.get_clock().now().nanoseconds * 1e-9
    node.create_subscription(Float64Stamped, 'energy_j', lambda m: got['energy_j'].append(m.data),
                             stream_qos())
    node.create_subscription(Float64Stamped, 'delivered_bits',
                             lambda m: got['delivered_bits'].append((now(), m.data)),
                             stream_qos())
    node.create_subscription(PoseStamped, 'pose', lambda m: got['pose'].append(m), sensor_qos())
    node.create_subscription(Float64Stamped, 'rate_bps', lambda m: got['rate_bps'].append(m.data),
                             stream_qos())
    # commands and diagnostics are judged on their stamps (the controller's ROS time), not
    # on when this probe received them: a sample repaired by DDS or a stalled probe delays
    # one topic against another by seconds
    node.create_subscription(BackscatterCommand, 'backscatter/command',
                             lambda m: got['command'].append((now(), cv.command_from_msg(m))),
                             stream_qos())
    node.create_subscription(Float64Stamped, 'delivered_bits',
                             lambda m: got['stamped_bits'].append(
                                 (cv.time_from_msg(m.header.stamp), m.data)), stream_qos())

    def on_diagnostics(msg):
        for status in msg.status:
            values = cv.diagnostic_values(status)
            if status.name.endswith('backscatter_controller') and values['plan_id'] == '0':
                got['adopted'].append(cv.time_from_msg(msg.header.stamp))
    node.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, on_diagnostics,
                             diagnostics_qos())
    plan_pub = node.create_publisher(cv.Path, 'plan', latched_qos())
    sched_pub = node.create_publisher(ScheduleMsg, 'schedule', latched_qos())

    def spin_until(predicate, timeout_s):
        end = time.monotonic() + timeout_s
        while time.monotonic() < end and not predicate():
            executor.spin_once(timeout_sec=0.02)
        return predicate()
    try:
        # all three nodes up (the channel's rate too: a late channel would leave the
        # controller integrating a rate of 0 in the first slots); three process starts on
        # a loaded machine take 10+ s: a deadline, the spin ends when they are up
        ready = spin_until(lambda: got['pose'] and got['energy_j'] and got['command'] and
                           got['rate_bps'], 120.0)
        assert ready, 'nodes did not come up: ' + ', '.join(
            (log_dir / '{}.log'.format(n)).read_text() for n in
            ('vehicle_sim', 'channel_sim', 'backscatter_controller'))
        # 5 s for the latched pair to reach the controller and be adopted (its stamp), which
        # is not timed but must come before the start: 2 s were short for a process
        # descheduled for seconds
        start = now() + 5.0
        slot_s = cfg.scenario.slot_s
        plan_pub.publish(cv.plan_to_path(result.q_xy_m, cfg.scenario.altitude_m, start, slot_s))
        sched_pub.publish(cv.schedule_to_msg(cv.Schedule(start, slot_s, 0, result.tau,
                                                         result.eta)))
        end = start + (cfg.num_slots + 1) * slot_s
        spin_until(lambda: now() > end + 0.5, 30.0)
        assert got['adopted'] and got['adopted'][0] < start, \
            'the controller did not adopt the schedule before the mission start'
    finally:
        executor.remove_node(node)
        node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown(context=context)

    assert got['energy_j'] and min(got['energy_j']) >= 0.0
    bits = np.array(got['delivered_bits'])
    assert np.all(np.diff(bits[:, 1]) >= 0.0)
    # bits grow while backscattering: compare the counter across backscatter periods
    back_stamps = [c.stamp_s for _, c in got['command'] if c.mode == cv.Mode.BACKSCATTER]
    # on the controller's clock: no backscatter before the schedule's start, and no bits
    # counted before the first backscatter command (the count of that tick may be either)
    assert back_stamps and back_stamps[0] >= start - 1e-6, (back_stamps[:1], start)
    stamped = np.array(got['stamped_bits'])
    before = stamped[stamped[:, 0] < back_stamps[0] - 1e-6, 1]
    assert before.size and before[-1] == 0.0, (before[-3:], back_stamps[0])
    # With ROS time = wall time the delivered bits depend on message latency, hence on
    # machine load (98.6 % of the plan without lag; +4 % seen under load): only a coarse
    # band here.  The exact comparison is the lockstep test below.
    assert 0.5 * result.objective_bits < bits[-1, 1] < 1.5 * result.objective_bits, (
        bits[-1, 1], result.objective_bits,
        (log_dir / 'backscatter_controller.log').read_text())
    stamps = np.array([cv.time_from_msg(m.header.stamp) for m in got['pose']])
    xy = np.array([[m.pose.position.x, m.pose.position.y] for m in got['pose']])
    order = np.argsort(stamps)
    steps = np.linalg.norm(np.diff(xy[order], axis=0), axis=1)
    dts = np.diff(stamps[order])
    # float seconds of ROS time near 1.8e9 s carry about 0.25 us of rounding
    bad = np.flatnonzero(steps > cfg.scenario.max_speed_mps * (dts + 1e-6))
    assert bad.size == 0, [(steps[i], dts[i]) for i in bad]
    for proc, _ in started:
        assert proc.poll() is None, 'a node died during the mission'
    for proc, _ in started:
        proc.send_signal(signal.SIGINT)
    codes = [proc.wait(timeout=10) for proc, _ in started]
    assert codes == [0, 0, 0], codes


def test_lockstep_execution_delivers_the_as_flown_bits(tmp_path):
    # The same three processes in lockstep, /clock driven by the test: the delivered bits are
    # the model's bits on the poses flown (as_flown_bits) up to rounding, and two runs of the
    # controller's inputs give the same count whatever the machine load.
    cfg = load_config(overrides=CONFIG)
    result = plan_mission(cfg)
    assert result.feasible, result.message
    params = {'scenario.duration_s': CONFIG['scenario.duration_s'], 'use_sim_time': True,
              'lockstep': True, 'pose_qos': 'reliable',
              'vehicle.max_accel_mps2': 0.0}     # the (unlimited) plan flown as planned
    nodes = [NodeProcess(name, tmp_path, params).start()
             for name in ('vehicle_sim', 'channel_sim', 'backscatter_controller')]
    probe = Probe('mp_lockstep')
    try:
        bits = probe.record('delivered_bits', Float64Stamped, stream_qos(),
                            convert=lambda m: (cv.time_from_msg(m.header.stamp), m.data))
        energy = probe.record('energy_j', Float64Stamped, stream_qos(), convert=lambda m: m.data)
        poses = probe.record('pose', PoseStamped, QoSProfile(depth=1000),
                             convert=cv.pose_from_msg)
        adopted = probe.record('schedule/active', ScheduleMsg, latched_qos())
        clock = LockstepClock(probe, ('vehicle_sim', 'channel_sim', 'backscatter_controller'))
        clock.start()
        start = clock.now_s + 0.5
        slot_s = cfg.scenario.slot_s
        plan_pub = probe.node.create_publisher(cv.Path, 'plan', latched_qos())
        sched_pub = probe.node.create_publisher(ScheduleMsg, 'schedule', latched_qos())
        plan_pub.publish(cv.plan_to_path(result.q_xy_m, cfg.scenario.altitude_m, start, slot_s))
        sched_pub.publish(cv.schedule_to_msg(cv.Schedule(start, slot_s, 0, result.tau,
                                                         result.eta)))
        assert probe.spin_until(lambda: adopted, 30.0, every=clock.keep_alive), \
            nodes[2].log()
        cuts = phase_boundaries_s(start, slot_s, result.tau)
        end = start + (cfg.num_slots + 1) * slot_s
        clock.run_until(end + 0.2, boundaries=lambda: cuts)
        assert probe.spin_until(lambda: bits and bits[-1][1][0] >= clock.now_s - 1e-6, 30.0)
        assert all(n.alive() for n in nodes), [n.log() for n in nodes if not n.alive()]
    finally:
        codes = [n.stop() for n in nodes]
        probe.close()
    assert codes == [0, 0, 0], codes
    assert min(e for _, e in energy) >= 0.0
    stamps = np.array([s for _, (s, _xyz) in poses])
    xy = np.array([xyz[:2] for _, (_s, xyz) in poses])
    order = np.argsort(stamps)
    sc = Scenario.from_config(cfg)
    flown = as_flown_bits(lambda q, e: downlink_rate_bps(sc, q, e), start, slot_s, result.tau,
                          result.eta, stamps[order], xy[order])
    delivered = bits[-1][1][1]
    assert delivered == pytest.approx(flown, rel=1e-9)
    assert delivered == pytest.approx(result.objective_bits, rel=0.03)
