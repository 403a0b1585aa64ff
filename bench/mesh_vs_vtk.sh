#!/usr/bin/env bash
# Isosurface benchmark: medxr's marching cubes against VTK's vtkFlyingEdges3D on the same volume
# and iso value, same machine, same run (VTK in a venv outside the repository).
# Usage: bench/mesh_vs_vtk.sh [VOLUME] [ISO]   (default: ../shared/data/ct-chest-nrrd/lung1_image.nrrd 300)
set -euo pipefail
cd "$(dirname "$0")/.."
data="${1:-../shared/data/ct-chest-nrrd/lung1_image.nrrd}"
iso="${2:-300}"
venv="${MEDXR_BENCH_VENV:-$HOME/.cache/medxr/bench-venv}"
if [ ! -x "$venv/bin/python" ] || ! "$venv/bin/python" -c "import vtk" 2>/dev/null; then
    python3 -m venv "$venv"
    "$venv/bin/pip" install -q vtk
fi
cargo build --locked --bin medxr >&2
medxr=$("${CARGO_TARGET_DIR:-target}/debug/medxr" bench mesh "$data" --iso "$iso" --runs 5 | tail -1)
surfaces="$(mktemp -d)"
vtk=$("$venv/bin/python" bench/vtk_flying_edges.py "$data" "$iso" 5 "$surfaces/vtk.stl")
echo "medxr $medxr"
echo "VTK   $vtk"
python3 -c "m, v = '$medxr'.split(), '$vtk'.split(); print(f'triangles {int(m[3])} vs {int(v[3])} ({100 * (int(m[3]) / int(v[3]) - 1):+.2f}%), time ratio VTK/medxr {float(v[1]) / float(m[1]):.2f}')"
"${CARGO_TARGET_DIR:-target}/debug/medxr" mesh "$data" --iso "$iso" --out "$surfaces/medxr.stl" > /dev/null
echo "distance between the two surfaces:"
"${CARGO_TARGET_DIR:-target}/debug/medxr" compare "$surfaces/medxr.stl" "$surfaces/vtk.stl"
