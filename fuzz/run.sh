#!/usr/bin/env bash
# Fuzz each reader for SECONDS (default 600) with cargo-fuzz (nightly toolchain), seeding from
# ../shared/data when present. Crashes land in fuzz/artifacts/TARGET; keep each as a regression
# test in plugins/volume/tests/fuzz_regressions.rs. dicom-rs reserves a buffer of an element's
# declared length before reading it (a fallible reservation that touches no memory and fails at the
# end of the data), so single mallocs up to 8 GiB are allowed; resident memory stays capped at 2 GiB.
set -euo pipefail
cd "$(dirname "$0")"
seconds="${1:-600}"
data=../../shared/data
seed() {
    mkdir -p "corpus/$1"
    shift
    for f in "$@"; do [ -f "$f" ] && cp -n "$f" "corpus/$target/" || true; done
}
# Mesh seeds are the test fixtures with their format byte in front.
seed_meshes() {
    mkdir -p corpus/mesh
    local n=0
    for f in ../plugins/mesh/tests/fixtures/*.{stl,obj,ply,glb}; do
        [ -f "$f" ] || continue
        case $f in *.stl) b='\x00' ;; *.obj) b='\x01' ;; *.ply) b='\x02' ;; *.glb) b='\x03' ;; esac
        { printf "$b"; cat "$f"; } >"corpus/mesh/seed$((n++))"
    done
}
# RT seeds: real structure sets and plans (mode byte 0), and a two-plane square (mode byte 1).
seed_rt() {
    mkdir -p corpus/rt
    local n=0
    for f in "$data"/rt/*.dcm "$data"/rt-breast/rtplan.dcm; do
        [ -f "$f" ] || continue
        { printf '\x00'; cat "$f"; } >"corpus/rt/seed$((n++))"
    done
    python3 -c "
import struct, sys
square = [(0, 0), (40, 0), (40, 30), (0, 30)]
out = b'\\x01'
for z in (0.0, 3.0):
    out += struct.pack('<3f', float('nan'), 0, 0)
    for x, y in square:
        out += struct.pack('<3f', x, y, z)
sys.stdout.buffer.write(out)" >corpus/rt/square
}
# SEG seeds: the segments of a small CT series written by medxr itself (its debug binary, when built).
seed_seg() {
    mkdir -p corpus/dicom_seg
    local medxr="${CARGO_TARGET_DIR:-../target}/debug/medxr" ct="$data/dicom-small-series/dicomdirtests/98892001/CT5N"
    [ -x "$medxr" ] && [ -d "$ct" ] || return 0
    local scratch
    scratch=$(mktemp -d)
    "$medxr" segment "$ct" --threshold=-500:100 --name soft --out "$scratch/s.seg.nrrd" >/dev/null
    "$medxr" segment "$ct" --threshold=-900:-500 --name air --out "$scratch/s.seg.nrrd" >/dev/null
    "$medxr" export-structures "$scratch/s.seg.nrrd" --ct "$ct" --as seg --out corpus/dicom_seg/seed0 >/dev/null
    rm -rf "$scratch"
}
# Markups seeds: a line medxr writes (its debug binary, when built) and a Slicer-style RAS line.
seed_markups() {
    mkdir -p corpus/markups
    local medxr="${CARGO_TARGET_DIR:-../target}/debug/medxr"
    [ -x "$medxr" ] && "$medxr" plan-path --entry -80,-97,40 --target -80,0,40 \
        --out-markups corpus/markups/seed0 >/dev/null
    printf '%s' '{"markups": [{"type": "Line", "coordinateSystem": "RAS", "controlPoints": [{"position": [1, 2, 3]}, {"position": [4, 5, 6]}]}]}' >corpus/markups/seed1
}
# Pose seeds: an ITK transform and a pose JSON medxr writes (its debug binary, when built).
seed_implant_pose() {
    mkdir -p corpus/implant_pose
    local medxr="${CARGO_TARGET_DIR:-../target}/debug/medxr"
    [ -x "$medxr" ] && "$medxr" implant place --model ../assets/models/screw-4.5x40.stl \
        --tip 0,51,17.5 --toward 10,100,20 \
        --out-tfm corpus/implant_pose/seed0.tfm --out-pose corpus/implant_pose/seed1 >/dev/null 2>&1
    true
}
# Recording seeds: the first frames of a shipped rehearsal (whole ones exceed -max_len).
seed_recording() {
    mkdir -p corpus/recording
    python3 - <<'PY'
import json
for n, name in enumerate(["measure-tumour", "screw-vertebra"]):
    r = json.load(open(f"../assets/recordings/{name}.json"))
    r["frames"] = r["frames"][:12]
    open(f"corpus/recording/seed{n}", "w").write(json.dumps(r))
PY
}
# Classroom seeds: a welcome with the phantom lesson and a data file, a hello, an answer.
seed_classroom() {
    mkdir -p corpus/classroom
    python3 - <<'PY'
import json
lesson = open("../assets/lessons/phantom-thorax.toml").read()
state = {"revision": 3, "step": 1, "highlight": ["lung"], "changed_unix_ns": 1}
welcome = {"type": "welcome", "proof": "00" * 32, "lesson": lesson, "state": state, "answers": [],
           "dataset": [{"name": "../data/ct.nrrd", "bytes": 10, "sha256": "ab" * 32}]}
seeds = [welcome, {"type": "hello", "protocol": 1, "name": "Ada", "proof": "00" * 32, "seat": "ab" * 16},
         {"type": "answer", "step": 1, "answer": {"path": {"entry": [0, 0, 0], "target": [1, 2, 3]}}},
         {"type": "state", **state}]
for n, seed in enumerate(seeds):
    open(f"corpus/classroom/seed{n}", "w").write(json.dumps(seed))
PY
}
# JPEG seeds: the fixtures' streams, their width and height less one and a colour byte in front.
seed_jpeg_dct() {
    mkdir -p corpus/jpeg_dct
    python3 - <<'PY'
import pathlib
fixtures = [("ct-restarts", 131, 97, 0), ("ct-coarse", 72, 64, 0),
            ("pydicom-SC_jpeg_no_color_transform", 256, 256, 1), ("pydicom-SC_rgb_dcmtk_+eb+cy+np", 100, 100, 0)]
for n, (name, w, h, colour) in enumerate(fixtures):
    data = pathlib.Path(f"../plugins/volume/tests/fixtures/jpeg/{name}.dcm").read_bytes()
    stream = data[data.index(b"\xff\xd8\xff") : data.rindex(b"\xff\xd9") + 2]
    open(f"corpus/jpeg_dct/seed{n}", "wb").write(bytes([(w - 1) % 256, h - 1, colour]) + stream)
PY
}
for target in ${TARGETS:-nrrd nifti dicom_series dicom_seg mesh rt metaimage markups implant_pose recording classroom jpeg_dct}; do
    case $target in
        nrrd) seed nrrd "$data"/nrrd-detached/*.nhdr "$data"/ct-chest-nrrd/lung1_label.nrrd ;;
        nifti) seed nifti "$data"/nifti/standard.nii.gz "$data"/nifti/anatomical.nii ;;
        dicom_series) seed dicom_series "$data"/dicom-syntaxes/MR_small*.dcm "$data"/dicom-syntaxes/examples_jpeg2k.dcm "$data"/malformed/*.dcm ../plugins/volume/tests/fixtures/jpeg/*.dcm ;;
        dicom_seg) seed_seg ;;
        # The format byte first: 0 STL, 1 OBJ, 2 PLY, 3 GLB.
        mesh) seed_meshes ;;
        rt) seed_rt ;;
        metaimage) seed metaimage ../plugins/volume/tests/fixtures/metaimage/*.mha ;;
        markups) seed_markups ;;
        implant_pose) seed_implant_pose ;;
        recording) seed_recording ;;
        classroom) seed_classroom ;;
        jpeg_dct) seed_jpeg_dct ;;
    esac
    cargo +nightly fuzz run "$target" "corpus/$target" -- \
        -max_total_time="$seconds" -max_len=65536 -rss_limit_mb=2048 -malloc_limit_mb=8192 -print_final_stats=1
done
