# Thesis Ch. 4.5.3: the whiteboard survey. Pick the (red) marker pen out of its holder and draw an
# X in the "robot" checkbox, ignoring "male" and "female". The holder carries a fiducial on its
# front; each checkbox has its own fiducial one inch (0.0254 m) to its left. The pen moves with its
# holder and the checkboxes with the whiteboard unless they are given their own poses.
name: whiteboard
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
  noise_std: 2.0          # sensor noise, grey levels
table:
  size: [0.70, 1.20, 0.04]
  position: [0.75, 0.0]
  height: 0.75
  rgba: [0.55, 0.40, 0.25, 1]
objects:
  - id: whiteboard
    shape: box
    size: [0.36, 0.50, 0.012]
    rgba: [0.97, 0.97, 0.97, 1]
    mass: 0                  # static
    pose: {position: [0.72, 0.02], yaw_deg: 0}
  - id: checkbox_robot
    shape: box
    size: [0.03, 0.03, 0.002]
    rgba: [0.15, 0.15, 0.20, 1]
    mass: 0
    attached_to: whiteboard
    pose: {position: [0.62, 0.06], yaw_deg: 0}
    # 1 inch to the left of the box: 0.015 (half box) + 0.0254 + 0.0233 (half the printed square)
    marker: {id: 11, size: 0.04, offset: {position: [0.0, 0.0637, 0.0015], quaternion: [0, 0, -0.70710678, 0.70710678]}}
  - id: checkbox_male
    shape: box
    size: [0.03, 0.03, 0.002]
    rgba: [0.15, 0.15, 0.20, 1]
    mass: 0
    attached_to: whiteboard
    pose: {position: [0.72, 0.06], yaw_deg: 0}
    marker: {id: 12, size: 0.04, offset: {position: [0.0, 0.0637, 0.0015], quaternion: [0, 0, -0.70710678, 0.70710678]}}
  - id: checkbox_female
    shape: box
    size: [0.03, 0.03, 0.002]
    rgba: [0.15, 0.15, 0.20, 1]
    mass: 0
    attached_to: whiteboard
    pose: {position: [0.82, 0.06], yaw_deg: 0}
    marker: {id: 13, size: 0.04, offset: {position: [0.0, 0.0637, 0.0015], quaternion: [0, 0, -0.70710678, 0.70710678]}}
  - id: marker_holder
    shape: container
    size: [0.042, 0.042, 0.085]
    wall: 0.006              # inner 0.030 m: the 0.024 m pen stands nearly upright
    rgba: [0.25, 0.30, 0.75, 1]
    mass: 0
    pose: {position: [0.58, 0.34], yaw_deg: 0}
    marker: {id: 10, size: 0.035, face: front}
  - id: marker
    shape: cylinder
    size: [0.012, 0.15]      # radius, height
    rgba: [0.85, 0.10, 0.10, 1]
    mass: 0.02
    friction: 1.0
    attached_to: marker_holder
    # standing on the holder's floor (holder centre z 0.7925, floor top 0.756): 0.756 + 0.075
    pose: {position: [0.58, 0.34, 0.8315]}
