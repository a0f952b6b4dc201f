# Command a parallel-jaw gripper.
uint8 arm                        # DemonstrationStep.ARM_LEFT or ARM_RIGHT
float64 position                 # target opening in metres (0 = closed)
float64 max_effort               # newtons; <= 0 for the default
