# One time step of a demonstration (thesis Ch. 5.3.1: x_t in SE(3) x SE(3) x R^2 plus object poses).
# Also used as the robot's current observation during replay.
uint8 ARM_LEFT=0
uint8 ARM_RIGHT=1

builtin_interfaces/Time stamp        # time of this step (sim or wall time of the recording)
geometry_msgs/Pose left_ee_pose      # left end-effector (gripper tool frame) pose in the torso frame, from FK
geometry_msgs/Pose right_ee_pose     # right end-effector pose in the torso frame, from FK
float64 left_gripper                 # left gripper opening in metres (0 = closed)
float64 right_gripper                # right gripper opening in metres (0 = closed)
sensor_msgs/JointState joint_state   # joint positions (and velocities where known) behind the poses above
uint8 active_arm                     # ARM_LEFT or ARM_RIGHT: the arm the teacher moves at this step
geometry_msgs/Pose[] object_poses    # last observed pose of each task object in the torso frame; order = Demonstration.object_ids
