"""Check the rehearsal files medxr writes against their readers: a markups line against 3D
Slicer's published JSON schema (markups-schema-v1.0.3.json), an implant's .tfm read by SimpleITK,
whose inverse must place model points where the pose JSON does.
Usage: slicer_formats.py SCHEMA.json PATH.mrk.json POSE.tfm POSE.json"""

import json
import sys

import jsonschema
import numpy as np
import SimpleITK as sitk

schema_path, markups_path, tfm_path, pose_path = sys.argv[1:5]
jsonschema.validate(json.load(open(markups_path)), json.load(open(schema_path)))
print(f"{markups_path}: valid against {schema_path}")
transform = sitk.ReadTransform(tfm_path)
pose = np.array(json.load(open(pose_path))["matrix"])
# ITK's transform maps the patient (fixed) to the model (moving): its inverse places the model.
placing = transform.GetInverse()
for p in [(0.0, 0.0, 0.0), (0.0, 0.0, 40.0), (3.0, -2.0, 10.0)]:
    placed = np.array(placing.TransformPoint(p))
    expected = (pose @ np.array([*p, 1.0]))[:3]
    worst = np.abs(placed - expected).max()
    assert worst < 1e-9, f"model point {p}: SimpleITK places it at {placed}, the pose at {expected}"
print(f"{tfm_path}: a {transform.GetName()} SimpleITK {sitk.Version.VersionString()} reads; "
      f"its inverse places model points as {pose_path} does")
