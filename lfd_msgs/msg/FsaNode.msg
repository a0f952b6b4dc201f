# A node of the task FSA: a (split) motion category with its exemplars (thesis Ch. 5.3.2).
string name                      # unique name, e.g. "L3-A" (arm letter, motion category, split tags); "START", "END"
uint8 arm                        # DemonstrationStep.ARM_LEFT or ARM_RIGHT (meaningless for START/END)
int32 motion_category            # BP-AR-HMM label; -1 for START and END
string split_tag                 # "" unsplit, else the chain of A/B tags, e.g. "A", "AB"
string[] coordinate_frames       # distinct coordinate frames of its exemplars
Exemplar[] exemplars
bool has_classifier              # true if it has several successors and a transition classifier
string[] successors              # names of successor nodes
