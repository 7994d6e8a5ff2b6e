# A scheduled offline share against RLPD's constant 50 %, on data worse than what RLPD reaches: HalfCheetah
# medium-replay made here (`rlpd data generate`, no download), 5 seeds, 10k env steps, the CPU-sized agent of
# suites/locomotion-cpu.yaml (10 LayerNorm critics of 2 x 64, UTD 10, the locomotion preset of Table 2).
# `anneal` starts at RLPD's 0.5 and falls linearly to 0.1 over the 10k steps (the first update, after the 1k
# random steps, samples 46 % offline rows), so late batches hold mostly the agent's own, better data; `rlpd`
# keeps every batch at 50/50. Each batch holds exactly round(share * 256) offline rows (docs/learners.md);
# train.csv logs the share of the scheduled runs (`offline_ratio` column).
# Cost, measured (docs/results/offline-schedule.md): 246-251 s per run on a 2-core AMD EPYC, 2 workers (a third
# run beside them part of the time): 10 runs ≈ 42 core-minutes, ≈ 21 min with --workers 2 (+ a minute to generate the
# dataset once); `--seeds 10` doubles it.
# The `rlpd` variant is locomotion-cpu's `rlpd` run (same config, same run ids): under one results root those
# finished runs are reused, not trained again. The same comparison as an ablation (same run ids again):
#   rlpd ablate --suite suites/offline-schedule.yaml --factor sampling --levels 0.5,anneal
#   rlpd run suites/offline-schedule.yaml --workers 2 && rlpd report results/offline-schedule
name: offline-schedule
description: HalfCheetah medium-replay from generated data - a scheduled offline share (0.5 -> 0.1 over 10k steps) vs RLPD's constant 0.5 (CPU-sized)
seeds: 5
budget: {steps: 10000, start_training: 1000, eval_every: 1000, eval_episodes: 5, log_every: 500,
         checkpoint_every: 5000}
agent:
  preset: locomotion      # CDQ (Z = 2), entropy backup, 2 layers (Table 2)
  hidden_dim: 64          # 2 x 64 instead of 2 x 256: CPU-sized (docs/platform.md)
  ensemble_size: 10
  utd: 10
  init_temperature: 0.1   # alpha from 1.0 decays too slowly for a 10k-step budget (docs/platform.md)
tasks: [halfcheetah-medium-replay-gen]
variants:
  rlpd: {label: "RLPD (0.5)"}
  anneal: {offline_ratio: {start: 0.5, end: 0.1, steps: 10000}, label: "RLPD, share 0.5 -> 0.1"}
