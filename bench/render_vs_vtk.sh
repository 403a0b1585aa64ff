#!/usr/bin/env bash
# Volume-rendering benchmark: medxr's ray marcher against VTK's vtkGPUVolumeRayCastMapper on the
# same CPU (VTK offscreen through Mesa's OSMesa, medxr on lavapipe or whatever adapter Vulkan
# finds), same volume, image size, view, ray step and transfer function, in the same run. VTK is
# installed in a venv outside the repository (the project never depends on it).
# Usage: bench/render_vs_vtk.sh [VOLUME] [SIZE] [FRAMES]
#        (default: ../shared/data/ct-chest-nrrd/lung1_image.nrrd 1024 3)
set -euo pipefail
cd "$(dirname "$0")/.."
data="${1:-../shared/data/ct-chest-nrrd/lung1_image.nrrd}"
size="${2:-1024}"
frames="${3:-3}"
venv="${MEDXR_BENCH_VENV:-$HOME/.cache/medxr/bench-venv}"
if ! dpkg -s libosmesa6 >/dev/null 2>&1; then
    apt-get install -y -qq libosmesa6 >&2
fi
if [ ! -x "$venv/bin/python" ] || ! "$venv/bin/python" -c "import vtk" 2>/dev/null; then
    python3 -m venv "$venv"
    "$venv/bin/pip" install -q vtk
fi
export WGPU_BACKEND="${WGPU_BACKEND:-vulkan}" XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$(mktemp -d)}"
cargo build --locked --bin medxr >&2
medxr=$("${CARGO_TARGET_DIR:-target}/debug/medxr" bench render "$data" --size "$size" --frames "$frames" --vtk-comparison)
step=$(awk '/step_mm/ {print $2}' <<<"$medxr")
vtk=$(VTK_DEFAULT_OPENGL_WINDOW=vtkOSOpenGLRenderWindow "$venv/bin/python" bench/vtk_render.py "$data" "$size" "$step" "$frames")
echo "$medxr" | sed 's/^/medxr /'
echo "$vtk" | sed 's/^/VTK   /'
for mode in mip dvr; do
    m=$(awk "/fps_$mode/ {print \$2}" <<<"$medxr")
    v=$(awk "/fps_$mode/ {print \$2}" <<<"$vtk")
    python3 -c "print(f'$mode: medxr {float($m):.3f} fps, VTK {float($v):.3f} fps, ratio {float($m) / float($v):.2f}x')"
done
