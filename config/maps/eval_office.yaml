format: rlga_map/1
name: eval_office
description: >
  EVALUATION ONLY (never learnt in: the name starts with eval_, and learning refuses it). A 13 x 9 m
  open-plan office: five free-standing 0.5 x 0.5 m columns, 0.5 m wide pilasters jutting 0.25 m out of
  the south and north walls (a concave + convex + convex + concave corner in 0.5 m), and a 4 x 3.5 m
  office in the north-east corner behind 0.2 m thick walls, entered through a 1.4 m door in the middle
  of its south wall (180-degree turns round both door jambs). Followed with the wall on the right the
  robot goes counter-clockwise round the outer wall and through the office (starts 0-4), or clockwise
  round a column (starts 5-6).
walls:
  # outer wall with its pilasters, counter-clockwise (the wall on the robot's right)
  - points: [[0, 0], [3.25, 0], [3.25, 0.25], [3.75, 0.25], [3.75, 0], [6.25, 0], [6.25, 0.25], [6.75, 0.25],
             [6.75, 0], [9.25, 0], [9.25, 0.25], [9.75, 0.25], [9.75, 0], [13, 0], [13, 9], [6.75, 9],
             [6.75, 8.75], [6.25, 8.75], [6.25, 9], [3.75, 9], [3.75, 8.75], [3.25, 8.75], [3.25, 9], [0, 9]]
    closed: true
  # the office: west wall and the west part of the south wall (0.2 m thick), then the east part
  - points: [[9, 9], [9, 5.5], [10.3, 5.5], [10.3, 5.7], [9.2, 5.7], [9.2, 9]]
  - points: [[13, 5.5], [11.7, 5.5], [11.7, 5.7], [13, 5.7]]
  # free-standing columns
  - {points: [[2.75, 2.75], [3.25, 2.75], [3.25, 3.25], [2.75, 3.25]], closed: true}
  - {points: [[2.75, 5.75], [3.25, 5.75], [3.25, 6.25], [2.75, 6.25]], closed: true}
  - {points: [[5.25, 2.75], [5.75, 2.75], [5.75, 3.25], [5.25, 3.25]], closed: true}
  - {points: [[5.25, 5.75], [5.75, 5.75], [5.75, 6.25], [5.25, 6.25]], closed: true}
  - {points: [[7.75, 2.75], [8.25, 2.75], [8.25, 3.25], [7.75, 3.25]], closed: true}
starts:
  # wall on the right at ~0.5 m from the body (centre 0.74 m from it), heading along it
  - [1.5, 0.74, 0]        # south wall, heading east towards the first pilaster
  - [12.26, 2.5, 90]      # east wall, heading north towards the office's south wall
  - [8.0, 8.26, 180]      # north wall, heading west towards a pilaster
  - [0.74, 6.0, -90]      # west wall, heading south
  - [9.94, 7.5, -90]      # inside the office, along its west wall, heading south
  - [5.5, 3.99, 0]        # north of a column, heading east (clockwise round it)
  - [2.01, 6.0, 90]       # west of a column, heading north (clockwise round it)
wall_side: right
