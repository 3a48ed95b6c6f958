"""The message types of ``uavbc_interfaces``, for reading and writing bags without ROS.

``interfaces/uavbc_interfaces/msg/*.msg`` is the definition that rosidl generates the
ROS 2 message classes from.  Bag tools (``rosbags``) need the same definitions to
(de)serialize CDR without a ROS runtime; :data:`MSG_DEFINITIONS` carries their text, and
``test/test_interfaces_package.py`` fails when it differs from the ``.msg`` files.
"""

from __future__ import annotations

#: ROS 2 type name -> text of its ``.msg`` file (comments included, as rosidl reads it).
MSG_DEFINITIONS: dict[str, str] = {
    'uavbc_interfaces/msg/Float64Stamped': """\
# A scalar sample with the ROS time it refers to.
#
# Used by uavbc_ros for the telemetry topics whose name carries the unit
# (harvested_power_w, rate_bps, uplink_rate_bps, energy_j, delivered_bits).
# header.stamp is the ROS time the value is valid at (not the time it was sent);
# header.frame_id is empty.

std_msgs/Header header
float64 data
""",
    'uavbc_interfaces/msg/BackscatterCommand': """\
# The command of the UB's backscatter front end, from the backscatter controller.
#
# header.stamp is the ROS time from which the command holds; it holds until the next
# command.  In a slot n the UB first harvests (MODE_HARVEST) for (1 - tau_n) slot_s, then
# backscatters (MODE_BACKSCATTER) with reflection coefficient eta for tau_n slot_s.

uint8 MODE_HARVEST=0
uint8 MODE_BACKSCATTER=1

std_msgs/Header header
uint8 mode
# reflection coefficient eta_n, in [0, 1); 0 while harvesting
float64 eta
# slot index n of the schedule (0 .. N)
int32 slot
# id of the plan (schedule) the command executes
uint32 plan_id
""",
}


def register_uavbc_types(typestore) -> None:
    """Add the ``uavbc_interfaces`` types to a rosbags ``typestore`` (idempotent)."""
    from rosbags.typesys import get_types_from_msg

    missing = {name: text for name, text in MSG_DEFINITIONS.items()
               if name not in typestore.types}
    types: dict = {}
    for name, text in missing.items():
        types.update(get_types_from_msg(text, name))
    if types:
        typestore.register(types)
