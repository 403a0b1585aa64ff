#!/usr/bin/env bash
# DRR benchmark: medxr's CPU twin (and GPU node) against plastimatch `drr -i exact` (Debian
# package plastimatch) at the same geometry, same machine, same run: 512x512 pixels over a
# 400x400 mm detector, SAD 1000, SID 1500, an anterior beam through the volume's centre.
# plastimatch's own "Total time" (rendering, file I/O excluded) is compared with medxr's.
# Usage: bench/drr_vs_plastimatch.sh [VOLUME]   (default: ../shared/data/ct-chest-nrrd/lung1_image.nrrd)
set -euo pipefail
cd "$(dirname "$0")/.."
data="${1:-../shared/data/ct-chest-nrrd/lung1_image.nrrd}"
command -v plastimatch > /dev/null || apt-get install -y -qq plastimatch > /dev/null
cargo build --locked --bin medxr >&2
medxr="${CARGO_TARGET_DIR:-target}/debug/medxr"
centre=$("$medxr" info "$data" --json | python3 -c "
import json, sys
info = json.load(sys.stdin)
size, spacing, origin, d = info['size'], info['spacing'], info['origin'], info['direction']
idx = [(n - 1) / 2 for n in size]
print(' '.join(str(origin[r] + sum(d[r * 3 + c] * spacing[c] * idx[c] for c in range(3))) for r in range(3)))")
out="$(mktemp -d)"
times=()
for run in 1 2 3; do
    t=$(plastimatch drr -i exact -r "512 512" -z "400 400" --sad 1000 --sid 1500 -o "$centre" \
        --nrm "0 -1 0" --vup "0 0 1" -t pfm -O "$out/drr" "$data" | awk '/Total time/ {print $3}')
    times+=("$t")
done
plastimatch=$(printf '%s\n' "${times[@]}" | sort -g | sed -n 2p)
figures=$("$medxr" bench drr "$data" --runs 3 ${MEDXR_BENCH_GPU:+--gpu})
echo "$figures"
echo "plastimatch_exact_seconds_median $plastimatch"
cpu=$(echo "$figures" | awk '/drr_cpu_seconds_median/ {print $2}')
python3 -c "print(f'plastimatch/medxr CPU time ratio {$plastimatch / $cpu:.2f}')"
