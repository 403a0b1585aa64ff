//! `medxr` with no subcommand: the desktop viewer, or a headset through OpenXR with `--xr`.

use crate::cli::Cli;
use medxr_radiotherapy::structures::SharedStructures;
use std::sync::Arc;

/// The OpenXR runtime to start a session on, when `--xr` asks for one (else the desktop, with a
/// line saying why).
pub fn xr_runtime(wanted: bool) -> Option<std::path::PathBuf> {
    wanted
        .then(|| {
            crate::xr::probe()
                .inspect_err(|message| eprintln!("medxr: {message}"))
                .ok()
        })
        .flatten()
}

/// Say whether the session on `runtime` started (without one bevy_mod_openxr has logged its
/// error and the app renders on the desktop).
pub fn report_xr_start(app: &bevy::app::App, runtime: &std::path::Path) {
    let started = app
        .world()
        .get_resource::<bevy_mod_xr::session::XrState>()
        .is_some_and(|s| *s != bevy_mod_xr::session::XrState::Unavailable);
    eprintln!(
        "medxr: {}",
        if started {
            crate::xr::starting_message(runtime)
        } else {
            crate::xr::failed_runtime_message(runtime)
        }
    );
}

pub fn run(cli: Cli) -> Result<(), String> {
    let runtime = xr_runtime(cli.xr);
    crate::gpu::probe_adapter()?;
    let overlay = match &cli.overlay {
        Some(path) => Some(super::slice::load_overlay(path, cli.overlay_kind)?),
        None => None,
    };
    let (rt, dose_scene) = rt_scenes(&cli)?;
    let mut app = crate::desktop::desktop_app(
        (&cli.source).into(),
        cli.view,
        cli.projection,
        runtime.is_some(),
    );
    if let Some(path) = &runtime {
        report_xr_start(&app, path);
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

/// The radiotherapy scene (a plan's beams at their first control point) and the dose and
/// structures scene the command line asks for, each file read once; the plan, structure set and
/// dose checked to share one frame of reference.
fn rt_scenes(
    cli: &Cli,
) -> Result<
    (
        Option<medxr_radiotherapy::plugin::RtScene>,
        Option<crate::desktop::dose::DoseScene>,
    ),
    String,
> {
    use medxr_volume::rt::{check_frame_of_reference, read_plan, read_structure_set};
    let plan = match &cli.plan {
        Some(path) => Some((path, read_plan(path).map_err(String::from)?)),
        None => None,
    };
    let structures = match &cli.structures {
        Some(path) => Some((path, read_structure_set(path).map_err(String::from)?)),
        None => None,
    };
    let dose = match &cli.dose {
        Some(path) => Some((path, super::dvh::open_dose(path)?)),
        None => None,
    };
    if !cli.ignore_frame_of_reference && (plan.is_some() || structures.is_some() || dose.is_some())
    {
        let ct_path = cli.source.path.as_ref();
        let ct_frame = match ct_path {
            Some(path) => super::rt::frame_of_reference_of(path, cli.source.series.as_deref())?,
            None => None,
        };
        let ct = ct_path.as_ref().map(|p| (p, "CT", ct_frame));
        let frames = [
            ct,
            structures
                .as_ref()
                .map(|(p, s)| (p, "structure set", s.frame_of_reference.clone())),
            dose.as_ref()
                .map(|(p, (i, _))| (p, "dose", i.frame_of_reference.clone())),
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
    // One shared set, so the skin and the structure display build each surface once.
    let structures = structures.map(|(path, set)| (path, SharedStructures::new(set)));
    let rt = match &plan {
        Some((path, plan)) => Some(medxr_radiotherapy::plugin::RtScene::new(
            medxr_radiotherapy::plan::planned_beams(plan, 0)
                .map_err(|e| format!("{}: {e}", path.display()))?,
            structures.as_ref().map(|(_, s)| s.clone()),
        )),
        None => None,
    };
    if dose.is_none() && structures.is_none() {
        return Ok((rt, None));
    }
    // Given, else the plan's (a plan without one leaves percentages of the maximum).
    let prescription = super::slice::prescription_gy(cli.prescription, None)?
        .or_else(|| plan.as_ref().and_then(|(_, p)| p.prescription_gy));
    let scene = crate::desktop::dose::DoseScene::new(
        dose.map(|(_, (info, volume))| (volume, info.summation_type)),
        structures.map(|(_, s)| s),
        prescription,
    );
    Ok((rt, Some(scene)))
}
