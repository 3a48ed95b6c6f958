"""An executor spun in a background thread and stopped in order (in-process node tests).

``threading.Thread(target=executor.spin)`` followed by ``executor.shutdown()`` and
``destroy_node()`` destroys nodes under callbacks still running: rclpy 7.1's
``Executor.shutdown()`` does not wait for them and ``MultiThreadedExecutor`` never joins its
thread pool (see :mod:`uavbc_ros.nodes.node_main`).  A callback then raised
``InvalidHandle`` in the spin thread.  :class:`SpinThread` tears down as ``run_node`` does:
spinning stops, the spin thread is joined, the callbacks handed to the pool finish, then
the executor is shut down; only after :meth:`SpinThread.stop` may the nodes be destroyed.
"""

import threading

from uavbc_ros.nodes.node_main import stop_executor

SPIN_TURN_S = 0.05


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
