#!/usr/bin/env bash
# Issue 9's target: the whole path on val pairs un-rectified through a realistic rig
# (data/calibration/val_rig.yaml: k1 -0.2, 1.5 degrees, 1 % focal difference), scored in the
# primary's native geometry, against the same scenes rectified and cropped to the same size.
# usage: scripts/eval-rig.sh CONDITION; writes results/rig_CONDITION.md
set -euo pipefail
cd "$(dirname "$0")/.."
condition="$1"; shift
data="${STEREOISP_DATA_DIR:-../shared/data}"
source scripts/val-scenes.sh
rows="single,oracle,stereo-gt,stereo-est"
# The daemon's default restorer (fused-stereonet) too, where its weights are there.
learned="${STEREOISP_LEARNED_MODEL:-models/weights/fused_stereo_u3w16.sispnet}"
learned_option=()
[ -f "$learned" ] && learned_option=(--learned-stereo "$learned") && rows="$rows,learned-stereo-gt,learned-stereo-est"
run() {
  build/tools/stereoisp eval "${val_scenes[@]}" --single "$model" "${learned_option[@]}" --condition "$condition" \
    --rows "$rows" --split "val (PROTOCOL v1)" "$@"
}
mkdir -p results
model="${STEREOISP_SINGLE_MODEL:-models/weights/realtime_u3w16.sispnet}"  # the shipped default; set it to score another
{
  echo "# val $condition: rectified (centre crop 312x248) against un-rectified through data/calibration/val_rig.yaml"
  echo; echo "## rectified"; run --crop 312x248
  echo; echo "## un-rectified through the rig, scored in the primary's native geometry"; run --calibration data/calibration/val_rig.yaml
} | tee "results/rig_$condition.md"
