//! Measures of a mesh: area, enclosed volume and whether it is a closed, consistently oriented
//! 2-manifold.

use crate::Mesh;
use glam::DVec3;
use std::collections::HashMap;

fn corners(mesh: &Mesh, t: &[u32; 3]) -> [DVec3; 3] {
    t.map(|v| DVec3::from_array(mesh.positions[v as usize].map(f64::from)))
}

/// Surface area (mm²).
pub fn area(mesh: &Mesh) -> f64 {
    mesh.triangles
        .iter()
        .map(|t| {
            let [a, b, c] = corners(mesh, t);
            (b - a).cross(c - a).length() * 0.5
        })
        .sum()
}

/// Enclosed volume (mm³) by the divergence theorem: positive for a closed mesh facing outwards.
pub fn enclosed_volume(mesh: &Mesh) -> f64 {
    mesh.triangles
        .iter()
        .map(|t| {
            let [a, b, c] = corners(mesh, t);
            a.dot(b.cross(c)) / 6.0
        })
        .sum()
}

/// What is wrong with a mesh as the boundary of a solid.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Topology {
    /// Edges used by one triangle only (holes, or where the surface leaves the volume).
    pub boundary_edges: usize,
    /// Edges used by more than two triangles.
    pub non_manifold_edges: usize,
    /// Edges both of whose triangles run them the same way (flipped neighbours).
    pub inconsistent_edges: usize,
}

impl Topology {
    pub fn is_closed_manifold(&self) -> bool {
        *self == Topology::default()
    }
}

pub fn topology(mesh: &Mesh) -> Topology {
    // Per undirected edge: how often it is run low-to-high and high-to-low.
    let mut uses: HashMap<(u32, u32), (u32, u32)> =
        HashMap::with_capacity(mesh.triangles.len() * 3 / 2);
    for t in &mesh.triangles {
        for n in 0..3 {
            let (a, b) = (t[n], t[(n + 1) % 3]);
            let entry = uses.entry((a.min(b), a.max(b))).or_default();
            if a < b { entry.0 += 1 } else { entry.1 += 1 }
        }
    }
    let mut topology = Topology::default();
    for &(forward, backward) in uses.values() {
        match forward + backward {
            1 => topology.boundary_edges += 1,
            2 if forward != 1 => topology.inconsistent_edges += 1,
            2 => {}
            _ => topology.non_manifold_edges += 1,
        }
    }
    topology
}
