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
            write!(
                out,
                "ply\nformat binary_little_endian 1.0\ncomment medxr isosurface, {} mm\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nproperty float nx\nproperty float ny\nproperty float nz\nelement face {}\nproperty list uchar uint vertex_indices\nend_header\n",
                if ras { "RAS" } else { "LPS" },
                mesh.positions.len(),
                mesh.triangles.len()
            )
            .map_err(|e| e.to_string())?;
            for (p, n) in mesh.positions.iter().zip(&mesh.normals) {
                for x in frame(*p).into_iter().chain(frame(*n)) {
                    out.extend(x.to_le_bytes());
                }
            }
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
    let frame = |p: [f32; 3]| if ras { to_ras(p) } else { p };
    let mut out = Vec::new();
    write!(
        out,
        "ply\nformat binary_little_endian 1.0\ncomment medxr multi-material surfaces, {} mm\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nproperty float nx\nproperty float ny\nproperty float nz\nelement face {}\nproperty list uchar uint vertex_indices\nproperty int label_inside\nproperty int label_outside\nend_header\n",
        if ras { "RAS" } else { "LPS" },
        mesh.positions.len(),
        mesh.triangles.len()
    )
    .map_err(|e| e.to_string())?;
    for (p, n) in mesh.positions.iter().zip(&mesh.normals) {
        for x in frame(*p).into_iter().chain(frame(*n)) {
            out.extend(x.to_le_bytes());
        }
    }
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
