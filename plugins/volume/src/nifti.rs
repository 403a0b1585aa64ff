//! NIfTI-1 and NIfTI-2 (`.nii`, `.nii.gz`, `.hdr`/`.img` pairs), both endiannesses, with patient
//! geometry chosen from the qform or sform exactly as ITK's NiftiImageIO (SimpleITK) chooses it,
//! converted from the header's RAS to LPS. NIfTI-1 headers are parsed by the `nifti` crate;
//! NIfTI-2 headers (which it does not read) and the voxel data (one frame of a 4D file, read
//! straight into the volume's buffer) are read here.

use crate::colour::Colour;
use crate::data::{Compression, Data, inflate_voxels, read_head};
use crate::error::LoadError;
use crate::geometry::Geometry;
use crate::scalar::{ScalarType, payload_bytes};
use crate::volume::{Modality, Rescale, Volume, Voxels};
use glam::{DMat3, DVec3};
use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};

const XFORM_UNKNOWN: i32 = 0;
const XFORM_SCANNER_ANAT: i32 = 1;

/// The header fields geometry and decoding need, widened to NIfTI-2's types.
#[derive(Clone, Debug, PartialEq)]
pub struct NiftiHeader {
    pub version: u8,
    pub big_endian: bool,
    pub dim: [i64; 8],
    pub datatype: i16,
    pub pixdim: [f64; 8],
    pub vox_offset: f64,
    pub scl_slope: f64,
    pub scl_inter: f64,
    pub xyzt_units: u8,
    pub qform_code: i32,
    pub sform_code: i32,
    /// quatern_b, c, d, qoffset_x, y, z.
    pub quatern: [f64; 6],
    /// srow_x, srow_y, srow_z.
    pub srow: [[f64; 4]; 3],
    /// True for a single `.nii` file, false for a `.hdr`/`.img` pair.
    pub single_file: bool,
}

struct Reader<'a> {
    bytes: &'a [u8],
    big_endian: bool,
}

impl Reader<'_> {
    fn take<const N: usize>(&self, at: usize) -> [u8; N] {
        let mut a: [u8; N] = self.bytes[at..at + N]
            .try_into()
            .expect("header length checked");
        if self.big_endian {
            a.reverse();
        }
        a
    }
    fn i16(&self, at: usize) -> i16 {
        i16::from_le_bytes(self.take(at))
    }
    fn i32(&self, at: usize) -> i32 {
        i32::from_le_bytes(self.take(at))
    }
    fn i64(&self, at: usize) -> i64 {
        i64::from_le_bytes(self.take(at))
    }
    fn f64(&self, at: usize) -> f64 {
        f64::from_le_bytes(self.take(at))
    }
}

/// Parse a NIfTI-1 (348-byte) or NIfTI-2 (540-byte) header from the start of `bytes`.
pub(crate) fn parse_header(bytes: &[u8]) -> Result<NiftiHeader, String> {
    if bytes.len() < 4 {
        return Err("file is too short for a NIfTI header".into());
    }
    let size_le = i32::from_le_bytes(bytes[0..4].try_into().expect("4 bytes"));
    let size_be = i32::from_be_bytes(bytes[0..4].try_into().expect("4 bytes"));
    let (size, big_endian) = match (size_le, size_be) {
        (348 | 540, _) => (size_le, false),
        (_, 348 | 540) => (size_be, true),
        _ => {
            return Err(format!(
                "not a NIfTI file (header size field is {size_le}, expected 348 or 540)"
            ));
        }
    };
    if bytes.len() < size as usize {
        return Err(format!(
            "header is truncated: {} of {size} bytes",
            bytes.len()
        ));
    }
    let r = Reader { bytes, big_endian };
    let header = if size == 348 {
        let magic = &bytes[344..348];
        let single_file = match magic {
            b"n+1\0" => true,
            b"ni1\0" => false,
            _ => {
                return Err(format!(
                    "NIfTI-1 magic is {magic:?}, expected \"n+1\" or \"ni1\""
                ));
            }
        };
        nifti1_header(&bytes[..348], big_endian, single_file)?
    } else {
        let magic = &bytes[4..8];
        let single_file = match magic {
            b"n+2\0" => true,
            b"ni2\0" => false,
            _ => {
                return Err(format!(
                    "NIfTI-2 magic is {magic:?}, expected \"n+2\" or \"ni2\""
                ));
            }
        };
        NiftiHeader {
            version: 2,
            big_endian,
            dim: std::array::from_fn(|n| r.i64(16 + 8 * n)),
            datatype: r.i16(12),
            pixdim: std::array::from_fn(|n| r.f64(104 + 8 * n)),
            vox_offset: r.i64(168) as f64,
            scl_slope: r.f64(176),
            scl_inter: r.f64(184),
            xyzt_units: r.i32(500) as u8,
            qform_code: r.i32(344),
            sform_code: r.i32(348),
            quatern: std::array::from_fn(|n| r.f64(352 + 8 * n)),
            srow: std::array::from_fn(|row| std::array::from_fn(|c| r.f64(400 + 32 * row + 8 * c))),
            single_file,
        }
    };
    if !(1..=7).contains(&header.dim[0]) {
        return Err(format!("dim[0] is {}, expected 1 to 7", header.dim[0]));
    }
    for n in 1..=header.dim[0] as usize {
        if header.dim[n] < 1 {
            return Err(format!(
                "dim[{n}] is {}, every used dimension must be at least 1",
                header.dim[n]
            ));
        }
    }
    Ok(header)
}

/// A NIfTI-1 header's fields through the `nifti` crate's parser. The crate tells the byte order
/// by dim[0] and this reader by the header size; where they disagree, dim[0] is out of range.
fn nifti1_header(bytes: &[u8], big_endian: bool, single_file: bool) -> Result<NiftiHeader, String> {
    let h = nifti::NiftiHeader::from_reader(bytes)
        .map_err(|e| format!("cannot read the NIfTI-1 header: {e}"))?;
    if (h.endianness == nifti::Endianness::Big) != big_endian {
        let dim0 = Reader { bytes, big_endian }.i16(40);
        return Err(format!("dim[0] is {dim0}, expected 1 to 7"));
    }
    let wide = |v: [f32; 4]| v.map(f64::from);
    Ok(NiftiHeader {
        version: 1,
        big_endian,
        // The crate reads the dims unsigned; they are signed shorts in the format.
        dim: h.dim.map(|d| d as i16 as i64),
        datatype: h.datatype,
        pixdim: h.pixdim.map(f64::from),
        vox_offset: h.vox_offset.into(),
        scl_slope: h.scl_slope.into(),
        scl_inter: h.scl_inter.into(),
        xyzt_units: h.xyzt_units,
        qform_code: h.qform_code.into(),
        sform_code: h.sform_code.into(),
        quatern: [
            h.quatern_b,
            h.quatern_c,
            h.quatern_d,
            h.quatern_x,
            h.quatern_y,
            h.quatern_z,
        ]
        .map(f64::from),
        srow: [wide(h.srow_x), wide(h.srow_y), wide(h.srow_z)],
        single_file,
    })
}

fn scalar_type(datatype: i16) -> Result<ScalarType, String> {
    Ok(match datatype {
        2 => ScalarType::U8,
        4 => ScalarType::I16,
        8 => ScalarType::I32,
        16 => ScalarType::F32,
        64 => ScalarType::F64,
        256 => ScalarType::I8,
        512 => ScalarType::U16,
        768 => ScalarType::U32,
        1024 => ScalarType::I64,
        1280 => ScalarType::U64,
        other => return Err(format!("datatype {other} is not a scalar type medxr reads")),
    })
}

/// A 3x4 affine (rows x, y, z; last column the offset) in the precision ITK holds it.
type Affine = [[f64; 4]; 3];

/// Grid spacing from pixdim as the NIfTI library sets it (zero or non-finite become 1), in mm.
fn spacing(header: &NiftiHeader) -> DVec3 {
    let scale = match header.xyzt_units & 0x07 {
        1 => 1000.0, // metres
        3 => 0.001,  // micrometres
        _ => 1.0,    // millimetres or unknown
    };
    let d = |n: usize| {
        let v = header.pixdim[n];
        if v.is_finite() && v != 0.0 {
            v.abs()
        } else {
            1.0
        }
    };
    DVec3::new(d(1), d(2), d(3)) * scale
}

/// Round to the header's float precision, as the NIfTI library stores its matrices in `float`
/// for NIfTI-1 (and `double` for NIfTI-2).
fn stored(header: &NiftiHeader, v: f64) -> f64 {
    if header.version == 1 {
        v as f32 as f64
    } else {
        v
    }
}

/// The qform matrix (NIfTI "method 2"), from the quaternion, pixdim and qfac.
fn qform_affine(header: &NiftiHeader) -> Affine {
    let [mut b, mut c, mut d, qx, qy, qz] = header.quatern;
    let mut a = 1.0 - (b * b + c * c + d * d);
    if a < 1.0e-7 {
        // A 180-degree rotation: renormalise (b, c, d) and take a = 0.
        let norm = 1.0 / (b * b + c * c + d * d).sqrt();
        (b, c, d) = (b * norm, c * norm, d * norm);
        a = 0.0;
    } else {
        a = a.sqrt();
    }
    let positive = |v: f64| if v > 0.0 { v } else { 1.0 };
    let (xd, yd) = (positive(header.pixdim[1]), positive(header.pixdim[2]));
    let mut zd = positive(header.pixdim[3]);
    if header.pixdim[0] < 0.0 {
        zd = -zd;
    }
    let r = [
        [
            a * a + b * b - c * c - d * d,
            2.0 * (b * c - a * d),
            2.0 * (b * d + a * c),
        ],
        [
            2.0 * (b * c + a * d),
            a * a + c * c - b * b - d * d,
            2.0 * (c * d - a * b),
        ],
        [
            2.0 * (b * d - a * c),
            2.0 * (c * d + a * b),
            a * a + d * d - c * c - b * b,
        ],
    ];
    let offset = [qx, qy, qz];
    std::array::from_fn(|i| {
        [
            stored(header, r[i][0] * xd),
            stored(header, r[i][1] * yd),
            stored(header, r[i][2] * zd),
            stored(header, offset[i]),
        ]
    })
}

fn columns(m: &Affine) -> [DVec3; 3] {
    std::array::from_fn(|j| DVec3::new(m[0][j], m[1][j], m[2][j]))
}

/// ITK's test that the sform is a rotation times per-axis scales (no shear), with an invertible
/// 3x3 part; the bottom row is (0, 0, 0, 1) whenever the sform is present.
fn sform_decomposable(sform: &Affine) -> bool {
    let cols = columns(sform);
    let m = DMat3::from_cols(cols[0], cols[1], cols[2]);
    if !(m.determinant().abs() > f64::EPSILON) {
        return false;
    }
    let r = DMat3::from_cols(
        cols[0].normalize(),
        cols[1].normalize(),
        cols[2].normalize(),
    );
    let gram = r * r.transpose();
    (gram - DMat3::IDENTITY)
        .to_cols_array()
        .iter()
        .all(|e| e.abs() <= 1.0e-4)
}

/// Whether sform and qform describe the same grid within ITK's 1e-4 tolerances: the same
/// rotation, the same axis scales and the same offset. (ITK compares the SVD factors of the two
/// 3x3 parts; for the rotation-times-scale matrices that reach this test that is the same as
/// comparing normalised columns and their lengths.)
fn sform_and_qform_very_similar(sform: &Affine, qform: &Affine) -> bool {
    let (s, q) = (columns(sform), columns(qform));
    let close = |a: DVec3, b: DVec3| (a - b).abs().max_element() <= 1.0e-4;
    (0..3).all(|j| {
        close(s[j].normalize(), q[j].normalize()) && (s[j].length() - q[j].length()).abs() <= 1.0e-4
    }) && (0..3).all(|i| (sform[i][3] - qform[i][3]).abs() <= 1.0e-4)
}

/// ITK's element-wise test that sform and qform are the same matrix.
fn sform_and_qform_similar(sform: &Affine, qform: &Affine) -> bool {
    let rotation = (0..3).all(|i| (0..3).all(|j| (sform[i][j] - qform[i][j]).abs() <= 1.0e-5));
    let offset: f64 = (0..3).map(|i| (sform[i][3] - qform[i][3]).abs()).sum();
    rotation && offset <= 1.0e-7
}

/// Patient geometry (LPS) of the first three axes, choosing qform or sform as ITK does.
pub(crate) fn geometry(header: &NiftiHeader) -> Result<Geometry, String> {
    let size = [
        header.dim[1] as usize,
        dim_or_one(header, 2),
        dim_or_one(header, 3),
    ];
    let spacing = spacing(header);
    if header.qform_code == XFORM_UNKNOWN && header.sform_code == XFORM_UNKNOWN {
        // No transform at all: ITK leaves the identity direction at the origin.
        return Geometry::new(size, spacing, DVec3::ZERO, DMat3::IDENTITY)
            .map_err(|e| e.to_string());
    }
    let qform = if header.qform_code == XFORM_UNKNOWN {
        // The NIfTI library's stand-in qform: pixdim scaling, no rotation, no offset.
        std::array::from_fn(|i| {
            let mut row = [0.0; 4];
            row[i] = spacing[i];
            row
        })
    } else {
        qform_affine(header)
    };
    let sform: Option<Affine> = (header.sform_code != XFORM_UNKNOWN).then(|| {
        std::array::from_fn(|i| std::array::from_fn(|j| stored(header, header.srow[i][j])))
    });

    let mut prefer_sform = sform
        .as_ref()
        .is_some_and(|s| sform_and_qform_similar(s, &qform));
    if let Some(s) = sform.as_ref().filter(|s| sform_decomposable(s)) {
        if header.qform_code == XFORM_UNKNOWN || header.sform_code == XFORM_SCANNER_ANAT {
            prefer_sform = true;
        } else {
            prefer_sform = sform_and_qform_very_similar(s, &qform);
        }
    }
    let chosen = match (prefer_sform, sform) {
        (true, Some(s)) => s,
        _ if header.qform_code != XFORM_UNKNOWN => qform,
        _ => return Err("neither the qform nor the sform is an orthonormal transform (ITK refuses such files too)".into()),
    };
    let cols = columns(&chosen).map(|c| crate::coords::ras_to_lps(c).normalize());
    let origin = crate::coords::ras_to_lps(DVec3::new(chosen[0][3], chosen[1][3], chosen[2][3]));
    let direction = DMat3::from_cols(cols[0], cols[1], cols[2]);
    Geometry::new(size, spacing, origin, direction).map_err(|e| e.to_string())
}

fn dim_or_one(header: &NiftiHeader, n: usize) -> usize {
    if header.dim[0] as usize >= n {
        header.dim[n] as usize
    } else {
        1
    }
}

/// Number of 3D volumes (the product of dimensions 4 to 7).
pub fn frame_count(header: &NiftiHeader) -> usize {
    (4..=header.dim[0] as usize)
        .map(|n| header.dim[n] as usize)
        .product()
}

fn is_gzip(bytes: &[u8]) -> bool {
    bytes.starts_with(&[0x1f, 0x8b])
}

/// Read frame `frame` (0-based) of a NIfTI file. Input files are opened read-only; raw data
/// are read straight into the voxels.
pub fn read(path: &Path, frame: usize) -> Result<Volume, LoadError> {
    let cannot_read = |e: std::io::Error| LoadError::caused(path, "cannot read", e);
    let mut file = File::open(path).map_err(cannot_read)?;
    let mut head = read_head(&mut file, 540 + 8).map_err(cannot_read)?;
    if is_gzip(&head) {
        file.read_to_end(&mut head).map_err(cannot_read)?;
        return decode(head, path, frame);
    }
    let header = parse_header(&head).map_err(|e| LoadError::new(path, e))?;
    volume_of(
        &header,
        Payload::Plain(Data::File { file, start: 0 }),
        path,
        frame,
    )
}

/// Decode frame `frame` of NIfTI `file` bytes read from `path` (a `.hdr`'s image file is looked
/// for beside it).
pub fn decode(file: Vec<u8>, path: &Path, frame: usize) -> Result<Volume, LoadError> {
    let fail = |problem: String| LoadError::new(path, problem);
    if is_gzip(&file) {
        let header = parse_header(&inflate(&file, 540 + 8).map_err(&fail)?).map_err(fail)?;
        volume_of(&header, Payload::Gzip(&file), path, frame)
    } else {
        let header = parse_header(&file).map_err(fail)?;
        volume_of(&header, Payload::Plain(Data::Memory(&file)), path, frame)
    }
}

/// A NIfTI file's bytes: gzip streams are inflated, plain data read where they lie.
enum Payload<'a> {
    Plain(Data<'a>),
    Gzip(&'a [u8]),
}

impl Payload<'_> {
    /// The `count` voxels at bytes `start..end` of the (inflated) file.
    fn voxels(
        self,
        (start, end): (u64, u64),
        frame: usize,
        scalar: ScalarType,
        count: usize,
        big_endian: bool,
    ) -> Result<Voxels, String> {
        match self {
            Self::Gzip(stream) => {
                inflate_voxels(stream, Compression::Gzip, start, scalar, count, big_endian)
            }
            Self::Plain(data) => {
                let available = data.available()?;
                if available < end {
                    return Err(format!(
                        "data is truncated: frame {frame} needs bytes {start}..{end} but the data has {available}"
                    ));
                }
                data.raw_voxels(start as i64, "vox_offset", scalar, count, big_endian)
            }
        }
    }
}

/// Frame `frame` of the volume `header` describes, the header's own file being `own`.
fn volume_of(
    header: &NiftiHeader,
    own: Payload,
    path: &Path,
    frame: usize,
) -> Result<Volume, LoadError> {
    let fail = |problem: String| LoadError::new(path, problem);
    // RGB24 and RGBA32 store each voxel's 8-bit channels one after another.
    let (scalar, channels) = match header.datatype {
        128 => (ScalarType::U8, 3),
        2304 => (ScalarType::U8, 4),
        datatype => (scalar_type(datatype).map_err(fail)?, 1),
    };
    let geometry = geometry(header).map_err(fail)?;
    let frames = frame_count(header);
    if frame >= frames {
        return Err(fail(format!(
            "frame {frame} requested but the file has {frames}"
        )));
    }
    let [nx, ny, nz] = geometry.size;
    let volume_bytes = payload_bytes(&[nx * channels, ny, nz], scalar).map_err(fail)?;
    payload_bytes(&[geometry.voxel_count() * channels, frames], scalar).map_err(fail)?;

    let (data_path, start): (PathBuf, u64) = if header.single_file {
        let offset = header.vox_offset;
        if !(offset.is_finite() && offset >= 0.0) {
            return Err(fail(format!("vox_offset {offset} is not a byte offset")));
        }
        (path.to_path_buf(), offset as u64)
    } else {
        (image_file_of(path), 0)
    };
    let range = start
        .checked_add(frame as u64 * volume_bytes)
        .and_then(|start| Some((start, start.checked_add(volume_bytes)?)))
        .ok_or_else(|| {
            fail(format!(
                "vox_offset {} puts the data past any file",
                header.vox_offset
            ))
        })?;
    let data_fail = |problem: String| LoadError::new(&data_path, problem);
    let (count, big_endian) = (geometry.voxel_count() * channels, header.big_endian);
    let voxels = if header.single_file {
        own.voxels(range, frame, scalar, count, big_endian)
    } else {
        let mut image = File::open(&data_path).map_err(|e| {
            let problem = format!("cannot read the image file of {}", path.display());
            LoadError::caused(&data_path, problem, e)
        })?;
        let cannot_read = |e| LoadError::caused(&data_path, "cannot read", e);
        let mut head = read_head(&mut image, 2).map_err(cannot_read)?;
        if is_gzip(&head) {
            image.read_to_end(&mut head).map_err(cannot_read)?;
            Payload::Gzip(&head).voxels(range, frame, scalar, count, big_endian)
        } else {
            Payload::Plain(Data::File {
                file: image,
                start: 0,
            })
            .voxels(range, frame, scalar, count, big_endian)
        }
    }
    .map_err(data_fail)?;
    // ITK applies scl_slope/scl_inter unless the slope is 0 (unset) or the pair is the identity.
    let rescale = if header.scl_slope != 0.0
        && header.scl_slope.is_finite()
        && header.scl_inter.is_finite()
    {
        Rescale {
            slope: header.scl_slope,
            intercept: header.scl_inter,
        }
    } else {
        Rescale::IDENTITY
    };
    let description = format!(
        "NIfTI-{}, {nx}x{ny}x{nz} {}{}, {}",
        header.version,
        voxels.type_name(),
        if frames > 1 {
            format!(", frame {frame} of {frames}")
        } else {
            String::new()
        },
        path.file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default()
    );
    if channels > 1 {
        let colour = Colour::new(channels, voxels, 255.0).map_err(fail)?;
        return Volume::from_colour(geometry, colour, Modality::Other, description + " colour")
            .map_err(|e| fail(e.to_string()));
    }
    Volume::new(geometry, voxels, rescale, Modality::Other, description)
        .map_err(|e| fail(e.to_string()))
}

/// `x.hdr` → `x.img` (and `x.hdr.gz` → `x.img.gz`).
fn image_file_of(header_path: &Path) -> PathBuf {
    let name = header_path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let image = if let Some(stem) = name.strip_suffix(".hdr.gz") {
        format!("{stem}.img.gz")
    } else if let Some(stem) = name.strip_suffix(".hdr") {
        format!("{stem}.img")
    } else {
        format!("{name}.img")
    };
    header_path.with_file_name(image)
}

/// Inflate at most `limit` bytes of a gzip stream (never more than the header asks for).
fn inflate(bytes: &[u8], limit: u64) -> Result<Vec<u8>, String> {
    let mut out = Vec::new();
    flate2::read::MultiGzDecoder::new(bytes)
        .take(limit)
        .read_to_end(&mut out)
        .map_err(|e| format!("gzip data is corrupt: {e}"))?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A little-endian NIfTI-1 header for a 3x2x2 int16 image.
    fn header_bytes(
        qform_code: i16,
        sform_code: i16,
        quatern: [f32; 6],
        srow: [[f32; 4]; 3],
        pixdim: [f32; 4],
    ) -> Vec<u8> {
        let mut h = vec![0u8; 352];
        h[0..4].copy_from_slice(&348i32.to_le_bytes());
        for (n, d) in [3i16, 3, 2, 2, 1, 1, 1, 1].iter().enumerate() {
            h[40 + 2 * n..42 + 2 * n].copy_from_slice(&d.to_le_bytes());
        }
        h[70..72].copy_from_slice(&4i16.to_le_bytes());
        h[72..74].copy_from_slice(&16i16.to_le_bytes());
        for (n, p) in pixdim.iter().enumerate() {
            h[76 + 4 * n..80 + 4 * n].copy_from_slice(&p.to_le_bytes());
        }
        h[108..112].copy_from_slice(&352f32.to_le_bytes());
        h[123] = 2;
        h[252..254].copy_from_slice(&qform_code.to_le_bytes());
        h[254..256].copy_from_slice(&sform_code.to_le_bytes());
        for (n, q) in quatern.iter().enumerate() {
            h[256 + 4 * n..260 + 4 * n].copy_from_slice(&q.to_le_bytes());
        }
        for (row, values) in srow.iter().enumerate() {
            for (c, v) in values.iter().enumerate() {
                h[280 + 16 * row + 4 * c..284 + 16 * row + 4 * c].copy_from_slice(&v.to_le_bytes());
            }
        }
        h[344..348].copy_from_slice(b"n+1\0");
        h
    }

    #[test]
    fn qform_rotation_and_qfac_follow_the_standard() {
        // Quaternion (0, 1, 0) is a 180-degree turn about y; qfac -1 flips z again.
        let h = parse_header(&header_bytes(
            1,
            0,
            [0.0, 1.0, 0.0, 32.0, -40.0, -16.0],
            [[0.0; 4]; 3],
            [-1.0, 2.0, 3.0, 4.0],
        ))
        .unwrap();
        let g = geometry(&h).unwrap();
        assert_eq!(g.spacing, DVec3::new(2.0, 3.0, 4.0));
        // RAS columns (-1,0,0), (0,1,0), (0,0,1) become LPS (1,0,0), (0,-1,0), (0,0,1).
        assert_eq!(g.direction, DMat3::from_cols(DVec3::X, -DVec3::Y, DVec3::Z));
        assert_eq!(g.origin, DVec3::new(-32.0, 40.0, -16.0));
    }

    #[test]
    fn sform_wins_when_qform_is_absent_and_scanner_anat_sform_wins_over_a_different_qform() {
        let srow = [
            [0.0, 0.0, 3.0, 10.0],
            [2.0, 0.0, 0.0, 20.0],
            [0.0, 2.0, 0.0, 30.0],
        ];
        let h = parse_header(&header_bytes(0, 2, [0.0; 6], srow, [1.0, 2.0, 2.0, 3.0])).unwrap();
        let g = geometry(&h).unwrap();
        assert_eq!(g.origin, DVec3::new(-10.0, -20.0, 30.0));
        assert_eq!(
            g.direction,
            DMat3::from_cols(-DVec3::Y, DVec3::Z, -DVec3::X)
        );
        // A qform that disagrees loses against a SCANNER_ANAT sform ...
        let h = parse_header(&header_bytes(
            1,
            1,
            [0.0, 0.0, 0.0, 5.0, 5.0, 5.0],
            srow,
            [1.0, 2.0, 2.0, 3.0],
        ))
        .unwrap();
        assert_eq!(geometry(&h).unwrap().origin, DVec3::new(-10.0, -20.0, 30.0));
        // ... but wins against an ALIGNED_ANAT sform.
        let h = parse_header(&header_bytes(
            1,
            2,
            [0.0, 0.0, 0.0, 5.0, 5.0, 5.0],
            srow,
            [1.0, 2.0, 2.0, 3.0],
        ))
        .unwrap();
        assert_eq!(geometry(&h).unwrap().origin, DVec3::new(-5.0, -5.0, 5.0));
    }

    #[test]
    fn a_sheared_sform_without_qform_is_refused() {
        let srow = [
            [1.0, 1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.0],
        ];
        let h = parse_header(&header_bytes(0, 2, [0.0; 6], srow, [1.0; 4])).unwrap();
        assert!(
            geometry(&h)
                .unwrap_err()
                .contains("neither the qform nor the sform")
        );
    }

    #[test]
    fn reads_values_with_rescale_and_reports_truncation() {
        let dir = std::env::temp_dir().join(format!("medxr-nifti-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut bytes = header_bytes(1, 0, [0.0; 6], [[0.0; 4]; 3], [1.0; 4]);
        bytes[112..116].copy_from_slice(&2f32.to_le_bytes());
        bytes[116..120].copy_from_slice(&(-5f32).to_le_bytes());
        bytes.extend((0..12i16).flat_map(|v| v.to_le_bytes()));
        let path = dir.join("ramp.nii");
        std::fs::write(&path, &bytes).unwrap();
        let vol = read(&path, 0).unwrap();
        assert_eq!(vol.value(2, 1, 1), 2.0 * 11.0 - 5.0);
        let e = read(&path, 1).unwrap_err();
        assert!(
            e.to_string()
                .ends_with("frame 1 requested but the file has 1"),
            "{e}"
        );
        std::fs::write(&path, &bytes[..bytes.len() - 2]).unwrap();
        let e = read(&path, 0).unwrap_err();
        assert!(e.to_string().contains("data is truncated"), "{e}");
        std::fs::write(&path, b"garbage that is not nifti").unwrap();
        assert!(
            read(&path, 0)
                .unwrap_err()
                .to_string()
                .contains("not a NIfTI file")
        );
    }
}
