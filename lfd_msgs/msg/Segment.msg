# One segment of a demonstration: a maximal run of one motion category on one arm.
string demo_id              # demonstration it belongs to
uint8 arm                   # DemonstrationStep.ARM_LEFT or ARM_RIGHT
uint32 start_index          # first step of the segment (index into Demonstration.steps)
uint32 end_index            # last step of the segment, inclusive
int32 motion_category       # BP-AR-HMM motion category (mode) label; unique across arms
string coordinate_frame     # frame the segment takes place in: an object id, "torso", "gripper", "world", or "none"; "" = not yet detected
