"""Cooperative cancellation of one plan: a token checked once per BCD iteration.

A :class:`CancelToken` belongs to one :meth:`.planner.Planner.plan` call.  Cancelling it
stops that call at its next BCD iteration, with status ``cancelled`` and the best plan
found so far (which still meets every true constraint it met when it stopped); later calls
are not affected.  This mirrors a goal handle of a ROS 2 action: the caller that started
the work owns the right to cancel it.
"""

from __future__ import annotations

import threading


class CancelToken:
    """Cancellation flag of one plan call; thread-safe, one-way (cancelled stays set)."""

    def __init__(self) -> None:
        """Create a token that is not cancelled."""
        self._event = threading.Event()

    def cancel(self) -> None:
        """Ask the plan that holds this token to stop at its next BCD iteration."""
        self._event.set()

    @property
    def cancelled(self) -> bool:
        """Tell whether :meth:`cancel` has been called."""
        return self._event.is_set()
