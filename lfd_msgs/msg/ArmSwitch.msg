# An active-arm switch event (thesis Ch. 5.3.1): segmentation forces a break here.
uint32 step_index   # index of the first step at which to_arm is active
uint8 from_arm      # DemonstrationStep.ARM_LEFT or ARM_RIGHT
uint8 to_arm        # DemonstrationStep.ARM_LEFT or ARM_RIGHT
