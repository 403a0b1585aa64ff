//! Mesh files: binary STL (3D printing), OBJ with normals, binary PLY. Coordinates are LPS mm, or
//! RAS (3D Slicer's) on request. glTF (`.glb`, metres, Y up) is written by [`crate::gltf`].

use crate::Mesh;
use std::io::Write;
use std::path::Path;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    Stl,
    Obj,
    Ply,
    Glb,
}

impl Format {
    pub fn from_path(path: &Path) -> Option<Self> {
        match path.extension()?.to_str()?.to_ascii_lowercase().as_str() {
            "stl" => Some(Self::Stl),
            "obj" => Some(Self::Obj),
            "ply" => Some(Self::Ply),
            "glb" => Some(Self::Glb),
            _ => None,
        }
    }
}

/// LPS to RAS flips x and y; a reflection-free map, so triangle winding is kept.
fn to_ras(p: [f32; 3]) -> [f32; 3] {
    [-p[0], -p[1], p[2]]
}

/// Write `mesh` to `path` in `format`, in RAS coordinates when `ras` is set.
pub fn write(mesh: &Mesh, path: &Path, format: Format, ras: bool) -> Result<(), String> {
    if format == Format::Glb {
        // glTF has its own frame; one part in a bone white.
        let part = crate::gltf::Part {
            name: "surface".into(),
            mesh,
            color: [0.9, 0.85, 0.75],
        };
        return crate::gltf::write_glb(&[part], path);
    }
    let frame = |p: [f32; 3]| if ras { to_ras(p) } else { p };
    let mut out = Vec::new();
    match format {
        Format::Stl => {
            out.extend([0u8; 80]);
            out.extend((mesh.triangles.len() as u32).to_le_bytes());
            for t in &mesh.triangles {
                let [a, b, c] =
                    t.map(|v| glam::Vec3::from_array(frame(mesh.positions[v as usize])));
                let normal = (b - a).cross(c - a).normalize_or_zero();
                for v in [normal, a, b, c] {
                    for x in v.to_array() {
                        out.extend(x.to_le_bytes());
                    }
                }
                out.extend([0u8; 2]);
            }
        }
        Format::Obj => {
            writeln!(
                out,
                "# medxr isosurface, {} coordinates in mm",
                if ras { "RAS" } else { "LPS" }
            )
            .map_err(|e| e.to_string())?;
            for (p, n) in mesh.positions.iter().zip(&mesh.normals) {
                let (p, n) = (frame(*p), frame(*n));
                writeln!(
                    out,
                    "v {} {} {}\nvn {} {} {}",
                    p[0], p[1], p[2], n[0], n[1], n[2]
                )
                .map_err(|e| e.to_string())?;
            }
            for t in &mesh.triangles {
                let [a, b, c] = t.map(|v| v + 1);
                writeln!(out, "f {a}//{a} {b}//{b} {c}//{c}").map_err(|e| e.to_string())?;
            }
        }
        Format::Glb => unreachable!("written above"),
        Format::Ply => {
            let vertices = mesh
                .positions
                .iter()
                .copied()
                .zip(mesh.normals.iter().copied());
            out = ply_with_vertices(
                "isosurface",
                vertices,
                ras,
                &format!(
                    "element face {}\nproperty list uchar uint vertex_indices\n",
                    mesh.triangles.len()
                ),
            );
            for t in &mesh.triangles {
                out.push(3);
                for v in t {
                    out.extend(v.to_le_bytes());
                }
            }
        }
    }
    std::fs::write(path, out).map_err(|e| format!("{}: cannot write: {e}", path.display()))
}

/// Binary PLY of multi-material surfaces: each face also carries the label behind it
/// (`label_inside`) and the one its normal points into (`label_outside`).
pub fn write_ply_with_sides(
    mesh: &Mesh,
    sides: &[[i64; 2]],
    path: &Path,
    ras: bool,
) -> Result<(), String> {
    let vertices = mesh
        .positions
        .iter()
        .copied()
        .zip(mesh.normals.iter().copied());
    let faces = format!(
        "element face {}\nproperty list uchar uint vertex_indices\nproperty int label_inside\nproperty int label_outside\n",
        mesh.triangles.len()
    );
    let mut out = ply_with_vertices("multi-material surfaces", vertices, ras, &faces);
    for (t, side) in mesh.triangles.iter().zip(sides) {
        out.push(3);
        for v in t {
            out.extend(v.to_le_bytes());
        }
        for label in side {
            out.extend((*label as i32).to_le_bytes());
        }
    }
    std::fs::write(path, out).map_err(|e| format!("{}: cannot write: {e}", path.display()))
}

/// Read a mesh file: binary STL (corners welded where they coincide exactly), OBJ (`v`, `vn`,
/// `f`, polygons fanned) or binary little-endian PLY with float `x y z` (and optionally
/// `nx ny nz`) and a face list. Normals are recomputed from the faces when the file has none.
pub fn read(path: &Path) -> Result<Mesh, String> {
    let fail = |problem: String| format!("{}: {problem}", path.display());
    let bytes = std::fs::read(path).map_err(|e| fail(format!("cannot read: {e}")))?;
    let format = Format::from_path(path).ok_or_else(|| fail("read .stl, .obj or .ply".into()))?;
    let mut mesh = match format {
        Format::Stl => read_stl(&bytes),
        Format::Obj => read_obj(&bytes),
        Format::Ply => read_ply(&bytes),
        Format::Glb => Err("reading .glb is not supported; use .stl, .obj or .ply".into()),
    }
    .map_err(fail)?;
    if mesh
        .triangles
        .iter()
        .flatten()
        .any(|&v| v as usize >= mesh.positions.len())
    {
        return Err(fail(
            "a face refers to a vertex the file does not have".into(),
        ));
    }
    if mesh.normals.len() != mesh.positions.len() {
        mesh.normals = vec![[0.0; 3]; mesh.positions.len()];
        crate::smooth::recompute_normals(&mut mesh);
    }
    Ok(mesh)
}

fn read_stl(bytes: &[u8]) -> Result<Mesh, String> {
    if bytes.len() < 84 {
        return Err("too short for a binary STL".into());
    }
    let count = u32::from_le_bytes(bytes[80..84].try_into().expect("4 bytes")) as usize;
    if bytes.len() < 84 + count * 50 {
        return Err(format!(
            "declares {count} triangles but holds {}",
            (bytes.len() - 84) / 50
        ));
    }
    let mut mesh = Mesh::default();
    let mut index: std::collections::HashMap<[u32; 3], u32> = std::collections::HashMap::new();
    for t in 0..count {
        let at = 84 + 50 * t + 12;
        let corner = |c: usize| -> [f32; 3] {
            [0, 1, 2].map(|k| {
                f32::from_le_bytes(
                    bytes[at + 12 * c + 4 * k..at + 12 * c + 4 * k + 4]
                        .try_into()
                        .expect("4 bytes"),
                )
            })
        };
        let tri = [0, 1, 2].map(|c| {
            let p = corner(c);
            *index.entry(p.map(f32::to_bits)).or_insert_with(|| {
                mesh.positions.push(p);
                mesh.positions.len() as u32 - 1
            })
        });
        mesh.triangles.push(tri);
    }
    Ok(mesh)
}

fn read_obj(bytes: &[u8]) -> Result<Mesh, String> {
    let text = std::str::from_utf8(bytes).map_err(|_| "not UTF-8 text".to_string())?;
    let mut mesh = Mesh::default();
    let mut normals = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let mut words = line.split_whitespace();
        let numbers = |words: std::str::SplitWhitespace| -> Result<Vec<f32>, String> {
            words
                .map(|w| {
                    w.parse::<f32>()
                        .map_err(|_| format!("line {}: {w:?} is not a number", n + 1))
                })
                .collect()
        };
        match words.next() {
            Some("v") => {
                let v = numbers(words)?;
                mesh.positions.push([v[0], v[1], v[2]]);
            }
            Some("vn") => {
                let v = numbers(words)?;
                normals.push([v[0], v[1], v[2]]);
            }
            Some("f") => {
                let corners: Vec<u32> = words
                    .map(|w| {
                        w.split('/')
                            .next()
                            .and_then(|i| i.parse::<i64>().ok())
                            .map(|i| {
                                if i < 0 {
                                    mesh.positions.len() as i64 + i
                                } else {
                                    i - 1
                                }
                            })
                    })
                    .map(|i| {
                        i.filter(|&i| i >= 0)
                            .map(|i| i as u32)
                            .ok_or_else(|| format!("line {}: bad face", n + 1))
                    })
                    .collect::<Result<_, _>>()?;
                for k in 1..corners.len().saturating_sub(1) {
                    mesh.triangles
                        .push([corners[0], corners[k], corners[k + 1]]);
                }
            }
            _ => {}
        }
    }
    if normals.len() == mesh.positions.len() {
        mesh.normals = normals;
    }
    Ok(mesh)
}

fn read_ply(bytes: &[u8]) -> Result<Mesh, String> {
    let end = bytes
        .windows(11)
        .position(|w| w == b"end_header\n")
        .ok_or("no end_header")?
        + 11;
    let header =
        std::str::from_utf8(&bytes[..end]).map_err(|_| "header is not text".to_string())?;
    if !header.contains("format binary_little_endian 1.0") {
        return Err("only binary little-endian PLY is read".into());
    }
    // Element sizes in bytes per item, from their properties.
    let (mut vertices, mut faces, mut vertex_floats, mut face_extra) =
        (0usize, 0usize, 0usize, 0usize);
    let mut current = "";
    for line in header.lines() {
        let w: Vec<&str> = line.split_whitespace().collect();
        match w.as_slice() {
            ["element", name, n] => {
                current = name;
                let n: usize = n.parse().map_err(|_| format!("bad count in {line:?}"))?;
                if *name == "vertex" {
                    vertices = n;
                } else if *name == "face" {
                    faces = n;
                }
            }
            ["property", "float" | "float32", _] if current == "vertex" => vertex_floats += 1,
            [
                "property",
                "list",
                "uchar" | "uint8",
                "uint" | "int" | "uint32" | "int32",
                _,
            ] if current == "face" => {}
            ["property", "int" | "uint" | "int32" | "uint32" | "float", _] if current == "face" => {
                face_extra += 4
            }
            ["property", ..] => return Err(format!("unsupported property {line:?}")),
            _ => {}
        }
    }
    if vertex_floats < 3 {
        return Err("vertices need float x, y and z".into());
    }
    let float = |o: usize| f32::from_le_bytes(bytes[o..o + 4].try_into().expect("4 bytes"));
    let mut mesh = Mesh::default();
    let mut at = end;
    if bytes.len() < at + vertices * 4 * vertex_floats {
        return Err("truncated vertex data".into());
    }
    for _ in 0..vertices {
        mesh.positions
            .push([float(at), float(at + 4), float(at + 8)]);
        if vertex_floats >= 6 {
            mesh.normals
                .push([float(at + 12), float(at + 16), float(at + 20)]);
        }
        at += 4 * vertex_floats;
    }
    for _ in 0..faces {
        let n = *bytes.get(at).ok_or("truncated face data")? as usize;
        if bytes.len() < at + 1 + 4 * n + face_extra {
            return Err("truncated face data".into());
        }
        let corner = |k: usize| {
            u32::from_le_bytes(
                bytes[at + 1 + 4 * k..at + 5 + 4 * k]
                    .try_into()
                    .expect("4 bytes"),
            )
        };
        for k in 1..n.saturating_sub(1) {
            mesh.triangles.push([corner(0), corner(k), corner(k + 1)]);
        }
        at += 1 + 4 * n + face_extra;
    }
    Ok(mesh)
}

/// `count` points spread uniformly over the surface (triangles chosen by area, points uniform in
/// each), with the triangle's normal; the same points every time (a fixed pseudo-random seed).
pub fn sample_points(mesh: &Mesh, count: usize) -> Vec<([f32; 3], [f32; 3])> {
    let corners = |t: &[u32; 3]| t.map(|v| glam::Vec3::from_array(mesh.positions[v as usize]));
    let mut cumulative = Vec::with_capacity(mesh.triangles.len());
    let mut total = 0.0f64;
    for t in &mesh.triangles {
        let [a, b, c] = corners(t);
        total += 0.5 * (b - a).cross(c - a).length() as f64;
        cumulative.push(total);
    }
    if total == 0.0 {
        return Vec::new();
    }
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let mut uniform = move || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..count)
        .map(|_| {
            let pick = uniform() * total;
            let t = cumulative
                .partition_point(|&c| c < pick)
                .min(mesh.triangles.len() - 1);
            let [a, b, c] = corners(&mesh.triangles[t]);
            // Uniform in the triangle: the square root folds the unit square onto it.
            let (r1, r2) = (uniform().sqrt() as f32, uniform() as f32);
            let p = a * (1.0 - r1) + b * (r1 * (1.0 - r2)) + c * (r1 * r2);
            (
                p.to_array(),
                (b - a).cross(c - a).normalize_or_zero().to_array(),
            )
        })
        .collect()
}

/// Binary PLY of points with normals (no faces), LPS mm or RAS.
pub fn write_point_cloud(
    points: &[([f32; 3], [f32; 3])],
    path: &Path,
    ras: bool,
) -> Result<(), String> {
    let out = ply_with_vertices("point cloud", points.iter().copied(), ras, "");
    std::fs::write(path, out).map_err(|e| format!("{}: cannot write: {e}", path.display()))
}

/// A binary PLY's header (vertices with normals, then `faces_header`'s elements) and its
/// vertex data; the caller appends the rest.
fn ply_with_vertices(
    comment: &str,
    vertices: impl ExactSizeIterator<Item = ([f32; 3], [f32; 3])>,
    ras: bool,
    faces_header: &str,
) -> Vec<u8> {
    let frame = |p: [f32; 3]| if ras { to_ras(p) } else { p };
    let mut out = format!(
        "ply\nformat binary_little_endian 1.0\ncomment medxr {comment}, {} mm\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nproperty float nx\nproperty float ny\nproperty float nz\n{faces_header}end_header\n",
        if ras { "RAS" } else { "LPS" },
        vertices.len()
    )
    .into_bytes();
    for (p, n) in vertices {
        for x in frame(p).into_iter().chain(frame(n)) {
            out.extend(x.to_le_bytes());
        }
    }
    out
}
