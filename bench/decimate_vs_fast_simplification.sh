#!/usr/bin/env bash
# medxr's quadric decimation against fast-simplification on the same surface, same run:
#   bench/decimate_vs_fast_simplification.sh [VOLUME] [ISO] [RATIO] [RUNS]
# Needs a venv with fast-simplification and vtk (MEDXR_BENCH_VENV, default /tmp/venv).
set -euo pipefail
cd "$(dirname "$0")/.."
volume="${1:-../shared/data/ct-chest-nrrd/lung1_image.nrrd}"
iso="${2:-300}"
ratio="${3:-0.1}"
runs="${4:-3}"
venv="${MEDXR_BENCH_VENV:-/tmp/venv}"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/medxr/target}"
cargo build -q
medxr="$CARGO_TARGET_DIR/debug/medxr"
surface="$(mktemp -d)/surface.ply"
"$medxr" mesh "$volume" --iso "$iso" --out "$surface" > /dev/null
ours=$("$medxr" bench mesh "$volume" --iso "$iso" --runs "$runs" --decimate "$ratio" | grep decimate_seconds_median)
peer_surface="$(dirname "$surface")/peer.ply"
theirs=$("$venv/bin/python" bench/fast_simplification_decimate.py "$surface" "$ratio" "$runs" "$peer_surface")
echo "medxr: $ours"
echo "peer:  $theirs"
echo "peer's surface against the full one: $("$medxr" compare "$surface" "$peer_surface" | head -1)"
a=$(echo "$ours" | awk '{print $2}')
b=$(echo "$theirs" | awk '{print $2}')
echo "medxr / fast-simplification time: $(awk -v a="$a" -v b="$b" 'BEGIN { printf "%.2f", a / b }')"
