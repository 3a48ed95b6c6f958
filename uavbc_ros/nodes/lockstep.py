"""Lockstep participation of the simulated nodes (parameter ``lockstep``, set by the runner).

With ``lockstep: true`` a node does not tick on its own timer.  It subscribes to ``/clock``
(reliable) and, for every new clock time t, runs one tick at t as soon as its inputs for t
are there, then reports on ``lockstep/ack`` (std_msgs/Header, stamp = t, frame_id = the
node name; reliable, volatile, depth 100) that it has fully processed t.  The runner
advances ``/clock`` only when every simulated node has reported the current time, as
Gazebo / PX4 SITL lockstep does.  A clock time the node has already processed (the runner
re-sends a step while it waits) is answered with the ack again.  The stepper's ``/clock``
subscription also sets the node's ROS time (it replaces the second, best-effort
subscription that ``use_sim_time`` creates).

Plan reports: a lockstep node that publishes a plan (the planner) or adopts one (the vehicle,
the controller) reports its plan stamp on the same topic (frame_id = node name +
``/plan``, stamp = the plan stamp, exact to the nanosecond).  The runner publishes no step
after the one in which the planner published a plan until every consumer has reported that
plan: a replan takes effect at the next step, whatever the latency.

Clear reports: a node whose tick at the step after t can only acknowledge (the planner,
when the pose and energy of t show no replan due) may say so in advance, as soon as it has
processed t and its inputs of t: frame_id = node name + ``/clear``, stamp = t.  The runner
then does not wait for that node's ack of the next step (the node still processes it and
acks it), which takes the node off the critical path of the steps in which it cannot
replan.  The node must then do nothing in that step that others would have to wait for
(a replan requested meanwhile waits for the step after it).

With ``lockstep: false`` (the default, and on a real vehicle) nothing here is created: the
node runs on its ``rate_hz`` timer exactly as without lockstep.
"""

from __future__ import annotations

import collections
from typing import Callable

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Header

from . import conversions as cv
from ..core.config import Field
from ..core.execution.stamped import STAMP_EPS_S

#: Topic of the lockstep reports.
ACK_TOPIC = 'lockstep/ack'
#: Suffix of the node name in a plan report (see the module docstring).
PLAN_REPORT_SUFFIX = '/plan'
#: Suffix of the node name in a clear report (see the module docstring).
CLEAR_REPORT_SUFFIX = '/clear'
#: The node parameter that switches lockstep on (declared read-only by each simulated node).
LOCKSTEP_FIELD = Field('bool', False, 'tick once per /clock step and report the processed ROS '
                       'time on lockstep/ack (set by uavbc mission)', '')


def ack_qos() -> QoSProfile:
    """Reliable, volatile, keep-last depth 100 (``lockstep/ack``)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def clock_qos() -> QoSProfile:
    """Reliable, volatile, keep-last depth 10 (the lockstep ``/clock``)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


class LockstepStepper:
    """Runs ``step(t)`` once per new ``/clock`` time and reports it on ``lockstep/ack``.

    ``step(t)`` returns True when it has done the tick at t, False when an input for t is
    still missing; the node then calls :meth:`poll` whenever an input arrives.  Clock times
    are processed in order, each one: the runner may publish the next step before a node
    that waits for the outputs of the current one (``channel_sim``) has reported it.
    """

    def __init__(self, node: Node, name: str, step: Callable[[float], bool],
                 on_processed: Callable[[float], None] | None = None):
        """Subscribe to ``/clock`` and create the ack publisher on ``node``.

        ``on_processed(t)`` is called after each step t has been reported.
        """
        self._name = name
        self._step = step
        self._on_processed = on_processed
        self._clear_report: Header | None = None
        self.cleared_s: float | None = None
        self._sent: list[tuple] = []   # (publisher, message) of the last processed step
        self._pending: collections.deque[float] = collections.deque()
        self._plan_report: Header | None = None
        self.processed_s: float | None = None
        self.steps = 0
        self._pub = node.create_publisher(Header, ACK_TOPIC, ack_qos())
        self._time_source = _take_over_time_source(node)
        node.create_subscription(Clock, '/clock', self._on_clock, clock_qos())

    @property
    def target_s(self) -> float | None:
        """Return the latest clock time received (None before the first)."""
        if self._pending:
            return self._pending[-1]
        return self.processed_s

    def _on_clock(self, msg: Clock) -> None:
        if self._time_source is not None:
            self._time_source.clock_callback(msg)
        t_s = cv.time_from_msg(msg.clock)
        if self.processed_s is not None and t_s <= self.processed_s + STAMP_EPS_S:
            if not self._pending:
                for publisher, message in self._sent:
                    publisher.publish(message)
                if self._plan_report is not None:
                    self._pub.publish(self._plan_report)
                self._pub.publish(cv.lockstep_ack(self._name, self.processed_s))
                if self._clear_report is not None and self.cleared_s is not None and \
                        self.cleared_s >= self.processed_s - STAMP_EPS_S:
                    self._pub.publish(self._clear_report)
            return
        if not self._pending or t_s > self._pending[-1] + STAMP_EPS_S:
            self._pending.append(t_s)
        self.poll()

    def waiting_for_s(self) -> float | None:
        """Return the clock time not yet processed (None when up to date)."""
        return self._pending[0] if self._pending else None

    def publish(self, publisher, message) -> None:
        """Publish ``message`` for the step being processed (re-sent with a repeated step)."""
        self._sent.append((publisher, message))
        publisher.publish(message)

    def report_plan(self, stamp_ns: int) -> None:
        """Report that the node has published or adopted the plan stamped ``stamp_ns``."""
        self._plan_report = plan_report(self._name, stamp_ns)
        self._pub.publish(self._plan_report)

    def report_clear(self, t_s: float) -> None:
        """Report that the step after ``t_s`` (processed) needs nothing but this node's ack."""
        if self.cleared_s is not None and t_s <= self.cleared_s + STAMP_EPS_S:
            return
        self.cleared_s = t_s
        self._clear_report = clear_report(self._name, t_s)
        self._pub.publish(self._clear_report)

    def poll(self) -> None:
        """Run the pending ticks, in order, while their inputs are there; report each."""
        while self._pending:
            t_s = self._pending[0]
            sent, self._sent = self._sent, []
            if not self._step(t_s):
                self._sent = sent
                return
            self._pending.popleft()
            self.processed_s = t_s
            self.steps += 1
            self._pub.publish(cv.lockstep_ack(self._name, t_s))
            if self._on_processed is not None:
                self._on_processed(t_s)


def clear_report(node_name: str, t_s: float) -> Header:
    """Clear report of ``node_name`` on ``lockstep/ack``: the step after t_s needs only its ack."""
    return Header(frame_id=node_name + CLEAR_REPORT_SUFFIX, stamp=cv.time_to_msg(t_s))


def clear_report_from_msg(msg: Header) -> tuple[str, float] | None:
    """Clear report -> (node name, processed ROS time [s]); None for another report."""
    if not msg.frame_id.endswith(CLEAR_REPORT_SUFFIX):
        return None
    return msg.frame_id[:-len(CLEAR_REPORT_SUFFIX)], cv.time_from_msg(msg.stamp)


def plan_report(node_name: str, stamp_ns: int) -> Header:
    """Plan report of ``node_name`` on ``lockstep/ack``: the plan stamp, to the nanosecond."""
    return Header(frame_id=node_name + PLAN_REPORT_SUFFIX, stamp=cv.time_to_msg_ns(stamp_ns))


def plan_report_from_msg(msg: Header) -> tuple[str, int] | None:
    """Plan report -> (node name, plan stamp [ns]); None for a step report."""
    if not msg.frame_id.endswith(PLAN_REPORT_SUFFIX):
        return None
    return msg.frame_id[:-len(PLAN_REPORT_SUFFIX)], cv.time_ns_from_msg(msg.stamp)


def _take_over_time_source(node: Node):
    """Drop the node's own ``/clock`` subscription (use_sim_time); return its TimeSource.

    With ``use_sim_time`` rclpy's TimeSource subscribes to ``/clock`` a second time (best
    effort): every step would be taken, deserialized and dispatched twice.  Instead the
    stepper's reliable subscription sets the node's ROS time (``clock_callback``) right
    before the tick, so ``now`` is the step's time in every callback of the step.  Returns
    None (and changes nothing) when the node does not use sim time or rclpy has no such
    TimeSource.
    """
    source = getattr(node, '_time_source', None)
    sub = getattr(source, '_clock_sub', None)
    if sub is None or not callable(getattr(source, 'clock_callback', None)):
        return None
    node.destroy_subscription(sub)
    source._clock_sub = None
    return source
