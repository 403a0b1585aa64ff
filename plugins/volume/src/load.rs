//! Opening any supported file or folder: the format is chosen by content first, file name second.

use crate::colour::ScalarOf;
use crate::dicom;
use crate::error::LoadError;
use crate::volume::Volume;
use std::io::Read;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};

/// What to pick from a source that holds more than one volume.
#[derive(Clone, Debug, Default)]
pub struct LoadOptions {
    /// 0-based frame of a 4D NIfTI.
    pub frame: usize,
    /// DICOM series to read (its id as listed); default: the series with the most slices.
    pub series: Option<String>,
    /// Counts the files read, for progress bars.
    pub progress: Option<Arc<Progress>>,
    /// For colour volumes, what the scalar voxels hold (the luminance unless a channel is asked
    /// for); asking a greyscale volume for a channel is an error.
    pub scalar: ScalarOf,
}

/// Files done out of files to read; updated from the loader's threads.
#[derive(Debug, Default)]
pub struct Progress {
    pub done: AtomicUsize,
    pub total: AtomicUsize,
}

impl Progress {
    /// (done, total) as last published.
    pub fn get(&self) -> (usize, usize) {
        (
            self.done.load(Ordering::Relaxed),
            self.total.load(Ordering::Relaxed),
        )
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    Nrrd,
    Nifti,
    Dicom,
    MetaImage,
}

/// A DICOM series as listed to the user (no patient identifiers).
#[derive(Clone, Debug, PartialEq)]
pub struct SeriesSummary {
    pub id: String,
    pub description: String,
    pub modality: String,
    pub slices: usize,
}

/// A loaded volume with what was found beside it.
pub struct Loaded {
    pub volume: Volume,
    /// `None` for a volume made in memory (the phantom).
    pub format: Option<Format>,
    /// Every series in a DICOM source; empty for other formats.
    pub series: Vec<SeriesSummary>,
    /// The id of the series read, for DICOM.
    pub chosen_series: Option<String>,
    pub warnings: Vec<String>,
    pub patient: Option<dicom::PatientIdentity>,
    /// The DICOM series' FrameOfReferenceUID (other formats carry none).
    pub frame_of_reference: Option<String>,
}

impl Loaded {
    /// A volume that did not come from a file.
    pub fn generated(volume: Volume) -> Self {
        Self {
            volume,
            format: None,
            series: Vec::new(),
            chosen_series: None,
            warnings: Vec::new(),
            patient: None,
            frame_of_reference: None,
        }
    }
}

/// Identify the format from the first bytes (gzip is looked through for NIfTI) or the name.
pub fn detect_format(path: &Path) -> Result<Format, LoadError> {
    if path.is_dir() {
        return Ok(Format::Dicom);
    }
    let mut head = [0u8; 132];
    let read = std::fs::File::open(path)
        .and_then(|mut f| f.read(&mut head))
        .map_err(|e| LoadError::caused(path, "cannot read", e))?;
    let head = &head[..read];
    if head.starts_with(b"NRRD") {
        return Ok(Format::Nrrd);
    }
    if head.len() == 132 && &head[128..132] == b"DICM" {
        return Ok(Format::Dicom);
    }
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    if name.ends_with(".mha")
        || name.ends_with(".mhd")
        || head.starts_with(b"ObjectType")
        || head.starts_with(b"NDims")
    {
        return Ok(Format::MetaImage);
    }
    if [".nii", ".nii.gz", ".hdr", ".hdr.gz"]
        .iter()
        .any(|s| name.ends_with(s))
    {
        return Ok(Format::Nifti);
    }
    let le = head
        .get(..4)
        .map(|b| i32::from_le_bytes(b.try_into().expect("4 bytes")));
    let be = head
        .get(..4)
        .map(|b| i32::from_be_bytes(b.try_into().expect("4 bytes")));
    if matches!(le, Some(348 | 540)) || matches!(be, Some(348 | 540)) {
        return Ok(Format::Nifti);
    }
    // DICOM without its preamble (as many exports are) starts straight with a group 0002 or 0008 tag.
    if head.len() >= 2 && matches!(u16::from_le_bytes([head[0], head[1]]), 0x0002 | 0x0008) {
        return Ok(Format::Dicom);
    }
    Err(LoadError::new(
        path,
        "not a volume medxr reads (DICOM, NIfTI, NRRD or MetaImage)",
    ))
}

/// Load one volume from `path`, with the series list and warnings.
pub fn load(path: &Path, options: &LoadOptions) -> Result<Loaded, LoadError> {
    let mut loaded = load_as_stored(path, options)?;
    if options.scalar != ScalarOf::Luminance {
        loaded.volume.set_scalar(options.scalar).map_err(|e| {
            LoadError::new(path, format!("{} asked for: {e}", options.scalar.name()))
        })?;
    }
    Ok(loaded)
}

/// [`load`] with the scalar voxels as the file gives them (luminance for colour).
fn load_as_stored(path: &Path, options: &LoadOptions) -> Result<Loaded, LoadError> {
    let format = detect_format(path)?;
    let plain = |volume| {
        if let Some(p) = &options.progress {
            p.done.store(1, Ordering::Relaxed);
        }
        Loaded {
            format: Some(format),
            ..Loaded::generated(volume)
        }
    };
    if let Some(p) = &options.progress {
        p.total.store(1, Ordering::Relaxed);
    }
    match format {
        Format::Nrrd => crate::nrrd::read(path).map(plain),
        Format::Nifti => crate::nifti::read(path, options.frame).map(plain),
        Format::MetaImage => crate::metaimage::read(path).map(plain),
        Format::Dicom if path.is_file() && crate::dicom_seg::is_segmentation(path) => {
            let seg = crate::dicom_seg::read(path)?;
            Ok(Loaded {
                frame_of_reference: seg.frame_of_reference.clone(),
                ..plain(seg.to_volume(path)?)
            })
        }
        Format::Dicom => {
            let all = dicom::scan(path)?;
            let chosen = choose_series(&all, options.series.as_deref(), path)?;
            let stacked = dicom::read_series(chosen, options.progress.as_deref())?;
            Ok(Loaded {
                volume: stacked.volume,
                format: Some(format),
                series: all
                    .iter()
                    .map(|s| SeriesSummary {
                        id: s.id.clone(),
                        description: s.description.clone(),
                        modality: s.modality.clone(),
                        slices: s.slices.len(),
                    })
                    .collect(),
                chosen_series: Some(chosen.id.clone()),
                warnings: stacked.warnings,
                patient: Some(chosen.patient.clone()),
                frame_of_reference: chosen.frame_of_reference.clone(),
            })
        }
    }
}

/// The series `id` names, or by default the one with the most slices.
pub fn choose_series<'a>(
    all: &'a [dicom::Series],
    id: Option<&str>,
    path: &Path,
) -> Result<&'a dicom::Series, LoadError> {
    match id {
        Some(id) => all.iter().find(|s| s.id == id).ok_or_else(|| {
            let ids: Vec<_> = all.iter().map(|s| s.id.as_str()).collect();
            LoadError::new(
                path,
                format!("no series {id:?} here; found {}", ids.join(", ")),
            )
        }),
        None => all
            .iter()
            .max_by_key(|s| s.slices.len())
            .ok_or_else(|| LoadError::new(path, "no DICOM image series here")),
    }
}

/// Load one volume from `path`.
pub fn open(path: &Path, options: &LoadOptions) -> Result<Volume, LoadError> {
    load(path, options).map(|l| l.volume)
}
