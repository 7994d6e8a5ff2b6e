#!/usr/bin/env bash
# Reproduces the evidence in docs/results.md with the project's own commands (~3 h on 2 CPU cores: 10 x 3 quickstart seeds and 4 x 5 hypothesis seeds at 8k steps).
# Each experiment gets its own results root so that each report holds exactly one comparison.
set -euo pipefail
OUT=${OUT:-results/evidence}

# 1. RLPD vs the same agent without offline data vs SACfD, 10 seeds (the quickstart suite).
rlpd run suites/quickstart.yaml --seeds 10 --out "$OUT/main"
python benchmarks/collapse_stats.py "$OUT/main"      # per seed: first solve, dips, final (section 1b)
# 1b. The hypotheses for the dip after solving, 5 seeds each (issue 10).
rlpd run suites/collapse.yaml --out "$OUT/collapse"
python benchmarks/collapse_stats.py "$OUT/collapse"
# 2. LayerNorm on expert-only, narrow data (paper Fig. 7 setting).
rlpd ablate --factor layernorm --suite suites/expert.yaml --seeds 5 --out "$OUT/layernorm"
# 3. The share of offline data in every batch (paper Fig. 12): 0, 0.25, 0.5, 0.75, 1.0.
rlpd ablate --factor sampling --seeds 3 --out "$OUT/sampling"

for d in main collapse layernorm sampling; do
  rlpd report "$OUT/$d" --out "$OUT/$d/report"
done
