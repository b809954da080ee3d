#!/usr/bin/env bash
# The GPU machine's check (device tool, .deps-carry carried: scripts/stage_deps.sh).
#   bash scripts/gpu_check.sh [build] [test|unit] [bench] [profile] [streams] [mujoco] [study] [study50] [noise50]
#                             [sweeps] [mujoco_study] [collect] [tests_batched] [batch_norm] [all]   (all: build test bench)
# build:   unpack the staged OpenBLAS, configure against the machine's PyTorch LibTorch, build
# test:    the whole suite with CUDA visible (tests/cuda_test.cpp runs there, the CPU engine too)
# unit:    only the unit tests (ddpg_tests, the CUDA ones among them): for a short lease
# test_bg: the whole suite in the background (nice 19, TEST_JOBS jobs, default 6) beside a study, so that one
#          hold does both; `wait` and `collect` bring its log back as $OUT/ctest.log and print its summary
# paper_bench: where a paper-preset group step's time goes with the study's tests (10 episodes every 5,000
#          steps), 10 runs of PAPER_ENV (default HalfCheetah-v4), PAPER_STEPS env steps a run (default 6000),
#          each of PAPER_ARMS "batch_norm:fused_batch_norm:test_actor" (default: batch norm on, one call a layer,
#          and off, each with the tests batched and in the background), a run's test episodes at once
#          (PAPER_AT_ONCE=1: one after another)
# bench:   the CPU engine against the reference on that CPU; CUDA graph update times; one seed on
#          CUDA against one CPU core end to end; K seeds as one group for K = 1, 10, 40, 200
# profile: issue 37's targets: the CUDA bench's update rows (each graph's kernel count; cleanrl's update
#          with the fused optimizer kernels and without), where a group step goes for one and ten cleanrl
#          HalfCheetah runs and for 200 report-preset runs, each with its floor (FLOPs at the FP32 peak)
# streams: scripts/groups_bench.sh: the study's groups alone, two and three at once in one process and in
#          a process each, and tasks mixed (STREAM_STEPS env steps a run, STREAM_WARMUP random)
# mujoco:  MuJoCo on the GPU machine: the CUDA and group tests, one CPU core's cleanrl HalfCheetah, and where a
#          group step's time goes (bench --group) for cleanrl HalfCheetah at K = 1, 10, 30 and the report
#          preset at K = 1, 10, 200
# mujoco_study: starts studies/mujoco.toml (STUDY=file to choose another) on CUDA in its own session
#          (setsid) into build-cuda/studies/NAME and returns: it trains on while the machine is held
#          (the device keeps such a process until the machine goes back); poll with `collect`. Every group
#          at once in one process (each its own stream); JOBS=1: one group at a time; MIX=1: --mix-tasks;
#          TASKS="HalfCheetah-v4 Pusher-v4": the study's grid cut to those envs (its name kept inside, so the
#          records join the study's; the directory is named for the cut, e.g. mujoco_HalfCheetah_Pusher);
#          GRID="batch_norm = [false]": another grid key's line replaced the same way (';' between several)
#          (the top-level seeds line too: GRID="batch_norm = [true]; seeds = [1, 2, 3, 4, 5]", an arm in two leases)
# batch_norm: the CUDA tests (the graphed and eager update, and an agent against the CPU reference, each with
#          the paper's batch norm too) and where a paper-preset group step's time goes (HalfCheetah, K = 1, 10)
# tests_batched: 10-seed groups (report Pendulum, cleanrl Hopper) trained with test_actor = exported and
#          = batched side by side: wall times, and how far the two tests' returns differ
# wait:    waits while the study of mujoco_study trains, at most WAIT_SECONDS (default 540): a call that keeps
#          the machine held (it goes back 30 s after a call ends), then its status
# collect: the study's status, log and records so far (config, episodes, eval, summary, actor.pt, no
#          checkpoints) as $OUT/NAME_records.tar.xz
# study:   studies/report.toml (40 runs) as batched groups on CUDA, timed
# study50: studies/report50.toml (200 runs), resumable as the sweeps are (SWEEP_SECONDS)
# noise50: studies/noise50.toml (500 MountainCar runs as batched groups), resumable as the sweeps are
# sweeps:  studies/noise.toml, then studies/sensitivity.toml, on CUDA as batched groups (a sweep's lr and
#          tau differ per agent), each given SWEEP_SECONDS (default 250): a study stopped there checkpoints
#          every run, and the next call (the machine still warm: build-cuda/ is kept) resumes it
# Logs and results go to $OUT (gpu_check.log, study CSVs as tarballs).
set -uo pipefail
OUT="${OUT:-/tmp/gpu-check}"
mkdir -p "$OUT"
exec > >(tee -a "$OUT/gpu_check.log") 2>&1
cd "$(dirname "$0")/.."
phases=" $* "
[ "$phases" = "  " ] && phases=" all "
all_phases=" build test bench "  # what `all` (and no argument) runs, as the usage line says
want() { [[ "$phases" == *" $1 "* || ("$phases" == *" all "* && "$all_phases" == *" $1 "*) ]]; }
stamp() { echo "== $* ($(date -u +%H:%M:%S))"; }

# .deps travels packed (the working tree's limit); a warm machine keeps what an earlier call unpacked.
[ -d .deps ] || tar -xJf .deps-carry/deps.tar.xz || { echo "gpu_check.sh: no .deps: carry .deps-carry (scripts/stage_deps.sh)"; exit 2; }
mkdir -p .deps/openblas/lib
[ -e .deps/openblas/lib/libopenblas.so.0 ] || tar -xJf .deps/openblas/openblas-libs.tar.xz -C .deps/openblas/lib
export LD_LIBRARY_PATH="$PWD/.deps/openblas/lib:$PWD/.deps/mujoco/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
# The staged OpenBLAS 0.3.21 did not know the GPU host's Xeon ("Intel(R) Xeon(R) Processor", 2026-12-22) and
# fell back to its Prescott (SSE3) kernels for the host side; name the kernel from the CPU's flags instead.
if [ -z "${OPENBLAS_CORETYPE:-}" ]; then
  if grep -q -m1 avx512f /proc/cpuinfo; then export OPENBLAS_CORETYPE=SkylakeX
  elif grep -q -m1 avx2 /proc/cpuinfo; then export OPENBLAS_CORETYPE=Haswell; fi
fi
export TORCH_CUDA_ARCH_LIST="9.0"
DDPG=build-cuda/ddpg

if want build; then
  stamp build
  nvidia-smi -L
  python3 -c 'import torch; print("torch", torch.__version__, "cuda", torch.version.cuda, torch.cuda.is_available())'
  grep -m1 "model name" /proc/cpuinfo; grep -o -m1 "avx512f" /proc/cpuinfo || echo "no avx512f"
  prefix=$(python3 -c 'import torch;print(torch.utils.cmake_prefix_path)')
  cmake -S . -B build-cuda -G Ninja -DCMAKE_PREFIX_PATH="$prefix" -DDDPG_PYTHON="$(command -v python3)" \
    -Dmujoco_DIR="$PWD/.deps/mujoco/lib/cmake/mujoco" \
    2>&1 | grep -E "ddpg:|Error|error|Warning" || true
  time cmake --build build-cuda -j 16 -- -k 0 > "$OUT/build.log" 2>&1
  grep -E "error|FAILED|warning: " "$OUT/build.log" | head -40
  $DDPG --version
fi

if want test; then
  stamp test
  # The whole log to $OUT as it runs (a phase cut by a call's limit still brings it back), its summary here.
  (cd build-cuda && ctest --output-on-failure -j 12 > "$OUT/ctest.log" 2>&1)
  grep -E "tests passed|\*\*\*(Failed|Timeout)|Not Run|Skipped" "$OUT/ctest.log"
  build-cuda/tests/ddpg_tests --gtest_filter='Cuda*:CpuEngine.RunsOnThisBuild*' 2>&1 | grep -E "OK|FAILED|agree|differ|SKIPPED"
fi

bg_tests_running() { [ -f build-cuda/ctest_bg.pid ] && kill -0 "$(cat build-cuda/ctest_bg.pid)" 2> /dev/null; }
bg_tests_report() {  # the background suite's log to $OUT, and where it stands
  [ -f build-cuda/ctest_bg.log ] || return 0
  cp build-cuda/ctest_bg.log "$OUT/ctest.log"
  if bg_tests_running; then echo "the suite is still running: $(grep -c ' Test  *#' build-cuda/ctest_bg.log) tests ended so far"
  else grep -E "tests passed|\*\*\*(Failed|Timeout)|Not Run|Skipped|Total Test time" build-cuda/ctest_bg.log ||
    echo "the suite ended without a summary (killed?): $(grep -c ' Test  *#' build-cuda/ctest_bg.log) tests ended"; fi
}
if want test_bg; then
  stamp "test_bg: the whole suite in the background, ${TEST_JOBS:-6} jobs, nice 19"
  (cd build-cuda || exit 2
   setsid nohup nice -n 19 ctest --output-on-failure -j "${TEST_JOBS:-6}" > ctest_bg.log 2>&1 < /dev/null &
   echo $! > ctest_bg.pid)
fi

if want paper_bench; then
  stamp "paper_bench: 10 paper-preset runs of ${PAPER_ENV:-HalfCheetah-v4}, tested as the study tests, batch norm on and off"
  # batch norm on with its one-call form (fused_batch_norm, the default) and written out, then off; a run's 10
  # test episodes at once (PAPER_AT_ONCE: the default 16; 1 plays them one after another)
  at_once=${PAPER_AT_ONCE:-16}
  for arm in ${PAPER_ARMS:-true:true:batched true:true:background false:true:batched false:true:background}; do
    IFS=: read -r bn one_call actor <<< "$arm"
    $DDPG bench --device cuda --group 10 --preset paper --env "${PAPER_ENV:-HalfCheetah-v4}" --steps "${PAPER_STEPS:-6000}" \
      --set batch_norm=$bn --set fused_batch_norm=$one_call --set "test_actor=\"$actor\"" --set test_every=0 \
      --set test_every_steps=5000 --set test_episodes=10 --set test_episodes_at_once=$at_once |
      tee "$OUT/paper_bench_bn_${bn}_fused_${one_call}_${actor}_at_once_$at_once.md"
  done
fi

if want unit; then
  stamp unit
  build-cuda/tests/ddpg_tests > "$OUT/unit.log" 2>&1
  grep -E "^\[  (PASSED|FAILED|SKIPPED) |OK \] (Cuda|CpuEngine|GraphedCall|BatchedDDPG)|agree|differ|Failure|warning" "$OUT/unit.log" | head -60
fi

if want profile; then
  stamp "profile: update rows (kernels per graph, fused optimizer and ATen), group steps and their floors"
  $DDPG bench --device cuda --seconds 0.3 --episodes 1 | tee "$OUT/bench_cuda.md"
  $DDPG bench --device cuda --group 1,10 --preset cleanrl --env HalfCheetah-v4 --steps 4000 | tee "$OUT/profile_hc.md"
  $DDPG bench --device cuda --group 1,10 --preset cleanrl --env HalfCheetah-v4 --steps 4000 --set fused_optimizer=false |
    tee "$OUT/profile_hc_aten.md"
  $DDPG bench --device cuda --group 200 --steps 2000 | tee "$OUT/profile_report.md"
fi

if want streams; then
  stamp "streams: the study's groups alone, together in one process and in a process each"
  bash scripts/groups_bench.sh "$DDPG" "${STREAM_STEPS:-10000}" "${STREAM_WARMUP:-2000}" cuda | tee "$OUT/groups_bench.md"
fi

if want bench; then
  stamp bench
  $DDPG bench --device cpu --seconds 1 --episodes 5 | tee "$OUT/bench_cpu.md"
  $DDPG bench --device cuda --seconds 1 --episodes 5 | tee "$OUT/bench_cuda.md"
  stamp "one seed end to end, report preset, 30 episodes: cuda (graphs), then one cpu core (engine)"
  for dev in cuda cpu; do
    rm -rf /tmp/one-$dev
    $DDPG train --device $dev --seed 1 --set episodes=30 --set test_episodes=0 --out /tmp/one-$dev | grep "^done:"
  done
  stamp "K seeds as one group on cuda, report preset, 10 episodes (+2 warm-up) each"
  for k in 1 10 40 200; do
    rm -rf /tmp/group-$k
    /usr/bin/time -f "K=$k wall %e s" $DDPG train --seeds 1-$k --device cuda --set episodes=10 --set test_episodes=0 \
      --set checkpoint_every=0 --out /tmp/group-$k | grep "^done:"
  done
fi

if want mujoco; then
  stamp mujoco
  $DDPG env list | grep -c -- "-v4" || echo "no MuJoCo tasks in this build"
  # One line per test and the summary: the failure lines' details go to the log, so that the LibTorch 2.11
  # group tests' many Failure lines cannot push the CUDA tests' results out of view.
  build-cuda/tests/ddpg_tests --gtest_filter='Cuda*:BatchedDDPG*:GraphedCall*' > "$OUT/mujoco_unit.log" 2>&1
  grep -E "^\[ +(OK|FAILED|PASSED|SKIPPED) " "$OUT/mujoco_unit.log"
  stamp "cleanrl HalfCheetah on one CPU core (the engine) and the reference, 1500 steps"
  $DDPG bench --device cpu --env HalfCheetah-v4 --steps 1500 | tee "$OUT/bench_hc_cpu.md"
  stamp "where a group step's time goes: cleanrl HalfCheetah"
  $DDPG bench --device cuda --group 1,10,30 --preset cleanrl --env HalfCheetah-v4 --steps 4000 | tee "$OUT/profile_hc.md"
  stamp "where a group step's time goes: report preset"
  $DDPG bench --device cuda --group 1,10,200 --steps 2000 | tee "$OUT/profile_report.md"
fi

if want batch_norm; then
  stamp "batch norm on CUDA: the CUDA tests (each with and without batch norm) and the engine's batch norm tests"
  build-cuda/tests/ddpg_tests --gtest_filter='Cuda.*:CpuEngine.*BatchNorm*' > "$OUT/batch_norm_unit.log" 2>&1
  grep -E "^\[ +(OK|FAILED|PASSED|SKIPPED) |agree|differ|Failure" "$OUT/batch_norm_unit.log" | head -40
  stamp "where a group step's time goes: the paper preset (batch norm) on HalfCheetah"
  $DDPG bench --device cuda --group 1,10 --preset paper --env HalfCheetah-v4 --steps 3000 | tee "$OUT/profile_paper.md"
fi

STUDY="${STUDY:-studies/mujoco.toml}"
if [ -n "${TASKS:-}" ]; then  # a lease's share of a study: its one `env = [...]` line replaced by TASKS
  mkdir -p build-cuda/studies
  cut="build-cuda/studies/$(basename "$STUDY" .toml)$(for t in $TASKS; do printf '_%s' "${t%-v*}"; done).toml"
  envs=$(for t in $TASKS; do printf '"%s", ' "$t"; done)
  sed "s/^env = .*/env = [${envs%, }]  # cut by gpu_check.sh TASKS/" "$STUDY" > "$cut"
  [ "$(grep -c '^env = ' "$cut")" = 1 ] || { echo "gpu_check.sh: TASKS needs $STUDY to have one 'env = [...]' line"; exit 2; }
  STUDY=$cut
fi
if [ -n "${GRID:-}" ]; then  # the same for other grid keys: GRID="batch_norm = [false]" (several: ';' between)
  mkdir -p build-cuda/studies
  cut="build-cuda/studies/$(basename "$STUDY" .toml)"
  grid=$(mktemp)
  cp "$STUDY" "$grid"
  IFS=';' read -ra lines <<< "$GRID"
  for line in "${lines[@]}"; do
    line=$(echo "$line" | sed 's/^ *//; s/ *$//')
    key=${line%% =*}
    [ "$(grep -c "^$key = " "$grid")" = 1 ] || { echo "gpu_check.sh: GRID needs $STUDY to have one '$key = [...]' line"; exit 2; }
    sed -i "s/^$key = .*/$line  # cut by gpu_check.sh GRID/" "$grid"
    cut="${cut}_$key-$(echo "${line#*=}" | tr -d ' []"' | tr ',' '-')"
  done
  mv "$grid" "$cut.toml"
  STUDY=$cut.toml
fi
if [ -n "${TASKS:-}${GRID:-}" ]; then  # a cut trains only: its [comparisons] may name arms it has not (the full
  # study file's report, over every lease's records joined, makes them)
  awk '/^\[/ { skip = ($0 ~ /^\[comparisons\]/) } !skip' "$STUDY" > "$STUDY.tmp" && mv "$STUDY.tmp" "$STUDY"
fi
STUDY_NAME=$(basename "$STUDY" .toml)
if want mujoco_study; then
  stamp "start $STUDY in the background"
  mkdir -p build-cuda/studies
  setsid nohup $DDPG study --config "$STUDY" --out "build-cuda/studies/$STUDY_NAME" --device cuda --no-figures ${JOBS:+-j $JOBS} ${MIX:+--mix-tasks} \
    > "build-cuda/studies/$STUDY_NAME.log" 2>&1 < /dev/null &
  sleep 20
  cat "build-cuda/studies/$STUDY_NAME.log"
fi

if want tests_batched; then
  stamp "tests through the exported policies against batched tests"
  for task in "--preset report --env Pendulum-v1 --set episodes=10 --set test_every=1 --set test_episodes=10" \
              "--preset cleanrl --env Hopper-v4 --set total_timesteps=6000 --set warmup_steps=1000 --set test_every=5 --set test_episodes=5"; do
    for a in exported batched; do
      /usr/bin/time -f "$a: wall %e s" $DDPG train --seeds 1-10 $task --set checkpoint_every=0 --set "test_actor=\"$a\"" \
        --device cuda --out "/tmp/t_$a" > "/tmp/t_$a.log" 2>&1
      tail -2 "/tmp/t_$a.log"
    done
    python3 - /tmp/t_batched /tmp/t_exported <<'PY'
import csv, os, sys
a, b = sys.argv[1:]
worst, rows, same_len = 0.0, 0, 0
for s in sorted(d for d in os.listdir(a) if d.startswith("seed")):
    ra = list(csv.DictReader(open(os.path.join(a, s, "eval.csv"))))
    rb = list(csv.DictReader(open(os.path.join(b, s, "eval.csv"))))
    assert len(ra) == len(rb), (s, len(ra), len(rb))
    for x, y in zip(ra, rb):
        rows += 1
        same_len += x["length"] == y["length"]
        worst = max(worst, abs(float(x["return"]) - float(y["return"])) / max(1e-9, abs(float(y["return"]))))
print(f"{a} vs {b}: {rows} test episodes, {same_len} of the same length, largest relative return difference {worst:.3g}")
PY
    rm -rf /tmp/t_batched /tmp/t_exported
  done
fi

if want wait; then
  stamp "wait for $STUDY_NAME (and a background suite), at most ${WAIT_SECONDS:-540} s"
  end=$((SECONDS + ${WAIT_SECONDS:-540}))
  # while the study trains or the background suite runs (test_bg): both are what a later collect brings back
  while [ $SECONDS -lt $end ] && { pgrep -f "ddpg study --config $STUDY" > /dev/null || bg_tests_running; }; do sleep 5; done
  pgrep -f "ddpg study --config $STUDY" > /dev/null && echo "still training" || echo "the study's process has ended"
  $DDPG study status "build-cuda/studies/$STUDY_NAME" | tail -8
  tail -c 1500 "build-cuda/studies/$STUDY_NAME.log"
  bg_tests_report
fi

if want collect; then
  stamp "collect $STUDY_NAME"
  d="build-cuda/studies/$STUDY_NAME"
  $DDPG study status "$d" | tail -12
  tail -c 3000 "$d.log"
  for f in "$d"/runs/*/seed*/episodes.csv; do echo "$f: $(($(wc -l < "$f") - 1)) episodes, $(tail -1 "$f" | cut -c1-80)"; done | head -40
  nvidia-smi --query-gpu=utilization.gpu,memory.used --format=csv
  (cd build-cuda/studies && find -H "$STUDY_NAME" "$STUDY_NAME.log" -path "*/checkpoints" -prune -o -type f \
     \( -name "*.csv" -o -name "*.json" -o -name "*.toml" -o -name "*.log" -o -name "actor.pt" -o -name "*.md" \) -print |
     tar -cJf "$OUT/${STUDY_NAME}_records.tar.xz" -T -)
  ls -la "$OUT/${STUDY_NAME}_records.tar.xz"
  bg_tests_report
fi

study() {  # name, study file
  stamp "study $1 on cuda"
  rm -rf "/tmp/$1"
  /usr/bin/time -f "study $1 wall %e s" $DDPG study --config "$2" --out "/tmp/$1" --device cuda --no-figures | tail -25
  (cd /tmp && find "$1" -name "*.csv" -o -name "*.json" -o -name "*.md" -o -name "*.toml" -o -name "*.log" |
     tar -czf "$OUT/$1.tar.gz" -T -)
  ls -la "$OUT/$1.tar.gz"
}
sweep() {  # name, study file: into build-cuda/studies/NAME, which stays while the machine is warm
  stamp "sweep $1 on cuda, at most ${SWEEP_SECONDS:-250} s"
  timeout -s TERM "${SWEEP_SECONDS:-250}" $DDPG study --config "$2" --out "build-cuda/studies/$1" --device cuda \
    --no-figures | tail -8
  (cd build-cuda/studies && find "$1" -name "*.csv" -o -name "*.json" -o -name "*.md" -o -name "*.toml" |
     tar -czf "$OUT/$1.tar.gz" -T -)
  ls -la "$OUT/$1.tar.gz"
}
want study && study study10 studies/report.toml
# report50 (about 20 min on one card) as a sweep: stopped after SWEEP_SECONDS, the next warm call resumes it
want study50 && sweep report50 studies/report50.toml
want noise50 && sweep noise50 studies/noise50.toml
want sweeps && sweep noise studies/noise.toml && sweep sensitivity studies/sensitivity.toml
stamp done
