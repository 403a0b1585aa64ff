//! DICOM Segmentation objects (binary and fractional): their segments (label, colour, category
//! and type) and frames, each frame a plane of one segment placed by its own position, put on a
//! grid (the source series', or one the frames span).

use crate::dicom::{
    Extent, first_item as first, float, floats, frame_bits, functional, int, native_pixel_bytes,
    open, text,
};
use crate::error::LoadError;
use crate::geometry::Geometry;
use crate::rt::items;
use dicom_dictionary_std::tags;
use dicom_object::mem::InMemDicomObject;
use glam::{DMat3, DVec3};
use std::path::Path;

pub const SEGMENTATION_STORAGE: &str = "1.2.840.10008.5.1.4.1.1.66.4";

/// One segment as the object describes it.
#[derive(Clone, Debug, PartialEq)]
pub struct SegDescription {
    /// SegmentNumber (1-based; frames reference it).
    pub number: u16,
    pub label: String,
    /// sRGB in [0, 1], from RecommendedDisplayCIELabValue (grey when absent).
    pub colour: [f32; 3],
    /// SegmentedPropertyCategoryCodeSequence's and ...TypeCodeSequence's CodeMeaning.
    pub category: String,
    pub kind: String,
}

/// A frame: the plane of one segment at a position.
#[derive(Clone, Debug)]
struct Frame {
    segment: u16,
    position: DVec3,
}

/// A DICOM SEG read: its segments and, on a grid, which voxels each covers.
#[derive(Clone, Debug)]
pub struct DicomSegmentation {
    pub segments: Vec<SegDescription>,
    /// FrameOfReferenceUID, to check against the image it is put on.
    pub frame_of_reference: Option<String>,
    /// BINARY or FRACTIONAL (the latter's values are thresholded at half their maximum).
    pub fractional: bool,
    rows: usize,
    columns: usize,
    row_dir: DVec3,
    col_dir: DVec3,
    pixel_spacing: [f64; 2],
    slice_spacing: Option<f64>,
    frames: Vec<Frame>,
    /// Each frame's pixels, inside (true) or not.
    planes: Vec<Vec<bool>>,
}

/// DICOM's CIELab (PS3.3 C.10.7.1.1: L* 0..100 and a*, b* -128..127 scaled to 0..65535, D65)
/// to sRGB in [0, 1].
pub fn cielab_to_srgb(lab: [u16; 3]) -> [f32; 3] {
    let l = lab[0] as f64 * 100.0 / 65535.0;
    let a = lab[1] as f64 * 255.0 / 65535.0 - 128.0;
    let b = lab[2] as f64 * 255.0 / 65535.0 - 128.0;
    let fy = (l + 16.0) / 116.0;
    let (fx, fz) = (fy + a / 500.0, fy - b / 200.0);
    let inverse = |t: f64| {
        if t > 6.0 / 29.0 {
            t * t * t
        } else {
            3.0 * (6.0f64 / 29.0).powi(2) * (t - 4.0 / 29.0)
        }
    };
    let (x, y, z) = (0.95047 * inverse(fx), inverse(fy), 1.08883 * inverse(fz));
    let linear = [
        3.2406 * x - 1.5372 * y - 0.4986 * z,
        -0.9689 * x + 1.8758 * y + 0.0415 * z,
        0.0557 * x - 0.2040 * y + 1.0570 * z,
    ];
    linear.map(|c| {
        let c = c.clamp(0.0, 1.0);
        let s = if c <= 0.0031308 {
            12.92 * c
        } else {
            1.055 * c.powf(1.0 / 2.4) - 0.055
        };
        s as f32
    })
}

/// Whether `path` is a DICOM Segmentation object.
pub fn is_segmentation(path: &Path) -> bool {
    open(path, Extent::Header)
        .ok()
        .and_then(|obj| text(&obj, tags::SOP_CLASS_UID))
        .is_some_and(|uid| uid == SEGMENTATION_STORAGE)
}

/// Read a DICOM SEG: its segments and frames (uncompressed binary or fractional pixels).
pub fn read(path: &Path) -> Result<DicomSegmentation, LoadError> {
    let fail = |problem: String| LoadError::new(path, problem);
    let obj = open(path, Extent::All).map_err(|e| LoadError::new(path, e))?;
    if text(&obj, tags::SOP_CLASS_UID).as_deref() != Some(SEGMENTATION_STORAGE) {
        return Err(fail("not a DICOM Segmentation object".into()));
    }
    let fractional = match text(&obj, tags::SEGMENTATION_TYPE).as_deref() {
        Some("BINARY") | None => false,
        Some("FRACTIONAL") => true,
        Some(other) => {
            return Err(fail(format!(
                "SegmentationType {other:?} is not BINARY or FRACTIONAL"
            )));
        }
    };
    let segments: Vec<SegDescription> = items(&obj, tags::SEGMENT_SEQUENCE)
        .iter()
        .map(|s| {
            let meaning = |sequence| {
                first(s, sequence)
                    .and_then(|c| text(c, tags::CODE_MEANING))
                    .unwrap_or_default()
            };
            let lab = s
                .element_opt(tags::RECOMMENDED_DISPLAY_CIE_LAB_VALUE)
                .ok()
                .flatten()
                .and_then(|e| e.to_multi_int::<u16>().ok())
                .filter(|v| v.len() == 3);
            SegDescription {
                number: int(s, tags::SEGMENT_NUMBER).unwrap_or(0) as u16,
                label: text(s, tags::SEGMENT_LABEL).unwrap_or_default(),
                colour: lab.map_or([0.5; 3], |v| cielab_to_srgb([v[0], v[1], v[2]])),
                category: meaning(tags::SEGMENTED_PROPERTY_CATEGORY_CODE_SEQUENCE),
                kind: meaning(tags::SEGMENTED_PROPERTY_TYPE_CODE_SEQUENCE),
            }
        })
        .collect();
    if segments.is_empty() {
        return Err(fail("a segmentation without segments".into()));
    }
    let (rows, columns) = match (int(&obj, tags::ROWS), int(&obj, tags::COLUMNS)) {
        (Some(r), Some(c)) if r > 0 && c > 0 => (r as usize, c as usize),
        _ => return Err(fail("no Rows and Columns".into())),
    };
    let count = int(&obj, tags::NUMBER_OF_FRAMES).unwrap_or(1).max(1) as usize;
    let shared = first(&obj, tags::SHARED_FUNCTIONAL_GROUPS_SEQUENCE);
    let per_frame = items(&obj, tags::PER_FRAME_FUNCTIONAL_GROUPS_SEQUENCE);
    if per_frame.len() < count {
        return Err(fail(format!(
            "{} per-frame functional groups for {count} frames: frames without a segment and a position cannot be placed",
            per_frame.len()
        )));
    }
    let orientation = functional(
        per_frame.first(),
        shared,
        &obj,
        tags::PLANE_ORIENTATION_SEQUENCE,
        |o| floats(o, tags::IMAGE_ORIENTATION_PATIENT).filter(|v| v.len() == 6),
    )
    .ok_or_else(|| fail("no ImageOrientationPatient".into()))?;
    let spacing = functional(
        per_frame.first(),
        shared,
        &obj,
        tags::PIXEL_MEASURES_SEQUENCE,
        |o| floats(o, tags::PIXEL_SPACING).filter(|v| v.len() == 2),
    )
    .ok_or_else(|| fail("no PixelSpacing".into()))?;
    let slice_spacing = functional(
        per_frame.first(),
        shared,
        &obj,
        tags::PIXEL_MEASURES_SEQUENCE,
        |o| float(o, tags::SPACING_BETWEEN_SLICES).filter(|s| *s > 0.0),
    );
    let frames = per_frame[..count]
        .iter()
        .enumerate()
        .map(|(n, group)| {
            let segment = first(group, tags::SEGMENT_IDENTIFICATION_SEQUENCE)
                .and_then(|s| int(s, tags::REFERENCED_SEGMENT_NUMBER))
                .ok_or_else(|| fail(format!("frame {n} names no segment")))?;
            if !segments.iter().any(|s| s.number as i64 == segment) {
                return Err(fail(format!(
                    "frame {n} is of segment {segment}, which is not described"
                )));
            }
            let position = first(group, tags::PLANE_POSITION_SEQUENCE)
                .and_then(|p| floats(p, tags::IMAGE_POSITION_PATIENT))
                .filter(|v| v.len() == 3)
                .ok_or_else(|| fail(format!("frame {n} has no ImagePositionPatient")))?;
            Ok(Frame {
                segment: segment as u16,
                position: DVec3::new(position[0], position[1], position[2]),
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let bits = int(&obj, tags::BITS_ALLOCATED).unwrap_or(1);
    let data = native_pixel_bytes(&obj).ok_or_else(|| {
        fail("no uncompressed pixel data (compressed segmentations are not read)".into())
    })?;
    let plane = rows * columns;
    let maximum = int(&obj, tags::MAXIMUM_FRACTIONAL_VALUE)
        .unwrap_or(255)
        .max(1) as f64;
    let planes = (0..count)
        .map(|f| match (bits, fractional) {
            (1, false) => Ok(frame_bits(&data, f, plane)
                .ok_or_else(|| fail(format!("frame {f} lies past the pixel data")))?
                .collect()),
            (8, true) => {
                let bytes = data
                    .get(f * plane..(f + 1) * plane)
                    .ok_or_else(|| fail(format!("frame {f} lies past the pixel data")))?;
                Ok(bytes.iter().map(|&v| v as f64 >= 0.5 * maximum).collect())
            }
            _ => Err(fail(format!(
                "{bits}-bit pixels in a {} segmentation",
                if fractional { "FRACTIONAL" } else { "BINARY" }
            ))),
        })
        .collect::<Result<Vec<Vec<bool>>, _>>()?;
    let row_dir = DVec3::new(orientation[0], orientation[1], orientation[2]).normalize();
    let col_dir = DVec3::new(orientation[3], orientation[4], orientation[5]).normalize();
    Ok(DicomSegmentation {
        segments,
        frame_of_reference: text(&obj, tags::FRAME_OF_REFERENCE_UID),
        fractional,
        rows,
        columns,
        row_dir,
        col_dir,
        pixel_spacing: [spacing[1], spacing[0]],
        slice_spacing,
        frames,
        planes,
    })
}

impl DicomSegmentation {
    /// The grid the frames span: their rows, columns and pixel spacing, the planes from the
    /// lowest to the highest frame position along the normal, SpacingBetweenSlices apart (else
    /// the smallest gap between positions, else 1 mm).
    pub fn own_grid(&self) -> Result<Geometry, String> {
        let normal = self.row_dir.cross(self.col_dir).normalize();
        let mut depths: Vec<f64> = self.frames.iter().map(|f| f.position.dot(normal)).collect();
        depths.sort_by(f64::total_cmp);
        depths.dedup_by(|a, b| (*a - *b).abs() < 1e-3);
        let gap = depths
            .windows(2)
            .map(|w| w[1] - w[0])
            .fold(f64::INFINITY, f64::min);
        let step = self
            .slice_spacing
            .unwrap_or(if gap.is_finite() { gap } else { 1.0 });
        let first = self
            .frames
            .iter()
            .min_by(|a, b| a.position.dot(normal).total_cmp(&b.position.dot(normal)))
            .expect("frames");
        let slices = ((depths[depths.len() - 1] - depths[0]) / step).round() as usize + 1;
        Geometry::new(
            [self.columns, self.rows, slices],
            DVec3::new(self.pixel_spacing[0], self.pixel_spacing[1], step),
            first.position,
            DMat3::from_cols(self.row_dir, self.col_dir, normal),
        )
        .map_err(|e| e.to_string())
    }

    /// The segments on `grid` as one label value a voxel, each segment's its SegmentNumber:
    /// every frame pixel's centre goes to the nearest voxel. An error when segments overlap (one
    /// segment a voxel) or segmented pixels fall outside the grid (it is not this image's).
    pub fn labels_on(&self, grid: &Geometry) -> Result<Vec<u8>, String> {
        let mut labels = vec![0u8; grid.voxel_count()];
        let mut outside = 0;
        for (frame, plane) in self.frames.iter().zip(&self.planes) {
            let value = u8::try_from(frame.segment)
                .ok()
                .filter(|&v| v > 0)
                .ok_or_else(|| format!("segment number {} is outside 1-255", frame.segment))?;
            for (n, _) in plane.iter().enumerate().filter(|(_, v)| **v) {
                let (c, r) = ((n % self.columns) as f64, (n / self.columns) as f64);
                let lps = frame.position
                    + self.row_dir * (c * self.pixel_spacing[0])
                    + self.col_dir * (r * self.pixel_spacing[1]);
                let Some([i, j, k]) = grid.nearest_voxel(lps) else {
                    outside += 1;
                    continue;
                };
                let label = &mut labels[grid.linear_index(i, j, k)];
                if *label != 0 && *label != value {
                    let name = |v: u8| {
                        self.segments
                            .iter()
                            .find(|s| s.number == v as u16)
                            .map_or(String::new(), |s| s.label.clone())
                    };
                    return Err(format!(
                        "segments {:?} and {:?} overlap; medxr keeps one segment a voxel",
                        name(*label),
                        name(value)
                    ));
                }
                *label = value;
            }
        }
        if outside > 0 {
            return Err(format!(
                "{outside} segmented pixels lie outside the grid: the segmentation is not of this image"
            ));
        }
        Ok(labels)
    }

    /// The segments as a label volume on the grid their frames span.
    pub fn to_volume(&self, path: &Path) -> Result<crate::Volume, LoadError> {
        let fail = |problem: String| LoadError::new(path, problem);
        let grid = self.own_grid().map_err(fail)?;
        let labels = self.labels_on(&grid).map_err(fail)?;
        let [nx, ny, nz] = grid.size;
        crate::Volume::new(
            grid,
            crate::Voxels::U8(labels),
            crate::Rescale::IDENTITY,
            crate::Modality::Other,
            format!(
                "DICOM SEG, {nx}x{ny}x{nz}, {} segments ({})",
                self.segments.len(),
                if self.fractional {
                    "fractional"
                } else {
                    "binary"
                }
            ),
        )
        .map_err(|e| fail(e.to_string()))
    }
}

/// sRGB in [0, 1] to DICOM's CIELab (D65), the inverse of [`cielab_to_srgb`].
pub fn srgb_to_cielab(rgb: [f32; 3]) -> [u16; 3] {
    let linear = rgb.map(|c| {
        let c = (c as f64).clamp(0.0, 1.0);
        if c <= 0.04045 {
            c / 12.92
        } else {
            ((c + 0.055) / 1.055).powf(2.4)
        }
    });
    let [r, g, b] = linear;
    let x = (0.4124 * r + 0.3576 * g + 0.1805 * b) / 0.95047;
    let y = 0.2126 * r + 0.7152 * g + 0.0722 * b;
    let z = (0.0193 * r + 0.1192 * g + 0.9505 * b) / 1.08883;
    let f = |t: f64| {
        if t > (6.0f64 / 29.0).powi(3) {
            t.cbrt()
        } else {
            t / (3.0 * (6.0f64 / 29.0).powi(2)) + 4.0 / 29.0
        }
    };
    let (fx, fy, fz) = (f(x), f(y), f(z));
    let (l, a, bb) = (116.0 * fy - 16.0, 500.0 * (fx - fy), 200.0 * (fy - fz));
    [
        (l * 65535.0 / 100.0).round().clamp(0.0, 65535.0) as u16,
        ((a + 128.0) * 65535.0 / 255.0).round().clamp(0.0, 65535.0) as u16,
        ((bb + 128.0) * 65535.0 / 255.0).round().clamp(0.0, 65535.0) as u16,
    ]
}

/// Write `rois` (masks on `geometry`, the referenced series' grid, one image a slice) as a
/// binary DICOM Segmentation: one frame per segment and slice it covers, each derived from that
/// slice's image. Returns the number of frames.
pub fn write(
    path: &Path,
    geometry: &Geometry,
    rois: &[crate::dicom_out::RoiMask],
    reference: &crate::dicom_out::ImageReference,
) -> Result<usize, crate::error::WriteError> {
    use crate::dicom_out::{
        decimals, derived_object_elements, item, new_uid, now, sequence, text, write_object,
    };
    use dicom_core::value::PrimitiveValue;
    use dicom_core::{DataElement, VR};
    let refuse = |problem: String| crate::error::WriteError::refused(path, problem);
    let [nx, ny, nz] = geometry.size;
    if reference.slices.len() != nz {
        return Err(refuse(format!(
            "a segmentation derives from its images: the grid's {nz} slices need one image each (the series gives {})",
            reference.slices.len()
        )));
    }
    if let Some(roi) = rois.iter().find(|r| r.mask.len() != geometry.voxel_count()) {
        return Err(refuse(format!(
            "segment {:?} has {} voxels for a grid of {}",
            roi.name,
            roi.mask.len(),
            geometry.voxel_count()
        )));
    }
    let code = |value: &str, scheme: &str, meaning: &str| {
        item(vec![
            text(tags::CODE_VALUE, VR::SH, value),
            text(tags::CODING_SCHEME_DESIGNATOR, VR::SH, scheme),
            text(tags::CODE_MEANING, VR::LO, meaning),
        ])
    };
    let instance = new_uid();
    let organisation = new_uid();
    let (date, time) = now();

    // Frames: each segment's slices that hold any of it, in segment then slice order.
    let mut frames: Vec<(usize, usize)> = Vec::new();
    for (s, roi) in rois.iter().enumerate() {
        for k in 0..nz {
            if roi.mask[k * nx * ny..(k + 1) * nx * ny].iter().any(|&v| v) {
                frames.push((s, k));
            }
        }
    }
    if frames.is_empty() {
        return Err(refuse("every segment is empty".into()));
    }
    let mut bits = vec![0u8; (frames.len() * nx * ny).div_ceil(8)];
    for (f, &(s, k)) in frames.iter().enumerate() {
        let plane = &rois[s].mask[k * nx * ny..(k + 1) * nx * ny];
        for (n, _) in plane.iter().enumerate().filter(|(_, v)| **v) {
            let bit = f * nx * ny + n;
            bits[bit / 8] |= 1 << (bit % 8);
        }
    }
    if bits.len() % 2 == 1 {
        bits.push(0);
    }
    let (row_dir, col_dir) = (geometry.direction.col(0), geometry.direction.col(1));
    let per_frame: Vec<InMemDicomObject> = frames
        .iter()
        .map(|&(s, k)| {
            let (class, image) = &reference.slices[k];
            let position = geometry.index_to_lps(DVec3::new(0.0, 0.0, k as f64));
            item(vec![
                sequence(
                    tags::DERIVATION_IMAGE_SEQUENCE,
                    vec![item(vec![
                        sequence(
                            tags::SOURCE_IMAGE_SEQUENCE,
                            vec![item(vec![
                                text(tags::REFERENCED_SOP_CLASS_UID, VR::UI, class),
                                text(tags::REFERENCED_SOP_INSTANCE_UID, VR::UI, image),
                                // The frame is on its image's own pixels.
                                text(tags::SPATIAL_LOCATIONS_PRESERVED, VR::CS, "YES"),
                                sequence(
                                    tags::PURPOSE_OF_REFERENCE_CODE_SEQUENCE,
                                    vec![code(
                                        "121322",
                                        "DCM",
                                        "Source image for image processing operation",
                                    )],
                                ),
                            ])],
                        ),
                        sequence(
                            tags::DERIVATION_CODE_SEQUENCE,
                            vec![code("113076", "DCM", "Segmentation")],
                        ),
                    ])],
                ),
                sequence(
                    tags::FRAME_CONTENT_SEQUENCE,
                    vec![item(vec![DataElement::new(
                        tags::DIMENSION_INDEX_VALUES,
                        VR::UL,
                        PrimitiveValue::U32(vec![s as u32 + 1, k as u32 + 1].into()),
                    )])],
                ),
                sequence(
                    tags::PLANE_POSITION_SEQUENCE,
                    vec![item(vec![DataElement::new(
                        tags::IMAGE_POSITION_PATIENT,
                        VR::DS,
                        decimals(&position.to_array(), 6),
                    )])],
                ),
                sequence(
                    tags::SEGMENT_IDENTIFICATION_SEQUENCE,
                    vec![item(vec![DataElement::new(
                        tags::REFERENCED_SEGMENT_NUMBER,
                        VR::US,
                        PrimitiveValue::from(s as u16 + 1),
                    )])],
                ),
            ])
        })
        .collect();
    let segments: Vec<InMemDicomObject> = rois
        .iter()
        .enumerate()
        .map(|(s, roi)| {
            let lab = srgb_to_cielab(roi.colour.map(|c| c as f32 / 255.0));
            item(vec![
                sequence(
                    tags::SEGMENTED_PROPERTY_CATEGORY_CODE_SEQUENCE,
                    vec![code("85756007", "SCT", "Tissue")],
                ),
                DataElement::new(
                    tags::SEGMENT_NUMBER,
                    VR::US,
                    PrimitiveValue::from(s as u16 + 1),
                ),
                text(tags::SEGMENT_LABEL, VR::LO, roi.name),
                text(tags::SEGMENT_ALGORITHM_TYPE, VR::CS, "SEMIAUTOMATIC"),
                text(tags::SEGMENT_ALGORITHM_NAME, VR::LO, "medxr"),
                DataElement::new(
                    tags::RECOMMENDED_DISPLAY_CIE_LAB_VALUE,
                    VR::US,
                    PrimitiveValue::U16(lab.to_vec().into()),
                ),
                sequence(
                    tags::SEGMENTED_PROPERTY_TYPE_CODE_SEQUENCE,
                    vec![code("85756007", "SCT", "Tissue")],
                ),
            ])
        })
        .collect();
    let dimension = |pointer: u32, group: u32| {
        let at =
            |t: u32| PrimitiveValue::Tags(vec![dicom_core::Tag((t >> 16) as u16, t as u16)].into());
        item(vec![
            text(tags::DIMENSION_ORGANIZATION_UID, VR::UI, &organisation),
            DataElement::new(tags::DIMENSION_INDEX_POINTER, VR::AT, at(pointer)),
            DataElement::new(tags::FUNCTIONAL_GROUP_POINTER, VR::AT, at(group)),
        ])
    };
    let spacing = geometry.spacing;
    let mut obj = InMemDicomObject::new_empty();
    for element in [
        text(tags::IMAGE_TYPE, VR::CS, "DERIVED\\PRIMARY"),
        text(tags::SOP_CLASS_UID, VR::UI, SEGMENTATION_STORAGE),
        text(tags::SOP_INSTANCE_UID, VR::UI, &instance),
        text(tags::SERIES_DATE, VR::DA, &date),
        text(tags::CONTENT_DATE, VR::DA, &date),
        text(tags::SERIES_TIME, VR::TM, &time),
        text(tags::CONTENT_TIME, VR::TM, &time),
        text(tags::SERIES_DESCRIPTION, VR::LO, "Segmentation"),
        text(tags::MANUFACTURER_MODEL_NAME, VR::LO, "medxr"),
        sequence(
            tags::REFERENCED_SERIES_SEQUENCE,
            vec![item(vec![
                sequence(
                    tags::REFERENCED_INSTANCE_SEQUENCE,
                    reference
                        .slices
                        .iter()
                        .map(|(class, image)| {
                            item(vec![
                                text(tags::REFERENCED_SOP_CLASS_UID, VR::UI, class),
                                text(tags::REFERENCED_SOP_INSTANCE_UID, VR::UI, image),
                            ])
                        })
                        .collect(),
                ),
                text(tags::SERIES_INSTANCE_UID, VR::UI, &reference.series),
            ])],
        ),
        text(tags::DEVICE_SERIAL_NUMBER, VR::LO, "0"),
        text(tags::SOFTWARE_VERSIONS, VR::LO, env!("CARGO_PKG_VERSION")),
        sequence(
            tags::DIMENSION_ORGANIZATION_SEQUENCE,
            vec![item(vec![text(
                tags::DIMENSION_ORGANIZATION_UID,
                VR::UI,
                &organisation,
            )])],
        ),
        sequence(
            tags::DIMENSION_INDEX_SEQUENCE,
            vec![
                dimension(0x0062_000B, 0x0062_000A),
                dimension(0x0020_0032, 0x0020_9113),
            ],
        ),
        DataElement::new(tags::SAMPLES_PER_PIXEL, VR::US, PrimitiveValue::from(1u16)),
        text(tags::PHOTOMETRIC_INTERPRETATION, VR::CS, "MONOCHROME2"),
        text(tags::NUMBER_OF_FRAMES, VR::IS, &frames.len().to_string()),
        DataElement::new(tags::ROWS, VR::US, PrimitiveValue::from(ny as u16)),
        DataElement::new(tags::COLUMNS, VR::US, PrimitiveValue::from(nx as u16)),
        DataElement::new(tags::BITS_ALLOCATED, VR::US, PrimitiveValue::from(1u16)),
        DataElement::new(tags::BITS_STORED, VR::US, PrimitiveValue::from(1u16)),
        DataElement::new(tags::HIGH_BIT, VR::US, PrimitiveValue::from(0u16)),
        DataElement::new(
            tags::PIXEL_REPRESENTATION,
            VR::US,
            PrimitiveValue::from(0u16),
        ),
        text(tags::LOSSY_IMAGE_COMPRESSION, VR::CS, "00"),
        text(tags::SEGMENTATION_TYPE, VR::CS, "BINARY"),
        text(tags::CONTENT_LABEL, VR::CS, "MEDXR"),
        text(
            tags::CONTENT_DESCRIPTION,
            VR::LO,
            "Segments exported by medxr",
        ),
        text(tags::CONTENT_CREATOR_NAME, VR::PN, ""),
        sequence(tags::SEGMENT_SEQUENCE, segments),
        sequence(
            tags::SHARED_FUNCTIONAL_GROUPS_SEQUENCE,
            vec![item(vec![
                sequence(
                    tags::PLANE_ORIENTATION_SEQUENCE,
                    vec![item(vec![DataElement::new(
                        tags::IMAGE_ORIENTATION_PATIENT,
                        VR::DS,
                        decimals(
                            &[
                                row_dir.x, row_dir.y, row_dir.z, col_dir.x, col_dir.y, col_dir.z,
                            ],
                            6,
                        ),
                    )])],
                ),
                sequence(
                    tags::PIXEL_MEASURES_SEQUENCE,
                    vec![item(vec![
                        DataElement::new(tags::SLICE_THICKNESS, VR::DS, decimals(&[spacing.z], 6)),
                        DataElement::new(
                            tags::SPACING_BETWEEN_SLICES,
                            VR::DS,
                            decimals(&[spacing.z], 6),
                        ),
                        DataElement::new(
                            tags::PIXEL_SPACING,
                            VR::DS,
                            decimals(&[spacing.y, spacing.x], 6),
                        ),
                    ])],
                ),
            ])],
        ),
        sequence(tags::PER_FRAME_FUNCTIONAL_GROUPS_SEQUENCE, per_frame),
        DataElement::new(tags::PIXEL_DATA, VR::OB, PrimitiveValue::U8(bits.into())),
    ]
    .into_iter()
    .chain(derived_object_elements(
        reference,
        "SEG",
        "300",
        (&date, &time),
    )) {
        obj.put(element);
    }
    write_object(obj, path, SEGMENTATION_STORAGE, &instance)?;
    Ok(frames.len())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cielab_and_srgb_convert_both_ways() {
        // White is L* 100, a* = b* = 0 (DICOM's 32896 for zero chroma), to the sRGB matrices'
        // four digits (a few of 65535).
        let white = srgb_to_cielab([1.0, 1.0, 1.0]);
        assert_eq!(white[0], 65535);
        assert!(
            white[1].abs_diff(32896) <= 4 && white[2].abs_diff(32896) <= 4,
            "{white:?}"
        );
        for rgb in [[0.8, 0.2, 0.1], [0.1, 0.6, 0.3], [0.5, 0.5, 0.9]] {
            let back = cielab_to_srgb(srgb_to_cielab(rgb));
            assert!(
                (0..3).all(|c| (back[c] - rgb[c]).abs() < 0.01),
                "{rgb:?} -> {back:?}"
            );
        }
    }
}
