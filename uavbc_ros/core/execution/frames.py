"""ENU <-> NED conversions for autopilot adapters (PX4 uses NED, ROS REP 103 uses ENU).

The uavbc nodes work in the ROS world frame ``map``: x east, y north, z up (ENU, REP 103),
with z the altitude H of the paper.  PX4 (``px4_msgs`` TrajectorySetpoint,
VehicleLocalPosition, VehicleOdometry) works in a local NED frame: x north, y east, z down.

Positions and velocities (any shape ``(..., 3)``)::

    x_ned = y_enu,   y_ned = x_enu,   z_ned = -z_enu

and the map is its own inverse.  Yaw (heading of the body x axis): ENU yaw is measured from
east towards north (counter-clockwise seen from above), NED yaw from north towards east
(clockwise), so ``yaw_ned = pi/2 - yaw_enu`` (also its own inverse), wrapped to (-pi, pi].
"""

from __future__ import annotations

import math

import numpy as np


def enu_to_ned(vector_enu: np.ndarray) -> np.ndarray:
    """Position or velocity ENU -> NED: (x, y, z) -> (y, x, -z); shape (..., 3)."""
    v = np.asarray(vector_enu, dtype=float)
    if v.shape[-1] != 3:
        raise ValueError('expected a vector of length 3 in its last axis, got shape '
                         '{}'.format(v.shape))
    return np.stack([v[..., 1], v[..., 0], -v[..., 2]], axis=-1)


def ned_to_enu(vector_ned: np.ndarray) -> np.ndarray:
    """Position or velocity NED -> ENU: (x, y, z) -> (y, x, -z); shape (..., 3)."""
    return enu_to_ned(vector_ned)


def wrap_angle_rad(angle_rad: float) -> float:
    """Wrap an angle to (-pi, pi]."""
    wrapped = math.remainder(float(angle_rad), 2.0 * math.pi)
    return math.pi if wrapped == -math.pi else wrapped


def yaw_enu_to_ned(yaw_enu_rad: float) -> float:
    """Heading ENU (from east, counter-clockwise) -> NED (from north, clockwise)."""
    return wrap_angle_rad(0.5 * math.pi - float(yaw_enu_rad))


def yaw_ned_to_enu(yaw_ned_rad: float) -> float:
    """Heading NED (from north, clockwise) -> ENU (from east, counter-clockwise)."""
    return yaw_enu_to_ned(yaw_ned_rad)


def yaw_to_quaternion_xyzw(yaw_rad: float) -> tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) of a pure rotation by ``yaw_rad`` about the z axis."""
    half = 0.5 * float(yaw_rad)
    return (0.0, 0.0, math.sin(half), math.cos(half))


def quaternion_xyzw_to_yaw(x: float, y: float, z: float, w: float) -> float:
    """Yaw (rotation about z) of a quaternion (x, y, z, w), in (-pi, pi]."""
    return wrap_angle_rad(math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))


#: Setpoint yaw modes of ``setpoint_bridge`` (parameter ``yaw_mode``).
YAW_MODES = ('fixed', 'hold', 'velocity')


def quaternion_xyzw_is_rotation(x: float, y: float, z: float, w: float,
                                tolerance: float = 1e-3) -> bool:
    """Return True for a finite unit quaternion (a zero quaternion carries no orientation)."""
    values = (float(x), float(y), float(z), float(w))
    if not all(math.isfinite(v) for v in values):
        return False
    return abs(math.sqrt(sum(v * v for v in values)) - 1.0) <= tolerance


class SetpointYaw:
    """The yaw (ENU, from east counter-clockwise) commanded with the position setpoints.

    * ``fixed``: always ``fixed_yaw_rad``;
    * ``hold``: the vehicle yaw of the first pose with an orientation (``fixed_yaw_rad`` until
      one arrived), held for the whole mission: the vehicle keeps its heading;
    * ``velocity``: face the direction of the plan's feed-forward velocity,
      ``atan2(v_y, v_x)``, while the plan speed is at least ``min_speed_mps``; slower (hover,
      the start and end points) the last yaw is kept, so a hover does not spin the vehicle.
      Before the first such velocity: the first pose yaw, else ``fixed_yaw_rad``.

    :meth:`yaw_rate_radps` turns the target into a yaw-rate command for velocity-only
    interfaces (ArduPilot ``cmd_vel``): a P law on the wrapped yaw error, limited.
    """

    def __init__(self, mode: str, fixed_yaw_rad: float = 0.0, min_speed_mps: float = 0.5):
        """Check the mode (one of :data:`YAW_MODES`) and the numbers; raises ValueError."""
        if mode not in YAW_MODES:
            raise ValueError('yaw_mode must be one of {}, got {!r}'.format(
                ', '.join(YAW_MODES), mode))
        if not math.isfinite(fixed_yaw_rad):
            raise ValueError('yaw_rad must be finite, got {!r}'.format(fixed_yaw_rad))
        if not (math.isfinite(min_speed_mps) and min_speed_mps >= 0.0):
            raise ValueError('yaw_min_speed_mps must be a finite number >= 0, got {!r}'.format(
                min_speed_mps))
        self.mode = mode
        self.fixed_yaw_rad = wrap_angle_rad(fixed_yaw_rad)
        self.min_speed_mps = float(min_speed_mps)
        self.vehicle_yaw_rad: float | None = None
        self._held_yaw_rad: float | None = None
        self._last_yaw_rad: float | None = None

    def observe_vehicle_yaw(self, yaw_rad: float) -> None:
        """Record the vehicle's current yaw (ENU) from an accepted pose."""
        if not math.isfinite(yaw_rad):
            return
        self.vehicle_yaw_rad = wrap_angle_rad(yaw_rad)
        if self._held_yaw_rad is None:
            self._held_yaw_rad = self.vehicle_yaw_rad

    def target_rad(self, velocity_xy_mps) -> float:
        """Yaw setpoint (ENU) for the plan feed-forward velocity ``(v_x, v_y)`` [m/s]."""
        if self.mode == 'fixed':
            return self.fixed_yaw_rad
        start = self._held_yaw_rad if self._held_yaw_rad is not None else self.fixed_yaw_rad
        if self.mode == 'hold':
            return start
        vx, vy = (float(v) for v in velocity_xy_mps[:2])
        if math.hypot(vx, vy) >= max(self.min_speed_mps, 1e-9):
            self._last_yaw_rad = math.atan2(vy, vx)
        return self._last_yaw_rad if self._last_yaw_rad is not None else start

    def yaw_rate_radps(self, target_rad: float, gain_per_s: float, max_rate_radps: float
                       ) -> float:
        """Return the ENU yaw rate towards ``target_rad``: gain * wrapped error, limited.

        0 while no vehicle yaw is known or the gain is 0.
        """
        if self.vehicle_yaw_rad is None or gain_per_s <= 0.0:
            return 0.0
        rate = gain_per_s * wrap_angle_rad(target_rad - self.vehicle_yaw_rad)
        return float(min(max(rate, -max_rate_radps), max_rate_radps))
