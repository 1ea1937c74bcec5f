format: rlga_map/1
name: eval_corridors
description: >
  EVALUATION ONLY (never learnt in: the name starts with eval_, and learning refuses it). A closed ring
  of 1.6 m wide corridors (narrower than the test map's 2 m), 10.2 x 9.2 m, around an island whose
  outline has four kinds of corners: 90-degree concave and convex corners, a chamfer (two 135-degree
  corners), and a 2 m wide tab jutting north (two convex + two concave corners in 6 m). The outer wall
  is the island's outline offset by 1.6 m (mitred). Followed with the wall on the right the robot goes
  counter-clockwise along the outer wall (starts 0-3) or clockwise round the island (starts 4-6), so
  every corner is met once as concave and once as convex.
walls:
  # outer wall, counter-clockwise (interior on the left, i.e. the wall on the robot's right)
  - points: [[0, 0], [8.26, 0], [10.2, 1.94], [10.2, 6.7], [7.7, 6.7], [7.7, 9.2], [2.5, 9.2], [2.5, 7.7],
             [0, 7.7]]
    closed: true
  # the island
  - points: [[1.6, 1.6], [7.6, 1.6], [8.6, 2.6], [8.6, 5.1], [6.1, 5.1], [6.1, 7.6], [4.1, 7.6], [4.1, 6.1],
             [1.6, 6.1]]
    closed: true
starts:
  # wall on the right at ~0.5 m from the body (centre 0.74 m from it, 0.86 m from the opposite wall)
  - [3.0, 0.74, 0]        # south corridor, outer wall, heading east towards the chamfer
  - [9.46, 4.0, 90]       # east corridor, outer wall, heading north
  - [5.0, 8.46, 180]      # north (tab) corridor, outer wall, heading west
  - [0.74, 4.0, -90]      # west corridor, outer wall, heading south
  - [5.0, 0.86, 180]      # south corridor, island on the right, heading west
  - [9.34, 4.0, -90]      # east corridor, island on the right, heading south towards the chamfer
  - [6.84, 6.8, -90]      # beside the tab, island on the right, heading south
wall_side: right
