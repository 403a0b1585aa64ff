//! The Bevy asset loader: a NRRD, NIfTI or DICOM file under the asset folder becomes a VolumeAsset off the
//! main thread; a broken file fails its load with the reader's message. No GPU needed.
#![cfg(feature = "plugin")]

use bevy::asset::{AssetPlugin, LoadState};
use bevy::prelude::*;
use medxr_volume::plugin::{VolumeAsset, VolumePlugin};

fn app_with_assets_in(dir: &std::path::Path) -> App {
    let mut app = App::new();
    app.add_plugins((
        MinimalPlugins,
        AssetPlugin {
            file_path: dir.to_string_lossy().into_owned(),
            ..default()
        },
        VolumePlugin,
    ));
    app.finish();
    app.cleanup();
    app
}

fn wait_for(app: &mut App, handle: &Handle<VolumeAsset>) -> LoadState {
    for _ in 0..2000 {
        app.update();
        let state = app.world().resource::<AssetServer>().load_state(handle);
        if !matches!(state, LoadState::Loading | LoadState::NotLoaded) {
            return state;
        }
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    panic!("asset did not finish loading");
}

#[test]
fn nrrd_and_nifti_files_load_as_volume_assets() {
    let dir = std::env::temp_dir().join(format!("medxr-assets-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(
        dir.join("ramp.nrrd"),
        "NRRD0004\ntype: short\ndimension: 3\nsizes: 2 2 1\nspace: left-posterior-superior\n\
         space directions: (0.5,0,0) (0,0.5,0) (0,0,2)\nencoding: ascii\nspace origin: (1,2,3)\n\n10 20 30 40\n",
    )
    .unwrap();
    std::fs::write(dir.join("broken.nii"), b"not a nifti header at all").unwrap();
    let mr = medxr_volume::shared_data("dicom-multiframe/emri_small.dcm");
    if let Some(mr) = &mr {
        std::fs::copy(mr, dir.join("emri.dcm")).unwrap();
    }
    let mut app = app_with_assets_in(&dir);
    let server = app.world().resource::<AssetServer>().clone();
    let good: Handle<VolumeAsset> = server.load("ramp.nrrd");
    let bad: Handle<VolumeAsset> = server.load("broken.nii");
    assert!(matches!(wait_for(&mut app, &good), LoadState::Loaded));
    let assets = app.world().resource::<Assets<VolumeAsset>>();
    let volume = &assets.get(&good).unwrap().0;
    assert_eq!(volume.geometry.size, [2, 2, 1]);
    assert_eq!(volume.geometry.origin, glam::DVec3::new(1.0, 2.0, 3.0));
    assert_eq!(volume.value(1, 1, 0), 40.0);
    if let Some(mr) = &mr {
        let handle: Handle<VolumeAsset> = server.load("emri.dcm");
        assert!(matches!(wait_for(&mut app, &handle), LoadState::Loaded));
        let direct = medxr_volume::open(mr, &Default::default()).unwrap();
        let assets = app.world().resource::<Assets<VolumeAsset>>();
        assert_eq!(assets.get(&handle).unwrap().0.voxels, direct.voxels);
    }
    match wait_for(&mut app, &bad) {
        LoadState::Failed(e) => assert!(e.to_string().contains("not a NIfTI file"), "{e}"),
        other => panic!("broken file loaded as {other:?}"),
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
