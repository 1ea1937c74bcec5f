"""rlga_ros: RL-GA robot learning (reinforcement learning + genetic algorithm + dynamic states) on ROS 2."""
import os as _os

# The core's matrices are small (220 states): a multi-threaded BLAS only adds hand-off cost, and it
# thrashes when several learners or nodes share the 2 cores (measured: a 220×220 solve 0.6 ms on one
# thread, 1.4 ms with two, 5 ms under load). Applies when rlga_ros is imported before numpy; a value
# set by the user wins.
_os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
