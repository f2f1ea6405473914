#!/usr/bin/env bash
# Configures and builds into build/ (or $STEREOISP_BUILD_DIR). Extra arguments are targets.
set -euo pipefail
cd "$(dirname "$0")/.."
build_dir="${STEREOISP_BUILD_DIR:-build}"
cmake -S . -B "$build_dir" -G Ninja -DCMAKE_BUILD_TYPE="${CMAKE_BUILD_TYPE:-Release}" >/dev/null
cmake --build "$build_dir" --parallel "$(nproc)" ${1:+--target "$@"}
