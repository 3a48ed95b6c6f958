# A scalar sample with the ROS time it refers to.
#
# Used by uavbc_ros for the telemetry topics whose name carries the unit
# (harvested_power_w, rate_bps, uplink_rate_bps, energy_j, delivered_bits).
# header.stamp is the ROS time the value is valid at (not the time it was sent);
# header.frame_id is empty.

std_msgs/Header header
float64 data
