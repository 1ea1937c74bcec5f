format: rlga_map/1
name: eval_curved
description: >
  EVALUATION ONLY (never learnt in: the name starts with eval_, and learning refuses it). Curved walls,
  as polygons (chords of 10-15 degrees, points rounded to mm): a 12 x 6 m room whose east end is a
  semicircle of radius 3 m (a long concave curve), whose north wall bulges 1 m into the room along an
  arc of radius 2 m (a convex curve entered and left through 60-degree corners), whose south wall
  carries a half-round column of radius 0.8 m (concave corner, convex half circle, concave corner), with
  a rounded south-west corner (radius 1.5 m) and a free-standing round pillar of radius 0.6 m
  (16-gon). Followed with the wall on the right the robot goes counter-clockwise round the room
  (starts 0-3, 5, 6) or clockwise round the pillar (start 4).
walls:
  # the room, counter-clockwise (the wall on the robot's right)
  - points: [[1.5, 0], [6.2, 0], [6.227, 0.207], [6.307, 0.4], [6.434, 0.566], [6.6, 0.693], [6.793, 0.773],
             [7, 0.8], [7.207, 0.773], [7.4, 0.693], [7.566, 0.566], [7.693, 0.4], [7.773, 0.207], [7.8, 0],
             [9, 0], [9.521, 0.046], [10.026, 0.181], [10.5, 0.402], [10.928, 0.702], [11.298, 1.072],
             [11.598, 1.5], [11.819, 1.974], [11.954, 2.479], [12, 3], [11.954, 3.521], [11.819, 4.026],
             [11.598, 4.5], [11.298, 4.928], [10.928, 5.298], [10.5, 5.598], [10.026, 5.819], [9.521, 5.954],
             [9, 6], [6.732, 6], [6.532, 5.714], [6.286, 5.468], [6, 5.268], [5.684, 5.121], [5.347, 5.03],
             [5, 5], [4.653, 5.03], [4.316, 5.121], [4, 5.268], [3.714, 5.468], [3.468, 5.714], [3.268, 6],
             [0, 6], [0, 1.5], [0.051, 1.112], [0.201, 0.75], [0.439, 0.439], [0.75, 0.201], [1.112, 0.051]]
    closed: true
  # round pillar, radius 0.6 m round (3.5, 2.5)
  - points: [[4.1, 2.5], [4.054, 2.73], [3.924, 2.924], [3.73, 3.054], [3.5, 3.1], [3.27, 3.054], [3.076, 2.924],
             [2.946, 2.73], [2.9, 2.5], [2.946, 2.27], [3.076, 2.076], [3.27, 1.946], [3.5, 1.9], [3.73, 1.946],
             [3.924, 2.076], [4.054, 2.27]]
    closed: true
starts:
  # wall on the right at ~0.5 m from the body (centre 0.74 m from it), heading along it
  - [3.5, 0.74, 0]        # south wall, heading east towards the half-round column
  - [11.26, 3.0, 90]      # on the east semicircle, heading north along it
  - [8.0, 5.26, 180]      # north wall, heading west towards the bulge
  - [0.74, 3.5, -90]      # west wall, heading south into the rounded corner
  - [3.5, 3.84, 0]        # north of the round pillar, heading east (clockwise round it)
  - [7.0, 1.54, 0]        # on top of the half-round column, heading east
  - [5.0, 4.26, 180]      # under the bulge, heading west along it
wall_side: right
