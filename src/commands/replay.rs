//! `medxr replay`: a rehearsal recording replayed in the viewer, or headless with each event
//! printed (and optionally a screenshot per pick and result).

use crate::cli::ReplayArgs;
use glam::DVec3;
use medxr_gestures::record::Recording;
use medxr_gestures::tools::ToolEvent;

pub fn run(args: ReplayArgs) -> Result<(), String> {
    let recording = medxr_gestures::record::Recording::read(&args.recording)?;
    if !args.headless {
        crate::gpu::probe_adapter()?;
        let mut app = crate::desktop::desktop_app(
            (&args.source).into(),
            crate::scene::camera::StandardView::Anterior,
            crate::scene::camera::ProjectionKind::Perspective,
            false,
        );
        app.world_mut()
            .resource_mut::<crate::scene::tools::ToolState>()
            .pending_replay = Some(recording);
        return match app.run() {
            bevy::app::AppExit::Success => Ok(()),
            bevy::app::AppExit::Error(code) => {
                Err(format!("the viewer stopped with error code {code}"))
            }
        };
    }
    let volume = crate::load_volume(&args.source)?;
    println!(
        "{}: {} frames, {:.2} s: {}",
        args.recording.display(),
        recording.frames.len(),
        recording.frames.last().map_or(0.0, |f| f.time),
        recording.description
    );
    let (events, _) = recording.replay(Some(&volume));
    let volume = std::sync::Arc::new(volume);
    let mut points = Vec::new();
    for (n, (time, event)) in events.iter().enumerate() {
        println!("{time:7.3} s  {event}");
        if let Some(dir) = &args.screenshots
            && let Some(path) = event_screenshot(&volume, &recording, dir, n, event, &mut points)?
        {
            println!("           screenshot {}", path.display());
        }
    }
    Ok(())
}

/// For a replay's pick or result, a picture of the volume's iso surface at the recording's iso
/// value from the front, the points picked so far as markers, written to `dir` as
/// `NNN-kind.png`; None for other events.
fn event_screenshot(
    volume: &std::sync::Arc<medxr_volume::Volume>,
    recording: &Recording,
    dir: &std::path::Path,
    index: usize,
    event: &ToolEvent,
    points: &mut Vec<DVec3>,
) -> Result<Option<std::path::PathBuf>, String> {
    let kind = match event {
        ToolEvent::Picked { lps, .. } => {
            points.push(*lps);
            "pick"
        }
        ToolEvent::Distance { .. } => "distance",
        ToolEvent::Angle { .. } => "angle",
        ToolEvent::Annotated { .. } => "label",
        _ => return Ok(None),
    };
    std::fs::create_dir_all(dir).map_err(|e| {
        format!(
            "{}: cannot create the screenshot folder: {e}",
            dir.display()
        )
    })?;
    let mut style = crate::scene::VolumeStyle::rendered(medxr_rendering::Mode::Iso);
    style.iso_hu = recording.iso;
    // Inside the recording's crop box, as its picks were.
    if let Some([a, b]) = recording.crop {
        let g = &volume.geometry;
        let (fa, fb) = (
            crate::scene::crop_fraction(g, a),
            crate::scene::crop_fraction(g, b),
        );
        style.crop = [fa.min(fb), fa.max(fb)];
    }
    let options = crate::headless::RenderOptions {
        style,
        // Markers 2 mm across: visible, small next to what is measured.
        spheres: points.iter().map(|p| (*p, 2.0)).collect(),
        // Close on what was measured: the crop box, or else the points with a margin.
        frame: Some(screenshot_region(recording, points)),
        ..crate::headless::RenderOptions::slices(
            512,
            crate::scene::camera::StandardView::Anterior,
            crate::scene::camera::ProjectionKind::Ortho,
        )
    };
    let frame = crate::headless::render_frame(volume.clone(), &options)?;
    let path = dir.join(format!("{index:03}-{kind}.png"));
    frame.write_png(&path)?;
    Ok(Some(path))
}

/// What a replay's screenshot frames (LPS centre, radius mm): the recording's crop box, else
/// the points picked with 30 mm around them.
fn screenshot_region(recording: &Recording, points: &[DVec3]) -> (DVec3, f64) {
    if let Some([a, b]) = recording.crop {
        return ((a + b) * 0.5, a.distance(b) * 0.5);
    }
    let centre = points.iter().sum::<DVec3>() / points.len().max(1) as f64;
    let spread = points
        .iter()
        .map(|p| p.distance(centre))
        .fold(0.0, f64::max);
    (centre, spread + 30.0)
}
