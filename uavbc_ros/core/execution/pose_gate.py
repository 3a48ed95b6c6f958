"""Acceptance test of incoming poses by their stamps (no rclpy; used by the execution nodes).

A pose (already checked for frame and finite position by the node) is rejected when its
stamp is

* stale: older than ``max_age_s`` at the receiver's ROS time ``now_s``;
* in the future: more than ``max_future_s`` ahead of ``now_s``;
* out of order: earlier than the stamp of the last accepted pose.

When the receiver's clock goes backwards (``now_s`` below the previous call's, e.g. a
replayed bag restarting its ``/clock``) the ordering history is forgotten, so that poses of
the new time line are accepted instead of being rejected as out of order for ever.
Before the receiver has a clock (``now_s <= 0``, ``use_sim_time`` without ``/clock``) only
the ordering is checked.  The gate counts rejections and keeps the last reason.
"""

from __future__ import annotations

import math


class PoseGate:
    """Stale / future / out-of-order filter of pose stamps (module docstring)."""

    def __init__(self, max_age_s: float | None = None, max_future_s: float | None = None):
        """``max_age_s`` / ``max_future_s`` in seconds; None disables that check."""
        for name, value in (('max_age_s', max_age_s), ('max_future_s', max_future_s)):
            if value is not None and not (math.isfinite(value) and value > 0.0):
                raise ValueError('{} must be a finite number > 0, got {!r}'.format(name, value))
        self.max_age_s = max_age_s
        self.max_future_s = max_future_s
        self.rejected = 0
        self.last_reason = ''
        self.clock_jumps = 0
        self._last_stamp_s: float | None = None
        self._last_now_s: float | None = None

    @property
    def last_stamp_s(self) -> float | None:
        """Stamp of the last accepted pose [s] (None before the first)."""
        return self._last_stamp_s

    def check(self, stamp_s: float, now_s: float) -> str | None:
        """Return None and remember ``stamp_s`` if the pose is accepted, else the reason."""
        if self._last_now_s is not None and now_s < self._last_now_s:
            self.clock_jumps += 1
            self._last_stamp_s = None
        self._last_now_s = now_s
        reason = None
        if not math.isfinite(stamp_s):
            reason = 'stamp must be finite, got {!r}'.format(stamp_s)
        elif now_s > 0.0 and self.max_age_s is not None and now_s - stamp_s > self.max_age_s:
            reason = 'stale: stamped {:.3f} s, now {:.3f} s (older than {:g} s)'.format(
                stamp_s, now_s, self.max_age_s)
        elif now_s > 0.0 and self.max_future_s is not None and \
                stamp_s - now_s > self.max_future_s:
            reason = 'stamped {:.3f} s in the future (more than {:g} s)'.format(
                stamp_s - now_s, self.max_future_s)
        elif self._last_stamp_s is not None and stamp_s < self._last_stamp_s:
            reason = 'out of order: stamped {:.3f} s before the previous pose'.format(
                self._last_stamp_s - stamp_s)
        if reason is not None:
            self.rejected += 1
            self.last_reason = reason
            return reason
        self._last_stamp_s = stamp_s
        return None
