//! Playing a lesson: which step is shown, the answers given, their grades and the score, and
//! the results file.

use crate::format::{Lesson, Question};
use glam::DVec3;
use serde::{Deserialize, Serialize};

/// What a student answers.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Answer {
    /// The index of the option chosen.
    Choice(usize),
    /// The LPS point pointed at (mm).
    Point([f64; 3]),
    /// The length measured (mm).
    Measure(f64),
    /// A planned path's entry and target (LPS mm).
    Path { entry: [f64; 3], target: [f64; 3] },
}

/// What grading needs of the lesson's anatomy (its label map, which this crate does not read).
pub trait Anatomy {
    /// The structure at an LPS point (mm), if any.
    fn structure_at(&self, lps: DVec3) -> Option<String>;
    /// The smallest distance (mm) from the cylinder of `diameter_mm` around the segment
    /// `entry`-`target` to the named structure's surface (0 where it enters it); None when the
    /// dataset has no such structure.
    fn clearance_mm(
        &self,
        entry: DVec3,
        target: DVec3,
        diameter_mm: f64,
        structure: &str,
    ) -> Option<f64>;
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Graded {
    pub step: usize,
    pub answer: Answer,
    pub correct: bool,
    pub feedback: String,
}

/// Grade `answer` to `question` against the lesson's `anatomy`.
pub fn grade(question: &Question, answer: &Answer, anatomy: &dyn Anatomy) -> (bool, String) {
    match (question, answer) {
        (
            Question::Choice {
                options,
                answer: right,
                ..
            },
            Answer::Choice(chosen),
        ) => {
            if chosen == right {
                (true, format!("Right: {}.", options[*right]))
            } else {
                let said = options.get(*chosen).map_or("no option", String::as_str);
                (
                    false,
                    format!("Not {said}: the answer is {}.", options[*right]),
                )
            }
        }
        (Question::Point { structure, .. }, Answer::Point(p)) => {
            match anatomy.structure_at(DVec3::from_array(*p)) {
                Some(found) if &found == structure => {
                    (true, format!("Right: that is the {structure}."))
                }
                Some(found) => (false, format!("That is the {found}, not the {structure}.")),
                None => (
                    false,
                    format!("That point is on no labelled structure; look for the {structure}."),
                ),
            }
        }
        (
            Question::Measure {
                value_mm,
                tolerance_mm,
                ..
            },
            Answer::Measure(mm),
        ) => {
            if (mm - value_mm).abs() <= *tolerance_mm {
                (
                    true,
                    format!("Right: {mm:.1} mm (expected {value_mm:.1} ± {tolerance_mm:.1} mm)."),
                )
            } else {
                (
                    false,
                    format!("{mm:.1} mm is off: expected {value_mm:.1} ± {tolerance_mm:.1} mm."),
                )
            }
        }
        (
            Question::Path {
                target: aim,
                tolerance_mm,
                keep_clear,
                margin_mm,
                diameter_mm,
                ..
            },
            Answer::Path { entry, target },
        ) => {
            let (entry, target, aim) = (
                DVec3::from_array(*entry),
                DVec3::from_array(*target),
                DVec3::from_array(*aim),
            );
            let off = target.distance(aim);
            let mut problems = Vec::new();
            if off > *tolerance_mm {
                problems.push(format!(
                    "it ends {off:.1} mm from the target (within {tolerance_mm:.1} mm is needed)"
                ));
            }
            let mut kept = Vec::new();
            for name in keep_clear {
                match anatomy.clearance_mm(entry, target, *diameter_mm, name) {
                    Some(d) if d < *margin_mm => problems.push(format!(
                        "it comes {d:.1} mm from the {name} ({margin_mm:.1} mm is needed)"
                    )),
                    Some(d) => kept.push(format!("{d:.1} mm from the {name}")),
                    None => problems.push(format!("the dataset has no {name} to keep clear of")),
                }
            }
            if problems.is_empty() {
                let clear = if kept.is_empty() {
                    String::new()
                } else {
                    format!(", {}", kept.join(", "))
                };
                (
                    true,
                    format!("Right: the path ends {off:.1} mm from the target{clear}."),
                )
            } else {
                (false, format!("Not yet: {}.", problems.join("; ")))
            }
        }
        _ => (
            false,
            "That kind of answer does not fit this question.".into(),
        ),
    }
}

/// A lesson being played.
#[derive(Clone, Debug)]
pub struct Player {
    pub lesson: Lesson,
    pub current: usize,
    /// The last graded answer of each step with a question.
    pub answers: Vec<Option<Graded>>,
}

impl Player {
    pub fn new(lesson: Lesson) -> Self {
        let answers = vec![None; lesson.steps.len()];
        Self {
            lesson,
            current: 0,
            answers,
        }
    }

    pub fn next_step(&mut self) -> bool {
        let moved = self.current + 1 < self.lesson.steps.len();
        self.current += moved as usize;
        moved
    }

    pub fn back(&mut self) -> bool {
        let moved = self.current > 0;
        self.current -= moved as usize;
        moved
    }

    /// Grade an answer to the current step's question and keep it (a new answer replaces the
    /// old). `None` when the step asks nothing.
    pub fn answer(&mut self, answer: Answer, anatomy: &dyn Anatomy) -> Option<&Graded> {
        let step = self.current;
        let question = self.lesson.steps[step].question.as_ref()?;
        let (correct, feedback) = grade(question, &answer, anatomy);
        self.answers[step] = Some(Graded {
            step,
            answer,
            correct,
            feedback,
        });
        self.answers[step].as_ref()
    }

    /// (right answers, questions).
    pub fn score(&self) -> (usize, usize) {
        let questions = self
            .lesson
            .steps
            .iter()
            .filter(|s| s.question.is_some())
            .count();
        (
            self.answers.iter().flatten().filter(|g| g.correct).count(),
            questions,
        )
    }

    /// The results to save: who, when (UTC), the lesson, every graded answer and the score.
    pub fn results(&self, who: &str, unix_seconds: u64) -> Results {
        let (right, questions) = self.score();
        Results {
            who: who.to_string(),
            when: utc_timestamp(unix_seconds),
            lesson: self.lesson.title.clone(),
            answers: self.answers.iter().flatten().cloned().collect(),
            score: right,
            questions,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Results {
    pub who: String,
    pub when: String,
    pub lesson: String,
    pub answers: Vec<Graded>,
    pub score: usize,
    pub questions: usize,
}

/// Scripted answers (`medxr lesson run --answers`): who answers, and an answer per step.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScriptedAnswers {
    #[serde(default = "ScriptedAnswers::anonymous")]
    pub who: String,
    pub answers: Vec<ScriptedAnswer>,
}

impl ScriptedAnswers {
    fn anonymous() -> String {
        "anonymous".into()
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScriptedAnswer {
    /// The step (from 0) answered.
    pub step: usize,
    #[serde(flatten)]
    pub answer: Answer,
}

/// ISO 8601 UTC time of a Unix timestamp.
pub fn utc_timestamp(unix_seconds: u64) -> String {
    let (days, rest) = ((unix_seconds / 86_400) as i64, unix_seconds % 86_400);
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + (month <= 2) as i64;
    format!(
        "{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}Z",
        rest / 3600,
        (rest / 60) % 60,
        rest % 60
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timestamps_are_utc_calendar_times() {
        assert_eq!(utc_timestamp(0), "1970-01-01T00:00:00Z");
        assert_eq!(utc_timestamp(951_782_400), "2000-02-29T00:00:00Z");
        assert_eq!(utc_timestamp(1_796_300_000), "2026-12-03T12:13:20Z");
    }

    #[test]
    fn scripted_answers_read_as_written() {
        let json = r#"{"who": "student 7", "answers": [{"step": 2, "choice": 1}, {"step": 4, "point": [-80, 0, 40]}, {"step": 5, "measure": 19.5}]}"#;
        let a: ScriptedAnswers = serde_json::from_str(json).unwrap();
        assert_eq!(a.answers[0].answer, Answer::Choice(1));
        assert_eq!(a.answers[1].answer, Answer::Point([-80.0, 0.0, 40.0]));
        assert_eq!(a.answers[2].answer, Answer::Measure(19.5));
    }
}
