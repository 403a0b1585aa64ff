"""Triangle count and median seconds of VTK's vtkFlyingEdges3D on a NRRD volume at an iso value,
for comparison with `medxr bench mesh`. Usage: vtk_flying_edges.py VOLUME.nrrd ISO RUNS [OUT.stl]
(with OUT.stl, the surface is also written there, in the NRRD's coordinates: LPS mm for an
axis-aligned LPS volume)."""
import sys
import time

import vtk

path, iso, runs = sys.argv[1], float(sys.argv[2]), int(sys.argv[3])
reader = vtk.vtkNrrdReader()
reader.SetFileName(path)
reader.Update()
seconds = []
for _ in range(runs):
    fe = vtk.vtkFlyingEdges3D()
    fe.SetInputData(reader.GetOutput())
    fe.SetValue(0, iso)
    fe.ComputeNormalsOn()
    start = time.perf_counter()
    fe.Update()
    seconds.append(time.perf_counter() - start)
seconds.sort()
print(f"fe_seconds_median {seconds[len(seconds) // 2]:.4f} triangles {fe.GetOutput().GetNumberOfPolys()}")
if len(sys.argv) > 4:
    writer = vtk.vtkSTLWriter()
    writer.SetFileName(sys.argv[4])
    writer.SetFileTypeToBinary()
    writer.SetInputData(fe.GetOutput())
    writer.Write()
