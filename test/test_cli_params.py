"""Command line of the nodes (issue 19, item 4): typos and wrong types are caught, one line.

* a ``-p NAME:=VALUE`` or params-file name that no uavbc_ros node has exits 2 naming the
  key and the closest valid name; ``uavbc mission --param`` checks the same before any node
  starts;
* a wrong type at start is one line and exit 2; on ``set_parameters`` (the service behind
  ``ros2 param set``) the node answers with a reason and keeps its last good value;
* a replan refused after the mission end says why (log on /rosout and diagnostics);
* a ``use_sim_time`` node without ``/clock`` logs once that it waits for it;
* the recorder's "closed bag" line is an rclpy log line;
* the documented ``ros2 topic pub`` pose (``stamp: now``, ``frame_id: map``) is accepted.

The node processes that only have to start and exit run with
``ROS_AUTOMATIC_DISCOVERY_RANGE=OFF``: they talk to nobody, so no other test can disturb
them.  (Array parameters as ``array.array``: ``test_config.py``,
``test_xy_keys_accept_array_array`` and ``test_ros_param_set_of_a_double_array_is_accepted``.)
"""

import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import threading
import time

from geometry_msgs.msg import PoseStamped
from inprocess_ros import InProcessRos, namespace_of, wait_for
import pytest
from rcl_interfaces.msg import Log, Parameter as ParameterMsg, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
import rclpy
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from uavbc_ros.cli import main as uavbc_main
from uavbc_ros.core.config import SCHEMA
from uavbc_ros.nodes import conversions as cv
from uavbc_ros.nodes.backscatter_controller import BackscatterController
from uavbc_ros.nodes.param_check import (check_parameter_overrides, closest_name,
                                         command_line_parameter_names, known_parameter_names,
                                         UnknownParameterError)
from uavbc_ros.nodes.planner_node import PlannerNode
from uavbc_ros.nodes.qos import sensor_qos
from uavbc_ros.nodes.recorder_node import Recorder
from uavbc_ros.nodes.vehicle_sim import VehicleSim
import yaml

pytestmark = pytest.mark.ros

REPO_ROOT = Path(__file__).resolve().parents[1]
START_TIMEOUT_S = 120.0


def _isolated_env():
    env = dict(os.environ)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'OFF'
    env['PYTHONPATH'] = os.pathsep.join([str(REPO_ROOT)] + [
        p for p in env.get('PYTHONPATH', '').split(os.pathsep) if p])
    return env


def _run_node(module, *ros_args):
    """Run a node that must exit at start; return (exit status, stderr)."""
    proc = subprocess.run([sys.executable, '-m', 'uavbc_ros.nodes.' + module, '--ros-args',
                           *ros_args], capture_output=True, text=True, env=_isolated_env(),
                          timeout=START_TIMEOUT_S, stdin=subprocess.DEVNULL)
    return proc.returncode, proc.stderr


def _one_line(stderr):
    lines = [line for line in stderr.splitlines()
             if line.strip() and not line.startswith('[INFO]')]
    assert len(lines) == 1, stderr
    assert 'Traceback' not in stderr, stderr
    return lines[0]


# --- unknown names --------------------------------------------------------------------
@pytest.mark.parametrize('module, override, key, closest', [
    ('planner_node', 'scenario.altitud_m:=12.0', 'scenario.altitud_m', 'scenario.altitude_m'),
    ('planner_node', 'replan.deviaton_m:=1.0', 'replan.deviaton_m', 'replan.deviation_m'),
    ('vehicle_sim', 'vehicle.wind_mp:=[1.0, 0.0]', 'vehicle.wind_mp', 'vehicle.wind_mps'),
])
def test_unknown_override_exits_2_naming_the_closest_name(module, override, key, closest):
    status, stderr = _run_node(module, '-p', override)
    line = _one_line(stderr)
    assert status == 2, stderr
    assert 'unknown parameter {} '.format(key) in line
    assert line.endswith('did you mean {}?'.format(closest)), line


def test_unknown_name_in_a_params_file_exits_2(tmp_path):
    params = tmp_path / 'params.yaml'
    params.write_text(yaml.safe_dump({'/**': {'ros__parameters': {
        'scenario.altitude_m': 9.0, 'pose_timeout_s': 2.0, 'replan.deviaton_m': 1.0}}}))
    status, stderr = _run_node('vehicle_sim', '--params-file', str(params))
    line = _one_line(stderr)
    assert status == 2, stderr
    assert 'replan.deviaton_m' in line and line.endswith('did you mean replan.deviation_m?')


def test_shared_and_ros_parameters_are_accepted_in_process(tmp_path):
    """Another node's parameter in a /** file, a config key, use_sim_time: all accepted."""
    params = tmp_path / 'params.yaml'
    params.write_text(yaml.safe_dump({'/**': {'ros__parameters': {
        'pose_timeout_s': 2.0, 'replan.deviation_m': 1.0, 'solver.max_iterations': 3,
        'lockstep': False, 'qos_overrides./pose.subscription.depth': 3}}}))
    args = ['vehicle_sim', '--ros-args', '--params-file', str(params), '-p',
            'use_sim_time:=true', '-p', 'scenario.duration_s:=20.0']
    context = rclpy.Context()
    rclpy.init(args=args, context=context)
    try:
        node = VehicleSim(context=context)
        check_parameter_overrides(node, args)          # no exception
        # given on this node's command line, another node's parameter is logged as ignored
        assert check_parameter_overrides(node, args + ['-p', 'pose_timeout_s:=2.0']) == [
            'pose_timeout_s']
        with pytest.raises(UnknownParameterError, match='unknown parameter pose_timeout '
                           r'\(not a parameter of node /vehicle_sim\); did you mean'):
            node._parameter_overrides['pose_timeout'] = Parameter('pose_timeout', value=2.0)
            check_parameter_overrides(node, args + ['-p', 'pose_timeout:=2.0'])
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def test_helpers_name_parsing_and_known_names():
    assert command_line_parameter_names(
        ['x', '--ros-args', '-p', 'a.b:=1', '-r', 'c:=d', '--param', 'planner:e:=[1]', '--',
         '-p', 'not_ros:=1']) == {'a.b', 'e'}
    known = known_parameter_names()
    assert set(SCHEMA) <= known
    assert {'replan.deviation_m', 'vehicle.wind_mps', 'pose_timeout_s', 'bag_dir',
            'pose_frame_id', 'lockstep', 'yaw_rad', 'heartbeat_hz'} <= known
    assert closest_name('scenario.altitud_m', known) == 'scenario.altitude_m'


def test_recorder_declares_only_known_names(tmp_path):
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = Recorder(context=context, parameter_overrides=[
            Parameter('bag_dir', value=str(tmp_path / 'bag'))])
        declared = set(node._parameters)
        node.close()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    assert declared <= known_parameter_names(), declared - known_parameter_names()


@pytest.mark.parametrize('param, text', [
    ('replan.deviaton_m=1.0', '--param replan.deviaton_m: unknown parameter replan.deviaton_m'
                              ' (no uavbc_ros node has it); did you mean replan.deviation_m?'),
    ('vehicle.wind_mps=3', '--param vehicle.wind_mps must be a list [x, y] of two finite '
                           'numbers, got 3'),
    ('replan.deviation_m=abc', '--param replan.deviation_m must be a finite number >= 0 and '
                               "<= 1e+06, got 'abc'"),
    ('rate_hz=abc', "--param rate_hz must be a finite number > 0 and <= 10000, got 'abc'"),
])
def test_mission_param_is_checked_before_any_node_starts(param, text, tmp_path, capsys):
    log_dir = tmp_path / 'logs'
    assert uavbc_main(['mission', '--param', param, '--log-dir', str(log_dir)]) == 2
    err = capsys.readouterr().err
    assert _one_line(err) == 'uavbc: error: ' + text
    assert not log_dir.exists() or not list(log_dir.iterdir())   # no node was started


# --- wrong types ------------------------------------------------------------------------
@pytest.mark.parametrize('module, override, text', [
    ('vehicle_sim', 'vehicle.wind_mps:=3',
     'vehicle_sim: vehicle.wind_mps must be a list [x, y] of two finite numbers, got 3'),
    ('channel_sim', 'rate_hz:=abc',
     "channel_sim: rate_hz must be a finite number > 0 and <= 10000, got 'abc'"),
    ('setpoint_bridge', 'yaw_rad:=[1, 2]',
     'setpoint_bridge: yaw_rad must be a finite number >= -6.28319 and <= 6.28319, got [1, 2]'),
    ('planner_node', 'scenario.end_xy_m:=3',
     'planner: scenario.end_xy_m must be a list [x, y] of two finite numbers, each >= -1e+06 '
     'and <= 1e+06, got 3'),
    ('recorder_node', 'discovery_period_s:=abc',
     "recorder: parameter discovery_period_s must be a number, got 'abc'"),
])
def test_wrong_type_at_start_is_one_line(module, override, text, tmp_path):
    status, stderr = _run_node(module, '-p', override,
                               *(['-p', 'bag_dir:={}'.format(tmp_path / 'bag')]
                                 if module == 'recorder_node' else []))
    assert status == 2, stderr
    assert _one_line(stderr) == text


_Ros = InProcessRos


@pytest.fixture
def ros(request):
    env = _Ros(namespace_of(request, 60))
    yield env
    env.close()


def test_wrong_type_through_the_set_parameters_service_keeps_the_value(ros):
    """What ``ros2 param set`` sends: the node answers with a reason and keeps running."""
    node = ros.add(VehicleSim(context=ros.context, namespace=ros.namespace))
    planner = ros.add(PlannerNode(context=ros.context, namespace=ros.namespace,
                                  parameter_overrides=[
                                      Parameter('scenario.duration_s', value=10.0)]))
    client = ros.probe.create_client(SetParameters, 'planner/set_parameters')
    assert client.wait_for_service(timeout_sec=30.0)

    def set_param(name, value):
        request = SetParameters.Request(parameters=[ParameterMsg(name=name, value=value)])
        return client.call(request, timeout_sec=30.0).results[0]
    text = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value='abc')
    result = set_param('scenario.altitude_m', text)
    assert not result.successful and '\n' not in result.reason
    assert result.reason == "Wrong parameter type, expected 'Type.DOUBLE' got 'Type.STRING'"
    assert planner.get_parameter('scenario.altitude_m').value == 10.0
    result = set_param('scenario.end_xy_m', ParameterValue(
        type=ParameterType.PARAMETER_INTEGER, integer_value=3))
    assert not result.successful and 'DOUBLE_ARRAY' in result.reason
    # an integer for a double node parameter is converted, as for the configuration keys
    result = set_param('replan.deviation_m', ParameterValue(
        type=ParameterType.PARAMETER_INTEGER, integer_value=3))
    assert result.successful, result.reason
    assert planner.get_parameter('replan.deviation_m').value == 3.0
    # the executables' read-only parameters answer with a reason too
    result = node.set_parameters([Parameter('vehicle.wind_mps', value=3)])[0]
    assert not result.successful and 'read-only' in result.reason
    assert list(node.get_parameter('vehicle.wind_mps').value) == [0.0, 0.0]


def test_replan_after_the_mission_end_says_why(ros):
    logs = []
    ros.probe.create_subscription(
        Log, '/rosout', logs.append,
        QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                   durability=DurabilityPolicy.TRANSIENT_LOCAL))
    # a 2 s mission that started 100 s ago: it has ended when its plan is published
    planner = ros.add(PlannerNode(context=ros.context, namespace=ros.namespace,
                                  parameter_overrides=[
                                      Parameter('scenario.duration_s', value=2.0),
                                      Parameter('mission.start_time_s',
                                                value=time.time() - 100.0),
                                      Parameter('resume.wait_s', value=0.1)]))
    assert wait_for(lambda: planner.diagnostic_values()['plan_id'] == 0), 'no plan'
    assert planner.diagnostic_values()['mission_state'] == 'ended'
    result = planner.set_parameters([Parameter('radio.source_power_w', value=6.0)])[0]
    assert result.successful, result.reason
    assert wait_for(lambda: planner.diagnostic_values()['last_refused_replan'])
    refusal = planner.diagnostic_values()['last_refused_replan']
    assert refusal.startswith('no replan: the mission has (almost) ended'), refusal
    assert refusal.endswith('(requested by parameter change: radio.source_power_w); keeping '
                            'plan 0'), refusal
    assert planner.diagnostic_values()['plan_id'] == 0
    name = planner.get_fully_qualified_name().lstrip('/').replace('/', '.')
    assert wait_for(lambda: any(m.name == name and m.msg == refusal and m.level == Log.WARN
                                for m in logs), 30.0), [m.msg for m in logs]


# --- /clock and the recorder ----------------------------------------------------------------
def _start_node(module, *ros_args):
    return subprocess.Popen([sys.executable, '-m', 'uavbc_ros.nodes.' + module, '--ros-args',
                             *ros_args], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True, env=_isolated_env(), stdin=subprocess.DEVNULL)


def _read_until(proc, pattern, timeout_s=START_TIMEOUT_S):
    """Lines of ``proc``'s stderr up to the first containing ``pattern`` (thread reader)."""
    lines = []
    found = threading.Event()

    def read():
        for line in proc.stderr:
            lines.append(line)
            if pattern in line:
                found.set()
    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    found.wait(timeout_s)
    return lines, reader


def test_waiting_for_clock_is_logged_once():
    proc = _start_node('vehicle_sim', '-p', 'use_sim_time:=true')
    try:
        lines, reader = _read_until(proc, 'waiting for /clock')
        assert any('waiting for /clock' in line for line in lines), ''.join(lines)
        time.sleep(3.0)       # three more checks of the watcher: no second line
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=60.0) == 0
        reader.join(timeout=10.0)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    text = ''.join(lines)
    assert text.count('waiting for /clock') == 1, text
    assert '[INFO]' in [line for line in lines if 'waiting for /clock' in line][0]


def test_recorder_logs_the_closed_bag_through_rclpy(tmp_path):
    proc = _start_node('recorder_node', '-p', 'bag_dir:={}'.format(tmp_path / 'bag'))
    try:
        lines, reader = _read_until(proc, 'recording ')
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=60.0) == 0
        reader.join(timeout=10.0)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    closed = [line for line in lines if 'closed bag' in line]
    assert len(closed) == 1, ''.join(lines)
    assert re.match(r'\[INFO\] \[[0-9.]+\] \[recorder\]: closed bag .*bag \(0 messages\)$',
                    closed[0].strip()), closed[0]


# --- the documented pose example ------------------------------------------------------------
def _documented_pose_values():
    text = (REPO_ROOT / 'docs' / 'interfaces.md').read_text()
    commands = re.findall(r'ros2 topic pub --once /pose geometry_msgs/msg/PoseStamped \\\n'
                          r'\s*"([^"]+)"', text)
    assert len(commands) == 1, 'the pose example of docs/interfaces.md is missing'
    return yaml.safe_load(commands[0])


def test_documented_pose_example_is_accepted_and_an_unstamped_pose_is_stale(ros):
    values = _documented_pose_values()
    assert values['header'] == {'stamp': 'now', 'frame_id': 'map'}
    controller = ros.add(BackscatterController(context=ros.context, namespace=ros.namespace))
    pub = ros.probe.create_publisher(PoseStamped, 'pose', sensor_qos())
    assert wait_for(lambda: pub.get_subscription_count() > 0, 30.0)
    position = values['pose']['position']
    xyz = (position['x'], position['y'], position['z'])
    # without a stamp (what the example gave before): rejected as stale
    pub.publish(cv.pose_to_msg(xyz, 0.0, frame_id=values['header']['frame_id']))
    assert wait_for(lambda: controller.pose_rejections == 1, 30.0)
    assert controller.last_pose_rejection.startswith('stale'), controller.last_pose_rejection
    # ros2 topic pub fills `stamp: now` with its clock's time when it publishes
    pub.publish(cv.pose_to_msg(xyz, time.time(), frame_id=values['header']['frame_id']))
    assert wait_for(lambda: controller._pose_input.gate.last_stamp_s is not None, 30.0)
    assert controller.pose_rejections == 1
