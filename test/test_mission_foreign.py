"""Foreign planners and ``uavbc mission`` (issue 20 D12).

Before: a stale planner on the same domain made ``uavbc mission`` report ``replans: -4``
and take its plan's bits; a second planner started mid-mission took over the controller
with an INFO line, and the summary said "completed".  Now the runner refuses a domain that
already has a uavbc node or a publisher of plan/schedule, and a foreign plan during the
flight stops every node and fails the run (exit 1, one line).  Real processes over DDS.
"""

import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from exec_harness import SimHarness
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from uavbc_interfaces.msg import Float64Stamped
from uavbc_interfaces.msg import Schedule as ScheduleMsg

from uavbc_ros.core.config import load_config
from uavbc_ros.nodes import conversions as cv
from uavbc_ros.nodes.mission_observer import MissionObserver
from uavbc_ros.nodes.qos import latched_qos, stream_qos

pytestmark = pytest.mark.ros

BIN = Path(sys.executable).parent
SHORT = ['--set', 'scenario.duration_s=20', '--quiet']


def _uavbc_mission(tmp_path, *args):
    return subprocess.Popen([str(BIN / 'uavbc'), 'mission', *SHORT, '--summary-json',
                             str(tmp_path / 'summary.json'), *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ))


class Probe:
    """A test node in its own context, spun by hand."""

    def __init__(self, name):
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin_until(self, predicate, timeout_s):
        end = time.monotonic() + timeout_s
        while time.monotonic() < end and not predicate():
            self.executor.spin_once(timeout_sec=0.05)
        return bool(predicate())

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def test_mission_refuses_a_domain_with_another_planner(tmp_path):
    planner = subprocess.Popen([str(BIN / 'planner')], stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL, env=dict(os.environ))
    probe = Probe('domain_probe')
    try:
        assert probe.spin_until(lambda: 'planner' in probe.node.get_node_names(), 60.0)
        started = time.monotonic()
        done = subprocess.run([str(BIN / 'uavbc'), 'mission', *SHORT, '--speed', 'max'],
                              capture_output=True, text=True, timeout=120,
                              env=dict(os.environ))
        took_s = time.monotonic() - started
    finally:
        probe.close()
        planner.send_signal(signal.SIGINT)
        planner.wait(timeout=30)
    assert done.returncode == 1, done.stdout + done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and 'Traceback' not in done.stderr, done.stderr
    # Refused before the nodes start when the planner is discovered within DOMAIN_CHECK_S;
    # a busy peer can take up to Fast DDS's 3 s announcement period to be discovered, and
    # is then caught as a second publisher of plan/schedule while the nodes come up.
    if 'is in use' in lines[0]:
        assert ('planner' in lines[0] or '/plan ' in lines[0] or '/schedule ' in lines[0])
        assert '--domain-id' in lines[0], lines[0]
        assert done.stdout == ''
    else:
        assert 'foreign planner' in lines[0], lines[0]
        assert 'mission FAILED' in done.stdout
    assert 'mission completed' not in done.stdout
    assert took_s < 60.0      # not after a flight


def test_a_foreign_plan_during_the_mission_stops_it_and_fails(tmp_path):
    proc = _uavbc_mission(tmp_path, '--speed', '2')
    probe = Probe('foreign_planner_probe')
    bits = []
    probe.node.create_subscription(Float64Stamped, 'delivered_bits',
                                   lambda m: bits.append(m), stream_qos())
    try:
        # the mission flies: the controller publishes on the running clock
        assert probe.spin_until(lambda: len(bits) > 20 or proc.poll() is not None, 120.0)
        assert proc.poll() is None, proc.communicate()
        t0 = cv.time_from_msg(bits[-1].header.stamp) + 5.0
        n = 41
        plan_pub = probe.node.create_publisher(cv.Path, 'plan', latched_qos())
        sched_pub = probe.node.create_publisher(ScheduleMsg, 'schedule', latched_qos())
        plan_pub.publish(cv.plan_to_path(np.zeros((n, 2)), 10.0, t0, 0.5))
        sched_pub.publish(cv.schedule_to_msg(cv.Schedule(t0, 0.5, 0, np.ones(n),
                                                         np.full(n, 0.5))))
        assert probe.spin_until(lambda: proc.poll() is not None, 60.0), 'mission went on'
        out, err = proc.communicate(timeout=30)
    finally:
        probe.close()
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 1, out + err
    assert 'Traceback' not in err
    failure = [line for line in err.splitlines() if 'foreign planner' in line]
    assert len(failure) == 1, err
    summary = json.loads((tmp_path / 'summary.json').read_text()) \
        if (tmp_path / 'summary.json').exists() else None
    if summary is None:
        # the summary is written on stdout too
        assert 'FAILED' in out
    else:
        assert summary['foreign_planner'] and not summary['mission_completed']
        assert not summary['ok'] and summary['replans'] >= 0
        # every child was stopped by the runner
        assert all(info['exit_code'] is not None for info in summary['nodes'].values())
    assert 'mission FAILED' in out


def test_observer_replans_never_negative_and_foreign_schedules_kept_out():
    # A stale planner's latched plan_id 4, then the mission's plan_id 0: replans was -4.
    h = SimHarness(start_s=10.0)
    observer = MissionObserver(load_config(None, ['scenario.duration_s=20']), h.context)
    h.executor.add_node(observer)
    try:
        pub = h.node.create_publisher(ScheduleMsg, 'schedule', latched_qos())
        n = 41

        def schedule(start_s, plan_id):
            return cv.schedule_to_msg(cv.Schedule(start_s, 0.5, plan_id, np.ones(n),
                                                  np.full(n, 0.3)))
        pub.publish(schedule(20.0, 4))
        assert h.wait_for(lambda: observer.has_schedule() or observer._schedules)
        pub.publish(schedule(20.0, 0))
        assert h.wait_for(lambda: observer.foreign_planner() != '')
        assert 'plan_id went back from 4 to 0' in observer.foreign_planner()
        pub.publish(schedule(35.0, 5))
        h.spin_wall(0.3)
        summary = observer.summary()
        assert summary['replans'] == 0
        assert 'plan_id went back' in summary['foreign_planner']
        assert observer.latest_schedule().plan_id == 4   # the foreign ones are kept out
    finally:
        h.executor.remove_node(observer)
        observer.destroy_node()
        h.close()
