# Starting configurations of the second pick-and-place demonstration set (bags/pick_and_place_b):
# 4 block placements used by neither the shipped set (bags/pick_and_place) nor any novel test set,
# inside the region the shipped demonstrations cover; pp_b_05 repeats configuration 1 with the
# teacher's "fast" variant (as pp_05 does). World frame, robot base at the origin facing +x,
# [x, y] rests the block on the table, yaw in degrees about z.
scene: pick_and_place
configurations:
  - red_block: {position: [0.62, 0.30], yaw_deg: -10}
    green_block: {position: [0.67, 0.08], yaw_deg: 20}
  - red_block: {position: [0.57, 0.35], yaw_deg: 25}
    green_block: {position: [0.63, -0.03], yaw_deg: -10}
  - red_block: {position: [0.65, 0.23], yaw_deg: 15}
    green_block: {position: [0.71, 0.03], yaw_deg: 5}
  - red_block: {position: [0.54, 0.27], yaw_deg: -30}
    green_block: {position: [0.61, 0.10], yaw_deg: 25}
