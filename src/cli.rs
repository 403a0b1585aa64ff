//! Command line: subcommands, flags and their help text.

use crate::scene::VolumeStyle;
use crate::scene::camera::{ProjectionKind, StandardView};
use clap::builder::{PossibleValuesParser, TypedValueParser};
use clap::{Parser, Subcommand};
use medxr_mesh::pipelines::Pipeline;
use medxr_rendering::{GradientOperator, Mode, Preset};
use std::path::PathBuf;

/// medxr: CT/MRI volumes, surfaces, beams and lessons in VR/AR (OpenXR), on the desktop and headless.
///
/// With no subcommand, opens the desktop viewer. With no PATH, shows the embedded chest CT phantom.
#[derive(Parser, Debug)]
#[command(name = "medxr", version, args_conflicts_with_subcommands = true)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,

    #[command(flatten)]
    pub source: SourceArgs,

    /// View to start in.
    #[arg(long, value_parser = one_of(&StandardView::ALL, StandardView::name), default_value = "anterior")]
    pub view: StandardView,

    /// Camera projection to start with.
    #[arg(long, value_parser = one_of(&ProjectionKind::ALL, ProjectionKind::name), default_value = "perspective")]
    pub projection: ProjectionKind,

    /// A label map (e.g. a Slicer .seg.nrrd) or dose volume to draw over the slices.
    #[arg(long)]
    pub overlay: Option<PathBuf>,

    /// A segmentation to edit (.seg.nrrd, or a label map in NIfTI/NRRD) on the volume's grid.
    /// It is never written over: save under another name.
    #[arg(long)]
    pub segmentation: Option<PathBuf>,

    /// Start in VR/AR through OpenXR when a runtime is present; otherwise say why in one line and
    /// continue on the desktop.
    #[arg(long)]
    pub xr: bool,

    /// An RTPLAN whose beams to show with the volume (field, light field, SSD, beam's-eye DRR).
    #[arg(long)]
    pub plan: Option<PathBuf>,

    /// An RTSTRUCT: every ROI as a surface in its colour (toggled in the Dose & structures
    /// window, with its DVH when there is a dose); its EXTERNAL/BODY ROI is the skin for SSD and
    /// the light field, and its contours are projected in the beam's-eye view.
    #[arg(long)]
    pub structures: Option<PathBuf>,

    /// An RTDOSE grid: a colour wash and isodose lines on the slices, isodose surfaces in 3D,
    /// the dose under the pointer and, with --structures, dose-volume histograms.
    #[arg(long, conflicts_with = "overlay")]
    pub dose: Option<PathBuf>,

    /// The prescription (Gy) isodose percentages refer to [default: the plan's target
    /// prescription].
    #[arg(long, value_name = "GY")]
    pub prescription: Option<f64>,

    /// Go on when the structure set, plan and dose name different frames of reference.
    #[arg(long)]
    pub ignore_frame_of_reference: bool,

    /// What the overlay holds: labels or dose.
    #[arg(long, value_enum, default_value_t = OverlayKind::Labels)]
    pub overlay_kind: OverlayKind,
}

// Parsed once per run: the size of its largest variant costs nothing worth boxing for.
#[allow(clippy::large_enum_variant)]
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Print a volume's geometry (LPS, as SimpleITK reports it) and value statistics.
    Info(InfoArgs),
    /// Reslice one plane (axial, coronal, sagittal or oblique) to a PNG and optionally raw values.
    Slice(SliceArgs),
    /// Extract the isosurface of a volume at a value and write it as a mesh (LPS mm, or RAS).
    Mesh(MeshArgs),
    /// Convert a volume to NRRD (.nrrd, gzip) or NIfTI-1 (.nii, .nii.gz), keeping geometry and values.
    Convert(ConvertArgs),
    /// Measure how fast medxr does things, for comparison with its peers.
    #[command(subcommand)]
    Bench(BenchCommand),
    /// Render the volume to a PNG with no window or display (Vulkan, e.g. Mesa's lavapipe on the CPU).
    Render(RenderArgs),
    /// Print the graphics adapter medxr renders with (name, type, backend, driver); fails when
    /// there is none.
    Gpu,
    /// Every case of a KiTS-style folder (DIR/CASE/segmentation.nii.gz) through a pipeline, in
    /// parallel, resumable, with a CSV of metrics per case and label against its mask.
    Batch(BatchArgs),
    /// One case of a cohort, as a workflow job runs it: OUT/CASE/label-N.ply, metrics.csv and
    /// status.txt ("ok", or "failed: " and the error; a failed case is not a failed job).
    BatchCase(BatchCaseArgs),
    /// The cohort CSV of the cases `batch-case` recorded in OUT, as `medxr batch` writes it, and
    /// OUT/failures.txt.
    BatchCollect(BatchCollectArgs),
    /// Compare two surfaces or masks (mesh .stl/.obj/.ply, or a label volume): Dice, Hausdorff,
    /// HD95 and mean surface distance, volumes.
    Compare(CompareArgs),
    /// The alpha shape of a point cloud (the vertices of a .ply, .obj or .stl): the boundary of
    /// its Delaunay tetrahedra with circumradius at most --alpha.
    Alpha(AlphaArgs),
    /// Check or play an anatomy lesson.
    #[command(subcommand)]
    Lesson(LessonCommand),
    /// Segment the volume by threshold or region growing, clean the result up, append it as a
    /// segment to a Slicer .seg.nrrd (created if missing) and print its volume.
    Segment(SegmentArgs),
    /// A digitally reconstructed radiograph from a plan's beam or given angles (perspective from
    /// the source through the CT onto a detector).
    Drr(DrrArgs),
    /// List a plan's beams: angles, isocentre, field, and the source-to-skin distance computed on
    /// the body next to the plan's own.
    Rt(RtArgs),
    /// Cumulative dose-volume histograms of a structure set's ROIs on an RTDOSE grid, with
    /// volume, min, max, mean, D95, D50, D2 and V(x Gy).
    Dvh(DvhArgs),
    /// Plan a straight path for a needle, drill or electrode: its length, angles to the patient
    /// axes and the clearance of its cylinder from every structure of a label map (the phantom's
    /// own anatomy by default), with the stretches within a margin; optionally as a 3D Slicer
    /// markups line.
    PlanPath(PlanPathArgs),
    /// Rehearse a resection: burr strokes through the volume, the volume they remove in ml per
    /// structure (protected structures keep their voxels), the removed region as a segment.
    Resect(ResectArgs),
    /// Place an implant or instrument (an STL, OBJ, PLY or GLB model) by its tip and axis or a
    /// saved pose: its pose in LPS mm, its distance to every structure and the volume of each
    /// it occupies; the pose as JSON and as an ITK .tfm. Or generate a bone screw model.
    #[command(subcommand)]
    Implant(ImplantCommand),
    /// Respiration-artifact smoothing of the body surface: trace, smooth along the slices, report
    /// displacements and volume change, write the surface.
    SmoothBody(SmoothBodyArgs),
    /// Replay a recorded rehearsal (head, hands or controllers per frame) through the gesture
    /// tools and print each tool event with its result (a pick in LPS mm, a distance...).
    Replay(ReplayArgs),
    /// Write segments (a Slicer .seg.nrrd, a label map or a DICOM SEG) as a DICOM RT structure set
    /// on a CT's frame of reference (closed planar contours, one per island and hole in each
    /// slice) or as a binary DICOM Segmentation derived from the CT's images.
    ExportStructures(ExportStructuresArgs),
}

/// The DICOM object segments are written as.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum StructuresFormat {
    /// RT Structure Set: contours, as planning systems read them.
    Rtstruct,
    /// Binary Segmentation (SEG): the voxels, one frame per segment and slice.
    Seg,
}

#[derive(clap::Args, Debug)]
pub struct ExportStructuresArgs {
    /// The segments: a .seg.nrrd, or a label map (NRRD, NIfTI, MetaImage).
    pub segmentation: PathBuf,

    /// The image the contours are drawn on. A DICOM series gives the set its frame of
    /// reference, study and per-slice image references; other files get new UIDs.
    #[arg(long)]
    pub ct: PathBuf,

    /// DICOM series of --ct to use (default: the one with most slices).
    #[arg(long, value_name = "UID")]
    pub series: Option<String>,

    /// The file to write (.dcm; never one of the inputs).
    #[arg(long)]
    pub out: PathBuf,

    /// What to write.
    #[arg(long = "as", value_enum, default_value_t = StructuresFormat::Rtstruct)]
    pub format: StructuresFormat,

    /// Segments to write, by name (repeat; default: all).
    #[arg(long = "segment", value_name = "NAME")]
    pub segments: Vec<String>,

    /// StructureSetLabel.
    #[arg(long, default_value = "medxr")]
    pub label: String,

    /// Copy the CT's patient name, ID and birth date into the set (left empty otherwise).
    #[arg(long)]
    pub with_patient_identity: bool,
}

#[derive(clap::Args, Debug)]
pub struct ReplayArgs {
    /// The recording (JSON, as assets/recordings/measure-tumour.json).
    pub recording: PathBuf,
    #[command(flatten)]
    pub source: SourceArgs,
    /// No window: replay through the tools and print each event (otherwise the viewer plays it,
    /// listing events in its Measure window).
    #[arg(long)]
    pub headless: bool,
    /// With --headless: after each pick and measurement, a PNG of the scene (the iso surface the
    /// picks stop at, the points picked so far as green markers) in this folder.
    #[arg(long, requires = "headless")]
    pub screenshots: Option<PathBuf>,
    /// With --headless: the structures a rehearsal's paths, burr and implant are measured
    /// against, a label map or Slicer .seg.nrrd on the volume's grid (default without PATH:
    /// the phantom's own anatomy).
    #[arg(long, requires = "headless", value_name = "LABELS")]
    pub structures: Option<PathBuf>,
}

#[derive(clap::Args, Debug)]
pub struct BatchArgs {
    /// Folder of cases, each a folder with a label map (segmentation.nii.gz, or the one
    /// .nii/.nii.gz/.nrrd/.seg.nrrd file whose name says seg or label).
    pub dir: PathBuf,
    #[command(flatten)]
    pub pipeline: CohortPipeline,
    /// Output folder: OUT/CASE/label-N.ply per label, OUT/metrics.csv.
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub accuracy: AccuracyWeights,
}

/// How `batch` and `batch-case` mesh every label.
#[derive(clap::Args, Debug)]
pub struct CohortPipeline {
    /// Pipeline for every label: model1, model2, model3, or mc (marching cubes of the mask).
    #[arg(long, value_enum)]
    pub pipeline: CohortMethod,
}

/// How a cohort's labels are meshed: marching cubes of the mask, or one of the NIfTI-to-mesh
/// paper's pipelines.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum CohortMethod {
    Mc,
    Model1,
    Model2,
    Model3,
}

impl CohortPipeline {
    /// The pipeline, `None` for plain marching cubes of the mask.
    pub fn get(&self) -> Option<Pipeline> {
        match self.pipeline {
            CohortMethod::Mc => None,
            CohortMethod::Model1 => Some(Pipeline::Model1),
            CohortMethod::Model2 => Some(Pipeline::Model2),
            CohortMethod::Model3 => Some(Pipeline::Model3),
        }
    }
}

#[derive(clap::Args, Debug)]
pub struct BatchCaseArgs {
    /// A case folder, its label map found as `medxr batch` finds it.
    #[arg(conflicts_with = "labels")]
    pub case: Option<PathBuf>,
    /// The label map itself (with --name), for cohorts listed in a manifest.
    #[arg(long, requires = "name")]
    pub labels: Option<PathBuf>,
    /// The case's name: its folder under OUT [default: the CASE folder's name]. Without CASE or
    /// --labels the case has no label map, which is recorded as its failure.
    #[arg(long)]
    pub name: Option<String>,
    #[command(flatten)]
    pub pipeline: CohortPipeline,
    /// The cohort's output folder (the case goes in OUT/CASE).
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub accuracy: AccuracyWeights,
}

#[derive(clap::Args, Debug)]
pub struct BatchCollectArgs {
    /// The cohort's output folder.
    pub out: PathBuf,
    /// Where to write the CSV [default: OUT/metrics.csv].
    #[arg(long)]
    pub table: Option<PathBuf>,
}

/// How `compare` and `batch` weigh Dice against voxel accuracy in A_total.
#[derive(clap::Args, Debug)]
pub struct AccuracyWeights {
    /// Weights of Dice and voxel accuracy in the combined accuracy A_total.
    #[arg(long, value_delimiter = ',', num_args = 1, default_values_t = [0.5, 0.5], value_name = "W_DICE,W_VOX")]
    pub weights: Vec<f64>,
}

impl AccuracyWeights {
    /// The two weights, non-negative and not both zero.
    pub fn get(&self) -> Result<[f64; 2], String> {
        match self.weights[..] {
            [d, v] if d >= 0.0 && v >= 0.0 && d + v > 0.0 => Ok([d, v]),
            _ => Err(format!(
                "--weights takes two non-negative numbers, W_DICE,W_VOX, not both zero (got {:?})",
                self.weights
            )),
        }
    }
}

#[derive(clap::Args, Debug)]
pub struct AlphaArgs {
    /// The points: a .ply point cloud (as `medxr mesh --points` writes), or any mesh's vertices.
    pub points: PathBuf,
    /// Largest circumradius (mm) of the tetrahedra kept: about the cloud's point spacing, or
    /// more to bridge gaps.
    #[arg(long)]
    pub alpha: f64,
    /// The surface: .stl, .obj, .ply or .glb.
    #[arg(long)]
    pub out: PathBuf,
}

#[derive(clap::Args, Debug)]
pub struct CompareArgs {
    /// A mesh (.stl, .obj, .ply) or a mask / label map (NIfTI, NRRD, DICOM).
    pub a: PathBuf,
    /// The same kinds; two masks must share a grid.
    pub b: PathBuf,
    /// Which label of a label map is the mask (default: every non-zero voxel).
    #[arg(long)]
    pub label: Option<i64>,
    #[command(flatten)]
    pub accuracy: AccuracyWeights,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

#[derive(Subcommand, Debug)]
pub enum LessonCommand {
    /// Validate a lesson: syntax, names, answers, its dataset and structures (each problem with
    /// its line and field).
    Check {
        /// The lesson file, or the name of a sample lesson (`phantom-thorax`).
        file: PathBuf,
    },
    /// Play a lesson in the viewer, or headless: every step to DIR/step-NN.png and, with
    /// scripted answers, the score (and DIR/results.json).
    Run(LessonRunArgs),
    /// Host a classroom session: students join with the address and the session code shown,
    /// follow your steps and answer; their graded answers are tabled. Headless, the teacher's
    /// console reads commands on standard input (`next`, `back`, `step N`, `highlight NAME,...`,
    /// `label X,Y,Z TEXT`, `point X,Y,Z DX,DY,DZ`, `table`, `save FILE`, `end [MESSAGE]`).
    Host(LessonHostArgs),
    /// Join a classroom session and follow the teacher.
    Join(LessonJoinArgs),
}

#[derive(clap::Args, Debug)]
pub struct LessonHostArgs {
    /// The lesson file, or the name of a sample lesson (`phantom-thorax`).
    pub file: PathBuf,

    /// The address and UDP port to listen on.
    #[arg(long, default_value = "0.0.0.0:47470", value_name = "ADDR:PORT")]
    pub bind: std::net::SocketAddr,

    /// No window: the teacher's console on standard input and output.
    #[arg(long)]
    pub headless: bool,

    /// Where the class's results go when the session ends (`.json` or `.csv`).
    #[arg(long, value_name = "FILE")]
    pub results: Option<PathBuf>,

    /// The most students let in at once.
    #[arg(long, default_value_t = 200)]
    pub max_students: usize,

    /// Teach from a headset through OpenXR: the lesson page on the panel leads the class (the
    /// window keeps the Class window; the desktop where no session starts).
    #[arg(long, conflicts_with = "headless")]
    pub xr: bool,
}

#[derive(clap::Args, Debug)]
pub struct LessonJoinArgs {
    /// The teacher's address, `HOST:PORT`.
    pub address: String,

    /// The session code the teacher shows.
    #[arg(long)]
    pub code: String,

    /// Your name as the teacher's table shows it.
    #[arg(long)]
    pub name: String,

    /// The host certificate's SHA-256 the teacher shows, to pin it.
    #[arg(long, value_name = "SHA256")]
    pub pin: Option<String>,

    /// No window: print each step and grade; with --answers, answer by script.
    #[arg(long)]
    pub headless: bool,

    /// Scripted answers, as `lesson run --answers` takes them (the `who` field is not used).
    #[arg(long, value_name = "FILE", requires = "headless")]
    pub answers: Option<PathBuf>,

    /// Where the lesson's data files are kept (default: medxr's cache folder).
    #[arg(long, value_name = "DIR")]
    pub data: Option<PathBuf>,

    /// Follow in a headset through OpenXR (the desktop where no session starts).
    #[arg(long, conflicts_with = "headless")]
    pub xr: bool,
}

#[derive(clap::Args, Debug)]
pub struct LessonRunArgs {
    /// The lesson file, or the name of a sample lesson (`phantom-thorax`).
    pub file: PathBuf,

    /// No window: render each step to --screenshots, or replay a headset --recording.
    #[arg(long)]
    pub headless: bool,

    /// Folder for step-NN.png (and results.json).
    #[arg(long, value_name = "DIR")]
    pub screenshots: Option<PathBuf>,

    /// Scripted answers (JSON: {"who": ..., "answers": [{"step": N, "choice": I} | {"step": N, "point": [x, y, z]} | {"step": N, "measure": MM}]}).
    #[arg(long, value_name = "FILE", requires = "headless")]
    pub answers: Option<PathBuf>,

    /// Size of the headless images in pixels.
    #[arg(long, default_value_t = 512)]
    pub size: u32,

    /// A headset recording of the lesson (`assets/recordings/headset-lesson.json`): replayed
    /// through the tools and the headset's lesson page, each step and grade printed.
    #[arg(long, value_name = "FILE", requires = "headless", conflicts_with_all = ["screenshots", "answers"])]
    pub recording: Option<PathBuf>,

    /// In a headset through OpenXR: the lesson on the panel, answered by pointing (the desktop
    /// where no session starts).
    #[arg(long, conflicts_with = "headless")]
    pub xr: bool,
}

#[derive(clap::Args, Debug)]
pub struct ResectArgs {
    #[command(flatten)]
    pub source: SourceArgs,

    /// The burr's diameter (mm).
    #[arg(long, value_name = "MM")]
    pub burr: f64,

    /// One stroke: the burr's centre through X,Y,Z;X,Y,Z;... (LPS mm; one point is a dab).
    /// Repeat for several strokes, made in order.
    #[arg(
        long,
        value_name = "X,Y,Z[;X,Y,Z...]",
        allow_hyphen_values = true,
        required = true
    )]
    pub stroke: Vec<String>,

    /// A structure the burr must not remove (by name in --structures); repeatable.
    #[arg(long, value_name = "NAME")]
    pub protect: Vec<String>,

    /// The structures the removed volume is reported for, and protected ones taken from: a label
    /// map or Slicer .seg.nrrd on the volume's grid (default without PATH: the phantom's anatomy).
    #[arg(long, value_name = "LABELS")]
    pub structures: Option<PathBuf>,

    /// The removed region, as the segment "removed" of a Slicer segmentation (.seg.nrrd).
    #[arg(long, value_name = "REMOVED.seg.nrrd")]
    pub out: PathBuf,

    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

#[derive(Subcommand, Debug)]
pub enum ImplantCommand {
    /// Place a model and report its pose and contacts.
    Place(Box<ImplantPlaceArgs>),
    /// Write a bone screw (cortical thread, conical tip, round head; tip at the origin, axis
    /// along +z) as .stl, .obj, .ply or .glb.
    Screw(ScrewArgs),
}

#[derive(clap::Args, Debug)]
pub struct ScrewArgs {
    /// Thread diameter (mm).
    #[arg(long, default_value_t = 4.5, value_name = "MM")]
    pub diameter: f64,

    /// Length from the tip to under the head (mm).
    #[arg(long, default_value_t = 40.0, value_name = "MM")]
    pub length: f64,

    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
}

#[derive(clap::Args, Debug)]
pub struct ImplantPlaceArgs {
    #[command(flatten)]
    pub source: SourceArgs,

    /// The model (.stl, .obj, .ply or .glb; in mm, the frame it is placed from).
    #[arg(long, value_name = "FILE")]
    pub model: PathBuf,

    /// Where the model's origin goes, X,Y,Z (LPS mm); with --toward.
    #[arg(
        long,
        value_name = "X,Y,Z",
        allow_hyphen_values = true,
        requires = "toward",
        conflicts_with = "pose"
    )]
    pub tip: Option<String>,

    /// A point the model's +z axis points at, X,Y,Z (LPS mm).
    #[arg(
        long,
        value_name = "X,Y,Z",
        allow_hyphen_values = true,
        requires = "tip"
    )]
    pub toward: Option<String>,

    /// A saved pose: JSON as --out-pose writes it, or an ITK transform (.tfm).
    #[arg(long, value_name = "FILE", required_unless_present = "tip")]
    pub pose: Option<PathBuf>,

    /// The structures: a label map or Slicer .seg.nrrd on the volume's grid (default without
    /// PATH: the phantom's own anatomy).
    #[arg(long, value_name = "LABELS")]
    pub structures: Option<PathBuf>,

    /// The implant's name (in the report and the pose file).
    #[arg(long, default_value = "implant")]
    pub name: String,

    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,

    /// Write the pose as JSON (a 4x4 matrix, LPS mm).
    #[arg(long, value_name = "FILE")]
    pub out_pose: Option<PathBuf>,

    /// Write the pose as an ITK text transform (.tfm, as Slicer and SimpleITK read it).
    #[arg(long, value_name = "FILE")]
    pub out_tfm: Option<PathBuf>,
}

#[derive(clap::Args, Debug)]
pub struct PlanPathArgs {
    #[command(flatten)]
    pub source: SourceArgs,

    /// Where the path enters, X,Y,Z (LPS mm).
    #[arg(long, value_name = "X,Y,Z", allow_hyphen_values = true)]
    pub entry: String,

    /// Where the path ends, X,Y,Z (LPS mm).
    #[arg(long, value_name = "X,Y,Z", allow_hyphen_values = true)]
    pub target: String,

    /// Diameter of the needle, drill or electrode (mm).
    #[arg(long, default_value_t = 2.0, value_name = "MM")]
    pub diameter: f64,

    /// The structures to keep clear of: a label map or Slicer .seg.nrrd on the volume's grid
    /// (default without PATH: the phantom's own anatomy).
    #[arg(long, value_name = "LABELS")]
    pub structures: Option<PathBuf>,

    /// Report where the path comes within this distance of a structure (mm).
    #[arg(long, default_value_t = 5.0, value_name = "MM")]
    pub margin: f64,

    /// The path's name (in the report and the markups file).
    #[arg(long, default_value = "path")]
    pub name: String,

    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,

    /// Also write the path as a 3D Slicer markups line (.mrk.json, LPS).
    #[arg(long, value_name = "FILE")]
    pub out_markups: Option<PathBuf>,
}

#[derive(clap::Args, Debug)]
pub struct SegmentArgs {
    #[command(flatten)]
    pub source: SourceArgs,

    /// Voxels with values in LO:HI (physical units, HU for CT). `otsu` takes Otsu's threshold to
    /// the maximum.
    #[arg(
        long,
        value_name = "LO:HI",
        allow_hyphen_values = true,
        required_unless_present = "grow",
        conflicts_with = "grow"
    )]
    pub threshold: Option<String>,

    /// Grow from the voxel at X,Y,Z (LPS mm) through connected voxels with values in LO:HI.
    #[arg(long, value_name = "X,Y,Z:LO:HI", allow_hyphen_values = true)]
    pub grow: Option<String>,

    /// Neighbours that connect voxels when growing and finding islands: 6 (faces) or 26.
    #[arg(long, value_enum, default_value_t = ConnectivityArg::Six)]
    pub connectivity: ConnectivityArg,

    /// Morphological opening with a ball of this radius (mm), first: cuts thin bridges.
    #[arg(long, value_name = "MM")]
    pub open: Option<f64>,

    /// Keep only the largest connected island (after any opening).
    #[arg(long)]
    pub keep_largest: bool,

    /// Morphological closing with a ball of this radius (mm): fills gaps and dents.
    #[arg(long, value_name = "MM")]
    pub close: Option<f64>,

    /// Fill holes: enclosed background becomes part of the segment (last).
    #[arg(long)]
    pub fill_holes: bool,

    /// Name of the new segment.
    #[arg(long)]
    pub name: String,

    /// Colour of the new segment as R,G,B in [0, 1] (default: the next of Slicer's colours).
    #[arg(long, value_name = "R,G,B")]
    pub color: Option<String>,

    /// Slicer segmentation (.seg.nrrd) to append to; created on the volume's grid if missing.
    #[arg(long)]
    pub out: PathBuf,
}

#[derive(clap::Args, Debug)]
pub struct RenderArgs {
    #[command(flatten)]
    pub source: SourceArgs,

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
    #[arg(long, value_parser = one_of(&StandardView::ALL, StandardView::name), default_value = "anterior")]
    pub view: StandardView,

    /// Camera projection.
    #[arg(long, value_parser = one_of(&ProjectionKind::ALL, ProjectionKind::name), default_value = "perspective")]
    pub projection: ProjectionKind,

    /// What to draw: the slice planes, or the volume ray-marched in a mode (direct volume
    /// rendering, maximum/minimum intensity projection, average, isosurface).
    #[arg(long, value_enum, default_value_t = RenderMode::Dvr)]
    pub mode: RenderMode,

    /// Transfer function preset for dvr (default: ct-bone for CT, mr-default otherwise).
    #[arg(long, value_parser = one_of(&Preset::ALL, Preset::name))]
    pub preset: Option<Preset>,

    /// Iso value (physical units, HU for CT) of the isosurface mode.
    #[arg(long, default_value_t = 300.0)]
    pub iso: f64,

    /// Gradient operator for shading.
    #[arg(long, default_value = "central", value_parser = one_of(&GradientOperator::ALL, GradientOperator::name))]
    pub gradient: GradientOperator,

    /// Pre-compute gradients into a texture (4 bytes a voxel) instead of computing them per sample.
    #[arg(long)]
    pub precomputed_gradients: bool,

    /// Turn Phong shading off.
    #[arg(long)]
    pub no_shading: bool,

    /// Render on the GPU (through Bevy) or with the CPU reference ray marcher.
    #[arg(long, value_enum, default_value_t = Backend::Gpu)]
    pub backend: Backend,

    /// Read the body's outer MM as air (the background grown from the corners and dilated), so
    /// the rendering shows what lies under the skin.
    #[arg(long, value_name = "MM")]
    pub strip_skin: Option<f64>,
}

impl RenderArgs {
    pub fn style(&self) -> VolumeStyle {
        let mut style = match self.mode.rendered() {
            Some(mode) => VolumeStyle::rendered(mode),
            None => VolumeStyle::slices(),
        };
        style.preset = self.preset;
        style.iso_hu = self.iso;
        style.gradient = self.gradient;
        style.precomputed_gradients = self.precomputed_gradients;
        style.shading = !self.no_shading;
        style
    }
}

#[derive(clap::Args, Debug)]
pub struct InfoArgs {
    #[command(flatten)]
    pub source: SourceArgs,

    /// Also print the patient's name, ID and birth date (kept out of all output otherwise).
    #[arg(long)]
    pub show_phi: bool,

    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,

    /// Report the physical value at voxel index i,j,k (repeatable).
    #[arg(long, value_name = "I,J,K")]
    pub probe: Vec<String>,
}

/// A value parser for one of `all`, by `name`: clap lists the names in the help and refuses
/// others, and the field holds the value itself.
fn one_of<T: Copy + Send + Sync + 'static>(
    all: &'static [T],
    name: fn(T) -> &'static str,
) -> impl TypedValueParser<Value = T> {
    PossibleValuesParser::new(all.iter().map(|&value| name(value))).map(move |text| {
        let named = all.iter().find(|&&value| name(value) == text);
        *named.expect("clap accepts only the names it was given")
    })
}

/// What `medxr render` draws: the slice planes, or the volume in a ray-marching mode.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum RenderMode {
    Slices,
    Dvr,
    Mip,
    #[value(name = "minip")]
    MinIp,
    Average,
    Iso,
}

impl RenderMode {
    /// The ray-marching mode, `None` for the slice planes.
    pub fn rendered(self) -> Option<Mode> {
        match self {
            Self::Slices => None,
            Self::Dvr => Some(Mode::Dvr),
            Self::Mip => Some(Mode::Mip),
            Self::MinIp => Some(Mode::MinIp),
            Self::Average => Some(Mode::Average),
            Self::Iso => Some(Mode::Iso),
        }
    }
}

/// Where a picture is computed: on the GPU through Bevy, or by the CPU reference.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Backend {
    Gpu,
    Cpu,
}

/// What an overlay volume holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum OverlayKind {
    /// A label map: nearest-neighbour, a colour per label.
    Labels,
    /// A dose grid in Gy: trilinear, a colour wash.
    Dose,
}

/// Neighbours that connect voxels.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ConnectivityArg {
    /// Faces only.
    #[value(name = "6")]
    Six,
    /// Faces, edges and corners.
    #[value(name = "26")]
    TwentySix,
}

/// Where the volume comes from.
#[derive(clap::Args, Debug, Clone)]
pub struct SourceArgs {
    /// DICOM folder, DICOMDIR or file, NIfTI (.nii, .nii.gz, .hdr) or NRRD (.nrrd, .nhdr);
    /// omit for the embedded phantom.
    pub path: Option<PathBuf>,

    /// Frame of a 4D NIfTI (0-based).
    #[arg(long, default_value_t = 0)]
    pub frame: usize,

    /// DICOM series to open, by the id `medxr info` lists (default: the one with most slices).
    #[arg(long, value_name = "UID")]
    pub series: Option<String>,

    /// Without PATH: the phantom's anatomy on a grid of this many voxels (e.g. 512x512x512) over
    /// the same field of view, instead of its own 320x256x128: a large CT made on the spot.
    #[arg(long, value_name = "NXxNYxNZ", value_parser = parse_grid, conflicts_with = "path")]
    pub phantom_grid: Option<[usize; 3]>,

    /// For colour volumes (RGB DICOM, NRRD, MetaImage): what the scalar values that opacity,
    /// thresholds and surfaces read are taken from.
    #[arg(long, value_enum, default_value_t = ColourScalar::Luminance)]
    pub colour_scalar: ColourScalar,
}

/// What a colour volume's scalar values hold.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ColourScalar {
    /// BT.601 luma of the red, green and blue channels.
    Luminance,
    Red,
    Green,
    Blue,
    Alpha,
}

impl From<ColourScalar> for medxr_volume::ScalarOf {
    fn from(c: ColourScalar) -> Self {
        use medxr_volume::ScalarOf;
        match c {
            ColourScalar::Luminance => ScalarOf::Luminance,
            ColourScalar::Red => ScalarOf::Channel(0),
            ColourScalar::Green => ScalarOf::Channel(1),
            ColourScalar::Blue => ScalarOf::Channel(2),
            ColourScalar::Alpha => ScalarOf::Channel(3),
        }
    }
}

impl From<&SourceArgs> for crate::Source {
    fn from(args: &SourceArgs) -> Self {
        crate::Source {
            path: args.path.clone(),
            frame: args.frame,
            series: args.series.clone(),
            phantom_grid: args.phantom_grid,
            scalar: args.colour_scalar.into(),
        }
    }
}

/// `NXxNYxNZ` voxels, 1..=4096 each.
fn parse_grid(text: &str) -> Result<[usize; 3], String> {
    let sizes: Vec<usize> = text
        .split('x')
        .map(|n| n.trim().parse().ok().filter(|n| (1..=4096).contains(n)))
        .collect::<Option<_>>()
        .ok_or_else(|| format!("{text:?}: expected three sizes of 1..=4096 as NXxNYxNZ"))?;
    <[usize; 3]>::try_from(sizes)
        .map_err(|_| format!("{text:?}: expected three sizes of 1..=4096 as NXxNYxNZ"))
}

#[derive(Subcommand, Debug)]
pub enum BenchCommand {
    /// Load a volume repeatedly in this process and print the median time
    /// (`load_seconds_median S`).
    Load(BenchLoadArgs),
    /// Reslice planes swept through a volume, as dragging a plane in the app does, and print the
    /// median time per plane (`slice_seconds_median S`) and per 10 mm MIP slab
    /// (`slab_10mm_mip_seconds_median S`).
    Slice(BenchLoadArgs),
    /// Segment Editor operations as the app runs them on every edit (grow, brush dab, undo,
    /// slice overlay refresh, surface of the edited segment), each as `NAME_seconds S`. Without
    /// PATH, on a 512x512x100 CT of the phantom's anatomy.
    Segment(SourceArgs),
    /// Frames per second of GPU ray marching at one size on the present adapter: gradients
    /// pre-computed or on the fly (4, 6, 27 points) under a semi-transparent and an opaque
    /// transfer function, as Table 1 of the gradients paper, plus MIP and unshaded DVR.
    Render(BenchRenderArgs),
    /// A headset's two eyes rendered by the same frames, as in an OpenXR session: seconds per
    /// stereo frame and per eye for MIP, shaded DVR and the iso surface, against 90 Hz
    /// (`stereo_NAME_frame_seconds S per_eye_seconds S fits_90hz BOOL`).
    Stereo(BenchStereoArgs),
    /// Marching cubes on a volume at an iso value, timed in this process
    /// (`mc_seconds_median S triangles T`).
    Mesh(BenchMeshArgs),
    /// A DRR on the CPU (a sample per voxel plane, and Siddon) and optionally the GPU at one
    /// geometry, timed in this process (`drr_cpu_seconds_median S`, `drr_siddon_seconds_median S`).
    Drr(BenchDrrArgs),
    /// What the viewer's DICOM browser does on opening a folder (every header read and grouped,
    /// each series' stacking checked, its middle image decoded for the thumbnail), timed in
    /// this process (`browse_seconds_median S series N images I`).
    Browse(BenchBrowseArgs),
    /// One burr dab after another on a 512x512x300 CT of the phantom's anatomy, each 1 mm on
    /// from the last through the chest wall: the CPU work (the removed samples, the changed
    /// box's texels with the removed voxels empty) and its upload into a 3D texture of the
    /// volume's size on the present adapter, medians against a 90 Hz frame
    /// (`resect_cpu_seconds_median`, `resect_upload_seconds_median`,
    /// `resect_dab_seconds_median`).
    Resect(BenchResectArgs),
    /// A classroom session on the loopback address: a host process (`lesson host --headless`)
    /// and students in this process; the teacher steps through the lesson and each step's time
    /// to reach every student is measured, with the host's CPU and memory
    /// (`classroom_latency_ms_median`, `classroom_latency_ms_p99`, `host_cpu_percent`,
    /// `host_peak_rss_mb`).
    Classroom(BenchClassroomArgs),
}

#[derive(clap::Args, Debug)]
pub struct BenchClassroomArgs {
    #[arg(long, default_value_t = 50)]
    pub students: usize,
    /// Step changes sent (the lesson's steps, round and round).
    #[arg(long, default_value_t = 100)]
    pub changes: usize,
    /// Seconds between step changes.
    #[arg(long, default_value_t = 0.05)]
    pub interval: f64,
}

#[derive(clap::Args, Debug)]
pub struct BenchResectArgs {
    /// Burr diameter (mm).
    #[arg(long, default_value_t = 5.0, value_name = "MM")]
    pub burr: f64,
    /// Timed dabs.
    #[arg(long, default_value_t = 60)]
    pub dabs: usize,
    /// Time the CPU work only (no adapter needed).
    #[arg(long)]
    pub cpu_only: bool,
}

#[derive(clap::Args, Debug)]
pub struct BenchBrowseArgs {
    /// A folder of DICOM files (or a DICOMDIR).
    pub folder: PathBuf,
    #[arg(long, default_value_t = 5)]
    pub runs: usize,
}

#[derive(clap::Args, Debug)]
pub struct BenchDrrArgs {
    #[command(flatten)]
    pub source: SourceArgs,
    /// Detector pixels per side.
    #[arg(long, default_value_t = 512)]
    pub pixels: usize,
    /// Timed runs.
    #[arg(long, default_value_t = 3)]
    pub runs: usize,
    /// Also time the GPU node (`drr_gpu_seconds`, per frame over 10 frames).
    #[arg(long)]
    pub gpu: bool,
}

#[derive(clap::Args, Debug)]
pub struct BenchMeshArgs {
    #[command(flatten)]
    pub source: SourceArgs,

    /// Iso value in physical units.
    #[arg(long, allow_negative_numbers = true)]
    pub iso: f64,

    /// Number of timed runs.
    #[arg(long, default_value_t = 5)]
    pub runs: usize,

    /// Also time decimating the surface to this fraction of its triangles
    /// (`decimate_seconds_median S`, with the Hausdorff distance to the full surface).
    #[arg(long, value_name = "RATIO")]
    pub decimate: Option<f64>,
}

#[derive(clap::Args, Debug)]
pub struct BenchRenderArgs {
    #[command(flatten)]
    pub source: SourceArgs,

    /// Image size in pixels: N (square) or WIDTHxHEIGHT.
    #[arg(long, default_value = "1024", value_parser = parse_image_size)]
    pub size: ImageSize,

    /// Timed frames per configuration.
    #[arg(long, default_value_t = 10)]
    pub frames: u32,

    /// Where the camera stands.
    #[arg(long, value_parser = one_of(&StandardView::ALL, StandardView::name), default_value = "anterior")]
    pub view: StandardView,

    /// Time only what bench/render_vs_vtk.sh compares with VTK: MIP and shaded DVR (central
    /// differences, ct-soft-tissue), printed as `fps_mip` and `fps_dvr`, and the ray step.
    #[arg(long)]
    pub vtk_comparison: bool,
}

#[derive(clap::Args, Debug)]
pub struct BenchStereoArgs {
    #[command(flatten)]
    pub source: SourceArgs,

    /// One eye's image in pixels: N (square) or WIDTHxHEIGHT (default: a Quest 3 eye).
    #[arg(long, default_value = "2064x2208", value_parser = parse_image_size)]
    pub size: ImageSize,

    /// Distance between the eyes in millimetres.
    #[arg(long, default_value_t = 63.0)]
    pub ipd_mm: f32,

    /// Timed stereo frames per rendering mode.
    #[arg(long, default_value_t = 10)]
    pub frames: u32,
}

/// An image's size in pixels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ImageSize {
    pub width: u32,
    pub height: u32,
}

impl std::fmt::Display for ImageSize {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}x{}", self.width, self.height)
    }
}

/// `N` (a square) or `WIDTHxHEIGHT`, 1..=8192 pixels a side.
fn parse_image_size(text: &str) -> Result<ImageSize, String> {
    let side = |s: &str| {
        s.trim()
            .parse::<u32>()
            .ok()
            .filter(|n| (1..=8192).contains(n))
    };
    let size = match text.split_once('x') {
        Some((w, h)) => side(w).zip(side(h)),
        None => side(text).map(|n| (n, n)),
    };
    size.map(|(width, height)| ImageSize { width, height })
        .ok_or_else(|| format!("{text:?}: expected N or WIDTHxHEIGHT, 1..=8192 pixels a side"))
}

#[derive(clap::Args, Debug)]
pub struct BenchLoadArgs {
    #[command(flatten)]
    pub source: SourceArgs,

    /// Number of timed loads.
    #[arg(long, default_value_t = 5)]
    pub runs: usize,
}

#[derive(clap::Args, Debug)]
pub struct MeshArgs {
    #[command(flatten)]
    pub source: SourceArgs,

    /// Iso value in physical units (HU for CT).
    #[arg(
        long,
        allow_negative_numbers = true,
        required_unless_present_any = ["labels", "pipeline", "roi"],
        conflicts_with_all = ["labels", "pipeline", "roi"]
    )]
    pub iso: Option<f64>,

    /// Like --labels, each label through one of the NIfTI-to-mesh paper's pipelines: model1
    /// (Gaussian, MC), model2 (B-spline 1.5x, Perona-Malik, multi-scale Gaussian, normalise, MC)
    /// or model3 (B-spline 1.5x, Perona-Malik, MC, bilateral smoothing).
    #[arg(long, value_parser = one_of(&Pipeline::ALL, Pipeline::name), conflicts_with = "labels")]
    pub pipeline: Option<Pipeline>,

    /// PATH is an RTSTRUCT: the closed surface through this ROI's planar contours (by name or
    /// number), tiled between consecutive contours and capped by constrained Delaunay.
    #[arg(long, conflicts_with_all = ["labels", "pipeline"])]
    pub roi: Option<String>,

    /// With --labels: multi-material surfaces by surface nets, every interface shared by the
    /// two labels it separates (no gaps or overlaps). A .ply holds them all, each face with its
    /// two labels; other formats get one closed surface per label.
    #[arg(long, requires = "labels")]
    pub multi_material: bool,

    /// Treat the volume as a label map: one closed surface per label, written to OUT with the
    /// label's value before the extension (OUT-1.stl, OUT-2.stl, ...).
    #[arg(long)]
    pub labels: bool,

    /// Mesh file to write: .stl (binary), .obj (with normals), .ply (binary) or .glb (glTF 2.0,
    /// metres, Y up; with --labels one file, a node and material per label).
    #[arg(long)]
    pub out: PathBuf,

    /// Write RAS coordinates (3D Slicer's) instead of LPS.
    #[arg(long)]
    pub ras: bool,

    /// Smooth the surface: `taubin:N` (N non-shrinking iterations), `laplace:N:LAMBDA`, or
    /// `bilateral[:N]` (N passes of normal-weighted bilateral smoothing, sigma_d twice the median
    /// edge length, sigma_theta 0.15).
    #[arg(long)]
    pub smooth: Option<String>,

    /// With --iso: close the surface where it reaches the volume's bounds, with caps in the planes
    /// of the outermost voxel centres, as 3D printing needs. On by default for .stl.
    #[arg(long, requires = "iso", overrides_with = "no_cap")]
    pub cap: bool,

    /// With --iso: leave the surface open where it reaches the volume's bounds (the default for
    /// formats other than .stl).
    #[arg(long, requires = "iso", overrides_with = "cap")]
    pub no_cap: bool,

    /// Keep only the largest connected piece of each surface.
    #[arg(long)]
    pub keep_largest: bool,

    /// Drop connected pieces of fewer triangles than this.
    #[arg(long, value_name = "N")]
    pub min_triangles: Option<usize>,

    /// Quadric-error decimation (after smoothing) to this fraction of the triangles (below 1)
    /// or this many triangles; keeps topology and boundaries.
    #[arg(long, value_name = "RATIO_OR_COUNT")]
    pub decimate: Option<f64>,

    /// Write N points spread evenly over each surface (with normals) instead of the surface: a
    /// point cloud, as .ply.
    #[arg(long, value_name = "N")]
    pub points: Option<usize>,

    /// Levels of Loop subdivision (last), each 4x the triangles.
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub subdivide: usize,
}

#[derive(clap::Args, Debug)]
pub struct ConvertArgs {
    /// Volume to read: DICOM folder, DICOMDIR or file, NIfTI or NRRD.
    pub input: PathBuf,

    /// File to write: .nrrd, .nii or .nii.gz (never one of the input files).
    pub out: PathBuf,

    /// Frame of a 4D NIfTI (0-based).
    #[arg(long, default_value_t = 0)]
    pub frame: usize,

    /// DICOM series to convert (default: the one with most slices).
    #[arg(long, value_name = "UID")]
    pub series: Option<String>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_subcommand_is_well_formed() {
        use clap::CommandFactory;
        Cli::command().debug_assert();
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum PlaneKind {
    Axial,
    Coronal,
    Sagittal,
    Oblique,
}

#[derive(clap::Args, Debug)]
pub struct SliceArgs {
    #[command(flatten)]
    pub source: SourceArgs,

    /// Which plane: axial (seen from the feet), coronal (from the front), sagittal (from the
    /// patient's left), or oblique (--normal, --up).
    #[arg(long, value_enum)]
    pub plane: PlaneKind,

    /// Plane position in mm along its normal (LPS coordinate; default: through the volume centre).
    #[arg(long, allow_negative_numbers = true)]
    pub position: Option<f64>,

    /// Put the plane on voxel plane N of the volume axis along the normal.
    #[arg(long)]
    pub index: Option<usize>,

    /// Oblique plane normal X,Y,Z in LPS; the image is seen from the side it points to.
    #[arg(long, allow_negative_numbers = true)]
    pub normal: Option<String>,

    /// Direction X,Y,Z (LPS) that points up in an oblique image [default: 0,0,1, superior].
    #[arg(long, allow_negative_numbers = true)]
    pub up: Option<String>,

    /// Display window width (with --level).
    #[arg(long)]
    pub window: Option<f64>,

    /// Display window centre (with --window).
    #[arg(long, allow_negative_numbers = true)]
    pub level: Option<f64>,

    /// Slab thickness in mm, combined by --slab-mode.
    #[arg(long)]
    pub slab: Option<f64>,

    /// How a slab combines its samples.
    #[arg(long, value_enum, default_value_t = SlabModeArg::Mip)]
    pub slab_mode: SlabModeArg,

    /// Pixel size in mm [default: the voxel spacing along the image axes].
    #[arg(long)]
    pub pixel_size: Option<f64>,

    /// PNG to write.
    #[arg(long)]
    pub out: PathBuf,

    /// Also write the resliced physical values (float32 NRRD with the plane's geometry).
    #[arg(long)]
    pub out_raw: Option<PathBuf>,

    /// A label map (e.g. a Slicer .seg.nrrd, whose segment colours are used) or a dose volume
    /// to draw over the grey image, resliced on the same pixels.
    #[arg(long)]
    pub overlay: Option<PathBuf>,

    /// What the overlay holds: labels (nearest-neighbour, a colour per label) or dose (trilinear,
    /// a colour wash from a tenth of its maximum).
    #[arg(long, value_enum, default_value_t = OverlayKind::Labels)]
    pub overlay_kind: OverlayKind,

    /// Opacity of the overlay colours.
    #[arg(long, default_value_t = 0.5)]
    pub overlay_opacity: f32,

    /// With a dose overlay: isodose lines at these levels, each in Gy or in % of the
    /// prescription (e.g. 50%,95%,12.5).
    #[arg(long, value_name = "LEVEL,...", value_delimiter = ',')]
    pub isodose: Vec<String>,

    /// The prescription dose (Gy) that isodose percentages refer to.
    #[arg(long, value_name = "GY", conflicts_with = "plan")]
    pub prescription: Option<f64>,

    /// An RTPLAN whose target prescription isodose percentages refer to.
    #[arg(long)]
    pub plan: Option<PathBuf>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum SlabModeArg {
    Mip,
    Minip,
    Average,
}

#[derive(clap::Args, Debug)]
pub struct BeamArgs {
    /// RTPLAN whose beam to use (with --beam); otherwise the beam is given by the angles below.
    #[arg(long)]
    pub plan: Option<PathBuf>,
    /// Beam number in the plan (default: the first beam).
    #[arg(long, requires = "plan")]
    pub beam: Option<i64>,
    /// Control point of the plan's beam.
    #[arg(long, default_value_t = 0, requires = "plan")]
    pub control_point: usize,
    /// Gantry angle, degrees (IEC 61217).
    #[arg(
        long,
        default_value_t = 0.0,
        allow_negative_numbers = true,
        conflicts_with = "plan"
    )]
    pub gantry: f64,
    /// Couch angle, degrees (IEC 61217).
    #[arg(
        long,
        default_value_t = 0.0,
        allow_negative_numbers = true,
        conflicts_with = "plan"
    )]
    pub couch: f64,
    /// Collimator angle, degrees (IEC 61217).
    #[arg(
        long,
        default_value_t = 0.0,
        allow_negative_numbers = true,
        conflicts_with = "plan"
    )]
    pub collimator: f64,
    /// Isocentre X,Y,Z in LPS mm (default: the volume's centre).
    #[arg(
        long,
        value_name = "X,Y,Z",
        allow_hyphen_values = true,
        conflicts_with = "plan"
    )]
    pub isocenter: Option<String>,
    /// Jaws X1,X2,Y1,Y2 in mm at the isocentre plane, for the field outline.
    #[arg(
        long,
        value_name = "X1,X2,Y1,Y2",
        allow_hyphen_values = true,
        conflicts_with = "plan"
    )]
    pub jaws: Option<String>,
    /// Source to isocentre distance, mm (a plan's own SAD wins).
    #[arg(long, default_value_t = 1000.0)]
    pub sad: f64,
    /// How the patient lies: HFS, HFP, FFS, FFP (a plan's own position wins).
    #[arg(long, default_value = "HFS", conflicts_with = "plan")]
    pub position: String,
}

#[derive(clap::Args, Debug)]
pub struct DrrArgs {
    #[command(flatten)]
    pub source: SourceArgs,
    #[command(flatten)]
    pub beam: BeamArgs,
    /// Source to detector distance, mm.
    #[arg(long, default_value_t = 1500.0)]
    pub sid: f64,
    /// Detector width x height, mm.
    #[arg(long, default_value = "400x400")]
    pub detector: String,
    /// Detector width x height, pixels.
    #[arg(long, default_value = "512x512")]
    pub pixels: String,
    /// Linear attenuation of water, 1/mm.
    #[arg(long, default_value_t = medxr_radiotherapy::drr::MU_WATER)]
    pub mu_water: f64,
    /// Tissue weights AIR,FAT,SOFT,BONE of the attenuation transfer function.
    #[arg(long, default_value = "1,1,1,1")]
    pub weights: String,
    /// Display gamma: pixel = (1 - exp(-L))^(1/gamma).
    #[arg(long, default_value_t = 1.0)]
    pub gamma: f64,
    /// Where the beam-hardening model applies: `lungs` (air inside the body), `airway:X,Y,Z`
    /// (grown from that LPS point within --airway-hu, dilated 2 mm) or a label-map file on the CT's grid.
    #[arg(long, value_name = "lungs|airway:X,Y,Z|FILE")]
    pub mask: Option<String>,
    /// HU interval the airway grows in.
    #[arg(long, default_value = "-1024:-500", allow_hyphen_values = true)]
    pub airway_hu: String,
    /// Attenuation weight w in [0, 2] of the beam-hardening model inside --mask.
    #[arg(long, default_value_t = 2.0)]
    pub hardening_weight: f64,
    /// Share S(E0) of the low energy in the two-energy model.
    #[arg(long, default_value_t = 0.5)]
    pub low_energy_share: f64,
    /// Exact path lengths (Siddon, CPU) instead of a sample per voxel plane.
    #[arg(long)]
    pub siddon: bool,
    /// Where to integrate: the GPU node (`gpu`; needs a Vulkan adapter) or its CPU twin (--siddon
    /// runs on the CPU).
    #[arg(long, value_enum, default_value_t = Backend::Cpu)]
    pub backend: Backend,
    /// Project this RTSTRUCT's contours onto the image, in their colours.
    #[arg(long)]
    pub structures: Option<PathBuf>,
    /// Blend a surface rendering of this --structures ROI into the DRR (Eq 5.13:
    /// I = min(I_drr + w I_surface, 1), in the ROI's colour).
    #[arg(long, requires = "structures", value_name = "ROI")]
    pub blend_roi: Option<String>,
    /// The blending weight w.
    #[arg(long, default_value_t = 0.5)]
    pub blend_weight: f64,
    /// Depth weight w_d of Eq 5.14-5.15: deeper parts of the surface fade (0: no depth cue).
    #[arg(long, default_value_t = 0.0)]
    pub depth_weight: f64,
    /// The DRR as a PNG (with the field outline in yellow when the beam has a field).
    #[arg(long)]
    pub out: PathBuf,
    /// Also write the optical length sum(mu dx) per pixel as float32 NRRD, placed on the detector.
    #[arg(long)]
    pub out_raw: Option<PathBuf>,
}

#[derive(clap::Args, Debug)]
pub struct RtArgs {
    /// The RTPLAN.
    #[arg(long)]
    pub plan: PathBuf,
    /// RTSTRUCT whose EXTERNAL/BODY ROI is the skin (as planning systems compute SSD).
    #[arg(long)]
    pub structures: Option<PathBuf>,
    /// CT whose body mask gives the skin when there is no structure set.
    #[arg(long)]
    pub ct: Option<PathBuf>,
    /// Control point of every beam.
    #[arg(long, default_value_t = 0)]
    pub control_point: usize,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Go on when the structure set and the plan name different frames of reference.
    #[arg(long)]
    pub ignore_frame_of_reference: bool,
}

#[derive(clap::Args, Debug)]
pub struct DvhArgs {
    /// The RTDOSE grid (in Gy).
    #[arg(long)]
    pub dose: PathBuf,
    /// The RTSTRUCT.
    #[arg(long)]
    pub structures: PathBuf,
    /// Only this ROI (name or number); every ROI with contours otherwise.
    #[arg(long)]
    pub roi: Option<String>,
    /// Report V(x Gy) at these doses too.
    #[arg(
        long,
        value_name = "GY,...",
        value_delimiter = ',',
        default_value = "10"
    )]
    pub volume_at: Vec<f64>,
    /// Report D(x %) at these volume percentages too (D95, D50 and D2 always).
    #[arg(long, value_name = "PERCENT,...", value_delimiter = ',')]
    pub dose_at: Vec<f64>,
    /// Subdivide each dose pixel this many times along both in-plane axes (for ROIs a few pixels
    /// wide).
    #[arg(long, default_value_t = 1)]
    pub subdivide: usize,
    /// Print one JSON object with the statistics and each cumulative curve.
    #[arg(long, conflicts_with = "csv")]
    pub json: bool,
    /// Print the cumulative curves as CSV: dose (Gy), then each ROI's volume (cm³).
    #[arg(long)]
    pub csv: bool,
    /// Go on when the structure set and the dose name different frames of reference.
    #[arg(long)]
    pub ignore_frame_of_reference: bool,
}

#[derive(clap::Args, Debug)]
pub struct SmoothBodyArgs {
    #[command(flatten)]
    pub source: SourceArgs,
    /// Angles traced per slice.
    #[arg(long, default_value_t = 80)]
    pub angles: usize,
    /// Slices whose smoothing is kept, FIRST:LAST (0-based, inclusive).
    #[arg(long)]
    pub slices: Option<String>,
    /// Angles whose smoothing is kept, DEG:DEG from the patient's left towards posterior (may
    /// pass 360).
    #[arg(long, allow_hyphen_values = true)]
    pub angle_range: Option<String>,
    /// Moving-average kernel (odd, slices).
    #[arg(long, default_value_t = 3)]
    pub kernel: usize,
    /// A plan whose beams' SSD is reported before and after.
    #[arg(long)]
    pub plan: Option<PathBuf>,
    /// The smoothed body surface (.ply, .stl, .obj, .glb).
    #[arg(long)]
    pub out: PathBuf,
}

/// `N` numbers separated by `sep` (as `--isocenter X,Y,Z` or `--airway-hu LO:HI` take them), or
/// an error naming the flag.
pub(crate) fn numbers<const N: usize>(
    text: &str,
    what: &str,
    sep: char,
) -> Result<[f64; N], String> {
    let values: Vec<f64> = text
        .split(sep)
        .map(|t| t.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("{what}: {text:?} is not {N} numbers"))?;
    values
        .try_into()
        .map_err(|_| format!("{what}: {text:?} is not {N} numbers"))
}
