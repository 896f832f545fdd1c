# paper: the paper's budgets (section 4.A: 6 NSGA-II runs, population 120, 40 generations).
seed: 0
pareto:
  runs: 6
  pop_size: 120
  generations: 40
mrta:
  same_talents_baseline: true  # a fixed-talent policy on the co-design's final team: co-design training vs good talents
  sequential_baseline: true  # a fixed-talent policy on the team a cheap proxy picks first: sequential design done well
srta:
  same_talents_baseline: true
  sequential_baseline: true
boundary:
  speed_quantiles: [0.05, 0.95]
  speed_degree: 2
  beyond_front_samples: 10000
evaluation:
  scales: ["50x5", "100x10", "150x15"]  # paper section 4.C
  episodes: 250
  ortools_solution_limit: 300
  ortools_time_limit_s: 30.0
  best_of_rollouts: 64  # codesign@best-of-64 and feas-rnd@best-of-64 beside the policies (docs/ablations.md)
  augmented_symmetries: 8  # codesign@aug-8: its greedy plan on the 8 images of each instance under the square's symmetries
  ortools_episodes: 50  # the ceiling on the first 50 instances of each scale: 1-30 s of search each
  # far beyond the training scale (issue "paper scale"): its own table in the report; OR-Tools on the first
  # 5 instances of each, each search capped at ortools_time_limit_s and flagged when capped
  generalization_scales: ["300x30", "500x50", "1000x100"]
  generalization_episodes: 25
  generalization_ortools_episodes: 5
training:  # paper section 4.B / the authors' settings: ~350k episodes, ~20M decisions
  n_tasks: 50
  n_uavs: 5
  seeds: 5  # independent training seeds of every learned policy: claims are made over seeds
  ppo:
    total_decisions: 20000000
    n_envs: 15
    n_steps: 2000
    batch_size: 500
    n_epochs: 10
    learning_rate: 0.00005
  network:
    decision_features: false  # the paper's network (GCAPCN + attention decoder only); quick keeps the extra features
  execution:
    checkpoint_every: 5
