format: rlga_map/1
name: training
description: >
  Training environment, 12 x 8 m, closed. Followed with the wall on the right the robot goes
  counter-clockwise around everything: long straight runs along the south and east walls, a
  2.4 x 1.5 m alcove in the south wall (two convex + two concave corners), a 2 x 2.5 m block
  jutting out of the north wall (two concave + two convex corners), and a 3 x 3.5 m room in the
  north-east corner entered through a 1.2 m opening (a 180-degree turn around the 0.2 m wall end).
walls:
  # outer boundary, counter-clockwise (interior on the left, i.e. wall on the robot's right)
  - points: [[0, 1.5], [4.8, 1.5], [4.8, 0], [7.2, 0], [7.2, 1.5], [12, 1.5], [12, 8],
             [6, 8], [6, 5.5], [4, 5.5], [4, 8], [0, 8]]
    closed: true
  # north-east room: a 0.2 m thick west and south wall, leaving a 1.2 m opening to the east wall.
  # Thick, like real walls: a zero-thickness wall end is invisible to sonar (every echo off it is
  # grazing), so the 180-degree turn around it could never be learnt from the readings.
  - points: [[9, 8], [9, 4.5], [10.8, 4.5], [10.8, 4.7], [9.2, 4.7], [9.2, 8]]
starts:
  # wall on the right at ~0.5 m from the body (centre 0.74 m from the wall), heading along it
  - [1.5, 2.24, 0]        # south wall, heading east
  - [11.26, 2.6, 90]      # east wall, heading north towards the room opening
  - [7.5, 7.26, 180]      # north wall between block and room, heading west
  - [0.74, 6.0, -90]      # west wall, heading south
  - [9.94, 6.5, -90]      # inside the room, along its (0.2 m thick) west wall
  - [5.0, 4.76, 180]      # under the block, heading west
wall_side: right
