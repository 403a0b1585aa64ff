//! Anatomy lessons: the file format (versioned TOML, validated with line and field), grading of
//! quiz answers against a label map, and the player's state and results. The app applies a
//! step's settings to the scene and captures the scene into steps (authoring).

pub mod format;
pub mod headset;
pub mod player;

pub use format::{Lesson, LessonError, Question, Step, parse, to_toml, validate};
pub use player::{Anatomy, Answer, Player, Results, ScriptedAnswers, grade};
