# A whole, unsegmented demonstration of a task, resampled (10 Hz in the thesis) and smoothed.
std_msgs/Header header             # stamp: start of the demonstration; frame_id: frame of all poses (torso)
string demo_id                     # unique id of this demonstration, e.g. "pick_place_03"
string task_name                   # task it demonstrates, e.g. "pick_and_place"
string source_bag                  # path of the bag it was read from or written to ("" if none)
float64 rate_hz                    # sampling rate of steps in Hz
bool is_correction                 # true when recorded as an interactive correction (thesis Ch. 5.3.4)
string[] object_ids                # ids of the task objects, in the order of DemonstrationStep.object_poses
int32[] marker_ids                 # fiducial marker id of each object (same order; -1 if unknown)
DemonstrationStep[] steps          # the time steps
ArmSwitch[] arm_switches           # active-arm switch events, in time order
