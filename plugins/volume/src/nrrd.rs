//! NRRD (`.nrrd` with attached data, `.nhdr` with a detached data file): raw, gzip and ascii
//! encodings, every scalar type, both endiannesses, and patient geometry read as ITK's
//! NrrdImageIO reads it (space directions → spacing and direction cosines, RAS/LAS → LPS).

use crate::colour::Colour;
use crate::data::{Compression, Data, data_file_beside, inflate_voxels, read_head};
use crate::error::LoadError;
use crate::geometry::Geometry;
use crate::scalar::{ScalarType, payload_bytes};
use crate::volume::{Modality, Rescale, Volume, Voxels};
use glam::{DMat3, DVec3};
use std::fs::File;
use std::io::Read;
use std::path::Path;

/// Header fields medxr uses, parsed; unknown fields are kept in `other`.
#[derive(Clone, Debug, Default)]
pub struct NrrdHeader {
    pub scalar: Option<ScalarType>,
    pub dimension: usize,
    pub sizes: Vec<usize>,
    pub big_endian: bool,
    pub encoding: String,
    pub space: Option<String>,
    pub space_dimension: Option<usize>,
    /// One entry per axis; `None` for a non-spatial axis ("none").
    pub space_directions: Option<Vec<Option<Vec<f64>>>>,
    pub space_origin: Option<Vec<f64>>,
    pub spacings: Option<Vec<f64>>,
    pub kinds: Option<Vec<String>>,
    pub data_file: Option<String>,
    pub byte_skip: i64,
    pub line_skip: usize,
    /// `key:=value` pairs (Slicer segmentation metadata lives here).
    pub key_values: Vec<(String, String)>,
}

fn parse_type(value: &str) -> Option<ScalarType> {
    Some(match value {
        "signed char" | "int8" | "int8_t" => ScalarType::I8,
        "uchar" | "unsigned char" | "uint8" | "uint8_t" => ScalarType::U8,
        "short" | "short int" | "signed short" | "signed short int" | "int16" | "int16_t" => {
            ScalarType::I16
        }
        "ushort" | "unsigned short" | "unsigned short int" | "uint16" | "uint16_t" => {
            ScalarType::U16
        }
        "int" | "signed int" | "int32" | "int32_t" => ScalarType::I32,
        "uint" | "unsigned int" | "uint32" | "uint32_t" => ScalarType::U32,
        "longlong"
        | "long long"
        | "long long int"
        | "signed long long"
        | "signed long long int"
        | "int64"
        | "int64_t" => ScalarType::I64,
        "ulonglong" | "unsigned long long" | "unsigned long long int" | "uint64" | "uint64_t" => {
            ScalarType::U64
        }
        "float" => ScalarType::F32,
        "double" => ScalarType::F64,
        _ => return None,
    })
}

/// "(1,0,0) none (0,0.5,0)" → vectors per axis.
fn parse_vectors(value: &str) -> Result<Vec<Option<Vec<f64>>>, String> {
    let mut out = Vec::new();
    let mut rest = value.trim();
    while !rest.is_empty() {
        if let Some(after) = rest.strip_prefix("none") {
            out.push(None);
            rest = after.trim_start();
        } else if rest.starts_with('(') {
            let end = rest
                .find(')')
                .ok_or_else(|| format!("unclosed vector in {value:?}"))?;
            let v = rest[1..end]
                .split(',')
                .map(|c| {
                    c.trim()
                        .parse::<f64>()
                        .map_err(|_| format!("bad number {c:?} in {value:?}"))
                })
                .collect::<Result<Vec<_>, _>>()?;
            out.push(Some(v));
            rest = rest[end + 1..].trim_start();
        } else {
            return Err(format!("expected a vector or none in {value:?}"));
        }
    }
    Ok(out)
}

fn parse_numbers<T: std::str::FromStr>(field: &str, value: &str) -> Result<Vec<T>, String> {
    value
        .split_whitespace()
        .map(|t| {
            t.parse::<T>()
                .map_err(|_| format!("field {field:?}: cannot read {t:?} as a number"))
        })
        .collect()
}

/// Parse the header text (magic line included). Returns the header and the byte offset after it
/// (the start of attached data).
pub(crate) fn parse_header(bytes: &[u8]) -> Result<(NrrdHeader, usize), String> {
    if !bytes.starts_with(b"NRRD000") {
        return Err("not a NRRD file (no NRRD000x magic)".into());
    }
    let mut header = NrrdHeader {
        encoding: "raw".into(),
        ..Default::default()
    };
    let mut pos = 0;
    let mut first = true;
    loop {
        let Some(len) = bytes[pos..].iter().position(|&b| b == b'\n') else {
            // A detached header may end without a blank line.
            if pos < bytes.len() {
                let line = std::str::from_utf8(&bytes[pos..]).map_err(|_| "header is not text")?;
                apply_line(&mut header, line.trim_end_matches('\r'))?;
            }
            pos = bytes.len();
            break;
        };
        let line = std::str::from_utf8(&bytes[pos..pos + len]).map_err(|_| "header is not text")?;
        let line = line.trim_end_matches('\r');
        pos += len + 1;
        if first {
            first = false;
            continue;
        }
        if line.is_empty() {
            break;
        }
        apply_line(&mut header, line)?;
    }
    if header.scalar.is_none() {
        return Err("header has no \"type\" field".into());
    }
    if header.sizes.is_empty() || header.sizes.len() != header.dimension {
        return Err(format!(
            "\"sizes\" has {} entries but \"dimension\" is {}",
            header.sizes.len(),
            header.dimension
        ));
    }
    Ok((header, pos))
}

fn apply_line(header: &mut NrrdHeader, line: &str) -> Result<(), String> {
    if line.starts_with('#') {
        return Ok(());
    }
    if let Some((key, value)) = line.split_once(":=") {
        header.key_values.push((key.to_string(), value.to_string()));
        return Ok(());
    }
    let Some((field, value)) = line.split_once(": ") else {
        return Err(format!(
            "header line {line:?} is neither \"field: value\" nor \"key:=value\""
        ));
    };
    let value = value.trim();
    match field.to_ascii_lowercase().as_str() {
        "type" => {
            header.scalar =
                Some(parse_type(value).ok_or_else(|| format!("unsupported type {value:?}"))?)
        }
        "dimension" => {
            header.dimension = value
                .parse()
                .map_err(|_| format!("bad dimension {value:?}"))?
        }
        "sizes" => header.sizes = parse_numbers("sizes", value)?,
        "endian" => header.big_endian = value == "big",
        "encoding" => header.encoding = value.to_ascii_lowercase(),
        "space" => header.space = Some(value.to_ascii_lowercase()),
        "space dimension" => {
            header.space_dimension = Some(
                value
                    .parse()
                    .map_err(|_| format!("bad space dimension {value:?}"))?,
            )
        }
        "space directions" => header.space_directions = Some(parse_vectors(value)?),
        "space origin" => {
            header.space_origin = Some(
                parse_vectors(value)?
                    .into_iter()
                    .next()
                    .flatten()
                    .ok_or("bad space origin")?,
            )
        }
        "spacings" => {
            header.spacings = Some(
                value
                    .split_whitespace()
                    .map(|t| t.parse().unwrap_or(f64::NAN))
                    .collect(),
            )
        }
        "kinds" => header.kinds = Some(value.split_whitespace().map(str::to_string).collect()),
        "data file" | "datafile" => header.data_file = Some(value.to_string()),
        "byte skip" | "byteskip" => {
            header.byte_skip = value
                .parse()
                .map_err(|_| format!("bad byte skip {value:?}"))?
        }
        "line skip" | "lineskip" => {
            header.line_skip = value
                .parse()
                .map_err(|_| format!("bad line skip {value:?}"))?
        }
        _ => {}
    }
    Ok(())
}

/// One segment of a 3D Slicer segmentation (`.seg.nrrd`), from the header's `SegmentN_*` keys.
#[derive(Clone, Debug, PartialEq)]
pub struct Segment {
    pub id: String,
    pub name: String,
    /// sRGB components in [0, 1].
    pub color: [f32; 3],
    /// Voxel value marking the segment in its layer.
    pub label_value: i64,
    pub layer: usize,
}

/// The segments a Slicer segmentation header declares, in order; empty for other NRRDs.
pub(crate) fn segments(header: &NrrdHeader) -> Result<Vec<Segment>, String> {
    let value = |n: usize, key: &str| {
        let wanted = format!("Segment{n}_{key}");
        header
            .key_values
            .iter()
            .find(|(k, _)| *k == wanted)
            .map(|(_, v)| v.trim().to_string())
    };
    let mut out = Vec::new();
    for n in 0.. {
        let Some(name) = value(n, "Name") else { break };
        let color = value(n, "Color").unwrap_or_else(|| "0.5 0.5 0.5".into());
        let rgb: Vec<f32> = color
            .split_whitespace()
            .filter_map(|c| c.parse().ok())
            .collect();
        let [r, g, b] = rgb[..] else {
            return Err(format!("Segment{n}_Color {color:?} is not three numbers"));
        };
        let label_value = value(n, "LabelValue")
            .map_or(Ok(1), |v| v.parse())
            .map_err(|_| format!("Segment{n}_LabelValue is not an integer"))?;
        let layer = value(n, "Layer")
            .map_or(Ok(0), |v| v.parse())
            .map_err(|_| format!("Segment{n}_Layer is not an integer"))?;
        out.push(Segment {
            id: value(n, "ID").unwrap_or_else(|| format!("Segment_{n}")),
            name,
            color: [r, g, b],
            label_value,
            layer,
        });
    }
    Ok(out)
}

/// A Slicer segmentation: one label volume per layer (Slicer stores overlapping segments in
/// separate layers along a leading axis) and the segment table.
#[derive(Clone, Debug, PartialEq)]
pub struct Segmentation {
    pub layers: Vec<Volume>,
    pub segments: Vec<Segment>,
}

/// Read a Slicer `.seg.nrrd`, single- or multi-layer.
pub fn read_segmentation(path: &Path) -> Result<Segmentation, LoadError> {
    let bytes = std::fs::read(path).map_err(|e| LoadError::caused(path, "cannot read", e))?;
    let (header, _) = parse_header(&bytes).map_err(|e| LoadError::new(path, e))?;
    let segments = segments(&header).map_err(|e| LoadError::new(path, e))?;
    let layers = decode_components(&bytes, path)?;
    if let Some(s) = segments.iter().find(|s| s.layer >= layers.len()) {
        return Err(LoadError::new(
            path,
            format!(
                "segment {:?} is in layer {} but the file has {}",
                s.name,
                s.layer,
                layers.len()
            ),
        ));
    }
    Ok(Segmentation { layers, segments })
}

/// Sign flips taking the header's space to LPS (ITK reads RAS and LAS by flipping axes).
fn to_lps_flip(space: Option<&str>) -> Result<DVec3, String> {
    Ok(match space {
        None | Some("left-posterior-superior" | "lps" | "3d-right-handed") => DVec3::ONE,
        Some("right-anterior-superior" | "ras") => DVec3::new(-1.0, -1.0, 1.0),
        Some("left-anterior-superior" | "las") => DVec3::new(1.0, -1.0, 1.0),
        Some(other) => {
            return Err(format!(
                "space {other:?} is not a patient space medxr reads"
            ));
        }
    })
}

/// Geometry of the spatial axes (2D images get a unit third axis) and the number of components
/// per voxel (the size of a leading non-spatial axis, as layered Slicer segmentations have).
fn geometry(header: &NrrdHeader) -> Result<(Geometry, usize), String> {
    let spatial: Vec<usize> = match &header.space_directions {
        Some(dirs) => (0..header.dimension)
            .filter(|&a| dirs.get(a).is_some_and(|d| d.is_some()))
            .collect(),
        None => (0..header.dimension).collect(),
    };
    let components = match header.dimension - spatial.len() {
        0 => 1,
        1 if spatial.first() == Some(&1) => header.sizes[0],
        n => {
            return Err(format!(
                "{n} of {} axes are not spatial: only a leading component axis is supported",
                header.dimension
            ));
        }
    };
    if !(1..=3).contains(&spatial.len()) {
        return Err(format!(
            "{}-dimensional images are not supported",
            spatial.len()
        ));
    }
    let flip = to_lps_flip(header.space.as_deref())?;
    let mut size = [1usize; 3];
    let mut spacing = DVec3::ONE;
    let mut columns = [DVec3::X, DVec3::Y, DVec3::Z];
    for (n, &axis) in spatial.iter().enumerate() {
        size[n] = header.sizes[axis];
        match &header.space_directions {
            Some(dirs) => {
                let v = dirs[axis].as_ref().expect("spatial axis");
                let mut d = DVec3::ZERO;
                for (c, value) in v.iter().take(3).enumerate() {
                    d[c] = *value;
                }
                let norm = d.length();
                if !(norm.is_finite() && norm > 0.0) {
                    return Err(format!("space direction of axis {axis} has no length"));
                }
                spacing[n] = norm;
                columns[n] = d / norm * flip;
            }
            None => {
                let s = header
                    .spacings
                    .as_ref()
                    .and_then(|s| s.get(axis))
                    .copied()
                    .unwrap_or(1.0);
                spacing[n] = if s.is_finite() && s > 0.0 { s } else { 1.0 };
            }
        }
    }
    // Complete a 2D basis with the normal so the third axis is right-handed.
    if spatial.len() < 3 {
        columns[2] = columns[0]
            .cross(columns[1])
            .try_normalize()
            .unwrap_or(DVec3::Z);
    }
    let mut origin = DVec3::ZERO;
    if let Some(o) = &header.space_origin {
        for (c, value) in o.iter().take(3).enumerate() {
            origin[c] = *value;
        }
        origin *= flip;
    }
    let geometry = Geometry::new(
        size,
        spacing,
        origin,
        DMat3::from_cols(columns[0], columns[1], columns[2]),
    )
    .map_err(|e| e.to_string())?;
    Ok((geometry, components))
}

/// A leading axis of 3 or 4 colour or vector components (what Slicer and ITK write for RGB(A)
/// images); layered segmentations' "list" axes stay layers.
fn is_colour(header: &NrrdHeader, components: usize) -> bool {
    let kind = header
        .kinds
        .as_ref()
        .and_then(|k| k.first())
        .map(|k| k.to_ascii_lowercase());
    matches!(components, 3 | 4)
        && matches!(
            kind.as_deref(),
            Some(
                "rgb-color"
                    | "rgba-color"
                    | "3-color"
                    | "4-color"
                    | "vector"
                    | "3-vector"
                    | "4-vector"
            )
        )
}

/// Split interleaved components (component fastest) into one voxel array each.
fn split_components(voxels: Voxels, components: usize) -> Vec<Voxels> {
    if components == 1 {
        return vec![voxels];
    }
    macro_rules! split {
        ($($variant:ident),*) => {
            match voxels {
                $(Voxels::$variant(v) => (0..components)
                    .map(|c| Voxels::$variant(v.iter().skip(c).step_by(components).copied().collect()))
                    .collect(),)*
            }
        };
    }
    split!(U8, I8, U16, I16, U32, I32, F32, F64)
}

/// Headers longer than this are read with the whole file.
const HEAD_BYTES: u64 = 1 << 16;

/// Read a NRRD file. Input files are opened read-only; raw data are read straight into the
/// voxels.
pub fn read(path: &Path) -> Result<Volume, LoadError> {
    single(read_components(path)?, path)
}

/// Decode NRRD `bytes` read from `path` (a detached data file is looked for beside `path`).
pub fn decode(bytes: &[u8], path: &Path) -> Result<Volume, LoadError> {
    single(decode_components(bytes, path)?, path)
}

fn single(mut volumes: Vec<Volume>, path: &Path) -> Result<Volume, LoadError> {
    if volumes.len() != 1 {
        return Err(LoadError::new(
            path,
            format!(
                "{} components per voxel: medxr reads scalar volumes (and layered segmentations)",
                volumes.len()
            ),
        ));
    }
    Ok(volumes.remove(0))
}

/// [`decode_components`] of the file at `path`, its header read first and its data after.
fn read_components(path: &Path) -> Result<Vec<Volume>, LoadError> {
    let cannot_read = |e: std::io::Error| LoadError::caused(path, "cannot read", e);
    let mut file = File::open(path).map_err(cannot_read)?;
    let head = read_head(&mut file, HEAD_BYTES).map_err(cannot_read)?;
    // The blank line that ends the header.
    let header_end = (0..head.len()).find(|&i| {
        head[i] == b'\n' && (head[i + 1..].starts_with(b"\n") || head[i + 1..].starts_with(b"\r\n"))
    });
    match header_end {
        Some(end) if (head.len() as u64) == HEAD_BYTES => {
            let header_bytes = &head[..(end + 3).min(head.len())];
            let (header, start) =
                parse_header(header_bytes).map_err(|e| LoadError::new(path, e))?;
            let data = Data::File {
                file,
                start: start as u64,
            };
            decode_parsed(&header, data, path)
        }
        // A short file, or a header longer than the head: all of it in memory.
        _ => {
            let mut bytes = head;
            file.read_to_end(&mut bytes).map_err(cannot_read)?;
            decode_components(&bytes, path)
        }
    }
}

/// Decode a NRRD into one volume per component of its leading non-spatial axis (one volume for a
/// scalar image).
pub fn decode_components(bytes: &[u8], path: &Path) -> Result<Vec<Volume>, LoadError> {
    let (header, data_start) = parse_header(bytes).map_err(|e| LoadError::new(path, e))?;
    decode_parsed(&header, Data::Memory(&bytes[data_start..]), path)
}

/// The volumes of a parsed header whose attached data (if any) are `attached`.
fn decode_parsed(
    header: &NrrdHeader,
    attached: Data,
    path: &Path,
) -> Result<Vec<Volume>, LoadError> {
    let fail = |problem: String| LoadError::new(path, problem);
    let scalar = header.scalar.expect("checked by parse_header");
    let (geometry, components) = geometry(header).map_err(fail)?;
    let expected = payload_bytes(&header.sizes, scalar).map_err(fail)?;
    let count = geometry.voxel_count() * components;

    let (data_path, data) = match &header.data_file {
        None => (path.to_path_buf(), attached),
        Some(name) if name.starts_with("LIST") || name.contains('%') => {
            return Err(fail(format!("multi-file data ({name:?}) is not supported")));
        }
        Some(name) => data_file_beside(path, name)?,
    };
    let data_fail = |problem: String| LoadError::new(&data_path, problem);
    // Never read more than the data can need (a name may point at an endless device).
    let limit = expected
        .saturating_mul(2)
        .saturating_add(header.byte_skip.max(0) as u64 + (1 << 20));
    let big_endian = header.big_endian;

    let voxels = match header.encoding.as_str() {
        "raw" if header.line_skip == 0 => data
            .raw_voxels(header.byte_skip, "byte skip", scalar, count, big_endian)
            .map_err(data_fail)?,
        "raw" => {
            let bytes = data.into_memory(limit).map_err(data_fail)?;
            let body = skip_lines(&bytes, header.line_skip).map_err(data_fail)?;
            Data::Memory(body)
                .raw_voxels(header.byte_skip, "byte skip", scalar, count, big_endian)
                .map_err(data_fail)?
        }
        "gzip" | "gz" => {
            // Teem allows "byte skip: -1" (data at the end) for raw data only.
            let lead = u64::try_from(header.byte_skip).map_err(|_| {
                data_fail(format!(
                    "byte skip {} is only allowed with raw encoding",
                    header.byte_skip
                ))
            })?;
            let bytes = data.into_memory(limit).map_err(data_fail)?;
            let stream = skip_lines(&bytes, header.line_skip).map_err(data_fail)?;
            inflate_voxels(stream, Compression::Gzip, lead, scalar, count, big_endian)
                .map_err(data_fail)?
        }
        "ascii" | "text" | "txt" => {
            let bytes = data.into_memory(limit).map_err(data_fail)?;
            let raw = skip_lines(&bytes, header.line_skip).map_err(data_fail)?;
            let text =
                std::str::from_utf8(raw).map_err(|_| data_fail("ascii data is not text".into()))?;
            let values: Vec<f64> = text
                .split(|c: char| c.is_whitespace() || c == ',')
                .filter(|t| !t.is_empty())
                .take(count + 1)
                .map(|t| {
                    t.parse::<f64>()
                        .map_err(|_| data_fail(format!("ascii data has a non-number {t:?}")))
                })
                .collect::<Result<_, _>>()?;
            if values.len() != count {
                return Err(data_fail(format!(
                    "ascii data has {} values, the header declares {count}",
                    values.len()
                )));
            }
            scalar.from_f64s(&values)
        }
        other => {
            return Err(fail(format!(
                "encoding {other:?} is not supported (raw, gzip and ascii are)"
            )));
        }
    };

    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let [nx, ny, nz] = geometry.size;
    if is_colour(header, components) {
        let full_scale = Colour::natural_full_scale(&voxels);
        let colour = Colour::new(components, voxels, full_scale).map_err(fail)?;
        let description = format!(
            "NRRD, {nx}x{ny}x{nz} {} colour, {name}",
            colour.samples.type_name()
        );
        return Ok(vec![
            Volume::from_colour(geometry, colour, Modality::Other, description)
                .map_err(|e| fail(e.to_string()))?,
        ]);
    }
    split_components(voxels, components)
        .into_iter()
        .enumerate()
        .map(|(c, voxels)| {
            let layer = if components > 1 {
                format!(" (component {c} of {components})")
            } else {
                String::new()
            };
            let description = format!("NRRD, {nx}x{ny}x{nz} {}, {name}{layer}", voxels.type_name());
            Volume::new(
                geometry.clone(),
                voxels,
                Rescale::IDENTITY,
                Modality::Other,
                description,
            )
            .map_err(|e| fail(e.to_string()))
        })
        .collect()
}

fn skip_lines(raw: &[u8], lines: usize) -> Result<&[u8], String> {
    let mut rest = raw;
    for _ in 0..lines {
        let n = rest
            .iter()
            .position(|&b| b == b'\n')
            .ok_or("data ends inside the lines to skip")?;
        rest = &rest[n + 1..];
    }
    Ok(rest)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    fn write_temp(name: &str, bytes: &[u8]) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("medxr-nrrd-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join(name);
        std::fs::write(&p, bytes).unwrap();
        p
    }

    fn attached(header: &str, data: &[u8]) -> Vec<u8> {
        let mut v = format!("NRRD0004\n{header}\n\n").into_bytes();
        v.extend_from_slice(data);
        v
    }

    #[test]
    fn raw_big_endian_ras_is_converted_to_lps() {
        let data: Vec<u8> = (0..2 * 3 * 2)
            .flat_map(|v: i16| (v * 10).to_be_bytes())
            .collect();
        let p = write_temp(
            "ras.nrrd",
            &attached(
                "type: short\ndimension: 3\nspace: right-anterior-superior\nsizes: 2 3 2\n\
                 space directions: (2,0,0) (0,0.5,0) (0,0,3)\nendian: big\nencoding: raw\n\
                 space origin: (10,20,30)",
                &data,
            ),
        );
        let vol = read(&p).unwrap();
        assert_eq!(vol.geometry.size, [2, 3, 2]);
        assert_eq!(vol.geometry.spacing, DVec3::new(2.0, 0.5, 3.0));
        assert_eq!(vol.geometry.origin, DVec3::new(-10.0, -20.0, 30.0));
        assert_eq!(
            vol.geometry.direction,
            DMat3::from_diagonal(DVec3::new(-1.0, -1.0, 1.0))
        );
        assert_eq!(vol.value(1, 2, 1), 110.0);
    }

    #[test]
    fn gzip_and_ascii_encodings_decode_the_same_values() {
        let values: Vec<f32> = vec![0.5, -1.0, 2.25, 3.0];
        let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
        std::io::Write::write_all(
            &mut gz,
            &values
                .iter()
                .flat_map(|v| v.to_le_bytes())
                .collect::<Vec<_>>(),
        )
        .unwrap();
        let head = "type: float\ndimension: 2\nsizes: 2 2\nspacings: 0.7 0.9\nendian: little";
        let a = read(&write_temp(
            "g.nrrd",
            &attached(&format!("{head}\nencoding: gzip"), &gz.finish().unwrap()),
        ))
        .unwrap();
        let b = read(&write_temp(
            "a.nrrd",
            &attached(&format!("{head}\nencoding: ascii"), b"0.5 -1\n2.25 3\n"),
        ))
        .unwrap();
        assert_eq!(a.voxels, Voxels::F32(values));
        assert_eq!(a.voxels, b.voxels);
        assert_eq!(a.geometry.size, [2, 2, 1]);
        assert_eq!(a.geometry.spacing, DVec3::new(0.7, 0.9, 1.0));
    }

    #[test]
    fn detached_header_reads_its_data_file_and_reports_it_missing() {
        let dir = write_temp("d.raw", &[1, 2, 3, 4, 5, 6])
            .parent()
            .unwrap()
            .to_path_buf();
        let nhdr = write_temp(
            "d.nhdr",
            b"NRRD0004\ntype: uchar\ndimension: 2\nsizes: 3 2\nencoding: raw\ndata file: d.raw\n",
        );
        assert_eq!(read(&nhdr).unwrap().value(2, 1, 0), 6.0);
        let missing = write_temp(
            "m.nhdr",
            b"NRRD0004\ntype: uchar\ndimension: 2\nsizes: 3 2\ndata file: gone.raw\n",
        );
        let e = read(&missing).unwrap_err();
        assert_eq!(e.path, dir.join("gone.raw"));
        assert!(
            e.to_string().contains("cannot read the data file named by"),
            "{e}"
        );
    }

    #[test]
    fn slicer_segmentation_header_gives_the_segment_table() {
        let head = "type: uchar\ndimension: 3\nsizes: 2 1 1\nencoding: raw\n\
                    Segment0_ID:=Segment_1\nSegment0_Name:=lung left\nSegment0_Color:=0.5 0.25 1\nSegment0_LabelValue:=1\nSegment0_Layer:=0\n\
                    Segment1_ID:=tumour\nSegment1_Name:=tumour\nSegment1_Color:=1 0 0\nSegment1_LabelValue:=2\nSegment1_Layer:=0";
        let p = write_temp("s.seg.nrrd", &attached(head, &[1, 2]));
        let seg = read_segmentation(&p).unwrap();
        assert_eq!(seg.layers.len(), 1);
        assert_eq!(seg.layers[0].value(1, 0, 0), 2.0);
        let table = &seg.segments;
        assert_eq!(table.len(), 2);
        assert_eq!(
            table[0],
            Segment {
                id: "Segment_1".into(),
                name: "lung left".into(),
                color: [0.5, 0.25, 1.0],
                label_value: 1,
                layer: 0
            }
        );
        assert_eq!(
            (table[1].name.as_str(), table[1].label_value),
            ("tumour", 2)
        );
        let wrong = write_temp(
            "w.seg.nrrd",
            &attached(
                &head.replace("Segment1_Layer:=0", "Segment1_Layer:=1"),
                &[1, 2],
            ),
        );
        assert!(
            read_segmentation(&wrong)
                .unwrap_err()
                .to_string()
                .contains("is in layer 1 but the file has 1")
        );
        // Two overlapping segments in two layers along a leading list axis (component fastest).
        let layered_head = "type: uchar\ndimension: 4\nspace: left-posterior-superior\nsizes: 2 3 1 1\n\
                            space directions: none (1,0,0) (0,1,0) (0,0,1)\nkinds: list domain domain domain\n\
                            encoding: raw\nspace origin: (0,0,0)\n\
                            Segment0_Name:=a\nSegment0_Color:=1 0 0\nSegment0_Layer:=0\nSegment0_LabelValue:=1\n\
                            Segment1_Name:=b\nSegment1_Color:=0 1 0\nSegment1_Layer:=1\nSegment1_LabelValue:=1";
        let p = write_temp(
            "layers.seg.nrrd",
            &attached(layered_head, &[1, 0, 1, 1, 0, 1]),
        );
        let seg = read_segmentation(&p).unwrap();
        assert_eq!(seg.layers.len(), 2);
        assert_eq!(seg.layers[0].voxels, Voxels::U8(vec![1, 1, 0]));
        assert_eq!(seg.layers[1].voxels, Voxels::U8(vec![0, 1, 1]));
        assert_eq!(seg.layers[1].geometry.size, [3, 1, 1]);
        let e = decode(&std::fs::read(&p).unwrap(), &p).unwrap_err();
        assert!(e.to_string().contains("2 components per voxel"), "{e}");
    }

    #[test]
    fn bad_input_gives_clear_errors() {
        let e = read(&write_temp("x.nrrd", b"P5\n2 2\n")).unwrap_err();
        assert!(
            e.to_string()
                .ends_with("not a NRRD file (no NRRD000x magic)"),
            "{e}"
        );
        let e = read(&write_temp(
            "t.nrrd",
            &attached(
                "type: short\ndimension: 2\nsizes: 4 4\nencoding: raw",
                &[0; 10],
            ),
        ))
        .unwrap_err();
        assert!(
            e.to_string()
                .ends_with("data is truncated: 10 bytes, the header declares 32"),
            "{e}"
        );
        let e = read(&write_temp(
            "h.nrrd",
            &attached("type: short\ndimension: 3\nsizes: 90000 90000 90000", &[]),
        ))
        .unwrap_err();
        assert!(e.to_string().contains("exceeds the 8 GiB limit"), "{e}");
        let e = read(&write_temp(
            "s.nrrd",
            &attached("type: short\ndimension: 3\nsizes: 4 4", &[]),
        ))
        .unwrap_err();
        assert!(
            e.to_string()
                .contains("\"sizes\" has 2 entries but \"dimension\" is 3"),
            "{e}"
        );
    }
}
