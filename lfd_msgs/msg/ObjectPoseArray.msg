# All task objects seen in one camera frame (or the ground truth).
std_msgs/Header header           # stamp of the image; frame_id: torso
ObjectPose[] objects
