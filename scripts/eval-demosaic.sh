#!/usr/bin/env bash
# PROTOCOL.md v1 section 4: single-view demosaicking on Kodak24 and McMaster18 (test-only sets),
# conditions clean, G10 and P10. Writes results/demosaic_SET_CONDITION.{md,json}.
set -euo pipefail
cd "$(dirname "$0")/.."
data="${STEREOISP_DATA_DIR:-../shared/data}"
mkdir -p results
model="${STEREOISP_SINGLE_MODEL:-models/weights/realtime_u3w16.sispnet}"  # the shipped default; set it to score another
# (STEREOISP_RESULTS_PREFIX=quality_ keeps its results apart)
for set in kodak24 mcmaster18; do
  for condition in clean G10 P10; do
    build/tools/stereoisp eval --images "$data/images/$set" --single "$model" \
      --rows bilinear,classic,single --condition "$condition" --split "$set (PROTOCOL v1 section 4, test only)" \
      --json "results/${STEREOISP_RESULTS_PREFIX:-}demosaic_${set}_$condition.json" | tee "results/${STEREOISP_RESULTS_PREFIX:-}demosaic_${set}_$condition.md"
  done
done
