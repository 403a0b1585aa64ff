//! Colour volumes through NRRD and MetaImage: written and read back with their samples, channels
//! and geometry; NRRD colour axes as Slicer and ITK write them; 8-bit colour through NIfTI RGB24
//! and RGBA32, other colour refused by name.

use glam::{DMat3, DVec3};
use medxr_volume::write::{write_nifti, write_nrrd};
use medxr_volume::{Colour, Geometry, LoadOptions, Modality, ScalarOf, Volume, Voxels, open};
use std::path::PathBuf;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("medxr-colour-files-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// A 3x2x2 oblique RGBA volume of 16-bit samples, each voxel's red its index.
fn rgba_volume() -> Volume {
    let geometry = Geometry::new(
        [3, 2, 2],
        DVec3::new(0.5, 0.75, 2.0),
        DVec3::new(-10.0, 4.5, 30.25),
        DMat3::from_cols(DVec3::Y, -DVec3::X, DVec3::Z),
    )
    .unwrap();
    let samples: Vec<u16> = (0..12u16)
        .flat_map(|v| [v * 1000, 60000 - v * 10, 7, 65535 - v])
        .collect();
    let colour = Colour::new(4, Voxels::U16(samples), 65535.0).unwrap();
    Volume::from_colour(geometry, colour, Modality::Other, "rgba").unwrap()
}

#[test]
fn colour_volumes_round_trip_through_nrrd_and_metaimage() {
    let volume = rgba_volume();
    let nrrd = scratch("rgba.nrrd");
    write_nrrd(&volume, &nrrd, true).unwrap();
    let header = String::from_utf8_lossy(&std::fs::read(&nrrd).unwrap()).into_owned();
    assert!(header.contains("dimension: 4\n"), "{header}");
    assert!(header.contains("sizes: 4 3 2 2\n"), "{header}");
    assert!(
        header.contains("kinds: RGBA-color domain domain domain\n"),
        "{header}"
    );
    for path in [nrrd, scratch("rgba.mha"), scratch("rgba.mhd")] {
        if path.extension().unwrap() != "nrrd" {
            medxr_volume::metaimage::write(&volume, &path).unwrap();
        }
        let back = open(&path, &LoadOptions::default()).unwrap();
        assert_eq!(back.colour, volume.colour, "{}", path.display());
        assert_eq!(back.geometry, volume.geometry, "{}", path.display());
        assert_eq!(back.voxels, volume.voxels, "{}", path.display());
    }
}

#[test]
fn nrrd_colour_axes_read_as_colour_and_list_axes_stay_layers() {
    let header = |kind: &str| {
        format!(
            "NRRD0004\ntype: uint8\ndimension: 4\nsizes: 3 2 1 1\nspace: left-posterior-superior\n\
             space directions: none (1,0,0) (0,1,0) (0,0,1)\nkinds: {kind} domain domain domain\n\
             encoding: raw\n\n"
        )
    };
    let pixels = [255u8, 0, 0, 10, 20, 30];
    for kind in ["RGB-color", "vector", "3-color"] {
        let path = scratch(&format!("{kind}.nrrd"));
        let mut bytes = header(kind).into_bytes();
        bytes.extend(pixels);
        std::fs::write(&path, bytes).unwrap();
        let volume = open(&path, &LoadOptions::default()).unwrap();
        let colour = volume.colour.as_ref().expect(kind);
        assert_eq!(colour.samples, Voxels::U8(pixels.to_vec()), "{kind}");
        assert_eq!(colour.full_scale, 255.0);
        assert_eq!(volume.voxels, Voxels::U8(vec![76, 18]), "{kind}");
    }
    let layers = scratch("list.nrrd");
    let mut bytes = header("list").into_bytes();
    bytes.extend(pixels);
    std::fs::write(&layers, bytes).unwrap();
    let layered =
        medxr_volume::nrrd::decode_components(&std::fs::read(&layers).unwrap(), &layers).unwrap();
    assert_eq!(layered.len(), 3);
    assert!(layered.iter().all(|l| l.colour.is_none()));
}

#[test]
fn eight_bit_colour_round_trips_through_nifti_rgb24_and_rgba32() {
    for channels in [3, 4] {
        let geometry = Geometry::new(
            [3, 2, 2],
            DVec3::new(0.5, 0.75, 2.0),
            DVec3::new(-10.0, 4.5, 30.25),
            DMat3::IDENTITY,
        )
        .unwrap();
        let samples: Vec<u8> = (0..12 * channels).map(|n| (n * 7 % 256) as u8).collect();
        let colour = Colour::new(channels, Voxels::U8(samples), 255.0).unwrap();
        let volume = Volume::from_colour(geometry, colour, Modality::Other, "rgb").unwrap();
        let path = scratch(&format!("rgb{channels}.nii.gz"));
        write_nifti(&volume, &path, true).unwrap();
        let back = open(&path, &LoadOptions::default()).unwrap();
        assert_eq!(back.colour, volume.colour, "{channels} channels");
        assert_eq!(back.voxels, volume.voxels);
        // NIfTI keeps geometry to float precision.
        assert!((back.geometry.origin - volume.geometry.origin).length() < 1e-5);
    }
}

#[test]
fn the_scalar_channel_can_be_a_chosen_channel_and_nifti_refuses_16_bit_colour() {
    let mut volume = rgba_volume();
    volume.set_scalar(ScalarOf::Channel(0)).unwrap();
    assert_eq!(volume.voxels.stored(5), 5000.0);
    volume.set_scalar(ScalarOf::Channel(3)).unwrap();
    assert_eq!(volume.voxels.stored(5), 65530.0);
    let e = write_nifti(&volume, &scratch("rgba.nii"), false).unwrap_err();
    assert!(
        e.to_string()
            .ends_with("NIfTI holds 8-bit colour only; write uint16 colour as NRRD or MetaImage"),
        "{e}"
    );
}
