"""Issue 27's interoperability checks of what medxr writes, against peers outside the repository:
a DICOM SEG read by highdicom (each segment's voxels against the .seg.nrrd it was written from,
read by SimpleITK) and an RT structure set read by pydicom. Prints one line per check; exits 1
when a segment's voxels differ.

Usage: dicom_interop.py SEG.dcm SEG.seg.nrrd CT_DIR RTSTRUCT.dcm
"""
import sys

import highdicom as hd
import numpy as np
import pydicom
import SimpleITK as sitk


def main():
    seg_path, nrrd_path, ct_dir, rtss_path = sys.argv[1:5]
    failures = 0
    seg = hd.seg.segread(seg_path)
    labels = [s.SegmentLabel for s in seg.SegmentSequence]
    # The .seg.nrrd medxr wrote: one label layer, values the segments' label values in order.
    ours = sitk.GetArrayFromImage(sitk.ReadImage(nrrd_path))
    reader = sitk.ImageSeriesReader()
    files = reader.GetGDCMSeriesFileNames(ct_dir)
    uids = [pydicom.dcmread(f, stop_before_pixels=True).SOPInstanceUID for f in files]
    for number, label in enumerate(labels, start=1):
        # highdicom: the segment's frames laid out by the source images (SimpleITK's order).
        pixels = seg.get_pixels_by_source_instance(
            source_sop_instance_uids=uids, segment_numbers=[number], assert_missing_frames_are_empty=True
        )[..., 0]
        expected = ours == number
        same = pixels.shape == expected.shape and np.array_equal(pixels.astype(bool), expected)
        print("highdicom SEG segment %d %r: %d voxels, medxr's .seg.nrrd %d: %s" % (
            number, label, int(pixels.astype(bool).sum()), int(expected.sum()), "same" if same else "DIFFERENT"))
        failures += not same
    rtss = pydicom.dcmread(rtss_path)
    for roi, contours in zip(rtss.StructureSetROISequence, rtss.ROIContourSequence):
        points = sum(int(c.NumberOfContourPoints) for c in contours.ContourSequence)
        print("pydicom RTSTRUCT ROI %r: %d contours, %d points, colour %s" % (
            roi.ROIName, len(contours.ContourSequence), points, list(contours.ROIDisplayColor)))
    sys.exit(1 if failures else 0)


main()
