#!/usr/bin/env bash
# PROTOCOL.md v1 section 3 alone (stereo accuracy, no network) on the val split and on ETH3D
# (train split: stereo matching only), for every matcher at P10 and P100.
# usage: scripts/eval-stereo.sh; writes results/stereo_{val,eth3d}_MATCHER_CONDITION.{md,json}
set -euo pipefail
cd "$(dirname "$0")/.."
data="${STEREOISP_DATA_DIR:-../shared/data}"
source scripts/val-scenes.sh
mkdir -p results
for matcher in sgbm-raw sgbm-raw-opencv sgbm-raw-8path sgbm-raw-nlm; do
  for condition in P10 P100; do
    build/tools/stereoisp eval --stereo-only "${val_scenes[@]}" --matcher "$matcher" --condition "$condition" \
      --split "val (PROTOCOL v1)" --json "results/stereo_val_${matcher}_${condition}.json" \
      > "results/stereo_val_${matcher}_${condition}.md" 2>/dev/null
    build/tools/stereoisp eval --stereo-only "$s/eth3d" --matcher "$matcher" --condition "$condition" \
      --split "ETH3D two-view (train split, stereo only)" --json "results/stereo_eth3d_${matcher}_${condition}.json" \
      > "results/stereo_eth3d_${matcher}_${condition}.md" 2>/dev/null
  done
done
grep -H "measured\|filled" results/stereo_*_P*.md
