# quick: shows the paper's effects in minutes on 2 CPU cores. The Pareto stage is cheap, so it already
# uses the paper's NSGA-II budget (6 runs x population 120 x 40 generations).
seed: 0
pareto:
  runs: 6
  pop_size: 120
  generations: 40
evaluation:
  scales: ["50x5", "100x10", "150x15"]
  episodes: 100
