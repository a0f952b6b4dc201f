# Progress/completion of a trajectory sent to the robot.
uint8 EXECUTING=0
uint8 SUCCEEDED=1
uint8 STOPPED=2
uint8 ABORTED=3
std_msgs/Header header
uint8 arm
uint32 sequence                  # counts trajectories accepted by the robot
uint8 state                      # one of the constants above
string detail
