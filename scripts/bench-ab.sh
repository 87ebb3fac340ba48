#!/usr/bin/env bash
# A/B of two builds of a criterion bench on this noisy shared machine: runs the two binaries in
# turn, ROUNDS times over, on the same benchmark ids, and prints each run's throughput and, per
# id, the median of A, the median of B and the median of the per-round ratios B/A. Interleaving
# puts both builds under the same background load round by round; the median of ratios is what
# to quote (the spread of a single binary here reaches 1.7× between runs minutes apart).
#
#   cargo bench --bench membrane --no-run    # prints "Executable ... (target/release/deps/membrane-…)"
#   cp target/release/deps/membrane-<hash> /tmp/bench_a    # then change the code, build, copy to /tmp/bench_b
#   scripts/bench-ab.sh /tmp/bench_a /tmp/bench_b 'explicit_step/[12]_threads/100352$' 5
#
# Not part of CI (benchmarks are measured, never asserted).
set -euo pipefail
a=${1:?usage: bench-ab.sh BENCH_A BENCH_B [FILTER] [ROUNDS]}
b=${2:?usage: bench-ab.sh BENCH_A BENCH_B [FILTER] [ROUNDS]}
filter=${3:-'explicit_step/[12]_threads/100352$'}
rounds=${4:-5}
log=$(mktemp)
trap 'rm -f "$log"' EXIT
for round in $(seq 1 "$rounds"); do
  for side in A B; do
    bin=$a; [ "$side" = B ] && bin=$b
    "$bin" --bench --warm-up-time 1 --measurement-time 3 "$filter" 2>&1 \
      | awk -v side="$side" -v round="$round" '
          /^[a-z_]+\/[^ ]+/ { id = $1 }
          /thrpt:/ && id != "" { print side, round, id, $4, $5; id = "" }' \
      | tee -a "$log"
  done
done
python3 - "$log" <<'PY'
import statistics, sys
scale = {"Kelem/s": 1e3, "Melem/s": 1e6, "Gelem/s": 1e9}
runs = {}
for line in open(sys.argv[1]):
    side, rnd, bench_id, value, unit = line.split()
    runs.setdefault(bench_id, {}).setdefault(side, {})[int(rnd)] = float(value) * scale[unit]
print("\n| benchmark | A median | B median | B/A median of rounds | B/A range |")
print("|---|---:|---:|---:|---:|")
for bench_id, sides in runs.items():
    a, b = sides.get("A", {}), sides.get("B", {})
    ratios = [b[r] / a[r] for r in a if r in b]
    if not ratios:
        continue
    print(f"| {bench_id} | {statistics.median(a.values()):.3e} | {statistics.median(b.values()):.3e} "
          f"| {statistics.median(ratios):.3f} | {min(ratios):.3f}–{max(ratios):.3f} |")
PY
