format: rlga_map/1
name: learn_tloop
description: >
  LEARNING ONLY (an extra learning map for train_map lists, e.g. train_map: training,learn_tloop,learn_long,learn_lcorr).
  11 x 10.5 m: a closed ring of 1.8 m corridors round a 7.4 x 4.4 m island, and at the middle of the north
  corridor a T-junction into a 1.6 m wide, 2.5 m deep spur (a dead end: two concave corners 1.6 m apart,
  a U-turn unlike the test map's 2 m one). Followed with the wall on the right the robot goes
  counter-clockwise along the outer wall (starts 0-4; into the spur and out again) or clockwise round the
  island (starts 5-6), past the junction's two convex corners.
walls:
  # outer wall, counter-clockwise (interior on the left, i.e. the wall on the robot's right)
  - points: [[0, 0], [11, 0], [11, 8], [6.6, 8], [6.6, 10.5], [5, 10.5], [5, 8], [0, 8]]
    closed: true
  # the island
  - points: [[1.8, 1.8], [9.2, 1.8], [9.2, 6.2], [1.8, 6.2]]
    closed: true
starts:
  # wall on the right at ~0.5 m from the body (centre 0.74 m from it), heading along it
  - [3.0, 0.74, 0]        # south corridor, outer wall, heading east
  - [10.26, 4.0, 90]      # east corridor, outer wall, heading north
  - [9.0, 7.26, 180]      # north corridor, outer wall, heading west towards the junction
  - [5.86, 9.0, 90]       # in the spur, its east wall, heading north into the dead end
  - [0.74, 4.0, -90]      # west corridor, outer wall, heading south
  - [5.0, 1.06, 180]      # south corridor, island on the right, heading west
  - [9.94, 4.0, -90]      # east corridor, island on the right, heading south
wall_side: right
