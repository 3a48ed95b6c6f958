"""``px4_bridge`` node: the setpoint stream to PX4 (uXRCE-DDS, ``px4_msgs``) and PX4's pose back.

PX4's DDS topics are in a local **NED** frame (x north, y east, z down) with microsecond
timestamps; the uavbc nodes work in ENU ``map`` (REP 103).  This node converts both ways
with :mod:`uavbc_ros.core.execution.frames` and adds the offboard heartbeat PX4 requires:

* in: ``setpoint/pose`` (geometry_msgs/PoseStamped) and ``setpoint/velocity``
  (geometry_msgs/TwistStamped) from ``setpoint_bridge`` in ENU, frame ``frame_id``
  (reliable, volatile, depth 10);
* out: ``/fmu/in/trajectory_setpoint`` (px4_msgs/TrajectorySetpoint: position, velocity
  feed-forward and yaw in NED, acceleration / jerk / yawspeed NaN = not controlled), one per
  ``setpoint/pose`` received;
* out: ``/fmu/in/offboard_control_mode`` (px4_msgs/OffboardControlMode: ``position`` and,
  while velocity setpoints are fresh, ``velocity``) at ``heartbeat_hz``, only while the
  setpoints are younger than ``setpoint_timeout_s``.  When the setpoint stream stops, the
  heartbeat stops too and PX4 leaves OFFBOARD after ``COM_OF_LOSS_T`` (its fail-safe);
* in: ``/fmu/out/vehicle_local_position`` (px4_msgs/VehicleLocalPosition, NED; sensor-data
  QoS, which matches PX4's best-effort transient-local writers) -> out: ``pose``
  (geometry_msgs/PoseStamped, ENU, frame ``frame_id``, sensor-data QoS), only when
  ``xy_valid`` and ``z_valid``; orientation from ``heading`` (yaw only).  The pose is
  stamped with the ROS time of reception: PX4's ``timestamp`` counts from the autopilot's
  boot and is not comparable with ROS time.

Both PX4 topic names are absolute; for a namespaced PX4 (``UXRCE_DDS_NS``) remap them
(``-r /fmu/in/trajectory_setpoint:=/px4_1/fmu/in/trajectory_setpoint``...).  The outgoing
``timestamp`` fields are ROS time in microseconds, as in PX4's ROS 2 offboard example.
Malformed setpoints or positions (wrong frame, NaN) are rejected, counted (diagnostics) and
logged (throttled); the last good setpoint stays in force.  ``px4_msgs`` comes from
``interfaces/px4_msgs`` (``scripts/build_interfaces.py``) or a ROS 2 workspace.
"""

from __future__ import annotations

import importlib
import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped, TwistStamped
import numpy as np
from rclpy.node import Node

from . import conversions as cv
from .node_main import run_node
from .node_params import declare_node_parameters, now_s
from .qos import diagnostic_name, diagnostics_qos, DIAGNOSTICS_TOPIC, sensor_qos, stream_qos
from ..core.config import ConfigError, Field
from ..core.execution.frames import (enu_to_ned, ned_to_enu, quaternion_xyzw_is_rotation,
                                     quaternion_xyzw_to_yaw, yaw_enu_to_ned, yaw_ned_to_enu,
                                     yaw_to_quaternion_xyzw)

NODE_NAME = 'px4_bridge'
TRAJECTORY_SETPOINT_TOPIC = '/fmu/in/trajectory_setpoint'
OFFBOARD_CONTROL_MODE_TOPIC = '/fmu/in/offboard_control_mode'
LOCAL_POSITION_TOPIC = '/fmu/out/vehicle_local_position'
LOG_PERIOD_S = 5.0
NODE_PARAMETERS = {
    'heartbeat_hz': Field('float', 10.0, 'OffboardControlMode rate (PX4 needs more than 2 Hz)',
                          'Hz', low=2.0, low_open=True, high=1000.0),
    'setpoint_timeout_s': Field('float', 0.5, 'heartbeat and setpoints stop when the newest '
                                'setpoint is older than this', 's', low=0.0, low_open=True,
                                high=60.0),
    'frame_id': Field('str', cv.DEFAULT_FRAME_ID, 'ENU frame of the setpoints read and of the '
                      'pose published', ''),
}


def _px4_msgs():
    """Import ``px4_msgs.msg`` (generated here or from a workspace), with a clear error."""
    try:
        return importlib.import_module('px4_msgs.msg')
    except ImportError as err:
        raise ConfigError('px4_msgs is not importable ({}): build it with `python '
                          'scripts/build_interfaces.py --prefix .venv` or source a ROS 2 '
                          'workspace with px4_msgs'.format(err)) from None


def now_us(t_s: float) -> int:
    """ROS time [s] -> integer microseconds (the ``timestamp`` of px4_msgs)."""
    return int(round(t_s * 1e6))


class Px4Bridge(Node):
    """ENU setpoints -> PX4 NED TrajectorySetpoint + heartbeat; NED position -> ENU pose."""

    def __init__(self, **kwargs):
        """Declare parameters and topics; raises ConfigError if invalid or px4_msgs missing."""
        super().__init__(NODE_NAME, **kwargs)
        self._p = declare_node_parameters(self, NODE_PARAMETERS)
        if not self._p['frame_id']:
            raise ConfigError('frame_id must be a non-empty frame name')
        msgs = _px4_msgs()
        self._TrajectorySetpoint = msgs.TrajectorySetpoint
        self._OffboardControlMode = msgs.OffboardControlMode
        self._position_enu: np.ndarray | None = None
        self._yaw_enu = math.nan
        self._setpoint_rx_s: float | None = None
        self._velocity_enu: np.ndarray | None = None
        self._velocity_rx_s: float | None = None
        self._counts = {'trajectory_setpoints': 0, 'heartbeats': 0, 'poses': 0,
                        'rejected_setpoints': 0, 'rejected_positions': 0}
        self._last_rejection = ''
        self._pub_sp = self.create_publisher(self._TrajectorySetpoint,
                                             TRAJECTORY_SETPOINT_TOPIC, sensor_qos())
        self._pub_mode = self.create_publisher(self._OffboardControlMode,
                                               OFFBOARD_CONTROL_MODE_TOPIC, sensor_qos())
        self._pub_pose = self.create_publisher(PoseStamped, 'pose', sensor_qos())
        self._pub_diag = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC,
                                               diagnostics_qos())
        self.create_subscription(PoseStamped, 'setpoint/pose', self._on_setpoint_pose,
                                 stream_qos())
        self.create_subscription(TwistStamped, 'setpoint/velocity', self._on_setpoint_velocity,
                                 stream_qos())
        self.create_subscription(msgs.VehicleLocalPosition, LOCAL_POSITION_TOPIC,
                                 self._on_local_position, sensor_qos())
        self.create_timer(1.0 / self._p['heartbeat_hz'], self._heartbeat)
        self.create_timer(1.0, self._publish_diagnostics)
        self.get_logger().info('PX4 offboard bridge: {} and {} (NED) from setpoint/pose, '
                               'pose (ENU) from {}'.format(TRAJECTORY_SETPOINT_TOPIC,
                                                           OFFBOARD_CONTROL_MODE_TOPIC,
                                                           LOCAL_POSITION_TOPIC))

    @property
    def counts(self) -> dict[str, int]:
        """Return the message counters shown in the diagnostics."""
        return dict(self._counts)

    def _reject(self, key: str, reason: str) -> None:
        self._counts[key] += 1
        self._last_rejection = reason
        self.get_logger().warning('rejected {}: {}'.format(key.split('_', 1)[1], reason),
                                  throttle_duration_sec=LOG_PERIOD_S)

    def _fresh(self, rx_s: float | None, now: float) -> bool:
        return rx_s is not None and now - rx_s <= self._p['setpoint_timeout_s']

    def _on_setpoint_velocity(self, msg: TwistStamped) -> None:
        v = np.array([msg.twist.linear.x, msg.twist.linear.y, msg.twist.linear.z])
        if msg.header.frame_id != self._p['frame_id'] or not np.all(np.isfinite(v)):
            self._reject('rejected_setpoints', 'velocity setpoint in frame {!r} (expected '
                         '{!r}) or not finite: {}'.format(msg.header.frame_id,
                                                          self._p['frame_id'], v.tolist()))
            return
        self._velocity_enu = v
        self._velocity_rx_s = now_s(self)

    def _on_setpoint_pose(self, msg: PoseStamped) -> None:
        p, o = msg.pose.position, msg.pose.orientation
        position = np.array([p.x, p.y, p.z])
        if msg.header.frame_id != self._p['frame_id'] or not np.all(np.isfinite(position)):
            self._reject('rejected_setpoints', 'pose setpoint in frame {!r} (expected {!r}) '
                         'or not finite: {}'.format(msg.header.frame_id, self._p['frame_id'],
                                                    position.tolist()))
            return
        now = now_s(self)
        self._position_enu = position
        self._yaw_enu = (quaternion_xyzw_to_yaw(o.x, o.y, o.z, o.w)
                         if quaternion_xyzw_is_rotation(o.x, o.y, o.z, o.w) else math.nan)
        self._setpoint_rx_s = now
        self._publish_trajectory_setpoint(now)

    def trajectory_setpoint(self, now: float):
        """Return the TrajectorySetpoint (NED) of the newest setpoints at ROS time ``now``."""
        msg = self._TrajectorySetpoint()
        msg.timestamp = now_us(now)
        msg.position = [float(v) for v in enu_to_ned(self._position_enu)]
        if self._fresh(self._velocity_rx_s, now):
            msg.velocity = [float(v) for v in enu_to_ned(self._velocity_enu)]
        else:
            msg.velocity = [math.nan] * 3
        msg.acceleration = [math.nan] * 3
        msg.jerk = [math.nan] * 3
        msg.yaw = (float(yaw_enu_to_ned(self._yaw_enu)) if math.isfinite(self._yaw_enu)
                   else math.nan)
        msg.yawspeed = math.nan
        return msg

    def _publish_trajectory_setpoint(self, now: float) -> None:
        self._pub_sp.publish(self.trajectory_setpoint(now))
        self._counts['trajectory_setpoints'] += 1

    def _heartbeat(self) -> None:
        now = now_s(self)
        if not self._fresh(self._setpoint_rx_s, now):
            return  # no stream, no heartbeat: PX4 leaves offboard (COM_OF_LOSS_T)
        msg = self._OffboardControlMode()
        msg.timestamp = now_us(now)
        msg.position = True
        msg.velocity = self._fresh(self._velocity_rx_s, now)
        self._pub_mode.publish(msg)
        self._counts['heartbeats'] += 1

    def _on_local_position(self, msg) -> None:
        if not (msg.xy_valid and msg.z_valid):
            return
        position_ned = np.array([msg.x, msg.y, msg.z], dtype=float)
        if not np.all(np.isfinite(position_ned)):
            self._reject('rejected_positions', 'vehicle_local_position not finite: {}'.format(
                position_ned.tolist()))
            return
        out = cv.pose_to_msg(ned_to_enu(position_ned), now_s(self), self._p['frame_id'])
        if math.isfinite(msg.heading):
            o = out.pose.orientation
            o.x, o.y, o.z, o.w = yaw_to_quaternion_xyzw(yaw_ned_to_enu(msg.heading))
        self._pub_pose.publish(out)
        self._counts['poses'] += 1

    def _publish_diagnostics(self) -> None:
        now = now_s(self)
        streaming = self._fresh(self._setpoint_rx_s, now)
        values = dict(self._counts, last_rejection=self._last_rejection, streaming=streaming)
        if streaming:
            level, message = DiagnosticStatus.OK, 'offboard heartbeat and setpoints to PX4'
        else:
            level, message = DiagnosticStatus.WARN, 'no fresh setpoint: no offboard heartbeat'
        status = cv.diagnostic_status(diagnostic_name(self), level, message, values)
        self._pub_diag.publish(cv.diagnostic_array(now, [status]))


def main(args=None) -> int:
    """Run the node (console script ``px4_bridge``); status 2 on an invalid configuration."""
    return run_node(NODE_NAME, Px4Bridge, args)


if __name__ == '__main__':
    raise SystemExit(main())
