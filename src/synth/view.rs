//! The camera of a synthetic scene: a rotation into the view frame followed by a parallel
//! (orthographic) projection onto the pixel grid.
//!
//! View frame: x = image right, y = image up, z = toward the viewer. A view point (x, y)
//! lands on pixel coordinates `col = center[0] + scale * x`, `row = center[1] - scale * y`,
//! where integer pixel coordinates are pixel centres and row 0 is the top row.

use nalgebra::{Matrix3, Vector3};

/// Fraction of each image side left empty on both sides of the projected object.
pub const FIT_MARGIN_FRACTION: f64 = 0.1;

/// Rotation `R = Rz(roll) * Rx(pitch) * Rz(yaw)` (angles in degrees), taking object
/// coordinates to view coordinates: `p_view = R * p_object`.
pub fn rotation_from_angles(yaw_deg: f64, pitch_deg: f64, roll_deg: f64) -> Matrix3<f64> {
    rot_z(roll_deg.to_radians()) * rot_x(pitch_deg.to_radians()) * rot_z(yaw_deg.to_radians())
}

fn rot_z(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

fn rot_x(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
}

/// Rotation plus the fit of the view plane onto the image.
#[derive(Debug, Clone, PartialEq)]
pub struct View {
    /// Object-to-view rotation.
    pub rotation: Matrix3<f64>,
    /// Pixels per object unit.
    pub scale: f64,
    /// Pixel coordinates [col, row] of the view-frame origin.
    pub center: [f64; 2],
}

impl View {
    /// Fits the view-plane bounding box `[[x_min, x_max], [y_min, y_max]]` into a
    /// `width` x `height` image with [`FIT_MARGIN_FRACTION`] free on every side, centred.
    /// `None` when the box is empty or degenerate.
    pub fn fit(
        rotation: Matrix3<f64>,
        bbox: [[f64; 2]; 2],
        width: usize,
        height: usize,
    ) -> Option<View> {
        let extent_x = bbox[0][1] - bbox[0][0];
        let extent_y = bbox[1][1] - bbox[1][0];
        if !(extent_x > 0.0 && extent_y > 0.0 && extent_x.is_finite() && extent_y.is_finite()) {
            return None;
        }
        let usable = 1.0 - 2.0 * FIT_MARGIN_FRACTION;
        let scale = usable * (width as f64 / extent_x).min(height as f64 / extent_y);
        let mid_x = 0.5 * (bbox[0][0] + bbox[0][1]);
        let mid_y = 0.5 * (bbox[1][0] + bbox[1][1]);
        // The image centre in pixel coordinates is ((W - 1) / 2, (H - 1) / 2).
        let center = [
            0.5 * (width as f64 - 1.0) - scale * mid_x,
            0.5 * (height as f64 - 1.0) + scale * mid_y,
        ];
        Some(View {
            rotation,
            scale,
            center,
        })
    }

    /// Object point to view frame.
    #[inline]
    pub fn to_view(&self, p_object: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * p_object
    }

    /// View-plane point (x, y) to pixel coordinates [col, row].
    #[inline]
    pub fn to_pixel(&self, x: f64, y: f64) -> [f64; 2] {
        [
            self.center[0] + self.scale * x,
            self.center[1] - self.scale * y,
        ]
    }

    /// Pixel coordinates [col, row] to the view-plane point (x, y).
    #[inline]
    pub fn from_pixel(&self, col: f64, row: f64) -> [f64; 2] {
        [
            (col - self.center[0]) / self.scale,
            (self.center[1] - row) / self.scale,
        ]
    }
}
