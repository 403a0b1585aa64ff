"""Write a folder of 10,000 DICOM files for the browser benchmark: 20 CT series of 500 axial
slices, 128x128 int16 pixels (a ramp), each series in its own study, with unique UIDs, plane
positions 1 mm apart and pixel spacing 0.8 mm. Needs pydicom (a venv outside the repository)."""
import os
import sys

import numpy as np
from pydicom.dataset import FileDataset, FileMetaDataset
from pydicom.uid import CTImageStorage, ExplicitVRLittleEndian, generate_uid

out = sys.argv[1]
series_count, slices = 20, 500
os.makedirs(out, exist_ok=True)
pixels = (np.arange(128 * 128, dtype=np.int16).reshape(128, 128) % 2000 - 1000).tobytes()
for s in range(series_count):
    study, series, frame = generate_uid(), generate_uid(), generate_uid()
    for k in range(slices):
        meta = FileMetaDataset()
        meta.MediaStorageSOPClassUID = CTImageStorage
        meta.MediaStorageSOPInstanceUID = generate_uid()
        meta.TransferSyntaxUID = ExplicitVRLittleEndian
        ds = FileDataset(None, {}, file_meta=meta, preamble=b"\0" * 128)
        ds.SOPClassUID = CTImageStorage
        ds.SOPInstanceUID = meta.MediaStorageSOPInstanceUID
        ds.Modality = "CT"
        ds.PatientName = f"Bench^{s % 4}"
        ds.PatientID = f"bench-{s % 4}"
        ds.StudyInstanceUID, ds.SeriesInstanceUID, ds.FrameOfReferenceUID = study, series, frame
        ds.StudyDescription, ds.SeriesDescription = f"study {s}", f"series {s}"
        ds.StudyDate = ds.SeriesDate = "20261218"
        ds.InstanceNumber = k + 1
        ds.ImagePositionPatient = [-51.2, -51.2, float(k)]
        ds.ImageOrientationPatient = [1, 0, 0, 0, 1, 0]
        ds.PixelSpacing = [0.8, 0.8]
        ds.SliceThickness = 1.0
        ds.Rows = ds.Columns = 128
        ds.BitsAllocated, ds.BitsStored, ds.HighBit = 16, 16, 15
        ds.PixelRepresentation, ds.SamplesPerPixel = 1, 1
        ds.PhotometricInterpretation = "MONOCHROME2"
        ds.RescaleIntercept, ds.RescaleSlope = 0, 1
        ds.PixelData = pixels
        ds.save_as(os.path.join(out, f"s{s:02d}-{k:04d}.dcm"), enforce_file_format=True)
