"""The planner as a separate process over real DDS (localhost, the test's ROS_DOMAIN_ID).

* Started alone, it latches a plan with N + 1 poses to a subscriber that joins later.
* An out-of-range parameter set through its parameter service (rcl_interfaces/srv/
  SetParameters from this test) is rejected with a reason, and the plan stays.
* A bad configuration makes it exit with status 2 and a one-line reason.
* A second planner started while the first one's schedule is latched resumes that mission
  (same mission start time, next plan_id) instead of starting a new one.
"""

import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from nav_msgs.msg import Path as PathMsg
import pytest
from rcl_interfaces.msg import Parameter as ParameterMsg, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile
from uavbc_interfaces.msg import Schedule as ScheduleMsg

from uavbc_ros.nodes import conversions as cv
from uavbc_ros.nodes.planner_node import LATCHED_QOS

pytestmark = pytest.mark.ros

BIN = Path(sys.executable).parent
DURATION_S = 40.0
ALTITUDE_M = 9.0


def start_planner(tmp_path: Path, name: str, *ros_args: str) -> tuple[subprocess.Popen, Path]:
    log = tmp_path / (name + '.log')
    with open(log, 'wb') as out:
        proc = subprocess.Popen(
            [str(BIN / 'planner'), '--ros-args', '-r', '__node:=' + name,
             '-p', 'scenario.duration_s:={}'.format(DURATION_S),
             '-p', 'scenario.altitude_m:={}'.format(ALTITUDE_M), *ros_args],
            stdout=out, stderr=subprocess.STDOUT, env=dict(os.environ))
    return proc, log


def stop(proc: subprocess.Popen) -> int:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=15.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.returncode


def wait_log(log: Path, text: str, proc: subprocess.Popen, timeout_s: float = 60.0) -> None:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if text in log.read_text(errors='replace'):
            return
        assert proc.poll() is None, 'planner died:\n' + log.read_text(errors='replace')
        time.sleep(0.1)
    raise AssertionError('{!r} not in the log:\n{}'.format(text, log.read_text()))


class Probe:
    """Test-side node in its own context (late subscriber, parameter client)."""

    def __init__(self, namespace: str = '/'):
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('probe', namespace=namespace, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.plans: list = []
        self.schedules: list = []
        # depth 10, not LATCHED_QOS's 1: the latched samples of several writers share the
        # one instance of a keyless topic, so with depth 1 a sample arriving before the
        # previous one was taken replaces it (the cause of this file's flaky resume test)
        several = QoSProfile(depth=10, history=LATCHED_QOS.history,
                             reliability=LATCHED_QOS.reliability,
                             durability=LATCHED_QOS.durability)
        self.node.create_subscription(PathMsg, 'plan', self.plans.append, several)
        self.node.create_subscription(ScheduleMsg, 'schedule', self.schedules.append,
                                      several)

    def spin_until(self, predicate, timeout_s: float = 60.0) -> bool:
        # a deadline for discovery and latched delivery to a late joiner (seconds on a
        # loaded machine); the spin ends as soon as the predicate holds
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=0.05)
        return bool(predicate())

    def call(self, srv_type, name: str, request):
        client = self.node.create_client(srv_type, name)
        assert client.wait_for_service(timeout_sec=60.0), name
        future = client.call_async(request)
        assert self.spin_until(future.done, 60.0), 'no response from ' + name
        return future.result()

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def double_param(name: str, value: float) -> ParameterMsg:
    return ParameterMsg(name=name, value=ParameterValue(
        type=ParameterType.PARAMETER_DOUBLE, double_value=value))


def test_planner_alone_latches_plan_and_rejects_out_of_range_parameter(tmp_path):
    proc, log = start_planner(tmp_path, 'planner_alone')
    try:
        wait_log(log, 'plan 0 published', proc)
        time.sleep(0.5)
        late = Probe()  # joins after the plan was published
        try:
            assert late.spin_until(lambda: late.plans and late.schedules), 'nothing latched'
            plan = cv.path_to_plan(late.plans[-1])
            n1 = int(DURATION_S / 0.5) + 1
            assert len(late.plans[-1].poses) == n1
            assert plan.altitude_m == ALTITUDE_M
            sched = cv.schedule_from_msg(late.schedules[-1], expected_slots=n1 - 1)
            assert sched.plan_id == 0
            # float64 seconds since the epoch resolve 2.4e-7 s; the Path stamps are integer ns
            assert sched.start_time_s == pytest.approx(plan.start_time_s, abs=1e-6)

            request = SetParameters.Request(parameters=[
                double_param('scenario.altitude_m', -3.0)])
            result = late.call(SetParameters, '/planner_alone/set_parameters',
                               request).results[0]
            assert not result.successful
            assert 'scenario.altitude_m' in result.reason and 'range' in result.reason
            request = SetParameters.Request(parameters=[
                double_param('scenario.altitude_m', 0.0)])
            result = late.call(SetParameters, '/planner_alone/set_parameters',
                               request).results[0]
            assert not result.successful
            assert result.reason.startswith('scenario.altitude_m must be a finite number > 0')

            got = late.call(GetParameters, '/planner_alone/get_parameters',
                            GetParameters.Request(names=['scenario.altitude_m']))
            assert got.values[0].double_value == ALTITUDE_M
            count = len(late.schedules)
            late.spin_until(lambda: False, 1.0)
            assert len(late.schedules) == count, 'a rejected change must not replan'
            assert 'plan 1' not in log.read_text()
        finally:
            late.close()
    finally:
        assert stop(proc) == 0, log.read_text()


@pytest.mark.parametrize('args, reason', [
    (['-p', 'scenario.altitude_m:=-3.0'], 'scenario.altitude_m must be'),
    (['-p', 'scenario.duration_s:=10.3'], 'whole number'),
    (['-p', 'pose_qos:=fast'], 'pose_qos must be one of'),
    (['-p', 'harvest.model:=cubic'], 'harvest.model must be one of'),
])
def test_planner_bad_configuration_exits_2(args, reason):
    done = subprocess.run([str(BIN / 'planner'), '--ros-args', *args], capture_output=True,
                          text=True, timeout=60, env=dict(os.environ))
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and reason in lines[0], done.stderr


def test_second_planner_resumes_the_latched_mission(tmp_path):
    first, log1 = start_planner(tmp_path, 'planner_first')
    second = None
    try:
        wait_log(log1, 'plan 0 published', first)
        second, log2 = start_planner(tmp_path, 'planner_second', '-p', 'resume.wait_s:=5.0')
        wait_log(log2, 'resuming the mission', second)
        wait_log(log2, 'plan 2 published (resume', second)
        p = Probe()
        try:
            got = p.spin_until(lambda: len(p.schedules) >= 2)
            scheds = [cv.schedule_from_msg(m) for m in p.schedules]
            assert got, ('latched schedules received: plan_ids {}, schedule writers {}\n'
                         'first:\n{}\nsecond:\n{}'.format(
                             [s.plan_id for s in scheds],
                             p.node.count_publishers('/schedule'), log1.read_text(),
                             log2.read_text()))
            by_id = {s.plan_id: s for s in scheds}
            assert 0 in by_id and 2 in by_id, sorted(by_id)
            assert by_id[2].start_time_s == by_id[0].start_time_s
        finally:
            p.close()
    finally:
        if second is not None:
            assert stop(second) == 0, log2.read_text()
        assert stop(first) == 0, log1.read_text()
