# smoke: every stage, tiny budgets; seconds. Used by the test suite.
seed: 0
pareto:
  runs: 2
  pop_size: 24
  generations: 5
boundary:
  beyond_front_samples: 2000
