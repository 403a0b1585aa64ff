//! Broken lessons are reported with the line and field at fault; good ones round-trip.

use medxr_lessons::format::{Vocabulary, step_line};
use medxr_lessons::{Answer, Player, Question, parse, to_toml, validate};

const VOCABULARY: Vocabulary = Vocabulary {
    modes: &["slices", "dvr", "mip", "minip", "average", "iso"],
    presets: &["ct-bone", "ct-lung"],
    windows: &["wide", "lung"],
    views: &["anterior", "left", "superior"],
    projections: &["perspective", "ortho"],
};

const GOOD: &str = r#"format = 1
title = "Lungs"
author = "A. Teacher"

[dataset]
volume = "phantom"

[[step]]
title = "Overview"
narration = "The chest from the front."
mode = "dvr"
preset = "ct-bone"
camera = { view = "anterior", zoom = 1.2 }

[[step]]
narration = "Which side is the tumour on?"
window = "lung"
slices = { axial = 40.0, in_3d = true }
structures = [{ name = "tumour", color = [1.0, 0.0, 0.0] }, { name = "lung" }]
highlight = ["tumour"]
annotations = [{ text = "tumour", at_mm = [-80.0, 0.0, 40.0] }]

[step.question]
kind = "choice"
prompt = "Which lung holds the tumour?"
options = ["left", "right"]
answer = 1

[[step]]
narration = "Point at the tumour."
question = { kind = "point", prompt = "Click the tumour", structure = "tumour" }
advance_after_s = 5.0
"#;

fn structures() -> Vec<String> {
    vec!["lung".into(), "tumour".into()]
}

#[test]
fn a_good_lesson_parses_validates_and_round_trips() {
    let lesson = parse(GOOD).unwrap();
    assert_eq!(lesson.steps.len(), 3);
    assert_eq!(lesson.steps[1].slices.as_ref().unwrap().axial, Some(40.0));
    assert_eq!(
        lesson.steps[1].annotations[0].offset_mm,
        [0.0, 0.0, 40.0],
        "the default leader"
    );
    assert_eq!(validate(&lesson, GOOD, &VOCABULARY, &structures()), vec![]);
    let written = to_toml(&lesson);
    assert_eq!(parse(&written).unwrap(), lesson);
}

#[test]
fn syntax_and_type_errors_name_their_line_and_field() {
    let broken = GOOD.replace("zoom = 1.2", "zoom = \"near\"");
    let e = parse(&broken).unwrap_err();
    assert_eq!(e.line, Some(13));
    assert_eq!(e.field.as_deref(), Some("camera"));
    assert!(e.message.contains("invalid type"), "{e}");

    let misspelt = GOOD.replace("narration = \"Point", "naration = \"Point");
    let e = parse(&misspelt).unwrap_err();
    assert_eq!(e.field.as_deref(), Some("naration"), "{e}");
    assert_eq!(e.line, Some(30), "{e}");
    assert!(e.message.contains("unknown field `naration`"), "{e}");

    let unclosed = GOOD.replace("title = \"Lungs\"", "title = \"Lungs");
    let e = parse(&unclosed).unwrap_err();
    assert_eq!(
        (e.line, e.field.as_deref()),
        (Some(2), Some("title")),
        "{e}"
    );
    assert!(e.to_string().starts_with("line 2, field `title`: "), "{e}");
}

#[test]
fn names_answers_and_structures_are_checked_with_their_lines() {
    let bad = GOOD
        .replace("mode = \"dvr\"", "mode = \"dvx\"")
        .replace("answer = 1", "answer = 2")
        .replace("structure = \"tumour\"", "structure = \"heart\"");
    let lesson = parse(&bad).unwrap();
    let errors = validate(&lesson, &bad, &VOCABULARY, &structures());
    let found: Vec<(Option<usize>, &str)> = errors
        .iter()
        .map(|e| (e.line, e.field.as_deref().unwrap()))
        .collect();
    assert_eq!(
        found,
        vec![
            (Some(11), "step[0].mode"),
            (Some(27), "step[1].question.answer"),
            (Some(31), "step[2].question.structure")
        ]
    );
    assert!(
        errors[0]
            .message
            .contains("\"dvx\" is not one of slices, dvr"),
        "{}",
        errors[0]
    );
    assert_eq!(
        errors[2].message,
        "no structure named \"heart\": the dataset has lung, tumour"
    );
    assert_eq!(step_line(&bad, 1, "question"), Some(23));
    assert_eq!(step_line(&bad, 0, "camera.zoom"), Some(13));
    let future = GOOD.replace("format = 1", "format = 2");
    let e = &validate(
        &parse(&future).unwrap(),
        &future,
        &VOCABULARY,
        &structures(),
    )[0];
    assert_eq!((e.line, e.field.as_deref()), (Some(1), Some("format")));
}

/// A 10 mm tumour at (-80, 0, 40) and a "rib" filling z <= 30 mm.
struct TumourOverRib;

impl medxr_lessons::Anatomy for TumourOverRib {
    fn structure_at(&self, p: glam::DVec3) -> Option<String> {
        (p.distance(glam::DVec3::new(-80.0, 0.0, 40.0)) <= 10.0).then(|| "tumour".to_string())
    }

    fn clearance_mm(
        &self,
        entry: glam::DVec3,
        target: glam::DVec3,
        diameter_mm: f64,
        structure: &str,
    ) -> Option<f64> {
        (structure == "rib").then(|| (entry.z.min(target.z) - 30.0 - diameter_mm / 2.0).max(0.0))
    }
}

#[test]
fn a_path_is_right_when_it_reaches_the_target_and_keeps_the_margin() {
    let question = Question::Path {
        prompt: "Plan a biopsy of the tumour".into(),
        target: [-80.0, 0.0, 40.0],
        tolerance_mm: 3.0,
        keep_clear: vec!["rib".into()],
        margin_mm: 5.0,
        diameter_mm: 2.0,
    };
    let path = |entry_z: f64, target: [f64; 3]| Answer::Path {
        entry: [-80.0, -97.0, entry_z],
        target,
    };
    let (right, feedback) =
        medxr_lessons::grade(&question, &path(45.0, [-80.0, 1.0, 41.0]), &TumourOverRib);
    assert!(right, "{feedback}");
    assert_eq!(
        feedback,
        "Right: the path ends 1.4 mm from the target, 10.0 mm from the rib."
    );
    // 4 mm above the rib with a 2 mm needle: 3 mm, inside the margin.
    let (right, feedback) =
        medxr_lessons::grade(&question, &path(34.0, [-80.0, 0.0, 40.0]), &TumourOverRib);
    assert!(!right);
    assert_eq!(
        feedback,
        "Not yet: it comes 3.0 mm from the rib (5.0 mm is needed)."
    );
    let (right, feedback) =
        medxr_lessons::grade(&question, &path(45.0, [-80.0, 0.0, 50.0]), &TumourOverRib);
    assert!(!right);
    assert!(
        feedback.contains("ends 10.0 mm from the target"),
        "{feedback}"
    );
    assert!(!medxr_lessons::grade(&question, &Answer::Measure(1.0), &TumourOverRib).0);
}

#[test]
fn the_player_grades_right_and_wrong_answers_and_keeps_the_score() {
    let mut player = Player::new(parse(GOOD).unwrap());
    let at = TumourOverRib;
    assert!(
        player.answer(Answer::Choice(0), &at).is_none(),
        "step 0 asks nothing"
    );
    assert!(player.next_step());
    let graded = player.answer(Answer::Choice(0), &at).unwrap();
    assert!(!graded.correct);
    assert_eq!(graded.feedback, "Not left: the answer is right.");
    assert!(
        player.answer(Answer::Choice(1), &at).unwrap().correct,
        "a new answer replaces the old"
    );
    player.next_step();
    assert!(
        !player
            .answer(Answer::Point([80.0, 0.0, 40.0]), &at)
            .unwrap()
            .correct
    );
    assert_eq!(player.score(), (1, 2));
    assert!(
        player
            .answer(Answer::Point([-75.0, 2.0, 41.0]), &at)
            .unwrap()
            .correct
    );
    assert!(!player.next_step(), "the last step");
    let results = player.results("student", 0);
    assert_eq!(
        (results.score, results.questions, results.when.as_str()),
        (2, 2, "1970-01-01T00:00:00Z")
    );
    let measure = Question::Measure {
        prompt: "d".into(),
        value_mm: 20.0,
        tolerance_mm: 2.0,
    };
    assert!(medxr_lessons::grade(&measure, &Answer::Measure(21.5), &at).0);
    assert!(!medxr_lessons::grade(&measure, &Answer::Measure(17.9), &at).0);
}
