"""lfd_data: the one home of lfd's demonstration data model.

- :mod:`lfd_data.model`: dataclasses for demonstrations, observations, segments and
  segmentations (pure NumPy, no ROS).
- :mod:`lfd_data.geometry`: poses and unit quaternions (x, y, z, qx, qy, qz, qw; ROS order).
- :mod:`lfd_data.conversions`: dataclasses <-> lfd_msgs / geometry_msgs messages.
- :mod:`lfd_data.bags`: demonstrations <-> rosbag2 bags in MCAP storage.
"""
from lfd_data.model import (  # noqa: F401
    ARM_LEFT,
    ARM_NAMES,
    ARM_RIGHT,
    ArmSwitch,
    ChainSummary,
    DataError,
    SEGMENTATION_MIN_STEPS,
    DemoLabels,
    Demonstration,
    Observation,
    Segment,
    Segmentation,
    arm_index,
    segments_from_labels,
)

__version__ = "0.1.0"
