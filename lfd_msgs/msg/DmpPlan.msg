# A DMP plan: a Cartesian end-effector trajectory plus synchronized gripper (thesis Ch. 4.4.4).
std_msgs/Header header           # frame_id: frame of the poses (torso)
uint8 arm                        # DemonstrationStep.ARM_LEFT or ARM_RIGHT
CartesianPlanPoint[] points      # plan at dt resolution
bool at_goal                     # true if the plan ended within the goal threshold
