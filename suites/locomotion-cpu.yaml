# Locomotion at a size 2 CPU cores can run, on D4RL-style data made here (`rlpd data generate`, from the SAC
# behaviour policies shipped in rlpd_cli/data/policies; no download): RLPD vs the same agent without data
# (`online`) vs SACfD, on Hopper medium and medium-replay, 5 seeds, 10k env steps. The agent is RLPD-shaped
# (10 LayerNorm critics, symmetric 50/50 sampling, the locomotion preset of Table 2: CDQ, entropy backup,
# 2 layers) but CPU-sized: 2 x 64 and UTD 10 (~0.03 s per env step on an idle 2-core Xeon, STACK.md), so a
# run is ~5 min for rlpd/online and ~1 min for sacfd: ~55 min on 2 cores for the 30 runs (estimate).
# Scores are normalized by the generated random / expert returns (0 = uniform random, 100 = our SAC expert).
# The workflow ablations (paper Fig. 6) run on the same suite:
#   rlpd ablate --suite suites/locomotion-cpu.yaml --tasks hopper-medium-replay-gen --factor cdq --factor entropy
#   rlpd ablate --suite suites/locomotion-cpu.yaml --tasks hopper-medium-replay-gen --factor depth
#   rlpd ablate --suite suites/locomotion-cpu.yaml --tasks hopper-medium-replay-gen --factor utd --levels 1,5,10,20
name: locomotion-cpu
description: Hopper medium / medium-replay from generated D4RL-style data - RLPD vs online vs SACfD (CPU-sized)
seeds: 5
budget: {steps: 10000, start_training: 1000, eval_every: 1000, eval_episodes: 5, log_every: 500, checkpoint_every: 5000}
agent:
  preset: locomotion      # CDQ (Z = 2), entropy backup, 2 layers (Table 2)
  hidden_dim: 64          # 2 x 64 instead of 2 x 256: CPU-sized (STACK.md)
  ensemble_size: 10
  utd: 10
  init_temperature: 0.1   # alpha from 1.0 decays too slowly for a 10k-step budget (STACK.md)
tasks: [hopper-medium-gen, hopper-medium-replay-gen]
variants:
  rlpd: {}
  online: {algo: online}
  sacfd: {algo: sacfd}
