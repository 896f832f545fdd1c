# The ablations of `codesign lab ablate` (docs/ablations.md): each variant is the run's co-design training with
# a few training settings overridden. Read and checked by codesign_core/learning/ablation.py (load_variants):
#   description      one line: what the variant changes
#   overrides        training settings, grouped as in a configuration's training section (ppo, network,
#                    imitation, self_improvement), and their values; {} for none
#   continues        the variant whose finished PPO training of the same seed this one continues, when its
#                    overrides act only after PPO (self_improvement); left out: trained from scratch
#   capacity_model   the boundary's capacity decoder, refitted on the run's front (surface, front_envelope)
#   speed_quantiles  the refitted boundary's speed band [low, high]
# The default variant (the run's own co-design) is the reference every other one is compared with.

default:
  description: >-
    the run's own co-design (this project's defaults: decision-feature MLP in the pointer, talent log-prob at
    the design step only, GAE lambda 1.0)
  overrides: {}

paper-network:
  description: >-
    the paper's network: GCAPCN encoder and attention decoder only, without the decision-feature MLP (distance,
    deadline slack, range margin)
  overrides:
    network:
      decision_features: false
      peer_arrival_feature: false
      task_density_feature: false
      peer_race_summary: false

talent-logprob-every-decision:
  description: >-
    talent log-prob and entropy counted at every decision (the authors' code), not at the design step only (the
    paper)
  overrides: {ppo: {talent_log_prob_every_decision: true}}

gae-0.95:
  description: >-
    GAE lambda 0.95 instead of 1.0
  overrides: {ppo: {gae_lambda: 0.95}}

reward-per-success:
  description: >-
    the reward 10/N_T paid at each success instead of 10 x completion at the episode's end (the same return at
    gamma 1)
  overrides: {ppo: {reward_timing: per_success}}

imitation-warm-start:
  description: >-
    behaviour cloning of nearest-feasible (65,536 expert decisions, 8 epochs, talents uniform over the boundary)
    before PPO, at the same PPO budget
  overrides: {imitation: {decisions: 65536, epochs: 8}}

imitation-long:
  description: >-
    the warm start with twice the expert decisions (131,072) and 12 epochs: a closer clone of nearest-feasible
    before PPO
  overrides: {imitation: {decisions: 131072, epochs: 12}}

imitation-lr-1e-4:
  description: >-
    the warm start, then PPO at learning rate 1e-4 instead of 3e-4, to refine the clone rather than move away
    from it
  overrides: {imitation: {decisions: 65536, epochs: 8}, ppo: {learning_rate: 0.0001}}

target-kl-0.02:
  description: >-
    PPO's epochs stop early once the approximate KL to the rollout policy exceeds 0.03 (SB3's target_kl 0.02)
  overrides: {ppo: {target_kl: 0.02}}

imitation-target-kl:
  description: >-
    the warm start, then PPO with target_kl 0.02, so that no update moves far from the clone
  overrides: {imitation: {decisions: 65536, epochs: 8}, ppo: {target_kl: 0.02}}

imitation-ortools:
  description: >-
    imitation-target-kl with the OR-Tools planner as the teacher (50 solutions per instance; 32,768 decisions
    and 12 epochs, as its plans cost 0.6-1.6 s per episode)
  overrides:
    imitation:
      decisions: 32768
      epochs: 12
      teacher: ortools
      ortools_solutions: 50
    ppo:
      target_kl: 0.02

imitation-ortools-no-kl:
  description: >-
    imitation-ortools without the KL early stop (PPO as in the default after the clone)
  overrides:
    imitation:
      decisions: 32768
      epochs: 12
      teacher: ortools
      ortools_solutions: 50

no-warm-start:
  description: >-
    PPO from scratch without the KL early stop (the paper), then the run's own self-improvement (for a run that
    warm-starts, as the quick preset does)
  overrides: {imitation: {decisions: 0}, ppo: {target_kl: null}}

no-self-improvement:
  description: >-
    the default's PPO alone, without the self-improvement rounds after it (for a run that has them, as the quick
    preset does)
  overrides: {self_improvement: {rounds: 0}}
  continues: default

self-improvement:
  description: >-
    after the default's PPO, 8 rounds in which the policy clones the best of its own 32 sampled rollouts on 512
    training instances (its learned talents; 4 epochs)
  overrides: {self_improvement: {rounds: 8, instances: 512, rollouts: 32}}
  continues: default

self-improvement-256:
  description: >-
    self-improvement at half the cost: 8 rounds of 256 instances x 32 rollouts
  overrides: {self_improvement: {rounds: 8, instances: 256, rollouts: 32}}
  continues: default

self-improvement-k64:
  description: >-
    self-improvement-256 with the best of 64 rollouts per instance instead of 32
  overrides: {self_improvement: {rounds: 8, instances: 256, rollouts: 64}}
  continues: default

self-improvement-short:
  description: >-
    self-improvement at a quarter of the cost: 4 rounds of 256 instances x 32 rollouts
  overrides: {self_improvement: {rounds: 4, instances: 256, rollouts: 32}}
  continues: default

self-improvement-k128:
  description: >-
    self-improvement-k64 with the best of 128 rollouts per instance
  overrides: {self_improvement: {rounds: 8, instances: 256, rollouts: 128}}
  continues: default

self-improvement-k64-long:
  description: >-
    self-improvement-k64 for 16 rounds instead of 8
  overrides: {self_improvement: {rounds: 16, instances: 256, rollouts: 64}}
  continues: default

self-improvement-k64-d8:
  description: >-
    self-improvement-k64 with the 64 rollouts split over the 8 symmetries of the square (8 each, the first
    arg-max; POMO's augmentation), the best replayed and cloned on its image
  overrides:
    self_improvement:
      rounds: 8
      instances: 256
      rollouts: 64
      symmetries: 8
  continues: default

imitation-warm-start-k64:
  description: >-
    imitation-warm-start, then self-improvement-k64 after its PPO
  overrides:
    imitation:
      decisions: 65536
      epochs: 8
    self_improvement:
      rounds: 8
      instances: 256
      rollouts: 64
  continues: imitation-warm-start

imitation-ortools-k64:
  description: >-
    imitation-ortools, then self-improvement-k64 after its PPO
  overrides:
    imitation:
      decisions: 32768
      epochs: 12
      teacher: ortools
      ortools_solutions: 50
    ppo:
      target_kl: 0.02
    self_improvement:
      rounds: 8
      instances: 256
      rollouts: 64
  continues: imitation-ortools

imitation-ortools-k64-long:
  description: >-
    imitation-ortools-k64 with 16 rounds instead of 8
  overrides:
    imitation:
      decisions: 32768
      epochs: 12
      teacher: ortools
      ortools_solutions: 50
    ppo:
      target_kl: 0.02
    self_improvement:
      rounds: 16
      instances: 256
      rollouts: 64
  continues: imitation-ortools

self-improvement-k64-e12:
  description: >-
    self-improvement-k64 with 12 cloning epochs per round instead of 4
  overrides:
    self_improvement:
      rounds: 8
      instances: 256
      rollouts: 64
      epochs: 12
  continues: default

talent-search:
  description: >-
    the default's PPO, then its self-improvement rounds each opening with a talent search: the policy flies 16
    teams around its talents (y std 0.1) greedily on the round's instances and keeps the best (for a run whose
    preset self-improves)
  overrides: {self_improvement: {talent_candidates: 16}}
  continues: default

no-talent-search:
  description: >-
    the default's PPO, then its self-improvement rounds keeping the talents PPO learned (for a run whose rounds
    search them, as the quick preset's do)
  overrides: {self_improvement: {talent_candidates: 0}}
  continues: default

capacity-mix:
  description: >-
    the default's PPO, then its self-improvement rounds with half of each round's instances flown one package
    lighter, a harder load the allocation also clones on (for a run whose preset self-improves)
  overrides: {self_improvement: {capacity_offsets: [-1, 0]}}
  continues: default

capacity-lighter:
  description: >-
    the default's PPO, then its self-improvement rounds flown one package lighter on every instance (the talent
    search and the evaluation stay on the team itself; for a run whose preset self-improves)
  overrides: {self_improvement: {capacity_offsets: [-1]}}
  continues: default

no-capacity-lighter:
  description: >-
    the default's PPO, then its self-improvement rounds flown on the team itself (for a run whose rounds fly one
    package lighter, as the quick preset's team's do)
  overrides: {self_improvement: {capacity_offsets: [0]}}
  continues: default

rounds-32x128:
  description: >-
    the default's PPO, then 32 self-improvement rounds of 128 instances: the rollouts of 16 rounds of 256, the
    policy refreshed twice as often, each talent search on half the instances (for a run whose preset
    self-improves; the quick preset's team takes it)
  overrides: {self_improvement: {rounds: 32, instances: 128}}
  continues: default

rounds-16x256:
  description: >-
    the default's PPO, then 16 self-improvement rounds of 256 instances, as the quick preset's team played them
    before it took rounds-32x128 (for a run whose preset self-improves)
  overrides: {self_improvement: {rounds: 16, instances: 256}}
  continues: default

peer-lead:
  description: >-
    the network with a fourth pointer feature: per task, the deciding UAV's lead over the first competing peer
    to get there (trained from scratch with the run's settings)
  overrides: {network: {peer_arrival_feature: true}}

task-density:
  description: >-
    peer-lead's network with a fifth pointer feature: per task, the tasks the deciding UAV may still take within
    0.15 area sides of it (trained from scratch with the run's settings)
  overrides: {network: {peer_arrival_feature: true, task_density_feature: true}}

peer-race:
  description: >-
    peer-lead's network with a learned race summary per task: every competing peer's lead, packages, range
    margin and time until free, embedded and pooled over the peers by mean and max (trained from scratch with
    the run's settings)
  overrides: {network: {peer_arrival_feature: true, peer_race_summary: true}}

no-peer-lead:
  description: >-
    the network without the peer-lead pointer feature (for a run that has it, as the quick preset's team does;
    trained from scratch)
  overrides: {network: {peer_arrival_feature: false}}

encoder-3-layers:
  description: >-
    the GCAPCN encoder three layers deep instead of two (trained from scratch with the run's settings)
  overrides: {network: {encoder_layers: 3}}

front-envelope:
  description: >-
    the run's training against a boundary that decodes capacity from the front's envelope (the most packages of
    a Pareto design with no less range and speed) instead of the floored surface (docs/pareto.md)
  overrides: {}
  capacity_model: front_envelope

front-envelope-rounds:
  description: >-
    the default's PPO, then its self-improvement rounds, whose talent search moves the team, against the
    front-envelope boundary: the search may reach every Pareto point's capacity (for a run whose rounds search
    the talents)
  overrides: {}
  continues: default
  capacity_model: front_envelope

front-reach:
  description: >-
    front-envelope-rounds with the speed band widened to the Q0.5-Q95 lines and the talent search also flying
    the 8 Pareto designs nearest the team: the co-design may fly the slow long-range designs a run picks as
    baselines (for a run whose rounds search the talents)
  overrides: {self_improvement: {front_candidates: 8}}
  continues: default
  capacity_model: front_envelope
  speed_quantiles: [0.005, 0.95]

no-front-reach:
  description: >-
    the default's PPO, then its self-improvement rounds against the floored surface's Q05-Q95 band, the talent
    search flying only the teams around its own (for a run that takes front-reach, as the quick preset's team
    does)
  overrides: {self_improvement: {front_candidates: 0}}
  continues: default
  capacity_model: surface
  speed_quantiles: [0.05, 0.95]

search-all-instances:
  description: >-
    the default's PPO, then its self-improvement rounds with the talent search flying its candidates on all of
    a round's instances, not the first 32 (for a run whose rounds search on part of them, as the quick preset's
    do since 7b2802b)
  overrides: {self_improvement: {talent_search_instances: null}}
  continues: default

rollouts-16:
  description: >-
    the default's PPO, then its self-improvement rounds keeping the best of 16 rollouts per instance instead of
    8 (the quick preset's rounds before 7b2802b)
  overrides: {self_improvement: {rollouts: 16}}
  continues: default
