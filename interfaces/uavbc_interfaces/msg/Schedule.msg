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
