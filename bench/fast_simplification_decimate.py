"""Time fast-simplification (the peer of medxr's quadric decimation) on a PLY surface.

Usage: fast_simplification_decimate.py SURFACE.ply RATIO RUNS
Prints `fast_simplification_seconds_median S triangles_in N triangles_out M`.
"""
import statistics
import sys
import time

import fast_simplification
import numpy as np
import vtk
from vtk.util.numpy_support import vtk_to_numpy

path, ratio, runs = sys.argv[1], float(sys.argv[2]), int(sys.argv[3])
reader = vtk.vtkPLYReader()
reader.SetFileName(path)
reader.Update()
poly = reader.GetOutput()
points = vtk_to_numpy(poly.GetPoints().GetData()).astype(np.float32)
faces = vtk_to_numpy(poly.GetPolys().GetConnectivityArray()).reshape(-1, 3).astype(np.int64)
seconds = []
for _ in range(runs):
    start = time.perf_counter()
    out_points, out_faces = fast_simplification.simplify(points, faces, target_reduction=1.0 - ratio)
    seconds.append(time.perf_counter() - start)
print(f"fast_simplification_seconds_median {statistics.median(seconds):.4f} triangles_in {len(faces)} triangles_out {len(out_faces)}")
