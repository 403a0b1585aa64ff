//! The lesson player in the headset, as plain steps the XR session and the headless replay share:
//! the tools' events become the lesson page's input, its actions move the player or answer, and
//! each step's question picks the tool that answers it.

use medxr_gestures::record::Recording;
use medxr_gestures::tools::{Tool, ToolEvent, Tools};
use medxr_lessons::headset::{HeadsetInput, LessonPage, PageAction};
use medxr_lessons::{Anatomy, Player, Question};

/// The tool's event as the lesson page takes it.
pub fn headset_input(event: &ToolEvent) -> Option<HeadsetInput> {
    let hand =
        |h: &medxr_gestures::tools::Hand| usize::from(*h == medxr_gestures::tools::Hand::Right);
    Some(match event {
        ToolEvent::Panel {
            hand: h,
            uv,
            pressed,
        } => HeadsetInput::Panel {
            hand: hand(h),
            uv: *uv,
            pressed: *pressed,
        },
        ToolEvent::PanelLeft { hand: h } => HeadsetInput::PanelLeft { hand: hand(h) },
        ToolEvent::Picked { lps, .. } => HeadsetInput::Picked(lps.to_array()),
        ToolEvent::Distance { mm, .. } => HeadsetInput::Measured(*mm),
        ToolEvent::PathPlanned { entry, target } => HeadsetInput::PathPlanned {
            entry: entry.to_array(),
            target: target.to_array(),
        },
        _ => return None,
    })
}

/// The tool a step's question is answered with (none: the tool stays as the user left it).
fn tool_for(question: Option<&Question>) -> Option<Tool> {
    match question? {
        Question::Point { .. } => Some(Tool::Pick),
        Question::Measure { .. } => Some(Tool::Ruler),
        Question::Path { .. } => Some(Tool::Path),
        Question::Choice { .. } => None,
    }
}

/// Take up the tool `question` is answered with (the picks of another tool are dropped).
pub fn take_up_tool(tools: &mut Tools, question: Option<&Question>) {
    if let Some(tool) = tool_for(question)
        && tools.tool != tool
    {
        tools.tool = tool;
        tools.picks.clear();
    }
}

/// What an action did to a player graded here: a line for the log, if anything happened.
pub fn apply_locally(
    player: &mut Player,
    action: PageAction,
    anatomy: &dyn Anatomy,
) -> Option<String> {
    match action {
        PageAction::Back => player.back().then(|| step_line(player)),
        PageAction::Next => player.next_step().then(|| step_line(player)),
        PageAction::Tools => Some("the tool page".into()),
        PageAction::Answer(answer) => {
            let graded = player.answer(answer, anatomy)?;
            Some(format!(
                "step {} answer: {} {}",
                graded.step + 1,
                if graded.correct { "right" } else { "wrong" },
                graded.feedback
            ))
        }
    }
}

pub fn step_line(player: &Player) -> String {
    player.lesson.step_heading(player.current)
}

/// A headset recording of a lesson replayed through the tools on `volume`, the lesson page
/// taking their events: each step reached and each answer graded, with its time, then the score.
pub fn replay(
    player: &mut Player,
    recording: &Recording,
    volume: &medxr_volume::Volume,
    anatomy: &dyn Anatomy,
) -> Vec<String> {
    let question = |player: &Player| player.lesson.steps[player.current].question.clone();
    let mut tools = recording.tools();
    take_up_tool(&mut tools, question(player).as_ref());
    let mut page = LessonPage::default();
    let mut lines = vec![format!("{:7.2} s  {}", 0.0, step_line(player))];
    recording.replay_from(tools, Some(volume), Vec::new(), |time, events, tools| {
        for event in events {
            let action = headset_input(event)
                .and_then(|input| page.input(&input, question(player).as_ref()));
            if let Some(line) = action.and_then(|a| apply_locally(player, a, anatomy)) {
                lines.push(format!("{time:7.2} s  {line}"));
            }
        }
        take_up_tool(tools, question(player).as_ref());
        None
    });
    let (right, questions) = player.score();
    lines.push(format!("score {right}/{questions}"));
    lines
}
