"""``vehicle_sim`` node: a SIMULATED kinematic UB (no vehicle, no autopilot involved).

It follows the time-stamped ``plan`` (nav_msgs/Path, reliable transient_local; pose n is
the position q_n to reach at its stamp) with a ground speed of at most
``scenario.max_speed_mps`` (eq. 1), under an optional constant wind ``vehicle.wind_mps``
[vx, vy] (m/s, ENU) and an optional seeded gust (``vehicle.gust_std_mps``,
``vehicle.gust_time_constant_s``, ``vehicle.seed``), with position-error feedback
``vehicle.position_gain_per_s`` and acceleration saturation ``vehicle.max_accel_mps2``
(default 5 m/s^2, 0 unlimited); see :mod:`uavbc_ros.core.model.kinematics`.  Before a plan
arrives it holds at ``scenario.start_xy_m``.  It publishes ``pose`` (geometry_msgs/
PoseStamped, frame ``frame_id`` = ``map``, ENU, z = the plan altitude or
``scenario.altitude_m``) at ``rate_hz`` on ROS time with sensor-data QoS, and
``diagnostics`` (labelled SIMULATED).  Vertical motion is not modelled.
"""

from __future__ import annotations

import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
import numpy as np
from rclpy.node import Node

from . import conversions as cv
from .lockstep import LOCKSTEP_FIELD, LockstepStepper
from .node_main import run_node
from .node_params import declare_node_parameters, now_s
from .plan_intake import plan_and_timed_path, PlanIntakeNode
from .qos import (diagnostic_name, diagnostics_qos, DIAGNOSTICS_TOPIC, reliable_pose_qos,
                  sensor_qos)
from .ros_params import config_from_node, declare_config_parameters
from ..core.config import ConfigError, Field
from ..core.model.kinematics import KinematicVehicle, TimedPath, VehicleParams

NODE_NAME = 'vehicle_sim'
CONFIG_KEYS = ('scenario.start_xy_m', 'scenario.altitude_m', 'scenario.max_speed_mps')
NODE_PARAMETERS = {
    'rate_hz': Field('float', 20.0, 'pose publication rate', 'Hz', low=0.0, low_open=True,
                     high=10000.0),
    'frame_id': Field('str', cv.DEFAULT_FRAME_ID, 'frame of the published pose and of the '
                      'expected plan', ''),
    'vehicle.wind_mps': Field('xy', [0.0, 0.0], 'constant wind disturbance [vx, vy] (ENU)',
                              'm/s'),
    'vehicle.gust_std_mps': Field('float', 0.0, 'standard deviation of each gust component '
                                  '(0: no gusts)', 'm/s', low=0.0, high=100.0),
    'vehicle.gust_time_constant_s': Field('float', 2.0, 'correlation time of the gusts', 's',
                                          low=0.0, low_open=True, high=1.0e4),
    'vehicle.position_gain_per_s': Field('float', 1.0, 'position-error feedback gain', '1/s',
                                         low=0.0, high=100.0),
    'vehicle.max_accel_mps2': Field('float', 5.0, 'largest acceleration of the simulated '
                                    'vehicle (0: unlimited); its follower blends the '
                                    'corners of the plan within it', 'm/s^2', low=0.0,
                                    high=1000.0),
    'vehicle.seed': Field('int', 0, 'seed of the gusts', '', low=0, high=2**31 - 1),
    'max_gap_s': Field('float', 30.0, 'ROS time gaps longer than this (clock jumps) are '
                       'skipped instead of integrated', 's', low=0.0, low_open=True,
                       high=1.0e6),
    'lockstep': LOCKSTEP_FIELD,
}


class VehicleSim(PlanIntakeNode, Node):
    """SIMULATED kinematic UB following the plan (module docstring)."""

    def __init__(self, **kwargs):
        """Declare parameters, topics and the ROS-time timer; raises ConfigError if invalid."""
        super().__init__(NODE_NAME, **kwargs)
        keys = CONFIG_KEYS
        declare_config_parameters(self, keys=keys, read_only_keys=keys)
        cfg = config_from_node(self)
        self._p = declare_node_parameters(self, NODE_PARAMETERS)
        try:
            params = VehicleParams(
                max_speed_mps=float(cfg.scenario.max_speed_mps),
                wind_mps=tuple(self._p['vehicle.wind_mps']),
                gust_std_mps=self._p['vehicle.gust_std_mps'],
                gust_time_constant_s=self._p['vehicle.gust_time_constant_s'],
                position_gain_per_s=self._p['vehicle.position_gain_per_s'],
                max_accel_mps2=self._p['vehicle.max_accel_mps2'])
        except ValueError as err:
            raise ConfigError(str(err)) from None
        self._altitude_m = float(cfg.scenario.altitude_m)
        self.vehicle = KinematicVehicle(params, np.asarray(cfg.scenario.start_xy_m),
                                        np.random.default_rng(self._p['vehicle.seed']))
        self._plan_start_s: float | None = None
        self._last_t: float | None = None
        self._max_speed_seen = 0.0
        # In lockstep every pose is awaited by the channel: reliable (a reliable writer also
        # serves best-effort readers); otherwise sensor-data QoS as any autopilot.
        self._pub_pose = self.create_publisher(
            PoseStamped, 'pose', reliable_pose_qos() if self._p['lockstep'] else sensor_qos())
        self._pub_diag = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC,
                                               diagnostics_qos())
        # a plan of N + 1 poses is deserialized and converted off the executor thread, so
        # the loop keeps its rate at any N (issue 20 D7; plan_intake)
        self.start_plan_intake(self._p['frame_id'], convert=plan_and_timed_path)
        self.lockstep: LockstepStepper | None = None
        if self._p['lockstep']:
            self.lockstep = LockstepStepper(self, NODE_NAME, self._lockstep_step)
        else:
            self.create_timer(1.0 / self._p['rate_hz'], self._tick)
        self.create_timer(1.0, self._publish_diagnostics)
        self.get_logger().info(
            'SIMULATED vehicle holding at {} until a plan arrives (V_max {:g} m/s, a_max {} '
            'wind {} m/s, gust std {:g} m/s)'.format(
                list(cfg.scenario.start_xy_m), params.max_speed_mps,
                '{:g} m/s^2,'.format(params.max_accel_mps2) if params.max_accel_mps2 > 0
                else 'unlimited,', list(params.wind_mps), params.gust_std_mps))

    def _on_plan(self, converted: tuple[cv.PathPlan, TimedPath], raw: bytes) -> None:
        plan, path = converted
        self.vehicle.set_path(path)
        self._altitude_m = plan.altitude_m
        self._plan_start_s = plan.start_time_s
        self.get_logger().info('SIMULATED vehicle following a plan of {} poses from t = '
                               '{:.3f} s'.format(plan.num_points, plan.start_time_s))
        if self.lockstep is not None and plan.stamp_ns is not None:
            self.lockstep.report_plan(plan.stamp_ns)

    def _lockstep_step(self, t_s: float) -> bool:
        if self._plan_intake.busy:
            return False   # a received plan first (it is polled again when handed over)
        self._tick_at(t_s)
        return True

    def _tick(self) -> None:
        self._tick_at(now_s(self))

    def _tick_at(self, now: float) -> None:
        if now <= 0.0:
            return  # use_sim_time and no /clock yet
        if self._last_t is not None and 0.0 < now - self._last_t <= self._p['max_gap_s']:
            dt = now - self._last_t
            self.vehicle.step(self._last_t, dt)
            self._max_speed_seen = max(self._max_speed_seen,
                                       float(np.linalg.norm(self.vehicle.velocity_mps)))
        elif self._last_t is not None and now != self._last_t:
            self.get_logger().warning('ROS time jumped by {:.3f} s; not integrated'.format(
                now - self._last_t))
        if self._last_t is None or now != self._last_t:
            self._last_t = now
            x, y = self.vehicle.position_xy_m
            self._publish(self._pub_pose, cv.pose_to_msg((x, y, self._altitude_m), now,
                                                         self._p['frame_id']))

    def _publish(self, publisher, msg) -> None:
        if self.lockstep is not None:
            self.lockstep.publish(publisher, msg)
        else:
            publisher.publish(msg)

    def tracking_error_m(self) -> float:
        """Distance from the plan's reference position now (NaN before the first tick)."""
        if self._last_t is None:
            return math.nan
        ref = self.vehicle.reference(self._last_t)
        return float(np.linalg.norm(self.vehicle.position_xy_m - ref))

    def _publish_diagnostics(self) -> None:
        x, y = self.vehicle.position_xy_m
        values = {
            'simulated': True,
            'following_plan': self.vehicle.path is not None,
            'plan_start_s': self._plan_start_s if self._plan_start_s is not None else math.nan,
            'x_m': float(x), 'y_m': float(y), 'z_m': self._altitude_m,
            'speed_mps': float(np.linalg.norm(self.vehicle.velocity_mps)),
            'max_speed_seen_mps': self._max_speed_seen,
            'tracking_error_m': self.tracking_error_m(),
            'wind_mps': list(self.vehicle.params.wind_mps),
            'rejected_plans': self._plan_rejections,
            'last_plan_rejection': self._last_plan_rejection,
        }
        message = 'SIMULATED vehicle {}'.format(
            'following the plan' if self.vehicle.path is not None else 'holding at start')
        status = cv.diagnostic_status(diagnostic_name(self), DiagnosticStatus.OK,
                                      message, values, hardware_id='simulated')
        self._pub_diag.publish(cv.diagnostic_array(now_s(self), [status]))


def main(args=None) -> int:
    """Run the node (console script ``vehicle_sim``); status 2 on an invalid configuration."""
    return run_node('vehicle_sim', VehicleSim, args)


if __name__ == '__main__':
    raise SystemExit(main())
