"""The packed layout of the compiled learning loop: which slot of ``lp`` (floats), ``li`` (ints) and the
resumable state vector ``ls`` holds what, the loop's modes and the reasons it returns to Python.

One module of its own (as :mod:`.kernel_layout` for the judge) so that :mod:`.compiled_learning` (the
driver, no numba import) and :mod:`.learning_kernels` (the kernels) share it without importing each other.
"""

# float parameters ``lp``
L_BETA, L_GAMMA, L_LAM, L_EPS = range(4)
N_LP = 4

# int parameters ``li``
(
    J_ALGO,  # 0 = TTD baseline, 1 = RL-GA
    J_M,  # TTD truncation m
    J_CHECK_EVERY,
    J_BUDGET,  # robot steps of the budget
    J_RESET_AFTER,  # TTD: consecutive negatives after which the robot is put back at a start
    J_PROBLEM_NEG,  # RL-GA: consecutive negatives of a local problem / the end of a fitness run
    J_BACKTRACK,
    J_SOLVE_MARGIN,
    J_LEARNT_MARGIN,
    J_REPLAYS,
    J_CLOSE_TRAJ,  # markov_close_trajectory
) = range(11)
N_LI = 11

# the resumable state ``ls`` (int64)
(
    S_MODE,
    S_STEPS,  # robot steps (acts) so far
    S_STATE,  # encoder state of the robot's current observation
    S_LAST,  # the Markov model's current trajectory state (-1: none)
    S_RING_N,
    S_RING_HEAD,
    S_RUN,  # ProperControl's run of negatives
    S_NEG,  # negative reinforcements (stats.negatives)
    S_TELEPORTS,
    S_LP,  # local problems
    S_UNSOLVED,
    S_GEN,  # generations
    S_REPLAYS,
    S_LOCKED,  # locked states
    S_TL_N,  # timeline rows written
    S_TL_LP,  # counters at the last timeline row
    S_TL_GEN,
    S_GN,  # greedy stage: frames recorded
    S_HORIZON,
    S_TO_FAIL,
    S_CHROM,  # chromosome being evaluated (= evaluated so far at a generation's end)
    S_NPOP,
    S_EK,  # steps of the current evaluation
    S_BEST_N,  # length of the best sequence (actions)
    S_CHECKED,  # robot steps at the last convergence check
    S_GROW,  # which buffer to grow (R_GROW)
    S_EPISODES,
    S_RESTART_READY,  # the driver has put a restart pose (drawn by the task's sampler) in F_START
) = range(28)
N_LS = 28

# float state ``lf``: the body (x, y, theta, bias vx, bias vy, contacts) and the exploration start pose
F_BODY = 0  # 6 slots
F_START = 6  # 3 slots
N_LF = 9

# modes of the loop
M_RESTART, M_TTD, M_GREEDY_BEGIN, M_GREEDY, M_EVAL_BEGIN, M_EVAL = range(6)

# why the kernel returned
R_CHECK, R_BUDGET, R_GROW, R_EXPLORE, R_GENERATION, R_RESTART = 1, 2, 3, 4, 5, 6
# which buffer R_GROW asks for
G_FLAGS, G_GREEDY, G_TIMELINE = 1, 2, 3

# experience replay (``replay.*``, :mod:`.replay`; kernels ``replay_*`` in :mod:`.learning_kernels`, driver
# side :mod:`.compiled_replay`): the int vector ``rb`` of its parameters and state
(
    B_ON,  # 0 = replay off: the kernels never touch the buffer
    B_BUFFER_STEPS,
    B_SEGMENT_STEPS,
    B_EVERY,  # every_steps
    B_SEGMENTS,  # segments a burst
    B_PRIORITISED,  # round(segments · prioritise_failures), Python's rounding
    B_CAP,  # capacity of the step ring (buffer_steps + segment_steps)
    B_SEG_CAP,  # capacity of the segment ring (buffer_steps + 1)
    B_FIRST,  # segment ring index of the oldest closed segment
    B_NSEG,  # closed segments held
    B_STEPS,  # steps in closed segments
    B_OPEN_START,  # step ring index of the open segment's first step
    B_OPEN_N,  # steps of the open segment
    B_OPEN_END,  # the state after its last step (-1: none)
    B_OPEN_TERM,
    B_OPEN_NEG,  # it holds a negative reinforcement
    B_SINCE,  # robot steps since the last burst
    B_BURSTS,
    B_REPLAYED,  # segments replayed
    B_REPLAYED_STEPS,
    B_PENDING,  # 1: learn_loop returned R_REPLAY mid-step; it finishes that step's reaction when called again
    B_PEND_A,  # the interrupted step's action (its reinforcement: ``rep[13][0]``)
) = range(22)
N_RB = 22
R_REPLAY = 7  # learn_loop's return: a replay burst is due (the driver runs ``replay_burst``, then calls again)
# columns of the segment ring ``segs``
SG_START, SG_LEN, SG_END, SG_TERM, SG_NEG = range(5)
