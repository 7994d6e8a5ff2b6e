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
# Cost, measured on the 2-core Intel Xeon box while two other training jobs ran (load 4-5; a 300-step timing
# of each variant, `rlpd run` with 1 worker): rlpd and online 0.63 s per env step after start_training (one
# update of batch 64 + one rendered step), BC 0.32 s per gradient step, an evaluation episode 14-19 s (500
# rendered steps), peak RSS 1.3 GB per run. So per run: rlpd / online ~ 34 min, bc ~ 23 min (5-episode
# evaluations at 0, 1k, 2k, 3k included); per task 3 seeds x 3 variants ~ 4.5 h of runs, ~ 2.3 h on 2 workers;
# the whole suite (18 runs) ~ 4.5-5 h on 2 cores (assuming a worker pinned to one core of a quiet box runs as
# fast as this timing did on 2 shared cores: not measured), the expert task alone (`--tasks
# dmc-cartpole-swingup-expert-gen`) ~ 2.3 h. Generating the two datasets first adds ~ 15 min (once).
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
