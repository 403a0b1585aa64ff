"""Write the chest CT stacked ten times along z (512x512x480, int16, 250 MB) in the formats of
the load benchmark, each in its own folder: SimpleITK's NIfTI reader reads x.nii in place of
x.nii.gz when both lie side by side, which would time the wrong file."""
import os
import sys

import SimpleITK as sitk

source, out = sys.argv[1], sys.argv[2]
image = sitk.ReadImage(source)
stacked = sitk.Tile([image] * 10, (1, 1, 10))
stacked.SetSpacing(image.GetSpacing())
stacked.SetOrigin(image.GetOrigin())
stacked.SetDirection(image.GetDirection())
for name, compress in [
    ("raw-nrrd/stacked.nrrd", False),
    ("nii/stacked.nii", False),
    ("nii-gz/stacked.nii.gz", True),
    ("mha/stacked.mha", False),
]:
    path = os.path.join(out, name)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    sitk.WriteImage(stacked, path, useCompression=compress)
    print(path)
