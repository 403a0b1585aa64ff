#!/usr/bin/env bash
# The test command: installs the software Vulkan renderer (lavapipe) if missing, checks formatting,
# runs every test and the GPU benchmark script's dry run, runs the algorithm crates' tests again
# alone (without their Bevy `plugin` feature, so a stray Bevy type in an algorithm module fails to
# build), then clippy with warnings as errors.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh mesa-vulkan-drivers libvulkan1 pkg-config cmake g++ xvfb openbox xdotool x11-apps libopenxr-dev slurm-wlm munge python3-venv
# Render on Vulkan only: a GL fallback would render nothing headless.
export WGPU_BACKEND="${WGPU_BACKEND:-vulkan}"
# The Vulkan loader asks for a runtime dir even headless; give it a private one.
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$(mktemp -d)}"
# The Khronos glTF validator, a peer outside the repository that the GLB export tests run.
peers="${MEDXR_PEERS:-$HOME/.cache/medxr/peers}"
if [ ! -f "$peers/node_modules/gltf-validator/package.json" ]; then
    command -v npm >/dev/null || bash scripts/setup.sh nodejs npm
    npm install --silent --prefix "$peers" gltf-validator@2.0.0-dev.3.10 >/dev/null
fi
export MEDXR_GLTF_VALIDATOR="$peers/node_modules/gltf-validator"
# Snakemake and its executor and storage plugins, for the cohort workflow's test (a venv outside
# the repository; the project never depends on it).
workflow_venv="${MEDXR_WORKFLOW_VENV:-$HOME/.cache/medxr/snakemake-venv}"
if [ ! -x "$workflow_venv/bin/snakemake" ]; then
    python3 -m venv "$workflow_venv" || { bash scripts/setup.sh python3-venv && python3 -m venv "$workflow_venv"; }
    "$workflow_venv/bin/pip" install -q snakemake==9.27.1 snakemake-executor-plugin-slurm==2.8.0 \
        snakemake-executor-plugin-kubernetes==0.5.1 snakemake-storage-plugin-s3==0.3.6 \
        snakemake-storage-plugin-fs==1.1.3 matplotlib==3.11.2
fi
export MEDXR_SNAKEMAKE="$workflow_venv/bin/snakemake"
cargo fmt --all --check
cargo test --workspace --locked "$@"
# The GPU benchmark script, at small sizes on this machine's adapter, so it is known to work
# before a GPU machine is at hand.
bash bench/gpu.sh --dry-run
algorithm_crates=()
for manifest in plugins/*/Cargo.toml; do
    algorithm_crates+=(-p "$(sed -n 's/^name = "\(.*\)"/\1/p' "$manifest" | head -1)")
done
cargo test --locked "${algorithm_crates[@]}" "$@"
cargo clippy --workspace --all-targets --locked -- -D warnings
