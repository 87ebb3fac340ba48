#!/usr/bin/env bash
# What [outputs] saves: in one invocation, on the same build and machine, runs
#   pipelines/brow-raise.toml      (a brow raise's expressive wrinkles only)
#   pipelines/default.toml         (the whole default scene, which simulates the same brow raise)
#   pipelines/forehead-at-50.toml  (permanent wrinkles at 50 only: the life from 20 to 50)
# and prints each run's wall time, the brow raise's seconds in both, the triangles simulated
# against the face's, and the life's bands and cycles in both. Also checks that the brow raise
# of the selective scene has the output hash of the default scene's, and the forehead scene's
# permanent wrinkles at 40 those of the default scene's.
# Usage: scripts/bench-selective.sh [THREADS]
#   SKINAGE=path/to/skinage runs that build instead (an older one, for before/after in turn);
#   by default it builds this tree's release binary.
set -euo pipefail
cd "$(dirname "$0")/.."
threads=${1:-2}
if [ -z "${SKINAGE:-}" ]; then
  cargo build --release --quiet
  SKINAGE=./target/release/skinage
fi
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
for scene in brow-raise default forehead-at-50; do
  start=$(date +%s.%N)
  "$SKINAGE" run "pipelines/$scene.toml" --out "$out/$scene.mcap" --threads "$threads" >/dev/null
  end=$(date +%s.%N)
  "$SKINAGE" inspect "$out/$scene.mcap" --json > "$out/$scene.json"
  echo "$start $end" > "$out/$scene.time"
done
python3 - "$out" "$threads" <<'PY'
import json, sys
out, threads = sys.argv[1], sys.argv[2]
runs = {}
for scene in ["brow-raise", "default", "forehead-at-50"]:
    record = json.load(open(f"{out}/{scene}.json"))
    start, end = map(float, open(f"{out}/{scene}.time").read().split())
    runs[scene] = ({s["name"]: s for s in record["stages"]}, end - start)
print(f"selective runs, {threads} threads, one invocation (wall time incl. writing the run file)")
for scene, (_, seconds) in runs.items():
    print(f"  {scene:<16} {seconds:8.1f} s")
brow, default = runs["brow-raise"][0], runs["default"][0]
face = brow["face"]["counts"]["triangles"]
for scene, stages in [("brow-raise", brow), ("default", default)]:
    s = stages["expressions.raise_brows"]
    print(f"  raise_brows in {scene:<14} {s['wall_s']:8.1f} s, "
          f"{s['counts']['triangles_simulated']} of {face} triangles simulated")
same = brow["expressions.raise_brows"]["output"] == default["expressions.raise_brows"]["output"]
print(f"  raise_brows output hash the same in both: {same}")
forehead = runs["forehead-at-50"][0]
for scene, stages in [("forehead-at-50", forehead), ("default", default)]:
    life = stages["plasticity"]
    print(f"  life in {scene:<16} {life['wall_s']:8.1f} s, {life['counts']['bands']} bands, "
          f"{life['counts']['cycles_simulated']} cycles simulated")
age40 = forehead["plasticity.age40"]["output"] == default["plasticity.age40"]["output"]
print(f"  plasticity.age40 output hash the same in both: {age40}")
if not (same and age40):
    sys.exit(1)
PY
