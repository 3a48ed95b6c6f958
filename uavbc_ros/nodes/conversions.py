"""Message conversions of the uavbc_ros topic contract (no ROS runtime needed).

Pure functions between numpy arrays / small dataclasses and the standard messages of the
topics in ``docs/interfaces.md``.  Only message packages are imported, so everything here
is testable without ``rclpy.init()``.  Every ``*_from_msg`` function validates its input and
raises :class:`ValueError` with the reason (lengths, NaN, ranges, layout), so nodes can
reject bad messages with a logged reason instead of crashing.

Slot/time convention (``docs/model.md``): N = T / delta_t; the UB is at q_n at mission time
n delta_t; slot n spans [n delta_t, (n + 1) delta_t); slot N is a final hover at q_F, so the
mission lasts T + delta_t.  Within slot n the UB harvests for (1 - tau_n) delta_t, then
backscatters with coefficient eta_n for tau_n delta_t.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Mapping, Sequence

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
import numpy as np
from std_msgs.msg import Float64, Float64MultiArray, Header, MultiArrayDimension
from uavbc_interfaces.msg import BackscatterCommand, Float64Stamped
from uavbc_interfaces.msg import Schedule as ScheduleMsg

# The one Schedule / Mode / Command family lives in the core; imported here so that
# ``conversions.Schedule`` etc. keep working.
from ..core.execution.executor_schedule import Command, Mode, Schedule, slot_index_at  # noqa: F401
from ..core.execution.stamped import StampedSample

#: Layout constants of the legacy Float64MultiArray ``schedule`` (see docs/interfaces.md).
SCHEDULE_HEADER_LEN = 3
SCHEDULE_DIM_LABELS = ('tau_eta', 'slot')
#: Layout constants of the ``backscatter/command`` topic.
COMMAND_DIM_LABEL = 'mode_eta_slot'
#: Default frame of every pose and path.
DEFAULT_FRAME_ID = 'map'


# --- time -------------------------------------------------------------------------------
def time_to_msg(t_s: float) -> Time:
    """ROS time in seconds (float) -> builtin_interfaces/Time; negative times are rejected."""
    if not math.isfinite(t_s) or t_s < 0.0:
        raise ValueError('time must be a finite number >= 0 s, got {!r}'.format(t_s))
    total_ns = int(round(t_s * 1e9))
    return Time(sec=total_ns // 1_000_000_000, nanosec=total_ns % 1_000_000_000)


def time_from_msg(msg: Time) -> float:
    """builtin_interfaces/Time -> seconds (float)."""
    return float(msg.sec) + float(msg.nanosec) * 1e-9


def time_to_msg_ns(t_ns: int) -> Time:
    """ROS time in integer nanoseconds -> builtin_interfaces/Time (exact); >= 0 only."""
    t_ns = int(t_ns)
    if t_ns < 0:
        raise ValueError('time must be >= 0 ns, got {}'.format(t_ns))
    return Time(sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)


def time_ns_from_msg(msg: Time) -> int:
    """builtin_interfaces/Time -> integer nanoseconds (exact, for pairing by stamp)."""
    return int(msg.sec) * 1_000_000_000 + int(msg.nanosec)


# --- plan <-> nav_msgs/Path -------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class PathPlan:
    """Trajectory part of a plan as carried by the ``plan`` topic.

    ``q_xy_m`` has shape (N + 1, 2); pose n is stamped ``start_time_s + n * slot_s``.
    ``stamp_ns`` is the Path's ``header.stamp`` in ns: the plan stamp, equal to the stamp of
    the schedule of the same plan (in bags of the legacy layout it is the mission start).
    """

    q_xy_m: np.ndarray
    altitude_m: float
    start_time_s: float
    slot_s: float
    frame_id: str = DEFAULT_FRAME_ID
    stamp_ns: int | None = None

    @property
    def num_slots(self) -> int:
        """N = T / delta_t, as ``Scenario.num_slots`` (the path has N + 1 poses)."""
        return int(self.q_xy_m.shape[0]) - 1

    @property
    def num_points(self) -> int:
        """N + 1: the poses q_0..q_N of the path."""
        return int(self.q_xy_m.shape[0])


def plan_to_path(q_xy_m: np.ndarray, altitude_m: float, start_time_s: float, slot_s: float,
                 frame_id: str = DEFAULT_FRAME_ID, stamp_ns: int | None = None) -> Path:
    """Plan positions q_0..q_N -> nav_msgs/Path at z = altitude, pose n at start + n slot_s.

    The path header is stamped with the plan stamp ``stamp_ns`` (the schedule of the same
    plan carries the same stamp), or with the mission start when None.  Orientation is
    identity (the model has no heading).
    """
    q = _check_xy_array(q_xy_m, 'q_xy_m')
    _check_positive(slot_s, 'slot_s')
    _check_finite(altitude_m, 'altitude_m')
    msg = Path()
    msg.header.frame_id = frame_id
    msg.header.stamp = (time_to_msg(start_time_s) if stamp_ns is None
                        else time_to_msg_ns(stamp_ns))
    poses = []
    for n, (x, y) in enumerate(q):
        pose = PoseStamped()
        pose.header.frame_id = frame_id
        pose.header.stamp = time_to_msg(start_time_s + n * slot_s)
        pose.pose.position.x = float(x)
        pose.pose.position.y = float(y)
        pose.pose.position.z = float(altitude_m)
        pose.pose.orientation.w = 1.0
        poses.append(pose)
    msg.poses = poses
    return msg


def path_to_plan(msg: Path, expected_frame: str | None = DEFAULT_FRAME_ID,
                 stamp_tol_s: float = 1e-6) -> PathPlan:
    """nav_msgs/Path of the ``plan`` topic -> :class:`PathPlan`, validated.

    Checks: at least 2 poses, frame (header and poses) equal to ``expected_frame`` unless
    None, finite coordinates, one altitude, stamps equally spaced by slot_s > 0.
    """
    frame = msg.header.frame_id
    if expected_frame is not None and frame != expected_frame:
        raise ValueError('plan frame must be {!r}, got {!r}'.format(expected_frame, frame))
    if len(msg.poses) < 2:
        raise ValueError('plan must have N + 1 >= 2 poses, got {}'.format(len(msg.poses)))
    for pose in msg.poses:
        if pose.header.frame_id not in ('', frame):
            raise ValueError('plan pose frame {!r} differs from the path frame {!r}'.format(
                pose.header.frame_id, frame))
    xyz = np.array([[p.pose.position.x, p.pose.position.y, p.pose.position.z]
                    for p in msg.poses], dtype=float)
    stamps = np.array([time_from_msg(p.header.stamp) for p in msg.poses])
    return plan_from_arrays(frame, xyz, stamps, stamp_tol_s,
                            stamp_ns=time_ns_from_msg(msg.header.stamp))


def plan_from_arrays(frame: str, xyz: np.ndarray, stamps: np.ndarray,
                     stamp_tol_s: float = 1e-6, stamp_ns: int | None = None) -> PathPlan:
    """Path frame, (N + 1, 3) positions and N + 1 stamps [s] -> :class:`PathPlan`, validated.

    The array checks of :func:`path_to_plan` (finite coordinates, stamps equally spaced by
    slot_s > 0, one altitude); the frame checks are the caller's.  ``stamp_ns`` is the
    Path's ``header.stamp`` (the plan stamp).
    """
    if not np.all(np.isfinite(xyz)):
        raise ValueError('plan positions must be finite')
    steps = np.diff(stamps)
    slot_s = float(steps[0])
    if slot_s <= 0.0 or np.max(np.abs(steps - slot_s)) > stamp_tol_s + 1e-9 * stamps[-1]:
        raise ValueError('plan pose stamps must be equally spaced by slot_s > 0')
    if np.ptp(xyz[:, 2]) > 1e-6:
        raise ValueError('plan poses must share one altitude')
    return PathPlan(q_xy_m=xyz[:, :2].copy(), altitude_m=float(xyz[0, 2]),
                    start_time_s=float(stamps[0]), slot_s=slot_s, frame_id=frame,
                    stamp_ns=stamp_ns)


# --- schedule <-> uavbc_interfaces/Schedule (and the legacy Float64MultiArray) --------
def _checked_schedule_arrays(schedule: Schedule) -> tuple[np.ndarray, np.ndarray]:
    tau = _check_ratio_array(schedule.tau, 'tau', 1.0)
    eta = _check_ratio_array(schedule.eta, 'eta', 1.0, high_open=True)
    if tau.shape != eta.shape:
        raise ValueError('tau and eta must have the same length, got {} and {}'.format(
            tau.size, eta.size))
    _check_positive(schedule.slot_s, 'slot_s')
    _check_finite(schedule.start_time_s, 'start_time_s')
    return tau, eta


def schedule_to_msg(schedule: Schedule) -> ScheduleMsg:
    """:class:`Schedule` -> uavbc_interfaces/Schedule (the ``schedule`` topic).

    ``header.stamp`` = the plan stamp ``stamp_ns`` (the mission start when None),
    ``header.frame_id`` = ``frame_id``; ``start_time`` = the mission start.
    """
    tau, eta = _checked_schedule_arrays(schedule)
    msg = ScheduleMsg()
    msg.header.frame_id = schedule.frame_id
    msg.header.stamp = (time_to_msg(schedule.start_time_s) if schedule.stamp_ns is None
                        else time_to_msg_ns(schedule.stamp_ns))
    if int(schedule.plan_id) < 0:
        raise ValueError('plan_id must be >= 0, got {!r}'.format(schedule.plan_id))
    msg.plan_id = int(schedule.plan_id) & 0xFFFFFFFF
    msg.start_time = time_to_msg(schedule.start_time_s)
    msg.slot_s = float(schedule.slot_s)
    msg.tau = tau.tolist()
    msg.eta = eta.tolist()
    return msg


def schedule_to_array_msg(schedule: Schedule) -> Float64MultiArray:
    """:class:`Schedule` -> the legacy std_msgs/Float64MultiArray layout (older bags).

    ``layout.dim = [tau_eta (size 2, stride 2 (N + 1)), slot (size N + 1, stride N + 1)]``,
    ``data_offset = 3``; ``data = [start_time_s, slot_s, plan_id, tau_0..tau_N,
    eta_0..eta_N]``.
    """
    tau, eta = _checked_schedule_arrays(schedule)
    n1 = int(tau.size)
    msg = Float64MultiArray()
    msg.layout.dim = [
        MultiArrayDimension(label=SCHEDULE_DIM_LABELS[0], size=2, stride=2 * n1),
        MultiArrayDimension(label=SCHEDULE_DIM_LABELS[1], size=n1, stride=n1),
    ]
    msg.layout.data_offset = SCHEDULE_HEADER_LEN
    data = np.concatenate([[schedule.start_time_s, schedule.slot_s, float(schedule.plan_id)],
                           tau, eta])
    msg.data = data.tolist()
    return msg


def _checked_schedule(start_s: float, slot_s: float, plan_id: float, tau: np.ndarray,
                      eta: np.ndarray, eta_max: float | None, expected_slots: int | None,
                      stamp_ns: int | None, frame_id: str) -> Schedule:
    if tau.size < 1 or tau.size != eta.size:
        raise ValueError('schedule tau and eta must have the same length N + 1 >= 1, got '
                         '{} and {}'.format(tau.size, eta.size))
    n1 = int(tau.size)
    if expected_slots is not None and n1 != expected_slots + 1:
        raise ValueError('schedule must have N + 1 = {} slots, got {}'.format(
            expected_slots + 1, n1))
    if not (math.isfinite(start_s) and start_s >= 0.0):
        raise ValueError('schedule start time must be >= 0 s, got {!r}'.format(start_s))
    _check_positive(slot_s, 'slot_s')
    if not math.isfinite(plan_id) or plan_id < 0 or not float(plan_id).is_integer():
        raise ValueError('schedule plan_id must be a whole number >= 0, got {!r}'.format(
            plan_id))
    _check_ratio_array(tau, 'tau', 1.0)
    if eta_max is None:
        _check_ratio_array(eta, 'eta', 1.0, high_open=True)
    else:
        _check_ratio_array(eta, 'eta', eta_max + 1e-12)
    return Schedule(start_time_s=float(start_s), slot_s=float(slot_s), plan_id=int(plan_id),
                    tau=tau, eta=eta, stamp_ns=stamp_ns, frame_id=frame_id)


def schedule_from_msg(msg, eta_max: float | None = None,
                      expected_slots: int | None = None) -> Schedule:
    """``schedule`` message -> :class:`Schedule`, validated.

    Accepts uavbc_interfaces/Schedule and the legacy std_msgs/Float64MultiArray layout
    (labels, sizes, strides, data_offset 3, data length 3 + 2 (N + 1)).  Checks
    finiteness, slot_s > 0, start time >= 0, plan_id a whole number >= 0, tau and eta of
    one length N + 1, tau in [0, 1] and eta in [0, eta_max] (or [0, 1) when eta_max is
    None); ``expected_slots`` checks N.
    """
    if hasattr(msg, 'tau'):
        tau = np.asarray(msg.tau, dtype=float).copy()
        eta = np.asarray(msg.eta, dtype=float).copy()
        return _checked_schedule(time_from_msg(msg.start_time), float(msg.slot_s),
                                 float(msg.plan_id), tau, eta, eta_max, expected_slots,
                                 time_ns_from_msg(msg.header.stamp), msg.header.frame_id)
    dims = list(msg.layout.dim)
    if len(dims) != 2 or tuple(d.label for d in dims) != SCHEDULE_DIM_LABELS:
        raise ValueError('schedule layout must have dims labelled {}, got {}'.format(
            list(SCHEDULE_DIM_LABELS), [d.label for d in dims]))
    n1 = int(dims[1].size)
    if n1 < 1 or dims[0].size != 2 or dims[0].stride != 2 * n1 or dims[1].stride != n1:
        raise ValueError('schedule layout sizes/strides inconsistent: tau_eta {}x{}, slot '
                         '{}x{}'.format(dims[0].size, dims[0].stride, dims[1].size,
                                        dims[1].stride))
    if msg.layout.data_offset != SCHEDULE_HEADER_LEN:
        raise ValueError('schedule data_offset must be {}, got {}'.format(
            SCHEDULE_HEADER_LEN, msg.layout.data_offset))
    data = np.asarray(msg.data, dtype=float)
    if data.size != SCHEDULE_HEADER_LEN + 2 * n1:
        raise ValueError('schedule data must have 3 + 2 (N + 1) = {} values, got {}'.format(
            SCHEDULE_HEADER_LEN + 2 * n1, data.size))
    if not np.all(np.isfinite(data)):
        raise ValueError('schedule data must be finite (no NaN or inf)')
    start_s, slot_s, plan_id = data[:SCHEDULE_HEADER_LEN]
    tau = data[SCHEDULE_HEADER_LEN:SCHEDULE_HEADER_LEN + n1].copy()
    eta = data[SCHEDULE_HEADER_LEN + n1:].copy()
    return _checked_schedule(float(start_s), float(slot_s), float(plan_id), tau, eta,
                             eta_max, expected_slots, None, '')


# --- backscatter/command ----------------------------------------------------------------
def _check_command(mode_value: float, eta: float, slot: float) -> None:
    if mode_value not in (0.0, 1.0):
        raise ValueError('command mode must be 0 (harvest) or 1 (backscatter), got {!r}'.format(
            mode_value))
    if not (math.isfinite(eta) and 0.0 <= eta < 1.0):
        raise ValueError('command eta must be in [0, 1), got {!r}'.format(eta))
    if not math.isfinite(slot) or slot < 0 or not float(slot).is_integer():
        raise ValueError('command slot_index must be a whole number >= 0, got {!r}'.format(
            slot))


def command_to_msg(command: Command, stamp_s: float | None = None,
                   plan_id: int | None = None) -> BackscatterCommand:
    """:class:`Command` -> uavbc_interfaces/BackscatterCommand stamped ``stamp_s``.

    ``stamp_s`` / ``plan_id`` default to the command's own (0 s / 0 when unset).
    """
    eta = float(command.eta)
    if not (0.0 <= eta < 1.0):
        raise ValueError('command eta must be in [0, 1), got {!r}'.format(command.eta))
    if int(command.slot) < 0:
        raise ValueError('command slot must be >= 0, got {!r}'.format(command.slot))
    stamp = command.stamp_s if stamp_s is None else stamp_s
    msg = BackscatterCommand()
    msg.header.stamp = time_to_msg(0.0 if stamp is None else max(0.0, float(stamp)))
    msg.mode = int(Mode(command.mode))
    msg.eta = eta
    msg.slot = int(command.slot)
    msg.plan_id = int(command.plan_id if plan_id is None else plan_id) & 0xFFFFFFFF
    return msg


def command_to_array_msg(command: Command) -> Float64MultiArray:
    """:class:`Command` -> the legacy Float64MultiArray layout [mode, eta, n] (old bags)."""
    eta = float(command.eta)
    if not (0.0 <= eta < 1.0):
        raise ValueError('command eta must be in [0, 1), got {!r}'.format(command.eta))
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=COMMAND_DIM_LABEL, size=3, stride=3)]
    msg.layout.data_offset = 0
    msg.data = [float(int(Mode(command.mode))), eta, float(int(command.slot))]
    return msg


def command_from_msg(msg) -> Command:
    """``backscatter/command`` -> :class:`Command`, validated.

    Accepts uavbc_interfaces/BackscatterCommand (with stamp and plan_id) and the legacy
    std_msgs/Float64MultiArray layout (dim 'mode_eta_slot' of size 3, [mode, eta, n]).
    """
    if hasattr(msg, 'mode'):
        mode_value, eta, slot = float(msg.mode), float(msg.eta), float(msg.slot)
        _check_command(mode_value, eta, slot)
        return Command(mode=Mode(int(mode_value)), eta=eta, slot=int(slot),
                       stamp_s=time_from_msg(msg.header.stamp), plan_id=int(msg.plan_id))
    dims = list(msg.layout.dim)
    if len(dims) != 1 or dims[0].label != COMMAND_DIM_LABEL or dims[0].size != 3:
        raise ValueError('command layout must be one dim {!r} of size 3'.format(
            COMMAND_DIM_LABEL))
    data = np.asarray(msg.data, dtype=float)
    if data.size != 3 or not np.all(np.isfinite(data)):
        raise ValueError('command data must be 3 finite values, got {}'.format(
            list(msg.data)[:8]))
    mode_value, eta, slot = (float(v) for v in data)
    _check_command(mode_value, eta, slot)
    return Command(mode=Mode(int(mode_value)), eta=float(eta), slot=int(slot))


# --- pose and scalars -------------------------------------------------------------------
def pose_to_msg(xyz_m: Sequence[float], stamp_s: float,
                frame_id: str = DEFAULT_FRAME_ID) -> PoseStamped:
    """Position (x, y, z) [m] at ROS time ``stamp_s`` -> geometry_msgs/PoseStamped (ENU)."""
    x, y, z = (float(v) for v in xyz_m)
    msg = PoseStamped()
    msg.header.frame_id = frame_id
    msg.header.stamp = time_to_msg(stamp_s)
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = x, y, z
    msg.pose.orientation.w = 1.0
    return msg


def pose_from_msg(msg: PoseStamped, expected_frame: str | None = DEFAULT_FRAME_ID
                  ) -> tuple[float, np.ndarray]:
    """geometry_msgs/PoseStamped -> (stamp [s], position (3,) [m]), validated (frame, NaN)."""
    if expected_frame is not None and msg.header.frame_id != expected_frame:
        raise ValueError('pose frame must be {!r}, got {!r}'.format(
            expected_frame, msg.header.frame_id))
    pos = np.array([msg.pose.position.x, msg.pose.position.y, msg.pose.position.z])
    if not np.all(np.isfinite(pos)):
        raise ValueError('pose position must be finite, got {}'.format(pos.tolist()))
    return time_from_msg(msg.header.stamp), pos


def float_msg(value: float) -> Float64:
    """std_msgs/Float64 carrying ``value`` (the legacy layout of the telemetry topics)."""
    return Float64(data=float(value))


def stamped_msg(value: float, stamp_s: float) -> Float64Stamped:
    """uavbc_interfaces/Float64Stamped carrying ``value``, valid at ROS time ``stamp_s``."""
    msg = Float64Stamped(data=float(value))
    msg.header.stamp = time_to_msg(max(0.0, float(stamp_s)))
    return msg


def float_from_msg(msg, name: str = 'value', low: float | None = None) -> float:
    """Float64Stamped (or std_msgs/Float64) -> float, rejecting NaN/inf and values < ``low``."""
    value = float(msg.data)
    if not math.isfinite(value):
        raise ValueError('{} must be finite, got {!r}'.format(name, value))
    if low is not None and value < low:
        raise ValueError('{} must be >= {:g}, got {!r}'.format(name, low, value))
    return value


def sample_from_msg(msg, name: str = 'value', low: float | None = 0.0,
                    stamp_s: float | None = None) -> StampedSample:
    """Convert a scalar telemetry message to a validated :class:`StampedSample`.

    The value must be finite and >= ``low``.  A message with a ``header`` carries the ROS
    time it refers to; a std_msgs/Float64 has none, and the receiver's ``stamp_s`` (the
    time the sample is known to refer to, else its reception time) is used.
    """
    value = float_from_msg(msg, name, low)
    header = getattr(msg, 'header', None)
    if header is not None:
        return StampedSample(time_from_msg(header.stamp), value)
    if stamp_s is None:
        raise ValueError('{}: a std_msgs/Float64 sample needs a stamp from the receiver'
                         .format(name))
    return StampedSample(float(stamp_s), value)


# --- lockstep ---------------------------------------------------------------------------
def lockstep_ack(node_name: str, t_s: float) -> Header:
    """``lockstep/ack`` message: frame_id = node name, stamp = ROS time fully processed."""
    return Header(frame_id=node_name, stamp=time_to_msg(t_s))


def lockstep_ack_from_msg(msg: Header) -> tuple[str, float]:
    """``lockstep/ack`` message -> (node name, processed ROS time [s])."""
    return msg.frame_id, time_from_msg(msg.stamp)


# --- timeline helpers -------------------------------------------------------------------
def planned_xy_at(q_xy_m: np.ndarray, slot_s: float, mission_time_s: float) -> np.ndarray:
    """Return the reference horizontal position at mission time t (s since start), (2,).

    Linear between q_n (at n slot_s) and q_{n+1}; q_0 before the start, q_N from N slot_s on
    (the final hover slot).  Defined in :func:`.replan_policy.planned_position`.
    """
    from .replan_policy import planned_position
    return planned_position(q_xy_m, slot_s, mission_time_s)


# --- diagnostics ------------------------------------------------------------------------
def diagnostic_status(name: str, level: int | bytes, message: str, values: Mapping[str, Any],
                      hardware_id: str = 'uavbc') -> DiagnosticStatus:
    """diagnostic_msgs/DiagnosticStatus with ``values`` as KeyValue strings.

    ``level`` is DiagnosticStatus.OK / WARN / ERROR / STALE (bytes) or 0..3.  Floats are
    written with repr precision, booleans as 'true'/'false'.
    """
    status = DiagnosticStatus()
    status.level = level if isinstance(level, bytes) else bytes([int(level)])
    status.name = name
    status.message = message
    status.hardware_id = hardware_id
    status.values = [KeyValue(key=str(k), value=_kv_text(v)) for k, v in values.items()]
    return status


def _kv_text(value: Any) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return repr(value)
    return str(value)


def diagnostic_array(stamp_s: float, statuses: Sequence[DiagnosticStatus]) -> DiagnosticArray:
    """diagnostic_msgs/DiagnosticArray stamped ``stamp_s``."""
    msg = DiagnosticArray()
    msg.header.stamp = time_to_msg(max(0.0, stamp_s))
    msg.status = list(statuses)
    return msg


def diagnostic_values(status: DiagnosticStatus) -> dict[str, str]:
    """Return the KeyValue list of a DiagnosticStatus as a dict."""
    return {kv.key: kv.value for kv in status.values}


def diagnostic_level(status: DiagnosticStatus) -> int:
    """Level of a DiagnosticStatus as int (the field is a single byte)."""
    level = status.level
    return level[0] if isinstance(level, (bytes, bytearray)) else int(level)


# --- validation helpers -----------------------------------------------------------------
def _check_finite(value: float, name: str) -> None:
    if not math.isfinite(float(value)):
        raise ValueError('{} must be finite, got {!r}'.format(name, value))


def _check_positive(value: float, name: str) -> None:
    if not (math.isfinite(float(value)) and value > 0.0):
        raise ValueError('{} must be a finite number > 0, got {!r}'.format(name, value))


def _check_xy_array(q_xy_m: Any, name: str) -> np.ndarray:
    q = np.asarray(q_xy_m, dtype=float)
    if q.ndim != 2 or q.shape[1] != 2 or q.shape[0] < 2:
        raise ValueError('{} must have shape (N + 1, 2) with N >= 1, got {}'.format(
            name, q.shape))
    if not np.all(np.isfinite(q)):
        raise ValueError('{} must be finite'.format(name))
    return q


def _check_ratio_array(values: Any, name: str, high: float, high_open: bool = False
                       ) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    if arr.ndim != 1 or arr.size < 1:
        raise ValueError('{} must be a 1-D array with N + 1 >= 1 values'.format(name))
    if not np.all(np.isfinite(arr)):
        raise ValueError('{} must be finite (no NaN or inf)'.format(name))
    too_high = arr >= high if high_open else arr > high
    if np.any(arr < 0.0) or np.any(too_high):
        bad = int(np.flatnonzero((arr < 0.0) | too_high)[0])
        raise ValueError('{}[{}] must be in [0, {:g}{}, got {!r}'.format(
            name, bad, high, ')' if high_open else ']', float(arr[bad])))
    return arr
