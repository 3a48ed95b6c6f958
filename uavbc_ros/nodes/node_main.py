"""Entry point shared by the node executables: ordered start-up and ordered shutdown.

The usual Jazzy idiom (``rclpy.init()``, ``rclpy.spin(node)``, ``destroy_node()``,
``try_shutdown()``) lets rclpy's own SIGINT handler shut the context down from its signal
thread while callbacks are still running, and in rclpy 7.1 (the Jazzy wheels)
``Executor.shutdown()`` neither waits for running callbacks (it sets the flag it then tests)
nor does ``MultiThreadedExecutor`` join its thread pool.  Entities were then destroyed
under callbacks still using them: "cannot use Destroyable" errors, an ``InvalidHandle`` at
start-up, and, rarely, a segmentation fault at exit (seen in CI as exit status -11).

:func:`run_node` therefore installs its own SIGINT / SIGTERM handlers (rclpy's are not
installed), spins in short ``spin_once`` turns until a signal arrives, and then tears down
in order: spinning stops, callbacks already handed to the executor's threads finish (the
pool is joined), the executor is shut down, the node is destroyed (the planner cancels a
running solve first), and only then is the context shut down.
A second signal during the teardown exits at once (status 130).

After the node is built, its parameter overrides are checked
(:func:`.param_check.check_parameter_overrides`): a ``-p NAME:=VALUE`` (or params-file)
name that no uavbc_ros node has exits with status 2 and one line naming the key and the
closest valid name.  A node with
``use_sim_time`` that has no ``/clock`` after :data:`CLOCK_WAIT_LOG_S` logs once that it is
waiting for it (:func:`watch_clock`).

Started by ``uavbc mission`` (which sets :data:`PARENT_PID_ENV` to its own pid), a node
also asks the kernel for a SIGTERM when its parent dies (``prctl(PR_SET_PDEATHSIG)`` on
Linux), so a SIGKILLed runner leaves no node behind; the SIGTERM takes the same ordered
teardown (the recorder closes its bag).  Nodes started by hand or by ``ros2 launch`` do
not have the variable and are unaffected.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import faulthandler
import os
import signal
import sys
import threading
import time
from typing import Callable

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.executors import Executor, MultiThreadedExecutor, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from .param_check import check_parameter_overrides, UnknownParameterError
from ..core.config import ConfigError

#: Longest wait for work in one executor turn: the latency of reacting to SIGINT / SIGTERM.
SPIN_TURN_S = 0.1
#: Exit status of a second signal during the teardown (128 + SIGINT, as a shell reports it).
FORCED_EXIT_STATUS = 130
#: Environment variable with the pid of a parent whose death must stop the node.
PARENT_PID_ENV = 'UAVBC_STOP_WITH_PARENT_PID'
#: Environment variable: ``single`` spins lockstep nodes with the SingleThreadedExecutor.
LOCKSTEP_EXECUTOR_ENV = 'UAVBC_LOCKSTEP_EXECUTOR'
#: prctl option of Linux: the signal sent to this process when its parent thread exits.
PR_SET_PDEATHSIG = 1
#: Wall time after which a ``use_sim_time`` node without ``/clock`` says it is waiting [s].
CLOCK_WAIT_LOG_S = 1.0


def watch_clock(node: Node, after_s: float = CLOCK_WAIT_LOG_S):
    """Log once "waiting for /clock" when ``node`` uses sim time and no clock came yet.

    Checked every ``after_s`` on the steady clock, first ``after_s`` after the start (a
    mission's first /clock comes within milliseconds: no line then).  The first check
    without a clock logs the line, later ones stay quiet; once the clock is there the node
    logs the ROS time it got and the timer is cancelled.  Returns the timer, or None
    without ``use_sim_time``.
    """
    if not (node.has_parameter('use_sim_time') and node.get_parameter('use_sim_time').value):
        return None
    state = {'waiting': False}
    steady = Clock(clock_type=ClockType.STEADY_TIME)

    def check() -> None:
        now_ns = node.get_clock().now().nanoseconds
        if not state['waiting']:
            if now_ns > 0:
                timer.cancel()
                return
            state['waiting'] = True
            node.get_logger().info('waiting for /clock (use_sim_time is true: ROS time stays 0 '
                                   'until the first /clock message)')
        elif now_ns > 0:
            timer.cancel()
            node.get_logger().info('/clock received: ROS time {:.3f} s'.format(now_ns * 1e-9))

    timer = node.create_timer(after_s, check, clock=steady)
    return timer


def stop_with_parent(stop: Callable[[], None], environ=os.environ) -> bool:
    """Arrange a SIGTERM when the parent named by :data:`PARENT_PID_ENV` dies.

    Returns True when armed.  ``stop()`` is called at once when the parent has died already
    (the child was re-parented before ``prctl`` ran, so the kernel will not signal it).
    Without the variable, off Linux, or if ``prctl`` fails, nothing is done (False).
    """
    text = environ.get(PARENT_PID_ENV, '').strip()
    if not text or not sys.platform.startswith('linux'):
        return False
    try:
        parent = int(text)
        libc = ctypes.CDLL(ctypes.util.find_library('c') or 'libc.so.6', use_errno=True)
        if libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0) != 0:
            return False
    except (ValueError, OSError, AttributeError):
        return False
    if os.getppid() != parent:
        stop()
    return True


#: Longest wait at exit for the reliable readers to acknowledge a node's last samples [s].
ACK_WAIT_S = 1.0


def wait_for_acks(node: Node, timeout_s: float = ACK_WAIT_S) -> None:
    """Wait until every reliable publisher of ``node`` has its samples acknowledged.

    Called at exit, before the node is destroyed: the last samples (e.g. the final
    ``delivered_bits``) then reach a recorder that is stopped after this node.  Bounded
    by ``timeout_s`` in all (a reader that is gone never acknowledges).
    """
    deadline = time.monotonic() + timeout_s
    for pub in list(node.publishers):
        left = deadline - time.monotonic()
        if left <= 0.0:
            return
        if pub.qos_profile.reliability != ReliabilityPolicy.RELIABLE:
            continue
        try:
            pub.wait_for_all_acked(Duration(seconds=left))
        except Exception:   # noqa: BLE001 - a publisher being torn down: nothing to wait for
            continue


def stop_executor(executor: Executor) -> None:
    """Wait until none of ``executor``'s callbacks runs any more, then shut it down.

    rclpy 7.1's ``MultiThreadedExecutor`` keeps its ``ThreadPoolExecutor`` in the private
    attribute ``_executor`` and never shuts it down; it is shut down here, waiting for the
    callbacks already handed to it (queued ones still run: the node is not destroyed yet,
    and cancelling them would leave their coroutines never awaited).  Harmless for the
    single-threaded executor and for rclpy versions that do this themselves.
    """
    pool = getattr(executor, '_executor', None)
    if pool is not None and hasattr(pool, 'shutdown'):
        # first: a finished callback's task triggers the executor's guard condition, which
        # executor.shutdown() destroys ("cannot use Destroyable ... was never retrieved")
        pool.shutdown(wait=True)
    executor.shutdown(timeout_sec=5.0)


def events_executor_wanted(node: Node, threads: int, environ=os.environ) -> bool:
    """Return True when ``node`` is spun by rclpy's EventsExecutor (see :func:`make_executor`)."""
    threads = getattr(node, 'executor_threads', threads)
    if threads > 1 or getattr(node, 'lockstep', None) is None or \
            not getattr(node, 'events_executor_ok', True):
        return False
    return environ.get(LOCKSTEP_EXECUTOR_ENV, 'events').strip().lower() != 'single'


def make_executor(node: Node, threads: int) -> Executor:
    """Create the executor of ``node``: multi-threaded, events (lockstep) or single-threaded.

    A node taking part in lockstep (its ``lockstep`` attribute is set: one tick per
    ``/clock`` step, on the critical path of every step) is spun by the C++
    ``rclpy.experimental.EventsExecutor`` of the Jazzy wheels: it dispatches callbacks
    without rebuilding a Python wait set for every message, which halves the CPU time of
    a lockstep step (docs/execution.md).  ``UAVBC_LOCKSTEP_EXECUTOR=single`` keeps the
    SingleThreadedExecutor (for comparison); so does an rclpy without the EventsExecutor.
    A node may override ``threads`` with its attribute ``executor_threads``, and keep off
    the EventsExecutor (it has no guard conditions and no coroutine callbacks) with
    ``events_executor_ok = False``.
    """
    threads = getattr(node, 'executor_threads', threads)
    if threads > 1:
        return MultiThreadedExecutor(num_threads=threads)
    if events_executor_wanted(node, threads):
        try:
            from rclpy.experimental import EventsExecutor
        except ImportError:
            pass
        else:
            return EventsExecutor()
    return SingleThreadedExecutor()


def run_node(program: str, factory: Callable[[], Node], args: list[str] | None = None, *,
             threads: int = 1, startup_errors: tuple[type[BaseException], ...] = (ConfigError,),
             on_exit: Callable[[Node], int | None] | None = None) -> int:
    """Run the node made by ``factory()`` until SIGINT / SIGTERM; return the exit status.

    ``threads`` > 1 spins a MultiThreadedExecutor with that many threads.  An exception of
    ``startup_errors`` raised by ``factory`` is printed as ``<program>: <message>`` on
    stderr (no traceback) and gives status 2.  ``on_exit(node)`` runs after the executor
    has stopped and before the node is destroyed (close files, report); a non-None return
    value becomes the exit status.
    """
    stop = threading.Event()

    def request_stop(signum, frame):
        if stop.is_set():
            print('{}: second signal during shutdown, exiting at once'.format(program),
                  file=sys.stderr, flush=True)
            os._exit(FORCED_EXIT_STATUS)
        stop.set()

    previous = {sig: signal.signal(sig, request_stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    # SIGUSR1 prints every thread's stack on stderr: `uavbc mission` sends it to a node
    # that ignored SIGINT and SIGTERM, before SIGKILL, so the log shows where it hung
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    stop_with_parent(stop.set)
    node: Node | None = None
    executor: Executor | None = None
    status = 0
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    try:
        try:
            node = factory()
            check_parameter_overrides(node, sys.argv if args is None else args)
        except (UnknownParameterError, *startup_errors) as err:
            print('{}: {}'.format(program, err), file=sys.stderr)
            return 2
        watch_clock(node)
        executor = make_executor(node, threads)
        executor.add_node(node)
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=SPIN_TURN_S)
    finally:
        if executor is not None:
            stop_executor(executor)
        if node is not None:
            wait_for_acks(node)
            if on_exit is not None:
                code = on_exit(node)
                if code is not None:
                    status = code
            node.destroy_node()
        rclpy.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return status
