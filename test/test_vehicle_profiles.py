"""Autopilot profiles: each flown end to end against a SIMULATED stand-in autopilot process.

For ``mavros``, ``ardupilot`` and ``px4`` the test starts planner, backscatter_controller and
channel_sim with the profile's pose remapping and frame, the profile's bridge node(s), and
``test/standin_autopilot.py``, which subscribes to exactly the setpoint topics of that
autopilot with its message types and QoS (cited there from the autopilot sources), flies a
kinematic vehicle and publishes the pose as that autopilot does.  Checked: the stand-in got
the setpoints in the right frame and stayed under offboard control, the vehicle follows the
plan, and the controller backscatters (delivered bits).  Wall-clock ROS time; every wait
is for the data asserted, with a generous deadline.
"""

import json
import math
import os
from pathlib import Path
import signal
import subprocess
import sys

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path as PathMsg
import numpy as np
from process_harness import Probe
import pytest
from rclpy.qos import qos_profile_sensor_data
from uavbc_interfaces.msg import Float64Stamped
from uavbc_interfaces.msg import Schedule as ScheduleMsg

from uavbc_ros.core.execution.frames import SetpointYaw, YAW_MODES
from uavbc_ros.core.execution.vehicle_profiles import get_profile, PROFILES, VEHICLES
from uavbc_ros.nodes import conversions as cv
from uavbc_ros.nodes.qos import diagnostics_qos, DIAGNOSTICS_TOPIC, latched_qos, stream_qos

pytestmark = pytest.mark.ros

REPO = Path(__file__).resolve().parents[1]
STANDIN = REPO / 'test' / 'standin_autopilot.py'
#: A short mission (N = 40 slots) at multirotor speed, so that it flies in real time.
CONFIG = {'scenario.duration_s': 20.0, 'scenario.slot_s': 0.5, 'scenario.max_speed_mps': 5.0,
          'scenario.altitude_m': 10.0}
#: The stand-in vehicle's own speed limit.  It is above the plan's V_max, as an autopilot's
#: is (PX4 MPC_XY_VEL_MAX 12 m/s, ArduCopter WPNAV_SPEED 10 m/s by default), so that it can
#: make up the latency of the setpoint chain on the legs flown at V_max.
VEHICLE_SPEED_MPS = 1.5 * CONFIG['scenario.max_speed_mps']
MODULES = {'planner': 'uavbc_ros.nodes.planner_node',
           'backscatter_controller': 'uavbc_ros.nodes.backscatter_controller',
           'channel_sim': 'uavbc_ros.nodes.channel_sim'}


def _value(value) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (list, tuple)):
        return '[' + ','.join(repr(float(v)) for v in value) + ']'
    return str(value)


class Proc:
    """One process (python -m module, or the stand-in script), logged to a file."""

    def __init__(self, name: str, cmd: list, log_dir: Path):
        self.name = name
        self.log_path = log_dir / '{}.log'.format(name)
        self._log = open(self.log_path, 'wb')
        self.proc = subprocess.Popen(cmd, stdout=self._log, stderr=subprocess.STDOUT,
                                     env=dict(os.environ, PYTHONUNBUFFERED='1'))

    def log(self) -> str:
        return self.log_path.read_text(errors='replace')

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=20.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._log.close()
        return self.proc.returncode


def node_cmd(name: str, module: str, params: dict, extra: list) -> list:
    cmd = [sys.executable, '-m', module, '--ros-args', '-r', '__node:=' + name] + extra
    for key, value in params.items():
        cmd += ['-p', '{}:={}'.format(key, _value(value))]
    return cmd


# --- the profile table and the bad inputs -------------------------------------------------
def test_profile_table_and_unknown_profile():
    assert VEHICLES == ('sim', 'mavros', 'ardupilot', 'px4')
    with pytest.raises(ValueError, match="unknown vehicle profile 'pixhawk': allowed are sim, "
                                         'mavros, ardupilot, px4'):
        get_profile('pixhawk')
    ap = get_profile('ardupilot')
    assert ap.pose_arguments().ros_arguments() == ['-r', 'pose:=/ap/pose/filtered', '-p',
                                                   'pose_frame_id:=base_link']
    assert get_profile('sim').vehicle_node_names == ('vehicle_sim',)
    assert get_profile('px4').vehicle_node_names == ('setpoint_bridge', 'px4_bridge')
    bridge = get_profile('mavros').vehicle_nodes[0]
    assert '-r' in bridge.ros_arguments() and \
        'setpoint/pose:=/mavros/setpoint_position/local' in bridge.ros_arguments()


def test_setpoint_yaw_modes():
    with pytest.raises(ValueError, match='yaw_mode must be one of fixed, hold, velocity'):
        SetpointYaw('spin')
    assert YAW_MODES == ('fixed', 'hold', 'velocity')
    fixed = SetpointYaw('fixed', 1.0)
    fixed.observe_vehicle_yaw(-2.0)
    assert fixed.target_rad([3.0, 4.0]) == 1.0
    hold = SetpointYaw('hold', 0.3)
    assert hold.target_rad([1.0, 0.0]) == 0.3            # no pose yet
    hold.observe_vehicle_yaw(2.0)
    hold.observe_vehicle_yaw(-1.0)                      # the first pose is held
    assert hold.target_rad([1.0, 0.0]) == pytest.approx(2.0)
    face = SetpointYaw('velocity', 0.0, min_speed_mps=0.5)
    assert face.target_rad([0.0, 0.1]) == 0.0            # too slow, nothing known yet
    assert face.target_rad([-2.0, 0.0]) == pytest.approx(math.pi)
    assert face.target_rad([0.1, 0.1]) == pytest.approx(math.pi)   # hover keeps the last yaw
    assert face.target_rad([0.0, -3.0]) == pytest.approx(-0.5 * math.pi)
    # yaw-rate command: P on the wrapped error, limited; 0 without a vehicle yaw
    assert face.yaw_rate_radps(1.0, 2.0, 0.5) == 0.0
    face.observe_vehicle_yaw(math.pi - 0.1)
    assert face.yaw_rate_radps(-math.pi + 0.1, 1.0, 5.0) == pytest.approx(0.2)
    assert face.yaw_rate_radps(0.0, 10.0, 0.5) == pytest.approx(-0.5)


@pytest.mark.parametrize('module, args, expected', [
    ('uavbc_ros.nodes.setpoint_bridge', ['-p', 'yaw_mode:=spin'],
     'yaw_mode must be one of fixed, hold, velocity'),
    ('uavbc_ros.nodes.setpoint_bridge', ['-p', "pose_frame_id:=''"],
     'pose_frame_id must be a non-empty frame name'),
    ('uavbc_ros.nodes.px4_bridge', ['-p', 'heartbeat_hz:=1.0'],
     'heartbeat_hz must be a finite number > 2'),
])
def test_bad_node_parameters_exit_2_with_one_line(module, args, expected):
    done = subprocess.run([sys.executable, '-m', module, '--ros-args'] + args,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2, done.stdout + done.stderr
    assert expected in done.stderr, done.stderr
    assert 'Traceback' not in done.stdout + done.stderr


# --- each autopilot profile against its stand-in -----------------------------------------
@pytest.fixture
def probe():
    p = Probe('profile_probe')
    yield p
    p.close()


@pytest.mark.parametrize('name', ['mavros', 'ardupilot', 'px4'])
def test_profile_flies_the_plan_and_backscatters(tmp_path, probe, name):
    profile = get_profile(name)
    if name == 'px4':
        pytest.importorskip('px4_msgs.msg', reason='px4_msgs not built: run '
                            'scripts/build_interfaces.py')
    pose_args = profile.pose_arguments()
    procs = []
    try:
        summary_path = tmp_path / 'standin.json'
        procs.append(Proc('standin', [sys.executable, str(STANDIN), '--profile', name,
                                      '--summary', str(summary_path), '--max-speed',
                                      str(VEHICLE_SPEED_MPS)], tmp_path))
        for node in profile.vehicle_nodes:
            procs.append(Proc(node.executable, node_cmd(
                node.executable, node.module, dict(CONFIG), node.ros_arguments()), tmp_path))
        for node_name, module in MODULES.items():
            params = dict(CONFIG, **pose_args.params)
            if node_name == 'planner':
                params['resume.wait_s'] = 0.2
            procs.append(Proc(node_name, node_cmd(node_name, module, params,
                                                  pose_args.ros_arguments()[:2]), tmp_path))
        plans = probe.record('plan', PathMsg, latched_qos(),
                             convert=lambda m: cv.path_to_plan(m))
        schedules = probe.record('schedule', ScheduleMsg, latched_qos(),
                                 convert=cv.schedule_from_msg)
        poses = probe.record(profile.pose_topic, PoseStamped, qos_profile_sensor_data,
                             convert=lambda m: (cv.time_from_msg(m.header.stamp),
                                                m.header.frame_id,
                                                np.array([m.pose.position.x,
                                                          m.pose.position.y,
                                                          m.pose.position.z])))
        delivered = probe.record('delivered_bits', Float64Stamped, stream_qos(),
                                 convert=lambda m: m.data)
        diags = probe.record(DIAGNOSTICS_TOPIC, DiagnosticArray, diagnostics_qos())

        def dead():
            return [p for p in procs if p.proc.poll() is not None]

        def check_alive():
            gone = dead()
            assert not gone, '\n'.join('{} exited {}:\n{}'.format(
                p.name, p.proc.returncode, p.log()[-3000:]) for p in gone)
        assert probe.spin_until(lambda: bool(schedules) or dead(), 180.0), 'no plan'
        check_alive()
        schedule = schedules[-1][1]
        end_s = schedule.start_time_s + (schedule.num_slots + 1) * schedule.slot_s

        def at_end():
            # the vehicle reaches the last waypoint; when depends on machine load (a stalled
            # setpoint chain delays it), so this is waited for, not expected at end_s + 1 s
            after = [xyz for _, (stamp, _, xyz) in poses
                     if stamp - schedule.start_time_s > end_s - schedule.start_time_s]
            return bool(after) and plans and bool(np.linalg.norm(
                after[-1][:2] - plans[-1][1].q_xy_m[-1]) < 0.5)
        probe.spin_until(lambda: (probe.now_s() > end_s + 1.0 and at_end()) or dead(),
                         end_s - probe.now_s() + 120.0)
        check_alive()
    finally:
        codes = {p.name: p.stop() for p in reversed(procs)}
    logs = {p.name: p.log() for p in procs}
    for proc_name, code in codes.items():
        assert code == 0, '{} exited {}:\n{}'.format(proc_name, code, logs[proc_name][-3000:])
        assert 'Traceback' not in logs[proc_name], logs[proc_name]
    assert 'SIMULATED {} stand-in autopilot up'.format(name) in logs['standin']
    summary = json.loads(summary_path.read_text())
    # the stand-in received the setpoints, in the autopilot's frame, and stayed engaged
    assert summary['setpoints'] > 100, summary
    assert summary['wrong_frame'] == 0, summary
    mission_s = end_s - schedule.start_time_s
    # engaged for most of the mission: a bridge that never engages or keeps dropping out
    # fails; 0.75, not 0.9: the stand-in disengages (as the autopilot would) when the
    # setpoint / heartbeat stream of a process stalled by machine load pauses for seconds
    assert summary['offboard_s'] > 0.75 * mission_s, summary
    if name == 'px4':
        assert summary['heartbeats'] > 2.0 * mission_s, summary   # > 2 Hz
    # poses as the autopilot labels them, and the UB follows the plan in force
    frames = {frame for _, (_, frame, _) in poses}
    assert frames == {profile.pose_frame_id}, frames
    plan = plans[-1][1]
    deviations = []
    for _, (stamp, _, xyz) in poses:
        t = stamp - plan.start_time_s
        if 1.0 <= t <= mission_s - 0.5:
            deviations.append(float(np.linalg.norm(
                xyz[:2] - cv.planned_xy_at(plan.q_xy_m, plan.slot_s, t))))
    assert len(deviations) > 100
    # The median, not the tail: a process stalled by machine load delays the setpoint chain
    # for a moment (seen: 95th percentile 2.0 m with the linters running alongside), and the
    # vehicle catches up afterwards; a vehicle that does not follow is metres off throughout.
    assert np.median(deviations) < 0.75, (np.median(deviations), max(deviations))
    after = [xyz for _, (stamp, _, xyz) in poses if stamp - plan.start_time_s > mission_s]
    assert after and np.linalg.norm(after[-1][:2] - plan.q_xy_m[-1]) < 0.5, (
        after[-1:], plan.q_xy_m[-1])
    # the controller backscattered most of the planned bits
    planned = [cv.diagnostic_values(s).get('planned_bits') for _, d in diags
               for s in d.status if s.name.endswith('planner')]
    planned_bits = float([p for p in planned if p is not None][-1])
    assert delivered and delivered[-1][1] > 0.5 * planned_bits, (delivered[-1][1],
                                                                 planned_bits)


def test_every_profile_is_tested_or_is_the_simulation():
    assert set(PROFILES) == {'sim', 'mavros', 'ardupilot', 'px4'}


# --- the launch file, evaluated with stand-ins for the launch API ---------------------------
class _Recorded:
    """Stand-in of a launch / launch_ros class: keeps its arguments."""

    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


class _Config(_Recorded):
    values: dict = {}

    def perform(self, context):
        return self.values[self.args[0]]


def _launch_module(monkeypatch):
    import importlib.util
    import types
    fake = {
        'launch': {'LaunchDescription': _Recorded},
        'launch.actions': {'DeclareLaunchArgument': _Recorded, 'OpaqueFunction': _Recorded},
        'launch.conditions': {'IfCondition': _Recorded},
        'launch.substitutions': {'LaunchConfiguration': _Config,
                                 'PathJoinSubstitution': _Recorded,
                                 'PythonExpression': _Recorded},
        'launch_ros': {},
        'launch_ros.actions': {'Node': _Recorded},
        'launch_ros.parameter_descriptions': {'ParameterValue': _Recorded},
        'launch_ros.substitutions': {'FindPackageShare': _Recorded},
    }
    for name, attrs in fake.items():
        module = types.ModuleType(name)
        for key, value in attrs.items():
            setattr(module, key, value)
        monkeypatch.setitem(sys.modules, name, module)
    spec = importlib.util.spec_from_file_location('uavbc_launch', REPO / 'launch' /
                                                  'uavbc.launch.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _declared(description) -> dict:
    """Return the launch arguments and their defaults (what `ros2 launch` gives unset)."""
    return {a.args[0]: a.kwargs['default_value'] for a in description.args[0]
            if isinstance(a, _Recorded) and a.args and isinstance(a.args[0], str)}


@pytest.mark.parametrize('name', VEHICLES)
def test_launch_file_starts_the_profile_nodes(monkeypatch, name):
    module = _launch_module(monkeypatch)
    description = module.generate_launch_description()
    declared = _declared(description)
    assert declared['vehicle'] == 'sim'
    opaque = next(a for a in description.args[0] if 'function' in a.kwargs)
    _Config.values = dict(declared, vehicle=name)
    nodes = opaque.kwargs['function'](None)
    profile = get_profile(name)
    by_exe = {n.kwargs['executable']: n.kwargs for n in nodes}
    assert set(by_exe) == {'planner', 'backscatter_controller', 'channel_sim'} | set(
        profile.vehicle_node_names)
    for exe in ('planner', 'backscatter_controller', 'channel_sim'):
        assert dict(by_exe[exe]['remappings']) == dict(profile.pose_arguments().remaps)
        assert by_exe[exe]['parameters'][-1] == dict(profile.pose_arguments().params)
    for spec in profile.vehicle_nodes:
        assert dict(by_exe[spec.executable]['remappings']) == dict(spec.remaps)
        assert by_exe[spec.executable]['parameters'][-1] == dict(spec.params)


def test_launch_file_refuses_an_unknown_vehicle(monkeypatch):
    module = _launch_module(monkeypatch)
    description = module.generate_launch_description()
    opaque = next(a for a in description.args[0] if 'function' in a.kwargs)
    _Config.values = dict(_declared(description), vehicle='pixhawk')
    with pytest.raises(RuntimeError, match='vehicle:=pixhawk: unknown vehicle profile '
                                           "'pixhawk': allowed are sim, mavros, ardupilot, px4"):
        opaque.kwargs['function'](None)


# --- uavbc mission --vehicle ----------------------------------------------------------------
UAVBC = Path(sys.executable).parent / 'uavbc'


def test_mission_refuses_an_unknown_vehicle():
    done = subprocess.run([str(UAVBC), 'mission', '--vehicle', 'pixhawk', '--quiet'],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2, done.stdout + done.stderr
    assert "--vehicle: unknown vehicle profile 'pixhawk': allowed are sim, mavros, ardupilot, " \
        'px4' in done.stderr
    assert 'Traceback' not in done.stderr and len(done.stderr.strip().splitlines()) == 1


def test_mission_with_the_ardupilot_profile_and_a_sim_time_stand_in(tmp_path):
    summary = tmp_path / 'summary.json'
    standin = Proc('standin', [sys.executable, str(STANDIN), '--profile', 'ardupilot',
                               '--use-sim-time', '--summary', str(tmp_path / 'standin.json'),
                               '--max-speed', str(VEHICLE_SPEED_MPS)], tmp_path)
    try:
        sets = []
        for key, value in CONFIG.items():
            sets += ['--set', '{}={}'.format(key, value)]
        done = subprocess.run([str(UAVBC), 'mission', '--vehicle', 'ardupilot', '--speed', '2',
                               '--quiet', '--summary-json', str(summary)] + sets,
                              capture_output=True, text=True, timeout=400)
    finally:
        assert standin.stop() == 0, standin.log()
    data = json.loads(summary.read_text())
    assert done.returncode == 0 and data['ok'], done.stdout + done.stderr + json.dumps(data)
    assert set(data['nodes']) == {'planner', 'backscatter_controller', 'channel_sim',
                                  'setpoint_bridge'}
    assert data['delivered_bits'] > 0.5 * data['planned_bits'], data
    standin_summary = json.loads((tmp_path / 'standin.json').read_text())
    assert standin_summary['setpoints'] > 100 and standin_summary['wrong_frame'] == 0
