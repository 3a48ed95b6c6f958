"""The mission topics of the uavbc_ros topic contract, with their types and offered QoS.

Names are relative (resolved in the namespace of one UB), except ``diagnostics``: it is the
absolute ``/diagnostics`` that every node of every namespace shares (the ROS convention;
the status names carry the namespace).  Bags of the older layout hold a relative
``<ns>/diagnostics``; both are read.  The QoS classes are what the
publishers of the node set offer (``docs/recording.md``):

* ``latched``: reliable, transient_local, keep_last 1 (``plan``, ``schedule``);
* ``sensor``: best effort, volatile, keep_last 5 (``pose``, rclpy's sensor-data profile);
* ``reliable``: reliable, volatile, keep_last 10 (every other topic).

This module is pure data (no rclpy): the recorder turns the classes into rclpy QoS profiles,
the bag writer into rosbag2 ``offered_qos_profiles`` entries.
"""

from __future__ import annotations

import dataclasses


@dataclasses.dataclass(frozen=True)
class QosSpec:
    """The QoS policies that matter for matching and delivery (rmw names)."""

    reliability: str
    durability: str
    depth: int
    history: str = 'keep_last'


#: QoS classes of the contract.
QOS_CLASSES = {
    'latched': QosSpec(reliability='reliable', durability='transient_local', depth=1),
    'sensor': QosSpec(reliability='best_effort', durability='volatile', depth=5),
    'reliable': QosSpec(reliability='reliable', durability='volatile', depth=10),
}


@dataclasses.dataclass(frozen=True)
class TopicSpec:
    """One mission topic: relative name, ROS 2 message type and QoS class."""

    name: str
    msgtype: str
    qos_class: str
    #: types the topic had before (older bags), still read by report and replay
    legacy_msgtypes: tuple[str, ...] = ()
    #: True: the topic is the absolute ``/<name>``, shared by every namespace
    absolute: bool = False

    @property
    def record_name(self) -> str:
        """Return the name the recorder subscribes to: ``/diagnostics``, else relative."""
        return '/' + self.name if self.absolute else self.name

    @property
    def msgtypes(self) -> tuple[str, ...]:
        """Return every accepted type: the contract's first, then the legacy ones."""
        return (self.msgtype,) + self.legacy_msgtypes

    @property
    def qos(self) -> QosSpec:
        """Return the QoS the contract's publishers offer on this topic."""
        return QOS_CLASSES[self.qos_class]


#: The stamped scalar of the telemetry topics, and their layout before it (older bags).
STAMPED = 'uavbc_interfaces/msg/Float64Stamped'
FLOAT64 = 'std_msgs/msg/Float64'
#: Every topic a mission records, in the order of the contract.
MISSION_TOPICS: tuple[TopicSpec, ...] = (
    TopicSpec('plan', 'nav_msgs/msg/Path', 'latched'),
    TopicSpec('schedule', 'uavbc_interfaces/msg/Schedule', 'latched',
              ('std_msgs/msg/Float64MultiArray',)),
    TopicSpec('pose', 'geometry_msgs/msg/PoseStamped', 'sensor'),
    TopicSpec('harvested_power_w', STAMPED, 'reliable', (FLOAT64,)),
    TopicSpec('rate_bps', STAMPED, 'reliable', (FLOAT64,)),
    TopicSpec('uplink_rate_bps', STAMPED, 'reliable', (FLOAT64,)),
    TopicSpec('energy_j', STAMPED, 'reliable', (FLOAT64,)),
    TopicSpec('delivered_bits', STAMPED, 'reliable', (FLOAT64,)),
    TopicSpec('backscatter/command', 'uavbc_interfaces/msg/BackscatterCommand', 'reliable',
              ('std_msgs/msg/Float64MultiArray',)),
    TopicSpec('diagnostics', 'diagnostic_msgs/msg/DiagnosticArray', 'reliable', absolute=True),
)

#: Relative name -> spec.
MISSION_TOPIC_SPECS: dict[str, TopicSpec] = {spec.name: spec for spec in MISSION_TOPICS}
#: Absolute names of the topics shared by every namespace -> spec (``/diagnostics``).
GLOBAL_TOPIC_SPECS: dict[str, TopicSpec] = {spec.record_name: spec for spec in MISSION_TOPICS
                                            if spec.absolute}


def relative_name(topic: str, namespace: str) -> str | None:
    """Name of ``topic`` relative to ``namespace`` ('/ub1/plan', '/ub1' -> 'plan'), or None."""
    prefix = namespace.rstrip('/') + '/'
    if topic.startswith(prefix):
        return topic[len(prefix):]
    return None


def spec_for(topic: str) -> TopicSpec | None:
    """Spec of the mission topic that the absolute or relative name ``topic`` ends with.

    '/ub1/backscatter/command' -> the ``backscatter/command`` spec; None for other names.
    The longest matching relative name wins.
    """
    stripped = topic.strip('/')
    best = None
    for spec in MISSION_TOPICS:
        if stripped == spec.name or stripped.endswith('/' + spec.name):
            if best is None or len(spec.name) > len(best.name):
                best = spec
    return best
