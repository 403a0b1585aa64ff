//! `medxr` with no subcommand: the desktop viewer, or a headset through OpenXR with `--xr`.

use crate::cli::Cli;
use std::sync::Arc;

pub fn run(cli: Cli) -> Result<(), String> {
    let runtime = if cli.xr {
        crate::xr::probe()
            .inspect_err(|message| eprintln!("medxr: {message}"))
            .ok()
    } else {
        None
    };
    crate::gpu::probe_adapter()?;
    let overlay = match &cli.overlay {
        Some(path) => Some(super::slice::load_overlay(path, &cli.overlay_kind)?),
        None => None,
    };
    let rt = match &cli.plan {
        Some(plan) => Some(super::rt::rt_scene(plan, cli.structures.as_deref())?),
        None => None,
    };
    let mut app =
        crate::desktop::desktop_app(cli.source, cli.view, cli.projection, runtime.is_some());
    if let Some(path) = &runtime {
        // Without a session bevy_mod_openxr has logged its error and rendered as usual.
        let started = app
            .world()
            .get_resource::<bevy_mod_xr::session::XrState>()
            .is_some_and(|s| *s != bevy_mod_xr::session::XrState::Unavailable);
        eprintln!(
            "medxr: {}",
            if started {
                crate::xr::starting_message(path)
            } else {
                crate::xr::failed_runtime_message(path)
            }
        );
    }
    if let Some(rt) = rt {
        app.insert_resource(rt);
    }
    if let Some(path) = cli.segmentation {
        let mut editor = medxr_segmentation::plugin::SegmentEditor::default();
        editor.pending = Some(path);
        app.insert_resource(editor);
    }
    if let Some((volume, kind)) = overlay {
        app.insert_resource(medxr_slicing::plugin::SliceOverlay {
            volume: Arc::new(volume),
            kind,
            opacity: 0.5,
        });
    }
    match app.run() {
        bevy::app::AppExit::Success => Ok(()),
        bevy::app::AppExit::Error(code) => {
            Err(format!("the viewer stopped with error code {code}"))
        }
    }
}
