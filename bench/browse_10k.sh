#!/usr/bin/env bash
# The DICOM browser on a folder of 10,000 files (20 series of 500 slices), warm file cache: what
# the viewer does when a folder is opened in its browser (headers read and grouped, stacking
# checked, each series' middle image decoded). Usage: bench/browse_10k.sh [PYTHON]
# PYTHON has pydicom and numpy (default: ~/.cache/medxr/corpus-venv/bin/python).
set -euo pipefail
cd "$(dirname "$0")/.."
python=${1:-$HOME/.cache/medxr/corpus-venv/bin/python}
folder=${TMPDIR:-/tmp}/medxr-browse-10k
if [ "$(ls "$folder" 2>/dev/null | wc -l)" != 10000 ]; then
    rm -rf "$folder"
    "$python" bench/many_dicom_files.py "$folder"
fi
# The dev profile optimises medxr's crates, as the other benchmarks use it.
cargo build --locked --bin medxr >&2
echo "machine: $(nproc) cores"
"${CARGO_TARGET_DIR:-target}/debug/medxr" bench browse "$folder" --runs 5
