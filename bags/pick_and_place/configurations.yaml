# Starting configurations of the pick-and-place demonstrations (cf. thesis Fig. 4.1): world frame,
# robot base at the origin facing +x, [x, y] rests the block on the table. pp_05 repeats
# configuration 1 with the teacher's "fast" variant.
scene: pick_and_place
configurations:
  - red_block: {position: [0.60, 0.32], yaw_deg: 0}
    green_block: {position: [0.65, 0.05], yaw_deg: 0}
  - red_block: {position: [0.55, 0.22], yaw_deg: 20}
    green_block: {position: [0.70, 0.12], yaw_deg: -15}
  - red_block: {position: [0.66, 0.36], yaw_deg: -25}
    green_block: {position: [0.60, -0.02], yaw_deg: 10}
  - red_block: {position: [0.53, 0.30], yaw_deg: 35}
    green_block: {position: [0.72, -0.05], yaw_deg: 30}
