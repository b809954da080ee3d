#!/usr/bin/env bash
# Builds the unit tests with AddressSanitizer + UndefinedBehaviorSanitizer and
# runs them with leak checking (README: "Sanitizers"). LibTorch itself is not
# instrumented; the end-to-end Python tests run in the normal build only.
set -euo pipefail
cd "$(dirname "$0")/.."
dir="${DDPG_SANITIZE_BUILD_DIR:-build-sanitize}"
cmake -S . -B "$dir" -G Ninja -DCMAKE_BUILD_TYPE=Debug -DDDPG_SANITIZE=address,undefined -DDDPG_USE_PCH=ON >/dev/null
cmake --build "$dir" -j "$(nproc)" --target env_tests ddpg_tests
export ASAN_OPTIONS="detect_leaks=1:halt_on_error=1"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1"
"$dir/tests/env_tests" --gtest_brief=1
"$dir/tests/ddpg_tests" --gtest_brief=1
