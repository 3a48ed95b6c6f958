"""Multi-process harness for the fault tests: node processes over DDS and a test probe.

:class:`NodeProcess` starts one console script of the package (``.venv/bin/<name>``) with
ROS arguments and the test's environment (ROS_DOMAIN_ID, localhost discovery), logs to a
file, and can be killed with any signal and restarted.  :class:`Probe` is the test's own
rclpy node in a private context: it records topics with their reception time, publishes
inputs, may publish ``/clock``, and spins until a condition holds.  :class:`LockstepClock`
drives ``/clock`` in lockstep from the probe, as ``uavbc mission`` does: a step is
published only when every lockstep node has reported the previous one.
"""

from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import HistoryPolicy, QoSProfile
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Header

from uavbc_ros.core.execution.stamped import lockstep_next_s
from uavbc_ros.nodes import conversions as cv
from uavbc_ros.nodes.lockstep import ack_qos, ACK_TOPIC, clock_qos

BIN = Path(sys.executable).parent


def ros_args(params: dict, remaps: dict | None = None, name: str | None = None) -> list:
    """``--ros-args`` list: ``-p key:=value`` per parameter, ``-r from:=to`` per remap."""
    out = ['--ros-args']
    if name:
        out += ['-r', '__node:=' + name]
    for src, dst in (remaps or {}).items():
        out += ['-r', '{}:={}'.format(src, dst)]
    for key, value in params.items():
        if isinstance(value, bool):
            value = 'true' if value else 'false'
        elif isinstance(value, (list, tuple)):
            value = '[' + ','.join(repr(float(v)) for v in value) + ']'
        out += ['-p', '{}:={}'.format(key, value)]
    return out


def record_qos(qos: QoSProfile) -> QoSProfile:
    """``qos`` with a keep-last depth of at least 10, for a recording probe.

    The samples of all writers of a keyless topic share one instance, so a depth-1 reader
    (the latched ``plan`` / ``schedule`` QoS) keeps only the newest of the samples that
    arrived since the last take: a late joiner with two latched writers then sees one of
    them (the cause of a flaky resume test).  The product's readers want only the newest;
    a probe that records wants all of them.
    """
    if qos.history == HistoryPolicy.KEEP_LAST and qos.depth < 10:
        return QoSProfile(history=qos.history, depth=10, reliability=qos.reliability,
                          durability=qos.durability)
    return qos


class NodeProcess:
    """One node executable run as a subprocess; restartable."""

    def __init__(self, exe: str, log_dir: Path, params: dict | None = None,
                 remaps: dict | None = None, name: str | None = None):
        """Describe the process; :meth:`start` runs it."""
        self.exe = exe
        self.log_dir = log_dir
        self.params = dict(params or {})
        self.remaps = dict(remaps or {})
        self.name = name or exe
        self.proc: subprocess.Popen | None = None
        self.runs = 0
        self._log = None

    @property
    def log_path(self) -> Path:
        """Log file of the current (latest) run."""
        return self.log_dir / '{}.{}.log'.format(self.name, self.runs)

    def start(self) -> 'NodeProcess':
        """Start (or restart) the process with a new log file."""
        assert self.proc is None or self.proc.poll() is not None, 'already running'
        self.runs += 1
        self._log = open(self.log_path, 'wb')
        self.proc = subprocess.Popen(
            [str(BIN / self.exe)] + ros_args(self.params, self.remaps, self.name),
            stdout=self._log, stderr=subprocess.STDOUT, env=dict(os.environ))
        return self

    def alive(self) -> bool:
        """Return True while the process runs."""
        return self.proc is not None and self.proc.poll() is None

    def log(self) -> str:
        """Text of the current run's log."""
        return self.log_path.read_text(errors='replace') if self.runs else ''

    def kill(self, sig: int = signal.SIGKILL) -> int:
        """Send ``sig`` and wait for the exit; return the exit status."""
        self.proc.send_signal(sig)
        code = self.proc.wait(timeout=20.0)
        self._log.close()
        return code

    def stop(self, timeout_s: float = 15.0) -> int | None:
        """SIGINT, then SIGKILL after ``timeout_s``; return the exit status (None if not run)."""
        if self.proc is None:
            return None
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        if self._log is not None and not self._log.closed:
            self._log.close()
        return self.proc.returncode

    def wait_log(self, text: str, timeout_s: float = 60.0, probe: 'Probe | None' = None,
                 every=None) -> None:
        """Wait until ``text`` is in the log (spinning ``probe``, calling ``every()``)."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if text in self.log():
                return
            assert self.alive(), '{} died:\n{}'.format(self.name, self.log())
            if probe is not None:
                probe.spin_until(lambda: False, 0.05, every=every)
            else:
                time.sleep(0.05)
        raise AssertionError('{!r} not in the log of {}:\n{}'.format(text, self.name,
                                                                     self.log()))


class Probe:
    """The test's node (own context): records topics, publishes inputs, spins."""

    def __init__(self, name: str = 'fault_probe'):
        """Create a context, a node and an executor."""
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.got: dict[str, list] = {}
        self._clock_pub = None

    def now_s(self) -> float:
        """ROS time of the probe (wall time unless it publishes /clock itself)."""
        return self.node.get_clock().now().nanoseconds * 1e-9

    def record(self, topic: str, msg_type, qos, key: str | None = None, convert=None):
        """Keep (wall monotonic time, message or convert(message)) of every ``topic`` sample."""
        store = self.got.setdefault(key or topic, [])

        def callback(msg):
            store.append((time.monotonic(), convert(msg) if convert else msg))
        self.node.create_subscription(msg_type, topic, callback, record_qos(qos))
        return store

    def publish_clock(self, t_s: float) -> None:
        """Publish ``/clock`` = ``t_s``."""
        if self._clock_pub is None:
            self._clock_pub = self.node.create_publisher(Clock, '/clock', 10)
        self._clock_pub.publish(Clock(clock=cv.time_to_msg(t_s)))

    def spin_for(self, seconds: float) -> None:
        """Spin for ``seconds`` of wall time."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def spin_until(self, predicate, timeout_s: float = 30.0, every=None) -> bool:
        """Spin until ``predicate()``; ``every()`` is called on each turn (publish inputs)."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if predicate():
                return True
            if every is not None:
                every()
            self.executor.spin_once(timeout_sec=0.01)
        return bool(predicate())

    def close(self) -> None:
        """Destroy the node and shut the context down."""
        self.executor.remove_node(self.node)
        self.node.destroy_node()
        self.executor.shutdown()
        rclpy.try_shutdown(context=self.context)


class LockstepClock:
    """``/clock`` from the probe in lockstep with the nodes in ``names`` (started lockstep:=true).

    :meth:`start` waits until the nodes' ``/clock`` subscriptions and ack publishers are
    matched, publishes the first time and waits for its reports; :meth:`run_until` steps
    (``step_s``, cut at the boundaries ``boundaries()`` returns) until ``t_end``.
    """

    def __init__(self, probe: Probe, names, t0_s: float = 1.0):
        """Create the publisher and the ack subscription; time starts at ``t0_s``."""
        self.probe = probe
        self.names = set(names)
        self.now_s = t0_s
        self.acks: dict[str, float] = {}
        self._pub = probe.node.create_publisher(Clock, '/clock', clock_qos())
        probe.node.create_subscription(Header, ACK_TOPIC, self._on_ack, ack_qos())

    def _on_ack(self, msg):
        name, t_s = cv.lockstep_ack_from_msg(msg)
        self.acks[name] = max(t_s, self.acks.get(name, 0.0))

    def keep_alive(self) -> None:
        """Re-send the current time (late joiners such as the planner need one)."""
        self._pub.publish(Clock(clock=cv.time_to_msg(self.now_s)))

    def _reported(self, t_s: float) -> bool:
        return all(self.acks.get(n, -1.0) >= t_s - 1e-9 for n in self.names)

    def step(self, t_s: float, timeout_s: float = 60.0, every=None) -> None:
        """Publish ``t_s`` (re-sent every 50 ms) until every node reported it."""
        self.now_s = t_s
        msg = Clock(clock=cv.time_to_msg(t_s))
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            self._pub.publish(msg)
            if self.probe.spin_until(lambda: self._reported(t_s), 0.05, every=every):
                return
        raise AssertionError('lockstep: {} did not report t = {} within {} s (acks {})'.format(
            sorted(n for n in self.names if self.acks.get(n, -1.0) < t_s - 1e-9), t_s,
            timeout_s, self.acks))

    def start(self, timeout_s: float = 60.0) -> None:
        """Wait for the lockstep topics to be matched, then publish the first step."""
        node = self.probe.node

        def matched():
            clock_subs = {i.node_name for i in node.get_subscriptions_info_by_topic('/clock')}
            return self.names <= clock_subs and node.count_publishers(
                node.resolve_topic_name(ACK_TOPIC)) >= len(self.names)
        assert self.probe.spin_until(matched, timeout_s), 'lockstep nodes not discovered'
        self.probe.spin_for(0.5)   # both ends of every match
        self.step(self.now_s, timeout_s)

    def run_until(self, t_end_s: float, step_s: float = 0.05, boundaries=None,
                  every=None) -> None:
        """Step up to ``t_end_s``; ``boundaries()`` -> array of times every step must hit."""
        while self.now_s < t_end_s - 1e-9:
            cuts = boundaries() if boundaries is not None else None
            self.step(min(lockstep_next_s(self.now_s, step_s, cuts), t_end_s), every=every)
