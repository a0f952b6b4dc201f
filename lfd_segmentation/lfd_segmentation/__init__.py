"""BP-AR-HMM segmentation of demonstrations into motion categories (Niekum 2013 Ch. 4.4.2, 5.3.1): core library, ROS service/action node and command line.

Core API (no rclpy)::

    from lfd_segmentation import SegmentationConfig, segment_demonstrations, SkillLibrary
    seg = segment_demonstrations(demos, SegmentationConfig(), library=None, progress=None, cancel=None)
    res = fit([Y1, Y2, ...], SegmentationConfig(chains=3, iterations=200))   # plain (T, D) arrays
"""
from lfd_segmentation.config import SegmentationConfig  # noqa: F401
from lfd_segmentation.core import (FitResult, SegmentationProgress, fit,  # noqa: F401
                                   segment_demonstrations)
from lfd_segmentation.library import SkillLibrary  # noqa: F401
from lfd_segmentation.metrics import hamming_distance  # noqa: F401
from lfd_segmentation.sampler import SegmentationCancelled  # noqa: F401

__all__ = ["SegmentationConfig", "segment_demonstrations", "SkillLibrary", "SegmentationProgress",
           "SegmentationCancelled", "FitResult", "fit", "hamming_distance"]
