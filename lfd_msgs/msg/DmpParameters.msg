# A learned discrete DMP over end-effector position, orientation (unit quaternion) and gripper
# (thesis eqs. 4.1-4.4; quaternion part after Ude et al. 2014). Cf. dmp/DMPData.
string basis                     # "fourier" (thesis) or "rbf"
uint32 num_bases                 # basis functions per forcing dimension
float64 k_gain                   # spring constant K
float64 d_gain                   # damping constant D (critical: 2*sqrt(K))
float64 alpha                    # canonical-system constant: tau*ds/dt = -alpha*s
float64 tau                      # temporal scaling of the demonstration (seconds)
uint32 forcing_dimensions        # rows of weights: 3 position + 3 orientation + 1 gripper = 7
float64[] weights                # forcing-term weights, row-major forcing_dimensions x num_bases
geometry_msgs/Pose start_pose    # x0 of the demonstration (torso frame)
geometry_msgs/Pose goal_pose     # g of the demonstration (its final pose)
float64 start_gripper            # gripper opening at the start (m)
float64 goal_gripper             # gripper opening at the end (m)
float64 demo_duration            # duration T of the demonstration (s)
geometry_msgs/Twist demo_start_velocity  # start velocity of the demonstration as learned (linear m/s, angular rad/s): with it a plan reproduces the exemplar
float64 demo_start_gripper_velocity      # rate of the gripper opening at the demonstration's start (m/s, < 0 closing); 0: at rest (older DMPs)
# orientation chart: "" or "goal" (rotation vector at the goal, |rotation| < pi) or "twist"
# (relative to the start, swing-twist, the twist about twist_axis unwrapped: a multi-turn segment
# such as a screwing, whose demonstrated total turn twist_angle exceeds pi)
string orientation_chart
geometry_msgs/Vector3 twist_axis # unit axis of the twist chart (start frame), zero for the goal chart
float64 twist_angle              # demonstrated total twist about twist_axis (rad), 0 for the goal chart
