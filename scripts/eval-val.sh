#!/usr/bin/env bash
# PROTOCOL.md v1 evaluation of the shipped models on the val split (and section 4 sets).
# usage: scripts/eval-val.sh CONDITION [extra stereoisp eval options]; writes results/val_CONDITION.{md,json}
set -euo pipefail
cd "$(dirname "$0")/.."
condition="$1"; shift
data="${STEREOISP_DATA_DIR:-../shared/data}"
source scripts/val-scenes.sh
mkdir -p results
model="${STEREOISP_SINGLE_MODEL:-models/weights/realtime_u3w16.sispnet}"  # the shipped default; set it to score another
# (STEREOISP_RESULTS_PREFIX=quality_ keeps its results apart; STEREOISP_STEREO_MODEL scores another paper network,
# STEREOISP_LEARNED_MODEL another learned stereo restorer: the learned-* rows)
learned="${STEREOISP_LEARNED_MODEL:-models/weights/fused_stereo_u3w16.sispnet}"
learned_option=()
[ -f "$learned" ] && learned_option=(--learned-stereo "$learned")
build/tools/stereoisp eval "${val_scenes[@]}" \
  --single "$model" --stereo "${STEREOISP_STEREO_MODEL:-models/weights/stereo_d5w32.sispnet}" "${learned_option[@]}" \
  --condition "$condition" --split "val (PROTOCOL v1)" \
  --json "results/${STEREOISP_RESULTS_PREFIX:-}val_$condition.json" "$@" | tee "results/${STEREOISP_RESULTS_PREFIX:-}val_$condition.md"
