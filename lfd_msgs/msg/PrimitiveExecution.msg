# One primitive executed during replay (thesis Algorithm 5 step 5).
string node                      # FSA node
string exemplar                  # exemplar chosen, "<demo_id>:<start>-<end>"
string coordinate_frame          # frame its goal was shifted by
uint8 arm
geometry_msgs/Pose planned_goal  # shifted goal (torso frame)
float64 planned_gripper
uint32 plan_points
bool success
string detail
