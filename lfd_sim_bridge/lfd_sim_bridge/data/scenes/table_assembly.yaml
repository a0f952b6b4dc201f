# Thesis Ch. 5.4.1: partially assemble a small table (an IKEA LACK side table, scaled to the PR2's
# reach; sizes and the screw model in lfd_sim_bridge/table_assembly.py). The tabletop lies upside
# down in front of the robot, its threaded hole near the left front corner; one leg lies on the
# table to its left, its screw end pointing left. Each carries its own ArUco fiducial on its
# upward face. The leg's pose is given in full (it lies on its side): see
# table_assembly.leg_pose_spec(x, y, yaw_deg) for configurations.
name: table_assembly
robot:
  base: {position: [0.0, 0.0, 0.0], yaw_deg: 0}
  torso_lift: 0.20
  head_pan: 0.25
  head_tilt: 0.88
camera:
  width: 640
  height: 480
  fov_deg: 36
  near: 0.05
  far: 4.0
  noise_std: 2.0
table:
  size: [0.70, 1.20, 0.04]
  position: [0.75, 0.0]
  height: 0.75
  rgba: [0.55, 0.40, 0.25, 1]
objects:
  - id: tabletop
    shape: box
    size: [0.30, 0.30, 0.03]
    rgba: [0.92, 0.92, 0.90, 1]
    mass: 0.6
    friction: 0.8
    pose: {position: [0.62, 0.0], yaw_deg: 0}
    marker: {id: 20, size: 0.06, face: top}
  - id: leg
    shape: leg
    size: [0.04, 0.24, 0.008, 0.014]     # width, length, screw diameter, screw length
    rgba: [0.85, 0.85, 0.80, 1]
    mass: 0.20
    friction: 0.8
    # lying straight (axis along world y), screw end (-z) to the left: leg_pose_spec(0.55, 0.33, 0)
    pose: {position: [0.55, 0.33, 0.7701], quaternion: [0.70710678, 0.0, 0.0, 0.70710678]}
    # on the upward (+y) face, 7 cm from the centre towards the leg's top end
    marker: {id: 21, size: 0.03, offset: {position: [0.0, 0.0205, 0.07], quaternion: [0.0, 0.70710678, 0.70710678, 0.0]}}
