#!/usr/bin/env bash
# Set up, build everything (libraries, executables, tests, benchmarks) and run all tests.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
scripts/build.sh
build_dir="${STEREOISP_BUILD_DIR:-build}"
# The parsers of outside input under ASan + UBSan and libFuzzer, briefly (scripts/fuzz.sh RUNS
# for longer runs); the seed corpus and every input that once failed are run first.
scripts/fuzz.sh "${STEREOISP_FUZZ_RUNS:-20000}"
# The core, recording, capture and daemon tests again under ASan + UBSan.
scripts/sanitize.sh
# The threaded parts (pipeline, publisher, service) under ThreadSanitizer.
scripts/tsan.sh
ctest --test-dir "$build_dir" --output-on-failure --parallel "$(nproc)"
