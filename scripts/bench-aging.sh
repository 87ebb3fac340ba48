#!/usr/bin/env bash
# The aging benchmark: runs pipelines/aging.toml (MediaPipe face, refinement 2, ages 30/50/70)
# RUNS times (default 3) in a release build and prints each stage's median wall time, read
# from the run records, plus the whole run's. Usage: scripts/bench-aging.sh [RUNS] [THREADS]
set -euo pipefail
cd "$(dirname "$0")/.."
runs=${1:-3}
threads=${2:-2}
cargo build --release --quiet
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
for i in $(seq "$runs"); do
  start=$(date +%s.%N)
  ./target/release/skinage run pipelines/aging.toml --out "$out/run$i.mcap" --threads "$threads" >/dev/null
  end=$(date +%s.%N)
  ./target/release/skinage inspect "$out/run$i.mcap" --json > "$out/run$i.json"
  echo "$start $end" > "$out/run$i.time"
done
python3 - "$out" "$runs" "$threads" <<'PY'
import json, statistics, sys
out, runs, threads = sys.argv[1], int(sys.argv[2]), sys.argv[3]
stages, totals = {}, []
for i in range(1, runs + 1):
    record = json.load(open(f"{out}/run{i}.json"))
    for s in record["stages"]:
        stages.setdefault(s["name"], []).append(s["wall_s"])
    start, end = map(float, open(f"{out}/run{i}.time").read().split())
    totals.append(end - start)
print(f"aging scene, {runs} runs, {threads} threads: median wall time")
for name, times in stages.items():
    print(f"  {name:<12} {statistics.median(times):8.3f} s")
print(f"  {'whole run':<12} {statistics.median(totals):8.3f} s  (incl. writing the run file)")
PY
