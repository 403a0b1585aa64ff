//! The colours labels take when their file names none.

/// Colours for labels 1, 2, ... when the file names none (3D Slicer's first label colours).
pub const LABEL_PALETTE: [[f32; 3]; 8] = [
    [0.50, 0.68, 0.50],
    [0.95, 0.84, 0.57],
    [0.69, 0.48, 0.39],
    [0.44, 0.72, 0.83],
    [0.85, 0.40, 0.31],
    [0.87, 0.51, 0.85],
    [0.56, 0.93, 0.56],
    [0.35, 0.55, 0.85],
];
