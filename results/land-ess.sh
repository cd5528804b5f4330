#!/usr/bin/env bash
# Lands finished battery-dispatch runs as data: copies each finished run folder of an
# `ess reproduce --out DIR` (one with summary.json and manifest.json and no checkpoint)
# into results/ess — config.json, summary.json, days.csv, manifest.json and, for learning
# runs, train.csv, curve.csv, curve.svg and stage.safetensors (a BRDRL run's first stage);
# never checkpoints — then rewrites results/ess/report.md and its curves with `ess report`.
# Usage: results/land-ess.sh DIR   (then review `git diff` and commit)
set -euo pipefail
src=${1:?usage: results/land-ess.sh DIR (an ess reproduce --out folder)}
root=$(cd "$(dirname "$0")/.." && pwd)
dst=$root/results/ess
ess=${ESS:-$root/target/release/ess}
[ -x "$ess" ] || { echo "no ess binary at $ess: cargo build --release -p ess (or set ESS)" >&2; exit 1; }
landed=0
for d in "$src"/*/; do
  n=$(basename "$d")
  [ -f "$d/summary.json" ] && [ -f "$d/manifest.json" ] || continue   # not finished
  [ -e "$d/checkpoint.json" ] && continue                             # finishing right now
  [ -f "$dst/$n/manifest.json" ] && cmp -s "$d/manifest.json" "$dst/$n/manifest.json" && continue
  mkdir -p "$dst/$n"
  for f in config.json summary.json days.csv manifest.json train.csv curve.csv curve.svg stage.safetensors; do
    [ -f "$d/$f" ] && cp "$d/$f" "$dst/$n/"
  done
  echo "landed $n"
  landed=$((landed + 1))
done
[ "$landed" -gt 0 ] || echo "nothing new in $src; rewriting the report of what is landed"
"$ess" report --out "$dst" > /dev/null
