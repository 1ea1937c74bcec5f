format: rlga_map/1
name: learn_lcorr
description: >
  LEARNING ONLY. An L-shaped ring of corridors, 13 x 12 m, round an L-shaped island; every leg has its own
  width: 2.0 m (south), 1.4 m (east end), 1.6 m (north of the long arm), 1.5 m (east of the tall arm),
  2.0 m (its top), 1.8 m (west). Five concave and one convex corners on the outer wall, five convex and
  one concave round the island. Followed with the wall on the right the robot goes counter-clockwise along
  the outer wall (starts 0-4) or clockwise round the island (starts 5-6).
walls:
  # outer wall, counter-clockwise (interior on the left, i.e. the wall on the robot's right)
  - points: [[0, 0], [13, 0], [13, 6], [6, 6], [6, 12], [0, 12]]
    closed: true
  # the island
  - points: [[1.8, 2.0], [11.6, 2.0], [11.6, 4.4], [4.5, 4.4], [4.5, 10.0], [1.8, 10.0]]
    closed: true
starts:
  # wall on the right at ~0.5 m from the body (centre 0.74 m from it), heading along it
  - [4.0, 0.74, 0]        # south corridor (2.0 m), outer wall, heading east
  - [12.26, 3.0, 90]      # east end (1.4 m), outer wall, heading north
  - [9.0, 5.26, 180]      # north of the long arm (1.6 m), outer wall, heading west
  - [3.0, 11.26, 180]     # top of the tall arm (2.0 m), outer wall, heading west
  - [0.74, 6.0, -90]      # west corridor (1.8 m), outer wall, heading south
  - [6.0, 1.26, 180]      # south corridor, island on the right, heading west
  - [12.34, 3.2, -90]     # east end (1.4 m), island on the right, heading south
wall_side: right
