#!/usr/bin/env bash
# The rehearsal files medxr writes, checked by their own readers: a planned path's markups line
# against 3D Slicer's markups schema v1.0.3, an implant's ITK transform read by SimpleITK. The
# peers live in a venv outside the repository (the project never depends on them).
# Usage: bench/slicer_formats.sh [SCHEMA.json]  (default: fetched from Slicer's repository)
set -euo pipefail
cd "$(dirname "$0")/.."
venv="${MEDXR_BENCH_VENV:-$HOME/.cache/medxr/bench-venv}"
if ! "$venv/bin/python" -c "import SimpleITK, jsonschema, numpy" 2>/dev/null; then
    python3 -m venv "$venv"
    "$venv/bin/pip" install -q SimpleITK jsonschema numpy
fi
cargo build --locked --bin medxr >&2
medxr="${CARGO_TARGET_DIR:-target}/debug/medxr"
scratch="$(mktemp -d)"
trap 'rm -rf "$scratch"' EXIT
schema="${1:-$scratch/markups-schema-v1.0.3.json}"
if [ $# -eq 0 ]; then
    curl -fsSL -o "$schema" https://raw.githubusercontent.com/Slicer/Slicer/main/Modules/Loadable/Markups/Resources/Schema/markups-schema-v1.0.3.json
fi
"$medxr" plan-path --entry -80,-97,45 --target -80,0,40 --out-markups "$scratch/path.mrk.json" >/dev/null
"$medxr" implant place --model assets/models/screw-4.5x40.stl --tip 0,51,17.5 --toward 10,100,20 \
    --out-tfm "$scratch/screw.tfm" --out-pose "$scratch/screw.json" >/dev/null
"$venv/bin/python" bench/slicer_formats.py "$schema" "$scratch/path.mrk.json" "$scratch/screw.tfm" "$scratch/screw.json"
