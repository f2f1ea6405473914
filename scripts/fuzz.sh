#!/usr/bin/env bash
# Builds the parsers with ASan + UBSan and libFuzzer (clang) into build-fuzz/ and runs every
# fuzz target on its seed corpus (fuzz/corpus/TARGET/) and on the inputs that once failed
# (fuzz/regressions/TARGET/, each fixed since).
# usage: scripts/fuzz.sh [RUNS]   (default 20000 executions per target; CI runs this short)
# An input taking over 1 s or allocating over 64 MB at once counts as a failure, as a crash does.
set -euo pipefail
cd "$(dirname "$0")/.."
runs="${1:-20000}"
# A fixed seed makes a run repeatable (the test command's must not find something new by
# chance); STEREOISP_FUZZ_SEED=0 explores with a random seed.
seed="${STEREOISP_FUZZ_SEED:-1}"
build_dir="${STEREOISP_FUZZ_DIR:-build-fuzz}"
CC=clang CXX=clang++ cmake -S . -B "$build_dir" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DSTEREOISP_FUZZ=ON >/dev/null
targets=(recording config calibration messages dng gain_map awb)
for target in "${targets[@]}"; do mkdir -p "fuzz/regressions/$target"; done
cmake --build "$build_dir" --parallel "$(nproc)" --target "${targets[@]/#/fuzz_}"
failed=0
for target in "${targets[@]}"; do
  work="$build_dir/corpus-$target"  # the committed seeds stay as they are; new finds go here
  log="$build_dir/fuzz_$target.log"
  mkdir -p "$work"
  # libFuzzer exits non-zero on a crash, a sanitizer report, a timeout or an over-limit allocation
  if "$build_dir/fuzz/fuzz_$target" -runs="$runs" -seed="$seed" -timeout=1 -malloc_limit_mb=64 -rss_limit_mb=2048 -max_len=65536 \
       -artifact_prefix="$build_dir/" -print_final_stats=1 "$work" "fuzz/corpus/$target" fuzz/regressions/$target >"$log" 2>&1; then
    echo "fuzz_$target: $(grep -E 'stat::number_of_executed_units' "$log" | awk '{print $2}') executions, no failure"
  else
    echo "fuzz_$target: FAILED (see $log)"; grep -E "ERROR|SUMMARY|Test unit written" "$log" | head -5
    failed=1
  fi
done
exit "$failed"
