# Defaults for learning wall following (loaded before --params files).
task: wall_following
train_map: training
convergence:
  test_map: test
