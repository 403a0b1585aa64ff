//! The lesson window of the viewer: the player (narration, progress, questions, feedback, score,
//! results) and authoring (add a step from the current view, edit, reorder, delete, save).

use crate::scene::lesson::{LessonSession, apply_step, capture_step};
use bevy::prelude::*;
use bevy_egui::{EguiContexts, EguiPrimaryContextPass, egui};
use glam::DVec3;
use medxr_lessons::{Answer, Question};
use medxr_segmentation::plugin::SegmentEditor;
use medxr_slicing::plugin::{SliceCursor, SliceView};
use std::path::PathBuf;

/// Put the current step into the scene when it changes (easing the camera), capture the scene
/// into a new step when the author asks, and move on from timed steps.
/// The Lesson window (play, author, save) and the scene following the lesson's step; an empty
/// lesson on `dataset` until one is opened.
pub struct LessonUiPlugin {
    pub dataset: Option<PathBuf>,
}

impl Plugin for LessonUiPlugin {
    fn build(&self, app: &mut App) {
        app.insert_resource(LessonSession::empty(self.dataset.as_deref()))
            .add_systems(Update, lesson_scene)
            .add_systems(EguiPrimaryContextPass, lesson_window);
    }
}

fn lesson_scene(world: &mut World) {
    let Some(mut session) = world.remove_resource::<LessonSession>() else {
        return;
    };
    let ready = world.query::<&SliceView>().iter(world).next().is_some()
        && world.resource::<SegmentEditor>().map.is_some();
    let now = world.resource::<Time>().elapsed_secs();
    if ready {
        if session.capture {
            session.capture = false;
            let step = capture_step(world);
            let at = if session.player.lesson.steps.is_empty() {
                0
            } else {
                session.player.current + 1
            };
            session.player.lesson.steps.insert(at, step);
            session.player.answers.insert(at, None);
            session.player.current = at;
            session.shown = Some(at);
            session.status = format!("added step {} from the current view", at + 1);
        }
        let steps = session.player.lesson.steps.len();
        if let Some(after) = session
            .shown
            .and_then(|s| session.player.lesson.steps.get(s))
            .and_then(|s| s.advance_after_s)
            && !session.led
            && now - session.shown_since >= after as f32
            && session.player.current + 1 < steps
        {
            session.player.next_step();
        }
        if steps > 0 && session.shown != Some(session.player.current) {
            apply_step(
                world,
                &session.player.lesson,
                session.player.current,
                session.shown.is_some(),
            );
            session.shown = Some(session.player.current);
            session.shown_since = now;
        }
    }
    world.insert_resource(session);
}

/// The floating lesson window.
fn lesson_window(
    mut contexts: EguiContexts,
    mut session: ResMut<LessonSession>,
    editor: Res<SegmentEditor>,
    cursor: Res<SliceCursor>,
    annotations: Res<crate::scene::lesson::Annotations>,
    cameras: Query<(&Camera, &GlobalTransform)>,
) -> Result {
    let ctx = contexts.ctx_mut()?.clone();
    // Each annotation's text at the end of its leader line.
    let painter = ctx.layer_painter(egui::LayerId::new(
        egui::Order::Foreground,
        egui::Id::new("medxr-annotations"),
    ));
    for (camera, transform) in &cameras {
        for a in &annotations.0 {
            let end = DVec3::from_array(a.at_mm) + DVec3::from_array(a.offset_mm);
            if let Ok(at) = camera.world_to_viewport(transform, medxr_volume::lps_to_bevy(end)) {
                painter.text(
                    egui::pos2(at.x, at.y),
                    egui::Align2::CENTER_BOTTOM,
                    &a.text,
                    egui::FontId::proportional(15.0),
                    egui::Color32::from_rgb(255, 217, 51),
                );
            }
        }
    }
    crate::windows::floating_window(&ctx, "Lesson", 1)
        // Collapsed in the plain viewer (no steps yet), open when a lesson is played.
        .default_open(!session.player.lesson.steps.is_empty()).default_width(320.0).show(&ctx, |ui| {
        let session = &mut *session;
        ui.strong(&session.player.lesson.title);
        let steps = session.player.lesson.steps.len();
        if steps == 0 {
            ui.label("No steps yet: set up the view and add one.");
        } else {
            let current = session.player.current;
            ui.add(egui::ProgressBar::new((current + 1) as f32 / steps as f32).text(format!("step {} of {steps}", current + 1)));
            let step = session.player.lesson.steps[current].clone();
            if !step.title.is_empty() {
                ui.strong(&step.title);
            }
            ui.label(&step.narration);
            if let Some(question) = &step.question {
                ui.separator();
                ui.label(question.prompt());
                let mut answer = None;
                match question {
                    Question::Choice { options, .. } => {
                        for (n, option) in options.iter().enumerate() {
                            ui.radio_value(&mut session.choice, n, option);
                        }
                        if ui.button("answer").clicked() {
                            answer = Some(Answer::Choice(session.choice));
                        }
                    }
                    Question::Point { .. } => {
                        let point = cursor.0;
                        let label = point.map_or("click the structure in a 2D view (or Ctrl+click the 3D view)".to_string(), |p| format!("answer with the crosshair ({:.0}, {:.0}, {:.0}) mm", p.x, p.y, p.z));
                        if ui.add_enabled(point.is_some(), egui::Button::new(label)).clicked() {
                            answer = point.map(|p| Answer::Point(p.to_array()));
                        }
                    }
                    Question::Measure { .. } => {
                        ui.horizontal(|ui| {
                            ui.add(egui::DragValue::new(&mut session.measure_mm).range(0.0..=1000.0).speed(0.1).suffix(" mm"));
                            if ui.button("answer").clicked() {
                                answer = Some(Answer::Measure(session.measure_mm));
                            }
                        });
                    }
                    Question::Path { .. } => {
                        ui.small("put the crosshair on each point (click a 2D view) and set it");
                        for (n, what) in ["entry", "target"].into_iter().enumerate() {
                            ui.horizontal(|ui| {
                                if ui.add_enabled(cursor.0.is_some(), egui::Button::new(format!("set {what}"))).clicked() {
                                    session.path[n] = cursor.0;
                                }
                                match session.path[n] {
                                    Some(p) => ui.label(format!("({:.0}, {:.0}, {:.0}) mm", p.x, p.y, p.z)),
                                    None => ui.weak("not set"),
                                };
                            });
                        }
                        if let [Some(entry), Some(target)] = session.path {
                            ui.label(format!("{:.1} mm long", entry.distance(target)));
                            if ui.button("answer").clicked() {
                                answer = Some(Answer::Path { entry: entry.to_array(), target: target.to_array() });
                            }
                        }
                    }
                }
                if let (Some(answer), true) = (answer.clone(), session.led) {
                    session.outbox.push((current, answer));
                    session.status = "answer sent to the teacher".into();
                } else if let Some(answer) = answer {
                    let anatomy = crate::scene::lesson::LabelAnatomy(editor.map.as_ref());
                    session.player.answer(answer, &anatomy);
                }
                if let Some(graded) = &session.player.answers[current] {
                    let color = if graded.correct { egui::Color32::from_rgb(120, 210, 120) } else { egui::Color32::from_rgb(240, 130, 110) };
                    ui.colored_label(color, &graded.feedback);
                }
            }
            ui.horizontal(|ui| {
                let free = !session.led;
                let led = "the teacher leads the steps";
                if ui.add_enabled(free && current > 0, egui::Button::new("back")).on_disabled_hover_text(led).clicked() {
                    session.player.back();
                }
                if ui.add_enabled(free && current + 1 < steps, egui::Button::new("next")).on_disabled_hover_text(led).clicked() {
                    session.player.next_step();
                }
                let (right, questions) = session.player.score();
                if questions > 0 {
                    ui.label(format!("score {right}/{questions}"));
                }
            });
            ui.horizontal(|ui| {
                ui.add(egui::TextEdit::singleline(&mut session.who).desired_width(90.0));
                if ui.button("save results").on_hover_text("results.json: who, when, answers, score").clicked() {
                    let now = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs());
                    let results = session.player.results(&session.who, now);
                    let json = serde_json::to_string_pretty(&results).expect("results serialise");
                    session.status = match std::fs::write("results.json", json) {
                        Ok(()) => "wrote results.json".into(),
                        Err(e) => format!("results.json: cannot write: {e}"),
                    };
                }
            });
        }
        egui::CollapsingHeader::new("Author").show(ui, |ui| {
            ui.horizontal(|ui| {
                ui.label("title");
                ui.text_edit_singleline(&mut session.player.lesson.title);
            });
            if ui.button("add step from current view").on_hover_text("after the current step: mode, preset, window, slices, crop, camera, structures").clicked() {
                session.capture = true;
            }
            if steps > 0 {
                let current = session.player.current;
                let step = &mut session.player.lesson.steps[current];
                ui.horizontal(|ui| {
                    ui.label("step title");
                    ui.text_edit_singleline(&mut step.title);
                });
                ui.label("narration");
                ui.add(egui::TextEdit::multiline(&mut step.narration).desired_rows(3));
                let structures: Vec<String> = editor.map.iter().flat_map(|m| m.segments().iter().map(|s| s.name.clone())).collect();
                question_editor(ui, &mut step.question, &structures, cursor.0);
                ui.horizontal(|ui| {
                    let lesson = &mut session.player.lesson;
                    if ui.add_enabled(current > 0, egui::Button::new("move up")).clicked() {
                        lesson.steps.swap(current, current - 1);
                        session.player.answers.swap(current, current - 1);
                        session.player.current -= 1;
                        session.shown = None;
                    } else if ui.add_enabled(current + 1 < steps, egui::Button::new("move down")).clicked() {
                        lesson.steps.swap(current, current + 1);
                        session.player.answers.swap(current, current + 1);
                        session.player.current += 1;
                        session.shown = None;
                    } else if ui.button("delete").clicked() {
                        lesson.steps.remove(current);
                        session.player.answers.remove(current);
                        session.player.current = current.min(lesson.steps.len().saturating_sub(1));
                        session.shown = None;
                    }
                });
            }
            ui.horizontal(|ui| {
                ui.add(egui::TextEdit::singleline(&mut session.save_path).desired_width(160.0));
                if ui.button("save lesson").clicked() {
                    let text = medxr_lessons::to_toml(&session.player.lesson);
                    let target = std::path::Path::new(&session.save_path);
                    let same = session.read_from.as_ref().is_some_and(|r| r.canonicalize().ok() == target.canonicalize().ok());
                    session.status = match if same { Err(std::io::Error::other("that is the lesson read; save under another name")) } else { std::fs::write(target, text) } {
                        Ok(()) => format!("wrote {}", session.save_path),
                        Err(e) => format!("{}: cannot write: {e}", session.save_path),
                    };
                }
            });
        });
        if !session.status.is_empty() {
            ui.small(&session.status);
        }
    });
    Ok(())
}

/// Set the current step's question: none, a choice (options one per line, the right one
/// picked), a structure to point at, a length to measure, or a path to plan (its target, the
/// tolerance, the needle and the structures to keep clear of).
fn question_editor(
    ui: &mut egui::Ui,
    question: &mut Option<Question>,
    structures: &[String],
    cursor: Option<DVec3>,
) {
    let kind = match question {
        None => "none",
        Some(Question::Choice { .. }) => "choice",
        Some(Question::Point { .. }) => "point",
        Some(Question::Measure { .. }) => "measure",
        Some(Question::Path { .. }) => "path",
    };
    let mut chosen = kind;
    ui.horizontal(|ui| {
        ui.label("question");
        for k in ["none", "choice", "point", "measure", "path"] {
            ui.selectable_value(&mut chosen, k, k);
        }
    });
    if chosen != kind {
        let prompt = question
            .as_ref()
            .map_or_else(String::new, |q| q.prompt().to_string());
        *question = match chosen {
            "choice" => Some(Question::Choice {
                prompt,
                options: vec!["yes".into(), "no".into()],
                answer: 0,
            }),
            "point" => Some(Question::Point {
                prompt,
                structure: structures.first().cloned().unwrap_or_default(),
            }),
            "measure" => Some(Question::Measure {
                prompt,
                value_mm: 10.0,
                tolerance_mm: 1.0,
            }),
            "path" => Some(Question::Path {
                prompt,
                target: cursor.unwrap_or(DVec3::ZERO).to_array(),
                tolerance_mm: 3.0,
                keep_clear: Vec::new(),
                margin_mm: 5.0,
                diameter_mm: 1.2,
            }),
            _ => None,
        };
    }
    let Some(q) = question.as_mut() else { return };
    match q {
        Question::Choice {
            prompt,
            options,
            answer,
        } => {
            ui.text_edit_singleline(prompt);
            let mut lines = options.join("\n");
            if ui
                .add(
                    egui::TextEdit::multiline(&mut lines)
                        .desired_rows(2)
                        .hint_text("one option per line"),
                )
                .changed()
            {
                *options = lines.lines().map(str::to_string).collect();
            }
            ui.horizontal_wrapped(|ui| {
                ui.label("right:");
                for (n, option) in options.iter().enumerate() {
                    ui.radio_value(answer, n, option);
                }
            });
        }
        Question::Point { prompt, structure } => {
            ui.text_edit_singleline(prompt);
            egui::ComboBox::from_id_salt("point-structure")
                .selected_text(structure.as_str())
                .show_ui(ui, |ui| {
                    for s in structures {
                        ui.selectable_value(structure, s.clone(), s);
                    }
                });
            if let Some(p) = cursor {
                ui.small(format!(
                    "the crosshair is at ({:.0}, {:.0}, {:.0}) mm",
                    p.x, p.y, p.z
                ));
            }
        }
        Question::Measure {
            prompt,
            value_mm,
            tolerance_mm,
        } => {
            ui.text_edit_singleline(prompt);
            ui.horizontal(|ui| {
                ui.add(
                    egui::DragValue::new(value_mm)
                        .range(0.0..=1000.0)
                        .speed(0.1)
                        .suffix(" mm"),
                );
                ui.label("±");
                ui.add(
                    egui::DragValue::new(tolerance_mm)
                        .range(0.01..=100.0)
                        .speed(0.05)
                        .suffix(" mm"),
                );
            });
        }
        Question::Path {
            prompt,
            target,
            tolerance_mm,
            keep_clear,
            margin_mm,
            diameter_mm,
        } => {
            ui.text_edit_singleline(prompt);
            ui.horizontal(|ui| {
                ui.label(format!(
                    "target ({:.0}, {:.0}, {:.0}) mm",
                    target[0], target[1], target[2]
                ));
                if ui
                    .add_enabled(cursor.is_some(), egui::Button::new("at the crosshair"))
                    .clicked()
                    && let Some(p) = cursor
                {
                    *target = p.to_array();
                }
            });
            ui.horizontal(|ui| {
                ui.label("within");
                ui.add(
                    egui::DragValue::new(tolerance_mm)
                        .range(0.1..=100.0)
                        .speed(0.1)
                        .suffix(" mm"),
                );
                ui.label("needle");
                ui.add(
                    egui::DragValue::new(diameter_mm)
                        .range(0.0..=20.0)
                        .speed(0.05)
                        .suffix(" mm"),
                );
            });
            ui.horizontal(|ui| {
                ui.label("keep");
                ui.add(
                    egui::DragValue::new(margin_mm)
                        .range(0.0..=100.0)
                        .speed(0.1)
                        .suffix(" mm"),
                );
                ui.label("from:");
            });
            ui.horizontal_wrapped(|ui| {
                for s in structures {
                    let mut kept = keep_clear.contains(s);
                    if ui.checkbox(&mut kept, s).changed() {
                        keep_clear.retain(|k| k != s);
                        if kept {
                            keep_clear.push(s.clone());
                        }
                    }
                }
            });
        }
    }
}
