# quick: the paper's comparison, co-design against fixed-talent baselines and the controls that tell its steps
# apart, 3 training seeds of every learned policy, both cases, sized for two hours on 2 CPU cores
# (docs/reproduction.md, "The main job's time"). The same pipeline as `standard` with a lighter warm start, PPO's decisions in 4 epochs
# a batch (CleanRL's default), a sixteenth of the rounds' rollouts and the talent search on a quarter of each
# round's instances; `standard` has the levers' own budgets.
seed: 0
mrta:
  capacity_model: front_envelope  # capacity = the most packages of a Pareto design with no less range and speed
  speed_quantiles: [0.005, 0.95]  # the speed band spans the Q0.5-Q95 lines (docs/pareto.md)
  same_talents_baseline: true  # a fixed-talent policy on the co-design's final team: co-design training vs good talents
  sequential_baseline: true  # a fixed-talent policy on the team a cheap proxy picks first: sequential design done well
pareto:
  runs: 6  # the paper's NSGA-II budget: the stage is cheap
  pop_size: 120
  generations: 40
evaluation:
  scales: ["50x5", "100x10", "150x15"]
  episodes: 100  # held-out instances per scale (the paper: 250)
  ortools_solution_limit: 300  # OR-Tools' search per instance, in solutions (deterministic)
  ortools_time_limit_s: 30.0  # safety cap of one search
  ortools_episodes: 20  # the planners (OR-Tools, best-of-K) play the first 20 instances of each scale
  best_of_rollouts: 64  # codesign@best-of-64 and feas-rnd@best-of-64
  augmented_symmetries: 8  # codesign@aug-8: its greedy plan on the 8 images of each instance
  landscape_points: 21  # nearest-feasible on a 21 x 21 grid of the boundary (docs/pareto.md)
  generalization_scales: ["300x30", "500x50", "1000x100"]  # the co-design far beyond its training scale
  generalization_episodes: 25
  generalization_ortools_episodes: 2
training:
  n_tasks: 50
  n_uavs: 5
  seeds: 3  # training seeds of every learned policy
  ppo:
    total_decisions: 204800  # PPO decisions per policy (100 updates; the paper: about 20M)
    n_envs: 16
    n_steps: 128
    batch_size: 512
    n_epochs: 4  # passes over each batch of PPO (SB3's default: 10)
    learning_rate: 0.0003
    target_kl: 0.02  # PPO's KL early stop
  network:
    peer_arrival_feature: true  # the pointer reads the deciding UAV's lead over the first competing peer
  imitation:
    decisions: 16384  # the warm start clones this many of OR-Tools' decisions before PPO
    epochs: 12
    teacher: ortools
    ortools_solutions: 20  # the teacher's search per episode
  self_improvement:
    rounds: 16  # after PPO, rounds of cloning the policy's own best sampled rollouts
    instances: 128  # training instances per round
    rollouts: 8  # sampled rollouts per instance; the best is kept
    talent_candidates: 16  # the co-design's rounds fly 16 teams around its own and keep the best
    talent_search_instances: 32  # ... greedily, on the first 32 of the round's instances
    front_candidates: 8  # ... and the 8 Pareto designs nearest its team
    capacity_offsets: [-1]  # the rounds fly each instance one package lighter than the team
srta:
  same_talents_baseline: true
  sequential_baseline: true
  training:  # the single robot's trainings, where they differ from the team's
    ppo:
      target_kl: null  # PPO without the early stop
    network:
      peer_arrival_feature: false  # a single robot races no peer
    self_improvement:
      rounds: 16
      instances: 128
      front_candidates: 0  # its boundary is the floored quartic surface (no envelope)
