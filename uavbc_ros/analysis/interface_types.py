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
    'uavbc_interfaces/msg/Schedule': """\
# The per-slot schedule of one plan (topic `schedule`), paired with its nav_msgs/Path.
#
# header.stamp is the plan stamp: the ROS time the planner published this plan.  It is
# unique per published plan and equal to the header.stamp of the nav_msgs/Path of the same
# plan on `plan`, so a consumer pairs the two exactly.  header.frame_id is the plan's frame.
# Slot n (n = 0 .. N) spans [start_time + n slot_s, start_time + (n + 1) slot_s): the UB
# harvests for (1 - tau[n]) slot_s, then backscatters with eta[n] for tau[n] slot_s.
# tau and eta have N + 1 entries (the full horizon; slot N is the final hover at q_F).

std_msgs/Header header
# 0 for the first plan of a mission, +1 on every published replan
uint32 plan_id
# mission start t0 (ROS time): the stamp of pose 0 of the plan
builtin_interfaces/Time start_time
# slot length delta_t, s
float64 slot_s
# backscatter fraction tau_n of slot n, in [0, 1]
float64[] tau
# reflection coefficient eta_n of slot n, in [0, eta_max] (eta_max < 1)
float64[] eta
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
