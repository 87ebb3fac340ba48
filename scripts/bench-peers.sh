#!/usr/bin/env bash
# The membrane step against its peers, on this machine, in one session: skinage's criterion
# benchmark (1 and 2 threads) and the peers of shared/peers/ that need nothing from outside the
# package registries — the C reference (AoS scalar and SoA + AVX-512, f64) and NumPy (f64) —
# at about 1k, 10k and 100k triangles. Prints triangle-steps per second and ratios to the peers.
# Not part of CI (benchmarks are measured, never asserted).
set -euo pipefail
cd "$(dirname "$0")/.."
peers=${PEERS:-../shared/peers}
work=target/peers
rm -rf "$work" && mkdir -p "$work" && cp -r "$peers"/. "$work"/
( cd "$work/limit" \
  && gcc -O3 -march=native -DREAL=double -o ref_f64 ref_membrane.c -lm \
  && gcc -O3 -march=native -mprefer-vector-width=512 -fopenmp-simd -DSOA -DREAL=double -o soa_f64 ref_membrane.c -lm )
[ -x .venv/bin/python ] || python3 -m venv .venv
.venv/bin/python -m pip install --quiet --disable-pip-version-check numpy
log=target/peers/results.txt
: > "$log"
for n in 1000 10000 100000; do
  taskset -c 1 "$work/limit/ref_f64" $n | grep RESULT | tee -a "$log"
  taskset -c 1 "$work/limit/soa_f64" $n | grep RESULT | tee -a "$log"
  ( cd "$work" && taskset -c 1 ../../.venv/bin/python numpy_membrane.py --tris $n --dtype f64 ) | grep RESULT | tee -a "$log"
done
cargo bench --bench membrane 2>&1 | tee target/peers/skinage.txt | grep -E "explicit_step/|thrpt"
python3 - "$log" target/peers/skinage.txt <<'PY'
import re, sys
peers = {}
for line in open(sys.argv[1]):
    m = re.search(r"RESULT (\S+) triangles=(\d+) .*tri_steps_per_s=(\S+)", line)
    if m:
        peers[(m.group(1), int(m.group(2)))] = float(m.group(3))
ours = {}
name = None
for line in open(sys.argv[2]):
    m = re.search(r"explicit_step/(\d)_threads/(\d+)", line)
    if m:
        name = (int(m.group(1)), int(m.group(2)))
    m = re.search(r"thrpt:\s+\[\S+ \S+ (\S+) (\S)elem/s", line)
    if m and name:
        scale = {"K": 1e3, "M": 1e6, "G": 1e9}[m.group(2)]
        ours[name] = float(m.group(1)) * scale
        name = None
print("\n| triangles | skinage 1 thr | skinage 2 thr | C AoS f64 | C SoA f64 | NumPy f64 | 1 thr / C AoS | 2 thr / C AoS | 1 thr / NumPy |")
print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
for t in sorted({k[1] for k in ours}):
    near = lambda tag: next((v for (p, n), v in peers.items() if p.startswith(tag) and abs(n - t) / t < 0.1), float("nan"))
    c, s, npy = near("c-ref-f64"), near("c-soa-f64"), near("numpy-f64")
    one, two = ours.get((1, t), float("nan")), ours.get((2, t), float("nan"))
    print(f"| {t} | {one:.2e} | {two:.2e} | {c:.2e} | {s:.2e} | {npy:.2e} | {one / c:.2f} | {two / c:.2f} | {one / npy:.1f} |")
PY
