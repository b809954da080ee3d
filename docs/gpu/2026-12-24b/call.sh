#!/usr/bin/env bash
# Session-local (not committed): issue 37's targets in one call, most wanted first (a short lease cuts the tail):
# build; one cleanrl HalfCheetah run and 10 (row 3); 200 report-preset runs (row 4); the update rows and kernel
# counts; streams (row 2); the ATen optimizer; f13fbd3's binary side by side.
set -uo pipefail
export OUT=${OUT:-/tmp/gpu-out}; mkdir -p "$OUT"
t0=$SECONDS
bash scripts/gpu_check.sh build
rm -f "$OUT/build.log"
export LD_LIBRARY_PATH="$PWD/.deps/openblas/lib:$PWD/.deps/mujoco/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
grep -q -m1 avx512f /proc/cpuinfo && export OPENBLAS_CORETYPE=SkylakeX
D=build-cuda/ddpg
s() { echo "== $* (elapsed $((SECONDS - t0)) s, $(date -u +%T))"; }
s profile HalfCheetah; $D bench --device cuda --group 1,10 --preset cleanrl --env HalfCheetah-v4 --steps 4000 | tee "$OUT/profile_hc.md"
s profile report 200; $D bench --device cuda --group 200 --steps 2000 | tee "$OUT/profile_report.md"
s update rows; $D bench --device cuda --seconds 0.3 --episodes 1 | tee "$OUT/bench_cuda.md"
sed 's/, "InvertedPendulum-v4", "Humanoid-v4", "Pusher-v4"//' studies/mujoco.toml > /tmp/mujoco3.toml
s streams; bash scripts/groups_bench.sh $D 10000 2000 cuda /tmp/mujoco3.toml | tee "$OUT/groups_bench.md"
s aten; $D bench --device cuda --group 1,10 --preset cleanrl --env HalfCheetah-v4 --steps 4000 --set fused_optimizer=false | tee "$OUT/profile_hc_aten.md"
{
  s old f13fbd3 build
  mkdir -p old && tar -xf old.tar -C old
  prefix=$(python3 -c 'import torch;print(torch.utils.cmake_prefix_path)')
  cmake -S old -B build-old -G Ninja -DCMAKE_PREFIX_PATH="$prefix" -DDDPG_BUILD_TESTS=OFF -DDDPG_DEPS_DIR="$PWD/.deps" \
    -Dmujoco_DIR="$PWD/.deps/mujoco/lib/cmake/mujoco" > /tmp/old_cfg.log 2>&1
  ( time cmake --build build-old --target ddpg -j 16 ) > /tmp/old_build.log 2>&1; tail -4 /tmp/old_build.log
  build-old/ddpg --version
  s old profile
  build-old/ddpg bench --device cuda --group 1,10 --preset cleanrl --env HalfCheetah-v4 --steps 4000
  build-old/ddpg bench --device cuda --group 200 --steps 2000
  s end
} 2>&1 | tee "$OUT/old.log"
