//! Rehearsal recordings: every device frame (head, hands or controllers) and the scene's tool
//! settings, as JSON, replayed through the same gestures and tools as live input.

use crate::input::{DeviceFrame, Placement};
use crate::tools::{Targets, Tool, ToolEvent, Tools};
use glam::DVec3;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The recording format's version.
pub const FORMAT: u32 = 1;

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
    pub frames: Vec<DeviceFrame>,
}

impl Recording {
    pub fn read(path: &Path) -> Result<Self, String> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("{}: cannot read: {e}", path.display()))?;
        let recording: Self = serde_json::from_str(&text)
            .map_err(|e| format!("{}: not a medxr recording: {e}", path.display()))?;
        if recording.format != FORMAT {
            return Err(format!(
                "{}: recording format {} is not {FORMAT}",
                path.display(),
                recording.format
            ));
        }
        if recording.frames.windows(2).any(|w| w[1].time < w[0].time) {
            return Err(format!("{}: frame times go backwards", path.display()));
        }
        Ok(recording)
    }

    pub fn write(&self, path: &Path) -> Result<(), String> {
        let text = serde_json::to_string_pretty(self).expect("plain data");
        std::fs::write(path, text).map_err(|e| format!("cannot write {}: {e}", path.display()))
    }

    /// Every frame through the tools: each event with the time it happened, and the tools after.
    pub fn replay(&self, volume: Option<&medxr_volume::Volume>) -> (Vec<(f64, ToolEvent)>, Tools) {
        let mut tools = Tools::new(self.tool, self.placement);
        let targets = Targets {
            volume,
            iso: self.iso,
            crop: self.crop.map(|[a, b]| (a, b)),
            meshes: Vec::new(),
        };
        let mut events = Vec::new();
        let mut last = self.frames.first().map_or(0.0, |f| f.time);
        for frame in &self.frames {
            let dt = frame.time - last;
            last = frame.time;
            events.extend(
                tools
                    .step(frame, dt, &targets)
                    .into_iter()
                    .map(|e| (frame.time, e)),
            );
        }
        (events, tools)
    }
}
