//! Step 4 and the 2x2 tensor algebra: image gradients (y up), the per-pixel structure
//! tensor, closed-form eigen-decomposition and the log-Euclidean signature used by the
//! bilateral range kernel.

/// A symmetric 2x2 tensor `[[xx, xy], [xy, yy]]` in the frame x right, y up.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Tensor {
    pub xx: f64,
    pub xy: f64,
    pub yy: f64,
}

/// Eigen-decomposition of a [`Tensor`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Eigen {
    /// Major eigenvalue (>= minor).
    pub major: f64,
    /// Minor eigenvalue (clamped at 0 for positive semi-definite input).
    pub minor: f64,
    /// Angle in [0, pi) of the minor eigenvector: the stroke tangent.
    pub minor_angle: f64,
}

impl Tensor {
    pub fn trace(&self) -> f64 {
        self.xx + self.yy
    }

    /// Closed-form eigen-decomposition (exact for symmetric 2x2 matrices).
    pub fn eigen(&self) -> Eigen {
        let half_tr = 0.5 * (self.xx + self.yy);
        let half_diff = 0.5 * (self.xx - self.yy);
        let r = (half_diff * half_diff + self.xy * self.xy).sqrt();
        // Major eigenvector at angle phi = atan2(2 xy, xx - yy) / 2; the minor is phi + pi/2.
        let phi = 0.5 * (2.0 * self.xy).atan2(self.xx - self.yy);
        let mut a = (phi + std::f64::consts::FRAC_PI_2).rem_euclid(std::f64::consts::PI);
        if a >= std::f64::consts::PI {
            a -= std::f64::consts::PI;
        }
        Eigen {
            major: half_tr + r,
            minor: (half_tr - r).max(0.0),
            minor_angle: a,
        }
    }
}

/// Image gradients of a row-major intensity image with the 3x3 Scharr operator
/// (`[3, 10, 3] / 32` across, central difference along), borders replicated. Returns
/// `(Ix, Iy)` with x to the right and **y up**: `Iy = -dI/drow`.
pub fn gradients(img: &[f32], width: usize, height: usize) -> (Vec<f32>, Vec<f32>) {
    let (w, h) = (width as isize, height as isize);
    let at = |c: isize, r: isize| img[(r.clamp(0, h - 1) * w + c.clamp(0, w - 1)) as usize];
    let mut gx = vec![0.0f32; img.len()];
    let mut gy = vec![0.0f32; img.len()];
    for r in 0..h {
        for c in 0..w {
            let dx = 3.0 * (at(c + 1, r - 1) - at(c - 1, r - 1))
                + 10.0 * (at(c + 1, r) - at(c - 1, r))
                + 3.0 * (at(c + 1, r + 1) - at(c - 1, r + 1));
            let drow = 3.0 * (at(c - 1, r + 1) - at(c - 1, r - 1))
                + 10.0 * (at(c, r + 1) - at(c, r - 1))
                + 3.0 * (at(c + 1, r + 1) - at(c + 1, r - 1));
            let i = (r * w + c) as usize;
            gx[i] = dx / 32.0;
            gy[i] = -drow / 32.0;
        }
    }
    (gx, gy)
}

/// Per-pixel structure tensors `[Ix^2, IxIy; IxIy, Iy^2]` as `[xx, xy, yy]` (f32).
pub fn structure_tensors(gx: &[f32], gy: &[f32]) -> Vec<[f32; 3]> {
    gx.iter()
        .zip(gy)
        .map(|(&x, &y)| [x * x, x * y, y * y])
        .collect()
}

/// Eigenvalue floor, as a fraction of the trace, of the unit-trace tensors compared by the
/// range kernel: it bounds the log-Euclidean distance of perfectly coherent tensors (a
/// straight anti-aliased stroke has a minor eigenvalue of ~0).
pub const LOG_EIGEN_FLOOR: f64 = 0.01;

/// Log-Euclidean signature of a tensor's *shape* (its scale removed): the matrix logarithm
/// of the unit-trace tensor with eigenvalues floored at [`LOG_EIGEN_FLOOR`], stored as
/// `[m, p, q]` with `log T = [[m + p, q], [q, m - p]]`. Then
/// `|log A - log B|_F^2 = 2 ((dm)^2 + (dp)^2 + (dq)^2)`. A zero tensor (no gradient
/// nearby) gets the signature of the isotropic tensor.
pub fn log_signature(t: [f32; 3]) -> [f32; 3] {
    let (xx, xy, yy) = (t[0] as f64, t[1] as f64, t[2] as f64);
    let tr = xx + yy;
    if tr.is_nan() || tr <= 0.0 {
        return [0.5f64.ln() as f32, 0.0, 0.0];
    }
    let half_diff = 0.5 * (xx - yy) / tr;
    let xy = xy / tr;
    let r = (half_diff * half_diff + xy * xy).sqrt();
    let l1 = (0.5 + r).max(LOG_EIGEN_FLOOR).ln();
    let l2 = (0.5 - r).max(LOG_EIGEN_FLOOR).ln();
    let m = 0.5 * (l1 + l2);
    let half = 0.5 * (l1 - l2);
    // Major direction (cos 2phi, sin 2phi) = (half_diff, xy) / r.
    let (c2, s2) = if r > 0.0 {
        (half_diff / r, xy / r)
    } else {
        (1.0, 0.0)
    };
    [m as f32, (half * c2) as f32, (half * s2) as f32]
}

/// Signature of a clean stroke (a rank-one tensor) whose tangent is at `angle` (radians,
/// x right, y up).
pub fn stroke_signature(angle: f64) -> [f32; 3] {
    let (nx, ny) = (-angle.sin(), angle.cos());
    log_signature([(nx * nx) as f32, (nx * ny) as f32, (ny * ny) as f32])
}
