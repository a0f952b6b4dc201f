# Novel test configurations for models learned from bags/pick_and_place_b (lfd demo --bags
# bags/pick_and_place_b --configurations ...): 5 block placements used in no demonstration of
# either pick-and-place set and in none of the main job's novel ones, inside the region the
# demonstrations cover. World frame, metres; [x, y] rests the block on the table; yaw in degrees.
scene: pick_and_place
configurations:
  - red_block: {position: [0.60, 0.29], yaw_deg: 20}
    green_block: {position: [0.69, -0.02], yaw_deg: -5}
  - red_block: {position: [0.55, 0.31], yaw_deg: -5}
    green_block: {position: [0.64, 0.05], yaw_deg: 15}
  - red_block: {position: [0.63, 0.35], yaw_deg: 0}
    green_block: {position: [0.58, 0.02], yaw_deg: -25}
  - red_block: {position: [0.58, 0.23], yaw_deg: -25}
    green_block: {position: [0.72, 0.09], yaw_deg: 10}
  - red_block: {position: [0.66, 0.28], yaw_deg: 35}
    green_block: {position: [0.62, -0.04], yaw_deg: 0}
