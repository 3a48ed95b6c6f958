"""The exceptions of uavbc_ros, in one module (plain Python: no rclpy, no rosbags).

Each is raised by the module named in its docstring and caught by the layers above it; the
command line turns :class:`ConfigError`, :class:`ScheduleError` and :class:`SpecError` into
exit 2 and :class:`SubproblemError` into a solver failure.  The modules that raise them
re-export their names, so ``from uavbc_ros.core.config import ConfigError`` or
``from uavbc_ros.analysis.bag import BagError`` keep working.  (A few private exceptions
that never leave their module, used for control flow, stay where they are.)
"""

from __future__ import annotations


class ConfigError(ValueError):
    """A configuration value, file or key is invalid; the message says which and why."""


class ScheduleError(ValueError):
    """A schedule is malformed (:mod:`.executor_schedule`); the message says why."""


class SubproblemError(RuntimeError):
    """A subproblem solver failed (tau, eta or trajectory step); status in the message."""


class SlotSolveError(RuntimeError):
    """The structured solver (:mod:`.slot_ipm`) did not reach its tolerances."""


class CandidateKernelError(RuntimeError):
    """The compiled kernel and :mod:`.candidate` disagree (parameters or model codes)."""


class UnknownParameterError(ConfigError):
    """An override names a parameter that the node (or no uavbc_ros node) has.

    Raised by :mod:`uavbc_ros.nodes.param_check`.
    """


class SpecError(ValueError):
    """A --key or --values argument is invalid; the message names it (one line).

    Raised by :mod:`uavbc_ros.commands.sweep`.
    """


class BagError(Exception):
    """A bag cannot be read; the message is one line naming the bag.

    Raised by :mod:`uavbc_ros.analysis.bag` and the analyses built on it.
    """


class RepairError(Exception):
    """The bag cannot be repaired; the message is one line naming the bag or file.

    Raised by :mod:`uavbc_ros.analysis.bag_repair`.
    """


class RecorderError(Exception):
    """The recorder cannot start (bad ``bag_dir``, storage or config); one line.

    Raised by :mod:`uavbc_ros.nodes.recorder_node`.
    """


class MissionError(RuntimeError):
    """The mission could not be run (a node failed to start, a timeout).

    Raised by :mod:`uavbc_ros.commands.mission`.
    """
