//! Writing volumes as NRRD (geometry exact to the last bit of every f64) and NIfTI-1 (geometry to
//! float precision, as the format stores it), so `medxr convert` round-trips.

use crate::error::WriteError;
use crate::volume::{Rescale, Volume, Voxels};
use std::io::Write;
use std::path::Path;

/// Voxels ready to write: the stored values when there is no rescale, otherwise the physical
/// values in the narrowest type that holds them exactly.
pub(crate) fn physical_voxels(volume: &Volume) -> Voxels {
    if volume.rescale == Rescale::IDENTITY {
        return volume.voxels.clone();
    }
    let values: Vec<f64> = (0..volume.voxels.len())
        .map(|n| volume.rescale.apply(volume.voxels.stored(n)))
        .collect();
    let integral = values.iter().all(|v| v.fract() == 0.0);
    let (min, max) = values
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        });
    if integral && min >= i16::MIN as f64 && max <= i16::MAX as f64 {
        Voxels::I16(values.iter().map(|&v| v as i16).collect())
    } else if integral && min >= i32::MIN as f64 && max <= i32::MAX as f64 {
        Voxels::I32(values.iter().map(|&v| v as i32).collect())
    } else {
        Voxels::F64(values)
    }
}

pub(crate) fn le_bytes(voxels: &Voxels) -> Vec<u8> {
    match voxels {
        Voxels::U8(v) => v.clone(),
        Voxels::I8(v) => v.iter().map(|&x| x as u8).collect(),
        Voxels::U16(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
        Voxels::I16(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
        Voxels::U32(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
        Voxels::I32(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
        Voxels::F32(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
        Voxels::F64(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
    }
}

/// Write `plain` as it is, then `body`, gzip-compressed when `gzip`.
fn write_file(path: &Path, plain: &[u8], body: &[u8], gzip: bool) -> Result<(), WriteError> {
    let fail = |e: std::io::Error| WriteError::io(path, e);
    let mut out = std::io::BufWriter::new(std::fs::File::create(path).map_err(fail)?);
    out.write_all(plain).map_err(fail)?;
    if gzip {
        let mut encoder = flate2::write::GzEncoder::new(out, flate2::Compression::new(6));
        encoder.write_all(body).map_err(fail)?;
        encoder.finish().map_err(fail)?.flush().map_err(fail)
    } else {
        out.write_all(body).map_err(fail)?;
        out.flush().map_err(fail)
    }
}

/// What a writer stores for each voxel: the colour samples of a colour volume (and their count a
/// voxel), else the physical values.
pub(crate) fn element_samples(volume: &Volume) -> (Voxels, usize) {
    match &volume.colour {
        Some(colour) => (colour.samples.clone(), colour.channels),
        None => (physical_voxels(volume), 1),
    }
}

/// Write `volume` as an attached-data NRRD in LPS space (gzip-encoded when `gzip`); a colour
/// volume's samples lead on an RGB-color (or RGBA-color) axis.
pub fn write_nrrd(volume: &Volume, path: &Path, gzip: bool) -> Result<(), WriteError> {
    let (voxels, channels) = element_samples(volume);
    let g = &volume.geometry;
    let nrrd_type = match voxels {
        Voxels::U8(_) => "uint8",
        Voxels::I8(_) => "int8",
        Voxels::U16(_) => "uint16",
        Voxels::I16(_) => "int16",
        Voxels::U32(_) => "uint32",
        Voxels::I32(_) => "int32",
        Voxels::F32(_) => "float",
        Voxels::F64(_) => "double",
    };
    // Rust prints the shortest decimal that reads back to the same f64.
    let vector = |v: glam::DVec3| format!("({},{},{})", v.x, v.y, v.z);
    let directions: Vec<String> = (0..3)
        .map(|a| vector(g.direction.col(a) * g.spacing[a]))
        .collect();
    let (dimension, sizes, none, kind) = match channels {
        1 => (3, String::new(), "", ""),
        3 => (4, "3 ".to_string(), "none ", "RGB-color "),
        n => (4, format!("{n} "), "none ", "RGBA-color "),
    };
    let header = format!(
        "NRRD0004\n# written by medxr\ntype: {nrrd_type}\ndimension: {dimension}\nspace: left-posterior-superior\n\
         sizes: {sizes}{} {} {}\nspace directions: {none}{}\nkinds: {kind}domain domain domain\nendian: little\n\
         encoding: {}\nspace origin: {}\n\n",
        g.size[0],
        g.size[1],
        g.size[2],
        directions.join(" "),
        if gzip { "gzip" } else { "raw" },
        vector(g.origin)
    );
    write_file(path, header.as_bytes(), &le_bytes(&voxels), gzip)
}

/// Write `volume` as a single-file NIfTI-1 (`.nii`, or gzip-compressed when `gzip`), RAS in the
/// header as the format requires, with sform and qform both set (SCANNER_ANAT) and the rescale in
/// scl_slope/scl_inter.
pub fn write_nifti(volume: &Volume, path: &Path, gzip: bool) -> Result<(), WriteError> {
    let g = &volume.geometry;
    if g.size.iter().any(|&n| n > i16::MAX as usize) {
        return Err(WriteError::refused(
            path,
            "NIfTI-1 holds at most 32767 voxels a side",
        ));
    }
    // NIfTI-1 holds 8-bit colour only (RGB24, RGBA32).
    let colour = match &volume.colour {
        Some(c) if matches!(c.samples, Voxels::U8(_)) => Some(c),
        Some(c) => {
            return Err(WriteError::refused(
                path,
                format!(
                    "NIfTI holds 8-bit colour only; write {} colour as NRRD or MetaImage",
                    c.samples.type_name()
                ),
            ));
        }
        None => None,
    };
    let (datatype, bitpix): (i16, i16) = match (colour, &volume.voxels) {
        (Some(c), _) if c.channels == 3 => (128, 24),
        (Some(_), _) => (2304, 32),
        (None, voxels) => match voxels {
            Voxels::U8(_) => (2, 8),
            Voxels::I8(_) => (256, 8),
            Voxels::U16(_) => (512, 16),
            Voxels::I16(_) => (4, 16),
            Voxels::U32(_) => (768, 32),
            Voxels::I32(_) => (8, 32),
            Voxels::F32(_) => (16, 32),
            Voxels::F64(_) => (64, 64),
        },
    };
    let mut h = vec![0u8; 352];
    let mut put = |at: usize, bytes: &[u8]| h[at..at + bytes.len()].copy_from_slice(bytes);
    put(0, &348i32.to_le_bytes());
    for (n, d) in [
        3i16,
        g.size[0] as i16,
        g.size[1] as i16,
        g.size[2] as i16,
        1,
        1,
        1,
        1,
    ]
    .iter()
    .enumerate()
    {
        put(40 + 2 * n, &d.to_le_bytes());
    }
    put(70, &datatype.to_le_bytes());
    put(72, &bitpix.to_le_bytes());
    let ras = crate::coords::lps_to_ras;
    let columns: Vec<glam::DVec3> = (0..3).map(|a| ras(g.direction.col(a))).collect();
    let det = glam::DMat3::from_cols(columns[0], columns[1], columns[2]).determinant();
    let qfac: f32 = if det < 0.0 { -1.0 } else { 1.0 };
    for (n, p) in [
        qfac,
        g.spacing.x as f32,
        g.spacing.y as f32,
        g.spacing.z as f32,
        0.0,
        0.0,
        0.0,
        0.0,
    ]
    .iter()
    .enumerate()
    {
        put(76 + 4 * n, &p.to_le_bytes());
    }
    put(108, &352f32.to_le_bytes());
    put(112, &(volume.rescale.slope as f32).to_le_bytes());
    put(116, &(volume.rescale.intercept as f32).to_le_bytes());
    put(123, &[2]); // millimetres
    put(252, &1i16.to_le_bytes());
    put(254, &1i16.to_le_bytes());
    // Quaternion of the rotation (third column flipped by qfac for a left-handed basis).
    let r = glam::DMat3::from_cols(columns[0], columns[1], columns[2] * qfac as f64);
    let q = glam::DQuat::from_mat3(&r);
    let q = if q.w < 0.0 { -q } else { q };
    let origin = ras(g.origin);
    for (n, v) in [q.x, q.y, q.z, origin.x, origin.y, origin.z]
        .iter()
        .enumerate()
    {
        put(256 + 4 * n, &(*v as f32).to_le_bytes());
    }
    for row in 0..3 {
        for c in 0..3 {
            put(
                280 + 16 * row + 4 * c,
                &((columns[c][row] * g.spacing[c]) as f32).to_le_bytes(),
            );
        }
        put(280 + 16 * row + 12, &(origin[row] as f32).to_le_bytes());
    }
    put(344, b"n+1\0");
    let mut bytes = h;
    bytes.extend(le_bytes(colour.map_or(&volume.voxels, |c| &c.samples)));
    write_file(path, &[], &bytes, gzip)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Geometry;
    use crate::volume::Modality;
    use glam::{DMat3, DVec3};

    /// An oblique, anisotropic CT-like volume with a rescale and awkward decimal geometry.
    fn oblique() -> Volume {
        let angle = 0.3f64;
        let dir = DMat3::from_cols(
            DVec3::new(angle.cos(), angle.sin(), 0.0),
            DVec3::new(0.0, 0.0, -1.0),
            DVec3::new(angle.cos(), angle.sin(), 0.0).cross(DVec3::new(0.0, 0.0, -1.0)),
        );
        let g = Geometry::new(
            [5, 4, 3],
            DVec3::new(0.5703125, 0.7, 2.500000000000005),
            DVec3::new(-146.1, -325.0, -777.4999999999998),
            dir,
        )
        .unwrap();
        let voxels = Voxels::I16((0..60).map(|v| (v * 37 - 900) as i16).collect());
        Volume::new(
            g,
            voxels,
            Rescale {
                slope: 1.0,
                intercept: -1024.0,
            },
            Modality::Ct,
            "test",
        )
        .unwrap()
    }

    fn temp(name: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("medxr-write-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir.join(name)
    }

    fn physical(v: &Volume) -> Vec<f64> {
        (0..v.voxels.len())
            .map(|n| v.rescale.apply(v.voxels.stored(n)))
            .collect()
    }

    #[test]
    fn nrrd_round_trips_geometry_and_values_exactly() {
        let v = oblique();
        for gzip in [false, true] {
            let path = temp(if gzip { "rt.gz.nrrd" } else { "rt.nrrd" });
            write_nrrd(&v, &path, gzip).unwrap();
            let back = crate::nrrd::read(&path).unwrap();
            assert_eq!(back.geometry.size, v.geometry.size);
            assert_eq!(back.geometry.origin, v.geometry.origin);
            // Spacing and direction come back from their product: exact to a few ulps.
            assert!(
                (back.geometry.spacing - v.geometry.spacing)
                    .abs()
                    .max_element()
                    < 1e-12
            );
            assert!(
                (back.geometry.direction - v.geometry.direction)
                    .to_cols_array()
                    .iter()
                    .all(|e| e.abs() < 1e-12)
            );
            assert_eq!(physical(&back), physical(&v));
        }
    }

    #[test]
    fn nifti_round_trips_values_exactly_and_geometry_to_float_precision() {
        let v = oblique();
        for gzip in [false, true] {
            let path = temp(if gzip { "rt.nii.gz" } else { "rt.nii" });
            write_nifti(&v, &path, gzip).unwrap();
            let back = crate::nifti::read(&path, 0).unwrap();
            assert_eq!(back.geometry.size, v.geometry.size);
            assert!(
                (back.geometry.origin - v.geometry.origin)
                    .abs()
                    .max_element()
                    < 1e-4,
                "{}",
                back.geometry.origin
            );
            assert!(
                (back.geometry.spacing - v.geometry.spacing)
                    .abs()
                    .max_element()
                    < 1e-6
            );
            assert!(
                (back.geometry.direction - v.geometry.direction)
                    .to_cols_array()
                    .iter()
                    .all(|e| e.abs() < 1e-6)
            );
            assert_eq!(physical(&back), physical(&v));
        }
    }
}
