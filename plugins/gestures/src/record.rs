//! Rehearsal recordings: every device frame (head, hands or controllers) and the scene's tool
//! settings, as JSON, replayed through the same gestures and tools as live input.

use crate::input::{DeviceFrame, Placement};
use crate::tools::{Handle, Targets, Tool, ToolEvent, Tools};
use glam::DVec3;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The recording format's version.
pub const FORMAT: u32 = 1;

/// Plays a recording back in real time: the frames due by each moment, each once.
#[derive(Clone, Debug)]
pub struct Player {
    pub recording: Recording,
    next: usize,
}

impl Player {
    pub fn new(recording: Recording) -> Self {
        Self { recording, next: 0 }
    }

    /// The frames whose time has come `elapsed` seconds after the start (not given before).
    pub fn due(&mut self, elapsed: f64) -> &[DeviceFrame] {
        let frames = &self.recording.frames;
        let t0 = frames.first().map_or(0.0, |f| f.time);
        let from = self.next;
        while self.next < frames.len() && frames[self.next].time - t0 <= elapsed {
            self.next += 1;
        }
        &frames[from..self.next]
    }

    pub fn finished(&self) -> bool {
        self.next >= self.recording.frames.len()
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Recording {
    pub format: u32,
    pub description: String,
    /// The tool selects use, and how the pointer hits the volume.
    pub tool: Tool,
    pub iso: f64,
    /// Crop box (LPS mm, low and high corners) the volume picks stay in.
    pub crop: Option<[DVec3; 2]>,
    /// The scene object's placement when the recording starts.
    pub placement: Placement,
    /// The procedure rehearsed, for the path, burr and implant tools.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rehearsal: Option<Rehearsal>,
    /// Recorded in a headset: the panel was on the left hand (its presses replay too).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub panel: bool,
    pub frames: Vec<DeviceFrame>,
}

/// What a rehearsal recording's tools work with: the path's diameter and margin, the burr's
/// diameter, the blade's size and the structures they must not remove, an implant and where it
/// starts.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Rehearsal {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub path_diameter_mm: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub margin_mm: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub burr_diameter_mm: Option<f64>,
    /// The blade's depth, width and thickness.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub blade_mm: Option<[f64; 3]>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub protect: Vec<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub implant: Option<RecordedImplant>,
}

/// An implant a hand moves: its model file (relative to the recording's folder) and its pose
/// when the recording starts, model mm to LPS mm (`rotation * p + translation`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecordedImplant {
    pub model: String,
    pub rotation: glam::DQuat,
    pub translation: DVec3,
}

/// A recording that cannot be read or written: the file and what is wrong.
#[derive(Debug, thiserror::Error)]
#[error("{}: {problem}", path.display())]
pub struct RecordingError {
    pub path: std::path::PathBuf,
    #[source]
    pub problem: Problem,
}

impl RecordingError {
    fn new(path: &Path, problem: Problem) -> Self {
        Self {
            path: path.to_path_buf(),
            problem,
        }
    }
}

/// What is wrong with a recording file.
#[derive(Debug, thiserror::Error)]
pub enum Problem {
    #[error("cannot read")]
    Read(#[source] std::io::Error),
    #[error("not a medxr recording")]
    NotARecording(#[source] serde_json::Error),
    #[error("recording format {0} is not {FORMAT}")]
    Format(u32),
    #[error("frame times go backwards")]
    TimeGoesBack,
    #[error("cannot write")]
    Write(#[source] std::io::Error),
}

medxr_volume::error_messages!(RecordingError);

impl Recording {
    pub fn read(path: &Path) -> Result<Self, RecordingError> {
        let fail = |problem| RecordingError::new(path, problem);
        let text = std::fs::read_to_string(path).map_err(|e| fail(Problem::Read(e)))?;
        Self::from_json(&text).map_err(fail)
    }

    /// A recording from its JSON text, checked as [`Recording::read`] checks a file.
    pub fn from_json(text: &str) -> Result<Self, Problem> {
        let recording: Self = serde_json::from_str(text).map_err(Problem::NotARecording)?;
        if recording.format != FORMAT {
            return Err(Problem::Format(recording.format));
        }
        if recording.frames.windows(2).any(|w| w[1].time < w[0].time) {
            return Err(Problem::TimeGoesBack);
        }
        Ok(recording)
    }

    pub fn write(&self, path: &Path) -> Result<(), RecordingError> {
        let text = serde_json::to_string_pretty(self).expect("plain data");
        std::fs::write(path, text).map_err(|e| RecordingError::new(path, Problem::Write(e)))
    }

    /// The recording with its implant's model file (relative to the recording's folder)
    /// resolved against `folder`, the folder it was read from.
    pub fn with_files_from(mut self, folder: &Path) -> Self {
        if let Some(implant) = self.rehearsal.as_mut().and_then(|r| r.implant.as_mut()) {
            implant.model = folder.join(&implant.model).display().to_string();
        }
        self
    }

    /// Every frame through the tools: each event with the time it happened, and the tools after.
    pub fn replay(&self, volume: Option<&medxr_volume::Volume>) -> (Vec<(f64, ToolEvent)>, Tools) {
        let mut events = Vec::new();
        let tools = self.replay_with(volume, Vec::new(), |time, frame_events| {
            events.extend(frame_events.iter().map(|e| (time, e.clone())));
            None
        });
        (events, tools)
    }

    /// The tools as the recording began: its tool, the scene's placement, the panel when it was
    /// recorded in a headset.
    pub fn tools(&self) -> Tools {
        let mut tools = Tools::new(self.tool, self.placement);
        if self.panel {
            tools.panel = Some(crate::panel::Panel::on_left_hand());
        }
        tools
    }

    /// Every frame through the tools with `handles` to grab (an implant's, say): after each
    /// frame `after_frame` gets its time and events and may move the handles (a grabbed implant
    /// is where the hand left it). The tools after the last frame.
    pub fn replay_with(
        &self,
        volume: Option<&medxr_volume::Volume>,
        handles: Vec<Handle>,
        mut after_frame: impl FnMut(f64, &[ToolEvent]) -> Option<Vec<Handle>>,
    ) -> Tools {
        self.replay_from(self.tools(), volume, handles, |time, events, _| {
            after_frame(time, events)
        })
    }

    /// [`replay_with`](Self::replay_with) from `tools` as given, `after_frame` also changing
    /// them for the frames to come (a lesson takes up the tool each step's question needs).
    pub fn replay_from(
        &self,
        mut tools: Tools,
        volume: Option<&medxr_volume::Volume>,
        handles: Vec<Handle>,
        mut after_frame: impl FnMut(f64, &[ToolEvent], &mut Tools) -> Option<Vec<Handle>>,
    ) -> Tools {
        let mut targets = Targets {
            volume,
            iso: self.iso,
            crop: self.crop.map(|[a, b]| (a, b)),
            removed: None,
            meshes: Vec::new(),
            handles,
        };
        let mut last = self.frames.first().map_or(0.0, |f| f.time);
        for frame in &self.frames {
            let dt = frame.time - last;
            last = frame.time;
            let events = tools.step(frame, dt, &targets);
            if let Some(moved) = after_frame(frame.time, &events, &mut tools) {
                targets.handles = moved;
            }
        }
        tools
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::input::{HandSource, Pose};

    #[test]
    fn a_player_hands_out_each_frame_once_when_its_time_comes_and_recordings_round_trip() {
        let frames: Vec<DeviceFrame> = (0..10)
            .map(|n| DeviceFrame {
                time: 5.0 + n as f64 * 0.1,
                head: Pose::IDENTITY,
                left: HandSource::Absent,
                right: HandSource::Absent,
            })
            .collect();
        let recording = Recording {
            format: FORMAT,
            description: "test".into(),
            tool: Tool::Ruler,
            iso: 300.0,
            crop: None,
            placement: Placement::default(),
            rehearsal: None,
            panel: false,
            frames,
        };
        let dir = std::env::temp_dir().join(format!("medxr-recording-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("r.json");
        recording.write(&path).unwrap();
        assert_eq!(Recording::read(&path).unwrap(), recording);
        let mut player = Player::new(recording.clone());
        assert_eq!(player.due(0.0).len(), 1);
        assert_eq!(player.due(0.25).len(), 2);
        assert_eq!(player.due(0.25).len(), 0);
        assert!(!player.finished());
        assert_eq!(player.due(10.0).len(), 7);
        assert!(player.finished());
        let mut backwards = recording;
        backwards.frames.swap(0, 1);
        backwards.write(&path).unwrap();
        let e = Recording::read(&path).unwrap_err();
        assert_eq!(
            e.to_string(),
            format!("{}: frame times go backwards", path.display())
        );
        let missing = dir.join("missing.json");
        let e = Recording::read(&missing).unwrap_err();
        assert!(matches!(e.problem, Problem::Read(_)), "{e:?}");
        assert!(
            String::from(e).starts_with(&format!("{}: cannot read: ", missing.display())),
            "the cause follows on the line"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
