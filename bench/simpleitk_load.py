"""Median time for SimpleITK to read a DICOM series folder (or any single file) in one process."""
import statistics
import sys
import time

import SimpleITK as sitk


def load(path):
    reader = sitk.ImageSeriesReader()
    ids = reader.GetGDCMSeriesIDs(path)
    if ids:
        # Largest series, as medxr chooses by default.
        files = max((reader.GetGDCMSeriesFileNames(path, i) for i in ids), key=len)
        reader.SetFileNames(files)
        return reader.Execute()
    return sitk.ReadImage(path)


path, runs = sys.argv[1], int(sys.argv[2])
times = []
for _ in range(runs):
    start = time.perf_counter()
    load(path)
    times.append(time.perf_counter() - start)
print(f"{statistics.median(times):.4f}")
