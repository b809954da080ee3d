#!/usr/bin/env bash
# What regroup_tail saves: a batched group of K report-preset Pendulum runs of which K - 1 stop after
# SHORT training episodes and one trains LONG, once with regroup_tail = true and once false, alternating,
# ROUNDS times; prints each wall time. The long run's files are the same both ways (tests/group_test.py).
#   bash scripts/regroup_bench.sh [DDPG] [K] [SHORT] [LONG] [ROUNDS] [DEVICE]
set -euo pipefail
DDPG=${1:-build/ddpg}; K=${2:-8}; SHORT=${3:-2}; LONG=${4:-12}; ROUNDS=${5:-2}; DEVICE=${6:-cpu}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
for regroup in true false; do
  mkdir -p "$work/$regroup/configs"
  : > "$work/$regroup/group.toml"
  for k in $(seq 1 "$K"); do
    episodes=$SHORT; [ "$k" -eq "$K" ] && episodes=$LONG
    "$DDPG" train --seed "$k" --set episodes="$episodes" --set test_every=0 --set checkpoint_every=0 \
      --set regroup_tail="$regroup" --set device="\"$DEVICE\"" --print-config > "$work/$regroup/configs/run$k.toml"
    printf '[[run]]\ndir = "run%s"\nconfig = "configs/run%s.toml"\n' "$k" "$k" >> "$work/$regroup/group.toml"
  done
done
for round in $(seq 1 "$ROUNDS"); do
  for regroup in true false; do
    rm -rf "$work/$regroup"/run*
    t0=$(date +%s.%N)
    "$DDPG" train --group "$work/$regroup/group.toml" > "$work/$regroup.log"
    t1=$(date +%s.%N)
    echo "round $round regroup_tail=$regroup: $(awk "BEGIN { print $t1 - $t0 }") s$(grep -c '^regrouped' "$work/$regroup.log" | sed 's/^/, regroups: /')"
  done
done
