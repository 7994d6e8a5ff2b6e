# Sparse (binary) Adroit with RLPD's paper settings (Fig. 4; Table 2: CDQ on, no entropy backup, 3 layers;
# the public reference's command line: 1M steps, UTD 20, 5k random steps). Score = % of timesteps solved.
# Datasets: `rlpd data download D4RL/pen/human-v2` etc. (see `rlpd tasks` for which ones each task uses).
name: adroit
description: Sparse Adroit pen / door / relocate (paper Fig. 4)
seeds: 10
budget: {steps: 1000000, start_training: 5000, eval_every: 10000, eval_episodes: 100, log_every: 1000, checkpoint_every: 50000}
agent: {preset: adroit}
tasks: [pen-binary, door-binary, relocate-binary]
variants:
  rlpd: {}
