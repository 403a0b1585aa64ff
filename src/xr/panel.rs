//! The panel in the headset: big buttons for the rendering mode, the tool, the iso value, the
//! turntable and the placement, and the last results, drawn by egui into an image on a quad on
//! the left hand and pressed with the other hand's pointer (the tools report where it is on the
//! panel and whether its select is held; those become egui pointer events).

use crate::scene::VolumeStyle;
use crate::scene::lesson::{Annotations, LessonSession};
use crate::scene::tools::ToolState;
use bevy_egui::egui;
use medxr_gestures::panel::PanelMount;
use medxr_gestures::tools::Tool;
use medxr_rendering::Mode;

/// The panel's canvas, in egui points (one point a texel).
pub const PANEL_POINTS: [f32; 2] = [640.0, 400.0];
/// Results listed under the buttons.
const SHOWN_EVENTS: usize = 4;
/// What one press of an iso button adds (physical units, HU for CT).
const ISO_STEP: f64 = 50.0;
/// The turntable's speed when switched on, degrees per second.
const TURNTABLE_DEG_S: f64 = 20.0;

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PanelButton {
    Mode(Mode),
    Tool(Tool),
    IsoDown,
    IsoUp,
    Turntable,
    /// Put the scene back where it started.
    Reset,
    /// Clear measurements and labels.
    Clear,
    /// Leave the panel floating where it is, or put it back on the left hand.
    Pin,
    /// Start recording the rehearsal, or stop and save it.
    Record,
    /// The lesson's page (when a lesson is played).
    Lesson,
}

impl PanelButton {
    fn label(self) -> String {
        match self {
            PanelButton::Mode(m) => m.name().to_uppercase(),
            PanelButton::Tool(Tool::Pick) => "point".into(),
            PanelButton::Tool(Tool::Annotate) => "label".into(),
            PanelButton::Tool(t) => format!("{t:?}").to_lowercase(),
            PanelButton::IsoDown => format!("iso -{ISO_STEP}"),
            PanelButton::IsoUp => format!("iso +{ISO_STEP}"),
            PanelButton::Turntable => "turntable".into(),
            PanelButton::Reset => "reset view".into(),
            PanelButton::Clear => "clear".into(),
            PanelButton::Pin => "pin panel".into(),
            PanelButton::Record => "record".into(),
            PanelButton::Lesson => "lesson".into(),
        }
    }
}

/// Every button and its rectangle on the canvas: rows of up to five, the results below.
pub fn panel_layout() -> Vec<(PanelButton, egui::Rect)> {
    let rows: [Vec<PanelButton>; 5] = [
        Mode::ALL.iter().map(|&m| PanelButton::Mode(m)).collect(),
        Tool::ALL[..5]
            .iter()
            .map(|&t| PanelButton::Tool(t))
            .collect(),
        vec![
            PanelButton::IsoDown,
            PanelButton::IsoUp,
            PanelButton::Turntable,
            PanelButton::Reset,
            PanelButton::Clear,
        ],
        vec![
            PanelButton::Tool(Tool::Path),
            PanelButton::Tool(Tool::Burr),
            PanelButton::Pin,
            PanelButton::Record,
            PanelButton::Lesson,
        ],
        vec![PanelButton::Tool(Tool::Blade)],
    ];
    let (margin, gap, height) = (10.0, 8.0, 56.0);
    let columns = 5.0;
    let width = (PANEL_POINTS[0] - 2.0 * margin - (columns - 1.0) * gap) / columns;
    let mut layout = Vec::new();
    for (r, row) in rows.iter().enumerate() {
        for (c, button) in row.iter().enumerate() {
            let min = egui::pos2(
                margin + c as f32 * (width + gap),
                margin + r as f32 * (height + gap),
            );
            layout.push((
                *button,
                egui::Rect::from_min_size(min, egui::vec2(width, height)),
            ));
        }
    }
    layout
}

/// Draws the panel, the tools' page or the lesson's (`lesson`: the lesson played and what its
/// page last said); the tools' button clicked this frame, if any.
pub fn panel_ui(
    ctx: &egui::Context,
    style: &VolumeStyle,
    desk: &ToolState,
    lesson: Option<(&LessonSession, &str)>,
) -> Option<PanelButton> {
    let mut clicked = None;
    let mut root = crate::windows::root_ui(ctx, "medxr-headset-panel");
    egui::CentralPanel::default().show(&mut root, |ui| {
        if let (true, Some((session, feedback))) = (desk.lesson_page, lesson) {
            crate::xr::lesson::page_ui(ui, session, feedback, PANEL_POINTS);
            return;
        }
        ui.style_mut()
            .text_styles
            .insert(egui::TextStyle::Button, egui::FontId::proportional(22.0));
        let layout = panel_layout();
        for (button, rect) in &layout {
            let on = match button {
                PanelButton::Mode(m) => style.mode == Some(*m),
                PanelButton::Tool(t) => desk.tools.tool == *t,
                PanelButton::Turntable => desk.tools.turntable != glam::DVec3::ZERO,
                PanelButton::Pin => desk
                    .tools
                    .panel
                    .is_some_and(|p| matches!(p.mount, PanelMount::Floating(_))),
                PanelButton::Record => desk.recording.is_some(),
                PanelButton::Lesson => desk.lesson_page,
                _ => false,
            };
            let widget = egui::Button::new(button.label()).selected(on);
            if ui.put(*rect, widget).clicked() {
                clicked = Some(*button);
            }
        }
        let below = layout.iter().map(|(_, r)| r.max.y).fold(0.0, f32::max) + 12.0;
        let text = egui::Rect::from_min_max(
            egui::pos2(10.0, below),
            egui::pos2(PANEL_POINTS[0] - 10.0, PANEL_POINTS[1] - 10.0),
        );
        ui.scope_builder(egui::UiBuilder::new().max_rect(text), |ui| {
            ui.label(
                egui::RichText::new(format!(
                    "picks stop at {:.0}, iso surface at {:.0}",
                    desk.iso, style.iso_hu
                ))
                .size(18.0),
            );
            let from = desk.events.len().saturating_sub(SHOWN_EVENTS);
            for line in &desk.events[from..] {
                ui.label(egui::RichText::new(line).monospace().size(16.0));
            }
        });
    });
    clicked
}

/// What a press does; `home` is where Reset puts the scene back.
pub fn apply(
    button: PanelButton,
    style: &mut VolumeStyle,
    desk: &mut ToolState,
    annotations: &mut Annotations,
    home: medxr_gestures::input::Placement,
) {
    match button {
        PanelButton::Mode(m) => style.mode = Some(m),
        PanelButton::Tool(t) => {
            desk.tools.tool = t;
            desk.tools.picks.clear();
        }
        PanelButton::IsoDown | PanelButton::IsoUp => {
            let step = if button == PanelButton::IsoUp {
                ISO_STEP
            } else {
                -ISO_STEP
            };
            // The surface shown and the surface picks stop at move together.
            style.iso_hu += step;
            desk.iso = style.iso_hu;
        }
        PanelButton::Turntable => {
            desk.tools.turntable = if desk.tools.turntable == glam::DVec3::ZERO {
                glam::DVec3::new(0.0, TURNTABLE_DEG_S, 0.0)
            } else {
                glam::DVec3::ZERO
            };
        }
        PanelButton::Reset => desk.tools.placement = home,
        PanelButton::Clear => desk.clear(annotations),
        PanelButton::Pin => {
            let pose = desk.tools.panel_pose;
            if let Some(panel) = desk.tools.panel.as_mut() {
                panel.mount = match (panel.mount, pose) {
                    (PanelMount::LeftHand, Some(pose)) => PanelMount::Floating(pose),
                    _ => PanelMount::LeftHand,
                };
            }
        }
        PanelButton::Record => {
            if desk.recording.is_some() {
                desk.save_recording();
            } else {
                desk.start_recording();
            }
        }
        PanelButton::Lesson => desk.lesson_page = true,
    }
}

/// Where a panel fraction (from the top-left corner) is on the canvas.
pub fn canvas_point(uv: [f64; 2]) -> egui::Pos2 {
    egui::pos2(
        uv[0] as f32 * PANEL_POINTS[0],
        uv[1] as f32 * PANEL_POINTS[1],
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One egui frame of the panel with these pointer events; the button clicked.
    fn frame(
        ctx: &egui::Context,
        events: Vec<egui::Event>,
        style: &VolumeStyle,
        desk: &ToolState,
    ) -> Option<PanelButton> {
        let input = egui::RawInput {
            screen_rect: Some(egui::Rect::from_min_size(
                egui::Pos2::ZERO,
                egui::vec2(PANEL_POINTS[0], PANEL_POINTS[1]),
            )),
            events,
            ..Default::default()
        };
        // As bevy_egui runs a context: a pass around the UI code.
        ctx.begin_pass(input);
        let clicked = panel_ui(ctx, style, desk, None);
        // No painter here: the font atlas it would upload is dropped on purpose.
        ctx.end_pass().textures_delta.clear();
        clicked
    }

    fn press(at: egui::Pos2, pressed: bool) -> egui::Event {
        egui::Event::PointerButton {
            pos: at,
            button: egui::PointerButton::Primary,
            pressed,
            modifiers: egui::Modifiers::NONE,
        }
    }

    #[test]
    fn a_pointer_press_and_release_on_a_button_clicks_that_button_only() {
        let ctx = egui::Context::default();
        let mut state = Pressed::new(Mode::Dvr);
        let layout = panel_layout();
        let mip = layout
            .iter()
            .find(|(b, _)| *b == PanelButton::Mode(Mode::Mip))
            .unwrap()
            .1;
        // Where the pointer ray meets the panel, as the tools report it.
        let uv = [
            (mip.center().x / PANEL_POINTS[0]) as f64,
            (mip.center().y / PANEL_POINTS[1]) as f64,
        ];
        let at = canvas_point(uv);
        assert_eq!(frame(&ctx, vec![], &state.style, &state.desk), None);
        let hover = egui::Event::PointerMoved(at);
        assert_eq!(frame(&ctx, vec![hover], &state.style, &state.desk), None);
        assert_eq!(
            frame(&ctx, vec![press(at, true)], &state.style, &state.desk),
            None
        );
        let clicked = frame(&ctx, vec![press(at, false)], &state.style, &state.desk);
        assert_eq!(clicked, Some(PanelButton::Mode(Mode::Mip)));
        state.press(clicked.unwrap());
        assert_eq!(state.style.mode, Some(Mode::Mip));
        // A press on the results below the buttons clicks nothing.
        let gap = egui::pos2(mip.center().x, PANEL_POINTS[1] - 40.0);
        frame(
            &ctx,
            vec![egui::Event::PointerMoved(gap)],
            &state.style,
            &state.desk,
        );
        frame(&ctx, vec![press(gap, true)], &state.style, &state.desk);
        assert_eq!(
            frame(&ctx, vec![press(gap, false)], &state.style, &state.desk),
            None
        );
    }

    #[test]
    fn the_buttons_fit_the_canvas_without_overlapping() {
        let layout = panel_layout();
        let canvas = egui::Rect::from_min_size(
            egui::Pos2::ZERO,
            egui::vec2(PANEL_POINTS[0], PANEL_POINTS[1]),
        );
        for (i, (a, ra)) in layout.iter().enumerate() {
            assert!(canvas.contains_rect(*ra), "{a:?} {ra:?}");
            for (b, rb) in &layout[i + 1..] {
                assert!(!ra.intersects(*rb), "{a:?} overlaps {b:?}");
            }
        }
        assert_eq!(layout.len(), 21);
    }

    /// What the panel's buttons act on.
    struct Pressed {
        style: VolumeStyle,
        desk: ToolState,
        annotations: Annotations,
    }

    impl Pressed {
        fn new(mode: Mode) -> Self {
            Self {
                style: VolumeStyle::rendered(mode),
                desk: ToolState::default(),
                annotations: Annotations::default(),
            }
        }

        fn press(&mut self, button: PanelButton) {
            let home = self.desk.tools.placement;
            apply(
                button,
                &mut self.style,
                &mut self.desk,
                &mut self.annotations,
                home,
            );
        }
    }

    #[test]
    fn iso_buttons_move_the_shown_surface_and_the_pick_level_together() {
        let mut state = Pressed::new(Mode::Iso);
        let before = state.style.iso_hu;
        state.press(PanelButton::IsoUp);
        state.press(PanelButton::IsoUp);
        assert_eq!(state.style.iso_hu, before + 2.0 * ISO_STEP);
        assert_eq!(state.desk.iso, state.style.iso_hu);
        state.press(PanelButton::Turntable);
        assert_eq!(state.desk.tools.turntable.y, TURNTABLE_DEG_S);
        state.press(PanelButton::Turntable);
        assert_eq!(state.desk.tools.turntable, glam::DVec3::ZERO);
    }

    #[test]
    fn pin_leaves_the_panel_where_the_hand_held_it_and_a_second_press_takes_it_back() {
        let mut state = Pressed::new(Mode::Dvr);
        state.desk.tools.panel = Some(medxr_gestures::panel::Panel::on_left_hand());
        let held = medxr_gestures::input::Pose::at(glam::DVec3::new(-0.2, 1.3, -0.3));
        state.desk.tools.panel_pose = Some(held);
        state.press(PanelButton::Pin);
        assert_eq!(
            state.desk.tools.panel.unwrap().mount,
            PanelMount::Floating(held)
        );
        state.press(PanelButton::Pin);
        assert_eq!(state.desk.tools.panel.unwrap().mount, PanelMount::LeftHand);
    }
}
