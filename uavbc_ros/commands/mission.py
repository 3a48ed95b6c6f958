"""``uavbc mission``: fly a whole simulated mission over DDS, faster than real time.

The runner validates the configuration, writes it to a ``ros__parameters`` file, and starts
``planner``, ``backscatter_controller``, ``channel_sim`` and ``vehicle_sim`` (and
``recorder`` with ``--bag``) as separate processes on localhost DDS with a private
``ROS_DOMAIN_ID``, all with ``use_sim_time:=true``.  It publishes ``/clock`` itself
(rclpy, in-process): held at t = 1 s until every node is up and the first plan is latched,
then advancing until the mission ends (schedule start + (N + 1) slot_s) or a node dies.

In lockstep (the default, ``--lockstep``) the simulated nodes (``vehicle_sim``,
``channel_sim``, ``backscatter_controller``, started with ``lockstep:=true``) tick once per
``/clock`` step and report the time they have processed on ``lockstep/ack``; the runner
publishes the next step (``--lockstep-step``, cut at every phase boundary of the schedule) only
when all three have reported the current one, no earlier than ``--speed`` allows
(``--speed max``: as fast as the nodes go).  A node that dies, or does not report within
``--lockstep-timeout`` wall seconds, stops the mission with a message naming it.  The
delivered bits then do not depend on message latency or machine load.  ``--no-lockstep``
runs the free clock of earlier versions: ``--speed`` times real time.

At the end the runner stops every process (SIGINT, then SIGTERM/SIGKILL after timeouts)
and prints a summary computed from what it observed on the topics:

* planned bits (final plan and schedule, evaluated with the core model; also the first
  plan's), delivered bits (last ``delivered_bits``), their gap, and ``as_flown_bits`` (the
  schedule evaluated with the model on the poses actually flown);
* ``energy_j`` in the mission window: minimum, mean, final (energy causality: it must never
  be negative);
* replans (distinct plan_id values minus one; failed replans from the planner's
  diagnostics);
* max/mean horizontal distance of ``pose`` from the plan in force at that ROS time, and the
  largest speed between consecutive poses (against ``scenario.max_speed_mps``);
* wall time, and every node's exit status.

The keys shared with ``uavbc report`` have its names and definitions
(:mod:`uavbc_ros.analysis.vocabulary`); the older names (``min_energy_j``,
``final_energy_j``, ``max_deviation_m``, ``mean_deviation_m``, ``plans_received``) stay as
aliases.

Foreign planners (issue 20 D12): before starting the nodes the runner listens for
``DOMAIN_CHECK_S`` and refuses to start (exit 1, one line) when its ROS domain already has a
uavbc node or a publisher of ``plan`` / ``schedule`` (another mission, a stale planner, a
replay).  A foreign plan during the mission (another publisher of ``plan`` / ``schedule``,
or a schedule of another mission start or with a plan_id that goes back) stops the mission:
every node is stopped, the summary says ``foreign_planner`` and the run fails (exit 1).

Exit status: 0 when every node ran and stopped cleanly, 1 when a node failed (died, exited
non-zero, or had to be killed) or the mission did not complete, 2 on bad input, 3 when the
planner of a fleet (``fleet.size`` > 1, :mod:`.mission_fleet`) found no flyable plan.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from typing import Any

from uavbc_ros.commands.common import (add_config_arguments, config_from_args, emit, fail,
                                       output_path_error, write_output)
from uavbc_ros.core.config import Config, ConfigError, Field, parse_set_options, SCHEMA
from uavbc_ros.core.errors import MissionError  # noqa: F401  (defined there, re-exported)
from uavbc_ros.core.execution import vehicle_profiles
from uavbc_ros.nodes.lockstep import ACK_TOPIC
import yaml

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_USAGE = 2
#: A fleet (fleet.size > 1) whose planner found no flyable plan (as ``uavbc plan``).
EXIT_INFEASIBLE = 3
#: ROS time at which the runner's /clock starts (0 would mean "no clock yet" to the nodes).
SIM_START_S = 1.0
#: Wall time between freezing /clock and sending SIGINT to the nodes [s].
QUIET_BEFORE_STOP_S = 0.5
#: The same in lockstep (every step reported, the final bit count received) [s].
LOCKSTEP_QUIET_S = 0.1
#: The planner's diagnostics period in a mission [s] (default 1 s): the runner starts the
#: clock only after the planner's diagnostics report its plan and schedule matched.
PLANNER_DIAGNOSTICS_PERIOD_S = 0.2
#: Longest wait of one turn of the runner's executor [s] (how soon it sees the stop).
SPIN_TURN_S = 0.1
#: Node executables the mission needs: name -> module (``python -m`` fallback).
MISSION_NODES = {
    'planner': 'uavbc_ros.nodes.planner_node',
    'backscatter_controller': 'uavbc_ros.nodes.backscatter_controller',
    'channel_sim': 'uavbc_ros.nodes.channel_sim',
    'vehicle_sim': 'uavbc_ros.nodes.vehicle_sim',
}
RECORDER = ('recorder', 'uavbc_ros.nodes.recorder_node')
#: Topics whose publishers show that the simulated nodes are up (topic -> node).
READY_PUBLISHERS = {'pose': 'vehicle_sim', 'energy_j': 'backscatter_controller',
                    'harvested_power_w': 'channel_sim', 'schedule': 'planner'}
#: Subscriptions that must be discovered before /clock runs (topic -> nodes).
READY_SUBSCRIPTIONS = {
    'plan': {'vehicle_sim', 'backscatter_controller'},
    'schedule': {'backscatter_controller'},
    'pose': {'planner', 'backscatter_controller', 'channel_sim'},
    'energy_j': {'planner'},
    'backscatter/command': {'channel_sim'},
    'harvested_power_w': {'backscatter_controller'},
    'rate_bps': {'backscatter_controller'},
}
#: With --bag, the recorder must also subscribe to these before /clock runs: it subscribes
#: when it discovers a topic's publisher, and samples sent before that are not recorded
#: (a CI run lost half a mission's backscatter commands that way).
RECORDER_READY_TOPICS = ('plan', 'schedule', 'energy_j', 'delivered_bits',
                         'backscatter/command', 'harvested_power_w', 'rate_bps',
                         'uplink_rate_bps')
#: Wall time the nodes get after everything is matched, before /clock runs [s].
SETTLE_S = 0.5
#: The same with --bag: the recorder's readers are in the graph, but a writer may match
#: them later (discovery is per side; a lost announcement is repaired after about 3 s), and
#: a volatile sample sent before that is not recorded.  A CI run lost the first 5 s of a
#: 10 s mission at --speed 5 with SETTLE_S alone.
BAG_SETTLE_S = 3.0
#: The same for the lockstep topics before the first step [s]: shorter, because a message of
#: a step that finds a reader not yet matched is sent again (the runner re-sends the step
#: every LOCKSTEP_RESEND_S until every node has reported it, and a node answers a repeated
#: step with its messages of that step).
LOCKSTEP_SETTLE_S = 0.1
#: The simulated nodes that take part in lockstep (they report on lockstep/ack).
LOCKSTEP_NODES = ('vehicle_sim', 'channel_sim', 'backscatter_controller', 'planner')
#: The lockstep node that publishes plans, and the lockstep nodes that execute them: after a
#: step in which the planner published a plan, the next step waits until every consumer
#: has reported it (a replan then takes effect at the same step in every run).
LOCKSTEP_PLAN_SOURCE = 'planner'
LOCKSTEP_PLAN_CONSUMERS = ('vehicle_sim', 'backscatter_controller')
#: The planner's lockstep watchdog is solver.time_limit_s plus this [s] (at least
#: --lockstep-timeout): a step in which it solves a replan takes as long as the solve.
PLANNER_STEP_MARGIN_S = 30.0
#: Lockstep nodes whose tick at t needs the other nodes' outputs of t (the channel: the
#: pose and the command of t): the runner publishes the next step before they report t.
LOCKSTEP_TRAILING = ('channel_sim',)
#: The lockstep nodes that may send a clear report (:mod:`uavbc_ros.nodes.lockstep`): the
#: runner does not wait for their ack of a step they cleared in advance.
LOCKSTEP_CLEARING = ('planner',)
#: Default lockstep step of ROS time [s] (vehicle_sim's 20 Hz pose rate); every step is
#: also cut at the phase boundaries of the schedule, so the mode is constant within a step.
LOCKSTEP_STEP_S = 0.05
#: Wall period of re-sending the current step while waiting for the reports [s].
LOCKSTEP_RESEND_S = 0.05
#: Wall time the runner listens on its domain for other uavbc nodes before starting [s].
DOMAIN_CHECK_S = 1.0
#: Wall period of the check for a foreign planner during the mission [s].
FOREIGN_CHECK_S = 0.2
#: Default wall-clock watchdog of one lockstep step [s]: a step normally takes milliseconds;
#: this only has to outlast a stalled machine, not a slow one.
LOCKSTEP_TIMEOUT_S = 30.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``uavbc mission``."""
    add_config_arguments(parser)
    parser.add_argument('--param', dest='params', action='append', default=[],
                        metavar='KEY=VALUE',
                        help='node parameter passed to every node, e.g. --param '
                             'vehicle.wind_mps=[2.0,0.0] or --param replan.deviation_m=1.5 '
                             '(repeatable; see docs/interfaces.md)')
    parser.add_argument('--speed', default='10', metavar='X',
                        help='simulated time runs at most X times faster than real time '
                             '(default 10); "max": as fast as the nodes allow (lockstep only)')
    parser.add_argument('--lockstep', action=argparse.BooleanOptionalAction, default=True,
                        help='advance /clock only when every simulated node has processed '
                             'the previous step (default); --no-lockstep: free-running clock')
    parser.add_argument('--lockstep-step', type=float, default=LOCKSTEP_STEP_S, metavar='S',
                        help='ROS time of one lockstep step; every simulated node ticks once '
                             'per step (default {:g}, also cut at every phase boundary of the '
                             'schedule)'.format(LOCKSTEP_STEP_S))
    parser.add_argument('--lockstep-timeout', type=float, default=LOCKSTEP_TIMEOUT_S,
                        metavar='S',
                        help='wall seconds a simulated node may take to report one lockstep '
                             'step before the mission is stopped (default {:g})'.format(
                                 LOCKSTEP_TIMEOUT_S))
    parser.add_argument('--bag', metavar='DIR',
                        help='also record the mission into a rosbag2 directory DIR (recorder '
                             'node)')
    parser.add_argument('--summary-json', metavar='FILE',
                        help='write the summary as JSON to FILE')
    parser.add_argument('--domain-id', type=int, metavar='N',
                        help='ROS_DOMAIN_ID of the mission (default: $ROS_DOMAIN_ID, else one '
                             'derived from the process id in 100..199)')
    parser.add_argument('--log-dir', metavar='DIR',
                        help='keep the node logs and the generated parameter file in DIR '
                             '(default: a temporary directory, removed after a clean run)')
    parser.add_argument('--clock-hz', type=float, default=200.0, metavar='HZ',
                        help='wall-clock rate of the /clock messages (default 200)')
    parser.add_argument('--startup-timeout', type=float, default=120.0, metavar='S',
                        help='wall seconds allowed for every node to come up (default 120)')
    parser.add_argument('--quiet', action='store_true', help='no progress on stderr')
    parser.add_argument('--vehicle', default='sim', metavar='PROFILE',
                        help='vehicle profile (docs/autopilots.md): sim (default, vehicle_sim) '
                             'or mavros, ardupilot, px4 (their bridge nodes instead of '
                             'vehicle_sim; the autopilot, e.g. SITL, must run on the domain '
                             'and follow /clock)')


@dataclasses.dataclass
class MissionOptions:
    """Validated options of one mission run."""

    speed: float = 10.0   # math.inf: --speed max
    clock_hz: float = 200.0
    lockstep: bool = True
    lockstep_timeout_s: float = LOCKSTEP_TIMEOUT_S
    lockstep_step_s: float = LOCKSTEP_STEP_S
    domain_id: int = 0
    bag_dir: Path | None = None
    summary_json: Path | None = None
    log_dir: Path | None = None
    node_params: dict[str, Any] = dataclasses.field(default_factory=dict)
    startup_timeout_s: float = 120.0
    progress: bool = True
    vehicle: str = 'sim'


def run(args: argparse.Namespace) -> int:
    """Run ``uavbc mission``; returns the exit status."""
    bad_output = output_path_error(files={'--summary-json': args.summary_json},
                                   dirs={'--bag': args.bag, '--log-dir': args.log_dir})
    if bad_output:
        return fail(bad_output)
    try:
        cfg = config_from_args(args)
        options = options_from_args(args)
        runner_class = MissionRunner
        if int(cfg.fleet.size) > 1:     # a fleet: namespaces ub0, ub1, ... (mission_fleet)
            from uavbc_ros.commands.mission_fleet import check_fleet_options, FleetMissionRunner
            check_fleet_options(cfg, options)
            runner_class = FleetMissionRunner
    except ConfigError as err:
        return fail(str(err))
    try:
        runner = runner_class(cfg, options)
    except OSError as err:   # the temporary log directory (a full /tmp)
        return fail('cannot create a log directory: {}'.format(err.strerror or err),
                    EXIT_FAILED)
    try:
        summary = runner.run()
    except MissionError as err:
        runner.remove_own_log_dir()
        return fail(str(err), EXIT_FAILED)
    # Issue 20 D11: on a full disk every output fails alone, with one line; the summary is
    # kept wherever it can be written (the JSON goes to stdout if its file cannot be).
    text = format_summary(summary)
    if summary.get('fleet'):
        from uavbc_ros.commands.mission_fleet import format_fleet_summary
        text += '\n' + format_fleet_summary(summary['fleet'])
    stdout_error = emit(text)
    if options.summary_json is not None:
        text = json.dumps(summary, indent=2, sort_keys=True)
        error = write_output(options.summary_json, text + '\n')
        if error:
            if stdout_error or emit(text):
                return fail('--summary-json: {}; and {}: the summary is lost'.format(
                    error, stdout_error or 'stdout failed too'), EXIT_FAILED)
            return fail('--summary-json: {}; the summary JSON was printed on stdout '
                        'instead'.format(error), EXIT_FAILED)
    if stdout_error:
        return fail('{}; the summary is in --summary-json {}'.format(
            stdout_error, options.summary_json) if options.summary_json is not None
            else stdout_error + ': the summary is lost', EXIT_FAILED)
    if (summary.get('fleet') or {}).get('infeasible'):
        return EXIT_INFEASIBLE      # the fleet planner found no flyable plan
    return EXIT_OK if summary['ok'] else EXIT_FAILED


def options_from_args(args: argparse.Namespace) -> MissionOptions:
    """Check the non-config options; raises ConfigError naming the option."""
    speed = parse_speed(args.speed)
    lockstep = bool(getattr(args, 'lockstep', True))
    if math.isinf(speed) and not lockstep:
        raise ConfigError('--speed max needs lockstep (drop --no-lockstep)')
    lockstep_timeout = float(getattr(args, 'lockstep_timeout', LOCKSTEP_TIMEOUT_S))
    if not (math.isfinite(lockstep_timeout) and 0.0 < lockstep_timeout <= 3600.0):
        raise ConfigError('--lockstep-timeout must be in (0, 3600] s, got {!r}'.format(
            lockstep_timeout))
    lockstep_step = float(getattr(args, 'lockstep_step', LOCKSTEP_STEP_S))
    if not (math.isfinite(lockstep_step) and 1e-3 <= lockstep_step <= 1.0):
        raise ConfigError('--lockstep-step must be in [0.001, 1] s, got {!r}'.format(
            lockstep_step))
    if not (math.isfinite(args.clock_hz) and 1.0 <= args.clock_hz <= 2000.0):
        raise ConfigError('--clock-hz must be in [1, 2000], got {!r}'.format(args.clock_hz))
    if not (math.isfinite(args.startup_timeout) and args.startup_timeout > 0.0):
        raise ConfigError('--startup-timeout must be > 0, got {!r}'.format(
            args.startup_timeout))
    domain = args.domain_id
    if domain is None:
        env = os.environ.get('ROS_DOMAIN_ID', '').strip()
        if env:
            try:
                domain = int(env)
            except ValueError:
                raise ConfigError('ROS_DOMAIN_ID must be an integer, got {!r}'.format(
                    env)) from None
        else:
            domain = 100 + os.getpid() % 100
    if not 0 <= domain <= 232:
        raise ConfigError('--domain-id / ROS_DOMAIN_ID must be in 0..232, got {}'.format(domain))
    bag = Path(args.bag) if args.bag else None
    if bag is not None:
        if bag.exists() and (not bag.is_dir() or any(bag.iterdir())):
            raise ConfigError('--bag {} exists and is not an empty directory'.format(bag))
        if not bag.parent.exists():
            raise ConfigError('--bag {}: directory {} does not exist'.format(bag, bag.parent))
    summary = Path(args.summary_json) if args.summary_json else None
    if summary is not None and not summary.parent.exists():
        raise ConfigError('--summary-json {}: directory {} does not exist'.format(
            summary, summary.parent))
    node_params = parse_node_params(args.params)
    vehicle = getattr(args, 'vehicle', 'sim')
    try:
        vehicle_profiles.get_profile(vehicle)
    except ValueError as err:
        raise ConfigError('--vehicle: {}'.format(err)) from None
    if vehicle != 'sim':
        # an autopilot (or its SITL) does not take part in lockstep: its clock runs free
        if math.isinf(speed):
            raise ConfigError('--speed max needs lockstep, which needs --vehicle sim '
                              '(got --vehicle {})'.format(vehicle))
        lockstep = False
    log_dir = Path(args.log_dir) if args.log_dir else None
    if log_dir is not None:
        try:
            log_dir.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise ConfigError('--log-dir {}: {}'.format(log_dir, err.strerror)) from None
    return MissionOptions(speed=speed, clock_hz=float(args.clock_hz),
                          lockstep=lockstep, lockstep_timeout_s=lockstep_timeout,
                          lockstep_step_s=lockstep_step,
                          domain_id=int(domain), bag_dir=bag, summary_json=summary,
                          log_dir=log_dir,
                          node_params=node_params,
                          startup_timeout_s=float(args.startup_timeout),
                          progress=not args.quiet, vehicle=vehicle)


def parse_speed(text: Any) -> float:
    """``--speed``: a number in (0, 1000] or ``max`` (math.inf); ConfigError otherwise."""
    if isinstance(text, str) and text.strip().lower() == 'max':
        return math.inf
    try:
        speed = float(text)
    except (TypeError, ValueError):
        speed = math.nan
    if not (math.isfinite(speed) and 0.0 < speed <= 1000.0):
        raise ConfigError('--speed must be a number in (0, 1000] or max, got {!r}'.format(
            str(text)[:40]))
    return speed


def parse_node_params(items: list[str]) -> dict[str, Any]:
    """``--param KEY=VALUE`` -> dict; configuration keys belong to ``--set``."""
    params = parse_set_options(items)
    for key, value in params.items():
        if key in SCHEMA:
            raise ConfigError('--param {}: configuration keys are given with --set'.format(key))
        if key == 'use_sim_time':
            raise ConfigError('--param use_sim_time: the runner always uses simulated time')
        if key == 'lockstep':
            raise ConfigError('--param lockstep: set by the runner; use --lockstep / '
                              '--no-lockstep')
        if not key or any(not part.replace('_', 'a').isalnum() for part in key.split('.')):
            raise ConfigError('--param {!r}: not a valid parameter name'.format(key))
        check_node_param(key, value)
        if isinstance(value, list):
            if not value or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                    for v in value):
                raise ConfigError('--param {}: lists must be non-empty lists of numbers, got '
                                  '{!r}'.format(key, value))
            params[key] = [float(v) for v in value]
        elif not isinstance(value, (bool, int, float, str)):
            raise ConfigError('--param {}: unsupported value {!r}'.format(key, value))
    return params


def check_node_param(key: str, value: Any) -> None:
    """Check ``--param KEY=VALUE`` against every node that declares KEY, before any starts.

    Raises ConfigError (one line) for a name no uavbc_ros node has, naming the closest valid
    one, and for a value of the wrong type or out of range for one of those nodes.
    """
    from uavbc_ros.nodes.node_params import check_field_value
    from uavbc_ros.nodes.param_check import (is_standard_parameter, known_parameter_names,
                                             node_parameter_definitions,
                                             unknown_parameter_text)
    if is_standard_parameter(key):
        return
    names = known_parameter_names() - SCHEMA.keys()
    if key not in names:
        raise ConfigError('--param {}: {}'.format(key, unknown_parameter_text(
            key, names, 'no uavbc_ros node has it')))
    if key == 'bag_dir':
        raise ConfigError('--param bag_dir: set by the runner; use --bag')
    for spec in node_parameter_definitions().get(key, []):
        if isinstance(spec, Field):
            try:
                check_field_value(key, spec, value)
            except ConfigError as err:
                raise ConfigError('--param {}'.format(err)) from None
            continue
        default, desc = spec
        ok = type(value) is type(default) or (
            isinstance(default, float) and isinstance(value, int)
            and not isinstance(value, bool))
        for rng in list(desc.floating_point_range) + list(desc.integer_range):
            ok = ok and rng.from_value <= value <= rng.to_value
        if not ok:
            text = desc.additional_constraints or type(default).__name__
            ranges = list(desc.floating_point_range) + list(desc.integer_range)
            if ranges:
                text = 'a {} in [{:g}, {:g}]'.format(type(default).__name__,
                                                     ranges[0].from_value, ranges[0].to_value)
            raise ConfigError('--param {} must be {}, got {!r}'.format(key, text, value))


def speed_scaled_params(speed: float) -> dict[str, float]:
    """Freshness timeouts (ROS time) widened to 0.5 s of wall time at the speed-up.

    At X times real time a node whose clock lags the others by a few wall milliseconds
    sees poses from "the future" or "stale" samples; the planner (``pose.max_age_s``) and the
    controller (``pose_timeout_s``, ``channel_timeout_s``) get max(1 s, 0.5 s * X).
    ``--param`` overrides them.
    """
    timeout_s = max(1.0, 0.5 * speed)
    return {'pose.max_age_s': timeout_s, 'pose_timeout_s': timeout_s,
            'channel_timeout_s': timeout_s}


@dataclasses.dataclass
class NodeProcess:
    """One started node process and its log file."""

    name: str
    proc: subprocess.Popen
    log_path: Path
    stopped_by_runner: bool = False
    killed: bool = False

    def tail(self, lines: int = 15) -> str:
        """Return the last lines of the node's log."""
        try:
            text = self.log_path.read_text(errors='replace')
        except OSError:
            return ''
        return '\n'.join(text.splitlines()[-lines:])


class MissionRunner:
    """Start the node processes, drive /clock, observe the topics, stop, summarise."""

    def __init__(self, cfg: Config, options: MissionOptions):
        self.cfg = cfg
        self.options = options
        self.nodes: list[NodeProcess] = []
        self._own_log_dir = options.log_dir is None
        self.log_dir = options.log_dir or Path(tempfile.mkdtemp(prefix='uavbc_mission_'))

    def remove_own_log_dir(self) -> None:
        """Remove the temporary log directory (not one given with --log-dir)."""
        if self._own_log_dir:
            shutil.rmtree(self.log_dir, ignore_errors=True)

    # --- processes ----------------------------------------------------------------------
    def _write_params(self) -> Path:
        from uavbc_ros.nodes.ros_params import config_to_ros_yaml_dict
        if self.options.lockstep:
            # ROS time stands still while a node works: no latency turns into ROS time, so
            # the freshness timeouts keep their real-time values; every pose is awaited.
            extra = speed_scaled_params(1.0)
            extra['pose_qos'] = 'reliable'
        else:
            extra = speed_scaled_params(self.options.speed)
        extra.update(self.options.node_params)
        extra['use_sim_time'] = True
        extra['lockstep'] = bool(self.options.lockstep)
        data = config_to_ros_yaml_dict(self.cfg, '/**', extra)
        if 'diagnostics_period_s' not in self.options.node_params:
            # the start waits for the planner's diagnostics (its match counts): sooner
            data['/planner'] = {'ros__parameters': {
                'diagnostics_period_s': PLANNER_DIAGNOSTICS_PERIOD_S}}
        path = self.log_dir / 'mission_params.yaml'
        error = write_output(path, yaml.safe_dump(data, sort_keys=False,
                                                  default_flow_style=None))
        if error:
            raise MissionError('parameter file: {}'.format(error))
        return path

    def _env(self) -> dict[str, str]:
        env = dict(os.environ)
        env['ROS_DOMAIN_ID'] = str(self.options.domain_id)
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        env['PYTHONUNBUFFERED'] = '1'
        # the nodes get a SIGTERM from the kernel if this process dies (node_main)
        from uavbc_ros.nodes.node_main import PARENT_PID_ENV
        env[PARENT_PID_ENV] = str(os.getpid())
        return env

    @staticmethod
    def _command(name: str, module: str) -> list[str]:
        exe = Path(sys.executable).parent / name
        if exe.exists() and os.access(exe, os.X_OK):
            return [str(exe)]
        return [sys.executable, '-m', module]

    def _start(self, name: str, module: str, params_file: Path, extra: list[str]) -> None:
        log_path = self.log_dir / '{}.log'.format(name)
        try:
            log = open(log_path, 'wb')  # noqa: SIM115 - handed to the child, closed below
        except OSError as err:
            raise MissionError('cannot create the log {}: {}'.format(
                log_path, err.strerror or err)) from None
        cmd = self._command(name, module) + ['--ros-args', '--params-file', str(params_file)]
        cmd += extra
        try:
            proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT,
                                    stdin=subprocess.DEVNULL, env=self._env(),
                                    start_new_session=True)
        finally:
            log.close()
        self.nodes.append(NodeProcess(name, proc, log_path))

    def _dead(self) -> list[NodeProcess]:
        return [n for n in self.nodes if n.proc.poll() is not None]

    def _stop_all(self, sigint_timeout_s: float = 10.0, term_timeout_s: float = 3.0) -> None:
        # The recorder goes last: each node waits at exit until its reliable samples are
        # acknowledged (node_main), by the recorder too, so the bag gets the last ones.
        first = [n for n in self.nodes if n.name != RECORDER[0]]
        self._stop_nodes(first, sigint_timeout_s, term_timeout_s)
        self._stop_nodes([n for n in self.nodes if n.name == RECORDER[0]], sigint_timeout_s,
                         term_timeout_s)

    @staticmethod
    def _stop_nodes(nodes: list[NodeProcess], sigint_timeout_s: float,
                    term_timeout_s: float) -> None:
        alive = [n for n in nodes if n.proc.poll() is None]
        for node in alive:
            node.stopped_by_runner = True
            _signal(node.proc, signal.SIGCONT)  # a stopped node (never reported) too
            _signal(node.proc, signal.SIGINT)
        _wait_all(alive, sigint_timeout_s)
        alive = [n for n in alive if n.proc.poll() is None]
        for node in alive:
            node.killed = True
            _signal(node.proc, signal.SIGTERM)
        _wait_all(alive, term_timeout_s)
        alive = [n for n in alive if n.proc.poll() is None]
        for node in alive:
            # the node prints the stack of every thread (node_main) into its log first
            _signal(node.proc, signal.SIGUSR1)
        _wait_all(alive, 1.0 if alive else 0.0)
        for node in alive:
            if node.proc.poll() is None:
                _signal(node.proc, signal.SIGKILL)
                node.proc.wait()

    # --- the mission --------------------------------------------------------------------
    # run() is the skeleton of every mission (rclpy context, signals, the observer's spin
    # thread, the clock, start, flight, orderly stop, summary); a fleet overrides the hooks
    # below it (commands/mission_fleet.py), so both share one shutdown order.
    def run(self) -> dict[str, Any]:
        """Run the mission; returns the summary dictionary (``ok`` says if it succeeded)."""
        import rclpy
        from rclpy.context import Context
        from rclpy.signals import SignalHandlerOptions

        wall0 = time.monotonic()
        params_file = self._write_params()
        context = Context()
        # The runner handles SIGINT/SIGTERM/SIGHUP itself (KeyboardInterrupt below) so that
        # it can always stop the node processes; rclpy's handler would swallow the signal.
        # SIGINT is installed explicitly: started in the background from a script it is
        # inherited as ignored, and Python then installs no KeyboardInterrupt handler.
        rclpy.init(context=context, domain_id=self.options.domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        previous = {sig: signal.signal(sig, _raise_interrupt)
                    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
        lockstep = self._lockstep()
        observer = self._first_observer(context)
        executor = _observer_executor(context, lockstep)
        executor.add_node(observer)
        spinning = threading.Event()
        spinning.set()
        spin = threading.Thread(target=_spin, args=(executor, spinning), daemon=True,
                                name='mission-spin')
        spin.start()
        if lockstep:
            # The ack callbacks run on the spin thread: hand the GIL over quickly.
            sys.setswitchinterval(5e-4)
        clock = self._make_clock(observer)
        failure = ''
        self._observer = observer
        self._foreign_checked = -math.inf
        try:
            busy = self._domain_busy(observer)
            if busy:
                raise MissionError(busy)
            failure = self._start_and_fly(context, executor, params_file, observer, clock)
        except KeyboardInterrupt:
            failure = 'interrupted; the nodes were stopped'
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)
            clock.stop()
            observers = self._all_observers(observer)
            for obs in observers:
                obs.freeze()
            # Sim time is frozen now, so the nodes' timers stop publishing; a quiet moment
            # before SIGINT avoids rclpy's race between shutdown and taking a message.  In
            # lockstep nothing of the simulated nodes is in flight once the last step is
            # reported and its bit count is in.
            time.sleep(LOCKSTEP_QUIET_S if lockstep else QUIET_BEFORE_STOP_S)
            self._stop_all()
            spinning.clear()
            spin.join(timeout=5.0)
            executor.shutdown()
            for obs in observers:
                obs.destroy_node()
            rclpy.try_shutdown(context=context)
        summary = self._run_summary(observer)
        summary.update(self._node_report(failure))
        summary['wall_time_s'] = time.monotonic() - wall0
        summary['speed'] = 'max' if math.isinf(self.options.speed) else self.options.speed
        summary['lockstep'] = lockstep
        if lockstep:
            summary.update(clock.flight_stats(wall0))
        summary['domain_id'] = self.options.domain_id
        summary['bag_dir'] = str(self.options.bag_dir) if self.options.bag_dir else None
        self._check_recording(summary)
        summary['ok'] = bool(summary['nodes_ok'] and summary['mission_completed']
                             and not summary['recording_failure'] and self._run_ok())
        if summary['ok'] and self._own_log_dir:
            shutil.rmtree(self.log_dir, ignore_errors=True)
            summary['log_dir'] = None
        else:
            summary['log_dir'] = str(self.log_dir)
        return summary

    # hooks of run(), one UB (the fleet runner overrides them)
    def _lockstep(self) -> bool:
        return bool(self.options.lockstep)

    def _first_observer(self, context):
        """Return the observer that run() spins first (it also publishes /clock)."""
        from uavbc_ros.nodes.mission_observer import MissionObserver
        return MissionObserver(self.cfg, context, lockstep=self.options.lockstep)

    def _all_observers(self, observer) -> list:
        """Return every observer that run() must freeze and destroy."""
        return [observer]

    def _make_clock(self, observer):
        """Return the mission's clock: lockstep steps or the free-running /clock."""
        if not self.options.lockstep:
            return ClockDriver(observer, self.options.speed, self.options.clock_hz)
        # the planner's step may hold a replan, bounded by solver.time_limit_s
        planner_timeout = float(self.cfg.solver.time_limit_s) + PLANNER_STEP_MARGIN_S
        return LockstepClock(observer, set(LOCKSTEP_NODES), self.options.speed,
                             self.options.lockstep_timeout_s, self._dead,
                             self._death_text, trailing=LOCKSTEP_TRAILING,
                             node_timeouts={LOCKSTEP_PLAN_SOURCE: planner_timeout})

    def _start_and_fly(self, context, executor, params_file: Path, observer, clock) -> str:
        """Start the node processes, wait until they are ready, fly; '' or the failure."""
        clock.start()
        for name, module, extra in vehicle_profiles.mission_processes(
                self.options.vehicle, MISSION_NODES):
            self._start(name, module, params_file, extra)
        if self.options.bag_dir is not None:
            self._start(RECORDER[0], RECORDER[1], params_file,
                        ['-p', 'bag_dir:={}'.format(self.options.bag_dir)])
        failure = self._wait_ready(observer, clock)
        if not failure:
            failure = self._fly(observer, clock)
        return failure

    def _run_summary(self, observer) -> dict[str, Any]:
        return observer.summary()

    def _run_ok(self) -> bool:
        """Return whether the rest of the run is ok (a fleet: no UB lost)."""
        return True

    def _check_recording(self, summary: dict[str, Any]) -> None:
        """With --bag: a recording the recorder reported stopped, or one without metadata.

        The mission itself may have flown to its end; the run fails with one line saying
        what the bag holds (issue 20 D11: a full disk).
        """
        bag = self.options.bag_dir
        if bag is None:
            summary['recording_failure'] = None
            return
        if not summary.get('recording_failure') and not (bag / 'metadata.yaml').is_file():
            summary['recording_failure'] = ('the bag {} has no metadata.yaml: run uavbc bag '
                                            'repair {}'.format(bag, bag))
        if summary['recording_failure'] and not summary.get('failure'):
            print('uavbc mission: recording failed: {}'.format(
                ' '.join(str(summary['recording_failure']).split())), file=sys.stderr)

    def _domain_busy(self, observer) -> str:
        """'' when the domain is free for this mission, else the one-line reason."""
        deadline = time.monotonic() + DOMAIN_CHECK_S
        while True:
            busy = observer.domain_busy()
            if busy:
                return ('ROS domain {} is in use: {}; stop it or choose another --domain-id'
                        .format(self.options.domain_id, busy))
            if time.monotonic() >= deadline:
                return ''
            time.sleep(0.05)

    def _foreign(self) -> str:
        """'' or the failure text when another planner is on the domain (throttled)."""
        if time.monotonic() - self._foreign_checked < FOREIGN_CHECK_S:
            return ''
        self._foreign_checked = time.monotonic()
        reason = self._observer.foreign_planner()
        if not reason:
            return ''
        return ('foreign planner on ROS domain {}: {}; the mission was stopped'.format(
            self.options.domain_id, reason))

    def _dead_or_foreign(self) -> str:
        dead = self._dead()
        if dead:
            return self._death_text(dead)
        return self._foreign()

    def _wait_ready(self, observer, clock) -> str:
        """Wait until every node is up and the first plan is latched; '' or the failure."""
        required = {name for name, _, _ in vehicle_profiles.mission_processes(
            self.options.vehicle, MISSION_NODES)}
        required |= {RECORDER[0]} if self.options.bag_dir else set()
        ready_publishers, ready_subscriptions = vehicle_profiles.mission_ready_topics(
            self.options.vehicle, READY_PUBLISHERS, READY_SUBSCRIPTIONS)
        if self.options.bag_dir:
            recorded = RECORDER_READY_TOPICS + (('pose',) if self.options.vehicle == 'sim'
                                                else ())
            for topic in recorded:
                ready_subscriptions.setdefault(topic, set()).add(RECORDER[0])
        deadline = time.monotonic() + self.options.startup_timeout_s
        if self.options.lockstep:
            # Nothing is published before the first /clock: every lockstep message of the
            # first step must find its readers matched.
            failure = self._wait_lockstep_matched(observer, required, deadline)
            if failure:
                return failure
            failure = clock.start_at(SIM_START_S, deadline)
            if failure:
                return failure
        # The planner's own count of matched plan/schedule subscriptions: vehicle,
        # controller and this observer (+ recorder) must have the latched plan before
        # the clock runs, or the vehicle starts late and cannot catch up at V_max.
        extra = 1 if self.options.bag_dir else 0
        want_matches = (3 + extra, 2 + extra)
        ready_since = None
        while time.monotonic() < deadline:
            failure = self._dead_or_foreign()
            if failure:
                return failure
            up = (required <= observer.node_names() and observer.has_schedule()
                  and all(observer.count_publishers(t) >= 1 for t in ready_publishers)
                  and all(nodes <= observer.subscriber_nodes(t)
                          for t, nodes in ready_subscriptions.items())
                  and all(got >= want for got, want in zip(observer.planner_matches(),
                                                           want_matches)))
            if up:
                ready_since = ready_since or time.monotonic()
                if time.monotonic() - ready_since >= (BAG_SETTLE_S if self.options.bag_dir
                                                      else SETTLE_S):
                    return ''
            else:
                ready_since = None
            time.sleep(0.05)
            clock.keep_alive()
        missing = sorted(required - observer.node_names())
        return 'nodes not ready within {:g} s (missing: {}; plan latched: {})'.format(
            self.options.startup_timeout_s, ', '.join(missing) or 'none',
            'yes' if observer.has_schedule() else 'no')

    def _wait_lockstep_matched(self, observer, required: set[str], deadline: float) -> str:
        """Lockstep: wait until the step topics are matched, before any /clock."""
        ready_since = None
        while time.monotonic() < deadline:
            failure = self._dead_or_foreign()
            if failure:
                return failure
            up = (required <= observer.node_names()
                  and all(observer.count_publishers(t) >= 1 for t in READY_PUBLISHERS)
                  and all(nodes <= observer.subscriber_nodes(t)
                          for t, nodes in READY_SUBSCRIPTIONS.items())
                  and set(LOCKSTEP_NODES) <= observer.subscriber_nodes('/clock')
                  and observer.count_publishers(ACK_TOPIC) >= len(LOCKSTEP_NODES))
            if up:
                ready_since = ready_since or time.monotonic()
                if time.monotonic() - ready_since >= LOCKSTEP_SETTLE_S:
                    return ''
            else:
                ready_since = None
            time.sleep(0.02)
        missing = sorted(required - observer.node_names())
        return 'nodes not ready within {:g} s (missing: {}; lockstep topics matched: no)'.format(
            self.options.startup_timeout_s, ', '.join(missing) or 'none')

    def _fly_lockstep(self, observer, clock: 'LockstepClock') -> str:
        """Lockstep: step /clock until the mission end; '' or the failure."""
        from uavbc_ros.core.execution.stamped import lockstep_next_s, phase_boundaries_s
        end_s = observer.mission_end_s()
        stop_s = end_s + 2.0 * self.cfg.scenario.slot_s
        progress = Progress(self.options.progress, end_s - observer.mission_start_s())
        clock.run()
        sched, boundaries = None, None
        last_print = 0.0
        while clock.now_s() < stop_s - 1e-9:
            latest = observer.latest_schedule()
            if latest is not sched:
                sched = latest
                boundaries = phase_boundaries_s(sched.start_time_s, sched.slot_s, sched.tau)
            failure = clock.advance(min(lockstep_next_s(
                clock.now_s(), self.options.lockstep_step_s, boundaries), stop_s)) \
                or self._foreign()
            if failure:
                progress.done()
                return failure
            if time.monotonic() - last_print > 0.5:
                last_print = time.monotonic()
                progress.show(clock.now_s() - observer.mission_start_s())
        failure = clock.finish()
        if not failure:
            failure = self._wait_final_count(observer, clock.now_s())
        progress.show(end_s - observer.mission_start_s())
        progress.done()
        if failure:
            return failure
        observer.mark_completed()
        return ''

    def _wait_final_count(self, observer, t_s: float) -> str:
        """Lockstep: wait until the observer has the bit count stamped at the last step."""
        deadline = time.monotonic() + self.options.lockstep_timeout_s
        while observer.delivered_stamp_s() < t_s - 1e-9:
            dead = self._dead()
            if dead:
                return self._death_text(dead)
            if time.monotonic() > deadline:
                return ('lockstep: no delivered_bits stamped {:.3f} s within {:g} s '
                        '(--lockstep-timeout)'.format(t_s, self.options.lockstep_timeout_s))
            time.sleep(0.002)
        return ''

    def _fly(self, observer, clock: 'ClockDriver') -> str:
        """Advance /clock until the mission end; '' or the failure."""
        if self.options.lockstep:
            return self._fly_lockstep(observer, clock)
        end_s = observer.mission_end_s()
        slot_s = self.cfg.scenario.slot_s
        stop_s = end_s + 2.0 * slot_s  # let the controller account for the last slot
        clock.run()
        sim_span = stop_s - clock.now_s()
        watchdog = time.monotonic() + 3.0 * sim_span / self.options.speed + 60.0
        last_print = 0.0
        progress = Progress(self.options.progress, end_s - observer.mission_start_s())
        while True:
            failure = self._dead_or_foreign()
            if failure:
                progress.done()
                return failure
            now = clock.now_s()
            if time.monotonic() - last_print > 0.5:
                last_print = time.monotonic()
                progress.show(now - observer.mission_start_s())
            if now >= stop_s:
                progress.show(end_s - observer.mission_start_s())
                progress.done()
                observer.mark_completed()
                return ''
            if time.monotonic() > watchdog:
                progress.done()
                return 'mission did not finish within the wall-clock watchdog'
            time.sleep(0.02)

    def _death_text(self, dead: list[NodeProcess]) -> str:
        parts = []
        for node in dead:
            parts.append('node {} exited with status {} (log {}):\n{}'.format(
                node.name, node.proc.returncode, node.log_path, node.tail()))
        return '\n'.join(parts)

    def _node_report(self, failure: str) -> dict[str, Any]:
        nodes = {}
        ok = not failure
        for node in self.nodes:
            rc = node.proc.returncode
            clean = node.stopped_by_runner and not node.killed and rc in (0, -signal.SIGINT)
            nodes[node.name] = {'exit_code': rc, 'ok': bool(clean),
                                'log': str(node.log_path)}
            ok &= clean
        if failure:
            print('uavbc mission: ' + failure, file=sys.stderr)
        for name, info in nodes.items():
            if not info['ok'] and not failure:
                proc = next(n for n in self.nodes if n.name == name)
                print('uavbc mission: node {} did not stop cleanly (status {}); log tail:\n{}'
                      .format(name, info['exit_code'], proc.tail(40 if proc.killed else 15)),
                      file=sys.stderr)
        return {'nodes_ok': bool(ok), 'nodes': nodes, 'failure': failure}


class ClockDriver:
    """Publishes /clock from a thread: held at SIM_START_S, then ``speed`` x real time."""

    def __init__(self, observer, speed: float, rate_hz: float):
        self._observer = observer
        self._speed = speed
        self._period_s = 1.0 / rate_hz
        self._lock = threading.Lock()
        self._base_sim_s = SIM_START_S
        self._base_wall_s: float | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True, name='mission-clock')

    def start(self) -> None:
        """Start publishing (time held at SIM_START_S)."""
        self._thread.start()

    def keep_alive(self) -> None:
        """Nothing to do: the thread publishes all the time."""

    def run(self) -> None:
        """Let time advance from now on."""
        with self._lock:
            self._base_wall_s = time.monotonic()

    def now_s(self) -> float:
        """Return the current simulated time [s]."""
        with self._lock:
            if self._base_wall_s is None:
                return self._base_sim_s
            return self._base_sim_s + self._speed * (time.monotonic() - self._base_wall_s)

    def stop(self) -> None:
        """Stop the thread; time stays where it is."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)

    def _loop(self) -> None:
        while not self._stop.is_set():
            self._observer.publish_clock(self.now_s())
            self._stop.wait(self._period_s)


class LockstepClock:
    """/clock in lockstep: the next step only when every lockstep node reported this one.

    ``advance(t)`` waits until the wall time the speed allows, publishes t, and waits for
    the reports of every node of ``nodes`` (re-sending t every LOCKSTEP_RESEND_S), checking
    the processes all the while: a dead node, or none of its reports within ``timeout_s``
    wall seconds, ends the wait with the failure text.
    """

    def __init__(self, observer, nodes: set[str], speed: float, timeout_s: float, dead,
                 death_text, trailing: tuple[str, ...] = (),
                 node_timeouts: dict[str, float] | None = None):
        self._observer = observer
        # longer watchdogs of single nodes (the planner: a replan solve holds its step)
        self._node_timeouts = dict(node_timeouts or {})
        self._nodes = set(nodes)
        self._trailing = tuple(name for name in trailing if name in self._nodes)
        self._speed = speed
        self._timeout_s = timeout_s
        self._dead = dead
        self._death_text = death_text
        self._now_s = SIM_START_S
        self._published = False
        self._base: tuple[float, float] | None = None
        self._last_send = 0.0
        self._finished_wall: float | None = None
        self.steps = 0
        self._steps_at_run = 0

    def start(self) -> None:
        """Nothing is published before :meth:`start_at`."""

    def stop(self) -> None:
        """Time stays where it is (nothing to stop: no thread)."""

    def now_s(self) -> float:
        """Return the current step [s]."""
        return self._now_s

    def keep_alive(self) -> None:
        """Re-send the current step (a lost /clock message must not stall a node)."""
        if self._published and time.monotonic() - self._last_send >= LOCKSTEP_RESEND_S:
            self._send()

    def _send(self) -> None:
        self._last_send = time.monotonic()
        self._observer.publish_clock(self._now_s)

    def start_at(self, t_s: float, deadline: float) -> str:
        """Publish the first step and wait for its reports until ``deadline``."""
        return self._step(t_s, None, max(deadline - time.monotonic(), 0.0))

    def run(self) -> None:
        """Pace the following steps at ``speed`` from now on."""
        self._base = (time.monotonic(), self._now_s)
        self._steps_at_run = self.steps

    def flight_stats(self, wall0: float) -> dict[str, Any]:
        """Return the steps since :meth:`run` and their wall times (for the summary).

        ``startup_wall_s``: from ``wall0`` (the runner's start) to :meth:`run`;
        ``flight_wall_s``: from :meth:`run` to the end of :meth:`finish` (or now).
        """
        if self._base is None:
            return {'lockstep_steps': self.steps, 'lockstep_step_wall_ms': None,
                    'startup_wall_s': None, 'flight_wall_s': None}
        steps = self.steps - self._steps_at_run
        end = self._finished_wall if self._finished_wall is not None else time.monotonic()
        wall = end - self._base[0]
        return {'lockstep_steps': steps,
                'lockstep_step_wall_ms': 1e3 * wall / steps if steps else None,
                'startup_wall_s': self._base[0] - wall0, 'flight_wall_s': wall}

    def advance(self, t_s: float) -> str:
        """Publish step ``t_s`` and wait for its reports (pipelined); '' or the failure.

        The nodes of ``trailing`` need only have reported the previous step: their tick at
        t_s waits for the other nodes' outputs of t_s, and the next step is published while
        they work (:meth:`finish` waits for everybody).
        """
        if self._base is not None and math.isfinite(self._speed):
            due = self._base[0] + (t_s - self._base[1]) / self._speed
            pause = due - time.monotonic()
            if pause > 0.0:
                time.sleep(pause)
        prev_s = self._now_s if self._published else None
        required = {name: t_s for name in self._nodes}
        cleared = None
        if prev_s is not None:
            required.update({name: prev_s for name in self._trailing})
            cleared = {name: prev_s for name in LOCKSTEP_CLEARING if name in self._nodes}
        return self._step(t_s, required, self._timeout_s, cleared)

    def finish(self) -> str:
        """Wait until every node has reported the current step; '' or the failure."""
        failure = self._wait({name: self._now_s for name in self._nodes}, self._timeout_s)
        self._finished_wall = time.monotonic()
        return failure

    def _step(self, t_s: float, required: dict[str, float] | None, timeout_s: float,
              cleared: dict[str, float] | None = None) -> str:
        self._now_s = t_s
        self._published = True
        self._send()
        self.steps += 1
        return self._wait(required or {name: t_s for name in self._nodes}, timeout_s, cleared)

    def _wait(self, required: dict[str, float], timeout_s: float,
              cleared: dict[str, float] | None = None) -> str:
        waited_from = time.monotonic()
        while True:
            missing = self._observer.wait_acks_until(required, LOCKSTEP_RESEND_S, cleared)
            plans = set()
            if not missing and LOCKSTEP_PLAN_SOURCE in required:
                plans = self._observer.wait_plans(
                    LOCKSTEP_PLAN_SOURCE, self._nodes & set(LOCKSTEP_PLAN_CONSUMERS),
                    LOCKSTEP_RESEND_S)
            if not missing and not plans:
                return ''
            dead = self._dead()
            if dead:
                return self._death_text(dead)
            if plans and time.monotonic() - waited_from > timeout_s:
                return ('lockstep: node {} did not report the plan stamped {:.9f} s within '
                        '{:g} s (--lockstep-timeout); the mission was stopped'.format(
                            ', '.join(sorted(plans)), 1e-9 * self._observer.plan_reports()[
                                LOCKSTEP_PLAN_SOURCE], timeout_s))
            waited = time.monotonic() - waited_from
            if waited > timeout_s and any(
                    waited > max(timeout_s, self._node_timeouts.get(name, 0.0))
                    for name in missing):
                # the node furthest behind (the others may be waiting for its output)
                acks = self._observer.acks()
                behind = min(acks.get(name, -math.inf) for name in missing)
                names = sorted(name for name in missing
                               if acks.get(name, -math.inf) <= behind + 1e-9)
                return ('lockstep: node {} did not report ROS time {:.3f} s within {:g} s '
                        '(--lockstep-timeout); the mission was stopped'.format(
                            ', '.join(names), min(required[name] for name in names),
                            timeout_s))
            self._send()


class Progress:
    """'mission: sim 12.3 / 100.5 s' on stderr (carriage return on a terminal)."""

    def __init__(self, enabled: bool, total_s: float):
        self._enabled = enabled
        self._total_s = total_s
        self._tty = sys.stderr.isatty()
        self._last_decile = -1

    def show(self, t_s: float) -> None:
        """Report mission time ``t_s``."""
        if not self._enabled:
            return
        t_s = min(max(t_s, 0.0), self._total_s)
        text = 'mission: sim {:.1f} / {:.1f} s'.format(t_s, self._total_s)
        if self._tty:
            sys.stderr.write('\r' + text)
            sys.stderr.flush()
            return
        decile = int(10 * t_s / self._total_s) if self._total_s > 0 else 10
        if decile > self._last_decile:
            self._last_decile = decile
            print(text, file=sys.stderr, flush=True)

    def done(self) -> None:
        """End the progress line."""
        if self._enabled and self._tty:
            sys.stderr.write('\n')
            sys.stderr.flush()


def format_summary(summary: dict[str, Any]) -> str:
    """Human-readable summary lines."""
    def num(key: str, fmt: str = '{:.6g}') -> str:
        value = summary.get(key)
        return fmt.format(value) if isinstance(value, (int, float)) and value is not None \
            else 'n/a'
    lines = [
        'mission {} ({} slots of {:g} s, speed {}{}, wall {:.1f} s)'.format(
            'completed' if summary['ok'] else 'FAILED', summary.get('num_slots'),
            summary.get('slot_s', 0.0), _speed_text(summary.get('speed')),
            ', lockstep' if summary.get('lockstep') else '', summary.get('wall_time_s', 0.0)),
        '  planned bits      {} (first plan {})'.format(num('planned_bits'),
                                                        num('initial_planned_bits')),
        '  delivered bits    {} (gap {} bit, {} %)'.format(
            num('delivered_bits'), num('gap_bits'), num('gap_percent', '{:.3g}')),
        '  as flown bits     {} (delivered - as flown: {} %)'.format(
            num('as_flown_bits'), num('as_flown_gap_percent', '{:.3g}')),
        '  minimum energy    {} J (energy never negative: {})'.format(
            num('energy_min_j'), summary.get('energy_never_negative')),
        '  replans           {} (failed {})'.format(summary.get('replans'),
                                                    summary.get('failed_replans')),
        '  plan deviation    max {} m, mean {} m'.format(num('deviation_max_m', '{:.3g}'),
                                                         num('deviation_mean_m', '{:.3g}')),
        '  max speed         {} m/s (limit {:g} m/s)'.format(num('max_speed_mps', '{:.4g}'),
                                                             summary.get('speed_limit_mps')),
        '  plan accel        max {} m/s^2 (limit {})'.format(
            num('plan_max_accel_mps2', '{:.4g}'),
            '{:g} m/s^2'.format(summary['accel_limit_mps2'])
            if summary.get('accel_limit_mps2') else 'none'),
        '  nodes             {}'.format(', '.join(
            '{} {}'.format(name, 'ok' if info['ok'] else 'FAILED (status {})'.format(
                info['exit_code'])) for name, info in summary.get('nodes', {}).items())),
    ]
    if summary.get('recording_failure'):
        lines.append('  recording         FAILED: {}'.format(summary['recording_failure']))
    if summary.get('foreign_planner'):
        lines.append('  foreign planner   {}'.format(summary['foreign_planner']))
    if summary.get('log_dir'):
        lines.append('  logs              {}'.format(summary['log_dir']))
    return '\n'.join(lines)


def _speed_text(speed: Any) -> str:
    return 'max' if speed == 'max' else 'x{:g}'.format(speed or 0.0)


def _raise_interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def _signal(proc: subprocess.Popen, sig: int) -> None:
    try:
        proc.send_signal(sig)
    except ProcessLookupError:
        pass


def _wait_all(nodes: list[NodeProcess], timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    for node in nodes:
        try:
            node.proc.wait(timeout=max(deadline - time.monotonic(), 0.0))
        except subprocess.TimeoutExpired:
            pass


def _observer_executor(context, lockstep: bool):
    """Create the runner's executor: in lockstep rclpy's EventsExecutor (as the nodes).

    The acks of every step arrive here; the C++ EventsExecutor dispatches them without a
    Python wait set per message (``UAVBC_LOCKSTEP_EXECUTOR=single``: SingleThreadedExecutor).
    """
    from rclpy.executors import SingleThreadedExecutor
    from uavbc_ros.nodes.node_main import LOCKSTEP_EXECUTOR_ENV
    if lockstep and os.environ.get(LOCKSTEP_EXECUTOR_ENV, 'events').strip().lower() != 'single':
        try:
            from rclpy.experimental import EventsExecutor
        except ImportError:
            pass
        else:
            return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


def _spin(executor, running: threading.Event) -> None:
    """Spin ``executor`` in short turns while ``running`` is set."""
    from rclpy.executors import ExternalShutdownException
    try:
        while running.is_set():
            executor.spin_once(timeout_sec=SPIN_TURN_S)
    except ExternalShutdownException:
        pass
