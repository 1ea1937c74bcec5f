# learner node (rlga_ros.nodes.learner_node): every LearningConfig field, dotted, plus the node's own.
# Same meaning and defaults as config/params/manual.yaml for `rlga learn`.
/**:
  ros__parameters:
    task: wall_following
    algo: rlga
    train_map: training
    som: wall_following
    seed: 1
    out_dir: runs/ros-learn
    save_every_s: 60.0
    mode: lockstep
    exit_on_done: true
    # ttd.*: the paper's manual selection (beta 0.35, lam 0.8, gamma 0.95, m 30) is the default of core
    # TTDParams, = config/params/manual.yaml; set ttd.beta etc. here only to change it
    rlga:
      replays: 5
      population_initial: 10
      max_generations: 10
    convergence:
      steps: 2000
      check_every_steps: 200
      budget_minutes: 180.0
      test_map: test
