# quick: the paper's comparison (co-design vs fixed-talent baselines) over 3 training seeds, in about 110 minutes
# on 2 CPU cores. The Pareto stage is cheap, so it uses the paper's NSGA-II budget (6 runs x population 120 x
# 40 generations). Every learned policy (2 co-designs, 3 baselines) is trained with 3 seeds: 15 trainings of
# 204,800 decisions (100 PPO updates; the paper: about 20M), two at a time; claims are made over seeds.
# Evaluation: 100 unseen instances per scale (the paper: 250), the same for every policy and seed; OR-Tools,
# the ceiling, searches 300 solutions per instance (deterministic; 30 s safety cap) on the first 20 of them.
# The co-design also plays as a planner (best of 64 rollouts), and at three scales up to 20x the training one.
# After PPO every learned policy self-improves for 8 rounds (docs/training.md).
seed: 0
pareto:
  runs: 6
  pop_size: 120
  generations: 40
evaluation:
  scales: ["50x5", "100x10", "150x15"]
  episodes: 100
  ortools_solution_limit: 300
  ortools_time_limit_s: 30.0
  best_of_rollouts: 64  # codesign@best-of-64 and feas-rnd@best-of-64 beside the policies (docs/ablations.md)
  augmented_symmetries: 8  # codesign@aug-8: its greedy plan on the 8 images of each instance under the square's symmetries
  ortools_episodes: 20
  # far beyond the training scale, as in the paper preset: the co-design and nearest-feasible on 25 instances
  # of each, OR-Tools on the first 5 (each search capped at 30 s and flagged when capped)
  generalization_scales: ["300x30", "500x50", "1000x100"]
  generalization_episodes: 25
  generalization_ortools_episodes: 5
training:
  n_tasks: 50
  n_uavs: 5
  total_decisions: 204800
  n_envs: 16
  n_steps: 128
  batch_size: 512
  n_epochs: 10
  learning_rate: 0.0003
  # after PPO, 8 rounds of cloning the policy's own best of 64 sampled rollouts on 256 training instances:
  # the lever measured to lift the learned allocation past nearest-feasible (docs/ablations.md,
  # `self-improvement-k64`: +0.010 [+0.007, +0.013] on the same team; 33 s a round, about 4.4 min a training)
  self_improvement_rounds: 8
  self_improvement_instances: 256
  self_improvement_rollouts: 64
  seeds: 3
