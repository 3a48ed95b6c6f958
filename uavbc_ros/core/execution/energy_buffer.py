"""Energy buffer of the UB and the delivered-bits integrator (execution side of eq. 7-8).

The buffer integrates harvested power minus the backscatter circuit consumption P_c.  It
never holds less than 0 J nor more than its capacity: energy harvested into a full buffer
is spilled (and counted), and a backscatter phase the stored energy cannot pay for is
shortened to what it can pay for, so energy causality (eq. 8, P1:d) holds by construction
while the UB flies.  No rclpy here: the ``backscatter_controller`` node calls this.
"""

from __future__ import annotations

import dataclasses
import math


@dataclasses.dataclass(frozen=True)
class BufferParams:
    """Parameters of the energy buffer (``buffer.*`` and ``backscatter.circuit_power_w``).

    ``capacity_j`` > 0, 0 <= ``initial_energy_j`` <= ``capacity_j``, ``circuit_power_w`` >=
    0 (P_c of eq. 8).  Invalid values raise ``ValueError`` naming the key.
    """

    capacity_j: float
    initial_energy_j: float
    circuit_power_w: float

    def __post_init__(self) -> None:
        """Validate the values."""
        for name in ('capacity_j', 'initial_energy_j', 'circuit_power_w'):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError('{} must be a finite number, got {!r}'.format(name, value))
        if self.capacity_j <= 0.0:
            raise ValueError('buffer.capacity_j must be > 0, got {!r}'.format(self.capacity_j))
        if not 0.0 <= self.initial_energy_j <= self.capacity_j:
            raise ValueError('buffer.initial_energy_j must be in [0, buffer.capacity_j = {!r}]'
                             ', got {!r}'.format(self.capacity_j, self.initial_energy_j))
        if self.circuit_power_w < 0.0:
            raise ValueError('backscatter.circuit_power_w must be >= 0, got {!r}'.format(
                self.circuit_power_w))


class EnergyBuffer:
    """Stored energy E in [0, capacity], harvested and spent in time intervals.

    ``harvest(duration_s, power_w)`` adds ``power_w * duration_s`` (clipped at the
    capacity); ``backscatter(duration_s)`` spends ``P_c`` per second and returns the
    backscatter time the buffer could pay for, which is shorter than asked when the buffer
    runs empty.
    """

    def __init__(self, params: BufferParams):
        """Start with ``params.initial_energy_j`` stored."""
        self._params = params
        self._energy_j = float(params.initial_energy_j)
        self.harvested_j = 0.0
        self.spilled_j = 0.0
        self.consumed_j = 0.0
        self.min_energy_j = self._energy_j

    @property
    def params(self) -> BufferParams:
        """Return the buffer's parameters."""
        return self._params

    @property
    def energy_j(self) -> float:
        """Energy stored now, in [0, capacity_j]."""
        return self._energy_j

    def harvest(self, duration_s: float, power_w: float) -> float:
        """Harvest ``power_w`` (W, >= 0; negative or NaN is taken as 0) for ``duration_s``.

        Returns the energy stored (J), less than ``power_w * duration_s`` when the buffer
        fills up; the rest is counted in ``spilled_j``.
        """
        duration_s = max(0.0, float(duration_s))
        power_w = float(power_w)
        if not math.isfinite(power_w) or power_w < 0.0:
            power_w = 0.0
        offered_j = power_w * duration_s
        stored_j = min(offered_j, self._params.capacity_j - self._energy_j)
        stored_j = max(0.0, stored_j)
        self._energy_j = min(self._params.capacity_j, self._energy_j + stored_j)
        self.harvested_j += stored_j
        self.spilled_j += offered_j - stored_j
        return stored_j

    def affordable_backscatter_s(self) -> float:
        """Longest backscatter time the stored energy pays for (inf when P_c = 0)."""
        if self._params.circuit_power_w <= 0.0:
            return math.inf
        return self._energy_j / self._params.circuit_power_w

    def backscatter(self, duration_s: float) -> float:
        """Backscatter for up to ``duration_s``; returns the time granted (<= duration_s).

        The granted time is ``min(duration_s, E / P_c)``: a phase the buffer cannot pay
        for is shortened, and the buffer ends at exactly 0 J rather than below it.
        """
        duration_s = max(0.0, float(duration_s))
        granted_s = min(duration_s, self.affordable_backscatter_s())
        spent_j = granted_s * self._params.circuit_power_w
        if granted_s < duration_s:
            spent_j = self._energy_j
        self._energy_j = max(0.0, self._energy_j - spent_j)
        self.consumed_j += spent_j
        self.min_energy_j = min(self.min_energy_j, self._energy_j)
        return granted_s


class DeliveredBits:
    """Cumulative bits delivered over the backscatter link: the integral of rate dt.

    ``add(duration_s, rate_bps)`` integrates one backscatter interval at the rate sample
    valid in it.  With a free-running clock the channel answers a new backscatter command
    one message later, so the rate sample at the head of a backscatter run is still 0 (the
    channel's harvest-mode value): that head is held as *pending* and credited at the first
    positive sample of the same run, but only while the pending time is at most
    ``max_pending_s`` (a channel that takes longer has not answered: the head is dropped).
    ``end_run()`` (a harvest interval) drops pending time that never got a positive sample.
    ``uncovered(duration_s)`` is backscatter time with no fresh rate sample at all (a stale
    or silent channel): it is counted in ``uncovered_s`` and never credited.
    """

    def __init__(self, max_pending_s: float = math.inf) -> None:
        """Start at 0 bits; a run head of more than ``max_pending_s`` is never credited."""
        self.bits = 0.0
        self.pending_s = 0.0
        self.backscatter_s = 0.0
        self.uncovered_s = 0.0
        self.dropped_pending_s = 0.0
        self.max_pending_s = float(max_pending_s)
        self._head_dropped = False

    def add(self, duration_s: float, rate_bps: float) -> float:
        """Integrate ``rate_bps`` over ``duration_s`` of backscatter; returns bits added."""
        duration_s = max(0.0, float(duration_s))
        rate_bps = float(rate_bps)
        self.backscatter_s += duration_s
        if not math.isfinite(rate_bps) or rate_bps <= 0.0:
            if self._head_dropped:
                self.dropped_pending_s += duration_s
                return 0.0
            self.pending_s += duration_s
            if self.pending_s > self.max_pending_s:
                self.dropped_pending_s += self.pending_s
                self.pending_s = 0.0
                self._head_dropped = True
            return 0.0
        added = rate_bps * (duration_s + self.pending_s)
        self.pending_s = 0.0
        self._head_dropped = False
        self.bits += added
        return added

    def uncovered(self, duration_s: float) -> None:
        """Backscatter time without a fresh rate sample: counted, never credited."""
        duration_s = max(0.0, float(duration_s))
        self.backscatter_s += duration_s
        self.uncovered_s += duration_s
        self.pending_s = 0.0
        self._head_dropped = True

    def end_run(self) -> None:
        """End a backscatter run: forget pending time that never saw a positive rate."""
        self.pending_s = 0.0
        self._head_dropped = False
