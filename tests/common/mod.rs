#![allow(dead_code)] // Each test binary uses some of these helpers.

//! Helpers shared by the integration tests.

/// Width, height and RGBA8 pixels of a PNG medxr wrote.
pub fn decode_png(path: &std::path::Path) -> (u32, u32, Vec<u8>) {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!(info.color_type, png::ColorType::Rgba);
    buf.truncate(info.buffer_size());
    (info.width, info.height, buf)
}

pub use medxr_volume::shared_data;

/// A fresh scratch folder for one test (this process's own).
pub fn scratch_dir(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("medxr-cli-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A KiTS-style case folder: `case/segmentation.nii.gz`, a ball of label 1 (kidney) of `radius`
/// mm with a 3 mm ball of label 2 (tumour) half-way out, on a 32x32x24 grid of 1 x 1 x 1.5 mm.
pub fn write_ball_case(case: &std::path::Path, radius: f64) {
    use medxr_volume::{Geometry, Modality, Rescale, Volume, Voxels};
    let g = Geometry::axis_aligned(
        [32, 32, 24],
        glam::DVec3::new(1.0, 1.0, 1.5),
        glam::DVec3::ZERO,
    )
    .unwrap();
    let centre = glam::DVec3::new(16.0, 16.0, 18.0);
    let v: Vec<u8> = (0..g.voxel_count())
        .map(|i| {
            let p = g.index_to_lps(glam::DVec3::new(
                (i % 32) as f64,
                ((i / 32) % 32) as f64,
                (i / 1024) as f64,
            ));
            if p.distance(centre + glam::DVec3::X * radius * 0.5) < 3.0 {
                2
            } else if p.distance(centre) < radius {
                1
            } else {
                0
            }
        })
        .collect();
    std::fs::create_dir_all(case).unwrap();
    let volume = Volume::new(
        g,
        Voxels::U8(v),
        Rescale::IDENTITY,
        Modality::Other,
        "labels",
    )
    .unwrap();
    medxr_volume::write::write_nifti(&volume, &case.join("segmentation.nii.gz"), true).unwrap();
}
