# Thesis Ch. 4.5.1 / 5.4.1: pick up the small red block, return home, place it on the larger
# green block, return home. Positions in metres, world frame (robot base_footprint at the origin,
# facing +x); [x, y] positions rest the object on the table top. Yaw in degrees about world z.
name: pick_and_place
robot:
  base: {position: [0.0, 0.0, 0.0], yaw_deg: 0}
  torso_lift: 0.20        # m (0 .. 0.33)
  head_pan: 0.25          # rad, towards the left arm's side of the table
  head_tilt: 0.88         # rad, looking down at the table ("the robot looks downward")
camera:
  width: 640
  height: 480
  fov_deg: 36             # vertical
  near: 0.05
  far: 4.0
  noise_std: 2.0          # sensor noise, grey levels
table:
  size: [0.70, 1.20, 0.04]   # x (depth), y (width), thickness
  position: [0.75, 0.0]      # centre of the top
  height: 0.75               # top surface
  rgba: [0.55, 0.40, 0.25, 1]
objects:
  - id: red_block
    shape: box
    size: [0.045, 0.045, 0.045]
    rgba: [0.85, 0.10, 0.10, 1]
    mass: 0.10
    friction: 1.0
    pose: {position: [0.60, 0.32], yaw_deg: 0}
    marker: {id: 1, size: 0.038, face: top}     # black square; printed 0.0443 with its margin
  - id: green_block
    shape: box
    size: [0.09, 0.09, 0.06]
    rgba: [0.10, 0.65, 0.20, 1]
    mass: 1.0
    friction: 1.0
    pose: {position: [0.65, 0.05], yaw_deg: 0}
    marker: {id: 2, size: 0.075, face: top}
