#!/usr/bin/env bash
# Every results/quality_* file of the two quality networks (--model quality), plain and with
# --self-ensemble 8: section 4 (Kodak24, McMaster18: clean and P10), the val split at P10 / P100 (with
# the learned-* rows of the quality learned stereo network, fused_stereo_u4w32)
# and, for the linear-raw network, section 6 at LP10 / LP100 (with the learned-* rows of
# fused_stereo_u4w32_linear; x8 in bf16, as measured since
# session 14). Each fused row uses the network's own fusion tests and the default matcher, as
# stereoispd does.
# usage: scripts/eval-quality.sh [1|8 ...]   (default: 1 8); a few minutes plain, ~10 x8 on 2 cores
set -euo pipefail
cd "$(dirname "$0")/.."
data="${STEREOISP_DATA_DIR:-../shared/data}"
source scripts/val-scenes.sh
srgb=models/weights/quality_u4w32.sispnet
srgb_stereo=models/weights/fused_stereo_u4w32.sispnet  # the learned-* rows: --model quality's default restorer
linear=models/weights/quality_u4w32_linear.sispnet
linear_stereo=models/weights/fused_stereo_u4w32_linear.sispnet  # the learned-* rows on linear raw
eval=(build/tools/stereoisp eval)
for x in "${@:-1 8}"; do
  for n in $x; do
    prefix=quality_; ensemble=(); linear_precision=()
    if [[ "$n" == 8 ]]; then prefix=quality_x8_; ensemble=(--self-ensemble 8); linear_precision=(--precision bf16); fi
    for set in kodak24 mcmaster18; do
      for condition in clean P10; do
        "${eval[@]}" --images "$data/images/$set" --single "$srgb" --rows bilinear,classic,single --condition "$condition" \
          --split "$set (PROTOCOL v1 section 4, test only)" "${ensemble[@]}" \
          --json "results/${prefix}demosaic_${set}_$condition.json" > "results/${prefix}demosaic_${set}_$condition.md"
      done
    done
    srgb_rows=(); [[ "$n" == 8 ]] && srgb_rows=(--rows single,stereo-gt,stereo-est,oracle,learned-stereo-gt,learned-stereo-est)
    for condition in P10 P100; do
      STEREOISP_RESULTS_PREFIX=$prefix STEREOISP_SINGLE_MODEL=$srgb STEREOISP_LEARNED_MODEL=$srgb_stereo scripts/eval-val.sh "$condition" "${ensemble[@]}" \
        "${srgb_rows[@]}" > /dev/null
    done
    for condition in LP10 LP100; do
      STEREOISP_RESULTS_PREFIX=$prefix STEREOISP_LINEAR_MODEL=$linear STEREOISP_LINEAR_STEREO_MODEL=$linear_stereo scripts/eval-linear.sh "$condition" "${ensemble[@]}" \
        "${linear_precision[@]}" --rows bilinear,single,stereo-gt,stereo-est,same,oracle,single-awb,stereo-est-awb,learned-stereo-gt,learned-stereo-est,learned-stereo-est-awb > /dev/null
    done
  done
done
