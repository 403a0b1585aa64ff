"""DVH statistics from dicompyler-core's dvhcalc.get_dvh (the peer), as JSON on stdout.

Usage: python dicompyler_dvh.py RTSTRUCT RTDOSE
"""

import json
import sys

from dicompylercore import dicomparser, dvhcalc

structures, dose = sys.argv[1], sys.argv[2]
out = {}
for number, roi in dicomparser.DicomParser(structures).GetStructures().items():
    dvh = dvhcalc.get_dvh(structures, dose, number)
    if dvh.volume == 0:
        continue
    out[roi["name"]] = {
        "volume_cm3": float(dvh.volume),
        "min_gy": float(dvh.min),
        "max_gy": float(dvh.max),
        "mean_gy": float(dvh.mean),
        "D95_gy": float(dvh.D95.value),
        "D50_gy": float(dvh.D50.value),
        "D2_gy": float(dvh.D2.value),
        "V10Gy_cm3": float(dvh.V10Gy.value),
    }
print(json.dumps(out))
