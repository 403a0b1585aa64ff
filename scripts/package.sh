#!/usr/bin/env bash
# Builds the release binary and from it a Debian package and an AppImage, in dist/:
#   scripts/package.sh           build both
#   scripts/package.sh --check   build both, then install each and use it from outside the source
#                                tree (needs root or sudo: it installs and removes the .deb)
# Not part of CI: a release build beside the test build would crowd CI's time.
set -euo pipefail
cd "$(dirname "$0")/.."
root="$PWD"
check=false
case "${1:-}" in
    --check) check=true ;;
    "") ;;
    *) echo "usage: scripts/package.sh [--check]" >&2; exit 2 ;;
esac

bash scripts/setup.sh dpkg-dev squashfs-tools lintian desktop-file-utils libopenxr-loader1 \
    pkg-config cmake g++
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/medxr/target}"
tools="${MEDXR_TOOLS:-$HOME/.cache/medxr/tools}"
export PATH="$tools/bin:$PATH"
command -v cargo-deb >/dev/null || cargo install --quiet --locked --root "$tools" cargo-deb@3.8.0
command -v cargo-about >/dev/null ||
    cargo install --quiet --locked --root "$tools" --features cli cargo-about@0.9.3

version=$(sed -n 's/^version = "\(.*\)"/\1/p' Cargo.toml | head -1)
dist="$root/dist"
work="$CARGO_TARGET_DIR/package"
rm -rf "$dist" "$work"
mkdir -p "$dist" "$work"

start=$(date +%s)
cargo build --release --locked --bin medxr
build_seconds=$(($(date +%s) - start))
release="$CARGO_TARGET_DIR/release"

# The licence of every crate in the binary (cargo-about), where both packages install it.
cargo about generate --locked --config packaging/about.toml packaging/about.hbs \
    --output-file "$release/third-party-licenses.txt"

cargo deb --no-build --locked --output "$dist/medxr_${version}-1_amd64.deb"
deb="$dist/medxr_${version}-1_amd64.deb"

# The AppImage: an AppDir holding what the .deb installs (unpacked from it, so the two layouts
# are one list, Cargo.toml's, and the binary finds its assets the same way), the entry and icon
# at its top, the OpenXR loader under the name the openxr crate opens, and medxr's own runtime
# in front of the SquashFS image (packaging/appimage-runtime).
app_dir="$work/medxr.AppDir"
dpkg-deb -x "$deb" "$app_dir"
cp packaging/medxr.desktop packaging/medxr.svg "$app_dir/"
ln -s medxr.svg "$app_dir/.DirIcon"
mkdir -p "$app_dir/usr/lib"
loader=$(dpkg -L libopenxr-loader1 | grep '/libopenxr_loader\.so\.1$' | head -1)
cp -L "$loader" "$app_dir/usr/lib/libopenxr_loader.so"
{
    cat "$release/third-party-licenses.txt"
    printf '\n---------------------------------------------------------------------\n'
    printf 'The OpenXR loader in usr/lib (Debian package libopenxr-loader1):\n\n'
    cat /usr/share/doc/libopenxr-loader1/copyright
} > "$app_dir/usr/share/doc/medxr/third-party-licenses.txt"
cat > "$app_dir/AppRun" <<'EOF'
#!/bin/sh
# Runs the AppImage's medxr with the OpenXR loader it carries.
here="$(dirname "$(readlink -f "$0")")"
LD_LIBRARY_PATH="$here/usr/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}" exec "$here/usr/bin/medxr" "$@"
EOF
chmod 755 "$app_dir/AppRun"
mksquashfs "$app_dir" "$work/payload.squashfs" -root-owned -noappend -comp zstd -quiet -no-progress
(cd packaging/appimage-runtime && cargo build --release --locked --quiet)
runtime="$CARGO_TARGET_DIR/release/medxr-appimage-runtime"
appimage="$dist/medxr-${version}-x86_64.AppImage"
cp "$runtime" "$appimage"
# The AppImage type-2 magic, in the ELF identification's padding (bytes 8-10).
printf 'AI\002' | dd of="$appimage" bs=1 seek=8 conv=notrunc status=none
cat "$work/payload.squashfs" >> "$appimage"
chmod 755 "$appimage"

size() { du -h "$1" | cut -f1; }
echo "medxr package: release build ${build_seconds} s; $(basename "$deb") $(size "$deb"); $(basename "$appimage") $(size "$appimage")"
$check || exit 0

# --check: each package installed or unpacked, then used from a folder outside the source tree.
sudo=""
if [ "$(id -u)" -ne 0 ]; then sudo=sudo; fi
export WGPU_BACKEND="${WGPU_BACKEND:-vulkan}"
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$(mktemp -d)}"
series="$root/../shared/data/dicom-cbct-catphan"
[ -d "$series" ] || { echo "package check: $series is missing (../shared/data)" >&2; exit 1; }
outside=$(mktemp -d)
trap 'rm -rf "$outside"' EXIT

# Uses the medxr in $1 (a command) from $outside: version, a headless render, a DICOM series,
# and a sample lesson found by name in the installed assets.
use() {
    local medxr="$1" label="$2"
    (
        cd "$outside"
        "$medxr" --version
        "$medxr" render --out "$label.png"
        python3 - "$label.png" <<'EOF'
import struct, sys, zlib
data = open(sys.argv[1], "rb").read()
assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG"
width, height = struct.unpack(">II", data[16:24])
chunks, at = b"", 8
while at < len(data):
    length, kind = struct.unpack(">I4s", data[at:at + 8])
    if kind == b"IDAT":
        chunks += data[at + 8:at + 8 + length]
    at += 12 + length
pixels = zlib.decompress(chunks)
assert len(set(pixels)) > 16, "the render is blank"
print(f"{sys.argv[1]}: {width}x{height}, {len(set(pixels))} distinct byte values")
EOF
        "$medxr" info "$series"
        "$medxr" lesson check phantom-thorax
    )
}

echo "== the AppImage runtime's tests"
(cd packaging/appimage-runtime && cargo test --locked --quiet)

echo "== lintian"
lintian --fail-on error --tag-display-limit 0 "$deb"
desktop-file-validate packaging/medxr.desktop

echo "== .deb: install, use, remove"
$sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "$deb" >/dev/null
[ "$(command -v medxr)" = /usr/bin/medxr ] || { echo "package check: medxr is not /usr/bin/medxr" >&2; exit 1; }
use /usr/bin/medxr deb
$sudo env DEBIAN_FRONTEND=noninteractive apt-get remove --purge -y -qq medxr >/dev/null
for path in /usr/bin/medxr /usr/share/medxr /usr/share/doc/medxr /usr/share/applications/medxr.desktop; do
    [ ! -e "$path" ] || { echo "package check: $path is left after removing the package" >&2; exit 1; }
done

echo "== AppImage: run as it is, then extracted"
cp "$appimage" "$outside/"
XDG_CACHE_HOME="$outside/cache" use "$outside/$(basename "$appimage")" appimage
(cd "$outside" && "./$(basename "$appimage")" --appimage-extract >/dev/null)
use "$outside/squashfs-root/AppRun" extracted
echo "package check: passed"
