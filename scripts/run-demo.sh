#!/usr/bin/env bash
# The main job: set up, build, replay the bundled sample recording through stereoispd and
# write the RGB + disparity images a subscriber receives into out/demo (or $1).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
scripts/build.sh stereoispd stereoisp

build_dir="${STEREOISP_BUILD_DIR:-build}"
out="${1:-out/demo}"
sample="data/sample/artl_p100.sisp"
endpoint="ipc://${TMPDIR:-/tmp}/stereoisp-demo-$$.ipc"

"$build_dir/tools/stereoisp" info "$sample"
"$build_dir/tools/stereoisp" sub "$endpoint" --out "$out" --timeout 30 &
subscriber=$!
"$build_dir/daemon/stereoispd" --source "replay:$sample" --publish "$endpoint" --wait-subscribers 1
wait "$subscriber"
echo "demo: RGB and disparity images are in $out"
