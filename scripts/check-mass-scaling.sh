#!/usr/bin/env bash
# What the aging stage's mass scaling costs in accuracy: the smile on the canonical face at
# refinement 2 (as pipelines/aging.toml simulates it), explicit, with no mass scaling and with
# the aging default floor of 250 µs. Prints each run's peak bulge, peak displacement, steps and
# wall time from its run record. The unscaled run takes about 5 minutes on 2 cores.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
for floor in 0 250; do
  sed -e "s#\"faces/#\"$PWD/pipelines/faces/#; s#\"anatomy/#\"$PWD/pipelines/anatomy/#" \
      -e "s#\"expressions/#\"$PWD/pipelines/expressions/#; s#subdivision = 0#subdivision = 2#" \
      -e "s#run = \[.*#run = [\"smile\"]\nmin_step_us = $floor#; s#golden = true#golden = false#" \
      pipelines/canonical.toml > "$out/floor$floor.toml"
  ./target/release/skinage run "$out/floor$floor.toml" --out "$out/floor$floor.mcap" >/dev/null
  ./target/release/skinage inspect "$out/floor$floor.mcap" --json > "$out/floor$floor.json"
done
python3 - "$out" <<'PY'
import json, sys
for floor in (0, 250):
    stage = [s for s in json.load(open(f"{sys.argv[1]}/floor{floor}.json"))["stages"]
             if s["name"] == "expressions.smile"][0]
    c = stage["counts"]
    print(f"min_step_us={floor:>3}: peak bulge {c['max_bulge_um']} um, peak displacement "
          f"{c['max_displacement_um']} um, {c['steps']} steps, {stage['wall_s']:.1f} s, "
          f"added mass {c['added_mass_ppm'] / 1e4:.0f} %")
PY
