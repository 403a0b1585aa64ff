"""Every medical image file of the given folders through SimpleITK and through `medxr convert`
(to NRRD, read back with SimpleITK), compared: size, spacing, origin, direction and values.
Prints the counts per corpus, then each file where the two differ, one line each.

Usage: corpus_sweep.py MEDXR NAME=FOLDER [NAME=FOLDER ...]
"""
import os
import subprocess
import sys
import tempfile

import numpy as np
import pydicom
import SimpleITK as sitk

VOLUME_SUFFIXES = (".dcm", ".dicom", ".ima", ".nii", ".nii.gz", ".hdr", ".nrrd", ".nhdr",
                   ".mha", ".mhd", ".mnc", ".mnc2")
GEOMETRY_TOLERANCE = 1e-4


def is_dicom(path):
    try:
        with open(path, "rb") as f:
            head = f.read(132)
    except OSError:
        return False
    return len(head) == 132 and head[128:132] == b"DICM"


def candidates(folder):
    for root, _, files in os.walk(folder):
        for name in sorted(files):
            path = os.path.join(root, name)
            lower = name.lower()
            if lower.endswith(VOLUME_SUFFIXES) or ("." not in name and is_dicom(path)):
                yield path


def padded(values, n, fill):
    values = list(values)
    return values[:n] + [fill] * (n - len(values))


def geometry(image):
    """Size, spacing, origin and direction as 3D (2D images as one slice)."""
    d = image.GetDimension()
    direction = np.eye(3)
    m = np.array(image.GetDirection()).reshape(d, d)
    k = min(d, 3)
    direction[:k, :k] = m[:k, :k]
    return (padded(image.GetSize(), 3, 1), padded(image.GetSpacing(), 3, 1.0),
            padded(image.GetOrigin(), 3, 0.0), direction, d)


def pydicom_agrees(path, ours):
    """Whether pydicom (3.x: colour as RGB, no rescale) decodes a DICOM file to medxr's values:
    the second opinion where SimpleITK's values differ."""
    if not is_dicom(path):
        return False
    try:
        values = pydicom.dcmread(path).pixel_array
    except Exception:
        return False
    b = sitk.GetArrayFromImage(ours)
    return values.size == b.size and np.array_equal(values.ravel(), b.ravel())


def compare(reference, ours):
    """None when they agree, else what differs."""
    size, spacing, origin, direction, dim = geometry(reference)
    o_size, o_spacing, o_origin, o_direction, _ = geometry(ours)
    if reference.GetNumberOfComponentsPerPixel() != ours.GetNumberOfComponentsPerPixel():
        return "%d components per pixel, SimpleITK %d" % (
            ours.GetNumberOfComponentsPerPixel(), reference.GetNumberOfComponentsPerPixel())
    if list(size) != list(o_size):
        return "size %s, SimpleITK %s" % (o_size, size)
    # A 2D image's third spacing, origin and direction are medxr's own (SimpleITK has none).
    k = min(dim, 3)
    if not np.allclose(o_spacing[:k], spacing[:k], atol=GEOMETRY_TOLERANCE):
        return "spacing %s, SimpleITK %s" % (o_spacing, spacing)
    if not np.allclose(o_origin[:k], origin[:k], atol=GEOMETRY_TOLERANCE):
        return "origin %s, SimpleITK %s" % (o_origin, origin)
    if not np.allclose(o_direction[:k, :k], direction[:k, :k], atol=GEOMETRY_TOLERANCE):
        return "direction %s, SimpleITK %s" % (o_direction.tolist(), direction.tolist())
    a = sitk.GetArrayFromImage(reference).astype(np.float64).ravel()
    b = sitk.GetArrayFromImage(ours).astype(np.float64).ravel()
    if a.shape != b.shape:
        return "%d values, SimpleITK %d" % (b.size, a.size)
    diff = np.abs(a - b)
    worst = float(np.nanmax(diff)) if diff.size else 0.0
    if worst > 0:
        return "values differ by up to %g (%d of %d)" % (worst, int((diff > 0).sum()), a.size)
    return None


def sweep(medxr, name, folder, scratch, problems):
    counts = dict(files=0, sitk=0, medxr=0, agree=0, pydicom=0, refused=0, only_medxr=0)
    for path in candidates(folder):
        counts["files"] += 1
        shown = os.path.relpath(path, folder)
        try:
            reference = sitk.ReadImage(path)
        except RuntimeError:
            reference = None
        counts["sitk"] += reference is not None
        out = os.path.join(scratch, "out.nrrd")
        if os.path.exists(out):
            os.remove(out)
        try:
            run = subprocess.run([medxr, "convert", path, out], capture_output=True, text=True,
                                 timeout=120)
            medxr_error = run.stderr.strip().splitlines()[-1] if run.returncode else None
        except subprocess.TimeoutExpired:
            medxr_error = "timed out after 120 s"
        if medxr_error is None:
            counts["medxr"] += 1
        if reference is None:
            counts["only_medxr"] += medxr_error is None
            continue
        if medxr_error is not None:
            counts["refused"] += 1
            problems.append("%s/%s: refused: %s" % (name, shown, medxr_error))
            continue
        ours = sitk.ReadImage(out)
        difference = compare(reference, ours)
        if difference is None:
            counts["agree"] += 1
        elif difference.startswith("values") and pydicom_agrees(path, ours):
            counts["pydicom"] += 1
            problems.append("%s/%s: %s; pydicom's values are medxr's" % (name, shown, difference))
        else:
            problems.append("%s/%s: %s" % (name, shown, difference))
    return counts


def main():
    medxr, corpora = sys.argv[1], [a.split("=", 1) for a in sys.argv[2:]]
    sitk.ProcessObject.SetGlobalWarningDisplay(False)
    problems = []
    rows = []
    with tempfile.TemporaryDirectory() as scratch:
        for name, folder in corpora:
            rows.append((name, sweep(medxr, name, folder, scratch, problems)))
    print("| corpus | files | SimpleITK reads | medxr reads | both, agreeing | values differ, pydicom's are medxr's | SimpleITK reads, medxr refuses | medxr only |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for name, c in rows:
        print("| %s | %d | %d | %d | %d | %d | %d | %d |" % (
            name, c["files"], c["sitk"], c["medxr"], c["agree"], c["pydicom"], c["refused"],
            c["only_medxr"]))
    print()
    for line in problems:
        print(line)


main()
