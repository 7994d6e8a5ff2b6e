# The paper's pixel comparison with its named baseline on a CPU: RLPD vs Online vs BC vs DrQ-v2 (Yarats et al.
# 2022, the paper's Fig. 5 pixel baseline) from 64x64 pixels on the embedded cartpole-swingup data, no download.
#
# Data, env, and the rlpd / online / bc arms: exactly suites/pixels.yaml's (the same agents and budget, so the
# same run ids: runs finished for that suite are found and reused, not redone). `dmc-cartpole-swingup-expert-gen`
# is generated into the store on first use (~2-3 min of CPU); DrQ-v2 never reads it (online only).
# DrQ-v2: `algo: drqv2`, the authors' config as it is (rlpd config; docs/learners.md "DrQ-v2"): their encoder
# (4 x 32 filters 3x3, strides 2, 1, 1, 1), feature_dim 50, 2 x 1024 twin critics, lr 1e-4, tau 0.01, batch
# 256, 3-step returns, an update every 2 env steps, noise std linear(1.0, 0.1, 100000) clipped at 0.3 in the
# targets (cartpole_swingup is one of their "easy" tasks). One change for this budget: seed_steps 500 (theirs
# 2000 = half of these 4,000 steps), the other arms' start_training. At 4,000 steps the authors' schedule has
# only gone from std 1.0 to 0.96: this is DrQ-v2's first 4k steps as the authors run it, not a tuned short run.
#
# Cost: rlpd / online ~50-95 min per run and bc ~12 min (measured for suites/pixels.yaml on the 2-core Xeon and
# EPYC boxes). drqv2, measured on the 2-core AMD EPYC (docs/results/pixels.md "DrQ-v2"): 2,612-2,864 s per run
# with two workers and a third training run beside them (1,750 updates of batch 256 + 4,000 rendered steps +
# 5 evaluations of 3 episodes), peak RSS 1.3-1.5 GB. 20 runs: ~10-13 core-hours, ~5-7 h on 2 workers (the 15
# shared with suites/pixels.yaml are reused if already run: then only the 5 drqv2 runs, ~3.5 h on 2 workers).
# Run: `rlpd run suites/pixels-baselines.yaml --workers 2`; `--variants drqv2` for DrQ-v2 alone.
name: pixels-baselines
description: RLPD vs Online vs BC vs DrQ-v2 from 64x64 pixels on the embedded cartpole-swingup data (CPU-sized)
seeds: 5
budget: {steps: 4000, start_training: 500, eval_every: 1000, eval_episodes: 3, log_every: 250, checkpoint_every: 1000}
agent: {preset: dmc_pixels, batch_size: 64}
tasks:
  - {name: dmc-cartpole-swingup-expert-gen}
variants:
  rlpd: {utd: 5}
  online: {algo: online, utd: 5}
  bc: {algo: bc}
  drqv2: {algo: drqv2, seed_steps: 500, label: DrQ-v2}
