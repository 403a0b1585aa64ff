//! What the DICOM writers share (structure sets, segmentations): the segments to write, the
//! image series they reference, new UIDs, dates, element builders and the file itself.

use crate::dicom::PatientIdentity;
use crate::error::WriteError;
use dicom_core::value::{DataSetSequence, PrimitiveValue};
use dicom_core::{DataElement, VR};
use dicom_dictionary_std::{tags, uids};
use dicom_object::InMemDicomObject;
use dicom_object::meta::FileMetaTableBuilder;
use std::path::Path;

/// One segment to write: its name, display colour and mask on the grid written on.
pub struct RoiMask<'a> {
    pub name: &'a str,
    pub colour: [u8; 3],
    pub mask: &'a [bool],
}

/// The image series the contours lie on, as a structure set references it.
#[derive(Clone, Debug, Default)]
pub struct ImageReference {
    /// FrameOfReferenceUID: the contours' coordinates are in this frame.
    pub frame_of_reference: String,
    pub study: String,
    pub series: String,
    /// (SOPClassUID, SOPInstanceUID) of the image each slice of the grid is, in slice order;
    /// empty when the grid has no DICOM images (contours then reference none).
    pub slices: Vec<(String, String)>,
    /// Copied into the structure set only when given (the user asked for identifiers).
    pub patient: Option<PatientIdentity>,
}

/// A DICOM UID no one else makes: "2.25." and 128 random bits (PS3.5 B.2).
pub fn new_uid() -> String {
    let mut bytes = [0u8; 16];
    // The OS's generator; a clock-based fallback keeps UIDs unique where it is unavailable.
    if getrandom::fill(&mut bytes).is_err() {
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos());
        bytes = (nanos ^ ((std::process::id() as u128) << 96)).to_le_bytes();
    }
    format!("2.25.{}", u128::from_le_bytes(bytes))
}

/// One element of a written object.
pub(crate) type Element = DataElement<InMemDicomObject>;

pub(crate) fn item(elements: Vec<Element>) -> InMemDicomObject {
    InMemDicomObject::from_element_iter(elements)
}

pub(crate) fn text(tag: dicom_object::Tag, vr: VR, value: &str) -> Element {
    DataElement::new(tag, vr, PrimitiveValue::from(value))
}

pub(crate) fn sequence(tag: dicom_object::Tag, items: Vec<InMemDicomObject>) -> Element {
    DataElement::new(tag, VR::SQ, DataSetSequence::from(items))
}

/// A decimal string (DS, at most 16 characters for the millimetres written) to `places` decimals,
/// without trailing zeros.
pub(crate) fn decimal(v: f64, places: usize) -> String {
    let s = format!("{v:.places$}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".into() } else { s.into() }
}

/// Decimal strings of `values`, as one multi-valued DS.
pub(crate) fn decimals(values: &[f64], places: usize) -> PrimitiveValue {
    PrimitiveValue::Strs(
        values
            .iter()
            .map(|&v| decimal(v, places))
            .collect::<Vec<_>>()
            .into(),
    )
}

/// What an object derived from `reference`'s images (a structure set, a segmentation) takes from
/// them, in a new series of `modality`: patient (empty unless given), study, frame of reference,
/// equipment, and its own series and instance numbers and study date and time.
pub(crate) fn derived_object_elements(
    reference: &ImageReference,
    modality: &str,
    series_number: &str,
    (date, time): (&str, &str),
) -> Vec<Element> {
    let patient = reference.patient.clone().unwrap_or_default();
    vec![
        text(tags::PATIENT_NAME, VR::PN, &patient.name),
        text(tags::PATIENT_ID, VR::LO, &patient.id),
        text(tags::PATIENT_BIRTH_DATE, VR::DA, &patient.birth_date),
        text(tags::PATIENT_SEX, VR::CS, ""),
        text(tags::STUDY_INSTANCE_UID, VR::UI, &reference.study),
        text(tags::STUDY_DATE, VR::DA, date),
        text(tags::STUDY_TIME, VR::TM, time),
        text(tags::STUDY_ID, VR::SH, ""),
        text(tags::ACCESSION_NUMBER, VR::SH, ""),
        text(tags::REFERRING_PHYSICIAN_NAME, VR::PN, ""),
        text(tags::MODALITY, VR::CS, modality),
        text(tags::SERIES_INSTANCE_UID, VR::UI, &new_uid()),
        text(tags::SERIES_NUMBER, VR::IS, series_number),
        text(tags::INSTANCE_NUMBER, VR::IS, "1"),
        text(tags::MANUFACTURER, VR::LO, "medxr"),
        text(
            tags::FRAME_OF_REFERENCE_UID,
            VR::UI,
            &reference.frame_of_reference,
        ),
        text(tags::POSITION_REFERENCE_INDICATOR, VR::LO, ""),
    ]
}

/// Today's DICOM DA and TM (UTC).
pub(crate) fn now() -> (String, String) {
    date_time(chrono::Utc::now())
}

/// DICOM DA and TM of a time.
fn date_time(at: chrono::DateTime<chrono::Utc>) -> (String, String) {
    (
        at.format("%Y%m%d").to_string(),
        at.format("%H%M%S").to_string(),
    )
}

/// `obj` written to `path` as explicit VR little endian with its file meta group.
pub(crate) fn write_object(
    obj: InMemDicomObject,
    path: &Path,
    sop_class: &str,
    instance: &str,
) -> Result<(), WriteError> {
    let refuse = |problem: String| WriteError::refused(path, problem);
    obj.with_meta(
        FileMetaTableBuilder::new()
            .transfer_syntax(uids::EXPLICIT_VR_LITTLE_ENDIAN)
            .media_storage_sop_class_uid(sop_class)
            .media_storage_sop_instance_uid(instance),
    )
    .map_err(|e| refuse(format!("cannot build the file meta group: {e}")))?
    .write_to_file(path)
    .map_err(|e| refuse(format!("cannot write: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dates_and_times_are_dicom_text() {
        let at = |seconds| chrono::DateTime::from_timestamp(seconds, 0).unwrap();
        assert_eq!(date_time(at(0)), ("19700101".into(), "000000".into()));
        // 2026-12-18 10:17:59 UTC.
        assert_eq!(
            date_time(at(1_797_589_079)),
            ("20261218".into(), "101759".into())
        );
    }

    #[test]
    fn decimal_strings_fit_ds() {
        assert_eq!(decimal(-12.5, 4), "-12.5");
        assert_eq!(decimal(3.0, 4), "3");
        assert_eq!(decimal(-0.00001, 4), "0");
        assert!(decimal(-123456.78912, 4).len() <= 16);
    }
}
