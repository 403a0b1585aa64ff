//! DICOM-RT objects: structure sets (named, coloured ROIs of planar contours in LPS), plans (beams
//! with their control points, the prescription) and what a dose file says of its values, for the
//! radiotherapy plugin (which turns ROIs into masks and surfaces).

use crate::dicom::{Extent, float, floats, int, open, text};
use crate::error::LoadError;
use dicom_dictionary_std::tags;
use dicom_object::mem::InMemDicomObject;
use glam::DVec3;
use std::path::Path;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ContourKind {
    ClosedPlanar,
    OpenPlanar,
    Point,
    Other,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Contour {
    pub kind: ContourKind,
    /// LPS millimetres.
    pub points: Vec<DVec3>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Roi {
    pub number: i64,
    pub name: String,
    pub color: [u8; 3],
    pub contours: Vec<Contour>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct StructureSet {
    pub label: String,
    /// The frame of reference the contours are in (from the set's referenced frames).
    pub frame_of_reference: Option<String>,
    pub rois: Vec<Roi>,
}

impl StructureSet {
    /// The ROI named `wanted` (or numbered, as text); the error lists what the set has.
    pub fn roi(&self, wanted: &str) -> Result<&Roi, NoSuchRoi> {
        self.rois
            .iter()
            .find(|r| r.name == wanted || r.number.to_string() == wanted)
            .ok_or_else(|| NoSuchRoi {
                wanted: wanted.to_string(),
                available: self
                    .rois
                    .iter()
                    .map(|r| format!("{} ({})", r.name, r.number))
                    .collect(),
            })
    }
}

/// A structure set has no ROI of the name or number asked for.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("no ROI {wanted:?}; it has {}", available.join(", "))]
pub struct NoSuchRoi {
    pub wanted: String,
    /// Each ROI as "name (number)".
    pub available: Vec<String>,
}

/// Two RT objects (or an object and its image) in different frames of reference.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error(
    "the {what} is in frame of reference {uid}, the {against} in {other}: their coordinates do not match (--ignore-frame-of-reference to go on anyway)"
)]
pub struct FrameMismatch {
    pub what: String,
    pub uid: String,
    pub against: String,
    pub other: String,
}

/// The items of a sequence (none when it is absent).
pub(crate) fn items(obj: &InMemDicomObject, tag: dicom_object::Tag) -> &[InMemDicomObject] {
    obj.element_opt(tag)
        .ok()
        .flatten()
        .and_then(|e| e.items())
        .unwrap_or(&[])
}

fn sop_class(obj: &dicom_object::DefaultDicomObject) -> String {
    text(obj, tags::SOP_CLASS_UID).unwrap_or_else(|| {
        obj.meta()
            .media_storage_sop_class_uid()
            .trim_end_matches('\0')
            .to_string()
    })
}

const RT_STRUCTURE_SET: &str = "1.2.840.10008.5.1.4.1.1.481.3";
const RT_PLAN: &str = "1.2.840.10008.5.1.4.1.1.481.5";

/// Read an RTSTRUCT file.
pub fn read_structure_set(path: &Path) -> Result<StructureSet, LoadError> {
    let fail = |problem: String| LoadError::new(path, problem);
    let obj = open(path, Extent::All).map_err(|e| LoadError::new(path, e))?;
    if sop_class(&obj) != RT_STRUCTURE_SET {
        return Err(fail("not an RT structure set".into()));
    }
    let mut rois: Vec<Roi> = items(&obj, tags::STRUCTURE_SET_ROI_SEQUENCE)
        .iter()
        .map(|item| Roi {
            number: int(item, tags::ROI_NUMBER).unwrap_or(-1),
            name: text(item, tags::ROI_NAME).unwrap_or_default(),
            color: [128, 128, 128],
            contours: Vec::new(),
        })
        .collect();
    for item in items(&obj, tags::ROI_CONTOUR_SEQUENCE) {
        let number = int(item, tags::REFERENCED_ROI_NUMBER).unwrap_or(-1);
        let Some(roi) = rois.iter_mut().find(|r| r.number == number) else {
            return Err(fail(format!(
                "contours reference ROI {number}, which the structure set does not define"
            )));
        };
        if let Some(c) = item
            .element_opt(tags::ROI_DISPLAY_COLOR)
            .ok()
            .flatten()
            .and_then(|e| e.to_multi_int::<i64>().ok())
            && c.len() == 3
        {
            roi.color = [c[0], c[1], c[2]].map(|v| v.clamp(0, 255) as u8);
        }
        for contour in items(item, tags::CONTOUR_SEQUENCE) {
            let data = floats(contour, tags::CONTOUR_DATA).unwrap_or_default();
            if !data.len().is_multiple_of(3) {
                return Err(fail(format!(
                    "ROI {:?} has contour data of {} numbers, not x/y/z triples",
                    roi.name,
                    data.len()
                )));
            }
            let kind = match text(contour, tags::CONTOUR_GEOMETRIC_TYPE).as_deref() {
                Some("CLOSED_PLANAR") => ContourKind::ClosedPlanar,
                Some("OPEN_PLANAR" | "OPEN_NONPLANAR") => ContourKind::OpenPlanar,
                Some("POINT") => ContourKind::Point,
                _ => ContourKind::Other,
            };
            roi.contours.push(Contour {
                kind,
                points: data
                    .chunks_exact(3)
                    .map(|p| DVec3::new(p[0], p[1], p[2]))
                    .collect(),
            });
        }
    }
    let frame_of_reference = items(&obj, tags::STRUCTURE_SET_ROI_SEQUENCE)
        .iter()
        .find_map(|item| text(item, tags::REFERENCED_FRAME_OF_REFERENCE_UID))
        .or_else(|| {
            items(&obj, tags::REFERENCED_FRAME_OF_REFERENCE_SEQUENCE)
                .iter()
                .find_map(|item| text(item, tags::FRAME_OF_REFERENCE_UID))
        });
    Ok(StructureSet {
        label: text(&obj, tags::STRUCTURE_SET_LABEL).unwrap_or_default(),
        frame_of_reference,
        rois,
    })
}

/// One field shape and pose of a beam.
#[derive(Clone, Debug, PartialEq)]
pub struct ControlPoint {
    pub index: i64,
    /// IEC 61217 angles in degrees.
    pub gantry_angle: f64,
    pub collimator_angle: f64,
    pub couch_angle: f64,
    /// LPS millimetres.
    pub isocenter: Option<DVec3>,
    /// Jaw positions (mm at the isocentre plane): X1, X2 and Y1, Y2.
    pub jaws_x: Option<[f64; 2]>,
    pub jaws_y: Option<[f64; 2]>,
    /// MLC leaf pairs: all bank-A positions, then all bank-B positions (as DICOM stores them).
    pub mlc: Option<Vec<f64>>,
    pub source_to_surface_distance: Option<f64>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Beam {
    pub number: i64,
    pub name: String,
    pub radiation_type: String,
    /// Source to isocentre (mm).
    pub source_axis_distance: Option<f64>,
    /// MLC leaf-pair boundaries (mm at the isocentre plane, across the leaves' travel): one more than
    /// the pairs. Empty when the beam has no MLC.
    pub leaf_boundaries: Vec<f64>,
    pub control_points: Vec<ControlPoint>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    pub label: String,
    /// The patient's position on the couch (DICOM Patient Position: HFS, HFP, FFS, FFP, ...), from
    /// the first patient setup; `None` when the plan does not say.
    pub patient_position: Option<String>,
    pub frame_of_reference: Option<String>,
    /// The target prescription (Gy) of the plan's dose references: the first target site or
    /// volume, else the first target point.
    pub prescription_gy: Option<f64>,
    pub beams: Vec<Beam>,
}

/// Read an RTPLAN file. Control points carry forward what earlier ones set, as the standard says.
pub fn read_plan(path: &Path) -> Result<Plan, LoadError> {
    let fail = |problem: String| LoadError::new(path, problem);
    let obj = open(path, Extent::All).map_err(|e| LoadError::new(path, e))?;
    if sop_class(&obj) != RT_PLAN {
        return Err(fail("not an RT plan".into()));
    }
    let beams = items(&obj, tags::BEAM_SEQUENCE)
        .iter()
        .map(|beam| {
            let mut previous: Option<ControlPoint> = None;
            let control_points = items(beam, tags::CONTROL_POINT_SEQUENCE)
                .iter()
                .map(|cp| {
                    let prev = previous.as_ref();
                    let angle = |tag, old: Option<f64>| float(cp, tag).or(old).unwrap_or(0.0);
                    let mut jaws_x = prev.and_then(|p| p.jaws_x);
                    let mut jaws_y = prev.and_then(|p| p.jaws_y);
                    let mut mlc = prev.and_then(|p| p.mlc.clone());
                    for device in items(cp, tags::BEAM_LIMITING_DEVICE_POSITION_SEQUENCE) {
                        let positions =
                            floats(device, tags::LEAF_JAW_POSITIONS).unwrap_or_default();
                        match (
                            text(device, tags::RT_BEAM_LIMITING_DEVICE_TYPE).as_deref(),
                            positions.as_slice(),
                        ) {
                            (Some("X" | "ASYMX"), [a, b]) => jaws_x = Some([*a, *b]),
                            (Some("Y" | "ASYMY"), [a, b]) => jaws_y = Some([*a, *b]),
                            (Some("MLCX" | "MLCY"), _) => mlc = Some(positions),
                            _ => {}
                        }
                    }
                    let point = ControlPoint {
                        index: int(cp, tags::CONTROL_POINT_INDEX).unwrap_or(0),
                        gantry_angle: angle(tags::GANTRY_ANGLE, prev.map(|p| p.gantry_angle)),
                        collimator_angle: angle(
                            tags::BEAM_LIMITING_DEVICE_ANGLE,
                            prev.map(|p| p.collimator_angle),
                        ),
                        couch_angle: angle(
                            tags::PATIENT_SUPPORT_ANGLE,
                            prev.map(|p| p.couch_angle),
                        ),
                        isocenter: floats(cp, tags::ISOCENTER_POSITION)
                            .filter(|v| v.len() == 3)
                            .map(|v| DVec3::new(v[0], v[1], v[2]))
                            .or(prev.and_then(|p| p.isocenter)),
                        jaws_x,
                        jaws_y,
                        mlc,
                        source_to_surface_distance: float(cp, tags::SOURCE_TO_SURFACE_DISTANCE),
                    };
                    previous = Some(point.clone());
                    point
                })
                .collect();
            Beam {
                number: int(beam, tags::BEAM_NUMBER).unwrap_or(-1),
                name: text(beam, tags::BEAM_NAME).unwrap_or_default(),
                radiation_type: text(beam, tags::RADIATION_TYPE).unwrap_or_default(),
                source_axis_distance: float(beam, tags::SOURCE_AXIS_DISTANCE),
                leaf_boundaries: items(beam, tags::BEAM_LIMITING_DEVICE_SEQUENCE)
                    .iter()
                    .find(|d| {
                        matches!(
                            text(d, tags::RT_BEAM_LIMITING_DEVICE_TYPE).as_deref(),
                            Some("MLCX" | "MLCY")
                        )
                    })
                    .and_then(|d| floats(d, tags::LEAF_POSITION_BOUNDARIES))
                    .unwrap_or_default(),
                control_points,
            }
        })
        .collect();
    let targets: Vec<(String, f64)> = items(&obj, tags::DOSE_REFERENCE_SEQUENCE)
        .iter()
        .filter(|r| text(r, tags::DOSE_REFERENCE_TYPE).as_deref() == Some("TARGET"))
        .filter_map(|r| {
            Some((
                text(r, tags::DOSE_REFERENCE_STRUCTURE_TYPE).unwrap_or_default(),
                float(r, tags::TARGET_PRESCRIPTION_DOSE).filter(|d| *d > 0.0)?,
            ))
        })
        .collect();
    let prescription_gy = targets
        .iter()
        .find(|(kind, _)| kind == "SITE" || kind == "VOLUME")
        .or(targets.first())
        .map(|(_, dose)| *dose);
    Ok(Plan {
        label: text(&obj, tags::RT_PLAN_LABEL).unwrap_or_default(),
        frame_of_reference: text(&obj, tags::FRAME_OF_REFERENCE_UID),
        prescription_gy,
        patient_position: items(&obj, tags::PATIENT_SETUP_SEQUENCE)
            .first()
            .and_then(|setup| text(setup, tags::PATIENT_POSITION)),
        beams,
    })
}

/// What an RTDOSE file says about its values, beside the grid itself.
#[derive(Clone, Debug, PartialEq)]
pub struct DoseInfo {
    /// DoseUnits: GY or RELATIVE.
    pub units: String,
    /// DoseSummationType: PLAN, BEAM, FRACTION, ...
    pub summation_type: String,
    pub frame_of_reference: Option<String>,
}

const RT_DOSE: &str = "1.2.840.10008.5.1.4.1.1.481.2";

/// Read an RTDOSE file's units, summation type and frame of reference (not its pixels).
pub fn read_dose_info(path: &Path) -> Result<DoseInfo, LoadError> {
    let fail = |problem: String| LoadError::new(path, problem);
    let obj = open(path, Extent::Header).map_err(|e| LoadError::new(path, e))?;
    if sop_class(&obj) != RT_DOSE {
        return Err(fail("not an RT dose".into()));
    }
    Ok(DoseInfo {
        units: text(&obj, tags::DOSE_UNITS).unwrap_or_default(),
        summation_type: text(&obj, tags::DOSE_SUMMATION_TYPE).unwrap_or_default(),
        frame_of_reference: text(&obj, tags::FRAME_OF_REFERENCE_UID),
    })
}

/// Refuse a structure set, plan or dose in another frame of reference than the image or dose it
/// goes with: its coordinates would be silently misplaced. Objects that name no frame pass.
pub fn check_frame_of_reference(
    what: &str,
    uid: Option<&str>,
    against: &str,
    other: Option<&str>,
) -> Result<(), FrameMismatch> {
    match (uid, other) {
        (Some(a), Some(b)) if a != b => Err(FrameMismatch {
            what: what.to_string(),
            uid: a.to_string(),
            against: against.to_string(),
            other: b.to_string(),
        }),
        _ => Ok(()),
    }
}
crate::error_messages!(NoSuchRoi, FrameMismatch);
