"""Time fast-simplification (the peer of medxr's quadric decimation) on a PLY surface.

Usage: fast_simplification_decimate.py SURFACE.ply RATIO RUNS [OUT.ply]
Prints `fast_simplification_seconds_median S triangles_in N triangles_out M`; with OUT.ply, writes
the decimated surface there (binary PLY) so its distance to the input can be measured.
"""
import statistics
import sys
import time

import fast_simplification
import numpy as np
import vtk
from vtk.util.numpy_support import vtk_to_numpy

path, ratio, runs = sys.argv[1], float(sys.argv[2]), int(sys.argv[3])
out = sys.argv[4] if len(sys.argv) > 4 else None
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
if out:
    header = (
        "ply\nformat binary_little_endian 1.0\n"
        f"element vertex {len(out_points)}\nproperty float x\nproperty float y\nproperty float z\n"
        f"element face {len(out_faces)}\nproperty list uchar int vertex_indices\nend_header\n"
    )
    faces_out = np.zeros(len(out_faces), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    faces_out["n"] = 3
    faces_out["i"] = out_faces
    with open(out, "wb") as f:
        f.write(header.encode())
        f.write(np.asarray(out_points, dtype="<f4").tobytes())
        f.write(faces_out.tobytes())
