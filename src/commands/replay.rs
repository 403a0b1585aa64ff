//! `medxr replay`: a rehearsal recording replayed in the viewer, or headless with each event
//! printed (and optionally a screenshot per pick and result).

use crate::cli::ReplayArgs;
use glam::DVec3;
use medxr_gestures::record::Recording;
use medxr_gestures::tools::{Handle, ToolEvent};
use medxr_rehearsal::implant::{Pose, contacts, model_centre, placed};
use medxr_rehearsal::resect::{Blade, BladePose, StrokeReport};
use medxr_rehearsal::trajectory::Trajectory;

pub fn run(args: ReplayArgs) -> Result<(), String> {
    let folder = args.recording.parent().unwrap_or(std::path::Path::new("."));
    let recording =
        medxr_gestures::record::Recording::read(&args.recording)?.with_files_from(folder);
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
    let structures =
        super::plan_path::structures_for(&args.source, args.structures.as_deref(), || {
            Ok(volume.geometry.clone())
        })?;
    let mut rehearsing = Rehearsing::new(&recording, &volume.geometry, structures)?;
    let handles = rehearsing.handles();
    let mut events = Vec::new();
    let mut failed = None;
    recording.replay_with(Some(&volume), handles, |time, frame_events| {
        for event in frame_events {
            let results = rehearsing.on_event(event).unwrap_or_else(|e| {
                failed.get_or_insert(e);
                Vec::new()
            });
            events.push((time, event.clone(), results));
        }
        rehearsing.moved_handles()
    });
    if let Some(e) = failed {
        return Err(e);
    }
    let volume = std::sync::Arc::new(volume);
    let mut points = Vec::new();
    for (n, (time, event, results)) in events.iter().enumerate() {
        println!("{time:7.3} s  {event}");
        for line in results {
            println!("           {line}");
        }
        if let Some(dir) = &args.screenshots
            && let Some(path) = event_screenshot(&volume, &recording, dir, n, event, &mut points)?
        {
            println!("           screenshot {}", path.display());
        }
    }
    Ok(())
}

/// The id of a rehearsal's implant among the replay's handles.
const IMPLANT_HANDLE: usize = 0;

/// What a rehearsal recording does as it replays: the paths planned, the burr's strokes and the
/// implant moved, each measured against the structures when there are some.
struct Rehearsing {
    structures: Option<medxr_segmentation::LabelMap>,
    surfaces: std::sync::OnceLock<Vec<(String, u8, medxr_mesh::Mesh)>>,
    path_diameter_mm: f64,
    margin_mm: f64,
    burr_diameter_mm: f64,
    protected: Option<Vec<bool>>,
    cut: medxr_rehearsal::resect::Resection,
    stroke: Vec<DVec3>,
    blade: Blade,
    blade_poses: Vec<BladePose>,
    paths: usize,
    implant: Option<Implant>,
}

/// A rehearsal's implant: its model, its pose, and while a hand holds it, its pose and the
/// hand's point when the hand took hold.
struct Implant {
    name: String,
    model: medxr_mesh::Mesh,
    /// The model's box centre (model mm), where a hand takes hold of it.
    centre: DVec3,
    pose: Pose,
    held: Option<(Pose, DVec3)>,
}

/// A path's diameter and margin, and a burr's diameter, where a recording gives none (mm): an
/// 18 G biopsy needle, the planning margin the issue names, a 5 mm burr.
const DEFAULT_PATH_DIAMETER_MM: f64 = 1.2;
const DEFAULT_MARGIN_MM: f64 = 5.0;
const DEFAULT_BURR_DIAMETER_MM: f64 = 5.0;

impl Rehearsing {
    fn new(
        recording: &Recording,
        geometry: &medxr_volume::Geometry,
        structures: Option<medxr_segmentation::LabelMap>,
    ) -> Result<Self, String> {
        let setup = recording.rehearsal.clone().unwrap_or_default();
        let protected = match (&structures, setup.protect.is_empty()) {
            (_, true) => None,
            (None, false) => {
                return Err("the recording protects structures: give --structures LABELS".into());
            }
            (Some(map), false) => Some(
                medxr_rehearsal::structures::protected_mask(map, &setup.protect)
                    .map_err(|e| format!("the recording protects {e}"))?,
            ),
        };
        let implant = match &setup.implant {
            Some(recorded) => {
                let file = std::path::PathBuf::from(&recorded.model);
                let model = medxr_mesh::readers::read(&file)?;
                Some(Implant {
                    centre: model_centre(&model),
                    name: file
                        .file_name()
                        .map_or(String::new(), |n| n.to_string_lossy().into_owned()),
                    model,
                    pose: Pose {
                        rotation: recorded.rotation.normalize(),
                        translation: recorded.translation,
                    },
                    held: None,
                })
            }
            None => None,
        };
        let positive = |value: Option<f64>, default: f64, what: &str| match value {
            None => Ok(default),
            Some(v) if v.is_finite() && v > 0.0 => Ok(v),
            Some(v) => Err(format!("the recording's {what} {v} mm must be positive")),
        };
        Ok(Self {
            structures,
            surfaces: std::sync::OnceLock::new(),
            path_diameter_mm: positive(
                setup.path_diameter_mm,
                DEFAULT_PATH_DIAMETER_MM,
                "path diameter",
            )?,
            margin_mm: positive(setup.margin_mm, DEFAULT_MARGIN_MM, "margin")?,
            burr_diameter_mm: positive(
                setup.burr_diameter_mm,
                DEFAULT_BURR_DIAMETER_MM,
                "burr diameter",
            )?,
            protected,
            cut: medxr_rehearsal::resect::Resection::new(geometry),
            stroke: Vec::new(),
            blade: match setup.blade_mm {
                None => Blade::DEFAULT,
                Some([depth_mm, width_mm, thickness_mm]) => Blade {
                    depth_mm: positive(Some(depth_mm), 0.0, "blade depth")?,
                    width_mm: positive(Some(width_mm), 0.0, "blade width")?,
                    thickness_mm: positive(Some(thickness_mm), 0.0, "blade thickness")?,
                },
            },
            blade_poses: Vec::new(),
            paths: 0,
            implant,
        })
    }

    fn removed_per_structure(&self) -> Option<Vec<(String, f64)>> {
        self.structures
            .as_ref()
            .map(|map| medxr_rehearsal::structures::removed_per_structure(&self.cut, map))
    }

    /// A stroke's lines: what removed it, the volume removed, contact with protected
    /// structures, and what each structure lost since `before`.
    fn stroke_lines(
        &self,
        what: String,
        report: &StrokeReport,
        before: Option<Vec<(String, f64)>>,
    ) -> Vec<String> {
        let mut lines = vec![format!(
            "{what}: {:.3} ml removed, {:.3} ml in all{}",
            report.removed_ml,
            self.cut.removed_ml(),
            if report.protected_contact > 0 {
                format!(
                    "; touched protected structures at {} voxels, which stay",
                    report.protected_contact
                )
            } else {
                String::new()
            }
        )];
        if let (Some(after), Some(before)) = (self.removed_per_structure(), before) {
            for (name, ml) in after {
                let was = before
                    .iter()
                    .find(|(n, _)| *n == name)
                    .map_or(0.0, |(_, ml)| *ml);
                if ml > was {
                    lines.push(format!("  {name}: {:.3} ml ({ml:.3} ml in all)", ml - was));
                }
            }
        }
        lines
    }

    /// Where a hand can take hold of the implant: the centre of its model's box, placed.
    fn handles(&self) -> Vec<Handle> {
        self.implant
            .iter()
            .map(|i| Handle {
                id: IMPLANT_HANDLE,
                lps: i.pose.apply(i.centre),
            })
            .collect()
    }

    /// The handles again once the implant has been let go somewhere new.
    fn moved_handles(&self) -> Option<Vec<Handle>> {
        self.implant
            .as_ref()
            .is_some_and(|i| i.held.is_none())
            .then(|| self.handles())
    }

    fn surfaces(&self, map: &medxr_segmentation::LabelMap) -> &[(String, u8, medxr_mesh::Mesh)] {
        self.surfaces
            .get_or_init(|| medxr_rehearsal::structures::surfaces(map))
    }

    /// The results of one tool event, as lines.
    fn on_event(&mut self, event: &ToolEvent) -> Result<Vec<String>, String> {
        Ok(match event {
            ToolEvent::PathPlanned { entry, target } => {
                self.paths += 1;
                let path = Trajectory::new(
                    format!("path {}", self.paths),
                    *entry,
                    *target,
                    self.path_diameter_mm,
                )
                .map_err(|e| format!("path {}: {e}", self.paths))?;
                let found = self.structures.as_ref().map_or_else(Vec::new, |map| {
                    medxr_rehearsal::structures::clearances(&path, map, self.margin_mm)
                });
                super::plan_path::text_report(
                    &path,
                    &found,
                    self.margin_mm,
                    self.structures.is_some(),
                )
                .lines()
                .map(str::to_string)
                .collect()
            }
            ToolEvent::Burred { lps, .. } => {
                self.stroke.push(*lps);
                Vec::new()
            }
            ToolEvent::BurrLifted { .. } if !self.stroke.is_empty() => {
                let points = std::mem::take(&mut self.stroke);
                let before = self.removed_per_structure();
                let report = self
                    .cut
                    .stroke(
                        &points,
                        self.burr_diameter_mm / 2.0,
                        self.protected.as_deref(),
                    )
                    .map_err(|e| format!("burr stroke: {e}"))?;
                self.stroke_lines(
                    format!(
                        "stroke of {} dabs with a {:.1} mm burr",
                        points.len(),
                        self.burr_diameter_mm
                    ),
                    &report,
                    before,
                )
            }
            ToolEvent::Bladed {
                tip, along, across, ..
            } => {
                self.blade_poses.push(BladePose {
                    tip: *tip,
                    along: *along,
                    across: *across,
                });
                Vec::new()
            }
            ToolEvent::BladeLifted { .. } if !self.blade_poses.is_empty() => {
                let poses = std::mem::take(&mut self.blade_poses);
                let before = self.removed_per_structure();
                let mut removed = StrokeReport {
                    removed_voxels: 0,
                    removed_ml: 0.0,
                    protected_contact: 0,
                    changed: None,
                };
                let steps = std::iter::once((poses[0], poses[0]))
                    .chain(poses.windows(2).map(|w| (w[0], w[1])));
                for (n, (from, to)) in steps.enumerate() {
                    let report = self
                        .cut
                        .cut(&from, &to, &self.blade, self.protected.as_deref(), n > 0)
                        .map_err(|e| format!("blade cut: {e}"))?;
                    removed.removed_ml += report.removed_ml;
                    removed.protected_contact += report.protected_contact;
                }
                let b = &self.blade;
                self.stroke_lines(
                    format!(
                        "cut of {} blade poses with a {:.2} x {:.2} x {:.2} mm blade",
                        poses.len(),
                        b.depth_mm,
                        b.width_mm,
                        b.thickness_mm
                    ),
                    &removed,
                    before,
                )
            }
            ToolEvent::HandleGrabbed { id: IMPLANT_HANDLE } => {
                if let Some(implant) = &mut self.implant {
                    let at = implant.pose.apply(implant.centre);
                    implant.held = Some((implant.pose, at));
                }
                Vec::new()
            }
            ToolEvent::HandleMoved {
                id: IMPLANT_HANDLE,
                lps,
                turn,
                ..
            } => {
                if let Some(implant) = &mut self.implant
                    && let Some((start, held_at)) = implant.held
                {
                    implant.pose = start.carried(held_at, *lps, *turn);
                }
                Vec::new()
            }
            ToolEvent::HandleReleased { id: IMPLANT_HANDLE } => {
                let Some(implant) = &mut self.implant else {
                    return Ok(Vec::new());
                };
                implant.held = None;
                let mut lines = vec![format!(
                    "implant {:?} placed: pose (model mm to LPS mm)",
                    implant.name
                )];
                lines.extend(super::implant::matrix_lines(&implant.pose));
                if let Some(map) = &self.structures {
                    let placed = placed(&implant.model, &implant.pose);
                    let found = contacts(&placed, self.surfaces(map), map.labels(), &map.geometry);
                    lines.push("distance to each structure (! intersects):".into());
                    lines.extend(super::implant::contact_lines(&found));
                }
                lines
            }
            _ => Vec::new(),
        })
    }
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
