# Result of BP-AR-HMM segmentation of a set of demonstrations (thesis Ch. 4.4.2, 5.3.1).
std_msgs/Header header
DemoLabels[] demos              # one entry per demonstration and arm that was segmented
uint32 num_motion_categories    # number of distinct motion categories over both arms
float64 log_likelihood          # log likelihood of the kept (best) chain
uint64 seed                     # master seed the chains' seeds were derived from
uint32 best_chain               # index of the kept chain
ChainSummary[] chains           # every chain that was run
string model_json               # full sampler state of the kept chain (motion-category parameters, preprocessing), JSON
