//! Mesh files: binary STL (3D printing), OBJ with normals, binary PLY. Coordinates are LPS mm, or
//! RAS (3D Slicer's) on request. glTF (`.glb`, metres, Y up) is written by [`crate::gltf`].

use crate::Mesh;
use medxr_volume::coords::lps_to_ras_f32;
use medxr_volume::error::WriteError;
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

/// Write `mesh` to `path` in `format`, in RAS coordinates when `ras` is set.
pub fn write(mesh: &Mesh, path: &Path, format: Format, ras: bool) -> Result<(), WriteError> {
    if format == Format::Glb {
        // glTF has its own frame; one part in a bone white.
        let part = crate::gltf::Part {
            name: "surface".into(),
            mesh,
            color: [0.9, 0.85, 0.75],
        };
        return crate::gltf::write_glb(&[part], path);
    }
    let frame = |p: [f32; 3]| if ras { lps_to_ras_f32(p) } else { p };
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
            .map_err(|e| WriteError::io(path, e))?;
            for (p, n) in mesh.positions.iter().zip(&mesh.normals) {
                let (p, n) = (frame(*p), frame(*n));
                writeln!(
                    out,
                    "v {} {} {}\nvn {} {} {}",
                    p[0], p[1], p[2], n[0], n[1], n[2]
                )
                .map_err(|e| WriteError::io(path, e))?;
            }
            for t in &mesh.triangles {
                let [a, b, c] = t.map(|v| v + 1);
                writeln!(out, "f {a}//{a} {b}//{b} {c}//{c}")
                    .map_err(|e| WriteError::io(path, e))?;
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
    std::fs::write(path, out).map_err(|e| WriteError::io(path, e))
}

/// Binary PLY of multi-material surfaces: each face also carries the label behind it
/// (`label_inside`) and the one its normal points into (`label_outside`).
pub fn write_ply_with_sides(
    mesh: &Mesh,
    sides: &[[i64; 2]],
    path: &Path,
    ras: bool,
) -> Result<(), WriteError> {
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
    std::fs::write(path, out).map_err(|e| WriteError::io(path, e))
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
) -> Result<(), WriteError> {
    let out = ply_with_vertices("point cloud", points.iter().copied(), ras, "");
    std::fs::write(path, out).map_err(|e| WriteError::io(path, e))
}

/// A binary PLY's header (vertices with normals, then `faces_header`'s elements) and its
/// vertex data; the caller appends the rest.
fn ply_with_vertices(
    comment: &str,
    vertices: impl ExactSizeIterator<Item = ([f32; 3], [f32; 3])>,
    ras: bool,
    faces_header: &str,
) -> Vec<u8> {
    let frame = |p: [f32; 3]| if ras { lps_to_ras_f32(p) } else { p };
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
