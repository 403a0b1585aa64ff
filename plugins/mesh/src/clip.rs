//! Cutting a mesh with planes, keeping one side of each: triangles across a plane are split
//! exactly along it (the cut shows as an open edge, as a cut-away view does).

use crate::Mesh;
use glam::Vec3;
use std::collections::HashMap;

/// A half-space in LPS: points x with `dot(normal, x) >= offset` are kept.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HalfSpace {
    pub normal: Vec3,
    pub offset: f32,
}

/// The part of `mesh` inside every half-space. New vertices on a cut are shared between the
/// triangles on either side of the edge they split. Cost: linear in the triangles.
pub fn clip(mesh: &Mesh, keep: &[HalfSpace]) -> Mesh {
    let mut out = mesh.clone();
    for half in keep {
        out = clip_one(&out, half);
    }
    without_unused_vertices(out)
}

/// The mesh with the vertices no triangle uses dropped (those cut away) and indices renumbered.
fn without_unused_vertices(mesh: Mesh) -> Mesh {
    let mut new_index = vec![u32::MAX; mesh.positions.len()];
    let mut out = Mesh::default();
    for t in &mesh.triangles {
        let mapped = t.map(|v| {
            if new_index[v as usize] == u32::MAX {
                new_index[v as usize] = out.positions.len() as u32;
                out.positions.push(mesh.positions[v as usize]);
                out.normals.push(mesh.normals[v as usize]);
            }
            new_index[v as usize]
        });
        out.triangles.push(mapped);
    }
    out
}

fn clip_one(mesh: &Mesh, half: &HalfSpace) -> Mesh {
    let distance = |v: u32| {
        half.normal
            .dot(Vec3::from_array(mesh.positions[v as usize]))
            - half.offset
    };
    let mut out = Mesh {
        positions: mesh.positions.clone(),
        normals: mesh.normals.clone(),
        triangles: Vec::new(),
    };
    // Vertex where the plane crosses edge (a, b), made once per edge.
    let mut cuts: HashMap<(u32, u32), u32> = HashMap::new();
    let mut cut = |out: &mut Mesh, a: u32, b: u32| {
        *cuts.entry((a.min(b), a.max(b))).or_insert_with(|| {
            let (da, db) = (distance(a), distance(b));
            let t = da / (da - db);
            let lerp = |p: [f32; 3], q: [f32; 3]| Vec3::from_array(p).lerp(Vec3::from_array(q), t);
            let (a, b) = (a as usize, b as usize);
            out.positions
                .push(lerp(out.positions[a], out.positions[b]).to_array());
            out.normals.push(
                lerp(out.normals[a], out.normals[b])
                    .normalize_or_zero()
                    .to_array(),
            );
            out.positions.len() as u32 - 1
        })
    };
    for t in &mesh.triangles {
        let inside = t.map(|v| distance(v) >= 0.0);
        match inside.iter().filter(|&&k| k).count() {
            3 => out.triangles.push(*t),
            0 => {}
            kept => {
                // Walk the triangle's corners in order, keeping inside ones and adding a vertex
                // where each edge crosses (Sutherland-Hodgman), then fan the polygon.
                let mut polygon = Vec::with_capacity(4);
                for n in 0..3 {
                    let (a, b) = (t[n], t[(n + 1) % 3]);
                    if inside[n] {
                        polygon.push(a);
                    }
                    if inside[n] != inside[(n + 1) % 3] {
                        polygon.push(cut(&mut out, a, b));
                    }
                }
                debug_assert_eq!(polygon.len(), kept + 2);
                for k in 1..polygon.len() - 1 {
                    out.triangles.push([polygon[0], polygon[k], polygon[k + 1]]);
                }
            }
        }
    }
    out
}
