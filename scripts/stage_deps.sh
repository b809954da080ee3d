#!/usr/bin/env bash
# Copies the header-only dependencies and GoogleTest's sources from this Debian
# machine into .deps/ (git-ignored), for building on a machine that has no
# package manager (the GPU machine: carry .deps with the device tool).
set -euo pipefail
cd "$(dirname "$0")/.."
rm -rf .deps && mkdir -p .deps/include
cp -r /usr/include/fmt /usr/include/toml++ /usr/include/CLI /usr/include/nlohmann .deps/include/
cp -r /usr/src/googletest .deps/googletest
du -sh .deps
