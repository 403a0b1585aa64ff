//! Radiotherapy simulation on CT: beams in patient coordinates (IEC 61217), DRRs, body masks
//! and surfaces, source-to-skin distance, the light field on the skin and respiration-artifact
//! smoothing of the body surface (after the CT-simulation paper in `shared/papers`).

pub mod beam;
pub mod body;
pub mod drr;
pub mod dvh;
pub mod plan;
pub mod respiration;
pub mod skin;
pub mod structures;

#[cfg(feature = "plugin")]
pub mod plugin;
