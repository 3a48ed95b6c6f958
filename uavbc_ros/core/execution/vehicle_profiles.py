"""Autopilot profiles: which nodes fly the plan and how the uavbc nodes meet the autopilot.

One table used by ``launch/uavbc.launch.py`` (``vehicle:=NAME``) and by ``uavbc mission
--vehicle NAME``, so that both start the same nodes with the same remappings, frames and
QoS.  A profile says

* where the UB's local ENU pose comes from (``pose_topic``, its ``header.frame_id``
  ``pose_frame_id``, read with ``pose_qos``): every node that reads ``pose`` (planner,
  backscatter_controller, channel_sim, the bridges) gets the remapping and the parameters of
  :meth:`VehicleProfile.pose_arguments`;
* which nodes replace the simulated vehicle (``vehicle_nodes``): ``vehicle_sim`` for
  ``sim``, ``setpoint_bridge`` (and ``px4_bridge`` for PX4) for an autopilot, each with its
  parameters and remappings;
* what the autopilot subscribes to (``autopilot_inputs``: topic, type, QoS, frame), as
  documentation and for the stand-in autopilots of the tests.

Sources of the autopilot facts (topic names, types, frames, QoS) are cited in
``docs/autopilots.md`` and in ``test/standin_autopilot.py``.  Pure Python (no rclpy).
"""

from __future__ import annotations

import dataclasses
from typing import Any, Mapping


@dataclasses.dataclass(frozen=True)
class NodeSpec:
    """One node of a profile: console script, ``python -m`` module, parameters, remappings."""

    executable: str
    module: str
    params: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    remaps: Mapping[str, str] = dataclasses.field(default_factory=dict)

    def ros_arguments(self) -> list[str]:
        """``-p name:=value`` and ``-r from:=to`` arguments (after ``--ros-args``)."""
        out: list[str] = []
        for src, dst in self.remaps.items():
            out += ['-r', '{}:={}'.format(src, dst)]
        for name, value in self.params.items():
            out += ['-p', '{}:={}'.format(name, _param_text(value))]
        return out


@dataclasses.dataclass(frozen=True)
class AutopilotInput:
    """A topic the autopilot subscribes to (documentation and test stand-ins)."""

    topic: str
    msg_type: str
    qos: str
    frame_id: str


@dataclasses.dataclass(frozen=True)
class VehicleProfile:
    """How one kind of vehicle is flown (module docstring)."""

    name: str
    summary: str
    pose_topic: str
    pose_frame_id: str
    pose_qos: str
    vehicle_nodes: tuple[NodeSpec, ...]
    autopilot_inputs: tuple[AutopilotInput, ...] = ()
    pose_source: str = ''

    def pose_arguments(self) -> NodeSpec:
        """Remapping and parameters for a node that reads ``pose`` (planner, controller...)."""
        remaps = {} if self.pose_topic == 'pose' else {'pose': self.pose_topic}
        params = {} if self.pose_frame_id == 'map' else {'pose_frame_id': self.pose_frame_id}
        if self.pose_qos != 'sensor_data':
            params['pose_qos'] = self.pose_qos
        return NodeSpec('', '', params, remaps)

    @property
    def vehicle_node_names(self) -> tuple[str, ...]:
        """Return the executables of the nodes that replace (or are) the simulated vehicle."""
        return tuple(n.executable for n in self.vehicle_nodes)


_BRIDGE = ('setpoint_bridge', 'uavbc_ros.nodes.setpoint_bridge')
_MAVROS_POSE = '/mavros/local_position/pose'
_AP_POSE = '/ap/pose/filtered'

PROFILES: dict[str, VehicleProfile] = {
    'sim': VehicleProfile(
        name='sim',
        summary='simulated vehicle (vehicle_sim), as uavbc mission has always run',
        pose_topic='pose', pose_frame_id='map', pose_qos='sensor_data',
        vehicle_nodes=(NodeSpec('vehicle_sim', 'uavbc_ros.nodes.vehicle_sim'),),
        pose_source='vehicle_sim publishes pose (frame map)'),
    'mavros': VehicleProfile(
        name='mavros',
        summary='PX4 or ArduPilot through MAVROS: ENU position setpoints',
        pose_topic=_MAVROS_POSE, pose_frame_id='map', pose_qos='sensor_data',
        vehicle_nodes=(NodeSpec(*_BRIDGE, params={'output': 'pose', 'frame_id': 'map',
                                                  'yaw_mode': 'hold'},
                                remaps={'setpoint/pose': '/mavros/setpoint_position/local',
                                        'pose': _MAVROS_POSE}),),
        autopilot_inputs=(AutopilotInput('/mavros/setpoint_position/local',
                                         'geometry_msgs/msg/PoseStamped',
                                         'sensor_data', 'map'),),
        pose_source='MAVROS local_position plugin: /mavros/local_position/pose, '
                    'PoseStamped ENU, frame map, sensor-data QoS'),
    'ardupilot': VehicleProfile(
        name='ardupilot',
        summary='ArduPilot DDS (AP_DDS, micro-ROS agent): ENU velocity setpoints on /ap/cmd_vel',
        pose_topic=_AP_POSE, pose_frame_id='base_link', pose_qos='sensor_data',
        vehicle_nodes=(NodeSpec(*_BRIDGE, params={'output': 'velocity', 'frame_id': 'map',
                                                  'yaw_mode': 'hold',
                                                  'yaw_rate_gain_per_s': 1.0,
                                                  'pose_frame_id': 'base_link'},
                                remaps={'setpoint/velocity': '/ap/cmd_vel',
                                        'pose': _AP_POSE}),),
        autopilot_inputs=(AutopilotInput('/ap/cmd_vel', 'geometry_msgs/msg/TwistStamped',
                                         'best_effort volatile keep_last 5', 'map'),),
        pose_source='AP_DDS: /ap/pose/filtered, PoseStamped ENU relative to home, frame '
                    'base_link, best effort volatile depth 5'),
    'px4': VehicleProfile(
        name='px4',
        summary='PX4 through uXRCE-DDS (px4_msgs): px4_bridge sends NED TrajectorySetpoint '
                'with an OffboardControlMode heartbeat',
        pose_topic='pose', pose_frame_id='map', pose_qos='sensor_data',
        vehicle_nodes=(NodeSpec(*_BRIDGE, params={'output': 'both', 'frame_id': 'map',
                                                  'yaw_mode': 'hold'}),
                       NodeSpec('px4_bridge', 'uavbc_ros.nodes.px4_bridge')),
        autopilot_inputs=(AutopilotInput('/fmu/in/trajectory_setpoint',
                                         'px4_msgs/msg/TrajectorySetpoint',
                                         'best_effort volatile keep_last', 'NED'),
                          AutopilotInput('/fmu/in/offboard_control_mode',
                                         'px4_msgs/msg/OffboardControlMode',
                                         'best_effort volatile keep_last', 'NED')),
        pose_source='px4_bridge converts /fmu/out/vehicle_local_position (NED, best effort, '
                    'transient local) to pose (ENU, frame map)'),
}
VEHICLES = tuple(PROFILES)


def get_profile(name: str) -> VehicleProfile:
    """Return the profile ``name``; raises ValueError naming the allowed profiles."""
    try:
        return PROFILES[name]
    except (KeyError, TypeError):
        raise ValueError('unknown vehicle profile {!r}: allowed are {}'.format(
            name, ', '.join(VEHICLES))) from None


#: Nodes of ``uavbc mission`` that only the ``sim`` profile runs.
SIM_ONLY_NODES = ('vehicle_sim',)


def mission_processes(vehicle: str, mission_nodes: Mapping[str, str]
                      ) -> list[tuple[str, str, list[str]]]:
    """Return (executable, module, extra ROS arguments) of the ``uavbc mission`` processes.

    ``mission_nodes`` is the runner's executable -> module table (planner,
    backscatter_controller, channel_sim, vehicle_sim).  For ``sim`` it is returned as it is,
    with no extra arguments; for an autopilot profile ``vehicle_sim`` is replaced by the
    profile's bridge node(s), and every node that reads ``pose`` gets the profile's pose
    remapping and frame.  Raises ValueError for an unknown profile.
    """
    profile = get_profile(vehicle)
    if profile.name == 'sim':
        return [(name, module, []) for name, module in mission_nodes.items()]
    pose = profile.pose_arguments().ros_arguments()
    out = [(name, module, list(pose)) for name, module in mission_nodes.items()
           if name not in SIM_ONLY_NODES]
    out += [(spec.executable, spec.module, spec.ros_arguments())
            for spec in profile.vehicle_nodes]
    return out


def mission_ready_topics(vehicle: str, publishers: Mapping[str, str],
                         subscriptions: Mapping[str, set]
                         ) -> tuple[dict[str, str], dict[str, set]]:
    """Return the runner's readiness tables (topic -> publisher / subscribers) for ``vehicle``.

    For an autopilot profile the pose is published by the autopilot (or its bridge) on the
    profile's pose topic, and the first bridge node takes ``vehicle_sim``'s subscriptions.
    """
    profile = get_profile(vehicle)
    if profile.name == 'sim':
        return dict(publishers), {t: set(n) for t, n in subscriptions.items()}
    bridge = profile.vehicle_nodes[0].executable
    pubs = {(profile.pose_topic if t == 'pose' else t):
            (profile.pose_source if t == 'pose' else n) for t, n in publishers.items()}
    subs: dict[str, set] = {}
    for topic, nodes in subscriptions.items():
        nodes = {bridge if n in SIM_ONLY_NODES else n for n in nodes}
        subs[profile.pose_topic if topic == 'pose' else topic] = nodes
    return pubs, subs


def _param_text(value: Any) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (list, tuple)):
        return '[' + ','.join(_param_text(v) for v in value) + ']'
    return str(value)
