//! Lessons in the app: reading and checking a lesson against its dataset, putting a step's state
//! into the scene (and taking the scene's state into a step, for authors), the annotations and
//! camera transitions, and `medxr lesson run --headless`.

use crate::scene::VolumeStyle;
use crate::scene::camera::{OrbitCamera, ProjectionKind, StandardView};
use bevy::prelude::*;
use glam::DVec3;
use medxr_lessons::format::{
    Annotation, Camera as StepCamera, Crop, Slices, StructureStyle, Vocabulary,
};
use medxr_lessons::format::{Dataset, FORMAT};
use medxr_lessons::{Answer, Lesson, Player, Step};
use medxr_rendering::{Mode, Preset};
use medxr_segmentation::LabelMap;
use medxr_segmentation::plugin::SegmentEditor;
use medxr_slicing::plugin::{SliceView, SliceWindow};
use medxr_slicing::{Orientation, WindowLevel};
use medxr_volume::{Volume, bevy_to_lps, lps_to_bevy};
use std::path::{Path, PathBuf};

/// A lesson file read and checked, with what it needs.
pub struct LoadedLesson {
    pub path: PathBuf,
    pub lesson: Lesson,
}

const MODE_NAMES: [&str; 6] = ["slices", "dvr", "mip", "minip", "average", "iso"];

fn vocabulary_lists() -> (Vec<&'static str>, Vec<&'static str>, Vec<&'static str>) {
    let presets = Preset::ALL.iter().map(|p| p.name()).collect();
    let windows = WindowLevel::PRESETS.iter().map(|(n, _)| *n).collect();
    let views = StandardView::ALL.iter().map(|v| v.name()).collect();
    (presets, windows, views)
}

/// Read `path`, parse and validate it (names, answers, the dataset and its structures). Every
/// problem is one line: the file, the line and field, what is wrong.
pub fn read(path: &Path) -> Result<LoadedLesson, Vec<String>> {
    let at = |e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
    let source =
        std::fs::read_to_string(path).map_err(|e| vec![at(&format!("cannot read: {e}"))])?;
    let lesson = medxr_lessons::parse(&source).map_err(|e| vec![at(&e)])?;
    let dir = path.parent().unwrap_or(Path::new("."));
    let mut problems = Vec::new();
    let line_of = |key: &str| {
        medxr_lessons::format::key_line(&source, key)
            .map_or(String::new(), |n| format!("line {n}, "))
    };
    if let Some(volume) = lesson.dataset.volume_path(dir).filter(|p| !p.exists()) {
        problems.push(at(&format!(
            "{}field `dataset.volume`: the dataset {} does not exist",
            line_of("volume"),
            volume.display()
        )));
    }
    let structures = match structure_names(&lesson, dir) {
        Ok(names) => names,
        Err(e) => {
            problems.push(at(&format!(
                "{}field `dataset.labels`: {e}",
                line_of("labels")
            )));
            Vec::new()
        }
    };
    let (presets, windows, views) = vocabulary_lists();
    let vocabulary = Vocabulary {
        modes: &MODE_NAMES,
        presets: &presets,
        windows: &windows,
        views: &views,
        projections: &["perspective", "ortho"],
    };
    problems.extend(
        medxr_lessons::validate(&lesson, &source, &vocabulary, &structures)
            .iter()
            .map(|e| at(e)),
    );
    if problems.is_empty() {
        Ok(LoadedLesson {
            path: path.to_path_buf(),
            lesson,
        })
    } else {
        Err(problems)
    }
}

/// The structures a lesson's dataset names: the phantom's anatomy, or the label file's segments.
fn structure_names(lesson: &Lesson, dir: &Path) -> Result<Vec<String>, String> {
    if lesson.dataset.is_phantom() && lesson.dataset.labels.is_none() {
        return Ok(medxr_volume::phantom::Structure::ALL[1..]
            .iter()
            .map(|s| s.name().to_string())
            .collect());
    }
    match lesson.dataset.labels_path(dir) {
        None => Ok(Vec::new()),
        Some(path) if !path.exists() => {
            Err(format!("the label map {} does not exist", path.display()))
        }
        Some(path) => {
            let map = medxr_segmentation::io::read_labels(&path, None).map_err(String::from)?;
            Ok(map.segments().iter().map(|s| s.name.clone()).collect())
        }
    }
}

/// The lesson's volume and label map (the phantom's anatomy for the phantom).
pub fn dataset(loaded: &LoadedLesson) -> Result<(Volume, Option<LabelMap>), String> {
    let dir = loaded.path.parent().unwrap_or(Path::new("."));
    let dataset = &loaded.lesson.dataset;
    let volume = match dataset.volume_path(dir) {
        None => medxr_volume::phantom::generate(),
        Some(path) => medxr_volume::open(&path, &Default::default()).map_err(String::from)?,
    };
    let labels = match dataset.labels_path(dir) {
        Some(path) => Some(
            medxr_segmentation::io::read_labels(&path, Some(&volume.geometry))
                .map_err(String::from)?,
        ),
        None if dataset.is_phantom() => Some(medxr_segmentation::phantom::labels()),
        None => None,
    };
    Ok((volume, labels))
}

/// The state of step `index`: each field as the last step up to it that set it left it
/// (annotations and questions belong to their own step).
pub fn resolved(lesson: &Lesson, index: usize) -> Step {
    let mut state = Step::default();
    for step in &lesson.steps[..=index] {
        macro_rules! inherit {
            ($($field:ident),*) => { $( if step.$field.is_some() { state.$field = step.$field.clone(); } )* };
        }
        inherit!(mode, preset, iso, window, crop, structures);
        if let Some(c) = &step.camera {
            let mut camera = state.camera.take().unwrap_or_default();
            if c.view.is_some() || c.rotation.is_some() {
                (camera.view, camera.rotation) = (c.view.clone(), c.rotation);
            }
            camera.zoom = c.zoom.or(camera.zoom);
            camera.focus_mm = c.focus_mm.or(camera.focus_mm);
            camera.projection = c.projection.clone().or(camera.projection);
            state.camera = Some(camera);
        }
        if let Some(s) = &step.slices {
            let mut slices = state.slices.take().unwrap_or_default();
            slices.axial = s.axial.or(slices.axial);
            slices.coronal = s.coronal.or(slices.coronal);
            slices.sagittal = s.sagittal.or(slices.sagittal);
            slices.in_3d = s.in_3d.or(slices.in_3d);
            state.slices = Some(slices);
        }
        state.highlight = step.highlight.clone();
    }
    let own = &lesson.steps[index];
    state.title = own.title.clone();
    state.narration = own.narration.clone();
    state.annotations = own.annotations.clone();
    state.question = own.question.clone();
    state.advance_after_s = own.advance_after_s;
    state
}

/// The 3D labels of the step on show.
#[derive(Resource, Clone, Debug, Default)]
pub struct Annotations(pub Vec<Annotation>);

/// Where the camera is heading, and since when (seconds of `Time`), for a smooth transition.
#[derive(Resource, Clone, Debug)]
pub struct CameraGoal {
    pub from: (Quat, f32, Vec3),
    pub to: (Quat, f32, Vec3),
    pub started: f32,
}

/// Seconds a transition between steps takes.
pub const TRANSITION_SECONDS: f32 = 0.8;

pub struct LessonScenePlugin;

impl Plugin for LessonScenePlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<Annotations>()
            .add_systems(Update, (draw_annotations, move_camera));
    }
}

fn draw_annotations(mut gizmos: Gizmos, annotations: Res<Annotations>) {
    let color = Color::srgb(1.0, 0.85, 0.2);
    for a in &annotations.0 {
        let at = DVec3::from_array(a.at_mm);
        let label = at + DVec3::from_array(a.offset_mm);
        gizmos.line(lps_to_bevy(at), lps_to_bevy(label), color);
        gizmos.sphere(Isometry3d::from_translation(lps_to_bevy(at)), 0.003, color);
    }
}

/// Ease the orbit camera from the last step's pose to this one's.
fn move_camera(
    time: Res<Time>,
    goal: Option<Res<CameraGoal>>,
    mut cameras: Query<&mut OrbitCamera>,
    mut commands: Commands,
) {
    let Some(goal) = goal else { return };
    let t = ((time.elapsed_secs() - goal.started) / TRANSITION_SECONDS).clamp(0.0, 1.0);
    let s = t * t * (3.0 - 2.0 * t);
    for mut orbit in &mut cameras {
        orbit.rotation = goal.from.0.slerp(goal.to.0, s);
        orbit.zoom = goal.from.1 + (goal.to.1 - goal.from.1) * s;
        orbit.focus = goal.from.2.lerp(goal.to.2, s);
    }
    if t >= 1.0 {
        commands.remove_resource::<CameraGoal>();
    }
}

/// Put step `index`'s state into the scene; `animate` eases the camera there.
pub fn apply_step(world: &mut World, lesson: &Lesson, index: usize, animate: bool) {
    let step = resolved(lesson, index);
    let centre = world.resource::<crate::scene::camera::HomeFocus>().0;
    {
        let mut style = world.resource_mut::<VolumeStyle>();
        let mode = Mode::ALL
            .into_iter()
            .find(|m| Some(m.name()) == step.mode.as_deref());
        let mut next = match (step.mode.as_deref(), mode) {
            (Some("slices"), _) => VolumeStyle::slices(),
            (_, Some(mode)) => VolumeStyle::rendered(mode),
            _ => VolumeStyle::rendered(Mode::Dvr),
        };
        next.preset = step.preset.as_deref().and_then(Preset::from_name);
        next.iso_hu = step.iso.unwrap_or(next.iso_hu);
        if let Some(crop) = &step.crop {
            next.crop = [DVec3::from_array(crop.min), DVec3::from_array(crop.max)];
        }
        if let Some(in_3d) = step.slices.as_ref().and_then(|s| s.in_3d) {
            next.slices_in_3d = in_3d;
        }
        if *style != next {
            *style = next;
        }
    }
    if let Some((_, w)) = step
        .window
        .as_deref()
        .and_then(|name| WindowLevel::PRESETS.iter().find(|(n, _)| *n == name))
    {
        world.resource_mut::<SliceWindow>().0 = *w;
    }
    let centre_lps = bevy_to_lps(centre);
    let mut views = world.query::<&mut SliceView>();
    for mut view in views.iter_mut(world) {
        if view.tilt_deg != [0.0; 2] {
            continue;
        }
        let set = step.slices.as_ref().and_then(|s| match view.orientation {
            Orientation::Axial => s.axial,
            Orientation::Coronal => s.coronal,
            Orientation::Sagittal => s.sagittal,
        });
        let position = set.unwrap_or_else(|| centre_lps.dot(view.normal()));
        if view.position_mm != position {
            view.position_mm = position;
        }
    }
    let camera = step.camera.clone().unwrap_or_default();
    let rotation = match (camera.rotation, camera.view.as_deref()) {
        (Some([x, y, z, w]), _) => Quat::from_xyzw(x, y, z, w).normalize(),
        (None, Some(name)) => StandardView::ALL
            .into_iter()
            .find(|v| v.name() == name)
            .unwrap_or(StandardView::Anterior)
            .rotation(),
        (None, None) => StandardView::Anterior.rotation(),
    };
    let to = (
        rotation,
        camera.zoom.unwrap_or(1.0),
        camera
            .focus_mm
            .map_or(centre, |f| lps_to_bevy(DVec3::from_array(f))),
    );
    let projection = match camera.projection.as_deref() {
        Some("ortho") => ProjectionKind::Ortho,
        _ => ProjectionKind::Perspective,
    };
    let now = world.resource::<Time>().elapsed_secs();
    let mut orbits = world.query::<&mut OrbitCamera>();
    let mut from = None;
    for mut orbit in orbits.iter_mut(world) {
        from = Some((orbit.rotation, orbit.zoom, orbit.focus));
        orbit.projection = projection;
        if !animate {
            (orbit.rotation, orbit.zoom, orbit.focus) = to;
        }
    }
    if let (true, Some(from)) = (animate, from) {
        world.insert_resource(CameraGoal {
            from,
            to,
            started: now,
        });
    }
    let mut editor = world.resource_mut::<SegmentEditor>();
    if let Some(map) = editor.map.as_mut() {
        let shown = step.structures.clone().unwrap_or_default();
        let mut hidden = Vec::new();
        let mut restyle = Vec::new();
        for s in map.segments() {
            match shown.iter().find(|w| w.name == s.name) {
                Some(StructureStyle { color: Some(c), .. }) if *c != s.color => {
                    restyle.push((s.value, s.name.clone(), *c))
                }
                Some(_) => {}
                None => hidden.push(s.value),
            }
        }
        for (value, name, color) in restyle {
            map.set_segment_style(value, &name, color);
        }
        let opacity: Vec<(u8, f32)> = shown
            .iter()
            .filter_map(|w| Some((map.segment_named(&w.name)?.value, w.opacity?)))
            .collect();
        let highlighted: Vec<u8> = step
            .highlight
            .iter()
            .filter_map(|h| map.segment_named(h).map(|s| s.value))
            .collect();
        editor.surfaces = !highlighted.is_empty();
        editor.highlighted = highlighted;
        editor.hidden = hidden;
        editor.opacity = opacity;
        editor.changed_all();
    }
    world.resource_mut::<Annotations>().0 = step.annotations.clone();
}

/// The scene's state as a step (for authors): what is on show, from where; narration empty.
pub fn capture_step(world: &mut World) -> Step {
    let style = world.resource::<VolumeStyle>().clone();
    let window = world.resource::<SliceWindow>().0;
    let mut step = Step {
        mode: Some(style.mode.map_or("slices", |m| m.name()).to_string()),
        preset: style.preset.map(|p| p.name().to_string()),
        iso: (style.mode == Some(Mode::Iso)).then_some(style.iso_hu),
        window: WindowLevel::PRESETS
            .iter()
            .find(|(_, w)| *w == window)
            .map(|(n, _)| n.to_string()),
        crop: (style.crop != [DVec3::ZERO, DVec3::ONE]).then(|| Crop {
            min: style.crop[0].to_array(),
            max: style.crop[1].to_array(),
        }),
        ..Default::default()
    };
    let mut slices = Slices {
        in_3d: Some(style.slices_in_3d),
        ..Default::default()
    };
    let mut views = world.query::<&SliceView>();
    for view in views.iter(world).filter(|v| v.tilt_deg == [0.0; 2]) {
        let p = Some(view.position_mm);
        match view.orientation {
            Orientation::Axial => slices.axial = p,
            Orientation::Coronal => slices.coronal = p,
            Orientation::Sagittal => slices.sagittal = p,
        }
    }
    step.slices = Some(slices);
    let mut orbits = world.query::<&OrbitCamera>();
    if let Some(orbit) = orbits.iter(world).next() {
        let r = orbit.rotation;
        step.camera = Some(StepCamera {
            view: None,
            rotation: Some([r.x, r.y, r.z, r.w]),
            zoom: Some(orbit.zoom),
            focus_mm: Some(bevy_to_lps(orbit.focus).to_array()),
            projection: Some(
                match orbit.projection {
                    ProjectionKind::Perspective => "perspective",
                    ProjectionKind::Ortho => "ortho",
                }
                .to_string(),
            ),
        });
    }
    let editor = world.resource::<SegmentEditor>();
    if let Some(map) = &editor.map {
        step.structures = Some(
            map.segments()
                .iter()
                .filter(|s| !editor.hidden.contains(&s.value))
                .map(|s| StructureStyle {
                    name: s.name.clone(),
                    color: Some(s.color),
                    opacity: editor
                        .opacity
                        .iter()
                        .find(|(v, _)| *v == s.value)
                        .map(|(_, o)| *o),
                })
                .collect(),
        );
        step.highlight = editor
            .highlighted
            .iter()
            .filter_map(|v| map.segment(*v).map(|s| s.name.clone()))
            .collect();
    }
    step
}

/// The lesson being played or written.
#[derive(Resource)]
pub struct LessonSession {
    pub player: Player,
    /// Where the lesson is saved.
    pub save_path: String,
    /// The file the lesson was read from: never written over.
    pub read_from: Option<PathBuf>,
    /// The step whose state is in the scene.
    pub(crate) shown: Option<usize>,
    /// Seconds (of `Time`) when the shown step came up, for steps that move on by themselves.
    pub(crate) shown_since: f32,
    pub(crate) capture: bool,
    pub(crate) choice: usize,
    pub(crate) measure_mm: f64,
    /// A path question's entry and target, set from the crosshair.
    pub(crate) path: [Option<DVec3>; 2],
    pub(crate) who: String,
    pub(crate) status: String,
    /// A teacher leads (a classroom session): the steps follow the teacher, answers are graded
    /// by the teacher's medxr.
    pub led: bool,
    /// Answers to send to the teacher (step, answer), when led.
    pub outbox: Vec<(usize, Answer)>,
}

impl LessonSession {
    pub fn new(lesson: Lesson, save_path: String) -> Self {
        Self {
            player: Player::new(lesson),
            save_path,
            read_from: None,
            shown: None,
            shown_since: 0.0,
            capture: false,
            choice: 0,
            measure_mm: 0.0,
            path: [None; 2],
            who: "student".into(),
            status: String::new(),
            led: false,
            outbox: Vec::new(),
        }
    }

    /// `step` is in the scene (put there by a classroom session, which also moves it on).
    pub fn mark_shown(&mut self, step: usize) {
        self.shown = Some(step);
    }

    /// An empty lesson on `volume` (a path, or the phantom) for an author to fill.
    pub fn empty(volume: Option<&std::path::Path>) -> Self {
        let dataset = Dataset {
            volume: volume.map_or("phantom".into(), |p| p.display().to_string()),
            labels: None,
        };
        let lesson = Lesson {
            format: FORMAT,
            title: "New lesson".into(),
            author: String::new(),
            dataset,
            steps: Vec::new(),
        };
        Self::new(lesson, "lesson.toml".into())
    }
}

/// A lesson's anatomy for grading: its label map's structures at points, and a path's
/// clearance from a structure's surface (the 0.5 isosurface of its voxels).
pub struct LabelAnatomy<'a>(pub Option<&'a LabelMap>);

impl medxr_lessons::Anatomy for LabelAnatomy<'_> {
    fn structure_at(&self, lps: DVec3) -> Option<String> {
        self.0?.segment_at(lps).map(|s| s.name.clone())
    }

    fn clearance_mm(
        &self,
        entry: DVec3,
        target: DVec3,
        diameter_mm: f64,
        structure: &str,
    ) -> Option<f64> {
        let map = self.0?;
        let value = map.segment_named(structure)?.value;
        clearance_from(
            &medxr_segmentation::surface::segment_surface(map, value),
            entry,
            target,
            diameter_mm,
            structure,
            value,
        )
    }
}

fn clearance_from(
    surface: &medxr_mesh::Mesh,
    entry: DVec3,
    target: DVec3,
    diameter_mm: f64,
    structure: &str,
    value: u8,
) -> Option<f64> {
    let path = medxr_rehearsal::Trajectory::new(structure, entry, target, diameter_mm).ok()?;
    medxr_rehearsal::trajectory::clearance(&path, structure, value, surface).map(|c| c.distance_mm)
}

/// A lesson's label map shared by the threads that grade a class's answers; each structure's
/// surface is built once, for the first path question that asks about it.
pub struct SharedAnatomy {
    map: Option<std::sync::Arc<LabelMap>>,
    surfaces: std::sync::Mutex<std::collections::HashMap<u8, std::sync::Arc<medxr_mesh::Mesh>>>,
}

impl SharedAnatomy {
    pub fn new(map: Option<LabelMap>) -> Self {
        Self {
            map: map.map(std::sync::Arc::new),
            surfaces: Default::default(),
        }
    }
}

impl medxr_lessons::Anatomy for SharedAnatomy {
    fn structure_at(&self, lps: DVec3) -> Option<String> {
        LabelAnatomy(self.map.as_deref()).structure_at(lps)
    }

    fn clearance_mm(
        &self,
        entry: DVec3,
        target: DVec3,
        diameter_mm: f64,
        structure: &str,
    ) -> Option<f64> {
        let map = self.map.as_deref()?;
        let value = map.segment_named(structure)?.value;
        let surface = {
            let mut surfaces = self.surfaces.lock().expect("surfaces lock");
            surfaces
                .entry(value)
                .or_insert_with(|| {
                    std::sync::Arc::new(medxr_segmentation::surface::segment_surface(map, value))
                })
                .clone()
        };
        clearance_from(&surface, entry, target, diameter_mm, structure, value)
    }
}
