#!/usr/bin/env bash
# GPU figures from a real card, for the README's GPU table.
#
#   bench/gpu.sh --prepare      here, once: build the release medxr, strip and compress it, and put
#                               it with the Vulkan loader packages and the chest CT in .gpu-kit/
#                               (ignored by git; the device tool carries it: carry [".gpu-kit"]).
#   bench/gpu.sh                on the GPU machine, from the repository root with .gpu-kit/ carried:
#                               unpacks the kit, stops unless wgpu picked an NVIDIA adapter, runs
#                               the benchmarks (about five minutes on an H100) and writes the
#                               figures to $OUT/gpu-figures.txt (or ./gpu-figures.txt).
#   bench/gpu.sh --dry-run      the same steps on this machine's adapter (lavapipe) at small sizes,
#                               with the test build's binary (MEDXR_BIN, default
#                               $CARGO_TARGET_DIR/debug/medxr); CI runs it and checks the figures'
#                               shape, not their values.
set -euo pipefail
cd "$(dirname "$0")/.."
kit=.gpu-kit
mode=gpu
case "${1:-}" in
    --prepare) mode=prepare ;;
    --dry-run) mode=dry ;;
    "") ;;
    *) echo "usage: bench/gpu.sh [--prepare | --dry-run]" >&2; exit 2 ;;
esac

if [ "$mode" = prepare ]; then
    target="${CARGO_TARGET_DIR:-target}"
    mkdir -p "$kit/debs"
    cargo build --release --locked
    strip -o "$kit/medxr" "$target/release/medxr"
    gzip -9f "$kit/medxr"
    cp ../shared/data/ct-chest-nrrd/lung1_image.nrrd "$kit/ct.nrrd"
    # The loader is all the binary needs that a bare machine may lack: the NVIDIA driver brings
    # its own Vulkan ICD. Everything else it links is in every Debian-like base system.
    o='-oAPT::Architecture=amd64 -oAPT::Architectures=amd64 -oDir::State::Lists=/tmp/amd64'
    mkdir -p /tmp/amd64/partial
    # shellcheck disable=SC2086
    apt-get $o update -qq
    # shellcheck disable=SC2086
    (cd "$kit/debs" && apt-get $o download libvulkan1)
    echo "linked libraries (all but the loader must be on the GPU machine already):"
    ldd "$target/release/medxr" | sed 's/^/  /'
    du -sh "$kit"
    exit 0
fi

if [ "$mode" = gpu ]; then
    [ -f "$kit/medxr.gz" ] || { echo "bench/gpu.sh: $kit/medxr.gz is missing; run bench/gpu.sh --prepare here first" >&2; exit 1; }
    if ! ldconfig -p | grep -q libvulkan.so.1; then
        for f in "$kit"/debs/*.deb; do dpkg -x "$f" /; done
        ldconfig
    fi
    bin_dir=$(mktemp -d)
    gzip -dc "$kit/medxr.gz" >"$bin_dir/medxr"
    chmod +x "$bin_dir/medxr"
    medxr="$bin_dir/medxr"
    ct="$kit/ct.nrrd"
    nvidia_icd=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
    if [ -z "${VK_DRIVER_FILES:-}" ] && [ -f "$nvidia_icd" ]; then export VK_DRIVER_FILES="$nvidia_icd"; fi
    big_grid=512x512x512 screen=1024 eye=2064x2208 drr_pixels=512 frames=20 runs=3
else
    medxr="${MEDXR_BIN:-${CARGO_TARGET_DIR:-target}/debug/medxr}"
    [ -x "$medxr" ] || { echo "bench/gpu.sh: no medxr binary at $medxr (cargo build first, or set MEDXR_BIN)" >&2; exit 1; }
    ct=../shared/data/ct-chest-nrrd/lung1_image.nrrd
    if [ ! -f "$ct" ]; then
        [ -z "${CI:-}" ] || { echo "bench/gpu.sh: $ct not found, and CI is set" >&2; exit 1; }
        echo "bench/gpu.sh: $ct not found; the phantom stands in for the chest CT" >&2
        ct=""
    fi
    big_grid=48x48x48 screen=64 eye=60x64 drr_pixels=64 frames=1 runs=1
fi
export WGPU_BACKEND="${WGPU_BACKEND:-vulkan}"
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$(mktemp -d)}"
if [ "$mode" = dry ]; then out="$(mktemp -d)/gpu-figures.txt"; else out="${OUT:-.}/gpu-figures.txt"; fi

adapter=$("$medxr" gpu)
echo "$adapter"
if [ "$mode" = gpu ] && ! grep -qi nvidia <<<"$adapter"; then
    echo "bench/gpu.sh: wgpu picked $adapter, not the NVIDIA GPU; stopping (is the driver's Vulkan ICD visible? set VK_DRIVER_FILES)" >&2
    exit 1
fi

# Each step's output goes to the figures file under a heading naming the command.
step() {
    local title=$1
    shift
    echo "== $title" | tee -a "$out"
    local start=$SECONDS
    "$medxr" "$@" 2>&1 | tee -a "$out"
    echo "seconds $((SECONDS - start))" | tee -a "$out"
}
{
    echo "# medxr GPU figures ($mode run), $(date -u +%Y-%m-%dT%H:%MZ)"
    echo "$adapter"
    "$medxr" --version
    if command -v nvidia-smi >/dev/null; then
        nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader | sed 's/^/nvidia-smi: /' || true
    fi
} >"$out"
ct_args=(${ct:+"$ct"})
step "render chest CT ${screen}" bench render "${ct_args[@]}" --size "$screen" --frames "$frames"
step "render chest CT eye ${eye}" bench render "${ct_args[@]}" --size "$eye" --frames "$frames"
step "render phantom ${big_grid} ${screen}" bench render --phantom-grid "$big_grid" --size "$screen" --frames "$frames"
step "render phantom ${big_grid} eye ${eye}" bench render --phantom-grid "$big_grid" --size "$eye" --frames "$frames"
step "stereo chest CT eye ${eye}" bench stereo "${ct_args[@]}" --size "$eye" --frames "$frames"
step "stereo phantom ${big_grid} eye ${eye}" bench stereo --phantom-grid "$big_grid" --size "$eye" --frames "$frames"
step "drr chest CT ${drr_pixels}" bench drr "${ct_args[@]}" --pixels "$drr_pixels" --runs "$runs" --gpu

# The figures' shape: every table row and line a reader of this file needs is there, with numbers.
problems=()
expect() {
    local count
    count=$(grep -cE "$1" "$out" || true)
    [ "$count" -ge "$2" ] || problems+=("expected $2 lines matching '$1', found $count")
}
expect '^\| ray casting, shaded \| .* \| [0-9.]+ \| [0-9.]+ \|$' 16
expect '^\| ray casting, unshaded \| none \| [0-9.]+ \| [0-9.]+ \|$' 4
expect '^\| MIP \| none \| [0-9.]+ \| \|$' 4
expect '^stereo_(mip|dvr_shaded|iso)_frame_seconds [0-9.]+ per_eye_seconds [0-9.]+ fits_90hz (true|false)$' 6
expect '^drr_(cpu|siddon)_seconds_median [0-9.]+$' 2
expect '^drr_gpu_seconds [0-9.]+$' 1
if ((${#problems[@]})); then
    printf 'bench/gpu.sh: %s\n' "${problems[@]}" >&2
    exit 1
fi
echo "bench/gpu.sh: figures written to $out"
