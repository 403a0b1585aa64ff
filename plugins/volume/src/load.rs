//! Opening any supported file: the format is chosen by content first, file name second.

use crate::error::LoadError;
use crate::volume::Volume;
use std::io::Read;
use std::path::Path;

/// What to pick from a file that holds more than one volume.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LoadOptions {
    /// 0-based frame of a 4D NIfTI.
    pub frame: usize,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    Nrrd,
    Nifti,
}

/// Identify the format from the first bytes (gzip is looked through for NIfTI) or the name.
pub fn detect_format(path: &Path) -> Result<Format, LoadError> {
    let mut head = [0u8; 8];
    let read = std::fs::File::open(path)
        .and_then(|mut f| f.read(&mut head))
        .map_err(|e| LoadError::new(path, format!("cannot read: {e}")))?;
    let head = &head[..read];
    if head.starts_with(b"NRRD") {
        return Ok(Format::Nrrd);
    }
    let name = path.file_name().map(|n| n.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
    if [".nii", ".nii.gz", ".hdr", ".hdr.gz"].iter().any(|s| name.ends_with(s)) {
        return Ok(Format::Nifti);
    }
    let le = head.get(..4).map(|b| i32::from_le_bytes(b.try_into().expect("4 bytes")));
    let be = head.get(..4).map(|b| i32::from_be_bytes(b.try_into().expect("4 bytes")));
    if matches!(le, Some(348 | 540)) || matches!(be, Some(348 | 540)) {
        return Ok(Format::Nifti);
    }
    Err(LoadError::new(path, "not a volume medxr reads (NRRD and NIfTI so far)"))
}

/// Load one volume from `path`.
pub fn open(path: &Path, options: &LoadOptions) -> Result<Volume, LoadError> {
    if path.is_dir() {
        return Err(LoadError::new(path, "is a folder; DICOM series reading is not available yet"));
    }
    match detect_format(path)? {
        Format::Nrrd => crate::nrrd::read(path),
        Format::Nifti => crate::nifti::read(path, options.frame),
    }
}
