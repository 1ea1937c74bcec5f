# Defaults for learning door traversal (paper III.C): train through the 100 cm door, judge in a
# different room with a 90 cm door. Same state encoder as wall following, as in the paper.
task: door_traversal
train_map: door_100
convergence:
  test_map: door_90
