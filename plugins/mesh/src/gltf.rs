//! Binary glTF 2.0 (`.glb`): one node, mesh and material per part (e.g. per label), for viewers,
//! game engines and headsets. glTF is metres with Y up, the app's world frame:
//! [`medxr_volume::coords::lps_to_world_f32`] maps the points.

use crate::Mesh;
use medxr_volume::coords::lps_to_world_f32 as to_gltf;
use medxr_volume::error::WriteError;
use serde_json::json;
use std::path::Path;

/// A named, coloured surface to write.
pub struct Part<'a> {
    pub name: String,
    pub mesh: &'a Mesh,
    /// sRGB in [0, 1].
    pub color: [f32; 3],
}

fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// One unit normal per vertex, as glTF requires of every element: the mesh's own where it has a
/// usable one, else the faces' area-weighted normal, else (a vertex on no face with area) +S.
fn unit_normals(mesh: &Mesh) -> Vec<[f32; 3]> {
    use glam::Vec3;
    let usable = |n: Vec3| crate::smooth::is_unit_normal(n.to_array());
    let own: Vec<Vec3> = (0..mesh.positions.len())
        .map(|v| {
            mesh.normals
                .get(v)
                .map_or(Vec3::ZERO, |n| Vec3::from_array(*n))
        })
        .collect();
    if own.iter().all(|&n| usable(n)) {
        return own.iter().map(|n| n.to_array()).collect();
    }
    let mut faces = mesh.clone();
    crate::smooth::recompute_normals(&mut faces);
    own.iter()
        .zip(&faces.normals)
        .map(|(&n, &f)| {
            let f = Vec3::from_array(f);
            if usable(n) {
                n.normalize()
            } else if usable(f) {
                f
            } else {
                Vec3::Z
            }
            .to_array()
        })
        .collect()
}

/// The `.glb` bytes of `parts`.
pub fn glb(parts: &[Part]) -> Vec<u8> {
    let mut bin: Vec<u8> = Vec::new();
    let (mut views, mut accessors, mut meshes, mut nodes, mut materials) =
        (vec![], vec![], vec![], vec![], vec![]);
    for (n, part) in parts.iter().enumerate() {
        let positions: Vec<[f32; 3]> = part.mesh.positions.iter().map(|p| to_gltf(*p)).collect();
        let normals: Vec<[f32; 3]> = unit_normals(part.mesh)
            .iter()
            .map(|v| to_gltf(v.map(|c| c * 1000.0)))
            .collect();
        let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
        for p in &positions {
            for c in 0..3 {
                lo[c] = lo[c].min(p[c]);
                hi[c] = hi[c].max(p[c]);
            }
        }
        let mut view = |bytes: &[u8], target: u32| {
            let offset = bin.len();
            bin.extend_from_slice(bytes);
            while !bin.len().is_multiple_of(4) {
                bin.push(0);
            }
            views.push(json!({"buffer": 0, "byteOffset": offset, "byteLength": bytes.len(), "target": target}));
            views.len() - 1
        };
        let floats = |v: &[[f32; 3]]| {
            v.iter()
                .flatten()
                .flat_map(|x| x.to_le_bytes())
                .collect::<Vec<u8>>()
        };
        let position_view = view(&floats(&positions), 34962);
        let normal_view = view(&floats(&normals), 34962);
        let index_bytes: Vec<u8> = part
            .mesh
            .triangles
            .iter()
            .flatten()
            .flat_map(|i| i.to_le_bytes())
            .collect();
        let index_view = view(&index_bytes, 34963);
        let first = accessors.len();
        accessors.push(json!({"bufferView": position_view, "componentType": 5126, "count": positions.len(), "type": "VEC3", "min": lo, "max": hi}));
        accessors.push(json!({"bufferView": normal_view, "componentType": 5126, "count": normals.len(), "type": "VEC3"}));
        accessors.push(json!({"bufferView": index_view, "componentType": 5125, "count": 3 * part.mesh.triangles.len(), "type": "SCALAR"}));
        let [r, g, b] = part.color.map(srgb_to_linear);
        materials.push(json!({"name": part.name, "pbrMetallicRoughness": {"baseColorFactor": [r, g, b, 1.0], "metallicFactor": 0.0, "roughnessFactor": 0.6}}));
        meshes.push(json!({"name": part.name, "primitives": [{"attributes": {"POSITION": first, "NORMAL": first + 1}, "indices": first + 2, "material": n, "mode": 4}]}));
        nodes.push(json!({"name": part.name, "mesh": n}));
    }
    let document = json!({
        "asset": {"version": "2.0", "generator": "medxr"},
        "scene": 0,
        "scenes": [{"nodes": (0..parts.len()).collect::<Vec<_>>()}],
        "nodes": nodes,
        "meshes": meshes,
        "materials": materials,
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{"byteLength": bin.len()}],
    });
    let mut text = serde_json::to_vec(&document).expect("JSON of plain values");
    while !text.len().is_multiple_of(4) {
        text.push(b' ');
    }
    let total = 12 + 8 + text.len() + 8 + bin.len();
    let mut out = Vec::with_capacity(total);
    out.extend(b"glTF");
    out.extend(2u32.to_le_bytes());
    out.extend((total as u32).to_le_bytes());
    out.extend((text.len() as u32).to_le_bytes());
    out.extend(b"JSON");
    out.extend(text);
    out.extend((bin.len() as u32).to_le_bytes());
    out.extend(b"BIN\0");
    out.extend(bin);
    out
}

pub fn write_glb(parts: &[Part], path: &Path) -> Result<(), WriteError> {
    std::fs::write(path, glb(parts)).map_err(|e| WriteError::io(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tetrahedron(offset: f32) -> Mesh {
        let positions = vec![
            [offset, 0.0, 0.0],
            [offset + 10.0, 0.0, 0.0],
            [offset, 10.0, 0.0],
            [offset, 0.0, 10.0],
        ];
        let mut mesh = Mesh {
            positions,
            normals: vec![],
            triangles: vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
        };
        crate::smooth::recompute_normals(&mut mesh);
        mesh
    }

    #[test]
    fn a_glb_holds_one_node_mesh_and_material_per_part_in_metres_y_up() {
        let (a, b) = (tetrahedron(0.0), tetrahedron(50.0));
        let bytes = glb(&[
            Part {
                name: "lung".into(),
                mesh: &a,
                color: [1.0, 0.5, 0.0],
            },
            Part {
                name: "tumour \"GTV\"".into(),
                mesh: &b,
                color: [0.0; 3],
            },
        ]);
        assert_eq!(&bytes[0..4], b"glTF");
        assert_eq!(
            u32::from_le_bytes(bytes[8..12].try_into().unwrap()) as usize,
            bytes.len()
        );
        let json_len = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
        assert_eq!(&bytes[16..20], b"JSON");
        let doc: serde_json::Value = serde_json::from_slice(&bytes[20..20 + json_len]).unwrap();
        let bin_len =
            u32::from_le_bytes(bytes[20 + json_len..24 + json_len].try_into().unwrap()) as usize;
        assert_eq!(&bytes[24 + json_len..28 + json_len], b"BIN\0");
        assert_eq!(bytes.len(), 28 + json_len + bin_len);
        assert_eq!(doc["buffers"][0]["byteLength"], bin_len);
        assert_eq!(doc["nodes"].as_array().unwrap().len(), 2);
        assert_eq!(doc["materials"][1]["name"], "tumour \"GTV\"");
        let green = doc["materials"][0]["pbrMetallicRoughness"]["baseColorFactor"][1]
            .as_f64()
            .unwrap();
        assert_eq!(green as f32, srgb_to_linear(0.5), "linear, as glTF wants");
        // The second tetrahedron spans L 50-60 mm: x 0.05-0.06 m; S 0-10 mm: y 0-0.01 m; P 0-10 mm: z -0.01-0 m.
        let accessor = &doc["accessors"][3];
        assert_eq!(accessor["count"], 4);
        let min: Vec<f64> = accessor["min"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let max: Vec<f64> = accessor["max"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let f32s = |v: Vec<f64>| v.into_iter().map(|x| x as f32).collect::<Vec<f32>>();
        assert_eq!(f32s(min), vec![0.05, 0.0, -0.01]);
        assert_eq!(f32s(max), vec![0.06, 0.01, 0.0]);
        assert_eq!(doc["accessors"][5]["count"], 12);
    }

    #[test]
    fn every_written_normal_is_unit_length() {
        let mut mesh = tetrahedron(0.0);
        // A vertex no face uses, one whose normal collapsed to zero, one never normalised.
        mesh.positions.push([5.0, 5.0, 5.0]);
        mesh.normals.push([0.0; 3]);
        mesh.normals[0] = [0.0; 3];
        mesh.normals[1] = [3.0, 0.0, 0.0];
        let normals = unit_normals(&mesh);
        for n in &normals {
            let length = n.iter().map(|c| c * c).sum::<f32>().sqrt();
            assert!((length - 1.0).abs() < 1e-6, "{n:?}");
        }
        let mut faces = mesh.clone();
        crate::smooth::recompute_normals(&mut faces);
        assert_eq!(
            normals[0], faces.normals[0],
            "the faces' normal where its own is zero"
        );
        assert_eq!(normals[1], [1.0, 0.0, 0.0], "its own, normalised");
        assert_eq!(
            normals[4],
            [0.0, 0.0, 1.0],
            "superior for a vertex on no face"
        );
    }
}
