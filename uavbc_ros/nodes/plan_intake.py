"""Latched plans read off the executor thread, so that control loops keep their rate.

Issue 20 D7: rclpy turns a nav_msgs/Path into Python objects pose by pose, about 55 us per
pose on the 2-core CI machine (1.1 s at N = 20 000, 6 s at N = 100 000), and
:func:`~uavbc_ros.nodes.conversions.path_to_plan` adds a Python loop over the poses.  Done
in a plan callback, that stalled the controller's 50 Hz loop for seconds and silenced
``setpoint_bridge``.

:class:`PlanIntake` subscribes to the plan topic *raw* (the executor only copies the
serialized bytes: O(1) Python work), and a worker thread of its own converts the newest
one; the result is handed back to the executor as a task (``node.executor.create_task``,
thread-safe in rclpy's Python executors and in the C++ EventsExecutor, which does not
support guard conditions), where ``on_plan(result, raw)`` only swaps references.  A plan
superseded before its conversion started is skipped (the topic is latched: only the newest
counts).  The raw bytes are kept so that a node can re-publish the plan (``plan/active``)
without serializing it again.

The conversion (:func:`plan_from_cdr`) reads the positions and stamps straight from the
CDR bytes with numpy when the poses have the uniform layout our planner writes
(little-endian XCDR1, every pose frame the same string): a few milliseconds at
N = 100 000, during which numpy holds the interpreter lock only briefly.  Anything else
(another encoding, mixed pose frames, a malformed message) goes through rclpy's
deserialization and :func:`~uavbc_ros.nodes.conversions.path_to_plan`, with its exact
error messages; on the worker thread that still leaves the executor the interpreter lock
at every switch interval.  ``scripts/control_loop_stall.py`` prints the loop gaps.

:class:`PlanIntakeNode` is the wiring the plan-following nodes share (``vehicle_sim``,
``setpoint_bridge``, ``backscatter_controller``): the latched ``plan`` subscription through
a :class:`PlanIntake`, the rejection count, the lockstep poll after each plan and the
worker's shutdown in ``destroy_node``.
"""

from __future__ import annotations

import collections
import struct
import threading
from typing import Any, Callable

from nav_msgs.msg import Path
import numpy as np
from rclpy.node import Node
from rclpy.serialization import deserialize_message

from . import conversions as cv
from .log_throttle import bounded
from .qos import latched_qos
from ..core.kinematics import TimedPath

#: CDR encapsulation of little-endian XCDR1 (plain CDR), as rmw_fastrtps writes it.
CDR_LE = b'\x00\x01'
#: Bytes of the encapsulation header before the CDR body.
ENCAPSULATION_BYTES = 4
#: pose.position (3 doubles) + pose.orientation (4 doubles) of one PoseStamped [bytes].
POSE_BYTES = 56


def _align(offset: int, alignment: int) -> int:
    return (offset + alignment - 1) // alignment * alignment


def _cdr_string(body: memoryview, pos: int) -> tuple[str, int] | None:
    """(text, position after it) of the CDR string at ``pos``; None if it does not fit."""
    if pos + 4 > len(body):
        return None
    (length,) = struct.unpack_from('<I', body, pos)
    end = pos + 4 + length
    if length < 1 or end > len(body) or body[end - 1] != 0:
        return None
    try:
        return bytes(body[pos + 4:end - 1]).decode('utf-8'), end
    except UnicodeDecodeError:
        return None


def path_arrays_from_cdr(raw: bytes) -> tuple[str, np.ndarray, np.ndarray] | None:
    """(path frame, (M, 3) positions, M stamps [s]) of a serialized nav_msgs/Path, fast.

    Only for little-endian XCDR1 with M >= 2 poses whose frame ids are one and the same
    string, either '' or the path's frame; None for anything else (the caller then takes
    rclpy's general reader).  Alignment is relative to the body after the 4-byte
    encapsulation header: 4 for the stamps and lengths, 8 for the doubles.
    """
    if len(raw) < ENCAPSULATION_BYTES + 16 or raw[:2] != CDR_LE:
        return None
    body = memoryview(raw)[ENCAPSULATION_BYTES:]
    frame = _cdr_string(body, 8)                       # header.stamp (8 bytes), frame_id
    if frame is None:
        return None
    frame_id, pos = frame
    pos = _align(pos, 4)
    if pos + 4 > len(body):
        return None
    (count,) = struct.unpack_from('<I', body, pos)
    pos += 4
    if count < 2:
        return None
    # pose 0: its start may be 4 mod 8, so its doubles can sit after a padding of 4
    if pos + 12 > len(body):
        return None
    sec0, nsec0 = struct.unpack_from('<iI', body, pos)
    pose_frame = _cdr_string(body, pos + 8)
    if pose_frame is None or pose_frame[0] not in ('', frame_id):
        return None
    frame_bytes = pose_frame[1] - (pos + 8)            # length field + characters
    doubles0 = _align(pose_frame[1], 8)
    if doubles0 + POSE_BYTES > len(body):
        return None
    xyz0 = struct.unpack_from('<3d', body, doubles0)
    # poses 1..M-1 start 8-aligned, so all have the same stride and inner offsets
    first = doubles0 + POSE_BYTES
    inner = _align(8 + frame_bytes, 8)
    stride = inner + POSE_BYTES
    end = first + stride * (count - 1)
    if end > len(body) or len(body) - end >= 8:
        return None
    layout = np.dtype({'names': ['sec', 'nsec', 'frame', 'xyz'],
                       'formats': ['<i4', '<u4', ('u1', frame_bytes), ('<f8', 3)],
                       'offsets': [0, 4, 8, inner], 'itemsize': stride})
    rest = np.frombuffer(raw, dtype=layout, count=count - 1,
                         offset=ENCAPSULATION_BYTES + first)
    frame0 = np.frombuffer(raw, dtype=np.uint8, count=frame_bytes,
                           offset=ENCAPSULATION_BYTES + pos + 8)
    if not np.array_equal(rest['frame'], np.broadcast_to(frame0, rest['frame'].shape)):
        return None
    stamps = np.empty(count)
    stamps[0] = float(sec0) + float(nsec0) * 1e-9
    stamps[1:] = rest['sec'].astype(float) + rest['nsec'].astype(float) * 1e-9
    xyz = np.empty((count, 3))
    xyz[0] = xyz0
    xyz[1:] = rest['xyz']
    return frame_id, xyz, stamps


def plan_from_cdr(raw: bytes, expected_frame: str | None = cv.DEFAULT_FRAME_ID
                  ) -> cv.PathPlan:
    """Read a serialized nav_msgs/Path into a validated :class:`~.conversions.PathPlan`.

    The same checks and error messages as :func:`~.conversions.path_to_plan`; ValueError
    also when the bytes are not a readable Path.
    """
    arrays = path_arrays_from_cdr(raw)
    if arrays is None:
        try:
            msg = deserialize_message(raw, Path)
        except Exception as err:   # noqa: BLE001 - whatever the rmw reports
            raise ValueError('plan message could not be read: {}'.format(
                bounded(err))) from None
        return cv.path_to_plan(msg, expected_frame=expected_frame)
    frame, xyz, stamps = arrays
    if expected_frame is not None and frame != expected_frame:
        raise ValueError('plan frame must be {!r}, got {!r}'.format(expected_frame, frame))
    sec, nsec = struct.unpack_from('<iI', raw, ENCAPSULATION_BYTES)   # Path header.stamp
    return cv.plan_from_arrays(frame, xyz, stamps,
                               stamp_ns=None if sec < 0 else sec * 1_000_000_000 + nsec)


class PlanIntake:
    """Raw ``plan`` subscription converted on a worker thread (module docstring).

    The worker validates with :func:`plan_from_cdr` (frame ``expected_frame``), then applies
    ``convert(plan)`` when given (e.g. build the node's path object; ValueError for a bad
    plan); ``on_plan(result, raw)`` and ``on_error(err)`` run on the executor thread.
    """

    def __init__(self, node: Node, topic: str, qos, expected_frame: str | None,
                 on_plan: Callable[[Any, bytes], None],
                 on_error: Callable[[ValueError], None],
                 convert: Callable[[cv.PathPlan], Any] | None = None):
        """Create the raw subscription and the worker thread."""
        self._expected_frame = expected_frame
        self._convert = convert
        self._on_plan = on_plan
        self._on_error = on_error
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._pending: bytes | None = None
        self._converting = False
        self._done: collections.deque = collections.deque()
        self._stop = False
        #: Plans converted, and plans skipped because a newer one arrived first.
        self.converted = 0
        self.superseded = 0
        #: Thread idents that ran a conversion (the executor's thread never does).
        self.converter_threads: set[int] = set()
        self._node = node
        node.create_subscription(Path, topic, self._on_raw, qos, raw=True)
        self._thread = threading.Thread(target=self._run, daemon=True,
                                        name='plan-intake-' + node.get_name())
        self._thread.start()

    @property
    def busy(self) -> bool:
        """Whether a received plan is not handed over yet (waiting, converting or queued)."""
        with self._lock:
            return self._pending is not None or self._converting or bool(self._done)

    def _on_raw(self, raw: bytes) -> None:
        """Executor thread: keep the newest serialized plan for the worker (O(1))."""
        with self._lock:
            if self._pending is not None:
                self.superseded += 1
            self._pending = bytes(raw)
        self._wake.set()

    def _run(self) -> None:
        while True:
            self._wake.wait()
            with self._lock:
                if self._stop:
                    return
                raw, self._pending = self._pending, None
                self._wake.clear()
                self._converting = raw is not None
            if raw is None:
                continue
            self.converter_threads.add(threading.get_ident())
            result, error = None, None
            try:
                result = plan_from_cdr(raw, self._expected_frame)
                if self._convert is not None:
                    result = self._convert(result)
            except ValueError as err:
                error = err
            with self._lock:
                self._converting = False
                if self._stop:
                    return
                self.converted += 1
                self._done.append((raw, result, error))
            executor = self._node.executor
            if executor is None:
                continue   # not spun (yet): poll() hands it over
            try:
                executor.create_task(self._deliver)
            except Exception:   # noqa: BLE001 - the executor or node is being shut down
                return

    def poll(self) -> None:
        """Hand over the plans converted so far (on the thread that spins the node)."""
        self._deliver()

    def _deliver(self) -> None:
        """Executor thread: hand the converted plans over."""
        while True:
            with self._lock:
                if not self._done:
                    return
                raw, result, error = self._done.popleft()
            if error is not None:
                self._on_error(error)
            else:
                self._on_plan(result, raw)

    def close(self, timeout_s: float = 10.0) -> None:
        """Stop the worker (a running conversion is finished first, up to ``timeout_s``)."""
        with self._lock:
            self._stop = True
        self._wake.set()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout=timeout_s)


def plan_and_timed_path(plan: cv.PathPlan) -> tuple[cv.PathPlan, TimedPath]:
    """Convert a plan to (plan, its :class:`~uavbc_ros.core.kinematics.TimedPath`).

    A ``convert`` for :class:`PlanIntake`, run on its worker thread.
    """
    return plan, TimedPath.from_slots(plan.start_time_s, plan.slot_s, plan.q_xy_m,
                                      plan.altitude_m)


class PlanIntakeNode:
    """Mixin of a :class:`~rclpy.node.Node` that takes ``plan`` through a :class:`PlanIntake`.

    The node calls :meth:`start_plan_intake` in its ``__init__`` and defines
    ``_on_plan(result, raw)`` (executor thread: adopt the converted plan).  The default
    ``_on_bad_plan(err)`` counts and logs the rejection and keeps the previous plan; a node
    may override it.  After either, the node's lockstep stepper (``self.lockstep``, when it
    has one) is polled.  ``destroy_node`` stops the intake's worker first.
    """

    _plan_intake: PlanIntake | None = None
    _plan_rejections = 0
    _last_plan_rejection = ''

    def start_plan_intake(self, expected_frame: str | None,
                          convert: Callable[[cv.PathPlan], Any] | None = None,
                          topic: str = 'plan') -> PlanIntake:
        """Subscribe to the latched ``topic`` through a :class:`PlanIntake`; return it."""
        self._plan_intake = PlanIntake(self, topic, latched_qos(), expected_frame,
                                       self._plan_received, self._plan_refused, convert)
        return self._plan_intake

    @property
    def plan_intake(self) -> PlanIntake:
        """Return the plan intake (conversion counts, worker threads)."""
        return self._plan_intake

    @property
    def plan_rejections(self) -> int:
        """Return the number of rejected plan messages."""
        return self._plan_rejections

    @property
    def last_plan_rejection(self) -> str:
        """Reason of the last rejected plan ('' if none)."""
        return self._last_plan_rejection

    def _count_plan_rejection(self, err: ValueError) -> str:
        """Count a rejected plan; return its bounded reason."""
        self._plan_rejections += 1
        self._last_plan_rejection = bounded(err)
        return self._last_plan_rejection

    def _on_plan(self, result: Any, raw: bytes) -> None:
        raise NotImplementedError

    def _on_bad_plan(self, err: ValueError) -> None:
        self.get_logger().error('rejected plan ({}); keeping the previous one'.format(
            self._count_plan_rejection(err)))

    def _poll_lockstep(self) -> None:
        lockstep = getattr(self, 'lockstep', None)
        if lockstep is not None:
            lockstep.poll()

    def _plan_received(self, result: Any, raw: bytes) -> None:
        self._on_plan(result, raw)
        self._poll_lockstep()

    def _plan_refused(self, err: ValueError) -> None:
        self._on_bad_plan(err)
        self._poll_lockstep()

    def destroy_node(self) -> None:
        """Stop the plan intake's worker, then destroy the node."""
        if self._plan_intake is not None:
            self._plan_intake.close()
        super().destroy_node()
