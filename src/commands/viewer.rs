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
    let dose_scene = if cli.dose.is_some() || cli.structures.is_some() {
        Some(dose_scene(&cli)?)
    } else {
        None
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
    if let Some(scene) = dose_scene {
        app.insert_resource(scene);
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
            isodose_gy: Vec::new(),
        });
    }
    match app.run() {
        bevy::app::AppExit::Success => Ok(()),
        bevy::app::AppExit::Error(code) => {
            Err(format!("the viewer stopped with error code {code}"))
        }
    }
}

/// The dose grid, structure set and prescription the command line names, checked to share one
/// frame of reference (with each other and the plan).
fn dose_scene(cli: &Cli) -> Result<crate::dose_ui::DoseScene, String> {
    use medxr_volume::rt::{
        check_frame_of_reference, read_dose_info, read_plan, read_structure_set,
    };
    let plan = match &cli.plan {
        Some(path) => Some((path, read_plan(path).map_err(|e| e.to_string())?)),
        None => None,
    };
    let structures = match &cli.structures {
        Some(path) => Some((path, read_structure_set(path).map_err(|e| e.to_string())?)),
        None => None,
    };
    let dose = match &cli.dose {
        Some(path) => {
            let info = read_dose_info(path).map_err(|e| e.to_string())?;
            if !info.units.eq_ignore_ascii_case("GY") {
                return Err(format!(
                    "{}: dose units are {:?}, not GY",
                    path.display(),
                    info.units
                ));
            }
            let volume =
                medxr_volume::open(path, &Default::default()).map_err(|e| e.to_string())?;
            Some((path, info, volume))
        }
        None => None,
    };
    if !cli.ignore_frame_of_reference {
        let frames = [
            structures
                .as_ref()
                .map(|(p, s)| (p, "structure set", s.frame_of_reference.clone())),
            dose.as_ref()
                .map(|(p, i, _)| (p, "dose", i.frame_of_reference.clone())),
            plan.as_ref()
                .map(|(p, pl)| (p, "plan", pl.frame_of_reference.clone())),
        ];
        let named: Vec<_> = frames.into_iter().flatten().collect();
        for pair in named.windows(2) {
            let ((path, what, uid), (_, other, other_uid)) = (&pair[0], &pair[1]);
            check_frame_of_reference(what, uid.as_deref(), other, other_uid.as_deref())
                .map_err(|e| format!("{}: {e}", path.display()))?;
        }
    }
    let prescription = match cli.prescription {
        Some(gy) if gy > 0.0 && gy.is_finite() => Some(gy),
        Some(gy) => return Err(format!("--prescription {gy} must be a positive dose in Gy")),
        None => plan.as_ref().and_then(|(_, p)| p.prescription_gy),
    };
    Ok(crate::dose_ui::DoseScene::new(
        dose.map(|(_, info, volume)| (volume, info.summation_type)),
        structures.map(|(_, s)| s),
        prescription,
    ))
}
