format: rlga_map/1
name: learn_tloop
description: >
  LEARNING ONLY (an extra learning map for train_map lists, e.g. train_map: training,learn_tloop,learn_long,learn_lcorr).
  11 x 12 m: a closed ring of 1.8 m corridors round a 7.4 x 4.4 m island, and at the middle of the north
  corridor a T-junction into a 1.6 m wide, 1.5 m long spur that opens into a 3 x 2.5 m room (0.7 m
  shoulders each side: convex then concave corners, the room's far corners concave). Followed with the
  wall on the right the robot goes counter-clockwise along the outer wall (starts 0-5; up the spur, round
  the room and back) or clockwise round the island (starts 6-7), past the junction's two convex corners.
  (A 1.6 m dead end instead of the room was tried first: the reactive controller fails its U-turn in
  25 of 25 runs, so it was no place to learn.)
walls:
  # outer wall, counter-clockwise (interior on the left, i.e. the wall on the robot's right)
  - points: [[0, 0], [11, 0], [11, 8], [6.6, 8], [6.6, 9.5], [7.3, 9.5], [7.3, 12], [4.3, 12], [4.3, 9.5],
             [5, 9.5], [5, 8], [0, 8]]
    closed: true
  # the island
  - points: [[1.8, 1.8], [9.2, 1.8], [9.2, 6.2], [1.8, 6.2]]
    closed: true
starts:
  # wall on the right at ~0.5 m from the body (centre 0.74 m from it), heading along it
  - [3.0, 0.74, 0]        # south corridor, outer wall, heading east
  - [10.26, 4.0, 90]      # east corridor, outer wall, heading north
  - [9.0, 7.26, 180]      # north corridor, outer wall, heading west towards the junction
  - [5.86, 8.5, 90]       # in the spur, its east wall, heading north towards the room
  - [6.3, 11.26, 180]     # in the room, its north wall, heading west
  - [0.74, 4.0, -90]      # west corridor, outer wall, heading south
  - [5.0, 1.06, 180]      # south corridor, island on the right, heading west
  - [9.94, 4.0, -90]      # east corridor, island on the right, heading south
wall_side: right
