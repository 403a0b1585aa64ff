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
        BenchCommand::Resect(args) => resect(&args),
        BenchCommand::Classroom(args) => super::classroom::bench(&args),
    }
}

/// Median of `seconds` (not empty).
fn median(mut seconds: Vec<f64>) -> f64 {
    seconds.sort_by(f64::total_cmp);
    seconds[seconds.len() / 2]
}

fn resect(args: &crate::cli::BenchResectArgs) -> Result<(), String> {
    use glam::DVec3;
    use medxr_rehearsal::resect::Resection;
    if !(args.burr.is_finite() && args.burr > 0.0) || args.dabs == 0 {
        return Err("--burr must be a positive size in mm and --dabs at least 1".into());
    }
    let size = [512, 512, 300];
    let ct = medxr_volume::phantom::sampled(size, DVec3::new(0.7, 0.7, 1.0));
    let medxr_volume::Voxels::I16(stored) = &ct.voxels else {
        return Err("the phantom is stored as 16-bit integers".into());
    };
    let empty = stored.iter().copied().min().unwrap_or(i16::MIN);
    println!(
        "volume {}x{}x{} ({})",
        size[0], size[1], size[2], ct.description
    );
    let upload = if args.cpu_only {
        None
    } else {
        Some(TextureUpload::new(size)?)
    };
    if let Some(u) = &upload {
        println!("adapter {}", u.adapter);
    }
    let mut cut = Resection::new(&ct.geometry);
    let radius = args.burr / 2.0;
    // From the anterior skin over the right lung back through the chest wall and the lung to
    // the tumour: fat, muscle, rib, lung and tumour, new tissue at every dab.
    let start = DVec3::new(-80.0, -100.0, 30.0);
    let (mut cpu, mut gpu, mut voxels) = (Vec::new(), Vec::new(), Vec::new());
    for n in 0..args.dabs {
        let at = start + DVec3::Y * n as f64;
        let began = Instant::now();
        let report = cut
            .stroke(&[at], radius, None)
            .map_err(|e| format!("dab {n}: {e}"))?;
        let texels = report
            .changed
            .as_ref()
            .map(|within| (within.clone(), cut.masked(stored, within, empty)));
        cpu.push(began.elapsed().as_secs_f64());
        voxels.push(report.removed_voxels as f64);
        if let (Some(u), Some((within, texels))) = (&upload, &texels) {
            let began = Instant::now();
            u.write(within, texels);
            gpu.push(began.elapsed().as_secs_f64());
        } else if upload.is_some() {
            gpu.push(0.0);
        }
    }
    let cpu_median = median(cpu.clone());
    println!("resect_cpu_seconds_median {cpu_median:.6}");
    println!("removed_voxels_per_dab_median {:.0}", median(voxels));
    let dab = if upload.is_some() {
        let upload_median = median(gpu.clone());
        println!("resect_upload_seconds_median {upload_median:.6}");
        median(cpu.iter().zip(&gpu).map(|(c, g)| c + g).collect())
    } else {
        cpu_median
    };
    println!(
        "resect_dab_seconds_median {dab:.6} fits_90hz {}",
        dab < FRAME_BUDGET_90HZ_SECONDS
    );
    Ok(())
}

/// A 16-bit 3D texture of a volume's size on the present adapter, written a box at a time as
/// the viewer's volume texture is after an edit.
struct TextureUpload {
    adapter: String,
    device: wgpu::Device,
    queue: wgpu::Queue,
    texture: wgpu::Texture,
}

impl TextureUpload {
    fn new([nx, ny, nz]: [usize; 3]) -> Result<Self, String> {
        let adapter_name = crate::gpu::probe_adapter()?;
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
            backends: crate::gpu::backends(),
            ..wgpu::InstanceDescriptor::new_without_display_handle_from_env()
        });
        let adapter = bevy::tasks::block_on(
            instance.request_adapter(&wgpu::RequestAdapterOptions::default()),
        )
        .map_err(|e| format!("no adapter: {e}"))?;
        let (device, queue) =
            bevy::tasks::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
                required_limits: adapter.limits(),
                ..Default::default()
            }))
            .map_err(|e| format!("no device on {adapter_name}: {e}"))?;
        let texture = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("bench resect volume"),
            size: wgpu::Extent3d {
                width: nx as u32,
                height: ny as u32,
                depth_or_array_layers: nz as u32,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D3,
            // The viewer's format for 16-bit CT where normalised textures are missing: same bytes.
            format: wgpu::TextureFormat::R16Sint,
            usage: wgpu::TextureUsages::COPY_DST | wgpu::TextureUsages::TEXTURE_BINDING,
            view_formats: &[],
        });
        Ok(Self {
            adapter: adapter_name,
            device,
            queue,
            texture,
        })
    }

    /// Write `texels` (i fastest) into the box `within` and wait until the GPU has them.
    fn write(&self, within: &medxr_rehearsal::resect::IndexBox, texels: &[i16]) {
        let count = |a: usize| within[a].clone().count() as u32;
        let bytes: Vec<u8> = texels.iter().flat_map(|v| v.to_le_bytes()).collect();
        self.queue.write_texture(
            wgpu::TexelCopyTextureInfo {
                texture: &self.texture,
                mip_level: 0,
                origin: wgpu::Origin3d {
                    x: *within[0].start() as u32,
                    y: *within[1].start() as u32,
                    z: *within[2].start() as u32,
                },
                aspect: wgpu::TextureAspect::All,
            },
            &bytes,
            wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(count(0) * 2),
                rows_per_image: Some(count(1)),
            },
            wgpu::Extent3d {
                width: count(0),
                height: count(1),
                depth_or_array_layers: count(2),
            },
        );
        self.queue.submit([]);
        let _ = self.device.poll(wgpu::PollType::wait_indefinitely());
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
