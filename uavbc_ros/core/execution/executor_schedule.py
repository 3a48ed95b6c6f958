"""Slot-by-slot execution of a (tau, eta) schedule in real time (Sec. II-B, eqs. 7-8).

Time convention (``docs/model.md``): slot n of a schedule with mission start t_0 and slot
length delta_t spans [t_0 + n delta_t, t_0 + (n + 1) delta_t), n = 0..N.  Inside slot n the
UB first harvests for (1 - tau_n) delta_t, then backscatters with reflection coefficient
eta_n for tau_n delta_t (harvest first, so the plan's per-slot energy causality, eq. 8 as
read in docs/model.md D3, can be met in real time).  Before t_0 and after the last slot the
UB only harvests (the safe mode); those phases report slot -1 and slot N + 1.

:class:`SlotExecutor` combines the schedule with the :class:`~.energy_buffer.EnergyBuffer`
and :class:`~.energy_buffer.DeliveredBits`: ``advance(t0, t1, ...)`` integrates the exact
phase pieces of an interval, whatever the caller's tick rate.  No rclpy here.

:class:`Schedule`, :class:`Mode` and :class:`Command` are the package's one definition of
these concepts; :mod:`uavbc_ros.nodes.conversions` converts them to and from messages (and
re-exports them).  ``num_slots`` is N everywhere, as ``Scenario.num_slots``; the N + 1
entries of ``tau`` and ``eta`` are ``num_points``.
"""

from __future__ import annotations

import dataclasses
import enum
import math

import numpy as np

from .energy_buffer import BufferParams, DeliveredBits, EnergyBuffer
from .stamped import ConstantHold
from ..errors import ScheduleError  # noqa: F401  (defined there, re-exported)


class Mode(enum.IntEnum):
    """Operating mode of the UB within a slot, as sent on ``backscatter/command`` (``mode``)."""

    HARVEST = 0
    BACKSCATTER = 1


def slot_index_at(t_s: float, start_time_s: float, slot_s: float, num_slots: int
                  ) -> int | None:
    """Slot n with start + n slot_s <= t < start + (n + 1) slot_s, or None outside 0..N.

    ``num_slots`` is N: the executed slots are 0..N (slot N is the final hover).
    """
    if not math.isfinite(t_s):
        return None
    offset = (t_s - start_time_s) / slot_s
    # A tiny tolerance so that t = start + n slot_s (float round-off) falls in slot n.
    index = int(math.floor(offset + 1e-9))
    if index < 0 or index > num_slots:
        return None
    return index


@dataclasses.dataclass(frozen=True)
class Schedule:
    """Per-slot time split and reflection coefficient of one plan (``schedule`` topic).

    ``tau`` and ``eta`` have shape (N + 1,): one entry per executed slot 0..N.
    ``start_time_s`` is the mission start t_0 on the ROS clock (seconds), ``slot_s`` is
    delta_t and ``plan_id`` counts replans.  ``stamp_ns`` is the plan stamp (ROS time in
    ns, equal to the ``header.stamp`` of the plan's nav_msgs/Path; None when unknown, as in
    the legacy Float64MultiArray layout) and ``frame_id`` the plan's frame.
    """

    start_time_s: float
    slot_s: float
    plan_id: int
    tau: np.ndarray
    eta: np.ndarray
    stamp_ns: int | None = None
    frame_id: str = ''

    def __post_init__(self):
        """Refuse an array as ``plan_id`` (fields are start, slot, plan_id, tau, eta)."""
        if np.ndim(self.plan_id) != 0:
            raise TypeError('Schedule(start_time_s, slot_s, plan_id, tau, eta, ...): plan_id '
                            'must be a whole number, got an array')

    @property
    def num_slots(self) -> int:
        """N = T / delta_t, as ``Scenario.num_slots`` (the arrays have N + 1 entries)."""
        return int(np.shape(self.tau)[0]) - 1

    @property
    def num_points(self) -> int:
        """N + 1: the entries of ``tau`` and ``eta``, i.e. the executed slots 0..N."""
        return int(np.shape(self.tau)[0])

    @property
    def end_time_s(self) -> float:
        """t_0 + (N + 1) delta_t, when the last (hover) slot N ends."""
        return self.start_time_s + self.num_points * self.slot_s

    def slot_start_s(self, n: int) -> float:
        """Start time of slot n."""
        return self.start_time_s + n * self.slot_s

    def backscatter_start_s(self, n: int) -> float:
        """Start of the backscatter phase of slot n: t_0 + (n + 1 - tau_n) delta_t."""
        return self.start_time_s + (n + 1.0 - float(self.tau[n])) * self.slot_s

    def slot_index(self, t_s: float) -> int | None:
        """Slot n containing ROS time ``t_s``; None before the start or after the end."""
        return slot_index_at(t_s, self.start_time_s, self.slot_s, self.num_slots)


def validate_schedule(schedule: Schedule, eta_max: float,
                      expected_slots: int | None = None) -> Schedule:
    """Check a schedule and return it with float arrays; raise :class:`ScheduleError`.

    Checks: finite start time, slot_s > 0, tau and eta 1-D of equal length >= 1, no NaN or
    infinity, 0 <= tau_n <= 1 (P1:g), 0 <= eta_n <= eta_max (P1:h), and, when
    ``expected_slots`` (N, as ``num_slots``) is given, N + 1 entries.
    """
    tau = np.asarray(schedule.tau, dtype=float)
    eta = np.asarray(schedule.eta, dtype=float)
    if not math.isfinite(schedule.start_time_s):
        raise ScheduleError('start time is not finite: {!r}'.format(schedule.start_time_s))
    if not math.isfinite(schedule.slot_s) or schedule.slot_s <= 0.0:
        raise ScheduleError('slot_s must be > 0, got {!r}'.format(schedule.slot_s))
    if tau.ndim != 1 or eta.ndim != 1 or tau.size == 0 or tau.size != eta.size:
        raise ScheduleError('tau and eta must be two 1-D arrays of the same length >= 1, '
                            'got shapes {} and {}'.format(tau.shape, eta.shape))
    if expected_slots is not None and tau.size != expected_slots + 1:
        raise ScheduleError('schedule has {} entries but a plan of N = {} slots needs '
                            'N + 1 = {}'.format(tau.size, expected_slots, expected_slots + 1))
    for name, values in (('tau', tau), ('eta', eta)):
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            raise ScheduleError('{}[{}] is not finite'.format(name, int(bad[0])))
    bad = np.flatnonzero((tau < 0.0) | (tau > 1.0))
    if bad.size:
        raise ScheduleError('tau[{}] = {!r} is outside [0, 1]'.format(
            int(bad[0]), float(tau[bad[0]])))
    bad = np.flatnonzero((eta < 0.0) | (eta > eta_max))
    if bad.size:
        raise ScheduleError('eta[{}] = {!r} is outside [0, eta_max = {!r}]'.format(
            int(bad[0]), float(eta[bad[0]]), float(eta_max)))
    return dataclasses.replace(schedule, tau=tau, eta=eta, start_time_s=float(
        schedule.start_time_s), slot_s=float(schedule.slot_s), plan_id=int(schedule.plan_id))


@dataclasses.dataclass(frozen=True)
class Phase:
    """One constant-mode piece of time [start_s, end_s) in slot ``slot``."""

    slot: int
    mode: Mode
    eta: float
    start_s: float
    end_s: float

    @property
    def duration_s(self) -> float:
        """Return end_s - start_s."""
        return self.end_s - self.start_s


def phase_at(schedule: Schedule | None, t_s: float) -> Phase:
    """Return the phase containing ``t_s`` (harvest-only before start, after end, None)."""
    if schedule is None:
        return Phase(-1, Mode.HARVEST, 0.0, -math.inf, math.inf)
    if t_s < schedule.start_time_s:
        return Phase(-1, Mode.HARVEST, 0.0, -math.inf, schedule.start_time_s)
    if t_s >= schedule.end_time_s:
        return Phase(schedule.num_points, Mode.HARVEST, 0.0, schedule.end_time_s, math.inf)
    n = min(schedule.num_slots,
            int(math.floor((t_s - schedule.start_time_s) / schedule.slot_s)))
    slot_start = schedule.slot_start_s(n)
    slot_end = schedule.slot_start_s(n + 1)
    switch = schedule.backscatter_start_s(n)
    if t_s < switch:
        return Phase(n, Mode.HARVEST, 0.0, slot_start, switch)
    return Phase(n, Mode.BACKSCATTER, float(schedule.eta[n]), switch, slot_end)


def segments(schedule: Schedule | None, t0_s: float, t1_s: float) -> list[Phase]:
    """Split [t0_s, t1_s) into the schedule's constant-mode pieces, in time order.

    The pieces cover the interval exactly (up to rounding); zero-length phases (tau_n = 0
    or 1) are left out.
    """
    if not t1_s > t0_s:
        return []
    if schedule is None:
        return [Phase(-1, Mode.HARVEST, 0.0, t0_s, t1_s)]
    out: list[Phase] = []
    start, end = schedule.start_time_s, schedule.end_time_s
    if t0_s < start:
        out.append(Phase(-1, Mode.HARVEST, 0.0, t0_s, min(t1_s, start)))
    if t1_s > start and t0_s < end:
        last = schedule.num_slots
        n_first = min(last, max(0, int(math.floor((t0_s - start) / schedule.slot_s))))
        n_last = min(last, max(0, int(math.floor((t1_s - start) / schedule.slot_s))))
        for n in range(n_first, n_last + 1):
            slot_start = schedule.slot_start_s(n)
            slot_end = schedule.slot_start_s(n + 1)
            switch = min(slot_end, max(slot_start, schedule.backscatter_start_s(n)))
            pieces = ((slot_start, switch, Mode.HARVEST, 0.0),
                      (switch, slot_end, Mode.BACKSCATTER, float(schedule.eta[n])))
            for lo, hi, mode, eta in pieces:
                lo, hi = max(lo, t0_s), min(hi, t1_s)
                if hi > lo:
                    out.append(Phase(n, mode, eta, lo, hi))
    if t1_s > end:
        out.append(Phase(schedule.num_points, Mode.HARVEST, 0.0, max(t0_s, end), t1_s))
    return out


@dataclasses.dataclass(frozen=True)
class Command:
    """What the UB does now (``backscatter/command``): ``mode``, ``eta`` and ``slot``.

    ``eta`` is 0 when harvesting; ``slot`` is n (-1 before the mission, N + 1 after it, as
    :class:`Phase`; the message carries max(0, slot)).  ``stamp_s`` is the ROS time from
    which the command holds and ``plan_id`` the plan it executes (None / 0 when unknown,
    as in the legacy Float64MultiArray layout).
    """

    mode: Mode
    eta: float
    slot: int
    stamp_s: float | None = None
    plan_id: int = 0

    @property
    def slot_index(self) -> int:
        """Return ``slot`` (the name the message conversions used)."""
        return self.slot


@dataclasses.dataclass(frozen=True)
class AdvanceReport:
    """What one :meth:`SlotExecutor.advance` call did.

    ``backscatter_s`` is the time actually backscattered, ``shortened_s`` the scheduled
    backscatter time the buffer could not pay for, ``held_s`` the scheduled backscatter
    time the caller's safety hold turned into harvesting, ``harvested_j`` the energy stored
    and ``bits`` the bits delivered in the interval; ``uncovered_s`` is backscatter time
    with no fresh rate sample (no bit credited) and ``unpowered_s`` harvest time with no
    fresh harvested-power sample (nothing stored).
    """

    command: Command
    backscatter_s: float
    shortened_s: float
    held_s: float
    harvested_j: float
    bits: float
    uncovered_s: float = 0.0
    unpowered_s: float = 0.0


class SlotExecutor:
    """Executes a :class:`Schedule` against an energy buffer, interval by interval.

    Rules:

    * harvest pieces store ``harvest_power_w`` (the channel's harvestable DC power);
    * backscatter pieces spend P_c and deliver ``rate_bps``; when the buffer cannot pay for
      a piece it is shortened (``shortened_s``) and the UB harvests for the rest of that
      slot's backscatter phase (the slot stays in harvest mode, no chattering);
    * with ``allow_backscatter=False`` (no fresh pose, safety hold) backscatter pieces are
      harvested instead and counted in ``held_s``.
    """

    def __init__(self, params: BufferParams, max_pending_s: float = math.inf):
        """Empty executor (no schedule: harvest-only) with a buffer at its initial energy.

        ``max_pending_s`` bounds the head of a backscatter run that waits for its first
        positive rate sample (:class:`~.energy_buffer.DeliveredBits`).
        """
        self.buffer = EnergyBuffer(params)
        self.bits = DeliveredBits(max_pending_s)
        self.schedule: Schedule | None = None
        self.shortened_total_s = 0.0
        self.held_total_s = 0.0
        self.uncovered_total_s = 0.0
        self.unpowered_total_s = 0.0
        self.last_shortened_slot = -1
        self.last_shortened_s = 0.0
        self._exhausted: tuple[int, int] | None = None

    def set_schedule(self, schedule: Schedule | None) -> None:
        """Adopt a (validated) schedule; takes effect for the next interval."""
        self.schedule = schedule

    def _slot_key(self, slot: int) -> tuple[int, int]:
        plan_id = self.schedule.plan_id if self.schedule is not None else -1
        return (plan_id, slot)

    def command_at(self, t_s: float, allow_backscatter: bool = True) -> Command:
        """Command for time ``t_s``: the scheduled phase unless held or exhausted."""
        phase = phase_at(self.schedule, t_s)
        if (phase.mode == Mode.BACKSCATTER and allow_backscatter
                and self._exhausted != self._slot_key(phase.slot)):
            return Command(Mode.BACKSCATTER, phase.eta, phase.slot)
        return Command(Mode.HARVEST, 0.0, phase.slot)

    def advance(self, t0_s: float, t1_s: float, harvest_power_w, rate_bps,
                allow_backscatter: bool = True) -> AdvanceReport:
        """Integrate [t0_s, t1_s); returns what happened.

        ``harvest_power_w`` and ``rate_bps`` are numbers (constant over the interval) or
        holds with a ``pieces(t0, t1)`` method (:class:`~.stamped.SampleHold`): each
        schedule piece is then cut at the sample stamps and integrated with the sample
        valid there.  A piece without a fresh sample (value None) stores no energy
        (``unpowered_s``) or credits no bit (``uncovered_s``; the circuit power is still
        spent: the UB backscatters as commanded).
        """
        harvest = harvest_power_w if hasattr(harvest_power_w, 'pieces') \
            else ConstantHold(harvest_power_w)
        rate = rate_bps if hasattr(rate_bps, 'pieces') else ConstantHold(rate_bps)
        totals = {'backscatter_s': 0.0, 'shortened_s': 0.0, 'held_s': 0.0,
                  'harvested_j': 0.0, 'bits': 0.0, 'uncovered_s': 0.0, 'unpowered_s': 0.0}
        for piece in segments(self.schedule, t0_s, t1_s):
            if piece.mode == Mode.HARVEST or not allow_backscatter:
                if piece.mode != Mode.HARVEST:
                    totals['held_s'] += piece.duration_s
                self._harvest(harvest, piece.start_s, piece.end_s, totals)
                self.bits.end_run()
                continue
            key = self._slot_key(piece.slot)
            for lo, hi, value in rate.pieces(piece.start_s, piece.end_s):
                duration = hi - lo
                if self._exhausted == key:
                    totals['shortened_s'] += duration
                    self._note_shortened(piece.slot, duration)
                    self._harvest(harvest, lo, hi, totals)
                    continue
                granted = self.buffer.backscatter(duration)
                totals['backscatter_s'] += granted
                if value is None:
                    self.bits.uncovered(granted)
                    totals['uncovered_s'] += granted
                else:
                    totals['bits'] += self.bits.add(granted, value)
                if granted < duration:
                    self._exhausted = key
                    rest = duration - granted
                    totals['shortened_s'] += rest
                    self._note_shortened(piece.slot, rest)
                    self._harvest(harvest, lo + granted, hi, totals)
                    self.bits.end_run()
        self.shortened_total_s += totals['shortened_s']
        self.held_total_s += totals['held_s']
        self.uncovered_total_s += totals['uncovered_s']
        self.unpowered_total_s += totals['unpowered_s']
        return AdvanceReport(self.command_at(t1_s, allow_backscatter), **totals)

    def _harvest(self, hold, t0_s: float, t1_s: float, totals: dict) -> None:
        for lo, hi, value in hold.pieces(t0_s, t1_s):
            if value is None:
                totals['unpowered_s'] += hi - lo
            else:
                totals['harvested_j'] += self.buffer.harvest(hi - lo, value)

    def _note_shortened(self, slot: int, duration_s: float) -> None:
        if slot != self.last_shortened_slot:
            self.last_shortened_slot = slot
            self.last_shortened_s = 0.0
        self.last_shortened_s += duration_s
