#!/usr/bin/env bash
# DVH agreement: `medxr dvh` against dicompyler-core's dvhcalc.get_dvh on the same treatment set,
# in the same run. dicompyler-core (which needs pydicom < 3) is installed in a venv outside the
# repository; the project never depends on it. Prints a Markdown table and fails when a checked
# ROI is outside the tolerances: volume 3 %, mean and max dose 2 %, D95 2 % or 0.1 Gy.
# Usage: bench/dvh_vs_dicompyler.sh [SET]   (default: ../shared/data/rt-breast, with rtss.dcm
# and rtdose.dcm)
set -euo pipefail
cd "$(dirname "$0")/.."
set_dir="${1:-../shared/data/rt-breast}"
venv="${MEDXR_DVH_VENV:-$HOME/.cache/medxr/dvh-venv}"
if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv"
    "$venv/bin/pip" install -q "pydicom<3" dicompyler-core matplotlib
fi
cargo build --locked --bin medxr >&2
medxr="${CARGO_TARGET_DIR:-target}/debug/medxr"
ours=$(mktemp)
peer=$(mktemp)
trap 'rm -f "$ours" "$peer"' EXIT
start=$(date +%s.%N)
"$medxr" dvh --dose "$set_dir/rtdose.dcm" --structures "$set_dir/rtss.dcm" --json >"$ours"
middle=$(date +%s.%N)
"$venv/bin/python" bench/dicompyler_dvh.py "$set_dir/rtss.dcm" "$set_dir/rtdose.dcm" >"$peer"
end=$(date +%s.%N)
python3 - "$ours" "$peer" "$start" "$middle" "$end" <<'PY'
import json, sys
ours = {r["name"]: r for r in json.load(open(sys.argv[1]))["rois"]}
peer = json.load(open(sys.argv[2]))
start, middle, end = map(float, sys.argv[3:6])
checked = ["Breast", "Heart", "Lt Lung", "Tumor Bed", "Tumor Bed Block"]
rel = lambda a, b: (a - b) / b if b else float("inf")
print("| ROI | volume cm³ (medxr / dicompyler) | mean Gy | max Gy | D95 Gy | D2 Gy | V10Gy cm³ | within tolerance |")
print("| --- | --- | --- | --- | --- | --- | --- | --- |")
failed = []
for name in sorted(set(ours) | set(peer)):
    if name not in ours or name not in peer:
        print(f"| {name} | only in {'medxr' if name in ours else 'dicompyler'} | | | | | | |")
        if name in checked:
            failed.append(name)
        continue
    o, p = ours[name], peer[name]
    s = o["statistics"]
    ok = (abs(rel(o["volume_cm3"], p["volume_cm3"])) <= 0.03
          and abs(rel(o["mean_gy"], p["mean_gy"])) <= 0.02
          and abs(rel(o["max_gy"], p["max_gy"])) <= 0.02
          and (abs(rel(s["D95_gy"], p["D95_gy"])) <= 0.02 or abs(s["D95_gy"] - p["D95_gy"]) <= 0.1))
    verdict = ("yes" if ok else "NO") if name in checked else ("yes" if ok else "no") + " (not checked)"
    if name in checked and not ok:
        failed.append(name)
    print(f"| {name} | {o['volume_cm3']:.2f} / {p['volume_cm3']:.2f} | {o['mean_gy']:.3f} / {p['mean_gy']:.3f} "
          f"| {o['max_gy']:.2f} / {p['max_gy']:.2f} | {s['D95_gy']:.2f} / {p['D95_gy']:.2f} "
          f"| {s['D2_gy']:.2f} / {p['D2_gy']:.2f} | {s['V10Gy_cm3']:.2f} / {p['V10Gy_cm3']:.2f} | {verdict} |")
print(f"\nseconds for all ROIs: medxr {middle - start:.2f}, dicompyler-core {end - middle:.2f}")
if failed:
    sys.exit("outside tolerance: " + ", ".join(failed))
PY
