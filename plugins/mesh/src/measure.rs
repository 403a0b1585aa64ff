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

/// Each triangle's connected component (triangles sharing an edge), numbered from 0 by size,
/// largest first, and each component's triangle count.
pub fn components(mesh: &Mesh) -> (Vec<usize>, Vec<usize>) {
    let mut by_edge: HashMap<(u32, u32), Vec<usize>> = HashMap::new();
    for (f, t) in mesh.triangles.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            by_edge.entry((a.min(b), a.max(b))).or_default().push(f);
        }
    }
    let mut label = vec![usize::MAX; mesh.triangles.len()];
    let mut sizes = Vec::new();
    for start in 0..mesh.triangles.len() {
        if label[start] != usize::MAX {
            continue;
        }
        let id = sizes.len();
        let (mut stack, mut count) = (vec![start], 0);
        label[start] = id;
        while let Some(f) = stack.pop() {
            count += 1;
            let t = mesh.triangles[f];
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                for &g in &by_edge[&(a.min(b), a.max(b))] {
                    if label[g] == usize::MAX {
                        label[g] = id;
                        stack.push(g);
                    }
                }
            }
        }
        sizes.push(count);
    }
    // Renumber largest first.
    let mut order: Vec<usize> = (0..sizes.len()).collect();
    order.sort_by_key(|&c| std::cmp::Reverse(sizes[c]));
    let mut rank = vec![0; sizes.len()];
    order.iter().enumerate().for_each(|(r, &c)| rank[c] = r);
    (
        label.iter().map(|&l| rank[l]).collect(),
        order.iter().map(|&c| sizes[c]).collect(),
    )
}

/// The mesh without its components of fewer than `min_triangles` triangles (`usize::MAX` keeps
/// only the largest); unused vertices are dropped.
pub fn keep_components(mesh: &Mesh, min_triangles: usize) -> Mesh {
    let (label, sizes) = components(mesh);
    let keep = |c: usize| {
        if min_triangles == usize::MAX {
            c == 0
        } else {
            sizes[c] >= min_triangles
        }
    };
    let mut index = vec![u32::MAX; mesh.positions.len()];
    let mut out = Mesh::default();
    for (t, _) in mesh.triangles.iter().zip(&label).filter(|(_, l)| keep(**l)) {
        out.triangles.push(t.map(|v| {
            if index[v as usize] == u32::MAX {
                index[v as usize] = out.positions.len() as u32;
                out.positions.push(mesh.positions[v as usize]);
                out.normals
                    .push(mesh.normals.get(v as usize).copied().unwrap_or([0.0; 3]));
            }
            index[v as usize]
        }));
    }
    out
}

/// A hole: a closed loop of boundary edges, its vertices in order, and its perimeter (mm).
#[derive(Clone, Debug, PartialEq)]
pub struct Hole {
    pub vertices: Vec<u32>,
    pub perimeter_mm: f64,
}

/// The mesh's holes (loops of boundary edges), longest perimeter first.
pub fn holes(mesh: &Mesh) -> Vec<Hole> {
    let mut count: HashMap<(u32, u32), (u32, (u32, u32))> = HashMap::new();
    for t in &mesh.triangles {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            count.entry((a.min(b), a.max(b))).or_insert((0, (a, b))).0 += 1;
        }
    }
    // A boundary edge keeps its triangle's direction, so each loop is walked one way (b to a).
    let mut next: HashMap<u32, Vec<u32>> = HashMap::new();
    for &(n, (a, b)) in count.values() {
        if n == 1 {
            next.entry(b).or_default().push(a);
        }
    }
    let point = |v: u32| glam::DVec3::from_array(mesh.positions[v as usize].map(f64::from));
    let mut starts: Vec<u32> = next.keys().copied().collect();
    starts.sort_unstable();
    let mut out = Vec::new();
    for start in starts {
        let mut vertices = Vec::new();
        let mut at = start;
        while let Some(to) = next.get_mut(&at).and_then(|list| list.pop()) {
            vertices.push(at);
            at = to;
            if at == start {
                break;
            }
        }
        if vertices.is_empty() {
            continue;
        }
        let n = vertices.len();
        let perimeter_mm = (0..n)
            .map(|k| point(vertices[k]).distance(point(vertices[(k + 1) % n])))
            .sum();
        out.push(Hole {
            vertices,
            perimeter_mm,
        });
    }
    out.sort_by(|a, b| b.perimeter_mm.total_cmp(&a.perimeter_mm));
    out
}
