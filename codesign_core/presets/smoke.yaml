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
  ortools_solution_limit: 10
  ortools_time_limit_s: 5.0
training:
  n_tasks: 20
  n_uavs: 2
  total_decisions: 1024
  n_envs: 8
  n_steps: 64
  batch_size: 128
  n_epochs: 2
  width: 32
