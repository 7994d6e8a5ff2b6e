# Expert demonstrations only (the paper's Fig. 7 setting, scaled down): 20 noisy expert episodes from the
# evaluation start to the goal of PointMaze UMaze - a narrow dataset, where a critic without LayerNorm is
# most tempted to extrapolate. Same agent as the quickstart, with the paper's AntMaze switches (Z = 1, no
# entropy backup), which remove CDQ's pessimism. Used by: rlpd ablate --factor layernorm --suite suites/expert.yaml
name: expert
description: PointMaze UMaze from expert-only narrow data (20 episodes) - for the LayerNorm ablation
seeds: 5
budget: {steps: 4000, start_training: 1000, eval_every: 500, eval_episodes: 10, log_every: 250, checkpoint_every: 1000}
agent:
  hidden_dim: 64
  num_layers: 2
  ensemble_size: 10
  num_min_qs: 1
  backup_entropy: false
  utd: 10
  init_temperature: 0.1
tasks: [pointmaze-umaze-expert]
variants:
  rlpd: {}
