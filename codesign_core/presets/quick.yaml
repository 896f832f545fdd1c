# quick: the paper's comparison (co-design vs fixed-talent baselines) over 3 training seeds, in about 6 hours
# on 2 CPU cores (estimated, not timed end to end: an MRTA training took 32-67 min and an SRTA one 29-62 min,
# two or more at a time, plus the evaluation; `codesign run --case mrta` runs the team alone). The Pareto stage is
# cheap, so it uses the paper's NSGA-II budget (6 runs x population 120 x 40 generations). Every learned
# policy (2 co-designs, 3 baselines) is trained with 3 seeds: 15 trainings of 204,800 decisions (100 PPO
# updates; the paper: about 20M), two at a time; claims are made over seeds.
# Evaluation: 100 unseen instances per scale (the paper: 250), the same for every policy and seed; OR-Tools,
# the ceiling, searches 300 solutions per instance (deterministic; 30 s safety cap) on the first 20 of them.
# The co-design also plays as a planner (best of 64 rollouts), and at three scales up to 20x the training one.
# Every learned policy warm-starts from a teacher before PPO and self-improves after it (docs/training.md); the
# co-designs' rounds also search their talents (the team's among the Pareto designs nearest it too), and every
# policy's rounds fly one package lighter than it carries.
seed: 0
mrta:
  # the team's boundary decodes capacity from the front's envelope (the most packages of a Pareto design with no
  # less range and speed) and its speed band spans the Q0.5-Q95 lines, so the slow long-range Pareto designs a run
  # picks as baselines, such as (9.54 km, 30.6 km/h, 4), are in the co-design's reach (docs/pareto.md, "The speed
  # band's lower edge"; docs/ablations.md, `front-reach`)
  capacity_model: front_envelope
  speed_quantiles: [0.005, 0.95]
  same_talents_baseline: true  # a fixed-talent policy on the co-design's final team: co-design training vs good talents
  sequential_baseline: true  # a fixed-talent policy on the team a cheap proxy picks first: sequential design done well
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
  # the talent landscape: nearest-feasible on a 21 x 21 grid of the boundary (11 x 11 misses the thin band of
  # 4-package designs; about 85 s a case, docs/pareto.md)
  landscape_points: 21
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
  # before PPO, a warm start cloning OR-Tools' plans (32,768 decisions, 50 solutions per instance, 12
  # epochs) and PPO with the KL early stop; after PPO, rounds of cloning the policy's own best of 64
  # sampled rollouts. Together the lever measured to lift the learned allocation furthest past nearest-feasible
  # (docs/ablations.md, `imitation-ortools-k64-long`: +0.031 [+0.028, +0.034] on its own team, +0.023 at 50/5;
  # the teacher's plans took 349-849 s a training). The team plays 32 rounds of 128 training instances: the
  # rollouts of 16 rounds of 256 (the same cost, 46-106 s a round beside one to three other trainings), the
  # policy refreshed twice as often (docs/ablations.md, `rounds-32x128`, session 20: +0.0221 [+0.0164, +0.0277]
  # over nearest-feasible at 50/5 from scratch, 3 seeds, each above +0.02; 16 rounds of 256 gave +0.019)
  imitation_decisions: 32768
  imitation_epochs: 12
  imitation_teacher: ortools
  imitation_ortools_solutions: 50
  target_kl: 0.02
  self_improvement_rounds: 32
  self_improvement_instances: 128
  self_improvement_rollouts: 64
  # the co-design's rounds also search its talents: each round it flies 16 teams around its own greedily on the
  # round's instances and keeps the best (docs/ablations.md, `talent-search`; the baselines keep theirs)
  self_improvement_talent_candidates: 16
  # ... and also flies the 8 Pareto designs nearest its team (docs/ablations.md, `front-reach`: after the same
  # PPO, +0.0071 [+0.0051, +0.0091] over the rounds without them on the Q05 surface band, P(better) 0.81, 3 seeds;
  # every seed moved to (9.54, 30.6, 4))
  self_improvement_front_candidates: 8
  # the rounds fly every instance one package lighter than the team carries (talent search and evaluation stay
  # on the team itself): the policy clones its best rollouts under a tighter load (docs/ablations.md,
  # `capacity-lighter`: the co-design +0.004 [+0.002, +0.006] over three seeds, the 3-package baseline -0.002
  # [-0.004, -0.000]; co-design minus that baseline, both so trained, +0.011 [+0.009, +0.013], P(better) 1.00;
  # co-designs and baselines alike, at no extra cost)
  self_improvement_capacity_offsets: [-1]
  # the pointer's fourth decision feature: per task, the deciding UAV's lead over the first competing peer
  # (docs/ablations.md, `peer-lead`: +0.004 [+0.002, +0.006] over the run without it, 2 seeds; co-designs and
  # baselines alike)
  peer_arrival_feature: true
  seeds: 3
srta:
  same_talents_baseline: true
  sequential_baseline: true
  # the single robot: the team's warm start cloning OR-Tools' plans (32,768 decisions, 50 solutions, 12 epochs),
  # PPO without the early stop, 24 rounds flown one package lighter, as the team's are. docs/ablations.md,
  # "Probes (session 22)" to "(session 24)": +0.027 [+0.018, +0.037] over nearest-feasible on its own team at 50
  # tasks (3 seeds); against the `more-capacity` baseline a run picks around its team, trained the same way,
  # +0.011 [+0.007, +0.016] over the three scales, P(better) 0.81 (3 seeds; 0.74 with its rounds on its own load)
  training:
    target_kl: null
    self_improvement_rounds: 24
    self_improvement_instances: 256  # its rounds as measured (the team's 32 of 128 were measured on the team only)
    peer_arrival_feature: false  # a single robot races no peer
    self_improvement_front_candidates: 0  # its boundary is the floored quartic surface (no envelope)
