# The main job's 3 novel test configurations for the whiteboard survey (thesis Ch. 4.5.3: "successfully
# replay the task in three novel configurations"): board and marker-holder placements used in none of
# the shipped demonstrations (bags/whiteboard/configurations.yaml: board x 0.70-0.75, y -0.04-0.06,
# yaw -8-6 deg; holder x 0.55-0.62, y 0.29-0.38), inside the region they cover, each checked
# reachable by the scripted teacher. The checkboxes move with the board, the pen with its holder.
# World frame, metres; yaw in degrees about z.
scene: whiteboard
configurations:
  - whiteboard: {position: [0.73, -0.01], yaw_deg: 3}
    marker_holder: {position: [0.60, 0.31], yaw_deg: 0}
  - whiteboard: {position: [0.71, 0.04], yaw_deg: -4}
    marker_holder: {position: [0.57, 0.36], yaw_deg: 0}
  - whiteboard: {position: [0.74, 0.00], yaw_deg: -6}
    marker_holder: {position: [0.60, 0.35], yaw_deg: 0}
