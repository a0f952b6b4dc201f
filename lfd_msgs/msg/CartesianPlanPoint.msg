# One timed point of a Cartesian plan (cf. trajectory_msgs/JointTrajectoryPoint, dmp/DMPPoint).
builtin_interfaces/Duration time_from_start
geometry_msgs/Pose pose          # end-effector pose (torso frame); orientation is a unit quaternion
geometry_msgs/Twist velocity     # linear (m/s) and angular (rad/s) velocity
float64 gripper                  # gripper opening (m)
float64 gripper_velocity         # gripper opening rate (m/s)
