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
