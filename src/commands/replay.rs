//! `medxr replay`: a rehearsal recording replayed in the viewer, or headless with each event
//! printed (and optionally a screenshot per pick and result).

use crate::cli::ReplayArgs;

pub fn run(args: ReplayArgs) -> Result<(), String> {
    let recording = medxr_gestures::record::Recording::read(&args.recording)?;
    if !args.headless {
        crate::gpu::probe_adapter()?;
        let mut app = crate::desktop::desktop_app(
            args.source,
            crate::camera::StandardView::Anterior,
            crate::camera::ProjectionKind::Perspective,
            false,
        );
        app.world_mut()
            .resource_mut::<crate::tools_ui::DesktopTools>()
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
            && let Some(path) =
                crate::tools_ui::event_screenshot(&volume, &recording, dir, n, event, &mut points)?
        {
            println!("           screenshot {}", path.display());
        }
    }
    Ok(())
}
