format: rlga_map/1
name: door_80
description: >
  Door traversal scenario (paper Fig. 8): a 6 x 8 m room split by a wall across it at y = 4 m
  with a single door of 0.80 m clear width (between the frame ends) centred at x = 3 m.
  Random starts are drawn in the start region 1.5-3 m in front of the door, heading towards it
  (door normal, +90 deg) +- start_heading_spread_deg.
walls:
  - points: [[0, 0], [6, 0], [6, 8], [0, 8]]
    closed: true
  # the wall across the room, interrupted by the door
  - points: [[0, 4], [2.6, 4]]
  - points: [[3.4, 4], [6, 4]]
door: {center: [3.0, 4.0], width: 0.80, normal_deg: 90}
start_region: [[2.2, 2.5], [3.8, 2.5], [4.5, 1.0], [1.5, 1.0]]
start_heading_spread_deg: 30
starts:
  - [3.0, 2.0, 90]
  - [2.5, 1.5, 80]
  - [3.5, 2.5, 100]
  - [3.0, 1.2, 90]
wall_side: right
