# Starting configurations of the whiteboard-survey demonstrations (cf. thesis Ch. 4.5.3): the
# whiteboard (its checkboxes move with it) and the marker holder (the pen moves with it), world
# frame. Two demonstrations in each configuration; wb_07 ("over_head") starts from configuration 1.
scene: whiteboard
configurations:
  - whiteboard: {position: [0.72, 0.02], yaw_deg: 0}
    marker_holder: {position: [0.58, 0.34], yaw_deg: 0}
  - whiteboard: {position: [0.70, -0.04], yaw_deg: 6}
    marker_holder: {position: [0.55, 0.29], yaw_deg: 0}
  - whiteboard: {position: [0.75, 0.06], yaw_deg: -8}
    marker_holder: {position: [0.62, 0.38], yaw_deg: 0}
