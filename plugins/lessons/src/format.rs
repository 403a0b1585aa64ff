//! The lesson file: TOML, versioned by `format`. Each step sets part of the scene (what it leaves
//! out stays as the step before left it) and may ask a question. Errors name the line and field.

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The format version this medxr reads and writes.
pub const FORMAT: u32 = 1;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Lesson {
    pub format: u32,
    pub title: String,
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub author: String,
    pub dataset: Dataset,
    #[serde(rename = "step")]
    pub steps: Vec<Step>,
}

impl Lesson {
    /// `step N/M: TITLE` for step `index` (from 0), as players and the classroom print it.
    pub fn step_heading(&self, index: usize) -> String {
        let title = self.steps.get(index).map_or("", |s| s.title.as_str());
        format!(
            "step {}/{}{}{title}",
            index + 1,
            self.steps.len(),
            if title.is_empty() { "" } else { ": " }
        )
    }
}

/// What the lesson is about: a volume and the label map naming its structures.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Dataset {
    /// `"phantom"` for the embedded phantom (its labels come with it), or a path relative to
    /// the lesson file.
    pub volume: String,
    /// A label map (`.seg.nrrd`, NIfTI, NRRD) on the volume's grid, relative to the lesson file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub labels: Option<String>,
}

impl Dataset {
    pub fn is_phantom(&self) -> bool {
        self.volume == "phantom"
    }

    /// The volume's path, resolved against the lesson file's folder (`None` for the phantom).
    pub fn volume_path(&self, lesson_dir: &Path) -> Option<PathBuf> {
        (!self.is_phantom()).then(|| lesson_dir.join(&self.volume))
    }

    pub fn labels_path(&self, lesson_dir: &Path) -> Option<PathBuf> {
        self.labels.as_ref().map(|l| lesson_dir.join(l))
    }
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Step {
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub title: String,
    pub narration: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera: Option<Camera>,
    /// `slices`, `dvr`, `mip`, `minip`, `average` or `iso`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mode: Option<String>,
    /// A transfer-function preset (`ct-bone`, `ct-lung`, ...).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub preset: Option<String>,
    /// Iso value (physical units) of the `iso` mode.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub iso: Option<f64>,
    /// Slice window: a preset name (`wide`, `lung`, `mediastinum`, `bone`, `brain`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub window: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub slices: Option<Slices>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub crop: Option<Crop>,
    /// The structures shown (on the slices and as surfaces); `[]` hides them all.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub structures: Option<Vec<StructureStyle>>,
    /// Structures drawn at full opacity while the others are dimmed.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub highlight: Vec<String>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub annotations: Vec<Annotation>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub question: Option<Question>,
    /// Move on by itself after this many seconds (otherwise the user presses next).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub advance_after_s: Option<f64>,
}

/// Where the camera looks from: a standard view, or the exact pose an author captured.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Camera {
    /// `anterior`, `posterior`, `left`, `right`, `superior` or `inferior`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub view: Option<String>,
    /// Orbit rotation as a quaternion (x, y, z, w) in the viewer's frame; replaces `view`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rotation: Option<[f32; 4]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub zoom: Option<f32>,
    /// The point looked at, LPS mm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub focus_mm: Option<[f64; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub projection: Option<String>,
}

/// Positions (mm along each plane's normal) of the standard planes, and whether they show in 3D.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Slices {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub axial: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub coronal: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sagittal: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub in_3d: Option<bool>,
}

/// Crop box as fractions of the volume's extent along i, j, k.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Crop {
    pub min: [f64; 3],
    pub max: [f64; 3],
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StructureStyle {
    pub name: String,
    /// sRGB in [0, 1]; the label map's colour when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub color: Option<[f32; 3]>,
    /// Opacity over the slices in [0, 1] (default 1, times the overlay's opacity).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub opacity: Option<f32>,
}

/// A 3D label: `text` at `offset_mm` from the point `at_mm` (LPS), joined to it by a leader line.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Annotation {
    pub text: String,
    pub at_mm: [f64; 3],
    #[serde(default = "Annotation::default_offset")]
    pub offset_mm: [f64; 3],
}

impl Annotation {
    fn default_offset() -> [f64; 3] {
        [0.0, 0.0, 40.0]
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Question {
    /// Pick one option; `answer` is its index (from 0).
    Choice {
        prompt: String,
        options: Vec<String>,
        answer: usize,
    },
    /// Point at a structure; checked against the label map at the point.
    Point { prompt: String, structure: String },
    /// Measure a length in mm, right within the tolerance.
    Measure {
        prompt: String,
        value_mm: f64,
        tolerance_mm: f64,
    },
    /// Plan a straight path (a needle, a drill): right when it ends within `tolerance_mm` of
    /// `target` (LPS mm) and its cylinder of `diameter_mm` keeps `margin_mm` from each of the
    /// `keep_clear` structures.
    Path {
        prompt: String,
        target: [f64; 3],
        tolerance_mm: f64,
        #[serde(default)]
        keep_clear: Vec<String>,
        #[serde(default)]
        margin_mm: f64,
        #[serde(default = "Question::default_path_diameter")]
        diameter_mm: f64,
    },
}

impl Question {
    pub fn prompt(&self) -> &str {
        match self {
            Self::Choice { prompt, .. }
            | Self::Point { prompt, .. }
            | Self::Measure { prompt, .. }
            | Self::Path { prompt, .. } => prompt,
        }
    }

    /// An 18 G biopsy needle.
    fn default_path_diameter() -> f64 {
        1.2
    }
}

/// A problem in a lesson file, with the line (1-based) and field it is at when known.
#[derive(Clone, Debug, PartialEq)]
pub struct LessonError {
    pub line: Option<usize>,
    pub field: Option<String>,
    pub message: String,
}

impl std::fmt::Display for LessonError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match (&self.line, &self.field) {
            (Some(l), Some(k)) => write!(f, "line {l}, field `{k}`: {}", self.message),
            (Some(l), None) => write!(f, "line {l}: {}", self.message),
            (None, Some(k)) => write!(f, "field `{k}`: {}", self.message),
            (None, None) => write!(f, "{}", self.message),
        }
    }
}

/// Parse a lesson. Syntax and type errors come back with their line and the key there.
pub fn parse(source: &str) -> Result<Lesson, LessonError> {
    toml::from_str::<Lesson>(source).map_err(|e| {
        let line = e
            .span()
            .map(|s| source[..s.start.min(source.len())].matches('\n').count() + 1);
        let field = line
            .and_then(|l| key_on_line(source, l))
            .or_else(|| quoted_field(e.message()));
        LessonError {
            line,
            field,
            message: e.message().trim().to_string(),
        }
    })
}

/// The key a `key = value` line sets, or the table a `[table]` line opens.
fn key_on_line(source: &str, line: usize) -> Option<String> {
    let text = source.lines().nth(line - 1)?.trim();
    if let Some(header) = text.strip_prefix('[') {
        return Some(
            header
                .trim_matches(|c| c == '[' || c == ']')
                .trim()
                .to_string(),
        );
    }
    let (key, _) = text.split_once('=')?;
    Some(key.trim().to_string())
}

/// The field serde names in "missing field `x`" or "unknown field `x`".
fn quoted_field(message: &str) -> Option<String> {
    let start = message.find('`')? + 1;
    let end = start + message[start..].find('`')?;
    Some(message[start..end].to_string())
}

/// The line where `field` of step `step` (from 0) is set, or the step's header line. A dotted
/// field (`question.answer`) is looked for inside its table, inline or not.
pub fn step_line(source: &str, step: usize, field: &str) -> Option<usize> {
    let lines: Vec<&str> = source.lines().collect();
    let headers: Vec<usize> = lines
        .iter()
        .enumerate()
        .filter(|(_, l)| l.trim() == "[[step]]")
        .map(|(n, _)| n)
        .collect();
    let start = *headers.get(step)?;
    let end = headers.get(step + 1).copied().unwrap_or(lines.len());
    let sets = |line: &str, key: &str| {
        let t = line.trim();
        t.starts_with(&format!("{key} "))
            || t.starts_with(&format!("{key}="))
            || t == format!("[step.{key}]")
            || t.starts_with(&format!("[[step.{key}]]"))
    };
    let (table, sub) = match field.split_once('.') {
        Some((table, sub)) => (table, Some(sub)),
        None => (field, None),
    };
    let Some(at) = (start + 1..end).find(|&n| sets(lines[n], table)) else {
        return Some(start + 1);
    };
    let Some(sub) = sub else { return Some(at + 1) };
    if lines[at].contains(&format!("{sub} =")) || lines[at].contains(&format!("{sub}=")) {
        return Some(at + 1);
    }
    Some((at + 1..end).find(|&n| sets(lines[n], sub)).unwrap_or(at) + 1)
}

/// The first line (1-based) that starts with `key`: where a top-level or dataset key is set.
pub fn key_line(source: &str, key: &str) -> Option<usize> {
    source
        .lines()
        .position(|l| l.trim_start().starts_with(key))
        .map(|n| n + 1)
}

/// Names medxr knows for the fields that take one of a set of names.
pub struct Vocabulary<'a> {
    pub modes: &'a [&'a str],
    pub presets: &'a [&'a str],
    pub windows: &'a [&'a str],
    pub views: &'a [&'a str],
    pub projections: &'a [&'a str],
}

/// Check what parsing cannot: the version, names against `vocabulary` and the dataset's
/// `structures`, answers against their options, ranges. Every problem is reported.
pub fn validate(
    lesson: &Lesson,
    source: &str,
    vocabulary: &Vocabulary,
    structures: &[String],
) -> Vec<LessonError> {
    let mut errors = Vec::new();
    let top_line = |key: &str| key_line(source, key);
    if lesson.format != FORMAT {
        errors.push(LessonError {
            line: top_line("format"),
            field: Some("format".into()),
            message: format!(
                "format {} is not {FORMAT}, the version this medxr reads",
                lesson.format
            ),
        });
    }
    if lesson.steps.is_empty() {
        errors.push(LessonError {
            line: None,
            field: Some("step".into()),
            message: "the lesson has no steps".into(),
        });
    }
    for (n, step) in lesson.steps.iter().enumerate() {
        let mut fail = |field: &str, located: &str, message: String| {
            errors.push(LessonError {
                line: step_line(source, n, located),
                field: Some(format!("step[{n}].{field}")),
                message,
            });
        };
        let one_of = |value: &str, names: &[&str]| names.contains(&value);
        if let Some(mode) = step
            .mode
            .as_deref()
            .filter(|m| !one_of(m, vocabulary.modes))
        {
            fail(
                "mode",
                "mode",
                format!("{mode:?} is not one of {}", vocabulary.modes.join(", ")),
            );
        }
        if let Some(preset) = step
            .preset
            .as_deref()
            .filter(|p| !one_of(p, vocabulary.presets))
        {
            fail(
                "preset",
                "preset",
                format!("{preset:?} is not one of {}", vocabulary.presets.join(", ")),
            );
        }
        if let Some(window) = step
            .window
            .as_deref()
            .filter(|w| !one_of(w, vocabulary.windows))
        {
            fail(
                "window",
                "window",
                format!("{window:?} is not one of {}", vocabulary.windows.join(", ")),
            );
        }
        if let Some(camera) = &step.camera {
            if let Some(view) = camera
                .view
                .as_deref()
                .filter(|v| !one_of(v, vocabulary.views))
            {
                fail(
                    "camera.view",
                    "camera.view",
                    format!("{view:?} is not one of {}", vocabulary.views.join(", ")),
                );
            }
            if let Some(p) = camera
                .projection
                .as_deref()
                .filter(|p| !one_of(p, vocabulary.projections))
            {
                fail(
                    "camera.projection",
                    "camera.projection",
                    format!("{p:?} is not one of {}", vocabulary.projections.join(", ")),
                );
            }
            if camera.zoom.is_some_and(|z| !(0.1..=50.0).contains(&z)) {
                fail(
                    "camera.zoom",
                    "camera.zoom",
                    "zoom must be between 0.1 and 50".into(),
                );
            }
            if camera
                .rotation
                .is_some_and(|q| (q.iter().map(|c| c * c).sum::<f32>().sqrt() - 1.0).abs() > 1e-3)
            {
                fail(
                    "camera.rotation",
                    "camera.rotation",
                    "rotation must be a unit quaternion (x, y, z, w)".into(),
                );
            }
        }
        if let Some(crop) = &step.crop
            && (0..3).any(|a| {
                !(0.0..=1.0).contains(&crop.min[a])
                    || !(0.0..=1.0).contains(&crop.max[a])
                    || crop.min[a] >= crop.max[a]
            })
        {
            fail("crop", "crop", "each axis needs 0 <= min < max <= 1".into());
        }
        if step
            .structures
            .iter()
            .flatten()
            .any(|s| s.opacity.is_some_and(|o| !(0.0..=1.0).contains(&o)))
        {
            fail(
                "structures",
                "structures",
                "opacity must be between 0 and 1".into(),
            );
        }
        let mut named: Vec<(&str, &str)> = step
            .structures
            .iter()
            .flatten()
            .map(|s| ("structures", s.name.as_str()))
            .collect();
        named.extend(step.highlight.iter().map(|h| ("highlight", h.as_str())));
        if let Some(Question::Point { structure, .. }) = &step.question {
            named.push(("question.structure", structure.as_str()));
        }
        if let Some(Question::Path { keep_clear, .. }) = &step.question {
            named.extend(
                keep_clear
                    .iter()
                    .map(|s| ("question.keep_clear", s.as_str())),
            );
        }
        for (field, name) in named {
            if !structures.iter().any(|s| s == name) {
                let known = if structures.is_empty() {
                    "the dataset has no label map".to_string()
                } else {
                    format!("the dataset has {}", structures.join(", "))
                };
                fail(
                    field,
                    field,
                    format!("no structure named {name:?}: {known}"),
                );
            }
        }
        match &step.question {
            Some(Question::Choice {
                options, answer, ..
            }) if *answer >= options.len() => {
                fail(
                    "question.answer",
                    "question.answer",
                    format!(
                        "answer {answer} is not an option (0 to {})",
                        options.len().saturating_sub(1)
                    ),
                );
            }
            Some(Question::Choice { options, .. }) if options.len() < 2 => {
                fail(
                    "question.options",
                    "question.options",
                    "a choice needs at least two options".into(),
                );
            }
            Some(Question::Path {
                target,
                tolerance_mm,
                margin_mm,
                diameter_mm,
                ..
            }) => {
                let checks = [
                    (
                        target.iter().all(|v| v.is_finite()),
                        "question.target",
                        "the target must be three finite numbers (LPS mm)",
                    ),
                    (
                        *tolerance_mm > 0.0,
                        "question.tolerance_mm",
                        "the tolerance must be positive",
                    ),
                    (
                        *margin_mm >= 0.0,
                        "question.margin_mm",
                        "the margin must not be negative",
                    ),
                    (
                        *diameter_mm >= 0.0,
                        "question.diameter_mm",
                        "the diameter must not be negative",
                    ),
                ];
                for (ok, field, problem) in checks {
                    if !ok {
                        fail(field, field, problem.into());
                    }
                }
            }
            Some(Question::Measure { tolerance_mm, .. }) if !(*tolerance_mm > 0.0) => {
                fail(
                    "question.tolerance_mm",
                    "question.tolerance_mm",
                    "the tolerance must be positive".into(),
                );
            }
            _ => {}
        }
        if step.advance_after_s.is_some_and(|s| !(s > 0.0)) {
            fail(
                "advance_after_s",
                "advance_after_s",
                "must be a positive number of seconds".into(),
            );
        }
    }
    errors
}

/// The lesson as TOML, in the layout `parse` reads (what authoring saves).
pub fn to_toml(lesson: &Lesson) -> String {
    toml::to_string(lesson).expect("a lesson always serialises")
}
