"""Stamped samples, their zero-order hold, lockstep steps and the as-flown bits (no rclpy).

Accounting by stamps, not by arrival: every integrated sample carries the ROS time it
refers to (:class:`StampedSample`), and the controller integrates an interval with the
sample that was valid at each instant (:class:`SampleHold`, a zero-order hold on the
stamps).  A sample is *fresh* for ``timeout_s`` after its stamp; time not covered by a
fresh sample has no value (``None``): no energy is harvested and no bit is credited for it.

:func:`lockstep_next_s` gives the runner's next ``/clock`` step in lockstep: a fixed step,
cut at every phase boundary of the schedule (slot starts, backscatter starts, Sec. II-B),
so that the commanded mode is constant within each step.

:func:`as_flown_bits` evaluates the model's bits (Lemma 1 rate, eq. 6 with the planner's
mean-power channel) on the positions actually flown, each instant with the latest pose
stamped at or before it.  With a harvest model and buffer parameters it includes the model's
energy causality (eqs. 7-8): slot n harvests P_h at the flown pose for (1 - tau_n) delta_t,
then backscatters for tau_n delta_t while the buffer pays P_c, and a backscatter phase the
buffer cannot pay for is shortened as the controller does (the same
:class:`~.executor_schedule.SlotExecutor` and :class:`~.energy_buffer.EnergyBuffer`).
Without them it integrates the full windows [t_0 + (n + 1 - tau_n) delta_t,
t_0 + (n + 1) delta_t) (no energy limit).  It separates the model's discretisation (the plan
evaluates slot n at q_n while the vehicle moves within the slot) from execution error.
"""

from __future__ import annotations

import bisect
import collections
import dataclasses
import math
from typing import Iterable

import numpy as np

#: Two stamps closer than this are the same instant [s] (ROS time has 1 ns resolution).
STAMP_EPS_S = 1e-9


@dataclasses.dataclass(frozen=True)
class StampedSample:
    """A value and the ROS time ``stamp_s`` it refers to (seconds)."""

    stamp_s: float
    value: float


class SampleHold:
    """Zero-order hold of one stamped sample stream, with a freshness bound.

    ``add`` accepts samples in stamp order (an older or equal stamp than the newest is
    refused: a duplicate or a reordered message).  ``pieces(t0, t1)`` splits [t0, t1) at
    the stamps inside it; each piece carries the value of the newest sample stamped at or
    before its start if that sample is younger than ``timeout_s`` there, else ``None``
    (not covered).  A piece ends at most ``timeout_s`` after its sample's stamp.
    """

    def __init__(self, timeout_s: float, history: int = 256):
        """Empty hold; samples older than ``timeout_s`` at an instant do not cover it."""
        if not (math.isfinite(timeout_s) and timeout_s > 0.0):
            raise ValueError('timeout_s must be a finite number > 0, got {!r}'.format(
                timeout_s))
        self.timeout_s = float(timeout_s)
        self._samples: collections.deque[StampedSample] = collections.deque(maxlen=history)
        self.refused = 0

    @property
    def latest(self) -> StampedSample | None:
        """Return the newest sample (None before the first)."""
        return self._samples[-1] if self._samples else None

    def add(self, sample: StampedSample) -> bool:
        """Keep ``sample``; False (and counted in ``refused``) when not newer than the last."""
        last = self.latest
        if last is not None and sample.stamp_s <= last.stamp_s + STAMP_EPS_S:
            if sample.stamp_s >= last.stamp_s - STAMP_EPS_S and sample.value == last.value:
                return False  # the same sample again (a resent step): not an error
            self.refused += 1
            return False
        self._samples.append(sample)
        return True

    def covers(self, t_s: float) -> bool:
        """Return True when a sample stamped at or after ``t_s`` has arrived."""
        last = self.latest
        return last is not None and last.stamp_s >= t_s - STAMP_EPS_S

    def value_at(self, t_s: float) -> float | None:
        """Value held at ``t_s``: the newest sample stamped <= t_s if fresh there, else None."""
        sample = self._sample_at(t_s)
        if sample is None or t_s - sample.stamp_s >= self.timeout_s - STAMP_EPS_S:
            return None
        return sample.value

    def _sample_at(self, t_s: float) -> StampedSample | None:
        stamps = [s.stamp_s for s in self._samples]
        i = bisect.bisect_right(stamps, t_s + STAMP_EPS_S) - 1
        return self._samples[i] if i >= 0 else None

    def pieces(self, t0_s: float, t1_s: float) -> list[tuple[float, float, float | None]]:
        """Split [t0_s, t1_s) into (start, end, value or None) pieces of constant value."""
        if not t1_s > t0_s:
            return []
        cuts = {t0_s, t1_s}
        for s in self._samples:
            for t in (s.stamp_s, s.stamp_s + self.timeout_s):
                if t0_s < t < t1_s:
                    cuts.add(t)
        edges = sorted(cuts)
        out: list[tuple[float, float, float | None]] = []
        for lo, hi in zip(edges, edges[1:]):
            if hi - lo <= STAMP_EPS_S * 0.5:
                continue
            value = self.value_at(lo)
            if out and out[-1][1] == lo and out[-1][2] == value:
                out[-1] = (out[-1][0], hi, value)
            else:
                out.append((lo, hi, value))
        return out

    def prune(self, before_s: float) -> None:
        """Forget samples not needed for times >= ``before_s`` (keep the one holding there)."""
        while len(self._samples) > 1 and self._samples[1].stamp_s <= before_s + STAMP_EPS_S:
            self._samples.popleft()


class ConstantHold:
    """A hold with one value at every time (tests and callers passing plain numbers)."""

    def __init__(self, value: float | None):
        """Hold ``value`` (None: never covered)."""
        self.value = value

    def pieces(self, t0_s: float, t1_s: float) -> list[tuple[float, float, float | None]]:
        """Return [(t0_s, t1_s, value)] (empty for an empty interval)."""
        return [(t0_s, t1_s, self.value)] if t1_s > t0_s else []


def phase_boundaries_s(start_time_s: float, slot_s: float, tau: Iterable[float]
                       ) -> np.ndarray:
    """Sorted ROS times where the schedule's mode may change (slot and backscatter starts)."""
    tau = np.asarray(list(tau), dtype=float)
    n = np.arange(tau.size, dtype=float)
    slot_starts = start_time_s + n * slot_s
    back_starts = slot_starts + (1.0 - tau) * slot_s
    ends = [start_time_s + tau.size * slot_s]
    return np.unique(np.concatenate([slot_starts, back_starts, ends]))


def lockstep_next_s(now_s: float, step_s: float, boundaries_s: np.ndarray | None) -> float:
    """Next lockstep time after ``now_s``: now + step_s, cut at the first boundary between."""
    nxt = now_s + step_s
    if boundaries_s is not None and len(boundaries_s):
        i = int(np.searchsorted(boundaries_s, now_s + STAMP_EPS_S * 10, side='right'))
        if i < len(boundaries_s) and boundaries_s[i] < nxt - STAMP_EPS_S * 10:
            nxt = float(boundaries_s[i])
    # on the nanosecond grid of builtin_interfaces/Time, so every node sees the same float
    return round(nxt * 1e9) * 1e-9


class FlownHold:
    """Model value at the flown pose held at each instant (``pieces`` as :class:`SampleHold`).

    ``value_of_xy(xy (k, 2), t_s (k,)) -> (k,)`` gives the value at the positions; the
    pieces' mid times ``t_s`` let a caller pick per-slot parameters (e.g. eta_n).  Poses are
    (stamps (m,), xy (m, 2)) in stamp order; before the first pose the first one holds.
    """

    def __init__(self, value_of_xy, pose_stamps_s: np.ndarray, pose_xy_m: np.ndarray):
        """Hold the model values of the pose log (at least one pose)."""
        self._value_of_xy = value_of_xy
        self._stamps = np.asarray(pose_stamps_s, dtype=float)
        self._xy = np.asarray(pose_xy_m, dtype=float).reshape(-1, 2)
        if self._stamps.size == 0:
            raise ValueError('FlownHold needs at least one pose')

    def pieces(self, t0_s: float, t1_s: float) -> list[tuple[float, float, float | None]]:
        """Split [t0_s, t1_s) at the pose stamps; each piece has the value at its pose."""
        if not t1_s > t0_s:
            return []
        edges, idx = _pose_edges(self._stamps, t0_s, t1_s)
        mids = 0.5 * (edges[:-1] + edges[1:])
        values = np.asarray(self._value_of_xy(self._xy[idx], mids), dtype=float)
        return [(float(lo), float(hi), float(v))
                for lo, hi, v in zip(edges[:-1], edges[1:], values)]


def _pose_edges(stamps: np.ndarray, lo: float, hi: float) -> tuple[np.ndarray, np.ndarray]:
    """Edges of [lo, hi) cut at the pose stamps inside, and the pose index of each piece."""
    inner = stamps[(stamps > lo + STAMP_EPS_S) & (stamps < hi - STAMP_EPS_S)]
    edges = np.concatenate([[lo], inner, [hi]])
    idx = np.searchsorted(stamps, edges[:-1] + STAMP_EPS_S, side='right') - 1
    return edges, np.clip(idx, 0, stamps.size - 1)


def as_flown_bits(rate_of_xy, start_time_s: float, slot_s: float, tau: np.ndarray,
                  eta: np.ndarray, pose_stamps_s: np.ndarray, pose_xy_m: np.ndarray,
                  harvest_power_of_xy=None, buffer_params=None,
                  from_s: float | None = None) -> float:
    """Bits of the schedule at the flown positions (module docstring).

    ``rate_of_xy(xy (k, 2), eta (k,)) -> (k,)`` is the model's rate (e.g.
    :func:`uavbc_ros.core.model.downlink_rate_bps` bound to a scenario); poses are
    (stamps (m,), xy (m, 2)) in stamp order.  Before the first pose the first one holds.

    With ``harvest_power_of_xy(xy (k, 2)) -> (k,)`` (e.g.
    :func:`uavbc_ros.core.model.harvest_power_w`, eq. 7) and ``buffer_params``
    (:class:`~.energy_buffer.BufferParams`, eq. 8) the schedule is executed by a
    :class:`~.executor_schedule.SlotExecutor` on the flown positions: the buffer starts with
    ``initial_energy_j`` at ``from_s`` (default: the first pose stamp or t_0, the earlier;
    before t_0 the UB harvests, as the controller) and a backscatter phase it cannot pay for
    is shortened.  Without them the full backscatter windows count (no energy limit).
    Returns NaN without poses.
    """
    stamps = np.asarray(pose_stamps_s, dtype=float)
    xy = np.asarray(pose_xy_m, dtype=float).reshape(-1, 2)
    tau = np.asarray(tau, dtype=float)
    eta = np.asarray(eta, dtype=float)
    if stamps.size == 0:
        return math.nan
    if harvest_power_of_xy is not None and buffer_params is not None:
        return _as_flown_energy_bits(rate_of_xy, harvest_power_of_xy, buffer_params,
                                     start_time_s, slot_s, tau, eta, stamps, xy, from_s)
    total = 0.0
    for n in range(tau.size):
        if tau[n] <= 0.0:
            continue
        lo = start_time_s + (n + 1.0 - tau[n]) * slot_s
        hi = start_time_s + (n + 1.0) * slot_s
        edges, idx = _pose_edges(stamps, lo, hi)
        rates = np.asarray(rate_of_xy(xy[idx], np.full(idx.size, eta[n])), dtype=float)
        total += float(np.sum(rates * np.diff(edges)))
    return total


def _as_flown_energy_bits(rate_of_xy, harvest_power_of_xy, buffer_params, start_time_s,
                          slot_s, tau, eta, stamps, xy, from_s) -> float:
    """:func:`as_flown_bits` with energy causality: a SlotExecutor on the flown poses."""
    from .executor_schedule import phase_at, Schedule, SlotExecutor   # (imports this module)
    schedule = Schedule(float(start_time_s), float(slot_s), 0, tau, eta)
    executor = SlotExecutor(buffer_params)
    executor.set_schedule(schedule)

    def rate(xy_k, t_k):
        eta_k = np.array([phase_at(schedule, float(t)).eta for t in t_k])
        return rate_of_xy(xy_k, eta_k)

    def harvest(xy_k, _t_k):
        return harvest_power_of_xy(xy_k)

    begin = min(float(stamps[0]), schedule.start_time_s) if from_s is None else float(from_s)
    executor.advance(begin, schedule.end_time_s, FlownHold(harvest, stamps, xy),
                     FlownHold(rate, stamps, xy))
    return float(executor.bits.bits)
