"""QoS profiles of the uavbc_ros topic contract (``docs/interfaces.md``).

* ``plan``, ``schedule``: reliable, transient_local, depth 1 (latched for late joiners).
* ``pose``: publishers use sensor-data QoS (best effort, volatile, depth 5; vehicle_sim in
  lockstep: reliable, depth 10, which best-effort readers match too); subscribers
  choose with a ``pose_qos`` parameter: ``sensor_data`` (default; matches both best-effort
  and reliable publishers such as MAVROS and ArduPilot DDS) or ``reliable``.
* scalars (``energy_j``, ``delivered_bits``, ``harvested_power_w``, ``rate_bps``,
  ``uplink_rate_bps``), ``backscatter/command``, setpoints and ``diagnostics``: reliable,
  volatile, depth 10.

Functions return fresh profiles, so no module holds mutable state.
"""

from __future__ import annotations

from rclpy.qos import (DurabilityPolicy, HistoryPolicy, qos_profile_sensor_data, QoSProfile,
                       ReliabilityPolicy)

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
