# State of the two-axis rotary table, published by rotary_table at its poll rate.

std_msgs/Header header
# false while the controller's port is closed or not answering.
bool connected
# Actual positions (deg) and velocities (deg/s) of the inner and outer axis.
float64 inner_position
float64 outer_position
float64 inner_velocity
float64 outer_velocity
# true while the axis' motion is not done (controller MD = 0).
bool inner_moving
bool outer_moving
bool motors_on
# Total outer-axis travel from home counting every turn (deg): the cable wrap.
float64 outer_wrap
# The running goal: , home, move_to or rotate.
string active_goal
# Last controller error (0: none) and the controller's text for it.
int32 last_error_code
string last_error_text
# table/stop calls since the node started: a run in progress ends when it rises (somebody pressed STOP).
uint32 stop_count
