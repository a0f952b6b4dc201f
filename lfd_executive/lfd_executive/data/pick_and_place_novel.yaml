# The main job's 5 novel test configurations for pick-and-place (like thesis Fig. 4.1, bottom
# row): block placements used in none of the shipped demonstrations (those are in
# bags/pick_and_place/configurations.yaml), inside the region the demonstrations cover.
# World frame, metres; [x, y] rests the block on the table; yaw in degrees about z.
scene: pick_and_place
configurations:
  - red_block: {position: [0.58, 0.27], yaw_deg: 10}
    green_block: {position: [0.68, 0.00]}
  - red_block: {position: [0.63, 0.33], yaw_deg: -15}
    green_block: {position: [0.56, 0.08], yaw_deg: 25}
  - red_block: {position: [0.56, 0.34], yaw_deg: 5}
    green_block: {position: [0.70, 0.06], yaw_deg: -20}
  - red_block: {position: [0.64, 0.25], yaw_deg: 30}
    green_block: {position: [0.58, -0.05]}
  - red_block: {position: [0.52, 0.26], yaw_deg: -20}
    green_block: {position: [0.66, 0.12], yaw_deg: 15}
