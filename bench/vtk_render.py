"""Frames per second of VTK's vtkGPUVolumeRayCastMapper, offscreen through Mesa (OSMesa), for the
medxr render benchmark: same volume, image size, view, sample distance and transfer function
(opacity per millimetre, as VTK's unit distance of 1 mm reads it) as `medxr bench render
--vtk-comparison`. Usage: vtk_render.py VOLUME.nrrd SIZE STEP_MM FRAMES"""
import sys
import time

import vtk

path, size, step, frames = sys.argv[1], int(sys.argv[2]), float(sys.argv[3]), int(sys.argv[4])
reader = vtk.vtkNrrdReader()
reader.SetFileName(path)
reader.Update()
image = reader.GetOutput()
x0, x1, y0, y1, z0, z1 = image.GetBounds()
centre = ((x0 + x1) / 2, (y0 + y1) / 2, (z0 + z1) / 2)
radius = 0.5 * ((x1 - x0) ** 2 + (y1 - y0) ** 2 + (z1 - z0) ** 2) ** 0.5


def srgb_to_linear(c):
    return c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4


# medxr's ct-soft-tissue preset (HU, sRGB colour, opacity per mm).
SOFT_TISSUE = [
    (-700.0, (0.6, 0.45, 0.35), 0.0),
    (-100.0, (0.9, 0.75, 0.5), 0.015),
    (20.0, (0.75, 0.3, 0.25), 0.04),
    (80.0, (0.8, 0.35, 0.3), 0.08),
    (250.0, (0.95, 0.9, 0.8), 0.3),
    (1000.0, (1.0, 1.0, 0.96), 0.7),
]


def fps(blend):
    mapper = vtk.vtkGPUVolumeRayCastMapper()
    mapper.SetInputData(image)
    mapper.SetAutoAdjustSampleDistances(False)
    mapper.SetSampleDistance(step)
    prop = vtk.vtkVolumeProperty()
    prop.SetInterpolationTypeToLinear()
    color, opacity = vtk.vtkColorTransferFunction(), vtk.vtkPiecewiseFunction()
    if blend == "mip":
        mapper.SetBlendModeToMaximumIntensity()
        # The wide window (-1000..1000 HU) as grey levels.
        color.AddRGBPoint(-1000.0, 0.0, 0.0, 0.0)
        color.AddRGBPoint(1000.0, 1.0, 1.0, 1.0)
        opacity.AddPoint(-1000.0, 1.0)
        opacity.AddPoint(3071.0, 1.0)
    else:
        mapper.SetBlendModeToComposite()
        for hu, rgb, alpha in SOFT_TISSUE:
            color.AddRGBPoint(hu, *(srgb_to_linear(c) for c in rgb))
            opacity.AddPoint(hu, alpha)
        prop.ShadeOn()
        prop.SetAmbient(0.3)
        prop.SetDiffuse(0.7)
        prop.SetSpecular(0.25)
        prop.SetSpecularPower(24.0)
    prop.SetColor(color)
    prop.SetScalarOpacity(opacity)
    prop.SetScalarOpacityUnitDistance(1.0)
    volume = vtk.vtkVolume()
    volume.SetMapper(mapper)
    volume.SetProperty(prop)
    renderer = vtk.vtkRenderer()
    renderer.AddVolume(volume)
    renderer.SetBackground(18 / 255, 20 / 255, 26 / 255)
    window = vtk.vtkRenderWindow()
    window.SetOffScreenRendering(1)
    window.SetSize(size, size)
    window.AddRenderer(renderer)
    camera = renderer.GetActiveCamera()
    # Anterior view: in front of the patient (-y in LPS), head up, 45 degree field of view framing the box.
    camera.SetFocalPoint(*centre)
    distance = radius / 0.3826834  # sin(22.5 degrees)
    camera.SetPosition(centre[0], centre[1] - distance, centre[2])
    camera.SetViewUp(0.0, 0.0, 1.0)
    camera.SetViewAngle(45.0)
    renderer.ResetCameraClippingRange()
    window.Render()  # compiles shaders and uploads the volume
    start = time.perf_counter()
    for _ in range(frames):
        window.Render()
    window.GetRenderWindow() if hasattr(window, "GetRenderWindow") else None
    return frames / (time.perf_counter() - start)


print(f"vtk {vtk.vtkVersion.GetVTKVersion()} {vtk.vtkRenderWindow().GetClassName()}")
print(f"fps_mip {fps('mip'):.4f}")
print(f"fps_dvr {fps('dvr'):.4f}")
