#!/usr/bin/env python3
"""SIMULATION: a stand-in autopilot for the profile tests (no real autopilot is involved).

``python test/standin_autopilot.py --profile mavros|ardupilot|px4 --summary FILE``

It subscribes to exactly the setpoint topics that autopilot subscribes to, with their
message types and QoS, flies a kinematic multirotor (a point that moves towards the
commanded position / with the commanded velocity, at most ``--max-speed``), and publishes
the vehicle's position the way that autopilot does.  On SIGINT it writes a JSON summary
(setpoints received, wrong frames, time under offboard control) to ``--summary``.

What each stand-in reproduces, and where it comes from:

* ``mavros`` (mavlink/mavros, branch ros2, commit f8f462dd742056bfba96ddda33b129a75dc6de46):
  ``mavros/src/plugins/setpoint_position.cpp`` subscribes ``~/local`` (node
  ``/mavros/setpoint_position``, so ``/mavros/setpoint_position/local``),
  geometry_msgs/PoseStamped, ``rclcpp::SensorDataQoS()`` (best effort, volatile, keep last
  5), ENU position + yaw converted to NED by MAVROS.  ``mavros/src/plugins/local_position.cpp``
  publishes ``~/pose`` (``/mavros/local_position/pose``), PoseStamped ENU with
  ``header.frame_id`` = parameter ``frame_id`` (default ``map``), ``SensorDataQoS``.
* ``ardupilot`` (ArduPilot/ardupilot, ``libraries/AP_DDS/``): ``AP_DDS_Topic_Table.h`` has the
  DataReader ``rt/ap/cmd_vel`` (geometry_msgs/TwistStamped) and the DataWriter
  ``rt/ap/pose/filtered`` (geometry_msgs/PoseStamped), both best effort, volatile, keep last,
  depth 5.  ``AP_DDS_ExternalControl.cpp`` ``handle_velocity_control`` accepts ``cmd_vel``
  only in frame ``map`` (ENU, converted to NED, ``yaw_rate = -angular.z``) or ``base_link``
  (body frame); any other frame is ignored.  ``AP_DDS_Client.cpp`` ``update_topic(
  geometry_msgs_msg_PoseStamped&)`` stamps the pose ``BASE_LINK_FRAME_ID`` (``base_link``,
  ``AP_DDS_Frames.h``) with the ENU position relative to home.  GUIDED stops the vehicle when
  velocity commands stop for ``GUID_TIMEOUT`` (default 3 s, ArduCopter parameter docs).
* ``px4`` (PX4/PX4-Autopilot ``src/modules/uxrce_dds_client/``; messages PX4/px4_msgs
  release/1.15): ``dds_topics.yaml`` lists the subscriptions ``/fmu/in/trajectory_setpoint``
  (TrajectorySetpoint) and ``/fmu/in/offboard_control_mode`` (OffboardControlMode) and the
  publication ``/fmu/out/vehicle_local_position`` (VehicleLocalPosition).
  ``utilities.hpp`` creates the data readers best effort, volatile, keep last and the data
  writers best effort, transient local, keep last.  Offboard control holds while
  OffboardControlMode arrives (PX4 leaves OFFBOARD after ``COM_OF_LOSS_T``, default 1 s) and
  needs more than 2 Hz; TrajectorySetpoint NaN fields are not controlled.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
import signal
import sys

import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, qos_profile_sensor_data, QoSProfile,
                       ReliabilityPolicy)
from rclpy.signals import SignalHandlerOptions

from geometry_msgs.msg import PoseStamped, TwistStamped  # noqa: I100

#: MAVROS ``rclcpp::SensorDataQoS()`` (= rclpy ``qos_profile_sensor_data``).
MAVROS_QOS = qos_profile_sensor_data
#: AP_DDS_Topic_Table.h: cmd_vel reader and pose/filtered writer.
AP_DDS_QOS = QoSProfile(reliability=ReliabilityPolicy.BEST_EFFORT,
                        durability=DurabilityPolicy.VOLATILE,
                        history=HistoryPolicy.KEEP_LAST, depth=5)
#: uxrce_dds_client utilities.hpp create_data_reader (depth: the topic's queue depth).
PX4_READER_QOS = QoSProfile(reliability=ReliabilityPolicy.BEST_EFFORT,
                            durability=DurabilityPolicy.VOLATILE,
                            history=HistoryPolicy.KEEP_LAST, depth=5)
#: uxrce_dds_client utilities.hpp create_data_writer (XRCE depth 0; DDS needs >= 1).
PX4_WRITER_QOS = QoSProfile(reliability=ReliabilityPolicy.BEST_EFFORT,
                            durability=DurabilityPolicy.TRANSIENT_LOCAL,
                            history=HistoryPolicy.KEEP_LAST, depth=1)
GUIDED_TIMEOUT_S = 3.0
COM_OF_LOSS_T_S = 1.0


def _quat_yaw(yaw: float):
    return 0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw)


def _yaw_of(q) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


class Vehicle:
    """Kinematic multirotor in ENU: position control (P + feed-forward) or velocity control."""

    def __init__(self, start_enu, max_speed_mps: float, gain_per_s: float):
        self.position = np.array(start_enu, dtype=float)
        self.yaw = 0.0
        self.max_speed = max_speed_mps
        self.gain = gain_per_s

    def step(self, dt: float, target=None, velocity_ff=None, velocity=None, yaw=None,
             yaw_rate=0.0) -> None:
        if velocity is None:
            if target is None:
                return  # hold (no setpoint): hover in place
            ff = np.zeros(3) if velocity_ff is None else np.nan_to_num(velocity_ff)
            velocity = ff + self.gain * (target - self.position)
        speed = float(np.linalg.norm(velocity))
        if speed > self.max_speed:
            velocity = velocity * (self.max_speed / speed)
        self.position = self.position + dt * velocity
        if yaw is not None and math.isfinite(yaw):
            self.yaw = yaw
        else:
            self.yaw = math.remainder(self.yaw + dt * yaw_rate, 2.0 * math.pi)


class StandIn:
    """One stand-in autopilot node (module docstring)."""

    def __init__(self, node, profile: str, vehicle: Vehicle):
        self.node = node
        self.profile = profile
        self.vehicle = vehicle
        self.summary = {'profile': profile, 'setpoints': 0, 'wrong_frame': 0,
                        'heartbeats': 0, 'offboard_s': 0.0, 'poses_published': 0}
        self._last_wall = self._now()
        self._cmd = {}
        self._cmd_rx = -math.inf
        self._hb_rx = -math.inf
        if profile == 'mavros':
            node.create_subscription(PoseStamped, '/mavros/setpoint_position/local',
                                     self._on_mavros_setpoint, MAVROS_QOS)
            self._pose_pub = node.create_publisher(PoseStamped, '/mavros/local_position/pose',
                                                   MAVROS_QOS)
        elif profile == 'ardupilot':
            node.create_subscription(TwistStamped, '/ap/cmd_vel', self._on_ap_cmd_vel,
                                     AP_DDS_QOS)
            self._pose_pub = node.create_publisher(PoseStamped, '/ap/pose/filtered',
                                                   AP_DDS_QOS)
        elif profile == 'px4':
            from px4_msgs.msg import (OffboardControlMode, TrajectorySetpoint,
                                      VehicleLocalPosition)
            self._VehicleLocalPosition = VehicleLocalPosition
            node.create_subscription(TrajectorySetpoint, '/fmu/in/trajectory_setpoint',
                                     self._on_px4_setpoint, PX4_READER_QOS)
            node.create_subscription(OffboardControlMode, '/fmu/in/offboard_control_mode',
                                     self._on_px4_heartbeat, PX4_READER_QOS)
            self._pose_pub = node.create_publisher(VehicleLocalPosition,
                                                   '/fmu/out/vehicle_local_position',
                                                   PX4_WRITER_QOS)
        else:
            raise SystemExit('standin_autopilot: unknown profile {!r}'.format(profile))
        node.create_timer(0.02, self._tick)

    def _now(self) -> float:
        """ROS time [s] (``/clock`` with ``--use-sim-time``; 0 before the first one)."""
        return self.node.get_clock().now().nanoseconds * 1e-9

    # --- setpoint inputs --------------------------------------------------------------
    def _on_mavros_setpoint(self, msg: PoseStamped) -> None:
        # MAVROS does not check header.frame_id of setpoint_position/local; the profile must
        # send ENU map poses (counted here so that the test sees a wrong label).
        if msg.header.frame_id != 'map':
            self.summary['wrong_frame'] += 1
        p = msg.pose.position
        self._cmd = {'target': np.array([p.x, p.y, p.z]), 'yaw': _yaw_of(msg.pose.orientation)}
        self._cmd_rx = self._now()
        self.summary['setpoints'] += 1

    def _on_ap_cmd_vel(self, msg: TwistStamped) -> None:
        v = msg.twist.linear
        if msg.header.frame_id == 'map':            # ENU earth frame
            velocity = np.array([v.x, v.y, v.z])
        elif msg.header.frame_id == 'base_link':    # body frame FLU
            c, s = math.cos(self.vehicle.yaw), math.sin(self.vehicle.yaw)
            velocity = np.array([c * v.x - s * v.y, s * v.x + c * v.y, v.z])
        else:
            self.summary['wrong_frame'] += 1        # ignored by ArduPilot
            return
        # ENU yaw rate: ArduPilot takes yaw_rate_ned = -angular.z
        self._cmd = {'velocity': velocity, 'yaw_rate': float(msg.twist.angular.z)}
        self._cmd_rx = self._now()
        self.summary['setpoints'] += 1

    def _on_px4_setpoint(self, msg) -> None:
        ned = np.array(msg.position, dtype=float)
        vel = np.array(msg.velocity, dtype=float)
        self._cmd = {'target': np.array([ned[1], ned[0], -ned[2]]),
                     'velocity_ff': np.array([vel[1], vel[0], -vel[2]]),
                     'yaw': math.remainder(0.5 * math.pi - float(msg.yaw), 2.0 * math.pi)
                     if math.isfinite(msg.yaw) else None}
        if not np.all(np.isfinite(ned)):
            self.summary['wrong_frame'] += 1
        self._cmd_rx = self._now()
        self.summary['setpoints'] += 1

    def _on_px4_heartbeat(self, msg) -> None:
        if msg.position:
            self._hb_rx = self._now()
            self.summary['heartbeats'] += 1

    # --- flight and pose output -------------------------------------------------------
    def _tick(self) -> None:
        wall = self._now()
        if wall <= 0.0:
            return  # use_sim_time and no /clock yet
        elapsed = max(wall - self._last_wall, 0.0)
        dt = min(elapsed, 0.2)     # integration step of the vehicle
        self._last_wall = wall
        cmd = self._cmd
        if self.profile == 'ardupilot':
            engaged = wall - self._cmd_rx <= GUIDED_TIMEOUT_S
            if engaged:
                self.vehicle.step(dt, velocity=cmd['velocity'], yaw_rate=cmd['yaw_rate'])
        elif self.profile == 'px4':
            engaged = wall - self._hb_rx <= COM_OF_LOSS_T_S and bool(cmd)
            if engaged:
                self.vehicle.step(dt, target=cmd['target'], velocity_ff=cmd['velocity_ff'],
                                  yaw=cmd['yaw'])
        else:
            engaged = bool(cmd)
            if engaged:
                self.vehicle.step(dt, target=cmd['target'], yaw=cmd['yaw'])
        if engaged:
            # the time since the last tick, not the clipped step: a stand-in descheduled for
            # seconds by machine load was still engaged meanwhile
            self.summary['offboard_s'] += elapsed
        self._publish_pose()

    def _publish_pose(self) -> None:
        stamp = self.node.get_clock().now().to_msg()
        x, y, z = (float(v) for v in self.vehicle.position)
        if self.profile == 'px4':
            msg = self._VehicleLocalPosition()
            msg.timestamp = self.node.get_clock().now().nanoseconds // 1000
            msg.xy_valid = msg.z_valid = True
            msg.x, msg.y, msg.z = y, x, -z                      # NED
            msg.heading = math.remainder(0.5 * math.pi - self.vehicle.yaw, 2.0 * math.pi)
        else:
            msg = PoseStamped()
            msg.header.stamp = stamp
            msg.header.frame_id = 'base_link' if self.profile == 'ardupilot' else 'map'
            msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = x, y, z
            q = msg.pose.orientation
            q.x, q.y, q.z, q.w = _quat_yaw(self.vehicle.yaw)
        self._pose_pub.publish(msg)
        self.summary['poses_published'] += 1


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description='SIMULATED stand-in autopilot (tests only)')
    parser.add_argument('--profile', required=True)
    parser.add_argument('--start', type=float, nargs=3, default=[0.0, 10.0, 10.0],
                        metavar=('X', 'Y', 'Z'), help='start position, ENU [m]')
    parser.add_argument('--max-speed', type=float, default=5.0)
    parser.add_argument('--gain', type=float, default=8.0, help='position gain [1/s]')
    parser.add_argument('--summary', type=Path, required=True)
    parser.add_argument('--use-sim-time', action='store_true', help='follow /clock')
    args = parser.parse_args(argv)
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('standin_' + args.profile, parameter_overrides=[
        Parameter('use_sim_time', value=args.use_sim_time)])
    standin = StandIn(node, args.profile, Vehicle(args.start, args.max_speed, args.gain))
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    print('SIMULATED {} stand-in autopilot up'.format(args.profile), flush=True)
    try:
        while not stop:
            executor.spin_once(timeout_sec=0.05)
    except ExternalShutdownException:
        pass
    args.summary.write_text(json.dumps(standin.summary, indent=1))
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
