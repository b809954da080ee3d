#!/usr/bin/env bash
# How a study's batched groups share one GPU. The groups of STUDY (default studies/mujoco.toml: CleanRL's
# six tasks, cleanrl preset, 10 seeds each), each run cut to STEPS env steps of which WARMUP random, one
# test episode at the end, no checkpoints, trained six ways one after another:
#   one group alone                 the first group (mujoco.toml: HalfCheetah) by itself
#   two groups, one process         the first and last (mujoco.toml: HalfCheetah, Pusher), each its own thread
#                                   and stream; the rows name them
#   two groups, two processes       the same two, each in its own process (the card time-slices them)
#   all groups, one process         ddpg study's way (each group its own thread and stream)
#   all groups, a process each      the way ddpg study trained them before
#   tasks mixed, one process        ddpg study --mix-tasks (mujoco.toml: HalfCheetah and Walker2d as one group
#                                   of 20, the others as they are)
# Prints a markdown table: env steps over all runs, wall seconds (setup, captures and run ends
# included), env steps/s, and each way's rate against the group alone.
#   bash scripts/groups_bench.sh [DDPG] [STEPS] [WARMUP] [DEVICE] [STUDY]
set -euo pipefail
DDPG=$(realpath "${1:-build/ddpg}"); STEPS=${2:-20000}; WARMUP=${3:-5000}; DEVICE=${4:-cuda}
STUDY=${5:-studies/mujoco.toml}
cd "$(dirname "$0")/.."
where=(--device "$DEVICE"); [ "$DEVICE" = cpu ] && where+=(--batched)  # on the CPU too, as batched groups
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
# The study with the bench's budget: every [set] key the cut changes, replaced or added.
awk -v steps="$STEPS" -v warmup="$WARMUP" '
  /^\[set\]/ { print; print "total_timesteps = " steps; print "warmup_steps = " warmup; print "test_every = 0";
               print "test_episodes = 1"; print "keep_best = false"; print "checkpoint_every = 0"; inset = 1; next }
  /^\[/ { inset = 0 }
  inset && /^(total_timesteps|warmup_steps|test_every|test_episodes|keep_best|checkpoint_every) *=/ { next }
  { print }' "$STUDY" > "$work/study.toml"
# The group files, as ddpg study plans them (--dry-run: written, nothing trained).
"$DDPG" study --config "$work/study.toml" --out "$work/plan" "${where[@]}" --dry-run > "$work/plan.log" 2>&1 ||
  { echo "groups_bench: ddpg study --dry-run failed:"; tail -5 "$work/plan.log"; exit 1; }
mapfile -t groups < <(ls "$work/plan/groups"/*.toml | sort)
runs_of() { grep -c '^\[\[run\]\]' "$1"; }
fresh() { rm -rf "$work/plan/runs"; }
total_runs() { local n=0; for g in "$@"; do n=$((n + $(runs_of "$g"))); done; echo "$n"; }
# awk, not bc: the lease of 2026-12-24 (19:53 UTC, H200) printed this table's header and no row, its error lost;
# a missing bc on the GPU machine's image is the likely cause (not confirmed there), and awk is there.
calc() { awk "BEGIN { printf \"%.6f\", $1 }"; }
alone=0
row() {  # name, seconds, runs
  local steps=$(( $3 * STEPS )) rate
  # timed's own exit leaves only its $(...): stop here, on stdout too, so the table's file says why.
  if [ -z "$2" ]; then
    echo "groups_bench: '$1' did not run: see the lines before on stderr"; echo "groups_bench: '$1' did not run" >&2; exit 1
  fi
  rate=$(calc "$steps / $2")
  [ "$alone" = 0 ] && alone=$rate
  printf '| %s | %d | %.1f | %.0f | %.2fx |\n' "$1" "$steps" "$2" "$rate" "$(calc "$rate / $alone")"
}
timed() {  # then the command; prints its wall seconds
  local t0 t1
  t0=$(date +%s.%N)
  "$@" > "$work/last.log" 2>&1 || { echo "groups_bench: failed: $*" >&2; tail -5 "$work/last.log" >&2; exit 1; }
  t1=$(date +%s.%N)
  calc "$t1 - $t0"
}
apart() {  # each group file in its own process, all at once
  local pids=()
  for g in "$@"; do "$DDPG" train --group "$g" > "$work/apart-$(basename "$g").log" 2>&1 & pids+=($!); done
  for p in "${pids[@]}"; do wait "$p"; done
}
first=${groups[0]}; last=${groups[-1]}
pair="$(basename "$first" .toml | sed 's/^group[0-9]*_//'), $(basename "$last" .toml | sed 's/^group[0-9]*_//')"
echo "| way | env steps | wall s | env steps/s | against one group |"
echo "| --- | --- | --- | --- | --- |"
fresh; row "one group alone ($(basename "$first" .toml))" "$(timed "$DDPG" train --group "$first")" "$(total_runs "$first")"
fresh; row "two groups ($pair), one process" "$(timed "$DDPG" train --group "$first" --group "$last")" "$(total_runs "$first" "$last")"
fresh; row "two groups ($pair), two processes" "$(timed apart "$first" "$last")" "$(total_runs "$first" "$last")"
args=(); for g in "${groups[@]}"; do args+=(--group "$g"); done
fresh; row "all ${#groups[@]} groups, one process" "$(timed "$DDPG" train "${args[@]}")" "$(total_runs "${groups[@]}")"
fresh; row "all ${#groups[@]} groups, a process each" "$(timed apart "${groups[@]}")" "$(total_runs "${groups[@]}")"
rm -rf "$work/mixed"
row "tasks mixed, one process (--mix-tasks)" \
  "$(timed "$DDPG" study --config "$work/study.toml" --out "$work/mixed" "${where[@]}" --mix-tasks --no-figures)" \
  "$(total_runs "${groups[@]}")"
echo
grep -h "^start" "$work/last.log" | sed 's/^/mixed: /' || true
