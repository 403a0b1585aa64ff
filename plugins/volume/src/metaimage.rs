//! MetaImage, ITK's own format: `.mha` with the data after the header, `.mhd` with it in a file
//! beside (raw or zlib-compressed). Geometry as ITK reads it: `Offset` (or `Origin`, `Position`)
//! is the first voxel's centre in LPS, `TransformMatrix` (or `Rotation`, `Orientation`) holds each
//! index axis's direction in turn (ITK's direction column i is entries i·n..i·n+n), and
//! `ElementSpacing` (else `ElementSize`, else 1 mm) the spacing. `AnatomicalOrientation` is
//! informative and, as in ITK, not used.

use crate::colour::Colour;
use crate::data::{Compression, Data, data_file_beside, inflate_voxels, read_head};
use crate::error::{LoadError, WriteError};
use crate::geometry::Geometry;
use crate::scalar::{ScalarType, payload_bytes};
use crate::volume::{Modality, Rescale, Volume};
use glam::{DMat3, DVec3};
use std::fs::File;
use std::io::Read;
use std::path::Path;

/// The header of a MetaImage, keys as written (matched ignoring case).
struct Header {
    fields: Vec<(String, String)>,
    /// Where the data starts in the header's own file (for `ElementDataFile = LOCAL`).
    data_start: usize,
}

/// Headers are short; a file that has no `ElementDataFile` in its first 64 KB is not one.
const MAX_HEADER_BYTES: usize = 65536;

impl Header {
    fn parse(bytes: &[u8]) -> Result<Self, String> {
        let mut fields = Vec::new();
        let mut at = 0;
        while at < bytes.len().min(MAX_HEADER_BYTES) {
            let end = bytes[at..]
                .iter()
                .position(|&b| b == b'\n')
                .map_or(bytes.len(), |p| at + p);
            let line = std::str::from_utf8(&bytes[at..end])
                .map_err(|_| "the header is not text".to_string())?
                .trim();
            at = (end + 1).min(bytes.len());
            if line.is_empty() {
                continue;
            }
            let (key, value) = line
                .split_once('=')
                .ok_or_else(|| format!("header line {line:?} is not KEY = VALUE"))?;
            let (key, value) = (key.trim().to_string(), value.trim().to_string());
            let last = key.eq_ignore_ascii_case("ElementDataFile");
            fields.push((key, value));
            if last {
                return Ok(Self {
                    fields,
                    data_start: at,
                });
            }
        }
        Err("no ElementDataFile line ends the header".into())
    }

    fn get(&self, names: &[&str]) -> Option<&str> {
        names.iter().find_map(|n| {
            self.fields
                .iter()
                .find(|(k, _)| k.eq_ignore_ascii_case(n))
                .map(|(_, v)| v.as_str())
        })
    }

    fn numbers(&self, names: &[&str], what: &str) -> Result<Option<Vec<f64>>, String> {
        self.get(names)
            .map(|v| {
                v.split_whitespace()
                    .map(|t| {
                        t.parse::<f64>()
                            .ok()
                            .filter(|x| x.is_finite())
                            .ok_or_else(|| format!("{what} {v:?} is not a list of numbers"))
                    })
                    .collect()
            })
            .transpose()
    }

    fn flag(&self, names: &[&str]) -> bool {
        self.get(names)
            .is_some_and(|v| v.eq_ignore_ascii_case("true") || v == "1")
    }
}

fn scalar_type(name: &str) -> Option<ScalarType> {
    Some(match name.to_ascii_uppercase().as_str() {
        "MET_UCHAR" => ScalarType::U8,
        "MET_CHAR" => ScalarType::I8,
        "MET_USHORT" => ScalarType::U16,
        "MET_SHORT" => ScalarType::I16,
        "MET_UINT" | "MET_ULONG" => ScalarType::U32,
        "MET_INT" | "MET_LONG" => ScalarType::I32,
        "MET_FLOAT" => ScalarType::F32,
        "MET_DOUBLE" => ScalarType::F64,
        _ => return None,
    })
}

/// Read a MetaImage (`.mha` or `.mhd`). Raw data are read straight into the voxels.
pub fn read(path: &Path) -> Result<Volume, LoadError> {
    let cannot_read = |e: std::io::Error| LoadError::caused(path, "cannot read", e);
    let mut file = File::open(path).map_err(cannot_read)?;
    let mut head = read_head(&mut file, MAX_HEADER_BYTES as u64).map_err(cannot_read)?;
    if head.len() < MAX_HEADER_BYTES {
        return decode(&head, path);
    }
    match Header::parse(&head) {
        Ok(header) => {
            let start = header.data_start as u64;
            decode_parsed(&header, Data::File { file, start }, path)
        }
        // Let the whole file say what is wrong.
        Err(_) => {
            file.read_to_end(&mut head).map_err(cannot_read)?;
            decode(&head, path)
        }
    }
}

/// Decode MetaImage `bytes` read from `path` (a data file is looked for beside `path`).
pub fn decode(bytes: &[u8], path: &Path) -> Result<Volume, LoadError> {
    let header = Header::parse(bytes).map_err(|e| LoadError::new(path, e))?;
    decode_parsed(&header, Data::Memory(&bytes[header.data_start..]), path)
}

/// The volume of a parsed header whose attached data (if any) are `attached`.
fn decode_parsed(header: &Header, attached: Data, path: &Path) -> Result<Volume, LoadError> {
    let fail = |problem: String| LoadError::new(path, problem);
    if let Some(kind) = header.get(&["ObjectType"])
        && !kind.eq_ignore_ascii_case("Image")
    {
        return Err(fail(format!("ObjectType {kind:?} is not an image")));
    }
    let dims = header
        .get(&["NDims"])
        .and_then(|v| v.parse::<usize>().ok())
        .ok_or_else(|| fail("NDims is missing or not a number".into()))?;
    let size = header
        .numbers(&["DimSize"], "DimSize")
        .map_err(fail)?
        .ok_or_else(|| fail("DimSize is missing".into()))?;
    if !(2..=4).contains(&dims) || size.len() != dims {
        return Err(fail(format!(
            "NDims {dims} with DimSize of {} numbers: medxr reads 2D and 3D images",
            size.len()
        )));
    }
    if size.iter().any(|&n| n < 1.0 || n.fract() != 0.0 || n > 1e9) {
        return Err(fail(format!("DimSize {size:?} is not a list of counts")));
    }
    if dims == 4 && size[3] != 1.0 {
        return Err(fail(format!(
            "a 4D image of {} volumes: medxr reads one volume",
            size[3]
        )));
    }
    let channels = header
        .get(&["ElementNumberOfChannels"])
        .map_or(Ok(1), |v| v.parse::<usize>())
        .map_err(|_| fail("ElementNumberOfChannels is not a count".into()))?;
    if !matches!(channels, 1 | 3 | 4) {
        return Err(fail(format!(
            "{channels} channels per voxel: medxr reads scalar and colour (3 or 4 channel) volumes"
        )));
    }
    let element = header
        .get(&["ElementType"])
        .ok_or_else(|| fail("ElementType is missing".into()))?;
    let scalar = scalar_type(element)
        .ok_or_else(|| fail(format!("ElementType {element} is not supported")))?;
    // Spatial axes only (a 4th of size 1 is dropped); a 2D image is one slice.
    let n = dims.min(3);
    let per_axis = |names: &[&str], what: &str, default: f64| -> Result<Vec<f64>, LoadError> {
        let values = header.numbers(names, what).map_err(fail)?;
        match values {
            None => Ok(vec![default; n]),
            Some(v) if v.len() >= n => Ok(v[..n].to_vec()),
            Some(v) => Err(fail(format!("{what} has {} numbers for {n} axes", v.len()))),
        }
    };
    let spacing_key = if header.get(&["ElementSpacing"]).is_some() {
        "ElementSpacing"
    } else {
        "ElementSize"
    };
    let spacing = per_axis(&[spacing_key], spacing_key, 1.0)?;
    let offset = per_axis(&["Offset", "Origin", "Position"], "Offset", 0.0)?;
    let matrix = header
        .numbers(
            &["TransformMatrix", "Rotation", "Orientation"],
            "TransformMatrix",
        )
        .map_err(fail)?;
    let mut direction = DMat3::IDENTITY;
    if let Some(m) = matrix {
        if m.len() != dims * dims {
            return Err(fail(format!(
                "TransformMatrix has {} numbers for {dims} dimensions",
                m.len()
            )));
        }
        let mut columns = [DVec3::X, DVec3::Y, DVec3::Z];
        for (axis, column) in columns.iter_mut().enumerate().take(n) {
            let mut c = DVec3::ZERO;
            for row in 0..n {
                c[row] = m[axis * dims + row];
            }
            *column = c;
        }
        direction = DMat3::from_cols(columns[0], columns[1], columns[2]);
    }
    let pad = |v: &[f64], fill: f64| DVec3::new(v[0], v[1], if n > 2 { v[2] } else { fill });
    let grid = [
        size[0] as usize,
        size[1] as usize,
        if n > 2 { size[2] as usize } else { 1 },
    ];
    let geometry = Geometry::new(grid, pad(&spacing, 1.0), pad(&offset, 0.0), direction)
        .map_err(|e| fail(e.to_string()))?;
    let expected = payload_bytes(&[grid[0] * channels, grid[1], grid[2]], scalar).map_err(fail)?;
    let big_endian = header.flag(&["BinaryDataByteOrderMSB", "ElementByteOrderMSB"]);
    let compressed = header.flag(&["CompressedData"]);
    let skip = header
        .get(&["HeaderSize"])
        .map_or(Ok(0i64), |v| v.parse::<i64>())
        .map_err(|_| fail("HeaderSize is not a number".into()))?;
    let file = header
        .get(&["ElementDataFile"])
        .expect("the header ends with it");
    let (data_path, data) = if file.eq_ignore_ascii_case("LOCAL") {
        (path.to_path_buf(), attached)
    } else if file.to_ascii_uppercase().starts_with("LIST") || file.contains('%') {
        return Err(fail(format!(
            "data in several files ({file:?}) is not supported"
        )));
    } else {
        data_file_beside(path, file)?
    };
    let data_fail = |problem: String| LoadError::new(&data_path, problem);
    let count = geometry.voxel_count() * channels;
    let voxels = if compressed {
        // Never read more than the data can need (a name may point at an endless device).
        let limit = expected
            .saturating_mul(2)
            .saturating_add(skip.max(0) as u64 + 1024);
        let raw = data.into_memory(limit).map_err(data_fail)?;
        // HeaderSize skips bytes before the compressed stream; -1 (the data at the end) cannot
        // be told apart there, so the whole rest is inflated.
        let stream = match usize::try_from(skip) {
            Ok(skip) => raw.get(skip..).ok_or_else(|| {
                data_fail(format!("HeaderSize {skip} is past the end of the data"))
            })?,
            Err(_) if skip == -1 => &raw[..],
            Err(_) => return Err(data_fail(format!("HeaderSize {skip} is negative"))),
        };
        inflate_voxels(stream, Compression::Zlib, 0, scalar, count, big_endian)
    } else {
        data.raw_voxels(skip, "HeaderSize", scalar, count, big_endian)
    }
    .map_err(data_fail)?;
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let [nx, ny, nz] = grid;
    let description = format!("MetaImage, {nx}x{ny}x{nz} {}, {name}", voxels.type_name());
    if channels > 1 {
        let full_scale = Colour::natural_full_scale(&voxels);
        let colour = Colour::new(channels, voxels, full_scale).map_err(fail)?;
        return Volume::from_colour(geometry, colour, Modality::Other, description + " colour")
            .map_err(|e| fail(e.to_string()));
    }
    Volume::new(
        geometry,
        voxels,
        Rescale::IDENTITY,
        Modality::Other,
        description,
    )
    .map_err(|e| fail(e.to_string()))
}

/// Write `volume` as a MetaImage: `.mha` with the data after the header, or `.mhd` with a raw
/// data file of the same stem beside it. Little endian, uncompressed, the physical values.
pub fn write(volume: &Volume, path: &Path) -> Result<(), WriteError> {
    let (voxels, channels) = crate::write::element_samples(volume);
    let element = match voxels {
        crate::volume::Voxels::U8(_) => "MET_UCHAR",
        crate::volume::Voxels::I8(_) => "MET_CHAR",
        crate::volume::Voxels::U16(_) => "MET_USHORT",
        crate::volume::Voxels::I16(_) => "MET_SHORT",
        crate::volume::Voxels::U32(_) => "MET_UINT",
        crate::volume::Voxels::I32(_) => "MET_INT",
        crate::volume::Voxels::F32(_) => "MET_FLOAT",
        crate::volume::Voxels::F64(_) => "MET_DOUBLE",
    };
    let g = &volume.geometry;
    let list = |v: &[f64]| {
        v.iter()
            .map(|x| x.to_string())
            .collect::<Vec<_>>()
            .join(" ")
    };
    let detached = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("mhd"));
    let data_name = if detached {
        let stem = path
            .file_stem()
            .ok_or_else(|| WriteError::refused(path, "no file name"))?;
        format!("{}.raw", stem.to_string_lossy())
    } else {
        "LOCAL".to_string()
    };
    // Rust prints the shortest decimal that reads back to the same f64.
    let header = format!(
        "ObjectType = Image\nNDims = 3\nBinaryData = True\nBinaryDataByteOrderMSB = False\n\
         CompressedData = False\nTransformMatrix = {}\nOffset = {}\nCenterOfRotation = 0 0 0\n\
         ElementSpacing = {}\nDimSize = {} {} {}\nElementNumberOfChannels = {channels}\nElementType = {element}\nElementDataFile = {data_name}\n",
        list(&g.direction.to_cols_array()),
        list(&g.origin.to_array()),
        list(&g.spacing.to_array()),
        g.size[0],
        g.size[1],
        g.size[2],
    );
    let body = crate::write::le_bytes(&voxels);
    let fail = |p: &Path, e: std::io::Error| WriteError::io(p, e);
    if detached {
        let data_path = path.with_file_name(&data_name);
        std::fs::write(&data_path, &body).map_err(|e| fail(&data_path, e))?;
        std::fs::write(path, header).map_err(|e| fail(path, e))
    } else {
        let mut all = header.into_bytes();
        all.extend_from_slice(&body);
        std::fs::write(path, all).map_err(|e| fail(path, e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::volume::Voxels;
    use std::path::PathBuf;

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("medxr-mha-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir.join(name)
    }

    fn oblique() -> Volume {
        let turn = DMat3::from_rotation_z(0.3) * DMat3::from_rotation_x(-0.2);
        let g = Geometry::new(
            [5, 4, 3],
            DVec3::new(0.7, 0.9, 2.5),
            DVec3::new(-12.25, 30.1, -7.0),
            turn,
        )
        .unwrap();
        let values = (0..g.voxel_count() as i16).map(|v| v * 7 - 100).collect();
        Volume::new(g, Voxels::I16(values), Rescale::IDENTITY, Modality::Ct, "x").unwrap()
    }

    #[test]
    fn mha_and_mhd_round_trip_geometry_and_values_exactly() {
        let volume = oblique();
        for name in ["round.mha", "round.mhd"] {
            let path = scratch(name);
            write(&volume, &path).unwrap();
            let back = read(&path).unwrap();
            assert_eq!(back.geometry, volume.geometry, "{name}");
            assert_eq!(back.voxels, volume.voxels, "{name}");
        }
        assert!(scratch("round.raw").exists(), "the .mhd's data beside it");
    }

    #[test]
    fn itk_conventions_compressed_big_endian_and_2d_images_are_read() {
        // TransformMatrix lists the i axis's direction first: here i runs along -y, j along +x.
        let data: Vec<u8> = (0..6u16).flat_map(|v| (v * 100).to_be_bytes()).collect();
        let mut compressed = Vec::new();
        {
            use std::io::Write;
            let mut z =
                flate2::write::ZlibEncoder::new(&mut compressed, flate2::Compression::new(6));
            z.write_all(&data).unwrap();
            z.finish().unwrap();
        }
        let mut file = b"ObjectType = Image\nNDims = 2\nBinaryData = True\nBinaryDataByteOrderMSB = True\n\
            CompressedData = True\nCompressedDataSize = 0\nTransformMatrix = 0 -1 1 0\nOffset = 10 20\n\
            ElementSpacing = 0.5 2\nDimSize = 3 2\nElementType = MET_USHORT\nElementDataFile = LOCAL\n"
            .to_vec();
        file.extend_from_slice(&compressed);
        let v = decode(&file, Path::new("two.mha")).unwrap();
        assert_eq!(v.geometry.size, [3, 2, 1]);
        assert_eq!(v.geometry.spacing, DVec3::new(0.5, 2.0, 1.0));
        assert_eq!(v.geometry.origin, DVec3::new(10.0, 20.0, 0.0));
        assert_eq!(v.geometry.direction.col(0), DVec3::new(0.0, -1.0, 0.0));
        assert_eq!(v.geometry.direction.col(1), DVec3::new(1.0, 0.0, 0.0));
        assert_eq!(v.value(2, 1, 0), 500.0);
        assert_eq!(
            v.geometry.index_to_lps(DVec3::new(1.0, 1.0, 0.0)),
            DVec3::new(12.0, 19.5, 0.0)
        );
    }

    #[test]
    fn bad_headers_are_one_line_errors() {
        let cases: [(&[u8], &str); 6] = [
            (b"NDims = 3\nDimSize = 2 2 2\n", "no ElementDataFile line ends the header"),
            (
                b"NDims = 3\nDimSize = 2 2\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n",
                "NDims 3 with DimSize of 2 numbers",
            ),
            (
                b"NDims = 3\nDimSize = 2 2 2\nElementNumberOfChannels = 2\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n",
                "2 channels per voxel",
            ),
            (
                b"NDims = 3\nDimSize = 2 2 2\nElementType = MET_UCHAR\nElementDataFile = LIST\n",
                "data in several files",
            ),
            (
                b"NDims = 3\nDimSize = 2 2 2\nElementType = MET_UCHAR\nElementDataFile = LOCAL\nabc",
                "data is truncated: 3 bytes, the header declares 8",
            ),
            (
                b"NDims = 3\nDimSize = 2 2 2\nElementType = MET_UCHAR\nElementDataFile = missing.raw\n",
                "cannot read the data file named by bad.mhd",
            ),
        ];
        for (bytes, expected) in cases {
            let e = decode(bytes, Path::new("bad.mhd")).unwrap_err().to_string();
            assert!(e.contains(expected), "{e}");
            assert_eq!(e.lines().count(), 1, "{e}");
        }
    }
}
