"""In-process ROS for node tests: a private context, a spinning executor, a probe node.

``threading.Thread(target=executor.spin)`` followed by ``executor.shutdown()`` and
``destroy_node()`` destroys nodes under callbacks still running: rclpy 7.1's
``Executor.shutdown()`` does not wait for them and ``MultiThreadedExecutor`` never joins its
thread pool (see :mod:`uavbc_ros.nodes.node_main`).  A callback then raised
``InvalidHandle`` in the spin thread.  :class:`SpinThread` tears down as ``run_node`` does:
spinning stops, the spin thread is joined, the callbacks handed to the pool finish, then
the executor is shut down; only after :meth:`SpinThread.stop` may the nodes be destroyed.
:class:`InProcessRos` does all of it in :meth:`InProcessRos.close`.
"""

import re
import threading
import time

import rclpy
from rclpy.executors import MultiThreadedExecutor
from rclpy.parameter import Parameter

from uavbc_ros.nodes.node_main import stop_executor

SPIN_TURN_S = 0.05


def namespace_of(request, limit: int | None = None) -> str:
    """Return a ROS namespace of the test's own (nothing latched by another reaches it).

    ``limit``: at most that many characters of the test's name.
    """
    return '/' + re.sub('[^a-z0-9_]', '_', request.node.name.lower())[:limit]


def wait_for(predicate, timeout_s: float = 60.0, every=None) -> bool:
    """Poll ``predicate`` until it holds or ``timeout_s`` passes; ``every()`` on each turn."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if predicate():
            return True
        if every is not None:
            every()
        time.sleep(0.02)
    return bool(predicate())


class SpinThread:
    """Spin ``executor`` in short turns in a daemon thread until :meth:`stop`."""

    def __init__(self, executor):
        """Start spinning ``executor``."""
        self.executor = executor
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True, name='spin')
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set() and self.executor.context.ok():
            self.executor.spin_once(timeout_sec=SPIN_TURN_S)

    def stop(self) -> None:
        """Stop spinning and wait until no callback of the executor runs any more."""
        self._stop.set()
        self._thread.join(timeout=30.0)
        stop_executor(self.executor)


class InProcessRos:
    """A private context, a MultiThreadedExecutor on a :class:`SpinThread`, a probe node.

    Nodes given to :meth:`add` (or made by :meth:`add_planner`) and entities given to
    :meth:`own` (action clients: rclpy's ``destroy_node`` leaves waitables alone) are
    destroyed by :meth:`close`, after the executor has stopped.
    """

    def __init__(self, namespace: str):
        """Create the context, the probe node in ``namespace`` and start spinning."""
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.namespace = namespace
        self.executor = MultiThreadedExecutor(num_threads=4, context=self.context)
        self.probe = rclpy.create_node('probe', namespace=namespace, context=self.context)
        self.executor.add_node(self.probe)
        self.nodes = []
        self._owned = []
        self._spin = SpinThread(self.executor)

    def add(self, node):
        """Spin ``node`` too; :meth:`close` destroys it."""
        self.executor.add_node(node)
        self.nodes.append(node)
        return node

    def add_planner(self, **overrides):
        """Add a planner node; ``a__b=value`` overrides parameter ``a.b``."""
        from uavbc_ros.nodes.planner_node import PlannerNode

        params = [Parameter(k.replace('__', '.'), value=v) for k, v in overrides.items()]
        return self.add(PlannerNode(context=self.context, parameter_overrides=params,
                                    namespace=self.namespace))

    def own(self, entity):
        """Destroy ``entity`` (it has ``destroy()``) in :meth:`close`, before the nodes."""
        self._owned.append(entity)
        return entity

    def close(self) -> None:
        """Stop spinning, destroy what was owned, every node and the probe, shut down."""
        self._spin.stop()
        for entity in self._owned:
            entity.destroy()
        for node in self.nodes + [self.probe]:
            node.destroy_node()
        rclpy.try_shutdown(context=self.context)
