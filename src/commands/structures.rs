//! `medxr export-structures`: segments written as a DICOM RT structure set or a DICOM SEG on
//! a CT.

use crate::cli::{ExportStructuresArgs, StructuresFormat};
use medxr_volume::Format;
use medxr_volume::dicom_out::{ImageReference, RoiMask, new_uid};
use medxr_volume::rt_write::write_structure_set;

pub fn export(args: &ExportStructuresArgs) -> Result<String, String> {
    let overwrites = |input: &std::path::Path| super::overwrites(&args.out, input);
    if overwrites(&args.ct) || overwrites(&args.segmentation) {
        return Err(format!(
            "{}: refusing to overwrite an input",
            args.out.display()
        ));
    }
    let is_dicom =
        medxr_volume::load::detect_format(&args.ct).map_err(String::from)? == Format::Dicom;
    if args.format == StructuresFormat::Seg && !is_dicom {
        return Err(format!(
            "{}: a segmentation derives from its images, and this CT is not a DICOM series",
            args.ct.display()
        ));
    }
    let mut notes = Vec::new();
    // A DICOM CT is scanned once: its series gives the grid and what the set references.
    let (ct, patient, mut reference) = if is_dicom {
        let all = medxr_volume::dicom::scan(&args.ct).map_err(String::from)?;
        let series = medxr_volume::load::choose_series(&all, args.series.as_deref(), &args.ct)
            .map_err(String::from)?;
        let stacked = medxr_volume::dicom::read_series(series, None).map_err(String::from)?;
        for warning in &stacked.warnings {
            eprintln!("medxr: warning: {warning}");
        }
        let reference = medxr_volume::dicom::image_reference(series).map_err(String::from)?;
        if reference.slices.is_empty() {
            notes.push(
                "the CT's slices are not one image each (filled in, regularised or frames): contours reference no images"
                    .to_string(),
            );
        }
        if reference.frame_of_reference.is_empty() {
            return Err(format!(
                "{}: the CT has no FrameOfReferenceUID to place contours in",
                args.ct.display()
            ));
        }
        (stacked.volume, Some(series.patient.clone()), reference)
    } else {
        notes.push(format!(
            "{} is not DICOM: the set gets a new frame of reference and study, and references no images",
            args.ct.display()
        ));
        let reference = ImageReference {
            frame_of_reference: new_uid(),
            study: new_uid(),
            series: new_uid(),
            ..ImageReference::default()
        };
        (
            crate::load_volume(crate::Source::path(args.ct.clone()))?,
            None,
            reference,
        )
    };
    if args.with_patient_identity {
        reference.patient = patient;
    }
    let labels = medxr_segmentation::io::read_labels(&args.segmentation, Some(&ct.geometry))
        .map_err(String::from)?;
    let chosen: Vec<_> = if args.segments.is_empty() {
        labels.segments().to_vec()
    } else {
        args.segments
            .iter()
            .map(|name| {
                labels.segment_named(name).cloned().ok_or_else(|| {
                    let names: Vec<&str> =
                        labels.segments().iter().map(|s| s.name.as_str()).collect();
                    format!(
                        "{}: no segment {name:?}; it has {}",
                        args.segmentation.display(),
                        names.join(", ")
                    )
                })
            })
            .collect::<Result<_, _>>()?
    };
    if chosen.is_empty() {
        return Err(format!(
            "{}: no segments to write",
            args.segmentation.display()
        ));
    }
    let masks: Vec<Vec<bool>> = chosen.iter().map(|s| labels.mask(s.value)).collect();
    let rois: Vec<RoiMask> = chosen
        .iter()
        .zip(&masks)
        .map(|(s, mask)| RoiMask {
            name: &s.name,
            colour: s.color.map(|c| (c.clamp(0.0, 1.0) * 255.0).round() as u8),
            mask,
        })
        .collect();
    let line = |e: medxr_volume::error::WriteError| medxr_volume::error::error_line(&e);
    let (count, what) = match args.format {
        StructuresFormat::Rtstruct => (
            write_structure_set(&args.out, &ct.geometry, &rois, &reference, &args.label)
                .map_err(line)?,
            "contours",
        ),
        StructuresFormat::Seg => (
            medxr_volume::dicom_seg::write(&args.out, &ct.geometry, &rois, &reference)
                .map_err(line)?,
            "frames",
        ),
    };
    let mut report = vec![format!(
        "wrote {count} {what} of {} segments to {} (frame of reference {}, {} images referenced)",
        rois.len(),
        args.out.display(),
        reference.frame_of_reference,
        reference.slices.len()
    )];
    report.extend(notes.into_iter().map(|n| format!("note: {n}")));
    Ok(report.join("\n"))
}
