format: rlga_map/1
name: eval_corners
description: >
  EVALUATION ONLY (never learnt in: the name starts with eval_, and learning refuses it). A 10 x 8 m
  room whose corners are not right angles: a triangular wedge out of the south wall (a 105-degree
  convex turn at its tip between two 52-degree concave ones), a sharp wedge out of the west wall (a
  127-degree convex turn at its tip), a sawtooth notch in the east wall (39-degree concave, 77-degree
  convex), a trapezoidal alcove in the north wall (68-degree convex and concave turns) and a
  free-standing equilateral triangle of 1.2 m sides (three 120-degree convex turns). Followed with the
  wall on the right the robot goes counter-clockwise round the room (starts 0-3, 5) or clockwise
  round the triangle (start 4).
walls:
  # the room, counter-clockwise (the wall on the robot's right)
  - points: [[0, 0], [3, 0], [4, 1.3], [5, 0], [10, 0], [10, 2], [9.2, 3], [10, 4], [10, 7], [7.2, 7], [6.8, 8],
             [4.2, 8], [3.8, 7], [0, 7], [0, 4.5], [1.5, 3.75], [0, 3]]
    closed: true
  # free-standing triangle, sides 1.2 m, centred on (6, 4)
  - points: [[6, 4.693], [5.4, 3.654], [6.6, 3.654]]
    closed: true
starts:
  # wall on the right at ~0.5 m from the body (centre 0.74 m from it), heading along it
  - [1.5, 0.74, 0]        # south wall, heading east towards the wedge
  - [9.26, 1.0, 90]       # east wall, heading north towards the sawtooth notch
  - [9.0, 6.26, 180]      # north wall, heading west towards the alcove
  - [0.74, 6.0, -90]      # west wall, heading south towards the sharp wedge
  - [6.0, 2.914, 180]     # under the triangle, heading west (clockwise round it)
  - [5.5, 7.26, 180]      # in the alcove, along its back wall, heading west
wall_side: right
