//! Mesh files in: STL (binary and ASCII), OBJ, PLY (ASCII and binary, either byte order) and
//! binary glTF (`.glb`). Positions come back in LPS millimetres, as the writers put them.
//!
//! These files come from anywhere, so every count a file declares is checked against the bytes
//! it holds before anything is allocated for it, all size arithmetic is checked, and every index
//! is checked against the vertices: a malformed file is one [`MeshReadError`], never a panic.

use crate::Mesh;
use crate::export::Format;
use glam::{DMat3, DMat4, DQuat, DVec3};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// Why a mesh file could not be read, with the file it concerns.
#[derive(Debug, thiserror::Error)]
pub enum MeshReadError {
    #[error("{}: cannot read", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: read .stl, .obj, .ply or .glb", path.display())]
    UnknownFormat { path: PathBuf },
    #[error("{}", path.display())]
    Malformed {
        path: PathBuf,
        #[source]
        source: Malformed,
    },
}

medxr_volume::error_messages!(MeshReadError);

/// What is wrong with a mesh file's contents.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
#[error("{0}")]
pub struct Malformed(pub String);

type Parsed<T> = Result<T, Malformed>;

fn bad<T>(problem: impl Into<String>) -> Parsed<T> {
    Err(Malformed(problem.into()))
}

/// Read a mesh file, its format from the file name. Normals are recomputed from the faces when
/// the file has none for every vertex.
pub fn read(path: &Path) -> Result<Mesh, MeshReadError> {
    let format = Format::from_path(path).ok_or_else(|| MeshReadError::UnknownFormat {
        path: path.to_path_buf(),
    })?;
    let bytes = std::fs::read(path).map_err(|source| MeshReadError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse(&bytes, format).map_err(|source| MeshReadError::Malformed {
        path: path.to_path_buf(),
        source,
    })
}

/// Parse a mesh file's bytes (see [`read`]).
pub fn parse(bytes: &[u8], format: Format) -> Parsed<Mesh> {
    let mut mesh = match format {
        Format::Stl => parse_stl(bytes),
        Format::Obj => parse_obj(bytes),
        Format::Ply => parse_ply(bytes),
        Format::Glb => parse_glb(bytes),
    }?;
    if let Some(n) = mesh
        .positions
        .iter()
        .position(|p| !p.iter().all(|c| c.is_finite()))
    {
        return bad(format!(
            "vertex {n} has a coordinate that is not a finite number"
        ));
    }
    if let Some(&v) = mesh
        .triangles
        .iter()
        .flatten()
        .find(|&&v| v as usize >= mesh.positions.len())
    {
        return bad(format!(
            "a face refers to vertex {v}, but the file has {} vertices",
            mesh.positions.len()
        ));
    }
    if mesh.normals.len() != mesh.positions.len()
        || !mesh
            .normals
            .iter()
            .all(|n| crate::smooth::is_unit_normal(*n))
    {
        crate::smooth::recompute_normals(&mut mesh);
    }
    Ok(mesh)
}

/// A vertex index from a file's 64-bit value, or why it cannot be one.
fn index(value: i64) -> Parsed<u32> {
    u32::try_from(value).or_else(|_| bad(format!("vertex index {value} is out of range")))
}

/// Polygon corners fanned into triangles; a polygon needs at least three corners.
fn fan(
    triangles: &mut Vec<[u32; 3]>,
    corners: &[u32],
    what: impl FnOnce() -> String,
) -> Parsed<()> {
    if corners.len() < 3 {
        return bad(format!(
            "{} has {} corners; a face needs 3",
            what(),
            corners.len()
        ));
    }
    for k in 1..corners.len() - 1 {
        triangles.push([corners[0], corners[k], corners[k + 1]]);
    }
    Ok(())
}

/// Binary STL when the size is exactly what its triangle count says, or when it is not ASCII
/// (`solid ...`); corners that coincide exactly are welded into one vertex.
fn parse_stl(bytes: &[u8]) -> Parsed<Mesh> {
    let declared = (bytes.len() >= 84)
        .then(|| u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as u64);
    let binary_size = declared.map(|count| 84 + 50 * count);
    // Binary files may start with "solid" too; an ASCII one is text throughout.
    let ascii =
        bytes.trim_ascii_start().starts_with(b"solid") && std::str::from_utf8(bytes).is_ok();
    if binary_size != Some(bytes.len() as u64) && ascii {
        return parse_stl_ascii(bytes);
    }
    // Bytes past the declared triangles are ignored, as other readers do.
    let (Some(count), Some(size)) = (declared, binary_size) else {
        return bad("too short for a binary STL");
    };
    if size > bytes.len() as u64 {
        return bad(format!(
            "declares {count} triangles but holds {}",
            (bytes.len() - 84) / 50
        ));
    }
    let mut welder = Welder::default();
    for record in bytes[84..size as usize].chunks_exact(50) {
        let corner = |c: usize| {
            [0, 1, 2].map(|k| {
                let at = 12 + 12 * c + 4 * k;
                f32::from_le_bytes([record[at], record[at + 1], record[at + 2], record[at + 3]])
            })
        };
        let triangle = [0, 1, 2].map(|c| welder.vertex(corner(c)));
        welder.mesh.triangles.push(triangle);
    }
    Ok(welder.mesh)
}

/// Merges corners with identical coordinates, as STL stores every triangle's corners apart.
#[derive(Default)]
struct Welder {
    mesh: Mesh,
    seen: HashMap<[u32; 3], u32>,
}

impl Welder {
    fn vertex(&mut self, p: [f32; 3]) -> u32 {
        let mesh = &mut self.mesh;
        *self.seen.entry(p.map(f32::to_bits)).or_insert_with(|| {
            mesh.positions.push(p);
            mesh.positions.len() as u32 - 1
        })
    }
}

fn parse_stl_ascii(bytes: &[u8]) -> Parsed<Mesh> {
    let text = std::str::from_utf8(bytes).or_else(|_| bad("not text"))?;
    let mut welder = Welder::default();
    let mut corners: Option<Vec<u32>> = None;
    for (n, line) in text.lines().enumerate() {
        let mut words = line.split_whitespace();
        match (words.next(), corners.as_mut()) {
            (Some("outer"), None) => corners = Some(Vec::new()),
            (Some("vertex"), Some(loop_corners)) => {
                let p = numbers::<3>(words, || format!("line {}", n + 1))?;
                loop_corners.push(welder.vertex(p));
            }
            (Some("endloop"), Some(loop_corners)) => {
                fan(&mut welder.mesh.triangles, loop_corners, || {
                    format!("the loop ending on line {}", n + 1)
                })?;
                corners = None;
            }
            (Some("vertex" | "endloop"), None) | (Some("outer"), Some(_)) => {
                return bad(format!(
                    "line {}: {:?} outside a facet's loop",
                    n + 1,
                    line.trim()
                ));
            }
            _ => {}
        }
    }
    if corners.is_some() {
        return bad("the file ends inside a facet's loop");
    }
    if welder.mesh.triangles.is_empty() {
        return bad("an ASCII STL without facets");
    }
    Ok(welder.mesh)
}

/// The first `N` words as numbers; more may follow (OBJ's `w` and vertex colours).
fn numbers<'a, const N: usize>(
    mut words: impl Iterator<Item = &'a str>,
    place: impl Fn() -> String,
) -> Parsed<[f32; N]> {
    let mut out = [0.0; N];
    for (k, slot) in out.iter_mut().enumerate() {
        let word = words
            .next()
            .ok_or_else(|| Malformed(format!("{}: {N} numbers expected, {k} found", place())))?;
        *slot = word
            .parse()
            .or_else(|_| bad(format!("{}: {word:?} is not a number", place())))?;
    }
    Ok(out)
}

/// OBJ: `v`, `vn` and `f` (polygons fanned; `i`, `i/t`, `i//n`, `i/t/n` corners; negative
/// indices count back from the last vertex). Normals are kept when there is one per vertex.
fn parse_obj(bytes: &[u8]) -> Parsed<Mesh> {
    let text = std::str::from_utf8(bytes).or_else(|_| bad("not UTF-8 text"))?;
    let mut mesh = Mesh::default();
    let mut normals = Vec::new();
    let mut corners = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let place = || format!("line {}", n + 1);
        let mut words = line.split_whitespace();
        match words.next() {
            Some("v") => mesh.positions.push(numbers::<3>(words, place)?),
            Some("vn") => normals.push(numbers::<3>(words, place)?),
            Some("f") => {
                corners.clear();
                for word in words {
                    let value: i64 = word
                        .split('/')
                        .next()
                        .and_then(|i| i.parse().ok())
                        .ok_or_else(|| {
                            Malformed(format!("{}: bad face corner {word:?}", place()))
                        })?;
                    let zero_based = match value {
                        0 => {
                            return bad(format!("{}: vertex index 0 (OBJ counts from 1)", place()));
                        }
                        v if v < 0 => mesh.positions.len() as i64 + v,
                        v => v - 1,
                    };
                    corners.push(index(zero_based)?);
                }
                fan(&mut mesh.triangles, &corners, || {
                    format!("the face on {}", place())
                })?;
            }
            _ => {}
        }
    }
    if normals.len() == mesh.positions.len() {
        mesh.normals = normals;
    }
    Ok(mesh)
}

/// A PLY property's scalar type.
#[derive(Clone, Copy, Debug)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(name: &str) -> Option<Self> {
        Some(match name {
            "char" | "int8" => Self::I8,
            "uchar" | "uint8" => Self::U8,
            "short" | "int16" => Self::I16,
            "ushort" | "uint16" => Self::U16,
            "int" | "int32" => Self::I32,
            "uint" | "uint32" => Self::U32,
            "float" | "float32" => Self::F32,
            "double" | "float64" => Self::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Self::I8 | Self::U8 => 1,
            Self::I16 | Self::U16 => 2,
            Self::I32 | Self::U32 | Self::F32 => 4,
            Self::F64 => 8,
        }
    }

    fn is_integer(self) -> bool {
        !matches!(self, Self::F32 | Self::F64)
    }
}

#[derive(Debug)]
enum Property {
    Scalar(String, Scalar),
    List(String, Scalar, Scalar),
}

#[derive(Debug)]
struct Element {
    name: String,
    count: usize,
    properties: Vec<Property>,
}

#[derive(Clone, Copy, PartialEq)]
enum PlyEncoding {
    Ascii,
    Little,
    Big,
}

/// Reads a PLY body's values one at a time, in its encoding.
struct PlyBody<'a> {
    encoding: PlyEncoding,
    bytes: &'a [u8],
    at: usize,
}

impl PlyBody<'_> {
    fn value(&mut self, scalar: Scalar) -> Parsed<f64> {
        if self.encoding == PlyEncoding::Ascii {
            let rest = &self.bytes[self.at..];
            let start = rest
                .iter()
                .position(|b| !b.is_ascii_whitespace())
                .ok_or_else(|| Malformed("the data ends early".into()))?;
            let len = rest[start..]
                .iter()
                .position(|b| b.is_ascii_whitespace())
                .unwrap_or(rest.len() - start);
            let word = &rest[start..start + len];
            self.at += start + len;
            let text = std::str::from_utf8(word).unwrap_or("?");
            let value: f64 = text
                .parse()
                .or_else(|_| bad(format!("{text:?} is not a number")))?;
            if scalar.is_integer() && value.fract() != 0.0 {
                return bad(format!("{text:?} is not an integer"));
            }
            return Ok(value);
        }
        let size = scalar.size();
        let raw = self
            .bytes
            .get(self.at..self.at + size)
            .ok_or_else(|| Malformed("the data ends early".into()))?;
        self.at += size;
        let mut b = [0u8; 8];
        b[..size].copy_from_slice(raw);
        if self.encoding == PlyEncoding::Big {
            b[..size].reverse();
        }
        Ok(match scalar {
            Scalar::I8 => b[0] as i8 as f64,
            Scalar::U8 => b[0] as f64,
            Scalar::I16 => i16::from_le_bytes([b[0], b[1]]) as f64,
            Scalar::U16 => u16::from_le_bytes([b[0], b[1]]) as f64,
            Scalar::I32 => i32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            Scalar::U32 => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            Scalar::F32 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            Scalar::F64 => f64::from_le_bytes(b),
        })
    }

    fn remaining(&self) -> usize {
        self.bytes.len() - self.at
    }
}

fn ply_header(bytes: &[u8]) -> Parsed<(PlyEncoding, Vec<Element>, usize)> {
    if !bytes.starts_with(b"ply") {
        return bad("not a PLY file (no \"ply\" line)");
    }
    let marker = bytes
        .windows(10)
        .position(|w| w == b"end_header")
        .ok_or_else(|| Malformed("no end_header".into()))?;
    let mut end = marker + 10;
    if bytes.get(end) == Some(&b'\r') {
        end += 1;
    }
    if bytes.get(end) != Some(&b'\n') {
        return bad("end_header is not followed by a line break");
    }
    let header = std::str::from_utf8(&bytes[..end]).or_else(|_| bad("the header is not text"))?;
    let mut encoding = None;
    let mut elements: Vec<Element> = Vec::new();
    for line in header.lines() {
        let words: Vec<&str> = line.split_whitespace().collect();
        match words.as_slice() {
            ["format", kind, _version] => {
                encoding = Some(match *kind {
                    "ascii" => PlyEncoding::Ascii,
                    "binary_little_endian" => PlyEncoding::Little,
                    "binary_big_endian" => PlyEncoding::Big,
                    other => return bad(format!("unknown PLY format {other:?}")),
                })
            }
            ["element", name, count] => elements.push(Element {
                name: name.to_string(),
                count: count
                    .parse()
                    .or_else(|_| bad(format!("bad count in {line:?}")))?,
                properties: Vec::new(),
            }),
            ["property", "list", count, item, name] => {
                let (Some(count), Some(item)) = (Scalar::parse(count), Scalar::parse(item)) else {
                    return bad(format!("unknown type in {line:?}"));
                };
                if !count.is_integer() {
                    return bad(format!("a list's count must be an integer in {line:?}"));
                }
                let element = elements
                    .last_mut()
                    .ok_or_else(|| Malformed(format!("{line:?} before any element")))?;
                element
                    .properties
                    .push(Property::List(name.to_string(), count, item));
            }
            ["property", kind, name] => {
                let kind = Scalar::parse(kind)
                    .ok_or_else(|| Malformed(format!("unknown type in {line:?}")))?;
                let element = elements
                    .last_mut()
                    .ok_or_else(|| Malformed(format!("{line:?} before any element")))?;
                element
                    .properties
                    .push(Property::Scalar(name.to_string(), kind));
            }
            ["property", ..] => return bad(format!("malformed {line:?}")),
            _ => {}
        }
    }
    let encoding = encoding.ok_or_else(|| Malformed("no format line".into()))?;
    Ok((encoding, elements, end + 1))
}

/// PLY with `x y z` (optionally `nx ny nz`) vertices of any numeric type and a face list
/// (`vertex_indices` or `vertex_index`); other elements and properties are read past.
fn parse_ply(bytes: &[u8]) -> Parsed<Mesh> {
    let (encoding, elements, start) = ply_header(bytes)?;
    let mut body = PlyBody {
        encoding,
        bytes,
        at: start,
    };
    let mut mesh = Mesh::default();
    for element in &elements {
        // The least each item takes (one byte a value in ASCII): a count past the data is refused
        // before anything is allocated for it.
        let least = match encoding {
            PlyEncoding::Ascii => element.properties.len().max(1),
            _ => element
                .properties
                .iter()
                .map(|p| match p {
                    Property::Scalar(_, s) | Property::List(_, s, _) => s.size(),
                })
                .sum::<usize>()
                .max(1),
        };
        if element
            .count
            .checked_mul(least)
            .is_none_or(|n| n > body.remaining())
        {
            return bad(format!(
                "declares {} {} items but the data cannot hold them",
                element.count, element.name
            ));
        }
        let column = |name: &str| {
            element
                .properties
                .iter()
                .position(|p| matches!(p, Property::Scalar(n, _) if n == name))
        };
        let is_vertex = element.name == "vertex";
        let position = [column("x"), column("y"), column("z")];
        let normal = [column("nx"), column("ny"), column("nz")];
        let has_normals = normal.iter().all(Option::is_some);
        if is_vertex {
            if position.iter().any(Option::is_none) {
                return bad("vertices need x, y and z");
            }
            mesh.positions.reserve(element.count);
        }
        let face_list = (element.name == "face")
            .then(|| {
                element.properties.iter().position(|p| {
                    matches!(p, Property::List(n, ..) if n == "vertex_indices" || n == "vertex_index")
                })
            })
            .flatten();
        let mut values = vec![0.0f64; element.properties.len()];
        let mut corners = Vec::new();
        for item in 0..element.count {
            for (k, property) in element.properties.iter().enumerate() {
                match property {
                    Property::Scalar(_, scalar) => values[k] = body.value(*scalar)?,
                    Property::List(_, count, item_type) => {
                        let n = body.value(*count)?;
                        let least = match encoding {
                            PlyEncoding::Ascii => 1,
                            _ => item_type.size(),
                        };
                        if n < 0.0 || n * least as f64 > body.remaining() as f64 {
                            return bad(format!(
                                "{} {item}: a list of {n} values runs past the data",
                                element.name
                            ));
                        }
                        let keep = face_list == Some(k);
                        if keep {
                            corners.clear();
                        }
                        for _ in 0..n as usize {
                            let value = body.value(*item_type)?;
                            if keep {
                                if !item_type.is_integer() {
                                    return bad("face indices must be integers");
                                }
                                corners.push(index(value as i64)?);
                            }
                        }
                    }
                }
            }
            if is_vertex {
                mesh.positions
                    .push(position.map(|c| values[c.expect("checked above")] as f32));
                if has_normals {
                    mesh.normals
                        .push(normal.map(|c| values[c.expect("checked above")] as f32));
                }
            }
            if face_list.is_some() {
                fan(&mut mesh.triangles, &corners, || format!("face {item}"))?;
            }
        }
    }
    Ok(mesh)
}

/// Binary glTF 2.0: every triangle primitive (lists, strips and fans) of the default scene's
/// nodes, placed by their transforms, mapped from glTF's metres with Y up back to LPS mm.
fn parse_glb(bytes: &[u8]) -> Parsed<Mesh> {
    let word = |at: usize| -> Parsed<u32> {
        bytes
            .get(at..at + 4)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .ok_or_else(|| Malformed("the file ends inside a chunk header".into()))
    };
    if bytes.get(0..4) != Some(b"glTF") {
        return bad("not a binary glTF file (no glTF magic)");
    }
    if word(4)? != 2 {
        return bad(format!("glTF version {} (2 is read)", word(4)?));
    }
    let (mut json, mut bin) = (None, None);
    let mut at = 12;
    while at < bytes.len() {
        let length = word(at)? as usize;
        let kind = word(at + 4)?;
        let chunk = bytes
            .get(at + 8..at + 8 + length)
            .ok_or_else(|| Malformed(format!("a chunk of {length} bytes runs past the file")))?;
        match &kind.to_le_bytes() {
            b"JSON" if json.is_none() => json = Some(chunk),
            b"BIN\0" if bin.is_none() => bin = Some(chunk),
            _ => {}
        }
        at += 8 + length;
    }
    let json = json.ok_or_else(|| Malformed("no JSON chunk".into()))?;
    let doc: serde_json::Value =
        serde_json::from_slice(json).or_else(|e| bad(format!("the JSON chunk: {e}")))?;
    let gltf = Gltf {
        doc: &doc,
        bin: bin.unwrap_or(&[]),
    };
    if let Some(required) = doc["extensionsRequired"].as_array().and_then(|a| a.first()) {
        return bad(format!("needs the extension {required}, which is not read"));
    }
    let roots: Vec<usize> = match doc["scenes"].get(doc["scene"].as_u64().unwrap_or(0) as usize) {
        Some(scene) => gltf.indices(&scene["nodes"], "a scene's nodes")?,
        // No scene: every node no other node names as a child.
        None => {
            let nodes = doc["nodes"].as_array().map_or(0, Vec::len);
            let mut child = vec![false; nodes];
            for node in doc["nodes"].as_array().into_iter().flatten() {
                for c in gltf.indices(&node["children"], "a node's children")? {
                    if let Some(slot) = child.get_mut(c) {
                        *slot = true;
                    }
                }
            }
            (0..nodes).filter(|&n| !child[n]).collect()
        }
    };
    let mut mesh = Mesh::default();
    let mut visited = vec![false; doc["nodes"].as_array().map_or(0, Vec::len)];
    // Depth first, in the file's order: a stack with each list pushed in reverse.
    let mut stack: Vec<(usize, DMat4)> = roots
        .into_iter()
        .rev()
        .map(|n| (n, DMat4::IDENTITY))
        .collect();
    while let Some((n, parent)) = stack.pop() {
        let node = doc["nodes"]
            .get(n)
            .ok_or_else(|| Malformed(format!("node {n} does not exist")))?;
        if std::mem::replace(&mut visited[n], true) {
            return bad(format!("node {n} is reached twice (nodes must form trees)"));
        }
        let transform = parent * gltf.node_transform(node)?;
        if let Some(m) = node["mesh"].as_u64() {
            gltf.append_mesh(&mut mesh, m as usize, transform)?;
        }
        let children = gltf.indices(&node["children"], "a node's children")?;
        for child in children.into_iter().rev() {
            stack.push((child, transform));
        }
    }
    Ok(mesh)
}

struct Gltf<'a> {
    doc: &'a serde_json::Value,
    bin: &'a [u8],
}

impl Gltf<'_> {
    fn indices(&self, value: &serde_json::Value, what: &str) -> Parsed<Vec<usize>> {
        match value {
            serde_json::Value::Null => Ok(Vec::new()),
            serde_json::Value::Array(items) => items
                .iter()
                .map(|v| {
                    v.as_u64()
                        .map(|v| v as usize)
                        .ok_or_else(|| Malformed(format!("{what}: {v} is not an index")))
                })
                .collect(),
            other => bad(format!("{what}: {other} is not a list")),
        }
    }

    fn numbers<const N: usize>(&self, value: &serde_json::Value, what: &str) -> Parsed<[f64; N]> {
        let items = value
            .as_array()
            .filter(|a| a.len() == N)
            .ok_or_else(|| Malformed(format!("{what} needs {N} numbers")))?;
        let mut out = [0.0; N];
        for (slot, item) in out.iter_mut().zip(items) {
            *slot = item
                .as_f64()
                .ok_or_else(|| Malformed(format!("{what}: {item} is not a number")))?;
        }
        Ok(out)
    }

    fn node_transform(&self, node: &serde_json::Value) -> Parsed<DMat4> {
        if !node["matrix"].is_null() {
            return Ok(DMat4::from_cols_array(
                &self.numbers::<16>(&node["matrix"], "a node's matrix")?,
            ));
        }
        let or = |key: &str, default: serde_json::Value| {
            if node[key].is_null() {
                default
            } else {
                node[key].clone()
            }
        };
        let t = self.numbers::<3>(
            &or("translation", serde_json::json!([0, 0, 0])),
            "a translation",
        )?;
        let r = self.numbers::<4>(
            &or("rotation", serde_json::json!([0, 0, 0, 1])),
            "a rotation",
        )?;
        let s = self.numbers::<3>(&or("scale", serde_json::json!([1, 1, 1])), "a scale")?;
        let rotation = DQuat::from_array(r);
        if !rotation.is_finite() || rotation.length() < 1e-6 {
            return bad("a node's rotation is not a rotation");
        }
        Ok(DMat4::from_scale_rotation_translation(
            DVec3::from_array(s),
            rotation.normalize(),
            DVec3::from_array(t),
        ))
    }

    /// The bytes of accessor `a`: count, components per element, component type, and each
    /// element's offset, all checked against its buffer view and the BIN chunk.
    fn accessor(&self, a: usize) -> Parsed<Vec<f64>> {
        let accessor = self.doc["accessors"]
            .get(a)
            .ok_or_else(|| Malformed(format!("accessor {a} does not exist")))?;
        if !accessor["sparse"].is_null() {
            return bad(format!("accessor {a} is sparse, which is not read"));
        }
        let count = accessor["count"]
            .as_u64()
            .ok_or_else(|| Malformed(format!("accessor {a} has no count")))?
            as usize;
        let components = match accessor["type"].as_str() {
            Some("SCALAR") => 1,
            Some("VEC2") => 2,
            Some("VEC3") => 3,
            Some("VEC4") => 4,
            other => return bad(format!("accessor {a}: type {other:?} is not read")),
        };
        let scalar = match accessor["componentType"].as_u64() {
            Some(5120) => Scalar::I8,
            Some(5121) => Scalar::U8,
            Some(5122) => Scalar::I16,
            Some(5123) => Scalar::U16,
            Some(5125) => Scalar::U32,
            Some(5126) => Scalar::F32,
            other => {
                return bad(format!(
                    "accessor {a}: component type {other:?} is not read"
                ));
            }
        };
        let view_index = accessor["bufferView"]
            .as_u64()
            .ok_or_else(|| Malformed(format!("accessor {a} has no buffer view")))?
            as usize;
        let view = self.doc["bufferViews"]
            .get(view_index)
            .ok_or_else(|| Malformed(format!("buffer view {view_index} does not exist")))?;
        if view["buffer"].as_u64() != Some(0) || !self.doc["buffers"][0]["uri"].is_null() {
            return bad("only data in the file's own BIN chunk is read");
        }
        let field = |v: &serde_json::Value, key: &str| v[key].as_u64().unwrap_or(0) as usize;
        let (view_start, view_length) = (field(view, "byteOffset"), field(view, "byteLength"));
        let view_bytes = view_start
            .checked_add(view_length)
            .and_then(|end| self.bin.get(view_start..end))
            .ok_or_else(|| {
                Malformed(format!("buffer view {view_index} runs past the BIN chunk"))
            })?;
        let element = components * scalar.size();
        let stride = match field(view, "byteStride") {
            0 => element,
            s => s,
        };
        let start = field(accessor, "byteOffset");
        let needed = count
            .checked_sub(1)
            .map_or(Some(0), |last| {
                last.checked_mul(stride)
                    .and_then(|n| n.checked_add(element))
                    .and_then(|n| n.checked_add(start))
            })
            .filter(|&n| n <= view_bytes.len())
            .ok_or_else(|| {
                Malformed(format!(
                    "accessor {a}: {count} elements run past its buffer view"
                ))
            })?;
        let mut body = PlyBody {
            encoding: PlyEncoding::Little,
            bytes: &view_bytes[..needed],
            at: 0,
        };
        let mut values = Vec::with_capacity(count * components);
        for e in 0..count {
            body.at = start + e * stride;
            for _ in 0..components {
                values.push(body.value(scalar)?);
            }
        }
        Ok(values)
    }

    fn append_mesh(&self, mesh: &mut Mesh, m: usize, transform: DMat4) -> Parsed<()> {
        let primitives = self.doc["meshes"]
            .get(m)
            .and_then(|m| m["primitives"].as_array())
            .ok_or_else(|| Malformed(format!("mesh {m} has no primitives")))?;
        let linear = DMat3::from_mat4(transform);
        let normal_matrix = linear.inverse().transpose();
        // A mirroring transform turns every triangle inside out; keep them facing out.
        let mirrored = linear.determinant() < 0.0;
        // glTF is the world frame (metres, Y up): back to LPS mm as the writer's map inverted.
        let to_lps = |v: DVec3| medxr_volume::coords::world_to_lps(v).as_vec3().to_array();
        for (p, primitive) in primitives.iter().enumerate() {
            let mode = primitive["mode"].as_u64().unwrap_or(4);
            if !(4..=6).contains(&mode) {
                continue;
            }
            let position = primitive["attributes"]["POSITION"]
                .as_u64()
                .ok_or_else(|| Malformed(format!("mesh {m} primitive {p} has no POSITION")))?;
            let points = self.accessor(position as usize)?;
            if points.len() % 3 != 0 {
                return bad(format!("mesh {m} primitive {p}: POSITION is not VEC3"));
            }
            let first = mesh.positions.len();
            let total = first + points.len() / 3;
            if u32::try_from(total).is_err() {
                return bad("more vertices than 32-bit indices reach");
            }
            mesh.positions.extend(
                points
                    .chunks_exact(3)
                    .map(|c| to_lps(transform.transform_point3(DVec3::new(c[0], c[1], c[2])))),
            );
            let normals = match primitive["attributes"]["NORMAL"].as_u64() {
                Some(n) => Some(self.accessor(n as usize)?),
                None => None,
            };
            if let Some(normals) = normals.filter(|n| n.len() == points.len()) {
                mesh.normals.resize(first, [0.0; 3]);
                mesh.normals.extend(normals.chunks_exact(3).map(|c| {
                    to_lps(
                        (normal_matrix * DVec3::new(c[0], c[1], c[2])).normalize_or_zero() / 1000.0,
                    )
                }));
            }
            let corners: Vec<u32> = match primitive["indices"].as_u64() {
                Some(i) => self
                    .accessor(i as usize)?
                    .into_iter()
                    .map(|v| {
                        let v = first as i64 + v as i64;
                        if v as usize >= total {
                            bad(format!(
                                "mesh {m} primitive {p}: an index is past its vertices"
                            ))
                        } else {
                            index(v)
                        }
                    })
                    .collect::<Parsed<_>>()?,
                None => (first as u32..total as u32).collect(),
            };
            let triangles: Vec<[u32; 3]> = match mode {
                4 => corners
                    .chunks_exact(3)
                    .map(|t| [t[0], t[1], t[2]])
                    .collect(),
                5 => corners
                    .windows(3)
                    .enumerate()
                    .map(|(k, t)| {
                        if k % 2 == 0 {
                            [t[0], t[1], t[2]]
                        } else {
                            [t[1], t[0], t[2]]
                        }
                    })
                    .collect(),
                _ => (1..corners.len().saturating_sub(1))
                    .map(|k| [corners[0], corners[k], corners[k + 1]])
                    .collect(),
            };
            mesh.triangles.extend(
                triangles
                    .into_iter()
                    .map(|[a, b, c]| if mirrored { [a, c, b] } else { [a, b, c] }),
            );
        }
        if !mesh.normals.is_empty() {
            mesh.normals.resize(mesh.positions.len(), [0.0; 3]);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tetrahedron() -> Mesh {
        let mut mesh = Mesh {
            positions: vec![
                [0.0, 0.0, 0.0],
                [10.0, 0.0, 0.0],
                [0.0, 10.0, 0.0],
                [0.0, 0.0, 10.0],
            ],
            normals: vec![],
            triangles: vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
        };
        crate::smooth::recompute_normals(&mut mesh);
        mesh
    }

    fn problem(bytes: &[u8], format: Format) -> String {
        parse(bytes, format).expect_err("a malformed file").0
    }

    #[test]
    fn an_obj_vertex_with_two_coordinates_is_an_error_not_a_crash() {
        for (file, expected) in [
            (
                &b"v 1 2\nf 1 1 1\n"[..],
                "line 1: 3 numbers expected, 2 found",
            ),
            (
                b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n",
                "a face refers to vertex 3, but the file has 3 vertices",
            ),
            (
                b"v 0 0 0\nf 0 1 1\n",
                "line 2: vertex index 0 (OBJ counts from 1)",
            ),
            (b"v 0 0 0\nf -9 1 1\n", "vertex index -8 is out of range"),
            (
                b"v 0 0 0\nf 1 1\n",
                "the face on line 2 has 2 corners; a face needs 3",
            ),
        ] {
            assert_eq!(problem(file, Format::Obj), expected);
        }
    }

    #[test]
    fn a_binary_ply_whose_vertex_count_is_huge_is_refused_before_allocating() {
        let header = "ply\nformat binary_little_endian 1.0\nelement vertex 4611686018427387904\n\
            property float x\nproperty float y\nproperty float z\nelement face 1\n\
            property list uchar int vertex_indices\nend_header\n";
        let bytes = [header.as_bytes(), &[0u8; 64]].concat();
        assert_eq!(
            problem(&bytes, Format::Ply),
            "declares 4611686018427387904 vertex items but the data cannot hold them"
        );
        let header = "ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty float x\n\
            property float y\nproperty float z\nelement face 1\n\
            property list uint int vertex_indices\nend_header\n";
        let bytes = [header.as_bytes(), &[0u8; 12], &u32::MAX.to_le_bytes()].concat();
        assert_eq!(
            problem(&bytes, Format::Ply),
            "face 0: a list of 4294967295 values runs past the data"
        );
    }

    #[test]
    fn ascii_and_big_endian_ply_read_as_little_endian_does() {
        let ascii = "ply\nformat ascii 1.0\ncomment made by hand\nelement vertex 4\n\
            property double x\nproperty double y\nproperty double z\nproperty uchar red\n\
            element face 4\nproperty list uchar int vertex_indices\nend_header\n\
            0 0 0 255\n10 0 0 0\n0 10 0 0\n0 0 10 0\n3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n";
        let mesh = parse(ascii.as_bytes(), Format::Ply).unwrap();
        let expected = tetrahedron();
        assert_eq!(mesh.positions, expected.positions);
        assert_eq!(mesh.triangles, expected.triangles);
        assert_eq!(mesh.normals, expected.normals);

        let mut big = b"ply\r\nformat binary_big_endian 1.0\r\nelement vertex 4\r\n\
            property float x\r\nproperty float y\r\nproperty float z\r\nelement face 4\r\n\
            property list uchar ushort vertex_index\r\nend_header\r\n"
            .to_vec();
        for p in &expected.positions {
            for c in p {
                big.extend(c.to_be_bytes());
            }
        }
        for t in &expected.triangles {
            big.push(3);
            for &v in t {
                big.extend((v as u16).to_be_bytes());
            }
        }
        let mesh = parse(&big, Format::Ply).unwrap();
        assert_eq!(mesh.positions, expected.positions);
        assert_eq!(mesh.triangles, expected.triangles);
        assert_eq!(
            problem(&big[..big.len() - 1], Format::Ply),
            "face 3: a list of 3 values runs past the data"
        );
        let cut_ascii = &ascii.as_bytes()[..ascii.len() - 4];
        assert_eq!(problem(cut_ascii, Format::Ply), "the data ends early");
    }

    #[test]
    fn ascii_stl_welds_corners_and_reports_broken_loops() {
        let text = "solid t\n facet normal 0 0 -1\n  outer loop\n   vertex 0 0 0\n   vertex 0 10 0\n\
            vertex 10 0 0\n  endloop\n endfacet\n facet normal 0 -1 0\n outer loop\n vertex 0 0 0\n\
            vertex 10 0 0\n vertex 0 0 10\n endloop\n endfacet\nendsolid t\n";
        let mesh = parse(text.as_bytes(), Format::Stl).unwrap();
        assert_eq!(mesh.positions.len(), 4, "the shared corners are welded");
        assert_eq!(mesh.triangles, vec![[0, 1, 2], [0, 2, 3]]);
        for (file, expected) in [
            (
                &b"solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0\n"[..],
                "line 4: 3 numbers expected, 2 found",
            ),
            (
                b"solid t\nvertex 0 0 0\n",
                "line 2: \"vertex 0 0 0\" outside a facet's loop",
            ),
            (
                b"solid t\nouter loop\nvertex 0 0 0\n",
                "the file ends inside a facet's loop",
            ),
        ] {
            assert_eq!(problem(file, Format::Stl), expected);
        }
    }

    #[test]
    fn a_binary_stl_that_starts_with_solid_is_still_binary() {
        let mut bytes = b"solid but binary".to_vec();
        bytes.resize(80, 0);
        bytes.extend(1u32.to_le_bytes());
        for v in [
            [0.0f32, 0.0, 1.0],
            [0.0, 0.0, 0.0],
            [10.0, 0.0, 0.0],
            [0.0, 10.0, 0.0],
        ] {
            for c in v {
                bytes.extend(c.to_le_bytes());
            }
        }
        bytes.extend([0, 0]);
        let mesh = parse(&bytes, Format::Stl).unwrap();
        assert_eq!(
            mesh.positions,
            vec![[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [0.0, 10.0, 0.0]]
        );
        assert_eq!(
            problem(&bytes[..bytes.len() - 1], Format::Stl),
            "declares 1 triangles but holds 0"
        );
    }

    #[test]
    fn a_written_glb_reads_back_in_lps_millimetres() {
        let mesh = tetrahedron();
        let mut moved = mesh.clone();
        for p in &mut moved.positions {
            p[0] += 50.0;
        }
        let bytes = crate::gltf::glb(&[
            crate::gltf::Part {
                name: "a".into(),
                mesh: &mesh,
                color: [1.0; 3],
            },
            crate::gltf::Part {
                name: "b".into(),
                mesh: &moved,
                color: [1.0; 3],
            },
        ]);
        let back = parse(&bytes, Format::Glb).unwrap();
        assert_eq!(back.positions.len(), 8);
        assert_eq!(back.triangles.len(), 8);
        let all: Vec<[f32; 3]> = [mesh.positions.clone(), moved.positions.clone()].concat();
        for (got, want) in back.positions.iter().zip(&all) {
            for c in 0..3 {
                assert!((got[c] - want[c]).abs() < 1e-4, "{got:?} against {want:?}");
            }
        }
        let normals: Vec<[f32; 3]> = [mesh.normals.clone(), moved.normals.clone()].concat();
        for (got, want) in back.normals.iter().zip(&normals) {
            for c in 0..3 {
                assert!((got[c] - want[c]).abs() < 1e-5, "{got:?} against {want:?}");
            }
        }
        // Every cut of the file is an error, never a panic.
        for end in 0..bytes.len() {
            let _ = parse(&bytes[..end], Format::Glb);
        }
    }

    #[test]
    fn a_glb_node_transform_places_its_mesh() {
        let mesh = tetrahedron();
        let bytes = crate::gltf::glb(&[crate::gltf::Part {
            name: "a".into(),
            mesh: &mesh,
            color: [1.0; 3],
        }]);
        let json_len = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
        let mut doc: serde_json::Value = serde_json::from_slice(&bytes[20..20 + json_len]).unwrap();
        // 0.1 m up in glTF is 100 mm superior in LPS.
        doc["nodes"][0]["translation"] = serde_json::json!([0.0, 0.1, 0.0]);
        let mut text = serde_json::to_vec(&doc).unwrap();
        while !text.len().is_multiple_of(4) {
            text.push(b' ');
        }
        let bin = &bytes[20 + json_len..];
        let total = 20 + text.len() + bin.len();
        let rebuilt = [
            &b"glTF"[..],
            &2u32.to_le_bytes(),
            &(total as u32).to_le_bytes(),
            &(text.len() as u32).to_le_bytes(),
            b"JSON",
            &text,
            bin,
        ]
        .concat();
        let back = parse(&rebuilt, Format::Glb).unwrap();
        assert!(
            (back.positions[3][2] - 110.0).abs() < 1e-3,
            "{:?}",
            back.positions[3]
        );
        assert!((back.positions[1][0] - 10.0).abs() < 1e-3);
    }
}
