# RLPD from pixels on a CPU: the paper's V-D4RL comparison (Sec. 5 "Does RLPD transfer to pixels?": RLPD vs
# Online, the same agent without offline data, vs BC) on the embedded pixel data, no download.
#
# Data: `dmc-cartpole-swingup-{medium,expert}-gen`, V-D4RL-format 64x64 npz episodes rolled out from our own
# state SAC behaviour policies on cartpole-swingup (rlpd_cli/data/pixel_behaviour.py; expert return ~850,
# medium ~300), 20 episodes = 10k transitions per level, generated into the store on first use
# (`rlpd data generate dmc-cartpole-swingup-expert-gen`: ~8 min on the loaded 2-core box, ~3 min of CPU).
# Env: the dm_control pixel env of the same task (64x64 camera 0, 3 frames stacked, action repeat 2, 500
# agent steps); score = return / 10.
# Agent: preset dmc_pixels (Table 2 "DMC (Pixels)" + the reference pixel config: D4PG conv encoder trained
# by the critic only, E 10, Z 1, no entropy backup, 2 x 256 LayerNorm critics, UTD 1, initial alpha 0.1)
# with a CPU-sized batch of 64 (32 online + 32 offline for rlpd; the paper's 128 + 128) and 3,000 env steps =
# 6,000 frames (BC: 3,000 gradient steps); the paper's 10%DMC budget on walker is 55k steps.
#
# Cost, measured 2026-12-15 on the 2-core Intel Xeon box, one worker pinned per core (docs/results.md section 7):
# rlpd / online ~870 s per run (3.2-4.0 env steps/s after start_training: one batch-64 update + one rendered
# step; 5-episode evaluations at 0, 1k, 2k, 3k ~75-90 s each), bc ~580 s, peak RSS 1.2 GB per run; so ~1 h per
# task on 2 workers, ~2 h for the suite. At this budget only BC learns (IQM 20 on the expert task); RLPD and
# Online stay near the untrained agent's 7 (a 12k-step probe, 1 seed each: both ~20). The paper's pixel claim
# needs a larger budget than a CPU gives in an afternoon: on a GPU, raise budget.steps (and agent.batch_size).
name: pixels
description: RLPD vs Online vs BC from 64x64 pixels on the embedded cartpole-swingup data (CPU-sized)
seeds: 3
budget: {steps: 3000, start_training: 500, eval_every: 1000, eval_episodes: 5, log_every: 250, checkpoint_every: 1000}
agent: {preset: dmc_pixels, batch_size: 64}
tasks:
  - {name: dmc-cartpole-swingup-expert-gen}
  - {name: dmc-cartpole-swingup-medium-gen}
variants:
  rlpd: {}
  online: {algo: online}
  bc: {algo: bc}
