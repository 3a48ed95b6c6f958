"""QoS profiles of the uavbc_ros topic contract (``docs/interfaces.md``).

* ``plan``, ``schedule``: reliable, transient_local, depth 1 (latched for late joiners).
* ``pose``: publishers use sensor-data QoS (best effort, volatile, depth 5; vehicle_sim in
  lockstep: reliable, depth 10, which best-effort readers match too); subscribers
  choose with a ``pose_qos`` parameter: ``sensor_data`` (default; matches both best-effort
  and reliable publishers such as MAVROS and ArduPilot DDS) or ``reliable``.
* scalars (``energy_j``, ``delivered_bits``, ``harvested_power_w``, ``rate_bps``,
  ``uplink_rate_bps``), ``backscatter/command`` and setpoints: reliable, volatile, depth 10.
* ``/diagnostics`` (absolute, shared by every node and namespace, as diagnostic_updater and
  diagnostic_aggregator expect): reliable, volatile, depth 10, for every publisher and
  subscriber (:func:`diagnostics_qos`); the status name is the node's fully qualified name
  (:func:`diagnostic_name`), so namespaced nodes stay distinct.

Functions return fresh profiles, so no module holds mutable state.
"""

from __future__ import annotations

from rclpy.qos import (DurabilityPolicy, HistoryPolicy, qos_profile_sensor_data, QoSProfile,
                       ReliabilityPolicy)

#: Topic of every node's DiagnosticArray: absolute, the ROS convention (diagnostic_updater,
#: diagnostic_aggregator, rqt_robot_monitor), the same in every namespace.
DIAGNOSTICS_TOPIC = '/diagnostics'

#: Accepted values of the ``pose_qos`` node parameter.
POSE_QOS_CHOICES = ('sensor_data', 'reliable')


def latched_qos() -> QoSProfile:
    """Reliable, transient_local, keep-last depth 1 (``plan`` and ``schedule``)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def stream_qos() -> QoSProfile:
    """Reliable, volatile, keep-last depth 10 (scalars, command, setpoints, diagnostics)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def diagnostics_qos() -> QoSProfile:
    """Reliable, volatile, keep-last depth 10: every ``/diagnostics`` publisher and reader.

    Volatile and reliable as diagnostic_updater's publisher (rclcpp and rclpy): a
    transient_local reader would not match those, and publishers republish periodically.
    """
    return stream_qos()


def diagnostic_name(node) -> str:
    """Status name of ``node`` on ``/diagnostics``: its fully qualified name.

    ``/planner`` in the root namespace, ``/ub1/planner`` under ``/ub1``: distinct per
    namespace, and grouped by :file:`config/diagnostics_aggregator.yaml`.
    """
    return node.get_fully_qualified_name()


def sensor_qos() -> QoSProfile:
    """Sensor-data QoS: best effort, volatile, depth 5 (``pose`` publishers)."""
    return QoSProfile(history=qos_profile_sensor_data.history,
                      depth=qos_profile_sensor_data.depth,
                      reliability=qos_profile_sensor_data.reliability,
                      durability=qos_profile_sensor_data.durability)


def reliable_pose_qos() -> QoSProfile:
    """Reliable, volatile, depth 10: the ``pose`` writer of vehicle_sim in lockstep.

    A reliable writer matches best-effort readers too, so every ``pose_qos`` still works.
    """
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def pose_subscription_qos(choice: str) -> QoSProfile:
    """Return the QoS of a ``pose`` subscription for a ``pose_qos`` parameter value.

    Raises
    ------
    ValueError
        naming the parameter when ``choice`` is not one of :data:`POSE_QOS_CHOICES`.

    """
    if choice == 'sensor_data':
        return sensor_qos()
    if choice == 'reliable':
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)
    raise ValueError('pose_qos must be one of {}, got {!r}'.format(
        ', '.join(POSE_QOS_CHOICES), choice))
