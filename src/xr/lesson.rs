//! The lesson player in the headset: the panel's lesson page (narration, progress, score, the
//! question and its options, back and next), answered by pointing: an option pressed on the
//! panel, a structure picked with the hand's ray, the ruler's distance, the path tool's points.
//! Each step's camera moves the scene around the user as the desktop camera eases to it. In a
//! classroom session the teacher leads the steps and grades the answers.

use crate::scene::headset_lesson::{apply_locally, headset_input, take_up_tool};
use crate::scene::lesson::{LabelAnatomy, LessonSession};
use crate::scene::tools::ToolState;
use bevy::prelude::*;
use bevy_egui::egui;
use medxr_gestures::input::Placement;
use medxr_lessons::Question;
use medxr_lessons::headset::{LessonPage, PageAction, PageButton, TEXT, page_layout};
use medxr_segmentation::plugin::SegmentEditor;

/// The lesson page's memory and the last thing it has to say.
#[derive(Resource, Default)]
pub struct HeadsetLesson {
    page: LessonPage,
    pub feedback: String,
}

/// The tools' events through the lesson page: the player moves and answers are graded (or sent
/// to the teacher); the tool a step's question needs is taken up.
pub(crate) fn headset_lesson_input(
    mut desk: ResMut<ToolState>,
    session: Option<ResMut<LessonSession>>,
    editor: Res<SegmentEditor>,
    mut headset: ResMut<HeadsetLesson>,
) {
    let events = std::mem::take(&mut desk.lesson_events);
    let Some(mut session) = session.filter(|s| !s.player.lesson.steps.is_empty()) else {
        return;
    };
    for event in events {
        let question = current_question(&session);
        let Some(action) =
            headset_input(&event).and_then(|input| headset.page.input(&input, question.as_ref()))
        else {
            continue;
        };
        headset.feedback = match (action, session.led) {
            (PageAction::Tools, _) => {
                desk.lesson_page = false;
                continue;
            }
            (PageAction::Answer(answer), true) => {
                let step = session.player.current;
                session.outbox.push((step, answer));
                "answer sent to the teacher".into()
            }
            (PageAction::Back | PageAction::Next, true) => "the teacher leads the steps".into(),
            (action, false) => {
                let anatomy = LabelAnatomy(editor.map.as_ref());
                apply_locally(&mut session.player, action, &anatomy).unwrap_or_default()
            }
        };
    }
    if desk.lesson_page {
        take_up_tool(&mut desk.tools, current_question(&session).as_ref());
    }
}

fn current_question(session: &LessonSession) -> Option<Question> {
    session.player.lesson.steps[session.player.current]
        .question
        .clone()
}

/// Where the scene goes while a step's camera move runs (on the desktop's orbit camera): turned
/// so the user sees it from the step's side, the camera's focus at `anchor` (where the volume
/// first stood in front of them), at the scale the user chose.
pub(crate) fn scene_for_step(
    orbit: &crate::scene::camera::OrbitCamera,
    scale: f64,
    anchor: glam::DVec3,
) -> Placement {
    Placement::viewed_as(
        orbit.rotation.as_dquat(),
        medxr_volume::bevy_to_lps(orbit.focus),
        scale,
        anchor,
    )
}

/// The lesson page on the panel's canvas (`size` in points).
pub fn page_ui(ui: &mut egui::Ui, session: &LessonSession, feedback: &str, size: [f32; 2]) {
    let player = &session.player;
    let step = &player.lesson.steps[player.current];
    let rect = |r: medxr_lessons::headset::Rect| {
        egui::Rect::from_min_max(
            egui::pos2(r.min[0] as f32 * size[0], r.min[1] as f32 * size[1]),
            egui::pos2(r.max[0] as f32 * size[0], r.max[1] as f32 * size[1]),
        )
    };
    ui.scope_builder(egui::UiBuilder::new().max_rect(rect(TEXT)), |ui| {
        let (right, questions) = player.score();
        ui.label(
            egui::RichText::new(format!(
                "{} · step {} of {}{}",
                player.lesson.title,
                player.current + 1,
                player.lesson.steps.len(),
                if questions > 0 {
                    format!(" · score {right}/{questions}")
                } else {
                    String::new()
                }
            ))
            .size(16.0),
        );
        if !step.title.is_empty() {
            ui.label(egui::RichText::new(&step.title).strong().size(20.0));
        }
        ui.label(egui::RichText::new(&step.narration).size(16.0));
        if let Some(q) = &step.question {
            ui.label(egui::RichText::new(q.prompt()).strong().size(17.0));
            let how = match q {
                Question::Choice { .. } => "point at an option and press select",
                Question::Point { .. } => "point at the structure and press select",
                Question::Measure { .. } => "measure it with the ruler: two points",
                Question::Path { .. } => "put the tip at the entry, then the target",
            };
            ui.label(egui::RichText::new(how).italics().size(14.0));
        }
        let graded = player.answers[player.current].as_ref();
        let said = graded.map_or(feedback, |g| g.feedback.as_str());
        if !said.is_empty() {
            let colour = match graded {
                Some(g) if g.correct => egui::Color32::from_rgb(120, 210, 120),
                Some(_) => egui::Color32::from_rgb(240, 130, 110),
                None => egui::Color32::LIGHT_GRAY,
            };
            ui.colored_label(colour, egui::RichText::new(said).size(16.0));
        }
    });
    let chosen = match player.answers[player.current].as_ref().map(|g| &g.answer) {
        Some(medxr_lessons::Answer::Choice(k)) => Some(*k),
        _ => None,
    };
    for (button, r) in page_layout(step.question.as_ref()) {
        let (label, enabled) = match button {
            PageButton::Back => ("back".to_string(), !session.led && player.current > 0),
            PageButton::Next => (
                "next".to_string(),
                !session.led && player.current + 1 < player.lesson.steps.len(),
            ),
            PageButton::Tools => ("tools".to_string(), true),
            PageButton::Option(k) => match &step.question {
                Some(Question::Choice { options, .. }) => (options[k].clone(), true),
                _ => continue,
            },
        };
        let widget = egui::Button::new(egui::RichText::new(label).size(20.0))
            .selected(matches!(button, PageButton::Option(k) if Some(k) == chosen));
        // The page takes the presses itself (the same code a headless replay runs); egui only
        // draws and highlights.
        ui.put(rect(r), |ui: &mut egui::Ui| ui.add_enabled(enabled, widget));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use bevy::ecs::system::RunSystemOnce;
    use medxr_gestures::tools::{Hand, Tool, ToolEvent};

    fn world_on_step(step: usize, led: bool) -> World {
        let text = include_str!("../../assets/lessons/phantom-thorax.toml");
        let lesson = medxr_lessons::parse(text).unwrap();
        let mut session = LessonSession::new(lesson, "edited.toml".into());
        session.player.current = step;
        session.led = led;
        let mut desk = ToolState::default();
        desk.lesson_page = true;
        let mut world = World::new();
        world.insert_resource(session);
        world.insert_resource(desk);
        world.insert_resource(SegmentEditor::default());
        world.insert_resource(HeadsetLesson::default());
        world
    }

    fn press_and_release(world: &mut World, uv: [f64; 2]) {
        for pressed in [true, false] {
            world
                .resource_mut::<ToolState>()
                .lesson_events
                .push(ToolEvent::Panel {
                    hand: Hand::Right,
                    uv,
                    pressed,
                });
        }
        world.run_system_once(headset_lesson_input).unwrap();
    }

    fn centre_of(world: &World, button: PageButton) -> [f64; 2] {
        let session = world.resource::<LessonSession>();
        let question = current_question(session);
        page_layout(question.as_ref())
            .into_iter()
            .find(|(b, _)| *b == button)
            .unwrap()
            .1
            .centre()
    }

    #[test]
    fn a_choice_pressed_on_the_panel_is_graded_and_next_moves_on_to_the_pick_tool() {
        // Step 2 asks which lung the heart indents; step 5 asks to point at the tumour.
        let mut world = world_on_step(1, false);
        let second = centre_of(&world, PageButton::Option(1));
        press_and_release(&mut world, second);
        let session = world.resource::<LessonSession>();
        let graded = session.player.answers[1].as_ref().expect("graded");
        assert!(graded.correct, "{}", graded.feedback);
        assert_eq!(
            world.resource::<HeadsetLesson>().feedback,
            "step 2 answer: right Right: the left lung."
        );
        for _ in 0..3 {
            let next = centre_of(&world, PageButton::Next);
            press_and_release(&mut world, next);
        }
        assert_eq!(world.resource::<LessonSession>().player.current, 4);
        assert_eq!(world.resource::<ToolState>().tools.tool, Tool::Pick);
        let tools = centre_of(&world, PageButton::Tools);
        press_and_release(&mut world, tools);
        assert!(!world.resource::<ToolState>().lesson_page);
    }

    #[test]
    fn led_by_a_teacher_the_page_sends_answers_and_leaves_the_steps_alone() {
        let mut world = world_on_step(1, true);
        let first = centre_of(&world, PageButton::Option(0));
        press_and_release(&mut world, first);
        let next = centre_of(&world, PageButton::Next);
        press_and_release(&mut world, next);
        let session = world.resource::<LessonSession>();
        assert_eq!(session.outbox, [(1, medxr_lessons::Answer::Choice(0))]);
        assert!(session.player.answers[1].is_none(), "graded by the teacher");
        assert_eq!(session.player.current, 1);
        assert_eq!(
            world.resource::<HeadsetLesson>().feedback,
            "the teacher leads the steps"
        );
    }
}
