#!/usr/bin/env bash
# The test command: installs the software Vulkan renderer (lavapipe) if missing, then runs every test.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh mesa-vulkan-drivers libvulkan1 pkg-config cmake g++ xvfb libopenxr-dev
# Render on Vulkan only: a GL fallback would render nothing headless.
export WGPU_BACKEND="${WGPU_BACKEND:-vulkan}"
# The Vulkan loader asks for a runtime dir even headless; give it a private one.
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$(mktemp -d)}"
cargo test --workspace --locked "$@"
