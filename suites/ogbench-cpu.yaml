# OGBench at a size 2 CPU cores can run, on data made here (no download): RLPD vs the same agent without data
# (`online`) vs SACfD on pointmaze-medium-navigate, OGBench's default task (task 1), 5 seeds, 20k env steps.
# The data is OGBench's own navigate recipe (its point-maze oracle, noise 0.5) made on first use at a tenth
# of OGBench's size: 100 trajectories of 1,000 transitions (+ 10 for the -val split), `rlpd/ogbench/
# pointmaze-medium-navigate-v0`, 2.2 MB, about 16 CPU-seconds to make. Rewards are OGBench's single-task rule,
# recomputed for the task: r(s) = 0 at the goal, -1 elsewhere, terminating there (success_timing pre).
# Score = success rate over 10 evaluation episodes from the task's start (OGBench's definition).
# The agent is the quickstart's (CPU-sized, RLPD-shaped: 10 LayerNorm critics, 2 x 64, UTD 10, symmetric
# sampling, the sparse-reward switches Z = 1 and no entropy backup).
# Cost, measured (docs/results/ogbench.md): 26.7 min for the 15 runs with --workers 2 on a 2-core AMD EPYC (a
# third run beside them), the data made on first use included; per run RLPD 273 s, online 274 s, SACfD 59 s.
# Against the published numbers: FQL and Q-chunking run RLPD for 1M online steps at 4 x 512 on a GPU; 20k steps
# at 2 x 64 on a CPU say whether RLPD uses OGBench's data at all, not where it ends (docs/ogbench.md).
name: ogbench-cpu
description: OGBench pointmaze-medium-navigate task 1 from data made with OGBench's oracle - RLPD vs online vs SACfD (CPU-sized)
seeds: 5
budget: {steps: 20000, start_training: 1000, eval_every: 2000, eval_episodes: 10, log_every: 500, checkpoint_every: 5000}
agent:
  hidden_dim: 64          # 2 x 64 instead of FQL's 4 x 512: CPU-sized (docs/platform.md)
  num_layers: 2
  ensemble_size: 10
  num_min_qs: 1           # the paper's switches for sparse-reward goal tasks (Table 2): no clipped double Q
  backup_entropy: false   # ... and no entropy in the backup (the quickstart's, docs/results/settings.md)
  utd: 10
  init_temperature: 0.1   # alpha from 1.0 decays too slowly for a 20k-step budget (docs/platform.md)
  batch_size: 96
tasks: [ogbench-pointmaze-medium-navigate-singletask-task1-gen]
variants:
  rlpd: {label: RLPD}
  online: {algo: online, label: "Online (no data)"}
  sacfd: {algo: sacfd, label: SACfD}
