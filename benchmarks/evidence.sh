#!/usr/bin/env bash
# Reproduces the evidence in docs/results.md with the project's own commands (~40 min on 2 CPU cores).
# Each experiment gets its own results root so that each report holds exactly one comparison.
set -euo pipefail
OUT=${OUT:-results/evidence}

# 1. RLPD vs the same agent without offline data vs SACfD, 5 seeds (the quickstart suite).
rlpd run suites/quickstart.yaml --seeds 5 --out "$OUT/main"
# 2. LayerNorm on expert-only, narrow data (paper Fig. 7 setting).
rlpd ablate --factor layernorm --suite suites/expert.yaml --seeds 5 --out "$OUT/layernorm"
# 3. The share of offline data in every batch (paper Fig. 12): 0, 0.25, 0.5, 0.75, 1.0.
rlpd ablate --factor sampling --seeds 3 --out "$OUT/sampling"

for d in main layernorm sampling; do
  rlpd report "$OUT/$d" --out "$OUT/$d/report"
done
