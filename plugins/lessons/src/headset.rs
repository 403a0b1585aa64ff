//! The lesson player on the headset's panel: where its buttons are (fractions of the panel from
//! its top-left corner), and what a hand does with them and with the tools. A choice is answered
//! by pointing at its option and pressing select (pressed and released on the same button, as a
//! click); a point question by picking the structure with the hand's ray; a measure question
//! with the ruler's distance; a path question with the path tool's two points. The caller grades
//! an answer (or sends it to the teacher) and moves the player.

use crate::format::Question;
use crate::player::Answer;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PageButton {
    Back,
    Next,
    /// A choice question's option (from 0).
    Option(usize),
    /// Back to the panel's tool page.
    Tools,
}

/// A rectangle of the panel, in fractions from its top-left corner.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rect {
    pub min: [f64; 2],
    pub max: [f64; 2],
}

impl Rect {
    pub fn contains(&self, uv: [f64; 2]) -> bool {
        (self.min[0]..=self.max[0]).contains(&uv[0]) && (self.min[1]..=self.max[1]).contains(&uv[1])
    }

    pub fn centre(&self) -> [f64; 2] {
        [
            (self.min[0] + self.max[0]) / 2.0,
            (self.min[1] + self.max[1]) / 2.0,
        ]
    }
}

/// Where the narration and prompt go: the panel's top half.
pub const TEXT: Rect = Rect {
    min: [0.03, 0.03],
    max: [0.97, 0.48],
};
/// The options share this band; the step buttons are the bottom row.
const OPTIONS_TOP: f64 = 0.50;
const OPTIONS_BOTTOM: f64 = 0.83;
const ROW_TOP: f64 = 0.86;
const ROW_BOTTOM: f64 = 0.97;

/// The page's buttons for a step asking `question`.
pub fn page_layout(question: Option<&Question>) -> Vec<(PageButton, Rect)> {
    let row = |from: f64, to: f64| Rect {
        min: [from, ROW_TOP],
        max: [to, ROW_BOTTOM],
    };
    let mut layout = vec![
        (PageButton::Back, row(0.03, 0.30)),
        (PageButton::Tools, row(0.365, 0.635)),
        (PageButton::Next, row(0.70, 0.97)),
    ];
    if let Some(Question::Choice { options, .. }) = question {
        let n = options.len().max(1) as f64;
        let gap = 0.015;
        let height = ((OPTIONS_BOTTOM - OPTIONS_TOP + gap) / n - gap).min(0.10);
        for k in 0..options.len() {
            let top = OPTIONS_TOP + k as f64 * (height + gap);
            layout.push((
                PageButton::Option(k),
                Rect {
                    min: [0.03, top],
                    max: [0.97, top + height],
                },
            ));
        }
    }
    layout
}

/// What the headset's hands and tools did, as the lesson page takes it.
#[derive(Clone, Debug, PartialEq)]
pub enum HeadsetInput {
    /// A hand's pointer on the panel (0 left, 1 right) and whether its select is held.
    Panel {
        hand: usize,
        uv: [f64; 2],
        pressed: bool,
    },
    PanelLeft {
        hand: usize,
    },
    /// The pick tool's hit (LPS mm).
    Picked([f64; 3]),
    /// The ruler's distance (mm).
    Measured(f64),
    /// The path tool's two points (LPS mm).
    PathPlanned {
        entry: [f64; 3],
        target: [f64; 3],
    },
}

/// What the student asked for.
#[derive(Clone, Debug, PartialEq)]
pub enum PageAction {
    Back,
    Next,
    Tools,
    Answer(Answer),
}

/// The page's memory between inputs: which button each hand pressed.
#[derive(Clone, Debug, Default)]
pub struct LessonPage {
    pressed: [Option<PageButton>; 2],
    held: [bool; 2],
}

impl LessonPage {
    /// What `input` does on a step asking `question`.
    pub fn input(
        &mut self,
        input: &HeadsetInput,
        question: Option<&Question>,
    ) -> Option<PageAction> {
        match input {
            HeadsetInput::Panel { hand, uv, pressed } => {
                let hand = (*hand).min(1);
                let under = page_layout(question)
                    .into_iter()
                    .find(|(_, r)| r.contains(*uv))
                    .map(|(b, _)| b);
                let was = std::mem::replace(&mut self.held[hand], *pressed);
                match (was, *pressed) {
                    (false, true) => {
                        self.pressed[hand] = under;
                        None
                    }
                    (true, false) => {
                        let clicked = self.pressed[hand].take().filter(|b| Some(*b) == under)?;
                        action_of(clicked, question)
                    }
                    _ => None,
                }
            }
            HeadsetInput::PanelLeft { hand } => {
                let hand = (*hand).min(1);
                self.pressed[hand] = None;
                self.held[hand] = false;
                None
            }
            HeadsetInput::Picked(p) => matches!(question, Some(Question::Point { .. }))
                .then(|| PageAction::Answer(Answer::Point(*p))),
            HeadsetInput::Measured(mm) => matches!(question, Some(Question::Measure { .. }))
                .then(|| PageAction::Answer(Answer::Measure(*mm))),
            HeadsetInput::PathPlanned { entry, target } => {
                matches!(question, Some(Question::Path { .. })).then(|| {
                    PageAction::Answer(Answer::Path {
                        entry: *entry,
                        target: *target,
                    })
                })
            }
        }
    }
}

fn action_of(button: PageButton, question: Option<&Question>) -> Option<PageAction> {
    Some(match button {
        PageButton::Back => PageAction::Back,
        PageButton::Next => PageAction::Next,
        PageButton::Tools => PageAction::Tools,
        PageButton::Option(k) => match question {
            Some(Question::Choice { options, .. }) if k < options.len() => {
                PageAction::Answer(Answer::Choice(k))
            }
            _ => return None,
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn choice(n: usize) -> Question {
        Question::Choice {
            prompt: "which?".into(),
            options: (0..n).map(|k| format!("option {k}")).collect(),
            answer: 0,
        }
    }

    fn click(page: &mut LessonPage, at: [f64; 2], q: Option<&Question>) -> Option<PageAction> {
        let press = HeadsetInput::Panel {
            hand: 1,
            uv: at,
            pressed: true,
        };
        assert_eq!(page.input(&press, q), None, "a press alone does nothing");
        page.input(
            &HeadsetInput::Panel {
                hand: 1,
                uv: at,
                pressed: false,
            },
            q,
        )
    }

    #[test]
    fn the_buttons_stay_on_the_panel_apart_from_the_text_and_each_other() {
        for n in [0, 2, 4, 7] {
            let q = choice(n);
            let layout = page_layout(Some(&q));
            assert_eq!(layout.len(), 3 + n);
            for (i, (_, a)) in layout.iter().enumerate() {
                assert!(a.min[0] >= 0.0 && a.max[0] <= 1.0 && a.min[1] >= 0.0 && a.max[1] <= 1.0);
                assert!(a.min[1] > TEXT.max[1], "{a:?} under the text");
                for (_, b) in &layout[i + 1..] {
                    let apart = a.max[0] <= b.min[0]
                        || b.max[0] <= a.min[0]
                        || a.max[1] <= b.min[1]
                        || b.max[1] <= a.min[1];
                    assert!(apart, "{a:?} and {b:?} overlap");
                }
            }
        }
    }

    #[test]
    fn a_choice_is_a_click_on_its_option_and_a_slip_off_it_is_none() {
        let q = choice(2);
        let layout = page_layout(Some(&q));
        let second = layout
            .iter()
            .find(|(b, _)| *b == PageButton::Option(1))
            .unwrap()
            .1;
        let mut page = LessonPage::default();
        assert_eq!(
            click(&mut page, second.centre(), Some(&q)),
            Some(PageAction::Answer(Answer::Choice(1)))
        );
        // Pressed on an option, released on the next button: nothing.
        let next = layout
            .iter()
            .find(|(b, _)| *b == PageButton::Next)
            .unwrap()
            .1;
        let press = |uv, pressed| HeadsetInput::Panel {
            hand: 1,
            uv,
            pressed,
        };
        assert_eq!(page.input(&press(second.centre(), true), Some(&q)), None);
        assert_eq!(page.input(&press(next.centre(), false), Some(&q)), None);
        assert_eq!(
            click(&mut page, next.centre(), Some(&q)),
            Some(PageAction::Next)
        );
        // A pointer that leaves the panel while pressed cancels the press.
        assert_eq!(page.input(&press(next.centre(), true), Some(&q)), None);
        page.input(&HeadsetInput::PanelLeft { hand: 1 }, Some(&q));
        assert_eq!(page.input(&press(next.centre(), false), Some(&q)), None);
    }

    #[test]
    fn tools_answer_only_the_question_they_fit() {
        let mut page = LessonPage::default();
        let point = Question::Point {
            prompt: "where?".into(),
            structure: "tumour".into(),
        };
        let picked = HeadsetInput::Picked([1.0, 2.0, 3.0]);
        assert_eq!(
            page.input(&picked, Some(&point)),
            Some(PageAction::Answer(Answer::Point([1.0, 2.0, 3.0])))
        );
        assert_eq!(page.input(&picked, Some(&choice(2))), None);
        assert_eq!(
            page.input(&HeadsetInput::Measured(20.0), Some(&point)),
            None
        );
        assert_eq!(page.input(&picked, None), None);
    }
}
