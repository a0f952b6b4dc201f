# One MCMC chain of the BP-AR-HMM sampler.
uint32 chain                    # chain index
uint64 seed                     # seed of this chain's random generator
uint32 iterations               # sweeps run
float64 log_likelihood          # marginal log likelihood of the data at the last sweep
uint32 num_motion_categories    # active motion categories at the last sweep
float64[] log_likelihood_trace  # log likelihood after each recorded sweep
