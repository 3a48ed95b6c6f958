"""When the planner node replans, and from which state: the replan policy (no rclpy).

The ``planner`` node feeds this module what it receives (poses, stored energy, the ROS
time, the solve times) and asks it two questions:

* **when** (:class:`ReplanPolicy`): a pose whose distance to the planned position at its
  mission time exceeds ``replan.deviation_m`` requests a replan, at most once per
  ``replan.min_interval_s`` of ROS time (counted from the last request and from the last
  adopted replan), never while a solve runs or waits, and only within the mission
  (0 <= t <= (N + 1) slot_s).  Stale, future and out-of-order poses never get here: the
  node's pose input rejects them (``pose.max_age_s``).
* **from which state** (:func:`replan_state`): the first re-optimised slot k is the current
  one plus a lookahead (:func:`lookahead_slots`: ``replan.min_lookahead_slots``, and in
  free-running time enough slots to cover the expected solve time in ROS time; in lockstep
  ROS time stands still during a solve, so the minimum); the position there is the
  planned q_k shifted by the measured deviation; the energy is the measured stored energy
  plus the planned net harvest from its stamp to slot k (eqs. 7-8, harvest first within a
  slot), clipped to [0, capacity].  None when no slot is left to re-optimise.

The core ``replan`` (``uavbc_ros.core.replanning``) then keeps the slots before k and
re-optimises the rest.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

#: Relative tolerance of the slot index (t = n slot_s falls in slot n despite round-off).
SLOT_EPS = 1e-9


@dataclasses.dataclass(frozen=True)
class ReplanSettings:
    """The node parameters of the policy (``replan.*``)."""

    deviation_m: float = 2.0
    min_interval_s: float = 2.0
    min_lookahead_slots: int = 1


@dataclasses.dataclass(frozen=True)
class Deviation:
    """One pose compared with the plan: mission time [s] and distance [m]."""

    stamp_s: float
    mission_time_s: float
    deviation_m: float


class ReplanPolicy:
    """Deviation statistics and the deviation trigger with its rate limit (module doc)."""

    def __init__(self) -> None:
        """Start with no deviation seen and no replan requested."""
        self.last_replan_s = -math.inf   # ROS time of the last request or adoption [s]
        self.deviation_m = 0.0
        self.max_deviation_m = 0.0
        self._sum_m = 0.0
        self.samples = 0

    @property
    def mean_deviation_m(self) -> float:
        """Mean deviation of the poses compared so far [m] (0 before the first)."""
        return self._sum_m / self.samples if self.samples else 0.0

    def observe(self, deviation: Deviation, settings: ReplanSettings, busy: bool
                ) -> str | None:
        """Count ``deviation``; return the reason of the replan it requests, else None.

        ``busy``: a solve runs or a request waits (no second request then).
        """
        self.deviation_m = deviation.deviation_m
        self.max_deviation_m = max(self.max_deviation_m, deviation.deviation_m)
        self._sum_m += deviation.deviation_m
        self.samples += 1
        if deviation.deviation_m <= settings.deviation_m or busy:
            return None
        if deviation.stamp_s - self.last_replan_s < settings.min_interval_s:
            return None
        self.last_replan_s = deviation.stamp_s
        return 'deviation {:.3g} m at mission time {:.3f} s'.format(
            deviation.deviation_m, deviation.mission_time_s)

    def adopted(self, now_s: float) -> None:
        """Record a replan adopted at ROS time ``now_s``: the rate limit counts from it."""
        self.last_replan_s = now_s


def mission_time_in_range(mission_time_s: float, slot_s: float, num_slots: int) -> bool:
    """Whether a pose at ``mission_time_s`` is within the mission, [0, (N + 1) slot_s]."""
    return 0.0 <= mission_time_s <= (num_slots + 1) * slot_s


def lookahead_slots(settings: ReplanSettings, slot_s: float, solve_wall_s: float,
                    ros_per_wall: float, lockstep: bool) -> int:
    """Slots between the current one and the first re-optimised one.

    At least ``min_lookahead_slots``; in free-running time also 1.5 x the expected solve
    time ``solve_wall_s`` in ROS time (``ros_per_wall``: the clock's speed-up), plus one.
    """
    ahead = int(settings.min_lookahead_slots)
    if not lockstep:
        ahead_s = 1.5 * solve_wall_s * max(ros_per_wall, 1e-3)
        ahead = max(ahead, int(math.ceil(ahead_s / slot_s)) + 1)
    return ahead


def slot_at(mission_time_s: float, slot_s: float) -> int:
    """Slot index n with n slot_s <= t < (n + 1) slot_s (t = n slot_s is in slot n)."""
    return int(math.floor(mission_time_s / slot_s + SLOT_EPS))


def planned_position(q_xy_m: np.ndarray, slot_s: float, mission_time_s: float) -> np.ndarray:
    """Return the reference horizontal position at mission time t (s since start), (2,).

    Linear between q_n (at n slot_s) and q_{n+1}; q_0 before the start, q_N from N slot_s on
    (the final hover slot).
    """
    q = np.asarray(q_xy_m, dtype=float)
    n_last = q.shape[0] - 1
    if mission_time_s <= 0.0:
        return q[0].copy()
    offset = mission_time_s / slot_s
    if offset >= n_last:
        return q[n_last].copy()
    n = int(math.floor(offset))
    frac = offset - n
    return (1.0 - frac) * q[n] + frac * q[n + 1]


def stored_energy_at(stored_j: np.ndarray, slot_s: float, mission_time_s: float) -> float:
    """Planned stored energy at mission time t, linear within a slot.

    ``stored_j[n]`` is the planned energy at n slot_s (n = 0..N + 1).
    """
    last = len(stored_j) - 1
    n = min(max(slot_at(mission_time_s, slot_s), 0), last)
    frac = min(max(mission_time_s / slot_s - n, 0.0), 1.0)
    return float(stored_j[n] + frac * (stored_j[min(n + 1, last)] - stored_j[n]))


def replan_state(q_xy_m: np.ndarray, stored_j: np.ndarray, slot_s: float, capacity_j: float,
                 now_mission_s: float, ahead: int,
                 pose: tuple[float, np.ndarray] | None = None,
                 energy: tuple[float, float] | None = None
                 ) -> tuple[int, np.ndarray, float] | None:
    """Return (k, position [m] (2,), energy [J]) to replan from, or None (nothing left).

    ``q_xy_m``: the current plan (N + 1, 2); ``stored_j``: its planned stored energy at
    n slot_s, n = 0..N + 1; ``now_mission_s``: the mission time of the decision; ``pose``:
    (mission time, xyz) of the measured pose, ``energy``: (mission time, J) of the measured
    stored energy (None: unknown, the plan's values are used).
    """
    n_slots = q_xy_m.shape[0] - 1
    k = slot_at(max(now_mission_s, 0.0), slot_s) + ahead
    if k >= n_slots:
        return None
    offset = np.zeros(2)
    if pose is not None:
        offset = np.asarray(pose[1], dtype=float)[:2] - planned_position(q_xy_m, slot_s,
                                                                         max(pose[0], 0.0))
    position = np.asarray(q_xy_m[k], dtype=float) + offset
    predicted = float(stored_j[k])
    if energy is not None:
        predicted = energy[1] + (predicted - stored_energy_at(stored_j, slot_s,
                                                              max(energy[0], 0.0)))
    return k, position, float(min(max(predicted, 0.0), capacity_j))
