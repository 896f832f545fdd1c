# smoke: every stage at tiny budgets, in the paper's DAG shape (6 NSGA-II runs per case, the three paper
# scales), so a smoke run checks the graph a paper run executes; a minute or two. Used by the test suite.
# Accepts training.seeds: 2 through --config (claims over seeds, at smoke budget).
seed: 0
pareto:
  runs: 6
  pop_size: 24
  generations: 5
boundary:
  beyond_front_samples: 2000
evaluation:
  scales: ["50x5", "100x10", "150x15"]
  episodes: 6
  chunk_size: 3
  ortools_solution_limit: 10
  ortools_time_limit_s: 5.0
  best_of_rollouts: 4  # codesign@best-of-4 and feas-rnd@best-of-4 beside the policies (docs/ablations.md)
  augmented_symmetries: 8  # codesign@aug-8: its greedy plan on the 8 images of each instance under the square's symmetries
  animation_frames: 20
  generalization_scales: ["200x20"]  # the generalization table's plumbing, tiny
  generalization_episodes: 2
  generalization_ortools_episodes: 1
training:
  n_tasks: 20
  n_uavs: 2
  ppo:
    total_decisions: 1024
    n_envs: 8
    n_steps: 64
    batch_size: 128
    n_epochs: 2
  network:
    width: 32
