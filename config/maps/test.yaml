format: rlga_map/1
name: test
description: >
  Test environment (different from training), 12 x 10.5 m: a 2 m wide corridor along the south
  (dead end in the west), a 2 m corridor going north whose south-east corner is chamfered (two
  135-degree corners), and a 7.5 x 4.5 m room at its north end with a chamfered (135-degree)
  north-west corner and a free-standing 1 x 0.9 m pillar. Followed with the wall on the right the
  robot goes counter-clockwise around the whole boundary.
walls:
  - points: [[0, 0], [9, 0], [10, 1], [10, 6], [12, 6], [12, 10.5], [5.5, 10.5], [4.5, 9.5],
             [4.5, 6], [8, 6], [8, 2], [0, 2]]
    closed: true
  # pillar in the room
  - points: [[7.6, 8.0], [8.6, 8.0], [8.6, 8.9], [7.6, 8.9]]
    closed: true
starts:
  - [2.0, 0.74, 0]        # south corridor, south wall on the right, heading east
  - [9.26, 3.5, 90]       # north corridor, east wall, heading north
  - [11.26, 8.0, 90]      # room, east wall, heading north
  - [7.0, 9.76, 180]      # room, north wall, heading west (pillar on the left)
  - [8.74, 4.0, -90]      # north corridor, west wall, heading south
  - [4.0, 1.26, 180]      # south corridor, north wall, heading west towards the dead end
wall_side: right
