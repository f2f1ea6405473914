#!/usr/bin/env bash
# Set up, build everything (libraries, executables, tests, benchmarks) and run all tests.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
scripts/build.sh
build_dir="${STEREOISP_BUILD_DIR:-build}"
ctest --test-dir "$build_dir" --output-on-failure --parallel "$(nproc)"
