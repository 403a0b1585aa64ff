"""Median time for SimpleITK to read a DICOM series folder (or any single file) in one process,
and the process's peak resident memory."""
import os
import resource
import statistics
import sys
import time

import SimpleITK as sitk


def load(path):
    if os.path.isdir(path):
        reader = sitk.ImageSeriesReader()
        # Largest series, as medxr chooses by default.
        files = max(
            (reader.GetGDCMSeriesFileNames(path, i) for i in reader.GetGDCMSeriesIDs(path)),
            key=len,
        )
        reader.SetFileNames(files)
        return reader.Execute()
    return sitk.ReadImage(path)


path, runs = sys.argv[1], int(sys.argv[2])
times = []
for _ in range(runs):
    start = time.perf_counter()
    image = load(path)
    times.append(time.perf_counter() - start)
    del image
peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024 / 1e6
print(f"{statistics.median(times):.4f} {peak_mb:.1f}")
