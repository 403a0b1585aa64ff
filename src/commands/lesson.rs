//! `medxr lesson check` and `medxr lesson run`: a lesson file validated, or played in the viewer
//! or headless.

use crate::cli::LessonRunArgs;
use crate::scene::camera::{ProjectionKind, StandardView};
use crate::scene::lesson::LessonSession;
use crate::scene::lesson::{LoadedLesson, apply_step, dataset};
use bevy::prelude::*;
use medxr_lessons::{Player, ScriptedAnswers};
use medxr_segmentation::plugin::SegmentEditor;
use std::path::{Path, PathBuf};

/// `medxr lesson check FILE`: every problem with its line and field, or a one-line summary.
pub fn check(file: &Path) -> Result<(), String> {
    let loaded = read(file)?;
    let questions = loaded
        .lesson
        .steps
        .iter()
        .filter(|s| s.question.is_some())
        .count();
    println!(
        "{}: ok, {} steps, {questions} question{}",
        loaded.path.display(),
        loaded.lesson.steps.len(),
        if questions == 1 { "" } else { "s" }
    );
    Ok(())
}

/// `medxr lesson run FILE`: in the viewer, or headless to one PNG per step.
pub fn run(args: LessonRunArgs) -> Result<(), String> {
    let loaded = read(&args.file)?;
    match (&args.screenshots, &args.recording, args.headless) {
        (Some(dir), _, true) => {
            println!(
                "{}",
                run_headless(&loaded, dir, args.answers.as_deref(), args.size)?
            );
            Ok(())
        }
        (None, Some(recording), true) => {
            println!("{}", replay_headset(&loaded, recording)?);
            Ok(())
        }
        (None, None, true) => {
            Err("lesson run --headless: give --screenshots DIR or a headset --recording".into())
        }
        _ => run_desktop(loaded, args.xr),
    }
}

/// The lesson at `given`, a path or the name of a sample lesson; every problem on a line of its
/// own.
pub fn read(given: &Path) -> Result<LoadedLesson, String> {
    let file = crate::data::lesson_file(given);
    if !file.exists() {
        let samples = crate::data::sample_lessons();
        return Err(format!(
            "{}: no such lesson file, nor a sample lesson of that name (samples: {})",
            given.display(),
            if samples.is_empty() {
                "none installed".into()
            } else {
                samples.join(", ")
            }
        ));
    }
    crate::scene::lesson::read(&file).map_err(|problems| problems.join("\nmedxr: "))
}

/// Where an author's edited copy of `lesson` is saved: beside it, or in the working folder when
/// the lesson's folder cannot be written (an installed sample).
fn edited_copy(lesson: &Path) -> PathBuf {
    let name = format!(
        "{}-edited.toml",
        lesson
            .file_stem()
            .map_or("lesson".into(), |s| s.to_string_lossy())
    );
    let folder = lesson
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    if writable(folder) {
        folder.join(name)
    } else {
        PathBuf::from(name)
    }
}

fn writable(folder: &Path) -> bool {
    use std::os::unix::ffi::OsStrExt;
    let Ok(path) = std::ffi::CString::new(folder.as_os_str().as_bytes()) else {
        return false;
    };
    // SAFETY: access() with a valid C string only reads it.
    unsafe { libc::access(path.as_ptr(), libc::W_OK) == 0 }
}

/// Open the viewer on a lesson's dataset and play it.
/// With `xr`, in a headset (the lesson on the panel), else or where no session starts on the
/// desktop.
pub fn run_desktop(loaded: LoadedLesson, xr: bool) -> Result<(), String> {
    run_desktop_with(loaded, xr, |_, _| {})
}

/// [`run_desktop`], with `setup` adding to the app and the lesson's session (a classroom's).
pub fn run_desktop_with(
    loaded: LoadedLesson,
    xr: bool,
    setup: impl FnOnce(&mut App, &mut LessonSession),
) -> Result<(), String> {
    let runtime = super::viewer::xr_runtime(xr);
    crate::gpu::probe_adapter()?;
    let (volume, labels) = dataset(&loaded)?;
    let dir = loaded.path.parent().map(PathBuf::from).unwrap_or_default();
    let source = crate::Source {
        path: loaded.lesson.dataset.volume_path(&dir),
        ..crate::Source::default()
    };
    drop(volume);
    let mut app = crate::desktop::desktop_app(
        source,
        crate::scene::camera::StandardView::Anterior,
        crate::scene::camera::ProjectionKind::Perspective,
        runtime.is_some(),
    );
    if let Some(path) = &runtime {
        super::viewer::report_xr_start(&app, path);
    }
    let mut editor = SegmentEditor::default();
    editor.pending_map = labels;
    app.insert_resource(editor);
    // Authors save an edited copy: the lesson read is never written over.
    let edited = edited_copy(&loaded.path);
    let mut session = LessonSession::new(loaded.lesson, edited.display().to_string());
    session.read_from = Some(loaded.path.clone());
    setup(&mut app, &mut session);
    app.insert_resource(session);
    match app.run() {
        AppExit::Success => Ok(()),
        AppExit::Error(code) => Err(format!("the viewer stopped with error code {code}")),
    }
}

/// `medxr lesson run --headless --recording`: a headset recording of the lesson replayed.
fn replay_headset(loaded: &LoadedLesson, path: &Path) -> Result<String, String> {
    let recording = medxr_gestures::record::Recording::read(path)?;
    if !recording.panel {
        return Err(format!(
            "{}: not recorded in a headset (the panel's presses are not in it)",
            path.display()
        ));
    }
    let (volume, labels) = dataset(loaded)?;
    let mut player = Player::new(loaded.lesson.clone());
    let anatomy = crate::scene::lesson::LabelAnatomy(labels.as_ref());
    let lines = crate::scene::headset_lesson::replay(&mut player, &recording, &volume, &anatomy);
    Ok(format!(
        "{}: {} frames, {:.2} s: {}\n{}",
        path.display(),
        recording.frames.len(),
        recording.frames.last().map_or(0.0, |f| f.time),
        recording.description,
        lines.join("\n")
    ))
}

/// `medxr lesson run --headless`: every step rendered to `DIR/step-NN.png`; with scripted
/// answers, each graded and the score printed, and the results written to `DIR/results.json`.
pub fn run_headless(
    loaded: &LoadedLesson,
    screenshots: &Path,
    answers: Option<&Path>,
    size: u32,
) -> Result<String, String> {
    let (volume, labels) = dataset(loaded)?;
    let lesson = &loaded.lesson;
    std::fs::create_dir_all(screenshots)
        .map_err(|e| format!("{}: cannot create: {e}", screenshots.display()))?;
    let volume = std::sync::Arc::new(volume);
    let options = crate::headless::RenderOptions::slices(
        size,
        StandardView::Anterior,
        ProjectionKind::Perspective,
    );
    let mut renderer = crate::headless::HeadlessRenderer::new(volume, &options)?;
    if let Some(map) = labels.clone() {
        renderer
            .world_mut()
            .resource_mut::<SegmentEditor>()
            .pending_map = Some(map);
    }
    // One frame first: the volume, its slices and its label map are in the scene.
    renderer.capture(None)?;
    let mut report = Vec::new();
    for index in 0..lesson.steps.len() {
        apply_step(renderer.world_mut(), lesson, index, false);
        let frame = renderer.capture(None)?;
        let path = screenshots.join(format!("step-{:02}.png", index + 1));
        frame.write_png(&path)?;
        report.push(format!("step {}: {}", index + 1, path.display()));
    }
    if let Some(answers_path) = answers {
        let text = std::fs::read_to_string(answers_path)
            .map_err(|e| format!("{}: cannot read: {e}", answers_path.display()))?;
        let scripted: ScriptedAnswers =
            serde_json::from_str(&text).map_err(|e| format!("{}: {e}", answers_path.display()))?;
        let mut player = Player::new(lesson.clone());
        let anatomy = crate::scene::lesson::LabelAnatomy(labels.as_ref());
        for a in &scripted.answers {
            if a.step >= lesson.steps.len() {
                return Err(format!(
                    "{}: step {} does not exist (the lesson has {})",
                    answers_path.display(),
                    a.step,
                    lesson.steps.len()
                ));
            }
            player.current = a.step;
            match player.answer(a.answer.clone(), &anatomy) {
                Some(g) => report.push(format!(
                    "step {} answer: {} {}",
                    a.step + 1,
                    if g.correct { "right" } else { "wrong" },
                    g.feedback
                )),
                None => report.push(format!("step {} asks nothing; answer ignored", a.step + 1)),
            }
        }
        let (right, questions) = player.score();
        let now = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs());
        let results = player.results(&scripted.who, now);
        let results_path = screenshots.join("results.json");
        std::fs::write(
            &results_path,
            serde_json::to_string_pretty(&results).expect("results serialise"),
        )
        .map_err(|e| format!("{}: cannot write: {e}", results_path.display()))?;
        report.push(format!("score {right}/{questions}"));
    }
    Ok(report.join("\n"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_edited_copy_goes_beside_the_lesson_or_into_the_working_folder() {
        let here = std::env::temp_dir().join("anatomy.toml");
        assert_eq!(
            edited_copy(&here),
            std::env::temp_dir().join("anatomy-edited.toml")
        );
        assert_eq!(
            edited_copy(Path::new("/no/such/folder/anatomy.toml")),
            Path::new("anatomy-edited.toml")
        );
        assert_eq!(
            edited_copy(Path::new("anatomy.toml")),
            Path::new("./anatomy-edited.toml")
        );
    }
}
