//! The lattice the pixel grid samples. Usually the unit axes; a skewed lattice (basis
//! vectors a1, a2) lets quad-meshing experiments run on parallelogram grids.

use serde::{Deserialize, Serialize};

/// Basis of the sampling lattice in the field's frame (x right, y up): moving to the right
/// neighbour is a step of `a1`, moving to the upper neighbour a step of `a2`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Lattice {
    pub a1: [f64; 2],
    pub a2: [f64; 2],
}

impl Default for Lattice {
    fn default() -> Self {
        Lattice {
            a1: [1.0, 0.0],
            a2: [0.0, 1.0],
        }
    }
}

impl Lattice {
    /// A skewed lattice; `None` when a1 and a2 are (nearly) parallel.
    pub fn skewed(a1: [f64; 2], a2: [f64; 2]) -> Option<Self> {
        let det = a1[0] * a2[1] - a1[1] * a2[0];
        (det.abs() > 1e-12 && det.is_finite()).then_some(Lattice { a1, a2 })
    }

    /// Area of one lattice cell, |det [a1 a2]| (the dA of the paper's integrals).
    pub fn cell_area(&self) -> f64 {
        (self.a1[0] * self.a2[1] - self.a1[1] * self.a2[0]).abs()
    }

    /// The matrix G = A^{-T} with A = [a1 a2] (columns), so that for a scalar f with forward
    /// differences d1 = f(i + a1) - f(i) and d2 = f(i + a2) - f(i) the gradient is
    /// grad f = G (d1, d2): it solves a1 . g = d1, a2 . g = d2. Returned row-major.
    pub fn gradient_matrix(&self) -> [[f64; 2]; 2] {
        let [a, c] = self.a1; // A = [[a, b], [c, d]] with columns a1, a2
        let [b, d] = self.a2;
        let det = a * d - b * c;
        // A^{-1} = [[d, -b], [-c, a]] / det, so A^{-T} = [[d, -c], [-b, a]] / det.
        [[d / det, -c / det], [-b / det, a / det]]
    }

    /// Position of pixel [col, row] in the field's frame (row 0 at the top, y up).
    pub fn position(&self, col: usize, row: usize, height: usize) -> [f64; 2] {
        let i = col as f64;
        let j = (height - 1 - row) as f64;
        [
            i * self.a1[0] + j * self.a2[0],
            i * self.a1[1] + j * self.a2[1],
        ]
    }
}
