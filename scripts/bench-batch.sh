#!/usr/bin/env bash
# The batch benchmark: 20 synthetic faces (seed 7) aged to 30/50/70 on the canonical topology
# (the aging repertoire, no render), with --jobs 1 and --jobs 2; prints both wall times, their
# ratio, and whether the two manifests hold the same hashes.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
./target/release/skinage synth-faces --count 20 --seed 7 --out "$out/faces" >/dev/null
p=$PWD/pipelines
cat > "$out/batch.toml" <<TOML
[scene]
name = "batch"
[face]
mesh = "$p/faces/mediapipe/canonical_face_model.obj"
unit = "cm"
landmarks = "$p/faces/mediapipe/landmarks.toml"
[anatomy]
atlas = "$p/anatomy/atlas.toml"
[aging]
library = "$p/expressions/library.toml"
trends = "$p/aging/trends.toml"
target_ages = [30, 50, 70]
repertoire = [
    { expression = "smile", per_day = 40, hold_s = 1.5 },
    { expression = "raise_brows", per_day = 30, hold_s = 0.8 },
    { expression = "frown", per_day = 20, hold_s = 2.0 },
    { expression = "squint", per_day = 20, hold_s = 2.0 },
]
TOML
for jobs in 1 2; do
  start=$(date +%s.%N)
  ./target/release/skinage batch "$out/batch.toml" --faces "$out/faces" --out "$out/jobs$jobs" --jobs "$jobs" >/dev/null 2>&1
  end=$(date +%s.%N)
  echo "$start $end" > "$out/jobs$jobs.time"
done
python3 - "$out" <<'PY'
import json, sys
out = sys.argv[1]
times = {}
for jobs in (1, 2):
    start, end = map(float, open(f"{out}/jobs{jobs}.time").read().split())
    times[jobs] = end - start
hashes = [[(f["face"], [(s["stage"], s["output"]) for s in f["stages"]])
           for f in json.load(open(f"{out}/jobs{jobs}/manifest.json"))["faces"]] for jobs in (1, 2)]
print(f"20 faces, ages 30/50/70: --jobs 1 {times[1]:.1f} s, --jobs 2 {times[2]:.1f} s, "
      f"speed-up {times[1] / times[2]:.2f}x, same hashes: {hashes[0] == hashes[1]}")
PY
