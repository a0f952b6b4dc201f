# The main job's 5 novel test configurations for pick-and-place (like thesis Fig. 4.1, bottom
# row): block placements not used in any shipped demonstration (bags/README.md lists those).
# World frame, metres; [x, y] rests the block on the table; yaw in degrees about z.
scene: pick_and_place
configurations:
  - red_block: {position: [0.55, 0.27], yaw_deg: 15}
    green_block: {position: [0.70, 0.08]}
  - red_block: {position: [0.64, 0.36], yaw_deg: -20}
    green_block: {position: [0.58, 0.10], yaw_deg: 30}
  - red_block: {position: [0.58, 0.21]}
    green_block: {position: [0.72, 0.00], yaw_deg: -15}
  - red_block: {position: [0.68, 0.30], yaw_deg: 30}
    green_block: {position: [0.62, 0.14]}
  - red_block: {position: [0.52, 0.34], yaw_deg: -10}
    green_block: {position: [0.66, -0.02], yaw_deg: 10}
