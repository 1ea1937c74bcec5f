/**:
  ros__parameters:
    convergence:
      budget_minutes: 2.0
