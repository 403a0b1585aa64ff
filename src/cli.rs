//! Command line: subcommands, flags and their help text.

use crate::camera::{ProjectionKind, StandardView};
use clap::{Parser, Subcommand};
use std::path::PathBuf;

/// medxr: CT/MRI volumes in 3D, on the desktop, headless and (later) in VR/AR.
///
/// With no subcommand, opens the desktop viewer. With no PATH, shows the embedded chest CT phantom.
#[derive(Parser, Debug)]
#[command(name = "medxr", version, args_conflicts_with_subcommands = true)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,

    /// Volume to open (a DICOM folder, .nii/.nii.gz or .nrrd); omit for the embedded phantom.
    pub path: Option<PathBuf>,

    /// View to start in.
    #[arg(long, value_enum, default_value_t = StandardView::Anterior)]
    pub view: StandardView,

    /// Camera projection to start with.
    #[arg(long, value_enum, default_value_t = ProjectionKind::Perspective)]
    pub projection: ProjectionKind,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Render the volume to a PNG with no window or display (Vulkan, e.g. Mesa's lavapipe on the CPU).
    Render(RenderArgs),
}

#[derive(clap::Args, Debug)]
pub struct RenderArgs {
    /// Volume to render; omit for the embedded phantom.
    pub path: Option<PathBuf>,

    /// PNG file to write.
    #[arg(long)]
    pub out: PathBuf,

    /// Image width in pixels.
    #[arg(long, default_value_t = 1024)]
    pub width: u32,

    /// Image height in pixels.
    #[arg(long, default_value_t = 1024)]
    pub height: u32,

    /// Where the viewer stands relative to the patient.
    #[arg(long, value_enum, default_value_t = StandardView::Anterior)]
    pub view: StandardView,

    /// Camera projection.
    #[arg(long, value_enum, default_value_t = ProjectionKind::Perspective)]
    pub projection: ProjectionKind,
}
