//! Procedure rehearsal (issue #22): what a surgeon plans before cutting, as plain data.
//! `trajectory`: straight paths for a needle, drill or electrode and their clearance from the
//! structures of a label map; `markups`: paths as 3D Slicer markups lines; `resect`: what a
//! burr removes from the volume's grid, stroke by stroke.

pub mod markups;
pub mod resect;
pub mod trajectory;

pub use trajectory::{Clearance, TooClose, Trajectory, TrajectoryError};
