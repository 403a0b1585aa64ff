//! `medxr lesson check` and `medxr lesson run`: a lesson file validated, or played in the viewer
//! or headless.

use crate::cli::LessonRunArgs;
use std::path::Path;

/// `medxr lesson check FILE`: every problem with its line and field, or a one-line summary.
pub fn check(file: &Path) -> Result<(), String> {
    let loaded = crate::lesson::read(file).map_err(|problems| problems.join("\nmedxr: "))?;
    let questions = loaded
        .lesson
        .steps
        .iter()
        .filter(|s| s.question.is_some())
        .count();
    println!(
        "{}: ok, {} steps, {questions} question{}",
        file.display(),
        loaded.lesson.steps.len(),
        if questions == 1 { "" } else { "s" }
    );
    Ok(())
}

/// `medxr lesson run FILE`: in the viewer, or headless to one PNG per step.
pub fn run(args: LessonRunArgs) -> Result<(), String> {
    let loaded = crate::lesson::read(&args.file).map_err(|problems| problems.join("\nmedxr: "))?;
    match (&args.screenshots, args.headless) {
        (Some(dir), true) => {
            println!(
                "{}",
                crate::lesson::run_headless(&loaded, dir, args.answers.as_deref(), args.size)?
            );
            Ok(())
        }
        _ => crate::lesson_ui::run_desktop(loaded),
    }
}
