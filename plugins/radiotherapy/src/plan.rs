//! Beams of an RT plan as the simulation uses them: pose, aperture and the plan's own SSD.

use crate::beam::{Aperture, BeamError, BeamPose, PatientPosition, beam_at};
use medxr_volume::rt::Plan;

#[derive(Clone, Debug, PartialEq)]
pub struct PlannedBeam {
    pub number: i64,
    pub name: String,
    pub pose: BeamPose,
    pub aperture: Aperture,
    /// The planning system's SourceToSurfaceDistance at this control point, when stored.
    pub plan_ssd: Option<f64>,
}

/// Every beam of `plan` at control point `control_point` (0: the first, where the field is set).
/// A plan that does not say how the patient lies is taken as head first supine.
pub fn planned_beams(plan: &Plan, control_point: usize) -> Result<Vec<PlannedBeam>, BeamError> {
    let position = match plan.patient_position.as_deref() {
        Some(code) => PatientPosition::from_dicom(code)?,
        None => PatientPosition::HeadFirstSupine,
    };
    if plan.beams.is_empty() {
        return Err(BeamError::NoBeams);
    }
    plan.beams
        .iter()
        .map(|beam| {
            let (pose, aperture) = beam_at(beam, control_point, position)?;
            Ok(PlannedBeam {
                number: beam.number,
                name: beam.name.clone(),
                pose,
                aperture,
                plan_ssd: beam.control_points[control_point].source_to_surface_distance,
            })
        })
        .collect()
}
