# paper: the paper's budgets (section 4.A: 6 NSGA-II runs, population 120, 40 generations).
seed: 0
pareto:
  runs: 6
  pop_size: 120
  generations: 40
boundary:
  speed_quantiles: [0.05, 0.95]
  speed_degree: 2
  beyond_front_samples: 10000
evaluation:
  scales: ["50x5", "100x10", "150x15"]  # paper section 4.C
  episodes: 250
  ortools_time_limit_s: 2.0
