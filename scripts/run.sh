#!/usr/bin/env bash
# The run command: installs the window and Vulkan libraries if missing, then opens the viewer.
# Arguments go to medxr (e.g. `scripts/run.sh render --out phantom.png`).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh mesa-vulkan-drivers libvulkan1 pkg-config cmake g++ \
    libx11-6 libxcursor1 libxrandr2 libxi6 libxkbcommon-x11-0
cargo run --locked --bin medxr -- "$@"
