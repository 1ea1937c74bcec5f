format: rlga_map/1
name: learn_long
description: >
  LEARNING ONLY. A long room, 16 x 5 m, with two alcoves in the south wall (2.2 m wide x 1 m deep and
  2 m wide x 0.8 m deep: four convex and four concave corners each) and two 0.2 m thick wall ends jutting
  2.2 m into the room, one from the north wall (x = 8) and one from the south wall (x = 13): U-turns round
  their ends, from either side. Followed with the wall on the right the robot goes counter-clockwise
  round everything. (A 1.6 m wide first alcove was tried first: the reactive controller was proper in 2 of
  30 runs, 27 failures in the alcove, like a dead end, so it was widened.)
walls:
  # outer wall, counter-clockwise (interior on the left, i.e. the wall on the robot's right)
  - points: [[0, 1], [3, 1], [3, 0], [5.2, 0], [5.2, 1], [9, 1], [9, 0.2], [11, 0.2], [11, 1], [16, 1], [16, 6],
             [0, 6]]
    closed: true
  # a wall end out of the north wall (0.2 m thick, like the training map's room wall)
  - points: [[7.9, 6], [7.9, 3.8], [8.1, 3.8], [8.1, 6]]
  # a wall end out of the south wall
  - points: [[12.9, 1], [12.9, 3.2], [13.1, 3.2], [13.1, 1]]
starts:
  # wall on the right at ~0.5 m from the body (centre 0.74 m from it), heading along it
  - [1.2, 1.74, 0]        # south wall, heading east towards the first alcove
  - [15.26, 3.0, 90]      # east wall, heading north
  - [12.0, 5.26, 180]     # north wall, heading west towards the north wall end
  - [8.84, 5.0, -90]      # along the north wall end's east face, heading south to its end
  - [0.74, 4.0, -90]      # west wall, heading south
  - [12.16, 2.0, 90]      # along the south wall end's west face, heading north to its end
wall_side: right
