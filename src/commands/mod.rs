//! One module per subcommand; [`run`] dispatches the parsed command line to it.

pub mod bench;
pub mod classroom;
pub mod convert;
pub mod dvh;
pub mod implant;
pub mod info;
pub mod lesson;
pub mod mesh;
pub mod plan_path;
pub mod render;
pub mod replay;
pub mod resect;
pub mod rt;
pub mod segment;
pub mod slice;
pub mod structures;
pub mod viewer;

use crate::cli::{Cli, Command, ImplantCommand, LessonCommand};
use std::path::Path;

/// Whether writing `out` would write over `input`, or into it when it is a folder (a DICOM
/// series): inputs are never written.
pub fn overwrites(out: &Path, input: &Path) -> bool {
    out.canonicalize().is_ok_and(|out| {
        input
            .canonicalize()
            .is_ok_and(|i| out == i || out.starts_with(&i))
    })
}

/// An error naming `out` when it would write over, or into, any of `inputs` (those given):
/// `what` is to be written elsewhere.
pub fn refuse_overwrite(
    out: &Path,
    inputs: &[Option<&std::path::PathBuf>],
    what: &str,
) -> Result<(), String> {
    if inputs.iter().flatten().any(|input| overwrites(out, input)) {
        return Err(format!(
            "{}: is an input; write {what} to another file",
            out.display()
        ));
    }
    Ok(())
}

pub fn run(cli: Cli) -> Result<(), String> {
    let print = |report: String| println!("{report}");
    match cli.command {
        Some(Command::Info(args)) => info::run(args),
        Some(Command::Lesson(LessonCommand::Check { file })) => lesson::check(&file),
        Some(Command::Lesson(LessonCommand::Run(args))) => lesson::run(args),
        Some(Command::Lesson(LessonCommand::Host(args))) => classroom::host(args),
        Some(Command::Lesson(LessonCommand::Join(args))) => classroom::join(args),
        Some(Command::Batch(args)) => mesh::batch(&args).map(print),
        Some(Command::BatchCase(args)) => mesh::batch_case_command(&args).map(print),
        Some(Command::BatchCollect(args)) => mesh::batch_collect(&args).map(print),
        Some(Command::Alpha(args)) => mesh::alpha(&args).map(print),
        Some(Command::Compare(args)) => mesh::compare(&args).map(print),
        Some(Command::Replay(args)) => replay::run(args),
        Some(Command::ExportStructures(args)) => structures::export(&args).map(print),
        Some(Command::Drr(args)) => {
            rt::run_drr(&args, &crate::load_volume(&args.source)?).map(print)
        }
        Some(Command::Rt(args)) => rt::run_rt(&args).map(print),
        Some(Command::Dvh(args)) => dvh::run(&args).map(print),
        Some(Command::PlanPath(args)) => plan_path::run(&args).map(print),
        Some(Command::Resect(args)) => resect::run(&args).map(print),
        Some(Command::Implant(ImplantCommand::Place(args))) => implant::place(&args).map(print),
        Some(Command::Implant(ImplantCommand::Screw(args))) => implant::screw(&args).map(print),
        Some(Command::SmoothBody(args)) => {
            rt::run_smooth_body(&args, &crate::load_volume(&args.source)?).map(print)
        }
        Some(Command::Segment(args)) => {
            segment::run(&args, &crate::load_volume(&args.source)?).map(print)
        }
        Some(Command::Slice(args)) => {
            slice::run(&args, &crate::load_volume(&args.source)?).map(print)
        }
        Some(Command::Convert(args)) => convert::run(args),
        Some(Command::Bench(command)) => bench::run(command),
        Some(Command::Gpu) => {
            println!("adapter: {}", crate::gpu::probe_adapter()?);
            Ok(())
        }
        Some(Command::Mesh(args)) if args.roi.is_some() => mesh::run_roi(&args),
        Some(Command::Mesh(args)) => mesh::run(&args, &crate::load_volume(&args.source)?),
        Some(Command::Render(args)) => render::run(args),
        None => viewer::run(cli),
    }
}
