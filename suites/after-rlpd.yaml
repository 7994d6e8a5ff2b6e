# RLPD against what came after it (issue 28; docs/results.md section 8, docs/learners.md): Cal-QL (Nakamoto
# et al. 2023) and WSRL (Zhou et al. 2025), with IQL + fine-tuning, at a size 2 CPU cores can run, on data
# made here (no download): the quickstart's PointMaze Medium and HalfCheetah medium.
# Each method keeps its published recipe (its `algo:` preset, `rlpd config`): Cal-QL a twin critic at UTD 1 on
# 50/50 batches; WSRL Cal-QL pre-training on its 10-critic LayerNorm ensemble, a warm-up of its frozen policy,
# then RLPD's learner at UTD 4 with no offline data; IQL + fine-tuning with the data in its buffer. They share
# the suite's widths (2 x 64), batch and budget: 20k offline gradient steps for the three that pre-train
# (logged at negative steps, shaded in the report), then the online budget. RLPD is the quickstart's agent
# (PointMaze) and locomotion-cpu's (HalfCheetah).
#   rlpd run suites/after-rlpd.yaml --seeds 5
#   rlpd report results/after-rlpd
name: after-rlpd
description: RLPD vs Cal-QL vs WSRL vs IQL + fine-tuning on PointMaze Medium and HalfCheetah medium (CPU-sized)
seeds: 5
budget: {steps: 8000, start_training: 1000, eval_every: 500, eval_episodes: 10, log_every: 250,
         checkpoint_every: 2000, pretrain_steps: 20000, pretrain_eval_every: 5000,
         warmup_steps: 1000}       # WSRL's warm-up, scaled from its official 5k of 300k-1M steps to the budget
agent:
  hidden_dim: 64          # CPU-sized (docs/platform.md)
  ensemble_size: 10
  utd: 10
  init_temperature: 0.1
tasks:
  - name: pointmaze-medium
    # the quickstart's agent; IQL's sparse goal-reaching values (its AntMaze config)
    agent: {num_min_qs: 2, batch_size: 96, expectile: 0.9, awr_beta: 10.0}
  - name: halfcheetah-medium-gen
    # locomotion-cpu's agent (Table 2's locomotion switches; IQL's locomotion values come with the preset)
    agent: {preset: locomotion}
    budget: {steps: 10000, eval_every: 1000, eval_episodes: 5, log_every: 500, checkpoint_every: 5000}
variants:
  rlpd: {label: RLPD}
  calql: {algo: calql, label: Cal-QL}
  wsrl: {algo: wsrl, label: WSRL}
  iql: {algo: iql_finetune, label: "IQL + fine-tuning"}
