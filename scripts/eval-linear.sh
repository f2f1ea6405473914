#!/usr/bin/env bash
# PROTOCOL.md section 6 (linear raw) on the val split with the shipped single-view network.
# usage: scripts/eval-linear.sh CONDITION (LP10, LP100, LREAD, Lclean) [extra stereoisp eval options];
# writes results/linear_CONDITION.{md,json} (STEREOISP_RESULTS_PREFIX=quality_ keeps another model's results apart)
set -euo pipefail
cd "$(dirname "$0")/.."
condition="$1"; shift
data="${STEREOISP_DATA_DIR:-../shared/data}"
source scripts/val-scenes.sh
mkdir -p results
model="${STEREOISP_LINEAR_MODEL:-models/weights/realtime_u3w16_linear.sispnet}"  # the shipped default; set it to score another
# The learned stereo restorer's rows when its linear-raw weights are there.
stereo="${STEREOISP_LINEAR_STEREO_MODEL:-models/weights/fused_stereo_u3w16_linear.sispnet}"
learned=()
[[ -f "$stereo" ]] && learned=(--learned-stereo "$stereo")
build/tools/stereoisp eval "${val_scenes[@]}" --single "$model" "${learned[@]}" --condition "$condition" \
  --split "val (PROTOCOL v1.1)" --json "results/${STEREOISP_RESULTS_PREFIX:-}linear_$condition.json" "$@" | tee "results/${STEREOISP_RESULTS_PREFIX:-}linear_$condition.md"
