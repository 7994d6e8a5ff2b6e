# The paper's locomotion panel (Fig. 3: RLPD against its locomotion prior state of the art, Off2On, and
# SACfD; IQL + fine-tuning beside them) at a size 2 CPU cores can run, on D4RL-style data made here
# (`rlpd data generate`; no download): HalfCheetah and Walker2d medium-replay, 5 seeds, 10k env steps after
# 20k offline steps for the two that pre-train. RLPD and SACfD are locomotion-cpu.yaml's (2 x 64 critics,
# UTD 10 for RLPD); IQL + fine-tuning its own recipe (IQL_DOMAIN_PRESETS locomotion); Off2On the official
# recipe (docs/learners.md "Off2On": 5 CQL agents, UTD 1, balanced replay, T 5) at the same 2 x 64 width,
# its behaviour-cloning start scaled with the pre-training (official 40k of 1M steps -> 800 of 20k).
# Cost, measured on a 2-core AMD EPYC (docs/results/locomotion-panel.md): RLPD 251-308 s per run, IQL +
# fine-tuning 77-87 s, SACfD 36-42 s (their 30 runs ~ 30 min with --workers 2); Off2On 1,728-2,164 s a run
# two at a time (0.083-0.103 s per pre-training step: 5 CQL agents; 78-130 s for the 10k fine-tuning steps),
# ~ 30 core-minutes, so its 10 runs are ~ 5 core-hours, ~ 2.5 h two at a time: most of the suite.
#   rlpd run suites/locomotion-panel-cpu.yaml && rlpd report results/locomotion-panel-cpu
name: locomotion-panel-cpu
description: Locomotion panel (paper Fig. 3) at CPU size - RLPD vs Off2On vs IQL + fine-tuning vs SACfD
seeds: 5
budget: {steps: 10000, start_training: 1000, eval_every: 1000, eval_episodes: 5, log_every: 500,
         checkpoint_every: 5000, pretrain_steps: 20000, pretrain_eval_every: 5000}
agent:
  preset: locomotion      # CDQ (Z = 2), entropy backup, 2 layers (Table 2)
  hidden_dim: 64          # CPU-sized (docs/platform.md)
  ensemble_size: 10
  utd: 10
  init_temperature: 0.1   # alpha from 1.0 decays too slowly for a 10k-step budget (docs/platform.md)
tasks: [halfcheetah-medium-replay-gen, walker2d-medium-replay-gen]
variants:
  rlpd: {label: RLPD}
  # the preset's 2 x 256 networks are the official width: 2 x 64 here, as the others
  off2on: {algo: off2on, hidden_dim: 64, cql_bc_steps: 800, label: Off2On}
  iql: {algo: iql_finetune, label: "IQL + fine-tuning"}
  sacfd: {algo: sacfd, label: SACfD}
