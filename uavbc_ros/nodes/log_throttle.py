"""Log throttling per key (rclpy throttles per call site only), and bounded message text.

rclpy's ``throttle_duration_sec`` keys the throttle on the logging call's source location, so
one helper that logs rejections of several topics lets the first topic's message hide the
others for the whole period.  :class:`KeyedThrottle` keeps one period per key (for example
the topic name) instead.

:func:`bounded` cuts a text that comes from a message (a rejection reason quoting a
``frame_id``, a parse error) to :data:`MAX_MESSAGE_TEXT_CHARS` before it is logged or put
into diagnostics: a 1 MB ``frame_id`` would otherwise write 1 MB log lines.
"""

from __future__ import annotations

import time

#: Longest text taken from a message into a log line or a diagnostics value [characters].
MAX_MESSAGE_TEXT_CHARS = 200


def bounded(text: object, limit: int = MAX_MESSAGE_TEXT_CHARS) -> str:
    """Return ``str(text)`` cut to ``limit`` characters, saying how many were cut."""
    text = str(text)
    if len(text) <= limit:
        return text
    return '{}... ({} more characters)'.format(text[:limit], len(text) - limit)


class KeyedThrottle:
    """At most one ``allow(key) == True`` per ``period_s`` of monotonic time for each key."""

    def __init__(self, period_s: float, clock=time.monotonic):
        """Throttle with period ``period_s`` seconds, measured by ``clock()``."""
        self.period_s = float(period_s)
        self._clock = clock
        self._last: dict[str, float] = {}

    def allow(self, key: str) -> bool:
        """Return True (and start a new period for ``key``) when ``key`` may be logged now."""
        now = self._clock()
        last = self._last.get(key)
        if last is not None and now - last < self.period_s:
            return False
        self._last[key] = now
        return True
