# Hypotheses for the dip after solving (docs/results/settings.md, "Hypotheses tested"; its cost there too): the
# quickstart's 2 x 64 agent with clipped double Q and the entropy backup at batch 256, the agent they were tested
# on, on PointMaze Medium, 8k steps, one change per variant, 5 seeds each.
#   rlpd             the quickstart agent itself
#   utd5             over-estimation from a high update-to-data ratio with a small critic: UTD 10 -> 5
#   actor_lr1e-4     actor instability: the actor learns 3x slower than the critics
#   target_entropy0  the temperature: target entropy 0 instead of -|A|/2 = -1 (a more random policy)
# Per-seed dips: python -m benchmarks.analysis.seed_dips results/collapse
# What the policy does at every evaluation: python -m benchmarks.analysis.dip_probe suites/collapse.yaml --seed 1
name: collapse
description: quickstart agent, 8k steps, one hypothesis per variant
seeds: 5
budget: {steps: 8000, start_training: 1000, eval_every: 500, eval_episodes: 10, log_every: 250, checkpoint_every: 100000}
agent:
  hidden_dim: 64
  num_layers: 2
  ensemble_size: 10
  num_min_qs: 2
  utd: 10
  init_temperature: 0.1
tasks: [pointmaze-medium]
variants:
  rlpd: {}
  utd5: {utd: 5}
  actor_lr1e-4: {actor_lr: 0.0001}
  target_entropy0: {target_entropy: 0.0}
