//! Stroke constraints on the pixel graph (Sec. 4): the data every stroke term reads.

/// One constrained pixel: its node, stroke angle theta (rad, x right, y up) and weight w_i.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StrokeConstraint {
    pub node: u32,
    pub theta: f64,
    pub weight: f64,
}
