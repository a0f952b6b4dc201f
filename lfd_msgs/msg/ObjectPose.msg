# Pose of a task object as seen by a fiducial marker.
string object_id                 # task object id from the scene, e.g. "red_block"
int32 marker_id                  # fiducial (ArUco) marker id
geometry_msgs/PoseStamped pose   # object pose (header.frame_id: torso)
float64 reprojection_error       # marker corner reprojection error in pixels (0 for ground truth)
