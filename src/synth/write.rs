//! Saving a synthetic scene in the layout of the reference scenes (`gt/README.md`):
//! `sketch.png`, `mask.png`, `hints.json`, `scene.json` and `gt/*.npy` (float32, NaN outside
//! the mask).

use super::surface::Surface;
use super::SyntheticScene;
use crate::error::Result;
use crate::io::{self, json::write_json, npy::write_f32, png};
use serde_json::json;
use std::path::Path;

/// Bendfield's clean-sketch preset (paper Sec. 9), suggested for these scenes.
const SUGGESTED_SIGMA_S: f64 = 3.0;
const SUGGESTED_W_STROKES: f64 = 0.1;

impl SyntheticScene {
    /// Creates `dir` and `dir/gt` and writes every file of the scene.
    pub fn write(&self, dir: &Path) -> Result<()> {
        let gt = dir.join("gt");
        io::ensure_output_dir(dir)?;
        io::ensure_output_dir(&gt)?;
        let (w, h) = (self.width, self.height);
        png::write_rgb8(&dir.join("sketch.png"), w, h, &self.sketch_rgb)?;
        let mask: Vec<u8> = self
            .mask
            .inside
            .iter()
            .map(|&b| if b { 255 } else { 0 })
            .collect();
        png::write_luma8(&dir.join("mask.png"), w, h, &mask)?;
        write_json(&dir.join("hints.json"), &json!({ "hints": self.hints }))?;
        write_json(&dir.join("scene.json"), &self.description())?;

        let flat = |v: &[[f64; 3]], k: usize| -> Vec<f32> {
            v.iter()
                .flat_map(|a| a[..k].iter().map(|&x| x as f32))
                .collect()
        };
        let plain = |v: &[f64]| -> Vec<f32> { v.iter().map(|&x| x as f32).collect() };
        write_f32(&gt.join("normals.npy"), &[h, w, 3], &flat(&self.normals, 3))?;
        write_f32(&gt.join("u.npy"), &[h, w, 2], &flat(&self.u3, 2))?;
        write_f32(&gt.join("v.npy"), &[h, w, 2], &flat(&self.v3, 2))?;
        write_f32(&gt.join("theta.npy"), &[h, w], &plain(&self.theta))?;
        write_f32(&gt.join("depth.npy"), &[h, w], &plain(&self.depth))?;
        Ok(())
    }

    /// The `scene.json` record: surface, view, strokes and counts.
    pub fn description(&self) -> serde_json::Value {
        let p = &self.params;
        let surface = match Surface::reference(p.kind) {
            None => super::cube::description(&self.info.faces),
            Some(Surface::Cylinder { radius, t_range }) => json!({
                "kind": "cylinder", "r": radius, "t": t_range,
                "profile_plane": "object xz", "extrusion_axis": "object y",
            }),
            Some(Surface::Wave {
                amplitude,
                wavelength,
                x_range,
                t_range,
            }) => json!({
                "kind": "wave", "A": amplitude, "wavelength": wavelength, "x": x_range, "t": t_range,
                "profile_plane": "object xz", "extrusion_axis": "object y",
            }),
            Some(Surface::Arch {
                height,
                half_width,
                t_range,
            }) => json!({
                "kind": "arch", "profile": "z = h (1 - (x / a)^2)", "h": height, "a": half_width,
                "x": [-half_width, half_width], "t": t_range,
                "profile_plane": "object xz", "extrusion_axis": "object y",
            }),
        };
        let r = &self.view.rotation;
        let rows: Vec<[f64; 3]> = (0..3).map(|i| [r[(i, 0)], r[(i, 1)], r[(i, 2)]]).collect();
        json!({
            "name": p.kind.name(),
            "generator": "bendfield::synth",
            "surface": surface,
            "image_size": [self.width, self.height],
            "view": {
                "projection": "orthographic",
                "rotation": "R = Rz(roll) @ Rx(pitch) @ R_z(yaw); p_view = R @ P_object",
                "yaw_axis": "z",
                "yaw_deg": p.yaw_deg,
                "pitch_deg": p.pitch_deg,
                "roll_deg": p.roll_deg,
                "R": rows,
                "scale_px_per_unit": self.view.scale,
                "center_px": self.view.center,
            },
            "lines_per_family": {
                "profiles": p.profile_lines,
                "rulings": p.ruling_lines,
                "visible": self.info.visible_lines,
            },
            "strokes": {
                "sketchy": false,
                "red_width_px": p.red_width_px,
                "black_width_px": p.black_width_px,
                "black_lines": if p.kind == super::SceneKind::SkewedCube {
                    "the edges of the visible faces"
                } else {
                    "mask boundary + visible rims of the patch"
                },
                "stroke_pixels": self.info.stroke_pixels,
            },
            "suggested_params": { "sigma_s": SUGGESTED_SIGMA_S, "w_strokes": SUGGESTED_W_STROKES },
            "pixels": self.mask.count(),
            "checks": {
                "max_abs_U_dot_V": self.info.max_abs_u_dot_v,
                "back_facing_pixels_excluded": self.info.back_facing_pixels,
            },
        })
    }
}
