#!/usr/bin/env bash
# The test suites of the core, the recording format, capture (the emulated V4L2 device, pairing
# threads) and the daemon's parts under ASan + UBSan, in build-sanitize/. A memory error, leak
# or undefined behaviour fails the run.
# usage: scripts/sanitize.sh
set -euo pipefail
cd "$(dirname "$0")/.."
build_dir="${STEREOISP_SANITIZE_DIR:-build-sanitize}"
cmake -S . -B "$build_dir" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DSTEREOISP_SANITIZE=ON \
  -DSTEREOISP_BUILD_BENCHMARKS=OFF >/dev/null
targets=(test_isp test_replay test_capture test_daemon)
cmake --build "$build_dir" --parallel "$(nproc)" --target "${targets[@]}"
export ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
for target in "${targets[@]}"; do
  # The hostile-client test measures resident memory, which ASan's quarantine inflates.
  "$build_dir/tests/$target" --gtest_brief=1 --gtest_filter=-Publisher.HostileSubscriptions*
done
