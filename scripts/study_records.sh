#!/usr/bin/env bash
# A study's records: what `ddpg study report` reads and what `ddpg study` needs to count a run as finished
# (study.toml, and each run's config.toml, summary.json, eval.csv, episodes.csv and probe.csv where the run
# probed its critic), without the policies and
# checkpoints (about 16 KB a run instead of 2 MB). Kept beside a study's tables (docs/study/NAME/records.tar.xz),
# they let anyone recompute the statistics, and let another machine extend the study to more seeds or arms
# without training again the runs that finished (restore, then `ddpg study --config ... --out DIR`).
#   bash scripts/study_records.sh save STUDY_DIR FILE.tar.xz
#   bash scripts/study_records.sh restore FILE.tar.xz STUDY_DIR
set -euo pipefail
usage() { echo "usage: study_records.sh save STUDY_DIR FILE.tar.xz | restore FILE.tar.xz STUDY_DIR" >&2; exit 2; }
[ $# -eq 3 ] || usage
case "$1" in
  save)
    [ -f "$2/study.toml" ] || { echo "study_records.sh: $2 is not a study directory (no study.toml)" >&2; exit 2; }
    list=$(mktemp)
    trap 'rm -f "$list"' EXIT
    # Only finished runs: a run without summary.json would be restored as one that never started.
    (cd "$2" && echo study.toml &&
       find runs -name summary.json | sort | while read -r s; do
         d=$(dirname "$s")
         for f in config.toml summary.json eval.csv episodes.csv probe.csv; do if [ -f "$d/$f" ]; then echo "$d/$f"; fi; done
       done) > "$list"
    tar -C "$2" -cJf "$3" --owner=0 --group=0 --sort=name -T "$list"
    echo "study_records.sh: $(grep -c summary.json "$list") finished runs of $2 in $3 ($(du -h "$3" | cut -f1))"
    ;;
  restore)
    [ -f "$2" ] || { echo "study_records.sh: no such file: $2" >&2; exit 2; }
    listing=$(tar -tJf "$2")
    # A run already in STUDY_DIR is never overwritten by its record.
    while read -r f; do
      [ -e "$3/$f" ] && { echo "study_records.sh: $3 already holds $f; restore into an empty directory" >&2; exit 2; }
    done <<< "$listing"
    mkdir -p "$3"
    tar -C "$3" -xJf "$2" --keep-old-files
    echo "study_records.sh: $(grep -c summary.json <<< "$listing") finished runs restored into $3"
    ;;
  *) usage ;;
esac
