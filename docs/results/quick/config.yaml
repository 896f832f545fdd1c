preset: quick
seed: 0
split: test
cases:
- mrta
- srta
uav: {}
mrta:
  bounds: null
  speed_quantiles:
  - 0.005
  - 0.95
  capacity_degree: 2
  capacity_quantile: null
  capacity_model: front_envelope
  same_talents_baseline: true
  sequential_baseline: true
srta:
  bounds: null
  speed_quantiles: null
  upper_scale: 3.5
  capacity_degree: 4
  capacity_quantile: 0.25
  capacity_model: surface
  same_talents_baseline: true
  sequential_baseline: true
  training:
    ppo:
      target_kl: null
    network:
      peer_arrival_feature: false
    self_improvement:
      rounds: 16
      instances: 128
      front_candidates: 0
pareto:
  runs: 6
  pop_size: 120
  generations: 40
boundary:
  speed_quantiles:
  - 0.05
  - 0.95
  speed_degree: 2
  beyond_front_samples: 10000
execution:
  executor: threads
  workers: null
  ray_address: null
evaluation:
  scales:
  - 50x5
  - 100x10
  - 150x15
  episodes: 100
  chunk_size: 25
  ortools_solution_limit: 300
  ortools_time_limit_s: 30.0
  ortools_episodes: 20
  allow_late_arrivals: false
  executor: auto
  device: auto
  generalization_scales:
  - 300x30
  - 500x50
  - 1000x100
  generalization_episodes: 25
  generalization_ortools_episodes: 2
  best_of_rollouts: 64
  augmented_symmetries: 8
  landscape_points: 21
  animation_frames: 150
training:
  n_tasks: 50
  n_uavs: 5
  seeds: 3
  ppo:
    total_decisions: 204800
    n_envs: 16
    n_steps: 128
    batch_size: 512
    n_epochs: 4
    learning_rate: 0.0003
    gamma: 1.0
    gae_lambda: 1.0
    clip_range: 0.2
    target_kl: 0.02
    ent_coef: 0.0
    vf_coef: 0.5
    max_grad_norm: 0.5
    talent_log_prob_every_decision: false
    reward_timing: episode_end
  network:
    width: 128
    moments: 3
    hops: 3
    encoder_layers: 2
    talent_initial_log_std: -1.0
    decision_features: true
    peer_arrival_feature: true
    task_density_feature: false
    peer_race_summary: false
  imitation:
    decisions: 16384
    epochs: 12
    teacher: ortools
    ortools_solutions: 20
    learning_rate: null
  self_improvement:
    rounds: 16
    instances: 128
    rollouts: 8
    symmetries: 1
    epochs: 4
    learning_rate: null
    talent_candidates: 16
    front_candidates: 8
    talent_search_instances: 32
    talent_spread: 0.1
    window: 1
    planner_instances: 0
    planner_solutions: 300
    capacity_offsets:
    - -1
  execution:
    executor: ray
    device: auto
    checkpoint_every: 1
    keep_checkpoints: 3
