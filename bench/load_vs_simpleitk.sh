#!/usr/bin/env bash
# Load-time benchmark: medxr against SimpleITK's ImageSeriesReader on the same data, same machine,
# same run. SimpleITK is installed in a venv outside the repository (the project never depends on it).
# Usage: bench/load_vs_simpleitk.sh [PATH]   (default: ../shared/data/dicom-cbct-catphan)
set -euo pipefail
cd "$(dirname "$0")/.."
data="${1:-../shared/data/dicom-cbct-catphan}"
venv="${MEDXR_BENCH_VENV:-$HOME/.cache/medxr/bench-venv}"
if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv"
    "$venv/bin/pip" install -q SimpleITK
fi
# The dev profile is what scripts/run.sh runs; its loading crates are built at opt-level 3.
cargo build --locked --bin medxr >&2
medxr_s=$("${CARGO_TARGET_DIR:-target}/debug/medxr" bench load "$data" --runs 5 | awk '/load_seconds_median/ {print $2}')
sitk_s=$("$venv/bin/python" bench/simpleitk_load.py "$data" 5)
echo "medxr     load_seconds_median $medxr_s"
echo "SimpleITK load_seconds_median $sitk_s"
python3 -c "print(f'speed-up {float($sitk_s) / float($medxr_s):.2f}x')"
