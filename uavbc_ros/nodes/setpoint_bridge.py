"""``setpoint_bridge`` node: the plan as a setpoint stream for an autopilot.

From the time-stamped ``plan`` (nav_msgs/Path, reliable transient_local) it publishes at
``rate_hz`` (>= 10 Hz, the rate PX4 OFFBOARD and ArduPilot GUIDED expect; default 20) on
ROS time (``use_sim_time`` honoured), reliable volatile depth 10:

* ``setpoint/pose`` (geometry_msgs/PoseStamped): the plan position interpolated at the
  current mission time (q_0 before the start, q_N after the end), z = plan altitude;
* ``setpoint/velocity`` (geometry_msgs/TwistStamped): the plan's feed-forward velocity plus
  ``position_gain_per_s`` times the position error from ``pose`` (when a pose younger than
  ``pose_timeout_s`` is known), limited to ``scenario.max_speed_mps``.

``output: pose | velocity | both`` selects the topics.  ``yaw_mode`` sets the yaw of the
pose setpoints (:class:`uavbc_ros.core.execution.frames.SetpointYaw`): ``fixed`` (``yaw_rad``, ENU;
the default, 0 = east), ``hold`` (the yaw of the first pose received: the vehicle keeps its
heading) or ``velocity`` (face the plan's direction of flight).  With
``yaw_rate_gain_per_s`` > 0 the velocity setpoints carry the yaw-rate command towards that
yaw in ``twist.angular.z`` (for ArduPilot ``cmd_vel``, which takes no yaw angle).

``frame_convention: enu`` (default) publishes in the ROS ``map`` frame (REP 103: x east,
y north, z up) for MAVROS, ArduPilot DDS and ``px4_bridge``; ``ned`` publishes x north,
y east, z down (positions, velocities and yaw converted by :mod:`uavbc_ros.core.execution.frames`).
``pose`` input is always ENU with the plan's origin, labelled ``pose_frame_id`` (default:
``plan_frame_id``, i.e. ``map``; ArduPilot DDS: ``base_link``); poses in another frame,
with a NaN position, stale or in the future by more than ``pose_timeout_s``, or out of
order are ignored (logged, diagnostics ``rejected_poses``).  A rejected plan keeps the
previous one.  Nothing is published before a plan arrives, so an autopilot never enters
offboard control on a stale stream.  See ``docs/autopilots.md`` for the profiles.
"""

from __future__ import annotations

import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped, TwistStamped
import numpy as np
from rclpy.node import Node

from . import conversions as cv
from .node_main import run_node
from .node_params import declare_node_parameters, now_s
from .plan_intake import plan_and_timed_path, PlanIntakeNode
from .pose_input import declare_pose_frame_id, PoseInput, PoseRejections
from .qos import (diagnostic_name, diagnostics_qos, DIAGNOSTICS_TOPIC, POSE_QOS_CHOICES,
                  pose_subscription_qos, stream_qos)
from .ros_params import config_from_node, declare_config_parameters
from ..core.config import Field
from ..core.execution.frames import (enu_to_ned, quaternion_xyzw_is_rotation,
                                     quaternion_xyzw_to_yaw, SetpointYaw, yaw_enu_to_ned,
                                     YAW_MODES, yaw_to_quaternion_xyzw)
from ..core.model.kinematics import limit_speed, reference_at, TimedPath

NODE_NAME = 'setpoint_bridge'
CONFIG_KEYS = ('scenario.max_speed_mps',)
NODE_PARAMETERS = {
    'rate_hz': Field('float', 20.0, 'setpoint rate (>= 10 Hz for offboard/guided control)',
                     'Hz', low=10.0, high=1000.0),
    'output': Field('str', 'both', 'which setpoint topics to publish', '',
                    choices=('pose', 'velocity', 'both')),
    'frame_convention': Field('str', 'enu', 'axes of the output: enu (ROS map, MAVROS, '
                              'ArduPilot) or ned (PX4 adapter)', '', choices=('enu', 'ned')),
    'frame_id': Field('str', cv.DEFAULT_FRAME_ID, 'frame_id of the published setpoints', ''),
    'plan_frame_id': Field('str', cv.DEFAULT_FRAME_ID, 'expected frame of plan and pose', ''),
    'position_gain_per_s': Field('float', 1.0, 'P gain on the position error added to the '
                                 'feed-forward velocity', '1/s', low=0.0, high=100.0),
    'pose_timeout_s': Field('float', 1.0, 'older poses are not used for the P correction',
                            's', low=0.0, low_open=True, high=3600.0),
    'pose_qos': Field('str', 'sensor_data', 'QoS of the pose subscription', '',
                      choices=POSE_QOS_CHOICES),
    'yaw_mode': Field('str', 'fixed', 'setpoint yaw: fixed (yaw_rad), hold (yaw of the first '
                      'pose) or velocity (face the plan velocity)', '', choices=YAW_MODES),
    'yaw_rad': Field('float', 0.0, 'yaw of yaw_mode fixed (ENU: 0 east, pi/2 north); the yaw '
                     'of the other modes until a pose or velocity defines one', 'rad',
                     low=-2.0 * math.pi, high=2.0 * math.pi),
    'yaw_min_speed_mps': Field('float', 0.5, 'yaw_mode velocity keeps the last yaw below this '
                               'plan speed', 'm/s', low=0.0, high=1000.0),
    'yaw_rate_gain_per_s': Field('float', 0.0, 'P gain of the yaw-rate command in the '
                                 'velocity setpoints (twist.angular.z); 0 = no yaw rate', '1/s',
                                 low=0.0, high=100.0),
    'yaw_rate_max_radps': Field('float', 1.0, 'limit of that yaw-rate command', 'rad/s',
                                low=0.0, low_open=True, high=100.0),
}


class SetpointBridge(PoseRejections, PlanIntakeNode, Node):
    """Plan -> setpoint/pose and setpoint/velocity stream (module docstring)."""

    def __init__(self, **kwargs):
        """Declare parameters, topics and the ROS-time timer; raises ConfigError if invalid."""
        super().__init__(NODE_NAME, **kwargs)
        declare_config_parameters(self, keys=CONFIG_KEYS, read_only_keys=CONFIG_KEYS)
        self._max_speed_mps = float(config_from_node(self).scenario.max_speed_mps)
        self._p = declare_node_parameters(self, NODE_PARAMETERS)
        self._path: TimedPath | None = None
        self._pose_xyz: np.ndarray | None = None
        self._pose_rx_s: float | None = None
        self._yaw = SetpointYaw(self._p['yaw_mode'], self._p['yaw_rad'],
                                self._p['yaw_min_speed_mps'])
        self._pose_input = PoseInput(self.get_logger(),
                                     declare_pose_frame_id(self, self._p['plan_frame_id']),
                                     max_age_s=self._p['pose_timeout_s'],
                                     max_future_s=self._p['pose_timeout_s'])
        self._published = 0
        output = self._p['output']
        self._pub_pose = (self.create_publisher(PoseStamped, 'setpoint/pose', stream_qos())
                          if output in ('pose', 'both') else None)
        self._pub_vel = (self.create_publisher(TwistStamped, 'setpoint/velocity',
                                               stream_qos())
                         if output in ('velocity', 'both') else None)
        self._pub_diag = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC,
                                               diagnostics_qos())
        # a plan of N + 1 poses is deserialized and converted off the executor thread, so
        # the loop keeps its rate at any N (issue 20 D7; plan_intake)
        self.start_plan_intake(self._p['plan_frame_id'], convert=plan_and_timed_path)
        self.create_subscription(PoseStamped, 'pose', self._on_pose,
                                 pose_subscription_qos(self._p['pose_qos']))
        self.create_timer(1.0 / self._p['rate_hz'], self._tick)
        self.create_timer(1.0, self._publish_diagnostics)
        self.get_logger().info('setpoint stream ({}, {}) at {:g} Hz once a plan arrives'.format(
            output, self._p['frame_convention'], self._p['rate_hz']))

    def _on_plan(self, converted: tuple[cv.PathPlan, TimedPath], raw: bytes) -> None:
        plan, self._path = converted
        self.get_logger().info('streaming setpoints of a plan with {} poses'.format(
            plan.num_points))

    def _on_pose(self, msg: PoseStamped) -> None:
        now = now_s(self)
        accepted = self._pose_input.accept(msg, now)
        if accepted is not None:
            self._pose_xyz = accepted[1]
            self._pose_rx_s = now
            o = msg.pose.orientation
            if quaternion_xyzw_is_rotation(o.x, o.y, o.z, o.w):
                self._yaw.observe_vehicle_yaw(quaternion_xyzw_to_yaw(o.x, o.y, o.z, o.w))

    def setpoint_enu(self, t_s: float) -> tuple[np.ndarray, np.ndarray] | None:
        """Setpoint position (3,) and velocity (3,) in ENU at ``t_s`` (None without plan)."""
        if self._path is None:
            return None
        q_ref, v_ff = reference_at(self._path, t_s)
        position = np.array([q_ref[0], q_ref[1], self._path.altitude_m])
        velocity = np.array([v_ff[0], v_ff[1], 0.0])
        fresh = (self._pose_rx_s is not None
                 and t_s - self._pose_rx_s <= self._p['pose_timeout_s'])
        if fresh:
            velocity = velocity + self._p['position_gain_per_s'] * (position - self._pose_xyz)
        return position, limit_speed(velocity, self._max_speed_mps)

    def _tick(self) -> None:
        now = now_s(self)
        setpoint = self.setpoint_enu(now) if now > 0.0 else None
        if setpoint is None:
            return
        position, velocity = setpoint
        yaw = self._yaw.target_rad(reference_at(self._path, now)[1])
        fresh = self._pose_rx_s is not None and now - self._pose_rx_s <= \
            self._p['pose_timeout_s']
        yaw_rate = self._yaw.yaw_rate_radps(yaw, self._p['yaw_rate_gain_per_s'],
                                            self._p['yaw_rate_max_radps']) if fresh else 0.0
        if self._p['frame_convention'] == 'ned':
            position, velocity = enu_to_ned(position), enu_to_ned(velocity)
            yaw = yaw_enu_to_ned(yaw)
            yaw_rate = -yaw_rate  # about z down
        stamp = cv.time_to_msg(now)
        frame = self._p['frame_id']
        if self._pub_pose is not None:
            msg = PoseStamped()
            msg.header.stamp, msg.header.frame_id = stamp, frame
            p = msg.pose.position
            p.x, p.y, p.z = (float(v) for v in position)
            o = msg.pose.orientation
            o.x, o.y, o.z, o.w = yaw_to_quaternion_xyzw(yaw)
            self._pub_pose.publish(msg)
        if self._pub_vel is not None:
            msg = TwistStamped()
            msg.header.stamp, msg.header.frame_id = stamp, frame
            v = msg.twist.linear
            v.x, v.y, v.z = (float(c) for c in velocity)
            msg.twist.angular.z = float(yaw_rate)
            self._pub_vel.publish(msg)
        self._published += 1

    def _publish_diagnostics(self) -> None:
        now = now_s(self)
        pose_age = now - self._pose_rx_s if self._pose_rx_s is not None else float('inf')
        values = {'output': self._p['output'],
                  'frame_convention': self._p['frame_convention'],
                  'rate_hz': self._p['rate_hz'], 'has_plan': self._path is not None,
                  'yaw_mode': self._p['yaw_mode'], 'pose_frame_id': self._pose_input.frame_id,
                  'setpoints_published': self._published, 'pose_age_s': pose_age,
                  'rejected_poses': self.pose_rejections,
                  'last_pose_rejection': self.last_pose_rejection,
                  'rejected_plans': self._plan_rejections,
                  'last_plan_rejection': self._last_plan_rejection}
        if self._path is None:
            level, message = DiagnosticStatus.WARN, 'no plan yet: no setpoints'
        elif pose_age > self._p['pose_timeout_s']:
            level, message = DiagnosticStatus.WARN, 'no fresh pose: feed-forward only'
        else:
            level, message = DiagnosticStatus.OK, 'streaming setpoints'
        status = cv.diagnostic_status(diagnostic_name(self), level, message, values)
        self._pub_diag.publish(cv.diagnostic_array(now, [status]))


def main(args=None) -> int:
    """Run the node (console script ``setpoint_bridge``); status 2 on an invalid configuration."""
    return run_node('setpoint_bridge', SetpointBridge, args)


if __name__ == '__main__':
    raise SystemExit(main())
