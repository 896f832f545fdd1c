# smoke: every stage, tiny budgets; seconds. Used by the test suite.
seed: 0
pareto:
  runs: 2
  pop_size: 24
  generations: 5
boundary:
  beyond_front_samples: 2000
evaluation:
  scales: ["20x2", "50x5"]
  episodes: 6
  chunk_size: 3
  ortools_time_limit_s: 0.5
