"""What happened in a recorded mission: extraction from a bag and the summary numbers.

:func:`load_mission` reads the mission topics of one UB namespace (``docs/recording.md``)
into arrays; :func:`summarize` computes the report: planned against delivered bits, energy
buffer minimum and mean, time spent harvesting and backscattering, deviation of the flown
path from the plan, and the number of replans.  Keys and definitions shared with
``uavbc mission --summary-json`` are those of :mod:`uavbc_ros.analysis.vocabulary`.

Time bases: every ``*_t_s`` array of :class:`MissionData` is the bag timestamp (the
recorder's receive time, ROS time) in seconds; pose and plan stamps are the header stamps
(ROS time).  Mission time is ROS time minus the mission start of the schedule
(``start_time``; ``data[0]`` in the legacy Float64MultiArray layout).  The final plan is
the plan whose ``header.stamp`` is the final schedule's plan stamp (bags of the legacy
layout, without plan stamps: the last plan received).

The planned bits use the core model: sum_n tau_n delta_t R_d(q_n, eta_n) (P1:a, Lemma 1) on
the final plan and schedule, which are full-horizon (past slots as flown/planned).
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
import re
from typing import Any

import numpy as np

from .bag import BagError, BagInfo, iter_messages, read_info
from .topics import GLOBAL_TOPIC_SPECS, MISSION_TOPIC_SPECS, MISSION_TOPICS, relative_name
from .vocabulary import deviation_stats, energy_stats, mission_window_s, replans_from_plan_ids
from ..core.config import Config, ConfigError, SCHEMA
from ..core.evaluate import delivered_bits_per_slot
from ..core.model import energy_margin_j, Scenario

#: Custom-data key under which the recorder stores the resolved configuration (JSON).
CONFIG_CUSTOM_KEY = 'uavbc_ros.config'
#: Float64 topics read as time series.
SERIES_TOPICS = ('energy_j', 'delivered_bits', 'harvested_power_w', 'rate_bps',
                 'uplink_rate_bps')
#: Mission topics the rows of the report are computed from; a bag without one of them gets
#: a warning that names it (its rows are n/a).
REPORT_TOPICS = ('plan', 'schedule', 'pose', 'energy_j', 'delivered_bits',
                 'backscatter/command', 'diagnostics')
_NUMBER = re.compile(r'[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?')


@dataclasses.dataclass
class PlanRecord:
    """One ``plan`` message: receive time, pose stamps (N + 1,) and positions (N + 1, 3).

    ``stamp_ns`` is the Path's ``header.stamp`` [ns] (the plan stamp; the mission start in
    bags of the legacy layout).
    """

    t_s: float
    stamps_s: np.ndarray
    xyz_m: np.ndarray
    stamp_ns: int | None = None


@dataclasses.dataclass
class ScheduleRecord:
    """One ``schedule`` message (uavbc_interfaces/Schedule or the legacy array layout).

    ``stamp_ns`` is the plan stamp [ns] (``header.stamp``), None in the legacy layout.
    """

    t_s: float
    start_s: float
    slot_s: float
    plan_id: int
    tau: np.ndarray
    eta: np.ndarray
    stamp_ns: int | None = None

    @property
    def num_slots(self) -> int:
        """N, as ``Schedule.num_slots`` (``tau`` and ``eta`` have N + 1 entries)."""
        return int(self.tau.size) - 1

    @property
    def num_points(self) -> int:
        """N + 1: the entries of ``tau`` and ``eta``."""
        return int(self.tau.size)


@dataclasses.dataclass
class MissionData:
    """The mission topics of one namespace, as arrays."""

    bag: Path
    namespace: str
    info: BagInfo
    plans: list[PlanRecord] = dataclasses.field(default_factory=list)
    schedules: list[ScheduleRecord] = dataclasses.field(default_factory=list)
    pose_t_s: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    pose_stamp_s: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    pose_xyz_m: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 3)))
    series: dict[str, tuple[np.ndarray, np.ndarray]] = dataclasses.field(default_factory=dict)
    #: per series: the ROS time each value refers to (header stamp; the bag time of
    #: unstamped legacy std_msgs/Float64 samples)
    series_stamp_s: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)
    command_t_s: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    command_mode: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    command_eta: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    diagnostics: list[tuple[float, str, str, dict[str, str]]] = dataclasses.field(
        default_factory=list)
    warnings: list[str] = dataclasses.field(default_factory=list)

    @property
    def end_t_s(self) -> float:
        """Bag time of the last recorded message [s]."""
        return (self.info.end_ns - 1) * 1e-9 if self.info.message_count else 0.0

    @property
    def final_schedule(self) -> ScheduleRecord | None:
        """Last schedule received."""
        return self.schedules[-1] if self.schedules else None

    @property
    def final_plan(self) -> PlanRecord | None:
        """Plan of the final schedule (same plan stamp), else the last plan received."""
        sched = self.final_schedule
        if sched is not None and sched.stamp_ns is not None:
            for plan in reversed(self.plans):
                if plan.stamp_ns == sched.stamp_ns:
                    return plan
        return self.plans[-1] if self.plans else None

    @property
    def mission_start_s(self) -> float | None:
        """Mission start (ROS time) from the schedule, else the first plan stamp."""
        if self.schedules:
            return self.schedules[-1].start_s
        if self.plans:
            return float(self.plans[-1].stamps_s[0])
        return None


def find_namespace(info: BagInfo, namespace: str | None) -> str:
    """Return the UB namespace whose mission topics the bag holds ('' for the root).

    With ``namespace`` None the bag must hold the mission topics of exactly one namespace.
    The shared ``/diagnostics`` names no namespace: it is not counted (only when it is the
    one mission topic of the bag does it stand for the root).
    """
    found: dict[str, int] = {}
    for topic in info.topics:
        if topic in GLOBAL_TOPIC_SPECS:
            continue
        for spec in MISSION_TOPICS:
            suffix = '/' + spec.name
            if topic.endswith(suffix):
                ns = topic[:-len(suffix)]
                found[ns] = found.get(ns, 0) + 1
    if not found and any(topic in GLOBAL_TOPIC_SPECS for topic in info.topics):
        found[''] = 1
    if namespace is not None:
        ns = '/' + namespace.strip('/') if namespace.strip('/') else ''
        if ns not in found:
            raise BagError('bag {} has no mission topics in namespace {!r} (namespaces: '
                           '{})'.format(info.path, namespace, _ns_list(found)))
        return ns
    if not found:
        raise BagError('bag {} holds none of the mission topics ({}); topics: {}'.format(
            info.path, ', '.join(s.name for s in MISSION_TOPICS),
            ', '.join(sorted(info.topics)) or 'none'))
    if len(found) > 1:
        raise BagError('bag {} holds mission topics of several namespaces ({}); choose one '
                       'with --namespace'.format(info.path, _ns_list(found)))
    return next(iter(found))


def _ns_list(found: dict[str, int]) -> str:
    return ', '.join(ns or '/' for ns in sorted(found)) or 'none'


def _time_s(stamp: Any) -> float:
    return float(stamp.sec) + float(stamp.nanosec) * 1e-9


#: Plan positions and poses farther than this from the origin horizontally are not
#: interpreted (the range of the ``*_xy_m`` configuration keys) [m].
XY_LIMIT_M = SCHEMA['scenario.start_xy_m'].high
#: Plan altitudes must be in (0, this] (the range of ``scenario.altitude_m``) [m].
ALTITUDE_LIMIT_M = SCHEMA['scenario.altitude_m'].high
#: A schedule's slot length must be in (0, this] (the range of ``scenario.slot_s``) [s].
SLOT_LIMIT_S = SCHEMA['scenario.slot_s'].high


def _stamp_ns(stamp: Any) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _parse_schedule(msg: Any, t_s: float) -> ScheduleRecord:
    if hasattr(msg, 'tau'):
        # uavbc_interfaces/Schedule: labelled fields
        tau = np.asarray(msg.tau, dtype=float).copy()
        eta = np.asarray(msg.eta, dtype=float).copy()
        start_s, slot_s = _time_s(msg.start_time), float(msg.slot_s)
        if tau.size < 1 or tau.size != eta.size:
            raise ValueError('schedule has {} tau and {} eta values, needs N + 1 >= 1 of '
                             'each'.format(tau.size, eta.size))
        if not (np.all(np.isfinite(tau)) and np.all(np.isfinite(eta))
                and math.isfinite(slot_s)):
            raise ValueError('schedule values must be finite')
        plan_id, stamp_ns = int(msg.plan_id), _stamp_ns(msg.header.stamp)
    else:
        # legacy std_msgs/Float64MultiArray: [t0, slot_s, plan_id, tau..., eta...]
        data = np.asarray(msg.data, dtype=float)
        dims = list(msg.layout.dim)
        n1 = int(dims[1].size) if len(dims) == 2 else (data.size - 3) // 2
        offset = int(msg.layout.data_offset) or 3
        if n1 < 1 or data.size != offset + 2 * n1 or not np.all(np.isfinite(data)):
            raise ValueError('schedule with {} values does not match its layout (N + 1 = {})'
                             .format(data.size, n1))
        start_s, slot_s = float(data[0]), float(data[1])
        tau, eta = data[offset:offset + n1].copy(), data[offset + n1:offset + 2 * n1].copy()
        plan_id, stamp_ns = int(round(data[2])), None
    if not 0.0 < slot_s <= SLOT_LIMIT_S:
        raise ValueError('schedule slot_s = {:g} s is outside (0, {:g}] s'.format(
            slot_s, SLOT_LIMIT_S))
    if start_s < 0.0:
        raise ValueError('schedule start t0 = {:g} s is negative'.format(start_s))
    if tau.min() < 0.0 or tau.max() > 1.0:
        raise ValueError('schedule tau outside [0, 1] (min {:g}, max {:g})'.format(
            tau.min(), tau.max()))
    if eta.min() < 0.0 or eta.max() >= 1.0:
        raise ValueError('schedule eta outside [0, 1) (min {:g}, max {:g})'.format(
            eta.min(), eta.max()))
    return ScheduleRecord(t_s=t_s, start_s=start_s, slot_s=slot_s, plan_id=plan_id,
                          tau=tau, eta=eta, stamp_ns=stamp_ns)


def _check_position(xyz: np.ndarray, what: str) -> None:
    """Positions (..., 3) must be finite, within XY_LIMIT_M, altitude within limits."""
    if not np.all(np.isfinite(xyz)):
        raise ValueError('{} positions must be finite'.format(what))
    if np.abs(xyz[..., :2]).max() > XY_LIMIT_M or np.abs(xyz[..., 2]).max() > \
            ALTITUDE_LIMIT_M:
        raise ValueError('{} positions must be within +-{:g} m horizontally and {:g} m '
                         'vertically'.format(what, XY_LIMIT_M, ALTITUDE_LIMIT_M))


def load_mission(bag: str | Path, namespace: str | None = None) -> MissionData:
    """Read the mission topics of one namespace from ``bag``.

    Raises :class:`BagError` when the bag cannot be read, is empty, holds no mission topics,
    or a mission topic has a different message type than the contract's.  Messages that
    cannot be interpreted (a schedule whose data does not match its layout, a command with
    the wrong length) are skipped and listed in ``warnings``.
    """
    bag = Path(bag)
    info = read_info(bag)
    ns = find_namespace(info, namespace)
    wanted: dict[str, str] = {}
    for topic, tinfo in info.topics.items():
        if topic in GLOBAL_TOPIC_SPECS:     # /diagnostics: shared by every namespace
            rel = GLOBAL_TOPIC_SPECS[topic].name
        else:
            rel = relative_name(topic, ns) if ns else topic.lstrip('/')
        spec = MISSION_TOPIC_SPECS.get(rel or '')
        if spec is None:
            continue
        if tinfo.msgtype not in spec.msgtypes:
            raise BagError('bag {}: topic {} has type {}, the mission contract says {}'.format(
                bag, topic, tinfo.msgtype, spec.msgtype))
        wanted[topic] = spec.name
    data = MissionData(bag=bag, namespace=ns, info=info)
    poses: list[tuple[float, float, float, float, float]] = []
    series: dict[str, list[tuple[float, float, float]]] = {name: [] for name in SERIES_TOPICS}
    commands: list[tuple[float, float, float]] = []
    missing = [name for name in REPORT_TOPICS
               if not any(rel == name and info.topics[t].message_count > 0
                          for t, rel in wanted.items())]
    if missing:
        data.warnings.append('bag {} has no messages on the mission topics {} (namespace {}): '
                             'what they report is n/a'.format(bag, ', '.join(missing),
                                                              ns or '/'))
    skipped: dict[str, list] = {}       # topic -> [count, first time, first reason]
    for topic, _msgtype, stamp_ns, msg in iter_messages(bag, wanted):
        rel = wanted[topic]
        t_s = stamp_ns * 1e-9
        try:
            _add_message(data, rel, t_s, msg, poses, series, commands)
        except (ValueError, IndexError, TypeError, OverflowError) as err:
            entry = skipped.setdefault(topic, [0, t_s, str(err)])
            entry[0] += 1
    for topic, (count, first_s, reason) in skipped.items():
        data.warnings.append('{} message{} on {} skipped (first at t = {:.3f} s: {})'.format(
            count, 's' if count > 1 else '', topic, first_s, reason))
    if poses:
        arr = np.asarray(poses, dtype=float)
        data.pose_t_s, data.pose_stamp_s, data.pose_xyz_m = arr[:, 0], arr[:, 1], arr[:, 2:]
    for name, values in series.items():
        if values:
            arr = np.asarray(values, dtype=float)
            data.series[name] = (arr[:, 0], arr[:, 1])
            data.series_stamp_s[name] = arr[:, 2]
    if commands:
        arr = np.asarray(commands, dtype=float)
        data.command_t_s, data.command_mode, data.command_eta = arr[:, 0], arr[:, 1], arr[:, 2]
    return data


def _add_message(data: MissionData, rel: str, t_s: float, msg: Any, poses: list,
                 series: dict, commands: list) -> None:
    if rel == 'plan':
        if len(msg.poses) < 2:
            raise ValueError('plan has {} poses, needs N + 1 >= 2'.format(len(msg.poses)))
        stamps = np.array([_time_s(p.header.stamp) for p in msg.poses])
        xyz = np.array([[p.pose.position.x, p.pose.position.y, p.pose.position.z]
                        for p in msg.poses], dtype=float)
        _check_position(xyz, 'plan')
        if np.any(xyz[:, 2] <= 0.0):
            raise ValueError('plan altitudes must be > 0')
        if np.any(np.diff(stamps) <= 0.0):
            raise ValueError('plan pose stamps must increase')
        data.plans.append(PlanRecord(t_s=t_s, stamps_s=stamps, xyz_m=xyz,
                                     stamp_ns=_stamp_ns(msg.header.stamp)))
    elif rel == 'schedule':
        data.schedules.append(_parse_schedule(msg, t_s))
    elif rel == 'pose':
        p = msg.pose.position
        _check_position(np.array([p.x, p.y, p.z], dtype=float), 'pose')
        poses.append((t_s, _time_s(msg.header.stamp), p.x, p.y, p.z))
    elif rel in series:
        value = float(msg.data)
        if not math.isfinite(value):
            raise ValueError('{} must be finite, got {!r}'.format(rel, value))
        header = getattr(msg, 'header', None)
        series[rel].append((t_s, value, t_s if header is None else _time_s(header.stamp)))
    elif rel == 'backscatter/command' and hasattr(msg, 'mode'):
        # uavbc_interfaces/BackscatterCommand: the ROS time it holds from is its stamp
        commands.append((_time_s(msg.header.stamp), float(msg.mode), float(msg.eta)))
    elif rel == 'backscatter/command':
        values = np.asarray(msg.data, dtype=float)
        if values.size != 3:
            raise ValueError('command has {} values, expected 3'.format(values.size))
        if not np.all(np.isfinite(values)):
            raise ValueError('command values must be finite')
        commands.append((t_s, values[0], values[1]))
    elif rel == 'diagnostics':
        for status in msg.status:
            if not _status_in_namespace(status.name, data.namespace):
                continue    # another UB's node on the shared /diagnostics
            level = status.level
            values = {kv.key: kv.value for kv in status.values}
            data.diagnostics.append((t_s, status.name, str(int(level)), values))


def _status_in_namespace(name: str, namespace: str) -> bool:
    """Return True when status ``name`` (a node's fully qualified name) is in ``namespace``.

    Every status counts for the root namespace, and names that are not absolute always.
    """
    if not namespace or not name.startswith('/'):
        return True
    return name.startswith(namespace.rstrip('/') + '/')


# --- configuration and positions ------------------------------------------------------------
def config_from_bag(info: BagInfo) -> Config | None:
    """Return the configuration the recorder stored in the bag's custom data, if any.

    Raises :class:`BagError` naming the bag when the stored text is not JSON, not a mapping
    of configuration keys, or not a valid configuration (``--config`` / ``--set`` of
    ``uavbc report`` replace it).
    """
    text = info.custom_data.get(CONFIG_CUSTOM_KEY)
    if not text:
        return None
    where = 'bag {}: the stored configuration (custom_data {})'.format(
        info.path, CONFIG_CUSTOM_KEY)
    hint = '; give --config or --set to report with another'
    try:
        flat = json.loads(text)
    except (ValueError, RecursionError):
        raise BagError(where + ' is not valid JSON' + hint) from None
    if not isinstance(flat, dict):
        raise BagError('{} must be a mapping of configuration keys, got {}{}'.format(
            where, type(flat).__name__, hint))
    try:
        return Config.from_flat(flat)
    except ConfigError as err:
        raise BagError('{} is invalid: {}{}'.format(where, err, hint)) from None


def _xy_from_text(text: str) -> np.ndarray | None:
    numbers = _NUMBER.findall(text)
    if len(numbers) != 2:
        return None
    return np.array([float(numbers[0]), float(numbers[1])])


def positions_from_diagnostics(data: MissionData) -> dict[str, np.ndarray]:
    """Source/destination positions published in diagnostics key-values, if any.

    Looks for keys ending in ``source_xy_m`` and ``destination_xy_m`` (e.g.
    ``scenario.source_xy_m``) with a value holding two numbers ('[5.0, 0.0]').
    """
    found: dict[str, np.ndarray] = {}
    for _t, _name, _level, values in data.diagnostics:
        for key, value in values.items():
            for which in ('source', 'destination'):
                if key.endswith(which + '_xy_m'):
                    xy = _xy_from_text(value)
                    if xy is not None:
                        found[which] = xy
    return found


def planner_objective_bits(data: MissionData) -> float | None:
    """Last ``objective_bits`` value in diagnostics, if the planner publishes one."""
    value = None
    for _t, _name, _level, values in data.diagnostics:
        text = values.get('objective_bits')
        if text is not None:
            try:
                value = float(text)
            except ValueError:
                continue
    return value


# --- summary --------------------------------------------------------------------------------
@dataclasses.dataclass
class PlannedCurves:
    """Per-slot planned quantities of the final plan; arrays of shape (N + 1,)."""

    slot_end_s: np.ndarray
    bits_per_slot: np.ndarray
    energy_j: np.ndarray
    initial_energy_j: float = 0.0


def scenario_for(data: MissionData, cfg: Config) -> tuple[Scenario, str]:
    """Scenario of the report: the config, with geometry from the bag where it has it."""
    sc = Scenario.from_config(cfg)
    changes: dict[str, Any] = {}
    positions = positions_from_diagnostics(data)
    source = 'config'
    if 'source' in positions and 'destination' in positions:
        changes['source_xy_m'] = positions['source']
        changes['destination_xy_m'] = positions['destination']
        source = 'diagnostics'
    plan = data.final_plan
    if plan is not None:
        changes['altitude_m'] = float(plan.xyz_m[0, 2])
    sched = data.final_schedule
    if sched is not None:
        changes['slot_s'] = sched.slot_s
        changes['num_slots'] = sched.num_slots
    return sc.replace(**changes), source


def planned_curves(data: MissionData, sc: Scenario) -> PlannedCurves | None:
    """Planned bits and stored energy per slot from the final plan and schedule."""
    plan, sched = data.final_plan, data.final_schedule
    if plan is None or sched is None:
        return None
    if plan.xyz_m.shape[0] != sched.tau.size:
        data.warnings.append('final plan has {} poses but the schedule {} slots; planned '
                             'bits not computed'.format(plan.xyz_m.shape[0], sched.tau.size))
        return None
    q = plan.xyz_m[:, :2]
    bits = delivered_bits_per_slot(sc, q, sched.tau, sched.eta)
    energy = energy_margin_j(sc, q, sched.tau)
    ends = (np.arange(sched.tau.size) + 1.0) * sched.slot_s
    return PlannedCurves(slot_end_s=ends, bits_per_slot=np.asarray(bits, dtype=float),
                         energy_j=np.asarray(energy, dtype=float),
                         initial_energy_j=float(sc.initial_energy_j))


def plan_deviation_m(data: MissionData) -> np.ndarray:
    """Horizontal distance [m] of each pose from the plan interpolated at the pose's stamp.

    Each pose is compared with the latest plan received before it (bag time), linearly
    interpolated between q_n and q_{n+1} at the pose stamp, holding q_N during the final
    hover slot.  Poses before the first plan, before the mission start or after its end
    (t_N + slot_s) are left out, and so is a pose whose stamp came before (lockstep re-sends
    a repeated step's pose): one sample per stamp, as the mission runner counts them.
    """
    out: list[float] = []
    if not data.plans or data.pose_t_s.size == 0:
        return np.zeros(0)
    plan_times = np.array([p.t_s for p in data.plans])
    seen: set[float] = set()
    for t_bag, stamp, xyz in zip(data.pose_t_s, data.pose_stamp_s, data.pose_xyz_m):
        if stamp in seen:
            continue
        seen.add(stamp)
        index = int(np.searchsorted(plan_times, t_bag, side='right')) - 1
        if index < 0:
            continue
        plan = data.plans[index]
        stamps = plan.stamps_s
        slot_s = float(stamps[1] - stamps[0])
        if stamp < stamps[0] or stamp > stamps[-1] + slot_s:
            continue
        ref = np.array([np.interp(stamp, stamps, plan.xyz_m[:, k]) for k in range(3)])
        out.append(float(np.linalg.norm(xyz[:2] - ref[:2])))
    return np.asarray(out)


def command_times_s(data: MissionData) -> tuple[float, float]:
    """Time [s] spent harvesting and backscattering according to ``backscatter/command``.

    Each command holds until the next one; the last holds until the last message of the
    bag.  When a schedule is known the intervals are clipped to the mission window
    [start, start + (N + 1) delta_t] (the controller also publishes commands before the
    start and after the end); time before the first command is not counted.
    """
    if data.command_t_s.size == 0:
        return 0.0, 0.0
    starts = data.command_t_s
    ends = np.append(starts[1:], max(data.end_t_s, starts[-1]))
    sched = data.final_schedule
    if sched is not None:
        window_end = sched.start_s + sched.tau.size * sched.slot_s
        starts = np.clip(starts, sched.start_s, window_end)
        ends = np.clip(ends, sched.start_s, window_end)
    durations = ends - starts
    back = float(np.sum(durations[data.command_mode >= 0.5]))
    harvest = float(np.sum(durations[data.command_mode < 0.5]))
    return harvest, back


def _clean(value: Any) -> Any:
    if isinstance(value, (np.floating, float)):
        value = float(value)
        return value if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.ndarray):
        return [_clean(v) for v in value.tolist()]
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    return value


def summarize(data: MissionData, cfg: Config, config_source: str) -> dict[str, Any]:
    """Compute the report's numbers as a JSON-ready dict (see ``docs/recording.md``)."""
    sc, positions_source = scenario_for(data, cfg)
    curves = planned_curves(data, sc)
    sched = data.final_schedule
    summary: dict[str, Any] = {
        'bag': str(data.bag),
        'namespace': data.namespace or '/',
        'config_source': config_source,
        'positions_source': positions_source,
        'source_xy_m': sc.source_xy_m,
        'destination_xy_m': sc.destination_xy_m,
        'mission_start_s': data.mission_start_s,
        'slot_s': sched.slot_s if sched is not None else None,
        'num_slots': sched.num_slots if sched is not None else None,
        'bag_duration_s': (data.info.end_ns - data.info.start_ns) * 1e-9,
        'message_counts': {t: i.message_count for t, i in sorted(data.info.topics.items())},
    }
    planned = float(np.sum(curves.bits_per_slot)) if curves is not None else None
    delivered = None
    if 'delivered_bits' in data.series:
        delivered = float(data.series['delivered_bits'][1][-1])
    summary['planned_bits'] = planned
    summary['planned_bits_planner'] = planner_objective_bits(data)
    summary['delivered_bits'] = delivered
    summary['delivered_fraction'] = (delivered / planned if planned and delivered is not None
                                     else None)
    window = None if sched is None else mission_window_s(sched.start_s, sched.slot_s,
                                                         sched.num_slots)
    summary['mission_end_s'] = None if window is None else window[1]
    if 'energy_j' in data.series:
        summary.update(energy_stats(data.series_stamp_s['energy_j'],
                                    data.series['energy_j'][1], window))
    else:
        summary.update(energy_stats([], [], window))
    if data.command_t_s.size:
        harvest_s, back_s = command_times_s(data)
        total = harvest_s + back_s
        summary.update(harvest_time_s=harvest_s, backscatter_time_s=back_s,
                       backscatter_fraction=back_s / total if total > 0 else None)
    else:
        summary.update(harvest_time_s=None, backscatter_time_s=None, backscatter_fraction=None)
    summary['command_messages'] = int(data.command_t_s.size)
    if sched is not None:
        summary['planned_harvest_time_s'] = float(np.sum((1.0 - sched.tau) * sched.slot_s))
        summary['planned_backscatter_time_s'] = float(np.sum(sched.tau * sched.slot_s))
    else:
        summary['planned_harvest_time_s'] = summary['planned_backscatter_time_s'] = None
    summary.update(deviation_stats(plan_deviation_m(data)))
    plan_ids = sorted({s.plan_id for s in data.schedules})
    summary['plan_messages'] = len(data.plans)
    summary['schedule_messages'] = len(data.schedules)
    summary['plan_ids'] = plan_ids
    if plan_ids:
        summary['replans'] = replans_from_plan_ids(plan_ids)
        summary['replans_source'] = 'distinct plan_id in schedule'
    else:
        summary['replans'] = max(len(data.plans) - 1, 0) if data.plans else None
        summary['replans_source'] = 'plan messages - 1'
    summary['warnings'] = list(data.warnings)
    return _clean(summary)


#: Rows of the printed table: (label, key, format).
TABLE_ROWS = (
    ('planned bits (model, final plan)', 'planned_bits', '{:,.0f} bit'),
    ('planned bits (planner diagnostics)', 'planned_bits_planner', '{:,.0f} bit'),
    ('delivered bits', 'delivered_bits', '{:,.0f} bit'),
    ('delivered / planned', 'delivered_fraction', '{:.4f}'),
    ('energy min', 'energy_min_j', '{:.4g} J'),
    ('energy mean', 'energy_mean_j', '{:.4g} J'),
    ('time harvesting', 'harvest_time_s', '{:.2f} s'),
    ('time backscattering', 'backscatter_time_s', '{:.2f} s'),
    ('planned harvesting', 'planned_harvest_time_s', '{:.2f} s'),
    ('planned backscattering', 'planned_backscatter_time_s', '{:.2f} s'),
    ('deviation from plan, max', 'deviation_max_m', '{:.3f} m'),
    ('deviation from plan, mean', 'deviation_mean_m', '{:.3f} m'),
    ('replans', 'replans', '{:d}'),
)


def format_table(summary: dict[str, Any]) -> str:
    """Human-readable table of the summary ('n/a' where the bag lacks the topic)."""
    width = max(len(label) for label, _k, _f in TABLE_ROWS)
    lines = ['mission report: {} (namespace {})'.format(summary['bag'], summary['namespace'])]
    for label, key, fmt in TABLE_ROWS:
        value = summary.get(key)
        text = 'n/a' if value is None else fmt.format(value)
        lines.append('  {:<{w}}  {}'.format(label, text, w=width))
    lines.append('  {:<{w}}  {} (positions: {})'.format(
        'model configuration', summary['config_source'], summary['positions_source'],
        w=width))
    for warning in summary.get('warnings', []):
        lines.append('  warning: {}'.format(warning))
    return '\n'.join(lines)
