# Progress of long-running work (segmentation, learning, replay), published on a topic and used as action feedback.
std_msgs/Header header
string task                      # "segment", "learn", "replay", "record"
string stage                     # e.g. "sampling", "frames", "dmp", "fsa", "executing"
uint32 chain                     # segmentation: chain index
uint32 iteration                 # segmentation: sweep index
uint32 total_iterations
float64 log_likelihood           # segmentation: current log likelihood
uint32 num_motion_categories     # segmentation: current number of motion categories
float64 fraction                 # overall fraction done, 0..1
PrimitiveExecution primitive     # replay: the primitive being executed
string message                   # human-readable status
