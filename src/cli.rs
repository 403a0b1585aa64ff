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

    /// Volume to open (.nrrd, .nhdr, .nii, .nii.gz); omit for the embedded phantom.
    pub path: Option<PathBuf>,

    /// Frame of a 4D image (0-based).
    #[arg(long, default_value_t = 0)]
    pub frame: usize,

    /// View to start in.
    #[arg(long, value_enum, default_value_t = StandardView::Anterior)]
    pub view: StandardView,

    /// Camera projection to start with.
    #[arg(long, value_enum, default_value_t = ProjectionKind::Perspective)]
    pub projection: ProjectionKind,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Print a volume's geometry (LPS, as SimpleITK reports it) and value statistics.
    Info(InfoArgs),
    /// Render the volume to a PNG with no window or display (Vulkan, e.g. Mesa's lavapipe on the CPU).
    Render(RenderArgs),
}

#[derive(clap::Args, Debug)]
pub struct RenderArgs {
    /// Volume to render; omit for the embedded phantom.
    pub path: Option<PathBuf>,

    /// Frame of a 4D image (0-based).
    #[arg(long, default_value_t = 0)]
    pub frame: usize,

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

#[derive(clap::Args, Debug)]
pub struct InfoArgs {
    /// Volume file (.nrrd, .nhdr, .nii, .nii.gz, .hdr); omit for the embedded phantom.
    pub path: Option<PathBuf>,

    /// Frame of a 4D image (0-based).
    #[arg(long, default_value_t = 0)]
    pub frame: usize,

    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,

    /// Report the physical value at voxel index i,j,k (repeatable).
    #[arg(long, value_name = "I,J,K")]
    pub probe: Vec<String>,
}
