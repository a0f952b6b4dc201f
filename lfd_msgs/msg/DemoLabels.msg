# Segmentation of one demonstration for one arm.
string demo_id              # demonstration
uint8 arm                   # DemonstrationStep.ARM_LEFT or ARM_RIGHT
int32[] labels              # motion category per step (the first r steps take the label of step r); -1 where the arm was inactive
Segment[] segments          # segments in time order
