# Narrow demonstrations (the paper's Fig. 7 setting, CPU-sized): 15 stochastic episodes of our Hopper SAC
# expert (`hopper-expert-narrow-gen`, 10.5k transitions on one state manifold) and RLPD at a high UTD. With
# data this narrow, critics trained half on it extrapolate to the actions the data never shows; LayerNorm
# bounds that extrapolation. Hopper ends an episode when it falls, so an over-optimistic critic is punished
# at once: where LayerNorm matters, it should show in the score and not only in q_max (train.csv).
# Variants: RLPD; RLPD without LayerNorm; the same agent with no offline data (sampling ratio 0).
# Measured (docs/results.md, section 6d; 2-core Xeon, one core per run, other core busy): 362 s per rlpd run,
# 191 s without LayerNorm, ~0.7 GB peak; rlpd + rlpd-no-ln x 5 seeds took 47 min on one core. Result: q_max
# 20 % lower with LayerNorm, no score difference - our Hopper expert only balances (~1.1 reward per step),
# which is worth less under gamma = 0.99 than the lunge the agent finds alone, so this data does not test
# the paper's claim. The same comparison on HalfCheetah's expert (clearly better under gamma): change the
# task to halfcheetah-expert-narrow-gen (15 episodes, 15k transitions).
# Sharper, slower: --set agent.utd=20. The sampling-ratio sweep on the same data:
#   rlpd ablate --suite suites/narrow-cpu.yaml --factor sampling --levels 0.25,0.5,0.75
name: narrow-cpu
description: 15 expert Hopper episodes, high UTD - RLPD with / without LayerNorm vs no data (paper Fig. 7, CPU-sized)
seeds: 5
budget: {steps: 8000, start_training: 1000, eval_every: 1000, eval_episodes: 5, log_every: 500, checkpoint_every: 4000}
agent:
  preset: locomotion
  hidden_dim: 64
  ensemble_size: 10
  utd: 10
  init_temperature: 0.1
tasks: [halfcheetah-expert-narrow-gen, hopper-expert-narrow-gen]
variants:
  rlpd: {}
  rlpd-no-ln: {critic_layer_norm: false}
  online: {algo: online}
