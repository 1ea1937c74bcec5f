# The door-traversal task through the node graph (with the other files or alone):
#   rlga launch learn --params-file config/nodes/door_traversal.yaml [--seed 4]
# /** reaches every node: the sim takes train_map as its map (the launcher reads it), the encoder and
# the learner both load the door encoder, the learner judges convergence in door_90 counted in attempts
# (as config/tasks/door_traversal.yaml: the nodes do not read the task preset, so it is mirrored here).
/**:
  ros__parameters:
    task: door_traversal
    train_map: door_100
    som: door_traversal
    replay:
      buffer_steps: 0   # the task preset's: replay helped wall following, not doors (docs/LEARNING.md)
    convergence:
      test_map: door_90
      rule: attempts
      budget_minutes: 480.0
