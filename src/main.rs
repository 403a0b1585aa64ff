use clap::Parser;
use medxr::cli::{BenchCommand, Cli, Command};
use medxr::headless::{RenderOptions, render_frame};
use std::process::ExitCode;
use std::sync::Arc;

/// The volume a command works on, with load warnings reported on stderr.
fn loaded_volume(source: &medxr::cli::SourceArgs) -> Result<medxr_volume::Volume, String> {
    let loaded = medxr::load_source_reporting(source)?;
    for warning in &loaded.warnings {
        eprintln!("medxr: warning: {warning}");
    }
    Ok(loaded.volume)
}

fn main() -> ExitCode {
    // `medxr info ... | head` should end quietly, as command-line tools do, not panic on EPIPE.
    #[cfg(unix)]
    // SAFETY: restoring the default disposition of SIGPIPE before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    // A crash is still one line on stderr, not a backtrace.
    std::panic::set_hook(Box::new(|info| {
        // A codec's panic on malformed data is caught and reported as that file's error.
        if medxr_volume::dicom::inside_codec() {
            return;
        }
        let message = info
            .payload()
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| info.payload().downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "unknown panic".into());
        let place = info
            .location()
            .map(|l| format!(" at {}:{}", l.file(), l.line()))
            .unwrap_or_default();
        eprintln!("medxr: internal error{place}: {message}");
    }));
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("medxr: {message}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> Result<(), String> {
    match cli.command {
        Some(Command::Info(args)) => {
            let probes = args
                .probe
                .iter()
                .map(|p| medxr::info::parse_probe(p))
                .collect::<Result<Vec<_>, _>>()?;
            let loaded = match medxr::load_source_reporting(&args.source) {
                Ok(loaded) => loaded,
                Err(e) => {
                    // Not an image: it may be an RT plan or structure set.
                    let rt = args
                        .source
                        .path
                        .as_deref()
                        .filter(|p| p.is_file())
                        .and_then(medxr::info::rt_json);
                    let Some(rt) = rt else { return Err(e) };
                    println!(
                        "{}",
                        if args.json {
                            rt.to_string()
                        } else {
                            serde_json::to_string_pretty(&rt).unwrap_or_default()
                        }
                    );
                    return Ok(());
                }
            };
            for warning in &loaded.warnings {
                eprintln!("medxr: warning: {warning}");
            }
            if args.json {
                println!("{}", medxr::info::to_json(&loaded, &probes, args.show_phi)?);
            } else {
                print!("{}", medxr::info::to_text(&loaded, &probes, args.show_phi)?);
            }
            Ok(())
        }
        Some(Command::Lesson(medxr::cli::LessonCommand::Check { file })) => {
            let loaded =
                medxr::lesson::read(&file).map_err(|problems| problems.join("\nmedxr: "))?;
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
        Some(Command::Lesson(medxr::cli::LessonCommand::Run(args))) => {
            let loaded =
                medxr::lesson::read(&args.file).map_err(|problems| problems.join("\nmedxr: "))?;
            match (&args.screenshots, args.headless) {
                (Some(dir), true) => {
                    println!(
                        "{}",
                        medxr::lesson::run_headless(
                            &loaded,
                            dir,
                            args.answers.as_deref(),
                            args.size
                        )?
                    );
                    Ok(())
                }
                _ => medxr::lesson_ui::run_desktop(loaded),
            }
        }
        Some(Command::Batch(args)) => {
            println!("{}", medxr::mesh::batch(&args)?);
            Ok(())
        }
        Some(Command::Alpha(args)) => {
            println!("{}", medxr::mesh::alpha(&args)?);
            Ok(())
        }
        Some(Command::Compare(args)) => {
            println!("{}", medxr::mesh::compare(&args)?);
            Ok(())
        }
        Some(Command::Replay(args)) => {
            let recording = medxr_gestures::record::Recording::read(&args.recording)?;
            if !args.headless {
                medxr::gpu::probe_adapter()?;
                let mut app = medxr::desktop::desktop_app(
                    args.source,
                    medxr::camera::StandardView::Anterior,
                    medxr::camera::ProjectionKind::Perspective,
                    false,
                );
                app.world_mut()
                    .resource_mut::<medxr::tools_ui::DesktopTools>()
                    .pending_replay = Some(recording);
                return match app.run() {
                    bevy::app::AppExit::Success => Ok(()),
                    bevy::app::AppExit::Error(code) => {
                        Err(format!("the viewer stopped with error code {code}"))
                    }
                };
            }
            let volume = loaded_volume(&args.source)?;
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
                if let Some(dir) = &args.screenshots {
                    if let Some(path) = medxr::tools_ui::event_screenshot(
                        &volume,
                        &recording,
                        dir,
                        n,
                        event,
                        &mut points,
                    )? {
                        println!("           screenshot {}", path.display());
                    }
                }
            }
            Ok(())
        }
        Some(Command::Drr(args)) => {
            let ct = loaded_volume(&args.source)?;
            println!("{}", medxr::rt::run_drr(&args, &ct)?);
            Ok(())
        }
        Some(Command::Rt(args)) => {
            println!("{}", medxr::rt::run_rt(&args)?);
            Ok(())
        }
        Some(Command::SmoothBody(args)) => {
            let ct = loaded_volume(&args.source)?;
            println!("{}", medxr::rt::run_smooth_body(&args, &ct)?);
            Ok(())
        }
        Some(Command::Bench(BenchCommand::Drr(args))) => {
            let ct = loaded_volume(&args.source)?;
            medxr::rt::bench_drr(&args, &ct)
        }
        Some(Command::Segment(args)) => {
            let volume = loaded_volume(&args.source)?;
            println!("{}", medxr::segment::run(&args, &volume)?);
            Ok(())
        }
        Some(Command::Slice(args)) => {
            let volume = loaded_volume(&args.source)?;
            println!("{}", medxr::slice::run(&args, &volume)?);
            Ok(())
        }
        Some(Command::Convert(args)) => {
            let name = args
                .out
                .file_name()
                .map(|n| n.to_string_lossy().to_ascii_lowercase())
                .unwrap_or_default();
            if let Ok(out) = args.out.canonicalize() {
                if args
                    .input
                    .canonicalize()
                    .is_ok_and(|i| out == i || out.starts_with(&i))
                {
                    return Err(format!(
                        "{}: refusing to overwrite the input",
                        args.out.display()
                    ));
                }
            }
            let source = medxr::cli::SourceArgs {
                path: Some(args.input.clone()),
                frame: args.frame,
                series: args.series.clone(),
            };
            let volume = loaded_volume(&source)?;
            if name.ends_with(".nrrd") {
                medxr_volume::write::write_nrrd(&volume, &args.out, true)?;
            } else if name.ends_with(".nii.gz") {
                medxr_volume::write::write_nifti(&volume, &args.out, true)?;
            } else if name.ends_with(".nii") {
                medxr_volume::write::write_nifti(&volume, &args.out, false)?;
            } else {
                return Err(format!(
                    "{}: the output must end in .nrrd, .nii or .nii.gz",
                    args.out.display()
                ));
            }
            println!("wrote {}", args.out.display());
            Ok(())
        }
        Some(Command::Bench(BenchCommand::Load(args))) => {
            if args.runs == 0 {
                return Err("--runs must be at least 1".into());
            }
            let mut seconds = Vec::with_capacity(args.runs);
            for run in 0..args.runs {
                let start = std::time::Instant::now();
                let loaded = medxr::load_source(&args.source, None)?;
                let s = start.elapsed().as_secs_f64();
                let [nx, ny, nz] = loaded.volume.geometry.size;
                println!("run {run}: {s:.4} s ({nx}x{ny}x{nz})");
                seconds.push(s);
            }
            seconds.sort_by(f64::total_cmp);
            println!("load_seconds_median {:.4}", seconds[seconds.len() / 2]);
            Ok(())
        }
        Some(Command::Bench(BenchCommand::Slice(args))) => {
            let volume = loaded_volume(&args.source)?;
            let g = &volume.geometry;
            let (lo, hi) = medxr_slicing::position_range(g, medxr_slicing::Orientation::Axial);
            let planes = args.runs.max(1) * 10;
            let mut size = (0, 0);
            // Median seconds per plane, sweeping the axial plane through the volume as a drag does.
            let mut sweep = |slab_mm: f64| {
                let mut seconds = Vec::with_capacity(planes);
                for n in 0..planes {
                    let position = lo + (hi - lo) * (n as f64 + 0.5) / planes as f64;
                    let plane = medxr_slicing::SlicePlane::standard(
                        g,
                        medxr_slicing::Orientation::Axial,
                        position,
                    );
                    let pixel = medxr_slicing::native_pixel_size(g, plane.u, plane.v);
                    let start = std::time::Instant::now();
                    let image = medxr_slicing::reslice_slab(
                        &volume,
                        &plane,
                        pixel,
                        slab_mm,
                        medxr_slicing::SlabMode::Mip,
                    );
                    seconds.push(start.elapsed().as_secs_f64());
                    size = (image.width, image.height);
                }
                seconds.sort_by(f64::total_cmp);
                seconds[seconds.len() / 2]
            };
            let (plain, slab) = (sweep(0.0), sweep(SLAB_BENCH_MM));
            println!("{planes} axial planes of {}x{} pixels", size.0, size.1);
            println!("slice_seconds_median {plain:.5}");
            println!("slab_{SLAB_BENCH_MM}mm_mip_seconds_median {slab:.5}");
            Ok(())
        }
        Some(Command::Bench(BenchCommand::Render(args))) => bench_render(args),
        Some(Command::Bench(BenchCommand::Segment(source))) => {
            let volume = match source.path {
                Some(_) => loaded_volume(&source)?,
                None => medxr::segment::bench_ct(),
            };
            medxr::segment::bench(&volume)
        }
        Some(Command::Bench(BenchCommand::Mesh(args))) => {
            let volume = loaded_volume(&args.source)?;
            let mut seconds = Vec::new();
            let mut triangles = 0;
            for _ in 0..args.runs.max(1) {
                let start = std::time::Instant::now();
                triangles = medxr_mesh::isosurface(&volume, args.iso).triangles.len();
                seconds.push(start.elapsed().as_secs_f64());
            }
            seconds.sort_by(f64::total_cmp);
            println!(
                "mc_seconds_median {:.4} triangles {triangles}",
                seconds[seconds.len() / 2]
            );
            if let Some(ratio) = args.decimate {
                medxr::mesh::bench_decimate(
                    &medxr_mesh::isosurface(&volume, args.iso),
                    ratio,
                    args.runs,
                );
            }
            Ok(())
        }
        Some(Command::Mesh(args)) if args.roi.is_some() => medxr::mesh::run_roi(&args),
        Some(Command::Mesh(args)) => {
            let volume = loaded_volume(&args.source)?;
            medxr::mesh::run(&args, &volume)
        }
        Some(Command::Render(args)) => {
            let mut volume = loaded_volume(&args.source)?;
            if let Some(depth) = args.strip_skin {
                volume = medxr_radiotherapy::body::strip_skin(&volume, depth)?;
            }
            let volume = Arc::new(volume);
            let options = RenderOptions {
                height: args.height,
                log: true,
                style: args.style(),
                ..RenderOptions::slices(args.width, args.view, args.projection)
            };
            let frame = match args.backend.as_str() {
                "cpu" => medxr::headless::render_frame_cpu(volume, &options)?,
                _ => render_frame(volume, &options)?,
            };
            frame.write_png(&args.out)?;
            println!(
                "wrote {} ({}x{})",
                args.out.display(),
                frame.width,
                frame.height
            );
            Ok(())
        }
        None => {
            let runtime = if cli.xr {
                medxr::xr::probe()
                    .inspect_err(|message| eprintln!("medxr: {message}"))
                    .ok()
            } else {
                None
            };
            medxr::gpu::probe_adapter()?;
            let overlay = match &cli.overlay {
                Some(path) => Some(medxr::slice::load_overlay(path, &cli.overlay_kind)?),
                None => None,
            };
            let rt = match &cli.plan {
                Some(plan) => Some(medxr::rt::rt_scene(plan, cli.structures.as_deref())?),
                None => None,
            };
            let mut app = medxr::desktop::desktop_app(
                cli.source,
                cli.view,
                cli.projection,
                runtime.is_some(),
            );
            if let Some(path) = &runtime {
                // Without a session bevy_mod_openxr has logged its error and rendered as usual.
                let started = app
                    .world()
                    .get_resource::<bevy_mod_xr::session::XrState>()
                    .is_some_and(|s| *s != bevy_mod_xr::session::XrState::Unavailable);
                eprintln!(
                    "medxr: {}",
                    if started {
                        medxr::xr::starting_message(path)
                    } else {
                        medxr::xr::failed_runtime_message(path)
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
    }
}

/// Thickness of the MIP slab `medxr bench slice` times besides the plain plane.
const SLAB_BENCH_MM: f64 = 10.0;

/// `medxr bench render`: one app, each configuration settled and then timed.
fn bench_render(args: medxr::cli::BenchRenderArgs) -> Result<(), String> {
    use medxr::scene::VolumeStyle;
    use medxr_rendering::{GradientOperator, Mode, Preset};
    let adapter = medxr::gpu::probe_adapter()?;
    let volume = Arc::new(loaded_volume(&args.source)?);
    let [nx, ny, nz] = volume.geometry.size;
    let volume_min_spacing = volume.geometry.spacing.min_element();
    let mut options = RenderOptions::slices(
        args.size,
        args.view,
        medxr::camera::ProjectionKind::Perspective,
    );
    options.style = VolumeStyle::rendered(Mode::Mip);
    let mut renderer = medxr::headless::HeadlessRenderer::new(volume, &options)?;
    let mut fps = |style: VolumeStyle| -> Result<f64, String> {
        renderer.set_style(style);
        Ok(1.0 / renderer.time_frames(args.frames)?)
    };
    let (semi, opaque) = (Preset::CtSoftTissue, Preset::CtBoneSolid);
    if args.vtk_comparison {
        let step = 0.5 * volume_min_spacing;
        println!("step_mm {step:.4}");
        println!("fps_mip {:.4}", fps(VolumeStyle::rendered(Mode::Mip))?);
        println!(
            "fps_dvr {:.4}",
            fps(VolumeStyle {
                preset: Some(semi),
                ..VolumeStyle::rendered(Mode::Dvr)
            })?
        );
        return Ok(());
    }
    println!("adapter: {adapter}");
    println!(
        "volume: {nx}x{ny}x{nz}, image {0}x{0}, {1} frames each, {2} view",
        args.size,
        args.frames,
        args.view.name()
    );
    println!();
    println!(
        "| rendering | gradients | semi-transparent ({}) fps | opaque ({}) fps |",
        semi.name(),
        opaque.name()
    );
    println!("| --- | --- | ---: | ---: |");
    for (label, gradient, precomputed) in [
        ("pre-computed", GradientOperator::Central, true),
        (
            "4 points (intermediate)",
            GradientOperator::Intermediate,
            false,
        ),
        ("6 points (central)", GradientOperator::Central, false),
        ("27 points (Sobel)", GradientOperator::Sobel, false),
    ] {
        let style = |preset| VolumeStyle {
            preset: Some(preset),
            gradient,
            precomputed_gradients: precomputed,
            ..VolumeStyle::rendered(Mode::Dvr)
        };
        let (a, b) = (fps(style(semi))?, fps(style(opaque))?);
        println!("| ray casting, shaded | {label} | {a:.2} | {b:.2} |");
    }
    let unshaded = |preset| VolumeStyle {
        preset: Some(preset),
        shading: false,
        ..VolumeStyle::rendered(Mode::Dvr)
    };
    let (a, b) = (fps(unshaded(semi))?, fps(unshaded(opaque))?);
    println!("| ray casting, unshaded | none | {a:.2} | {b:.2} |");
    let mip = fps(VolumeStyle::rendered(Mode::Mip))?;
    println!("| MIP | none | {mip:.2} | |");
    Ok(())
}
