# A task object in a simulated scene.
string object_id
string shape                     # "box" or "cylinder"
float64[] size                   # box: x y z; cylinder: radius height (m)
float64[] rgba
float64 mass
int32 marker_id
geometry_msgs/Pose pose          # pose in the world frame
