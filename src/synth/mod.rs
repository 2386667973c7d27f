//! Synthetic ground-truth scenes, generated in Rust so that tests never depend on files
//! outside the repository.
//!
//! A scene is an extrusion of a planar profile (an open tube, a sine-wave sheet or a
//! parabolic arch), or a cube seen obliquely ([`cube`], Fig. 23's skewed faces), seen under
//! parallel projection after the rotation
//! `R = Rz(roll) Rx(pitch) Rz(yaw)`. Its profile curves and rulings are the lines of curvature, so the exact per-pixel ground
//! truth (principal directions `U`, `V`, normal, depth) follows from ray casting
//! ([`surface`]). The sketch draws a few of those lines in red and the outline and visible
//! rims in black, anti-aliased ([`curves`], [`raster`], [`contour`]); [`scene`] assembles
//! everything and [`write`] saves it in the format of the reference scenes (`gt/README.md`):
//! pixel = [col, row] with row 0 at the top, vectors in the frame x = image right,
//! y = image up, z = toward the viewer.
//!
//! Everything is deterministic: the same [`SceneParams`] give byte-identical outputs.

pub mod contour;
pub mod cube;
pub mod curves;
pub mod hints;
pub mod raster;
pub mod roots;
pub mod scene;
pub mod specks;
pub mod surface;
pub mod view;
pub mod write;

pub use scene::generate;
pub use view::View;

use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};

/// Smallest accepted image side, in pixels.
pub const MIN_SIZE: usize = 16;
/// Largest accepted image side, in pixels.
pub const MAX_SIZE: usize = 8192;
/// Default view angles of the reference scenes, in degrees.
pub const DEFAULT_YAW_DEG: f64 = 30.0;
pub const DEFAULT_PITCH_DEG: f64 = -35.0;
pub const DEFAULT_ROLL_DEG: f64 = 0.0;
/// Fewest front-facing pixels a view must leave: below this a scene has no interior for
/// hints and no room for strokes, so the view is refused.
pub const MIN_VISIBLE_PIXELS: usize = 64;
/// Default width of the red curvature strokes, in pixels.
pub const DEFAULT_RED_WIDTH_PX: f64 = 2.5;
/// Default width of the black outline strokes, in pixels.
pub const DEFAULT_BLACK_WIDTH_PX: f64 = 2.0;
/// Widest accepted stroke, in pixels.
pub const MAX_STROKE_WIDTH_PX: f64 = 64.0;
/// Most strokes accepted per line family.
pub const MAX_LINES_PER_FAMILY: usize = 1000;

/// Which surface a scene shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SceneKind {
    /// An open tube of radius 1, t in [-1.4, 1.4]; its inside is excluded from the mask.
    Cylinder,
    /// The sheet z = 0.28 sin(pi x), x in [-1.6, 1.6], t in [-1.2, 1.2].
    Wave,
    /// The parabolic vault z = 0.9 (1 - (x / 1.2)^2), x in [-1.2, 1.2], t in [-1.2, 1.2].
    Arch,
    /// The cube [-1, 1]^3 seen obliquely ([`cube`]): three visible faces that are
    /// parallelograms in the image (Fig. 23), flat, with straight strokes along their edges.
    #[serde(rename = "skewed_cube")]
    SkewedCube,
}

impl SceneKind {
    /// All kinds, in the order they are listed to users.
    pub const ALL: [SceneKind; 4] = [
        SceneKind::Cylinder,
        SceneKind::Wave,
        SceneKind::Arch,
        SceneKind::SkewedCube,
    ];
    /// The kinds that extrude a profile ([`surface::Surface`]).
    pub const EXTRUSIONS: [SceneKind; 3] = [SceneKind::Cylinder, SceneKind::Wave, SceneKind::Arch];

    /// The lowercase name used on the command line and in `scene.json`.
    pub fn name(self) -> &'static str {
        match self {
            SceneKind::Cylinder => "cylinder",
            SceneKind::Wave => "wave",
            SceneKind::Arch => "arch",
            SceneKind::SkewedCube => "skewed_cube",
        }
    }

    /// Profile curves and rulings drawn by default, as in the reference scenes (for the
    /// cube: lines along each visible face's first and second edge direction).
    pub fn default_lines(self) -> (usize, usize) {
        match self {
            SceneKind::Cylinder => (6, 12),
            SceneKind::Wave | SceneKind::Arch => (6, 7),
            SceneKind::SkewedCube => (cube::CUBE_LINES_PER_FAMILY, cube::CUBE_LINES_PER_FAMILY),
        }
    }

    /// The default view (yaw, pitch, roll), degrees: the reference scenes' for the
    /// extrusions, [`cube::CUBE_VIEW_DEG`] for the cube.
    pub fn default_view(self) -> (f64, f64, f64) {
        match self {
            SceneKind::SkewedCube => cube::CUBE_VIEW_DEG,
            _ => (DEFAULT_YAW_DEG, DEFAULT_PITCH_DEG, DEFAULT_ROLL_DEG),
        }
    }
}

impl std::fmt::Display for SceneKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for SceneKind {
    type Err = Error;

    fn from_str(s: &str) -> Result<Self> {
        let wanted = s.trim().to_ascii_lowercase();
        SceneKind::ALL
            .into_iter()
            .find(|k| k.name() == wanted)
            .ok_or_else(|| {
                let choices: Vec<&str> = SceneKind::ALL.iter().map(|k| k.name()).collect();
                Error::input(format!(
                    "unknown scene '{s}' (choices: {})",
                    choices.join(", ")
                ))
            })
    }
}

/// Everything that defines a synthetic scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneParams {
    pub kind: SceneKind,
    /// Image width in pixels.
    pub width: usize,
    /// Image height in pixels.
    pub height: usize,
    /// View rotation `R = Rz(roll) Rx(pitch) Rz(yaw)`, degrees. At yaw = pitch = roll = 0
    /// the object z axis points at the viewer (the sheets are seen face-on, the tube from
    /// its side). Pitch turns about the image x axis: `Rx(p)` sends the (yawed) object y to
    /// `(0, cos p, sin p)` and object z to `(0, -sin p, cos p)`, so a positive pitch
    /// tilts the object's +y end (the image top at pitch 0) toward the viewer, and the
    /// default negative pitch tilts it away.
    pub yaw_deg: f64,
    pub pitch_deg: f64,
    pub roll_deg: f64,
    /// Width of the red curvature strokes, pixels.
    pub red_width_px: f64,
    /// Width of the black outline and rim strokes, pixels.
    pub black_width_px: f64,
    /// Number of profile curves (constant t) drawn, cell-centred over the t range.
    pub profile_lines: usize,
    /// Number of rulings (constant profile parameter) drawn.
    pub ruling_lines: usize,
}

impl SceneParams {
    /// The reference scene's parameters (view, stroke widths, lines per family) at the
    /// requested image size.
    pub fn new(kind: SceneKind, width: usize, height: usize) -> Self {
        let (profile_lines, ruling_lines) = kind.default_lines();
        let (yaw_deg, pitch_deg, roll_deg) = kind.default_view();
        SceneParams {
            kind,
            width,
            height,
            yaw_deg,
            pitch_deg,
            roll_deg,
            red_width_px: DEFAULT_RED_WIDTH_PX,
            black_width_px: DEFAULT_BLACK_WIDTH_PX,
            profile_lines,
            ruling_lines,
        }
    }

    /// Refuses sizes, angles, widths and line counts that cannot make a scene.
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [("width", self.width), ("height", self.height)] {
            if !(MIN_SIZE..=MAX_SIZE).contains(&v) {
                return Err(Error::input(format!(
                    "synthetic scene {name} {v} is out of range ({MIN_SIZE} to {MAX_SIZE} pixels)"
                )));
            }
        }
        for (name, v) in [
            ("yaw", self.yaw_deg),
            ("pitch", self.pitch_deg),
            ("roll", self.roll_deg),
        ] {
            if !v.is_finite() {
                return Err(Error::input(format!(
                    "synthetic scene {name} angle {v} is not finite"
                )));
            }
        }
        for (name, v) in [("red", self.red_width_px), ("black", self.black_width_px)] {
            if !(v > 0.0 && v <= MAX_STROKE_WIDTH_PX) {
                return Err(Error::input(format!(
                    "synthetic scene {name} stroke width {v} px is out of range (0 to {MAX_STROKE_WIDTH_PX})"
                )));
            }
        }
        for (name, v) in [
            ("profile", self.profile_lines),
            ("ruling", self.ruling_lines),
        ] {
            if v > MAX_LINES_PER_FAMILY {
                return Err(Error::input(format!(
                    "synthetic scene: {v} {name} lines is too many (at most {MAX_LINES_PER_FAMILY})"
                )));
            }
        }
        Ok(())
    }
}

/// A lean hint: at `pixel` ([col, row]) the normal's image-plane part points toward `lean`
/// (unit, x right, y up).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Hint {
    pub pixel: [u32; 2],
    pub lean: [f64; 2],
}

/// Facts about a generated scene that `scene.json` reports.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneInfo {
    /// Profile curves and rulings with a visible part.
    pub visible_lines: [usize; 2],
    /// Pixels whose nearest hit is the inside of the tube (left out of the mask).
    pub back_facing_pixels: usize,
    /// Pixels with a `theta` value.
    pub stroke_pixels: usize,
    /// Largest |U . V| inside the mask.
    pub max_abs_u_dot_v: f64,
    /// The cube's visible faces with their exact image-space edge directions (empty for
    /// the extrusions).
    pub faces: Vec<cube::FaceTruth>,
}

/// A generated scene: the sketch, its mask and the exact ground truth. Per-pixel arrays are
/// row-major `height` x `width`.
#[derive(Debug, Clone)]
pub struct SyntheticScene {
    pub params: SceneParams,
    pub width: usize,
    pub height: usize,
    /// RGB8, `3 * width * height` bytes.
    pub sketch_rgb: Vec<u8>,
    /// Pixels whose centre sees the front of the surface.
    pub mask: crate::domain::Mask,
    /// Unit normals facing the viewer (z > 0); NaN outside the mask.
    pub normals: Vec<[f64; 3]>,
    /// Unit 3D principal direction along the profile curves (view frame); NaN outside.
    pub u3: Vec<[f64; 3]>,
    /// Unit 3D principal direction along the rulings (view frame); NaN outside.
    pub v3: Vec<[f64; 3]>,
    /// View-frame z of the visible hit (larger is nearer); NaN outside.
    pub depth: Vec<f64>,
    /// Angle in [0, pi) of the projected curvature line at red-stroke pixels; NaN elsewhere.
    pub theta: Vec<f64>,
    pub hints: Vec<Hint>,
    /// The camera: rotation, pixels per unit, pixel position of the view origin.
    pub view: View,
    pub info: SceneInfo,
}
