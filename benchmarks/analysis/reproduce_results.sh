#!/usr/bin/env bash
# Reproduces the results pages (docs/results/) with the project's own commands, run from the repository root:
# ~5 h on 2 CPU cores for the PointMaze pages (10 x 3 quickstart seeds, the batch-256 baseline, 4 x 5 hypothesis
# seeds at 8k steps, 3 x 5 prior-SoTA seeds); locomotion ~7.5 core-hours, ~3.7 h on 2 cores, plus ~4 core-hours for
# the Hopper SAC comparison (parity.md); pixels ~11 core-hours, ~5.5 h on 2 cores; after RLPD ~4.9 h; OGBench and
# the offline schedule ~1.2 h.
# Each experiment gets its own results root so that each report holds exactly one comparison.
set -euo pipefail
OUT=${OUT:-results/evidence}

# quickstart.md: RLPD vs the same agent without offline data vs SACfD, 10 seeds.
rlpd run suites/quickstart.yaml --seeds 10 --out "$OUT/main"
python -m benchmarks.analysis.seed_dips "$OUT/main"      # per seed: first solve, dips, final
# settings.md: the same at batch 256 and 64, with clipped double Q and the entropy backup on (the agent the dip
# analysis, the hypotheses and the batch study ran), and quickstart.md's Z = 2 arm.
OLD_AGENT=(--set agent.num_min_qs=2 --set agent.backup_entropy=true)
rlpd run suites/quickstart.yaml --seeds 10 "${OLD_AGENT[@]}" --set agent.batch_size=256 --out "$OUT/main-b256"
rlpd run suites/quickstart.yaml --seeds 10 --variants rlpd "${OLD_AGENT[@]}" --set agent.batch_size=64 --out "$OUT/main-b64"
rlpd run suites/quickstart.yaml --seeds 10 --variants rlpd "${OLD_AGENT[@]}" --out "$OUT/main-z2"   # quickstart.md's Z = 2 arm
python -m benchmarks.analysis.seed_dips "$OUT/main-b256"
python -m benchmarks.analysis.seed_dips "$OUT/main-b64"
# settings.md: the hypotheses for the dip after solving, 5 seeds each.
rlpd run suites/collapse.yaml --out "$OUT/collapse"
python -m benchmarks.analysis.seed_dips "$OUT/collapse"
# settings.md: settings that hold on the large and the medium maze, and the large-maze suite they chose.
rlpd run benchmarks/settings/pointmaze-large.yaml --seeds 5 --out "$OUT/settings"
rlpd run benchmarks/settings/pointmaze-medium.yaml --seeds 5 --variants quickstart,z1-noent --out "$OUT/settings"
rlpd run suites/pointmaze-large.yaml --out "$OUT/settings"           # its rlpd runs are the study's z1-noent
python -m benchmarks.analysis.solve_dip_table "$OUT/settings/settings-large" --curves
python -m benchmarks.analysis.solve_dip_table "$OUT/settings/settings-medium" --curves
python -m benchmarks.analysis.solve_dip_table "$OUT/settings/pointmaze-large"
# pointmaze-ablations.md: LayerNorm on expert-only, narrow data (paper Fig. 7 setting).
rlpd ablate --factor layernorm --suite suites/expert.yaml --seeds 5 --out "$OUT/layernorm"
# pointmaze-ablations.md: the share of offline data in every batch (paper Fig. 12): 0, 0.25, 0.5, 0.75, 1.0.
rlpd ablate --factor sampling --seeds 3 "${OLD_AGENT[@]}" --set agent.batch_size=256 --out "$OUT/sampling"
# prior-sota.md: IQL + fine-tuning and BC against RLPD, 5 seeds.
rlpd run suites/prior-sota.yaml --out "$OUT/prior-sota"
python -m benchmarks.analysis.seed_dips "$OUT/prior-sota"

# locomotion.md: real MuJoCo bodies on D4RL-style data made here.
# parity.md: plain SAC on Hopper with the official init, 5 seeds (~3 core-hours), and the official learner in the same
# loop (needs a clone of github.com/ikostrikov/rlpd in OFFICIAL; skipped without one); the old-init reference SAC.
rlpd run suites/hopper-sac.yaml --variants sac --out "$OUT/hopper"
if [ -n "${OFFICIAL:-}" ]; then
  python -m benchmarks.parity.official_parity --official "$OFFICIAL" --suite suites/hopper-sac.yaml --variants sac --seeds 3 \
    --out "$OUT/hopper"
fi
python -m benchmarks.analysis.seed_curves "$OUT/hopper" --value episode_return --steps 20000,40000,60000,80000,100000
python -m benchmarks.parity.reference_sac --env Hopper-v5 --steps 60000 --seed 0   # parity.md: an independent SAC, 21 min
rlpd run suites/locomotion-cpu.yaml --out "$OUT/locomotion"          # 25 runs, 84 core-minutes
rlpd run suites/locomotion-cpu.yaml --set "tasks=[halfcheetah-medium-gen]" --variants rlpd,iql,sacfd,bc --seeds 5 \
  --out "$OUT/medium"                                                # medium data: 20 runs, 35 core-minutes
rlpd run suites/narrow-cpu.yaml --variants rlpd,rlpd-no-ln --tasks halfcheetah-expert-narrow-gen --seeds 10 \
  --out "$OUT/narrow"                                                # 20 runs, 74 core-minutes (EPYC)
rlpd run suites/narrow-cpu.yaml --variants rlpd,rlpd-no-ln --tasks hopper-expert-narrow-gen --out "$OUT/narrow"
# The workflow ablations and UTD 20, one level each against the suite's RLPD (5 seeds; same root as the suite,
# so that one report holds them all; --levels picks only the level that differs from the base agent).
for f in "cdq off" "entropy off" "depth 3" "utd 20"; do
  set -- $f
  rlpd ablate --suite suites/locomotion-cpu.yaml --factor "$1" --levels "$2" --seeds 5 --out "$OUT/locomotion"
done
# UTD 1 and 5 run longer, to compare UTDs at equal wall time as well as at equal env steps.
rlpd ablate --suite suites/locomotion-cpu.yaml --factor utd --levels 1 --set budget.steps=40000 --out "$OUT/utd-wall"
rlpd ablate --suite suites/locomotion-cpu.yaml --factor utd --levels 5 --set budget.steps=20000 --out "$OUT/utd-wall"
python -m benchmarks.analysis.utd_wall_time "$OUT/locomotion" "$OUT/utd-wall"

# pixels.md: RLPD vs Online vs BC from 64x64 images on the embedded cartpole-swingup expert data, 5 seeds;
# 15 runs, ~9.3 core-hours on the Xeon (~4.7 h on 2 cores; 1.4-1.9x per run on the AMD EPYC). Per seed and aggregated,
# merged with the kept record of earlier sessions' seeds (benchmarks/results/pixels_scores.csv; --save adds these).
# Then the same agent at UTD 1 for 12k env steps (1 seed each, the Polyak-limited critic;
# ~1.7 core-hours) and the critic's values against that limit.
rlpd run suites/pixels.yaml --out "$OUT/pixels"
python -m benchmarks.analysis.pixel_seeds "$OUT/pixels" --plot "$OUT/pixels/seeds.png"
rlpd run suites/pixels.yaml --variants rlpd,online --seeds 1 --set agent.utd=1 --set budget.steps=12000 \
  --set budget.eval_every=2000 --set budget.checkpoint_every=2000 --out "$OUT/pixels-utd1"
python -m benchmarks.analysis.polyak_q_bound "$OUT/pixels" "$OUT/pixels-utd1"

# after-rlpd.md: RLPD against Cal-QL, WSRL (Cal-QL or IQL pre-training) and IQL + fine-tuning: PointMaze Medium,
# 25 runs, ~2 h on 2 cores (WSRL's Cal-QL pre-training is most of it); HalfCheetah medium ~2.9 h more (WSRL 48 min a run).
rlpd run suites/after-rlpd.yaml --seeds 5 --out "$OUT/after-rlpd"
python -m benchmarks.analysis.solve_dip_table "$OUT/after-rlpd/after-rlpd" --budget 8000
python -m benchmarks.speed.learner_cost_per_phase suites/after-rlpd.yaml

# ogbench.md: RLPD vs the same agent without data vs SACfD on OGBench pointmaze-medium-navigate task 1 (data made
# by OGBench's oracle on first use), 5 seeds: 15 runs, ~27 min on 2 cores.
rlpd run suites/ogbench-cpu.yaml --workers 2 --out "$OUT/ogbench"
python -m benchmarks.analysis.seed_dips "$OUT/ogbench"
# offline-schedule.md: the offline share annealed 0.5 -> 0.1 against RLPD's 0.5, HalfCheetah medium-replay, 10 seeds:
# 20 runs, ~42 min on 2 cores.
rlpd run suites/offline-schedule.yaml --seeds 10 --workers 2 --out "$OUT/offline-schedule"
python -m benchmarks.analysis.seed_curves "$OUT/offline-schedule" --steps 5000,10000

for d in main main-b256 collapse layernorm sampling prior-sota hopper locomotion medium narrow utd-wall pixels after-rlpd \
  ogbench offline-schedule; do
  rlpd report "$OUT/$d" --out "$OUT/$d/report"
done
