#!/usr/bin/env bash
# The CUDA check of BENCHMARKS.md, run on the GPU machine (device tool) with
# .deps carried (scripts/stage_deps.sh): build against the machine's PyTorch
# LibTorch, run the test suite with CUDA visible, train a short Pendulum run
# on cuda and on cpu, and time both side by side. Logs go to $OUT.
set -uo pipefail
OUT="${OUT:-/tmp/gpu-check}"
mkdir -p "$OUT"
exec > >(tee "$OUT/gpu_check.log") 2>&1
nvidia-smi -L
python3 -c 'import torch; print("torch", torch.__version__, "cuda", torch.version.cuda, torch.cuda.is_available())'
export TORCH_CUDA_ARCH_LIST="9.0"
prefix=$(python3 -c 'import torch;print(torch.utils.cmake_prefix_path)')
time cmake -S . -B build-cuda -G Ninja -DCMAKE_PREFIX_PATH="$prefix" -DDDPG_PYTHON="$(command -v python3)" \
  2>&1 | grep -E "ddpg:|Error|error|Warning" || true
time cmake --build build-cuda -j 16 -- -k 0 2>&1 | grep -E "error|FAILED" | head -40
build-cuda/ddpg --version
(cd build-cuda && ctest --output-on-failure -j 8 2>&1 | tail -25)
for dev in cuda cpu; do
  build-cuda/ddpg train --device $dev --set episodes=10 --seed 1 --out "/tmp/pendulum_$dev" | tail -2
  build-cuda/ddpg eval --device $dev --policy "/tmp/pendulum_$dev/actor.pt" --episodes 3 | tail -4
done
for dev in cpu cuda; do
  build-cuda/ddpg bench --device $dev --seconds 1 --episodes 3 | tee "$OUT/bench_$dev.md"
done
