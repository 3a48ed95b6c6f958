"""Ordered shutdown of the node executables (:mod:`uavbc_ros.nodes.node_main`).

rclpy 7.1's ``Executor.shutdown()`` returns while callbacks still run and the
MultiThreadedExecutor never joins its pool; destroying the node then raced those callbacks
(the planner's rare exit status -11).  These tests hold :func:`stop_executor` to waiting for a
running callback, and every node executable to exit 0 on SIGTERM as on SIGINT.
"""

import signal
import threading
import time

from process_harness import NodeProcess
import pytest
import rclpy
from rclpy.executors import MultiThreadedExecutor

from uavbc_ros.nodes.node_main import stop_executor

pytestmark = pytest.mark.ros


def test_stop_executor_waits_for_a_running_callback():
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node('node_main_probe', context=context)
        executor = MultiThreadedExecutor(num_threads=2, context=context)
        executor.add_node(node)
        started, finished = threading.Event(), threading.Event()
        release = threading.Event()

        def slow():
            if started.is_set():
                return
            started.set()
            # held by the test, not by a sleep: a main thread descheduled for longer than
            # a fixed sleep (a loaded machine) found the callback already finished
            release.wait(timeout=60.0)
            finished.set()
        node.create_timer(0.01, slow)
        end = time.monotonic() + 60.0
        while not started.is_set() and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        assert started.is_set()
        assert not finished.is_set()
        # the callback finishes 0.5 s into stop_executor, which must wait for it
        threading.Timer(0.5, release.set).start()
        stop_executor(executor)
        # the callback has finished before stop_executor returned: destroying is safe now
        assert finished.is_set()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


#: The line each executable logs once its node is up (after its SIGTERM handler is set: a
#: fixed sleep instead raced the imports, which take seconds on a loaded 2-core machine).
STARTED = {'planner': 'planning the mission',
           'backscatter_controller': 'harvest-only until a valid schedule arrives',
           'channel_sim': 'SIMULATED channel', 'vehicle_sim': 'SIMULATED vehicle',
           'setpoint_bridge': 'setpoint stream'}


@pytest.mark.parametrize('exe', sorted(STARTED))
def test_node_exits_0_on_sigterm(tmp_path, exe):
    proc = NodeProcess(exe, tmp_path, {'scenario.duration_s': 10.0} if exe == 'planner'
                       else {})
    proc.start()
    try:
        proc.wait_log(STARTED[exe], timeout_s=60.0)
        time.sleep(0.5)      # spinning, with its timers and subscriptions
        assert proc.alive(), proc.log()
    finally:
        code = proc.kill(signal.SIGTERM)
    assert code == 0, proc.log()
    assert 'Traceback' not in proc.log()


def test_sigusr1_prints_every_thread_stack_and_the_node_keeps_running(tmp_path):
    """What `uavbc mission` sends a node that ignored SIGINT and SIGTERM, before SIGKILL."""
    proc = NodeProcess('channel_sim', tmp_path, {})
    proc.start()
    try:
        proc.wait_log(STARTED['channel_sim'], timeout_s=60.0)
        proc.proc.send_signal(signal.SIGUSR1)
        # the dump is written frame by frame: wait for the main thread's run_node frame
        proc.wait_log('in run_node', timeout_s=30.0)
        assert 'most recent call first' in proc.log()
        assert proc.alive(), proc.log()
    finally:
        code = proc.kill(signal.SIGTERM)
    assert code == 0, proc.log()


def test_planner_interrupted_while_planning_exits_at_once_and_quietly(tmp_path):
    """SIGINT during a long initial plan (N = 8000, seconds): the solve is cancelled.

    The planner exits before the plan is finished (Planner.shutdown stops the BCD at its next
    iteration) and leaves no rclpy task error in the log (the pool is drained before the
    executor's guard condition is destroyed).  N = 8000 takes seconds with the compiled step
    solver, so the plan is still being solved when the signal comes.  The start line names
    the step solver (the compiled one here, built by ``make test``).
    """
    proc = NodeProcess('planner', tmp_path, {'scenario.duration_s': 4000.0})
    proc.start()
    try:
        proc.wait_log('planning the mission', timeout_s=60.0)
        assert 'step solver slot_ipm (compiled' in proc.log()
        time.sleep(0.5)
        assert 'plan 0 published' not in proc.log()      # still solving
    finally:
        code = proc.kill(signal.SIGINT)
    assert code == 0, proc.log()
    # "at once" without a wall-clock bound (that depends on machine load): the process
    # exited before its plan was finished, so the solve was cancelled, not waited for
    assert 'plan 0 published' not in proc.log(), proc.log()
    for text in ('Traceback', 'never retrieved', 'Destroyable'):
        assert text not in proc.log(), proc.log()
