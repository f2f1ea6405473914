#!/usr/bin/env bash
# The threaded parts under ThreadSanitizer, in build-tsan/: the stage channels, the pipeline
# (its stage threads, live stage swaps, stall detection), the publisher and the paired cameras, with the bilinear
# restorers (LibTorch, OpenCV and ZeroMQ are not instrumented, so their own threads are not
# checked; what our threads share through them is). A data race fails the run.
# usage: scripts/tsan.sh
set -euo pipefail
cd "$(dirname "$0")/.."
build_dir="${STEREOISP_TSAN_DIR:-build-tsan}"
cmake -S . -B "$build_dir" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DSTEREOISP_TSAN=ON \
  -DSTEREOISP_BUILD_BENCHMARKS=OFF >/dev/null
cmake --build "$build_dir" --parallel "$(nproc)" --target test_daemon test_capture
export TSAN_OPTIONS="halt_on_error=1 second_deadlock_stack=1 suppressions=$PWD/scripts/tsan.supp"
"$build_dir/tests/test_daemon" --gtest_brief=${STEREOISP_TSAN_BRIEF:-1} --gtest_filter='Channel*:Pipeline*:Publisher*:Service*:-Publisher.HostileSubscriptions*'
# (The hostile-client test measures resident memory, which TSan's shadow memory inflates.)
# The paired cameras' threads with the rig's auto exposure (settings handed from the pairing
# thread to both camera threads) and a camera's reopening; the other capture tests count
# frames against the clock, which TSan's slowdown upsets.
"$build_dir/tests/test_capture" --gtest_brief=${STEREOISP_TSAN_BRIEF:-1} \
  --gtest_filter='PairedCameras.AutoExposure*:PairedCameras.LostDeviceIsReopened*'
