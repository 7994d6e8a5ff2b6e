# Plain online SAC on Hopper-v5: does our learner learn as the official one does?
# The official RLPD repository's SAC baseline (configs/sac_config.py: 2 critics, min over both, no LayerNorm,
# 2 x 256, UTD 1, batch 256, initial alpha 1, target entropy -|A|/2, Adam 3e-4, tau 0.005, gamma 0.99) in the
# loop its train_finetuning.py runs with offline_ratio 0: 10k uniform random steps, one update per env step,
# masks 1 - terminated, 10 deterministic evaluation episodes every 5k steps. No offline data is read.
# Scores: episode returns; normalized 0 = uniform random (-20.3), 100 = D4RL's Hopper expert (3234.3).
#   rlpd run suites/hopper-sac.yaml                          # 5 seeds x 2 inits, 100k steps
#   rlpd run suites/hopper-sac.yaml --variants sac           # the default (official) init only
# Results and cost, measured on 2 cores: docs/results/parity.md, "Hopper".
name: hopper-sac
description: Online SAC on Hopper-v5 with the official init against the old he_normal init
seeds: 5
budget: {steps: 100000, start_training: 10000, eval_every: 5000, eval_episodes: 10, log_every: 1000,
         checkpoint_every: 25000}
agent:
  algo: sac
tasks:
  - {name: hopper, env: Hopper-v5, ref_min_score: -20.272305, ref_max_score: 3234.3}
variants:
  sac: {label: "SAC (xavier_uniform, official)"}
  sac-he-normal: {kernel_init: he_normal, label: "SAC (he_normal, rlpd until 2026-12-18)"}
