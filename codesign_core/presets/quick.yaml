# quick: shows the paper's effect (co-design vs fixed-talent baselines) in well under an hour on 2 CPU
# cores. The Pareto stage is cheap, so it already uses the paper's NSGA-II budget (6 runs x population
# 120 x 40 generations); training is 400k decisions per policy (the paper: about 20M), evaluation 100
# episodes per scale (the paper: 250) with 1 s of OR-Tools search per instance.
seed: 0
pareto:
  runs: 6
  pop_size: 120
  generations: 40
evaluation:
  scales: ["50x5", "100x10", "150x15"]
  episodes: 100
  ortools_solution_limit: 50
  ortools_time_limit_s: 20.0
training:
  n_tasks: 50
  n_uavs: 5
  total_decisions: 400000
  n_envs: 16
  n_steps: 128
  batch_size: 512
  n_epochs: 10
  learning_rate: 0.0003
