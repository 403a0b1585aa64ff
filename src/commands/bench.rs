//! `medxr bench ...`: each benchmark times work in this process and prints `name_unit value`
//! lines that scripts in `bench/` read. Targets are met here, never in timed tests.

use crate::cli::{
    BenchCommand, BenchDrrArgs, BenchLoadArgs, BenchMeshArgs, BenchRenderArgs, BenchStereoArgs,
    ImageSize, SourceArgs,
};
use crate::headless::{HeadlessRenderer, RenderOptions};
use crate::scene::VolumeStyle;
use crate::scene::camera::{ProjectionKind, StandardView};
use medxr_mesh::Mesh;
use medxr_rendering::{GradientOperator, Mode, Preset};
use medxr_volume::Volume;
use std::sync::Arc;
use std::time::Instant;

/// Thickness of the MIP slab `medxr bench slice` times besides the plain plane.
const SLAB_BENCH_MM: f64 = 10.0;

/// A 90 Hz headset's frame: what one stereo frame must fit in.
const FRAME_BUDGET_90HZ_SECONDS: f64 = 1.0 / 90.0;

/// The median of `runs` (at least one) timed calls of `work`, and the last call's result.
pub fn median_seconds<T>(runs: usize, mut work: impl FnMut() -> T) -> (f64, T) {
    let mut seconds = Vec::with_capacity(runs.max(1));
    let mut last = None;
    for _ in 0..runs.max(1) {
        let start = Instant::now();
        last = Some(std::hint::black_box(work()));
        seconds.push(start.elapsed().as_secs_f64());
    }
    seconds.sort_by(f64::total_cmp);
    (seconds[seconds.len() / 2], last.expect("at least one run"))
}

pub fn run(command: BenchCommand) -> Result<(), String> {
    match command {
        BenchCommand::Load(args) => load(&args),
        BenchCommand::Slice(args) => slice(&crate::load_volume(&args.source)?, args.runs),
        BenchCommand::Segment(source) => super::segment::bench(&match source.path {
            Some(_) => crate::load_volume(&source)?,
            None => super::segment::bench_ct(),
        }),
        BenchCommand::Render(args) => render(&args),
        BenchCommand::Stereo(args) => stereo(&args),
        BenchCommand::Mesh(args) => mesh(&args, &crate::load_volume(&args.source)?),
        BenchCommand::Drr(args) => drr(&args, &crate::load_volume(&args.source)?),
        BenchCommand::Browse(args) => browse(&args),
    }
}

fn load(args: &BenchLoadArgs) -> Result<(), String> {
    if args.runs == 0 {
        return Err("--runs must be at least 1".into());
    }
    let mut run = 0;
    let mut voxel_bytes = 0;
    let (median, last) = median_seconds(args.runs, || -> Result<(), String> {
        let start = Instant::now();
        let loaded = crate::load_source(&(&args.source).into(), None)?;
        let [nx, ny, nz] = loaded.volume.geometry.size;
        voxel_bytes = loaded.volume.voxels.as_bytes().len();
        println!(
            "run {run}: {:.4} s ({nx}x{ny}x{nz})",
            start.elapsed().as_secs_f64()
        );
        run += 1;
        Ok(())
    });
    // Every run loads the same source: the last one's failure is theirs.
    last?;
    // One volume is held at a time, so the process's peak is one load's.
    match peak_resident_bytes() {
        Some(peak) => println!(
            "load_seconds_median {median:.4} peak_rss_mb {:.1} voxel_mb {:.1}",
            peak as f64 / 1e6,
            voxel_bytes as f64 / 1e6
        ),
        None => println!("load_seconds_median {median:.4}"),
    }
    Ok(())
}

/// The process's peak resident memory (Linux's VmHWM); `None` where it is not reported.
fn peak_resident_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// Median seconds per plane, sweeping the axial plane through the volume as a drag does.
fn slice(volume: &Volume, runs: usize) -> Result<(), String> {
    use medxr_slicing::{Orientation, SlabMode, SlicePlane};
    let g = &volume.geometry;
    let (lo, hi) = medxr_slicing::position_range(g, Orientation::Axial);
    let planes = runs.max(1) * 10;
    let mut n = 0;
    let mut sweep = |slab_mm: f64| {
        median_seconds(planes, || {
            let position = lo + (hi - lo) * ((n % planes) as f64 + 0.5) / planes as f64;
            n += 1;
            let plane = SlicePlane::standard(g, Orientation::Axial, position);
            let pixel = medxr_slicing::native_pixel_size(g, plane.u, plane.v);
            let image = medxr_slicing::reslice_slab(volume, &plane, pixel, slab_mm, SlabMode::Mip);
            (image.width, image.height)
        })
    };
    let (plain, (width, height)) = sweep(0.0);
    let (slab, _) = sweep(SLAB_BENCH_MM);
    println!("{planes} axial planes of {width}x{height} pixels");
    println!("slice_seconds_median {plain:.5}");
    println!("slab_{SLAB_BENCH_MM}mm_mip_seconds_median {slab:.5}");
    Ok(())
}

fn mesh(args: &BenchMeshArgs, volume: &Volume) -> Result<(), String> {
    let (median, surface) = median_seconds(args.runs, || medxr_mesh::isosurface(volume, args.iso));
    println!(
        "mc_seconds_median {median:.4} triangles {}",
        surface.triangles.len()
    );
    if let Some(ratio) = args.decimate {
        decimate(&surface, ratio, args.runs);
    }
    Ok(())
}

/// Median decimation time and the result's distance to the full surface.
fn decimate(mesh: &Mesh, ratio: f64, runs: usize) {
    let target = (mesh.triangles.len() as f64 * ratio).round() as usize;
    let (median, small) = median_seconds(runs, || medxr_mesh::decimate::decimate(mesh, target));
    let d = medxr_mesh::metrics::surface_distances(&small, mesh);
    let topology = medxr_mesh::measure::topology(&small);
    println!(
        "decimate_seconds_median {median:.4} triangles_in {} triangles_out {} hausdorff_mm {:.3} mean_mm {:.4} boundary_edges {} non_manifold_edges {}",
        mesh.triangles.len(),
        small.triangles.len(),
        d.hausdorff,
        d.mean,
        topology.boundary_edges,
        topology.non_manifold_edges
    );
}

fn drr(args: &BenchDrrArgs, ct: &Volume) -> Result<(), String> {
    use medxr_radiotherapy::beam::BeamPose;
    use medxr_radiotherapy::drr::{Attenuation, Detector, Integrator, MuVolume, optical_length};
    let mu = MuVolume::new(ct, &Attenuation::default(), None)?;
    let frame = BeamPose::head_first_supine(0.0, 0.0, 0.0, ct.geometry.center_lps()).frame();
    let detector = Detector {
        sid: 1500.0,
        size_mm: [400.0, 400.0],
        pixels: [args.pixels, args.pixels],
    };
    println!(
        "DRR {0}x{0} px, SAD 1000, SID 1500, detector 400x400 mm, gantry 0, isocentre at the volume centre, {1} threads",
        args.pixels,
        rayon::current_num_threads()
    );
    for (name, integrator) in [("cpu", Integrator::Sampled), ("siddon", Integrator::Siddon)] {
        let (median, image) = median_seconds(args.runs, || {
            optical_length(&mu, &frame, &detector, integrator)
        });
        image?;
        println!("drr_{name}_seconds_median {median:.4}");
    }
    if args.gpu {
        let mut gpu = crate::headless::drr::GpuDrr::new(
            &mu,
            &detector,
            medxr_rendering::DrrShading::default(),
            false,
        )?;
        gpu.set_beam(&frame, &detector);
        println!("gpu_adapter {}", crate::gpu::probe_adapter()?);
        println!("drr_gpu_seconds {:.4}", gpu.time_frames(10)?);
    }
    Ok(())
}

/// The adapter, the volume of `source` and a headless renderer of it at `size` from `view`
/// (perspective), starting on MIP.
fn timed_renderer(
    source: &SourceArgs,
    size: ImageSize,
    view: StandardView,
) -> Result<(String, Arc<Volume>, HeadlessRenderer), String> {
    let adapter = crate::gpu::probe_adapter()?;
    let volume = Arc::new(crate::load_volume(source)?);
    let options = RenderOptions {
        height: size.height,
        style: VolumeStyle::rendered(Mode::Mip),
        ..RenderOptions::slices(size.width, view, ProjectionKind::Perspective)
    };
    let renderer = HeadlessRenderer::new(volume.clone(), &options)?;
    Ok((adapter, volume, renderer))
}

fn render(args: &BenchRenderArgs) -> Result<(), String> {
    let (adapter, volume, mut renderer) = timed_renderer(&args.source, args.size, args.view)?;
    let [nx, ny, nz] = volume.geometry.size;
    let volume_min_spacing = volume.geometry.spacing.min_element();
    let mut fps = |style: VolumeStyle| -> Result<f64, String> {
        renderer.set_style(style);
        Ok(1.0 / renderer.time_frames(args.frames)?)
    };
    let (semi, opaque) = (Preset::CtSoftTissue, Preset::CtBoneSolid);
    if args.vtk_comparison {
        let step = 0.5 * volume_min_spacing;
        println!("step_mm {step:.4}");
        println!("fps_mip {:.4}", fps(VolumeStyle::rendered(Mode::Mip))?);
        println!("fps_dvr {:.4}", fps(shaded(semi))?);
        return Ok(());
    }
    println!("adapter: {adapter}");
    println!(
        "volume: {nx}x{ny}x{nz}, image {}, {} frames each, {} view",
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
            gradient,
            precomputed_gradients: precomputed,
            ..shaded(preset)
        };
        let (a, b) = (fps(style(semi))?, fps(style(opaque))?);
        println!("| ray casting, shaded | {label} | {a:.2} | {b:.2} |");
    }
    let unshaded = |preset| VolumeStyle {
        shading: false,
        ..shaded(preset)
    };
    let (a, b) = (fps(unshaded(semi))?, fps(unshaded(opaque))?);
    println!("| ray casting, unshaded | none | {a:.2} | {b:.2} |");
    let mip = fps(VolumeStyle::rendered(Mode::Mip))?;
    println!("| MIP | none | {mip:.2} | |");
    Ok(())
}

/// Shaded direct volume rendering under `preset` (central differences on the fly).
fn shaded(preset: Preset) -> VolumeStyle {
    VolumeStyle {
        preset: Some(preset),
        ..VolumeStyle::rendered(Mode::Dvr)
    }
}

/// Both eyes of a headset rendered by the same frames, as the XR session does: the time of one
/// stereo frame and per eye, against a 90 Hz frame.
fn stereo(args: &BenchStereoArgs) -> Result<(), String> {
    let (adapter, volume, mut renderer) =
        timed_renderer(&args.source, args.size, StandardView::Anterior)?;
    let [nx, ny, nz] = volume.geometry.size;
    renderer.add_right_eye(args.ipd_mm / 1000.0)?;
    println!("adapter: {adapter}");
    println!(
        "volume: {nx}x{ny}x{nz}, two eyes of {} ({} mm apart), {} frames each",
        args.size, args.ipd_mm, args.frames
    );
    println!("budget_90hz_seconds {FRAME_BUDGET_90HZ_SECONDS:.4}");
    for (name, style) in [
        ("mip", VolumeStyle::rendered(Mode::Mip)),
        ("dvr_shaded", shaded(Preset::CtSoftTissue)),
        ("iso", VolumeStyle::rendered(Mode::Iso)),
    ] {
        renderer.set_style(style);
        let frame = renderer.time_frames(args.frames)?;
        println!(
            "stereo_{name}_frame_seconds {frame:.4} per_eye_seconds {:.4} fits_90hz {}",
            frame / 2.0,
            frame <= FRAME_BUDGET_90HZ_SECONDS
        );
    }
    Ok(())
}

/// The DICOM browser's listing of a folder, timed as the viewer runs it.
fn browse(args: &crate::cli::BenchBrowseArgs) -> Result<(), String> {
    let (seconds, rows) =
        median_seconds(args.runs, || crate::desktop::browser::browse(&args.folder));
    let rows = rows?;
    let images: usize = rows.iter().map(|r| r.images).sum();
    println!(
        "browse_seconds_median {seconds:.4} series {} images {images}",
        rows.len()
    );
    Ok(())
}
