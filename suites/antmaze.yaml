# D4RL AntMaze with RLPD's paper settings (Fig. 1 / Fig. 4; Tables 1-2; the public reference's command line:
# 300k steps, UTD 20, 5k random steps, 3-layer MLPs, no CDQ (Z=1), no entropy backup).
# Datasets: `rlpd data download D4RL/antmaze/umaze-v1` (and the other five) on a machine with internet.
# Cost: see docs/suites.md ("Paper-scale suites").
name: antmaze
description: D4RL AntMaze (paper Fig. 4), 6 mazes, RLPD vs SACfD
seeds: 10
budget: {steps: 300000, start_training: 5000, eval_every: 5000, eval_episodes: 100, log_every: 1000, checkpoint_every: 25000}
agent: {preset: antmaze}
tasks:
  - antmaze-umaze
  - antmaze-umaze-diverse
  - antmaze-medium-play
  - antmaze-medium-diverse
  - antmaze-large-play
  - antmaze-large-diverse
variants:
  rlpd: {}
