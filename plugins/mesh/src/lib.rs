//! Mesh reconstruction: isosurfaces of volumes as indexed triangle meshes in patient LPS
//! millimetres, their measures, and files to print or load elsewhere.

pub mod alpha;
pub mod clip;
pub mod contours;
pub mod decimate;
pub mod delaunay3;
pub mod export;
pub mod gltf;
pub mod labels;
pub mod marching_cubes;
pub mod measure;
pub mod metrics;
pub mod multilabel;
pub mod pipelines;
pub mod raycast;
pub mod readers;
pub mod smooth;
pub mod subdivide;

#[cfg(feature = "plugin")]
pub mod plugin;

pub use marching_cubes::isosurface;

/// An indexed triangle mesh: positions in LPS mm, unit normals per vertex, counter-clockwise
/// triangles seen from outside (the side of lower values).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    pub positions: Vec<[f32; 3]>,
    pub normals: Vec<[f32; 3]>,
    pub triangles: Vec<[u32; 3]>,
}
