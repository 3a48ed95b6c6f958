"""The exceptions of the numerical core, in one module.

Each is raised by the module named in its docstring and caught by the layers above it; the
command line turns :class:`ConfigError` and :class:`ScheduleError` into exit 2 and
:class:`SubproblemError` into a solver failure.  The defining modules re-export their
names, so ``from uavbc_ros.core.config import ConfigError`` keeps working.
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
