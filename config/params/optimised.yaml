# The paper's GA-optimised combination (30 h of GA search on a Pentium M, section III.A).
ttd:
  beta: 0.288282
  lam: 0.869965
  gamma: 0.796462
  m: 53
