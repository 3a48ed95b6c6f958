"""Kinematic UB model following a time-stamped plan (SIMULATION; no rclpy).

A plan is the list of positions q_0..q_N with the times t_n = t_0 + n delta_t at which the
UB should be there (``docs/model.md``).  :func:`reference_at` interpolates it linearly in
time and returns the feed-forward velocity (q_{n+1} - q_n) / (t_{n+1} - t_n) of the current
leg; before t_0 the reference holds q_0 and after t_N it holds q_N, both at rest.

:class:`KinematicVehicle` is a point mass whose ground velocity is the commanded velocity
(feed-forward plus position-error feedback ``position_gain_per_s * (q_ref - q)``) plus a
disturbance (constant wind plus a seeded first-order Gauss-Markov gust), with the resulting
ground speed limited to V_max = ``scenario.max_speed_mps`` (eq. 1): the autopilot's
ground-speed limit.  The disturbance is the part of the wind the vehicle's velocity loop
does not reject, so it moves the vehicle off the plan (a steady error wind / gain while
hovering), which is what makes the planner replan.  With ``vehicle.max_accel_mps2`` > 0
the follower's air velocity changes by at most that many m/s per second and it steers to
the plan with its corners blended (:func:`blended_reference_at`): a plan that meets the
same ``scenario.max_accel_mps2`` is tracked, an unlimited plan (velocity jumps of tens of
m/s between slots) lags behind.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np


@dataclasses.dataclass(frozen=True)
class TimedPath:
    """Waypoints ``q_xy_m`` (K, 2) to be reached at strictly increasing ``times_s`` (K,)."""

    times_s: np.ndarray
    q_xy_m: np.ndarray
    altitude_m: float = 0.0

    def __post_init__(self) -> None:
        """Validate shapes, finiteness and monotonic time."""
        times = np.asarray(self.times_s, dtype=float)
        q = np.asarray(self.q_xy_m, dtype=float)
        if times.ndim != 1 or times.size < 1 or q.shape != (times.size, 2):
            raise ValueError('a timed path needs times (K,) and positions (K, 2) with K >= 1,'
                             ' got shapes {} and {}'.format(times.shape, q.shape))
        if not (np.all(np.isfinite(times)) and np.all(np.isfinite(q))
                and math.isfinite(self.altitude_m)):
            raise ValueError('a timed path must be finite')
        if times.size > 1 and not np.all(np.diff(times) > 0.0):
            raise ValueError('the waypoint times of a path must increase strictly')
        object.__setattr__(self, 'times_s', times)
        object.__setattr__(self, 'q_xy_m', q)

    @classmethod
    def from_slots(cls, start_time_s: float, slot_s: float, q_xy_m: np.ndarray,
                   altitude_m: float = 0.0) -> 'TimedPath':
        """Path with t_n = start_time_s + n slot_s (the plan's stamps)."""
        q = np.asarray(q_xy_m, dtype=float)
        return cls(start_time_s + slot_s * np.arange(len(q)), q, altitude_m)


def reference_at(path: TimedPath, t_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Return the reference position (2,) and feed-forward velocity (2,) at ``t_s``."""
    times, q = path.times_s, path.q_xy_m
    if times.size == 1 or t_s <= times[0]:
        return q[0].copy(), np.zeros(2)
    if t_s >= times[-1]:
        return q[-1].copy(), np.zeros(2)
    k = int(np.searchsorted(times, t_s, side='right')) - 1
    k = min(max(k, 0), times.size - 2)
    dt = times[k + 1] - times[k]
    velocity = (q[k + 1] - q[k]) / dt
    return q[k] + velocity * (t_s - times[k]), velocity


def blended_reference_at(path: TimedPath, t_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Return the reference of an acceleration-limited follower: the plan, corners blended.

    Around each waypoint time t_n the velocity changes linearly from the leg before, v_{n-1}
    (0 before t_0), to the leg after, v_n (0 after t_N), over [t_n - w_n, t_n + w_n] with
    w_n half the shorter adjacent leg (or slot): a parabolic blend, the standard way a
    trajectory generator turns a corner of a piecewise-linear path.  It needs an
    acceleration of |v_n - v_{n-1}| / (2 w_n), which is |q_{n+1} - 2 q_n + q_{n-1}| /
    delta_t^2 on a uniform slot grid: a plan that meets scenario.max_accel_mps2 (docs/model.md
    D11) is flown exactly by a vehicle with that acceleration, and stays within
    a_max delta_t^2 / 8 of the linear reference of :func:`reference_at`.
    """
    times, q = path.times_s, path.q_xy_m
    if times.size == 1:
        return q[0].copy(), np.zeros(2)
    dts = np.diff(times)
    legs = np.diff(q, axis=0) / dts[:, None]
    # the waypoint whose blend window contains t_s (windows do not overlap)
    k = int(np.searchsorted(times, t_s))
    for n in (k - 1, k):
        if not 0 <= n < times.size:
            continue
        w = 0.5 * min(dts[n - 1] if n > 0 else dts[0], dts[n] if n < dts.size else dts[-1])
        if abs(t_s - times[n]) < w:
            v_in = legs[n - 1] if n > 0 else np.zeros(2)
            v_out = legs[n] if n < legs.shape[0] else np.zeros(2)
            s = t_s - (times[n] - w)
            start = q[n] - v_in * w
            return (start + v_in * s + (v_out - v_in) * (s * s / (4.0 * w)),
                    v_in + (v_out - v_in) * (s / (2.0 * w)))
    return reference_at(path, t_s)


def limit_speed(velocity_mps: np.ndarray, max_speed_mps: float) -> np.ndarray:
    """Scale ``velocity_mps`` (2,) or (3,) down so its norm is at most ``max_speed_mps``."""
    v = np.asarray(velocity_mps, dtype=float)
    speed = float(np.linalg.norm(v))
    if speed > max_speed_mps > 0.0:
        return v * (max_speed_mps / speed)
    if max_speed_mps <= 0.0:
        return np.zeros_like(v)
    return v


def tracking_velocity(path: TimedPath, t_s: float, position_xy_m: np.ndarray | None,
                      position_gain_per_s: float, max_speed_mps: float
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Return the reference position and command v_ff + k_p (q_ref - q), speed-limited.

    Without a position (``None``) the command is the feed-forward velocity alone.
    """
    q_ref, v_ff = reference_at(path, t_s)
    v = v_ff.copy()
    if position_xy_m is not None:
        v = v + position_gain_per_s * (q_ref - np.asarray(position_xy_m, dtype=float))
    return q_ref, limit_speed(v, max_speed_mps)


@dataclasses.dataclass(frozen=True)
class VehicleParams:
    """Parameters of the simulated vehicle (``vehicle.*`` node parameters).

    ``wind_mps`` (2,) constant disturbance velocity [vx, vy] (ENU); ``gust_std_mps``
    stationary standard deviation of each gust component and ``gust_time_constant_s`` its
    correlation time (first-order Gauss-Markov); ``position_gain_per_s`` the feedback gain;
    ``max_step_s`` the longest Euler sub-step; ``max_accel_mps2`` the largest change of
    the vehicle's air velocity per second (``vehicle.max_accel_mps2``; 0: unlimited, the
    velocity is the command at once).  With a limit the follower tracks the blended
    reference of :func:`blended_reference_at`.
    """

    max_speed_mps: float
    wind_mps: tuple[float, float] = (0.0, 0.0)
    gust_std_mps: float = 0.0
    gust_time_constant_s: float = 2.0
    position_gain_per_s: float = 1.0
    max_step_s: float = 0.01
    max_accel_mps2: float = 0.0

    def __post_init__(self) -> None:
        """Validate ranges; the message names the parameter."""
        checks = (('scenario.max_speed_mps', self.max_speed_mps, 0.0, True),
                  ('vehicle.gust_std_mps', self.gust_std_mps, 0.0, False),
                  ('vehicle.gust_time_constant_s', self.gust_time_constant_s, 0.0, True),
                  ('vehicle.position_gain_per_s', self.position_gain_per_s, 0.0, False),
                  ('vehicle.max_step_s', self.max_step_s, 0.0, True),
                  ('vehicle.max_accel_mps2', self.max_accel_mps2, 0.0, False))
        for name, value, low, strict in checks:
            if not math.isfinite(value) or (value <= low if strict else value < low):
                raise ValueError('{} must be {} {:g}, got {!r}'.format(
                    name, '>' if strict else '>=', low, value))
        wind = tuple(float(v) for v in self.wind_mps)
        if len(wind) != 2 or not all(math.isfinite(v) for v in wind):
            raise ValueError('vehicle.wind_mps must be [vx, vy] of finite numbers, got '
                             '{!r}'.format(self.wind_mps))
        object.__setattr__(self, 'wind_mps', wind)


class GustProcess:
    """Seeded first-order Gauss-Markov gust, exact discretisation.

    g(t + dt) = a g(t) + std sqrt(1 - a^2) w, a = exp(-dt / T_c), w ~ N(0, I_2); starts
    from its stationary distribution.
    """

    def __init__(self, std_mps: float, time_constant_s: float, rng: np.random.Generator):
        """Gust of stationary standard deviation ``std_mps`` per axis."""
        self._std = float(std_mps)
        self._tc = float(time_constant_s)
        self._rng = rng
        self.value_mps = self._std * rng.standard_normal(2) if self._std > 0 else np.zeros(2)

    def step(self, dt_s: float) -> np.ndarray:
        """Advance by ``dt_s`` and return the gust velocity (2,)."""
        if self._std > 0.0 and dt_s > 0.0:
            a = math.exp(-dt_s / self._tc)
            self.value_mps = (a * self.value_mps
                              + self._std * math.sqrt(1.0 - a * a)
                              * self._rng.standard_normal(2))
        return self.value_mps


class KinematicVehicle:
    """Point-mass UB tracking a :class:`TimedPath` (see the module docstring)."""

    def __init__(self, params: VehicleParams, start_xy_m: np.ndarray,
                 rng: np.random.Generator):
        """Vehicle at rest at ``start_xy_m`` with no path (it holds its position)."""
        self.params = params
        self.position_xy_m = np.asarray(start_xy_m, dtype=float).copy()
        self.velocity_mps = np.zeros(2)
        self.air_velocity_mps = np.zeros(2)
        self.path: TimedPath | None = None
        self._hold_xy_m = self.position_xy_m.copy()
        self._gust = GustProcess(params.gust_std_mps, params.gust_time_constant_s, rng)

    def set_path(self, path: TimedPath | None) -> None:
        """Follow ``path`` from now on (None: hold the current position)."""
        self.path = path
        if path is None:
            self._hold_xy_m = self.position_xy_m.copy()

    def reference(self, t_s: float) -> np.ndarray:
        """Return the reference position (2,) at time ``t_s``."""
        if self.path is None:
            return self._hold_xy_m.copy()
        return reference_at(self.path, t_s)[0]

    def _target(self, t_s: float) -> np.ndarray:
        """Position the follower steers to: the plan, corners blended with an accel limit."""
        if self.path is None or self.params.max_accel_mps2 <= 0.0:
            return self.reference(t_s)
        return blended_reference_at(self.path, t_s)[0]

    def step(self, t_s: float, dt_s: float) -> np.ndarray:
        """Integrate from ``t_s`` to ``t_s + dt_s`` in sub-steps; returns the position (2,).

        The feed-forward velocity of a sub-step of length h is (q_ref(t + h) - q_ref(t)) / h,
        exact for the piecewise-linear reference.  Every sub-step moves at a ground speed of
        at most V_max, so the displacement over the whole step is at most V_max dt_s.  With
        ``max_accel_mps2`` > 0 the reference is the blended one and the air velocity moves
        towards the command by at most ``max_accel_mps2`` h per sub-step (saturation).
        """
        if not dt_s > 0.0:
            return self.position_xy_m.copy()
        steps = max(1, int(math.ceil(dt_s / self.params.max_step_s)))
        h = dt_s / steps
        wind = np.asarray(self.params.wind_mps, dtype=float)
        accel = self.params.max_accel_mps2
        for i in range(steps):
            t = t_s + i * h
            q_ref = self._target(t)
            v_ff = (self._target(t + h) - q_ref) / h
            command = v_ff + self.params.position_gain_per_s * (q_ref - self.position_xy_m)
            command = limit_speed(command, self.params.max_speed_mps)
            if accel > 0.0:
                change = command - self.air_velocity_mps
                norm = math.hypot(change[0], change[1])
                if norm > accel * h:
                    change = change * (accel * h / norm)
                command = self.air_velocity_mps + change
            self.air_velocity_mps = command
            ground = limit_speed(command + wind + self._gust.step(h),
                                 self.params.max_speed_mps)
            self.velocity_mps = ground
            self.position_xy_m = self.position_xy_m + ground * h
        return self.position_xy_m.copy()
