# The paper's manual selection (section III.A): best of a small grid tried by hand.
ttd:
  beta: 0.35
  lam: 0.8
  gamma: 0.95
  m: 30
