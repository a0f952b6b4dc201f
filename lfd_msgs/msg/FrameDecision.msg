# Why a segment got its coordinate frame (thesis Ch. 4.4.3).
string demo_id
uint8 arm
uint32 segment_index             # index into the demo's DemoLabels.segments
int32 motion_category
string coordinate_frame          # the decision: object id, "torso", ..., or "none"
string[] candidate_frames        # the candidate frames examined
uint32[] cluster_sizes           # size of the (non-singleton) cluster holding this segment in each candidate frame; 0 = none
bool tie                         # true if several frames had the same largest cluster; broken by the frame that moved least during
                                 # the segment, then the frame nearest the segment's end point, then candidate order (reason says which)
string reason                    # human-readable explanation
