//! Classroom sessions in the viewer. The teacher's Class window shows the session code, the live
//! table of students and the log, saves the results and ends the session; the lesson window's
//! steps, the teacher's camera, highlights and labels (the tools' 3D labels and measurements),
//! and the mouse as a pointer when shared, go to every student. A student's viewer follows: each step as the teacher shows it, the teacher's
//! pointer as a ray, and answers sent to the teacher to be graded.

use crate::scene::lesson::LessonSession;
use crate::scene::lesson::{CameraGoal, apply_step, capture_step};
use bevy::prelude::*;
use bevy_egui::{EguiContexts, EguiPrimaryContextPass, egui};
use medxr_classroom::protocol::{ClassState, Pointer};
use medxr_classroom::{Host, Student, StudentEvent};
use medxr_lessons::format::Camera as StepCamera;
use std::time::Duration;

/// How often the teacher's camera and pointer are looked at and sent when they changed.
const VIEW_EVERY: Duration = Duration::from_millis(100);
const POINTER_EVERY: Duration = Duration::from_millis(33);
/// Lines of the teacher's log the window keeps.
const LOG_LINES: usize = 200;
/// How far the teacher's pointer ray is drawn (mm).
const POINTER_MM: f64 = 600.0;
/// Magenta: apart from the crosshair's yellow and the structures' colours.
const POINTER_COLOUR: Color = Color::srgb(1.0, 0.3, 0.9);

#[derive(Resource)]
pub struct TeacherSession {
    host: Option<Host>,
    log: Vec<String>,
    /// The step the class was last sent.
    sent_step: Option<usize>,
    /// The view last sent (or seen right after a step's camera move, which students make too).
    sent_view: Option<(Option<StepCamera>, Vec<String>)>,
    /// The teacher's own labels (the Annotate and measuring tools') last sent.
    sent_labels: Vec<medxr_lessons::format::Annotation>,
    share_pointer: bool,
    results_path: String,
    farewell: String,
    status: String,
}

impl TeacherSession {
    /// `results`: where the results go (the Class window's save, and the session's end).
    pub fn new(host: Host, results: Option<std::path::PathBuf>) -> Self {
        Self {
            host: Some(host),
            log: Vec::new(),
            sent_step: None,
            sent_view: None,
            sent_labels: Vec::new(),
            share_pointer: false,
            results_path: results.map_or("class-results.csv".into(), |p| p.display().to_string()),
            farewell: "The lesson is over. Thank you.".into(),
            status: String::new(),
        }
    }
}

#[derive(Resource)]
pub struct StudentSession {
    student: Student,
    address: String,
    name: String,
    /// The teacher's state last applied.
    applied: Option<ClassState>,
    pointer: Option<Pointer>,
    status: String,
}

impl StudentSession {
    pub fn new(student: Student, address: String, name: String) -> Self {
        Self {
            student,
            address,
            name,
            applied: None,
            pointer: None,
            status: String::new(),
        }
    }
}

pub struct ClassroomUiPlugin;

impl Plugin for ClassroomUiPlugin {
    fn build(&self, app: &mut App) {
        app.add_systems(
            Update,
            (
                teacher_sync.run_if(resource_exists::<TeacherSession>),
                teacher_pointer.run_if(resource_exists::<TeacherSession>),
                student_sync.run_if(resource_exists::<StudentSession>),
                draw_pointer.run_if(resource_exists::<StudentSession>),
            ),
        )
        .add_systems(
            EguiPrimaryContextPass,
            (
                teacher_window.run_if(resource_exists::<TeacherSession>),
                student_window.run_if(resource_exists::<StudentSession>),
            ),
        );
    }
}

/// The lesson window's step goes to the class; the teacher's camera (once a step's own camera
/// move is over) and highlights follow, when they change.
fn teacher_sync(world: &mut World, mut last_view: Local<Option<f32>>) {
    let Some(mut teacher) = world.remove_resource::<TeacherSession>() else {
        return;
    };
    if let Some(host) = &teacher.host {
        let events = host.events();
        teacher.log.extend(events.iter().map(ToString::to_string));
        let excess = teacher.log.len().saturating_sub(LOG_LINES);
        teacher.log.drain(..excess);
        let current = world.resource::<LessonSession>().player.current;
        if teacher.sent_step != Some(current) {
            host.go_to(current);
            teacher.sent_step = Some(current);
            teacher.sent_view = None;
            teacher.sent_labels.clear();
        }
        let now = world.resource::<Time>().elapsed_secs();
        let due = last_view.is_none_or(|t| now - t >= VIEW_EVERY.as_secs_f32());
        if due && !world.contains_resource::<CameraGoal>() {
            *last_view = Some(now);
            let step = capture_step(world);
            let view = (step.camera, step.highlight);
            let labels = world
                .resource::<crate::scene::tools::ToolState>()
                .labels
                .clone();
            // The view right after the step's own: the students have it already.
            let sent = teacher.sent_view.get_or_insert_with(|| view.clone());
            if *sent != view || teacher.sent_labels != labels {
                host.show(view.0.clone(), view.1.clone(), labels.clone());
                teacher.sent_view = Some(view);
                teacher.sent_labels = labels;
            }
        }
    }
    world.insert_resource(teacher);
}

/// While shared, the mouse's ray through the 3D view is the teacher's pointer.
fn teacher_pointer(
    teacher: Res<TeacherSession>,
    time: Res<Time>,
    mut last: Local<f32>,
    window: Single<&Window, With<bevy::window::PrimaryWindow>>,
    cameras: Query<(&Camera, &GlobalTransform), With<crate::scene::camera::OrbitCamera>>,
    volumes: Query<&GlobalTransform, With<medxr_volume::plugin::PatientVolume>>,
) {
    let (true, Some(host)) = (teacher.share_pointer, &teacher.host) else {
        return;
    };
    let now = time.elapsed_secs();
    if now - *last < POINTER_EVERY.as_secs_f32() {
        return;
    }
    let Some(pointer) = window.cursor_position() else {
        return;
    };
    let (Ok((camera, transform)), Ok(volume)) = (cameras.single(), volumes.single()) else {
        return;
    };
    // In the volume's LPS: students place it on their own scene.
    let Some((origin, direction)) =
        crate::scene::camera::pointer_ray_lps(camera, transform, volume, pointer)
    else {
        return;
    };
    let direction = direction.normalize();
    host.point(origin.to_array(), direction.to_array());
    *last = now;
}

fn teacher_window(
    mut contexts: EguiContexts,
    mut teacher: ResMut<TeacherSession>,
    lesson: Res<LessonSession>,
) -> Result {
    let ctx = contexts.ctx_mut()?.clone();
    crate::windows::column_window(&ctx, "Class", 1)
        .default_open(true)
        .default_width(340.0)
        .show(&ctx, |ui| {
            let teacher = &mut *teacher;
            let Some(host) = &teacher.host else {
                ui.label("The session has ended.");
                ui.small(&teacher.status);
                return;
            };
            ui.horizontal(|ui| {
                ui.label("join at");
                ui.monospace(host.address().to_string());
            });
            ui.horizontal(|ui| {
                ui.label("session code");
                ui.heading(egui::RichText::new(host.code()).monospace());
            });
            ui.small(format!("certificate sha256 {}…", &host.fingerprint()[..16]))
                .on_hover_text(host.fingerprint());
            ui.checkbox(
                &mut teacher.share_pointer,
                "share my pointer (the mouse over the 3D view)",
            );
            ui.separator();
            let table = host.table();
            let questions: Vec<usize> = lesson
                .player
                .lesson
                .steps
                .iter()
                .enumerate()
                .filter(|(_, s)| s.question.is_some())
                .map(|(n, _)| n)
                .collect();
            let here = table.iter().filter(|s| s.connected).count();
            ui.label(format!("{here} here, {} in all", table.len()));
            egui::ScrollArea::vertical()
                .id_salt("class-table")
                .max_height(220.0)
                .show(ui, |ui| {
                    egui::Grid::new("class-grid").striped(true).show(ui, |ui| {
                        ui.strong("who");
                        ui.strong("step");
                        for q in &questions {
                            ui.strong(format!("Q{}", q + 1));
                        }
                        ui.end_row();
                        for seat in &table {
                            let name = egui::RichText::new(&seat.name);
                            ui.label(if seat.connected { name } else { name.weak() });
                            ui.label(if seat.connected {
                                format!("{}", seat.step + 1)
                            } else {
                                "gone".into()
                            });
                            for q in &questions {
                                match seat.answers.get(q) {
                                    Some(g) if g.correct => ui
                                        .colored_label(
                                            egui::Color32::from_rgb(120, 210, 120),
                                            "right",
                                        )
                                        .on_hover_text(&g.feedback),
                                    Some(g) => ui
                                        .colored_label(
                                            egui::Color32::from_rgb(240, 130, 110),
                                            "wrong",
                                        )
                                        .on_hover_text(&g.feedback),
                                    None => ui.weak("-"),
                                };
                            }
                            ui.end_row();
                        }
                    });
                });
            ui.separator();
            egui::ScrollArea::vertical()
                .id_salt("class-log")
                .max_height(90.0)
                .stick_to_bottom(true)
                .show(ui, |ui| {
                    for line in &teacher.log {
                        ui.small(line);
                    }
                });
            ui.horizontal(|ui| {
                ui.add(egui::TextEdit::singleline(&mut teacher.results_path).desired_width(170.0));
                if ui
                    .button("save results")
                    .on_hover_text(".csv: a row per answer; .json: each student's results")
                    .clicked()
                {
                    teacher.status = save_results(host, &teacher.results_path);
                }
            });
            ui.horizontal(|ui| {
                ui.add(egui::TextEdit::singleline(&mut teacher.farewell).desired_width(170.0));
                if ui
                    .button("end session")
                    .on_hover_text(
                        "saves the results, then tells every student the session is over",
                    )
                    .clicked()
                    && let Some(host) = teacher.host.take()
                {
                    let saved = save_results(&host, &teacher.results_path);
                    host.end(&teacher.farewell);
                    teacher.status = format!("{saved}; every student was told the session ended");
                }
            });
            if !teacher.status.is_empty() {
                ui.small(&teacher.status);
            }
        });
    Ok(())
}

fn save_results(host: &Host, path: &str) -> String {
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    match host.results(now).save(std::path::Path::new(path)) {
        Ok(()) => format!("wrote {path}"),
        Err(e) => medxr_volume::error::error_line(&e),
    }
}

/// The teacher's state into the scene (the step with the teacher's camera, highlights and
/// annotations over it), grades into the lesson window, answers out to the teacher.
fn student_sync(world: &mut World) {
    let Some(mut class) = world.remove_resource::<StudentSession>() else {
        return;
    };
    let ready = world
        .query::<&medxr_slicing::plugin::SliceView>()
        .iter(world)
        .next()
        .is_some()
        && world
            .resource::<medxr_segmentation::plugin::SegmentEditor>()
            .map
            .is_some();
    let mut newest = None;
    for event in class.student.events() {
        match event {
            StudentEvent::State { state, .. } => newest = Some(state),
            StudentEvent::Pointer(p) => class.pointer = Some(p),
            StudentEvent::Graded(g) => {
                let mut session = world.resource_mut::<LessonSession>();
                if let Some(slot) = session.player.answers.get_mut(g.step) {
                    *slot = Some(g);
                }
            }
            StudentEvent::NotTaken { step, reason } => {
                class.status = format!("your answer to step {} was not taken: {reason}", step + 1)
            }
            StudentEvent::Ended { message } => {
                class.status = format!("the session ended: {message}")
            }
            StudentEvent::Lost { reason } => {
                class.status = format!("the session was lost: {reason}")
            }
        }
    }
    let state = newest.or_else(|| {
        // The state at joining, until the teacher changes it.
        class
            .applied
            .is_none()
            .then(|| class.student.welcome.state.clone())
    });
    if let (true, Some(state)) = (ready, state) {
        let mut lesson = world.resource::<LessonSession>().player.lesson.clone();
        let first = class.applied.is_none();
        if let Some(step) = lesson.steps.get_mut(state.step) {
            if let Some(camera) = &state.camera {
                step.camera = Some(camera.clone());
            }
            step.highlight.extend(state.highlight.iter().cloned());
            step.annotations.extend(state.annotations.iter().cloned());
            apply_step(world, &lesson, state.step, !first);
            let mut session = world.resource_mut::<LessonSession>();
            session.player.current = state.step;
            session.mark_shown(state.step);
            class.applied = Some(state);
        }
    }
    let outbox = std::mem::take(&mut world.resource_mut::<LessonSession>().outbox);
    for (step, answer) in outbox {
        if class.student.answer(step, answer).is_err() {
            class.status = "the session has ended: the answer was not sent".into();
        }
    }
    world.insert_resource(class);
}

/// The teacher's pointer on this student's scene (placed wherever the student has put it).
fn draw_pointer(
    mut gizmos: Gizmos,
    class: Res<StudentSession>,
    volumes: Query<&GlobalTransform, With<medxr_volume::plugin::PatientVolume>>,
) {
    let (Some(p), Ok(volume)) = (class.pointer, volumes.single()) else {
        return;
    };
    let origin = glam::DVec3::from_array(p.origin);
    let end = origin + glam::DVec3::from_array(p.direction) * POINTER_MM;
    let place = |lps| volume.transform_point(medxr_volume::lps_to_bevy(lps));
    gizmos.line(place(origin), place(end), POINTER_COLOUR);
    gizmos.sphere(
        place(origin + glam::DVec3::from_array(p.direction) * 20.0),
        0.004,
        POINTER_COLOUR,
    );
}

fn student_window(mut contexts: EguiContexts, class: Res<StudentSession>) -> Result {
    let ctx = contexts.ctx_mut()?.clone();
    crate::windows::column_window(&ctx, "Class", 1)
        .default_open(true)
        .default_width(300.0)
        .show(&ctx, |ui| {
            ui.label(format!(
                "following the teacher at {} as {}",
                class.address, class.name
            ));
            ui.small("the teacher moves through the steps; your answers go to the teacher");
            if !class.status.is_empty() {
                ui.label(&class.status);
            }
        });
    Ok(())
}
