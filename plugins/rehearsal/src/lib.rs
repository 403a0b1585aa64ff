//! Procedure rehearsal (issue #22): what a surgeon plans before cutting, as plain data.
//! `trajectory`: straight paths for a needle, drill or electrode and their clearance from the
//! structures of a label map; `implant`: rigid models placed by a pose, their contacts
//! with structures, their poses as JSON and ITK transforms, a generated bone screw; `markups`: paths as 3D Slicer markups lines; `resect`: what a
//! burr removes from the volume's grid, stroke by stroke; `structures`: a label map's
//! surfaces and a path's clearance from each.

pub mod implant;
pub mod markups;
pub mod resect;
pub mod structures;
pub mod trajectory;

pub use trajectory::{Clearance, TooClose, Trajectory, TrajectoryError};
