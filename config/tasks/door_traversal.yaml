# Defaults for learning door traversal (paper III.C): train through the 100 cm door, judge in a
# different room with a 90 cm door. The paper reuses the wall-following states; here they are blind to
# the door from the starts (nothing beyond 1.2 m, nothing on the left: 0/21 runs converged), so the
# door task has its own encoder: front + both sides, clipped at 4 m, trained by
#   rlga train-som --task door_traversal          (-> config/som/door_traversal.npz, byte-identical)
# The paper's setting: --set som=wall_following.
# Convergence is counted in attempts (at most 2 failed of 60 fresh single attempts through the 90 cm door):
# the certified judge's 12 ten-minute runs are ~480 traversals in a row, out of reach at ~93 % per
# traversal (0/11 certified in 480 min), and the paper's single run passes policies a re-test does not
# confirm; attempts-certified policies pass 95 % of fresh attempts (docs/RESULTS.md, section 5).
# The paper's rule: --set convergence.rule=paper; the wall-following judge: --set convergence.rule=certified.
task: door_traversal
train_map: door_100
som: door_traversal
convergence:
  test_map: door_90
  rule: attempts
# Experience replay (on by default for the RL-GA in wall following, where it was measured to help) stays
# off here: measured for doors, no significant gain (30 fresh seeds: 29/30 certified against 28/30, Fisher
# p = 1; docs/LEARNING.md, "Experience replay"). To use it: --set replay.buffer_steps=6000.
replay:
  buffer_steps: 0
