//! `medxr slice`: one plane through a volume, as a windowed PNG and as raw values with the plane's
//! geometry.

use crate::cli::{PlaneKind, SlabModeArg, SliceArgs};
use glam::DVec3;
use medxr_slicing::isodose::{self, IsodoseLevel};
use medxr_slicing::overlay::{OverlayKind, blend_overlay, reslice_overlay};
use medxr_slicing::{
    Orientation, SlabMode, SliceImage, SlicePlane, WindowLevel, default_window, index_position,
    native_pixel_size, reslice_slab, to_rgba8,
};
use medxr_volume::{Geometry, Modality, Rescale, Volume, Voxels};

fn parse_vector(flag: &str, text: &str) -> Result<DVec3, String> {
    crate::cli::numbers::<3>(text, flag, ',')
        .map(DVec3::from)
        .ok()
        .filter(|v| v.length() > 1e-9)
        .ok_or_else(|| format!("{flag} {text:?} is not a non-zero vector X,Y,Z"))
}

/// Image axes (column, row directions) of an oblique plane seen from the side its `normal` points
/// to, with `up` (projected into the plane) at the top.
pub fn oblique_axes(normal: DVec3, up: DVec3) -> Result<(DVec3, DVec3), String> {
    let n = normal.normalize();
    let up = up - n * up.dot(n);
    if up.length() < 1e-6 {
        return Err("--up must not be parallel to --normal".into());
    }
    let up = up.normalize();
    Ok((up.cross(n), -up))
}

/// The plane, its normal (the direction positions are measured along) and pixel size.
fn plane_of(args: &SliceArgs, g: &Geometry) -> Result<(SlicePlane, DVec3, (f64, f64)), String> {
    let (u, v, normal) = match args.plane {
        PlaneKind::Axial | PlaneKind::Coronal | PlaneKind::Sagittal => {
            let o = match args.plane {
                PlaneKind::Axial => Orientation::Axial,
                PlaneKind::Coronal => Orientation::Coronal,
                _ => Orientation::Sagittal,
            };
            let (u, v) = o.image_axes();
            (u, v, o.normal())
        }
        PlaneKind::Oblique => {
            let normal = parse_vector(
                "--normal",
                args.normal
                    .as_deref()
                    .ok_or("an oblique plane needs --normal X,Y,Z")?,
            )?;
            let up = parse_vector("--up", args.up.as_deref().unwrap_or("0,0,1"))?;
            let (u, v) = oblique_axes(normal, up)?;
            (u, v, normal.normalize())
        }
    };
    let position = match (args.position, args.index) {
        (Some(_), Some(_)) => return Err("give --position or --index, not both".into()),
        (Some(mm), None) => mm,
        (None, Some(index)) => index_position(g, normal, index).ok_or_else(|| {
            format!("--index {index}: no voxel plane of this volume has that index along the plane normal")
        })?,
        (None, None) => g.center_lps().dot(normal),
    };
    let pixel = match args.pixel_size {
        Some(mm) if mm > 0.0 && mm.is_finite() => (mm, mm),
        Some(mm) => return Err(format!("--pixel-size {mm} must be a positive number of mm")),
        None => native_pixel_size(g, u, v),
    };
    Ok((
        SlicePlane::spanning(g, u, v, normal, position),
        normal,
        pixel,
    ))
}

/// The resliced values as a one-slice float32 volume on the plane's own grid.
fn raw_volume(image: &SliceImage, normal_step: f64) -> Result<Volume, String> {
    let (u, v) = (image.plane.u, image.plane.v);
    let geometry = Geometry::new(
        [image.width, image.height, 1],
        DVec3::new(image.pixel_mm.0, image.pixel_mm.1, normal_step),
        image.pixel_center(0, 0),
        glam::DMat3::from_cols(u, v, u.cross(v)),
    )
    .map_err(String::from)?;
    Volume::new(
        geometry,
        Voxels::F32(image.values.clone()),
        Rescale::IDENTITY,
        Modality::Other,
        "resliced plane",
    )
    .map_err(String::from)
}

/// The overlay volume and how to colour it: a segmentation's own segment colours, or a dose
/// wash up to its maximum.
pub fn load_overlay(
    path: &std::path::Path,
    kind: crate::cli::OverlayKind,
) -> Result<(Volume, OverlayKind), String> {
    let options = medxr_volume::LoadOptions::default();
    if kind == crate::cli::OverlayKind::Dose {
        let volume = medxr_volume::open(path, &options).map_err(String::from)?;
        let max_gy = volume.stats().max;
        if !(max_gy > 0.0) {
            return Err(format!(
                "{}: the dose overlay has no positive dose",
                path.display()
            ));
        }
        return Ok((volume, OverlayKind::Dose { max_gy }));
    }
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_lowercase())
        .unwrap_or_default();
    if name.ends_with(".seg.nrrd") {
        let mut segmentation = medxr_volume::nrrd::read_segmentation(path).map_err(String::from)?;
        if segmentation.layers.is_empty() {
            return Err(format!(
                "{}: the segmentation has no label layer",
                path.display()
            ));
        }
        let colors = segmentation
            .segments
            .iter()
            .filter(|s| s.layer == 0)
            .map(|s| (s.label_value, s.color))
            .collect();
        return Ok((
            segmentation.layers.swap_remove(0),
            OverlayKind::Labels {
                colors,
                opacity: Vec::new(),
            },
        ));
    }
    let volume = medxr_volume::open(path, &options).map_err(String::from)?;
    Ok((
        volume,
        OverlayKind::Labels {
            colors: Vec::new(),
            opacity: Vec::new(),
        },
    ))
}

/// The prescription isodose percentages refer to: given, or the plan's target prescription.
pub fn prescription_gy(
    given: Option<f64>,
    plan: Option<&std::path::Path>,
) -> Result<Option<f64>, String> {
    if let Some(gy) = given {
        return if gy > 0.0 && gy.is_finite() {
            Ok(Some(gy))
        } else {
            Err(format!("--prescription {gy} must be a positive dose in Gy"))
        };
    }
    let Some(path) = plan else { return Ok(None) };
    let plan = medxr_volume::rt::read_plan(path).map_err(String::from)?;
    plan.prescription_gy.map(Some).ok_or_else(|| {
        format!(
            "{}: the plan names no target prescription dose",
            path.display()
        )
    })
}

pub fn run(args: &SliceArgs, volume: &Volume) -> Result<String, String> {
    if args.slab.is_some_and(|s| !(s >= 0.0 && s.is_finite())) {
        return Err("--slab must be a thickness in mm".into());
    }
    let (plane, _normal, pixel) = plane_of(args, &volume.geometry)?;
    let cells = (plane.width_mm / pixel.0) * (plane.height_mm / pixel.1);
    if !(cells <= 64.0e6) {
        return Err(format!(
            "the plane would be {cells:.0} pixels: choose a larger --pixel-size"
        ));
    }
    let slab = args.slab.unwrap_or(0.0);
    let mode = match args.slab_mode {
        SlabModeArg::Mip => SlabMode::Mip,
        SlabModeArg::Minip => SlabMode::Minip,
        SlabModeArg::Average => SlabMode::Average,
    };
    let image = reslice_slab(volume, &plane, pixel, slab, mode);
    let window = match (args.window, args.level) {
        (Some(width), Some(level)) if width > 0.0 => WindowLevel { width, level },
        (None, None) => default_window(volume),
        _ => return Err("give --window (positive) and --level together".into()),
    };
    // The PNG has square pixels of the finer size, so anatomy keeps its proportions.
    let square = pixel.0.min(pixel.1);
    let shown = if pixel.0 == pixel.1 {
        image.clone()
    } else {
        reslice_slab(volume, &plane, (square, square), slab, mode)
    };
    let mut rgba = to_rgba8(&shown, window, volume.inverted_display);
    if let Some(path) = &args.overlay {
        if !(0.0..=1.0).contains(&args.overlay_opacity) {
            return Err(format!(
                "--overlay-opacity {} must be between 0 and 1",
                args.overlay_opacity
            ));
        }
        let (overlay, kind) = load_overlay(path, args.overlay_kind)?;
        let values = reslice_overlay(&overlay, &kind, &shown);
        blend_overlay(&mut rgba, &values, &kind, args.overlay_opacity);
        if !args.isodose.is_empty() {
            if !matches!(kind, OverlayKind::Dose { .. }) {
                return Err("--isodose needs a dose overlay (--overlay-kind dose)".into());
            }
            let prescription = prescription_gy(args.prescription, args.plan.as_deref())?;
            let levels = args
                .isodose
                .iter()
                .map(|t| IsodoseLevel::parse(t).and_then(|l| l.gy(prescription)))
                .collect::<Result<Vec<f64>, _>>()?;
            isodose::draw_levels(&mut rgba, &values, &kind, &levels);
        }
    } else if !args.isodose.is_empty() {
        return Err("--isodose needs a dose overlay (--overlay RTDOSE --overlay-kind dose)".into());
    }
    crate::write_rgba_png(&args.out, shown.width as u32, shown.height as u32, &rgba)?;
    let mut report = format!(
        "wrote {} ({}x{}, {square} mm pixels)",
        args.out.display(),
        shown.width,
        shown.height
    );
    if let Some(raw) = &args.out_raw {
        let step = if slab > 0.0 {
            slab
        } else {
            volume.geometry.spacing.min_element()
        };
        medxr_volume::write::write_nrrd(&raw_volume(&image, step)?, raw, true)?;
        report.push_str(&format!(
            "\nwrote {} ({}x{} float32, {} x {} mm pixels)",
            raw.display(),
            image.width,
            image.height,
            pixel.0,
            pixel.1
        ));
    }
    Ok(report)
}
