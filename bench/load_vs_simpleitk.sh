#!/usr/bin/env bash
# Load time and peak memory: medxr against SimpleITK (ReadImage, ImageSeriesReader for a DICOM
# folder) on the same files, same machine, same run. SimpleITK is installed in a venv outside the
# repository (the project never depends on it).
# Usage: bench/load_vs_simpleitk.sh [PATH]
#   no PATH: every format of issue 21's table: the chest CT (gzip NRRD), that CT stacked to
#   512x512x480 as raw NRRD, .nii, .nii.gz and .mha (written by SimpleITK into a scratch folder),
#   and the catphan DICOM series.
set -euo pipefail
cd "$(dirname "$0")/.."
data=../shared/data
venv="${MEDXR_BENCH_VENV:-$HOME/.cache/medxr/bench-venv}"
runs="${MEDXR_BENCH_RUNS:-5}"
if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv"
    "$venv/bin/pip" install -q SimpleITK
fi
# The dev profile is what scripts/run.sh runs; its loading crates are built at opt-level 3.
cargo build --locked --bin medxr >&2
medxr="${CARGO_TARGET_DIR:-target}/debug/medxr"

if [ $# -gt 0 ]; then
    files=("$@")
else
    scratch="${TMPDIR:-/tmp}/medxr-load-bench"
    if [ ! -f "$scratch/mha/stacked.mha" ]; then
        "$venv/bin/python" bench/stack_volume.py "$data/ct-chest-nrrd/lung1_image.nrrd" "$scratch" >&2
    fi
    files=(
        "$data/ct-chest-nrrd/lung1_image.nrrd"
        "$scratch/raw-nrrd/stacked.nrrd"
        "$scratch/nii/stacked.nii"
        "$scratch/nii-gz/stacked.nii.gz"
        "$scratch/mha/stacked.mha"
        "$data/dicom-cbct-catphan"
    )
fi

echo "| file | medxr s | SimpleITK s | medxr / SimpleITK | medxr peak MB | SimpleITK peak MB | voxels MB |"
echo "| --- | ---: | ---: | ---: | ---: | ---: | ---: |"
for f in "${files[@]}"; do
    # Each reader in its own process, medxr first then SimpleITK, both warm in the page cache.
    line=$("$medxr" bench load "$f" --runs "$runs" | grep load_seconds_median)
    medxr_s=$(awk '{print $2}' <<<"$line")
    medxr_mb=$(awk '{print $4}' <<<"$line")
    voxel_mb=$(awk '{print $6}' <<<"$line")
    read -r sitk_s sitk_mb < <("$venv/bin/python" bench/simpleitk_load.py "$f" "$runs" 2>/dev/null)
    ratio=$(python3 -c "print(f'{$medxr_s / $sitk_s:.2f}')")
    echo "| ${f#"$data/"} | $medxr_s | $sitk_s | $ratio | $medxr_mb | $sitk_mb | $voxel_mb |"
done
