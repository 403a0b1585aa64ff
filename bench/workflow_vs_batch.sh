#!/usr/bin/env bash
# Cohort throughput: the Snakemake workflow (local profile, all cores) against `medxr batch` on
# the same cohort, in the same run, at each size (cases: the shared chest CT's tumour label map,
# once per case folder, marching cubes and metrics). Snakemake comes from a venv outside the
# repository (MEDXR_SNAKEMAKE, or the one scripts/test.sh makes).
# Usage: bench/workflow_vs_batch.sh [CASES ...]   (default: 10 100)
set -euo pipefail
cd "$(dirname "$0")/.."
snakemake="${MEDXR_SNAKEMAKE:-$HOME/.cache/medxr/snakemake-venv/bin/snakemake}"
labels=../shared/data/ct-chest-nrrd/lung1_label.nrrd
cargo build --locked --bin medxr >&2
medxr="$(realpath "${CARGO_TARGET_DIR:-target}/debug/medxr")"
scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT
echo "| cases | medxr batch s | cases/h | workflow s | cases/h | workflow / batch |"
echo "| ---: | ---: | ---: | ---: | ---: | ---: |"
for n in "${@:-10 100}"; do
    for size in $n; do
        cohort="$scratch/cohort-$size"
        for i in $(seq -w 1 "$size"); do
            mkdir -p "$cohort/case_$i"
            ln -s "$(realpath "$labels")" "$cohort/case_$i/lung1_label.nrrd"
        done
        start=$(date +%s.%N)
        "$medxr" batch "$cohort" --pipeline mc --out "$scratch/batch-$size" >/dev/null
        middle=$(date +%s.%N)
        "$snakemake" --snakefile workflows/cohort/Snakefile --profile workflows/cohort/profiles/local \
            --directory "$scratch/work-$size" --quiet all \
            --config cohort="$cohort" out="$scratch/flow-$size" medxr="$medxr" pipeline=mc >/dev/null 2>&1
        end=$(date +%s.%N)
        python3 -c "
b, w, n = $middle - $start, $end - $middle, $size
print(f'| {n} | {b:.1f} | {n / b * 3600:.0f} | {w:.1f} | {n / w * 3600:.0f} | {w / b:.1f}x |')"
    done
done
