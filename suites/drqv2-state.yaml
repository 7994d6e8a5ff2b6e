# DrQ-v2 from states: does the learner learn, and how does it stand against plain SAC at the same budget?
# DrQ-v2 (algo: drqv2; the authors' config, docs/learners.md "DrQ-v2": a deterministic actor, twin critics of
# 2 x 1024 with the min, 3-step returns, an update every 2 env steps, lr 1e-4, tau 0.01, batch 256) on
# HalfCheetah-v5 states, online only: the offline data of the task is not read by either variant. One change
# for a 20k-step budget: the exploration noise falls from std 1.0 to 0.1 over 10k env steps (the authors'
# 100k is their "easy" pixel schedule; at 20k steps it would still be at 0.84); seed_steps 1000 (theirs 2000).
# Against it: plain SAC (algo: sac, the official RLPD repository's SAC baseline: 2 critics, 2 x 256, UTD 1)
# with the same 1,000 random steps. 3 seeds, 20k env steps, 5 evaluation episodes every 2k.
# Scores: D4RL-normalized HalfCheetah returns (0 = random, 100 = D4RL's expert), as the other HalfCheetah pages.
#   rlpd run suites/drqv2-state.yaml --workers 2 && rlpd report results/drqv2-state
# Results and cost: docs/results/locomotion-panel.md, "DrQ-v2 from states".
name: drqv2-state
description: DrQ-v2 from states on HalfCheetah-v5 against plain SAC, online only (a learning check)
seeds: 3
budget: {steps: 20000, start_training: 1000, eval_every: 2000, eval_episodes: 5, log_every: 1000,
         checkpoint_every: 10000}
tasks: [halfcheetah-medium-replay-gen]
variants:
  drqv2: {algo: drqv2, seed_steps: 1000, stddev_steps: 10000, label: "DrQ-v2 (noise 1.0 -> 0.1 over 10k)"}
  sac: {algo: sac, label: SAC}
