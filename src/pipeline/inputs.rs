//! Loading and validating inputs: each problem is reported with the file it came from.

use crate::domain::{Mask, PixelGraph};
use crate::error::{Error, Result};
use crate::io;
use crate::terms::vector_strokes::StrokeConstraint;
use std::path::Path;

/// Reads a mask PNG and refuses an empty one.
pub fn load_mask(path: &Path) -> Result<Mask> {
    let mask = io::png::read_mask(path)?;
    if mask.count() == 0 {
        return Err(Error::bad_file(
            path,
            "mask is empty (no pixel above 50% gray)",
        ));
    }
    Ok(mask)
}

/// Reads `theta.npy` (H, W): stroke angles in radians at constrained pixels, NaN elsewhere.
/// Refuses a wrong shape or dtype, infinities, and a file without any angle inside the mask.
pub fn load_theta(path: &Path, mask: &Mask) -> Result<Vec<f64>> {
    let arr = io::npy::read_f32(path)?;
    theta_of(&arr.shape, &arr.data, mask).map_err(|m| Error::bad_file(path, m))
}

/// Stroke angles of shape `shape` checked against the mask (what [`load_theta`] refuses,
/// in the same words, without the file name): for callers that hold the array in memory.
pub fn theta_of(
    shape: &[usize],
    data: &[f32],
    mask: &Mask,
) -> std::result::Result<Vec<f64>, String> {
    if shape != [mask.height, mask.width] {
        return Err(format!(
            "shape {shape:?}, expected [{}, {}] (the mask's height, width)",
            mask.height, mask.width
        ));
    }
    if let Some(k) = data.iter().position(|v| v.is_infinite()) {
        return Err(format!(
            "infinite angle at pixel [{}, {}]; use NaN for no constraint",
            k % mask.width,
            k / mask.width
        ));
    }
    let inside = data
        .iter()
        .zip(&mask.inside)
        .filter(|(v, &m)| m && v.is_finite())
        .count();
    if inside == 0 {
        return Err("no finite angle inside the mask".into());
    }
    Ok(data.iter().map(|&v| v as f64).collect())
}

/// Stroke constraints (weight 1) at the nodes where `theta` is finite.
pub fn constraints_from_theta(graph: &PixelGraph, theta: &[f64]) -> Vec<StrokeConstraint> {
    graph
        .pixels()
        .iter()
        .enumerate()
        .filter_map(|(n, px)| {
            let t = theta[px[1] as usize * graph.width + px[0] as usize];
            t.is_finite().then_some(StrokeConstraint {
                node: n as u32,
                theta: t,
                weight: 1.0,
            })
        })
        .collect()
}

/// A mask patch (connected component) that has no stroke constraint.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct UnconstrainedPatch {
    pub pixels: usize,
    /// Its first pixel in row-major order, [col, row].
    pub first_pixel: [u32; 2],
}

impl std::fmt::Display for UnconstrainedPatch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "mask patch of {} pixels starting at pixel [{}, {}] has no stroke constraint; left out (NaN in the outputs)",
            self.pixels, self.first_pixel[0], self.first_pixel[1]
        )
    }
}

/// The patches of `graph` without any constrained node. Their unknowns would be
/// undetermined, so the pipeline leaves them out (documented fallback) and reports each;
/// when no patch at all is constrained it is an error.
pub fn unconstrained_patches(
    graph: &PixelGraph,
    constrained: &[u32],
) -> Result<Vec<UnconstrainedPatch>> {
    let mut has = vec![false; graph.n_components()];
    for &n in constrained {
        has[graph.components()[n as usize] as usize] = true;
    }
    let mut first = vec![u32::MAX; graph.n_components()];
    for (node, &c) in graph.components().iter().enumerate() {
        if first[c as usize] == u32::MAX {
            first[c as usize] = node as u32;
        }
    }
    let patches: Vec<UnconstrainedPatch> = (0..graph.n_components())
        .filter(|&c| !has[c])
        .map(|c| UnconstrainedPatch {
            pixels: graph.component_sizes()[c],
            first_pixel: graph.pixel(first[c]),
        })
        .collect();
    if patches.len() == graph.n_components() {
        return Err(Error::input(format!(
            "no stroke constraint inside the mask ({} pixels in {} patches); nothing to extrapolate",
            graph.n_nodes(),
            graph.n_components()
        )));
    }
    Ok(patches)
}

/// Pixel flags (row-major) of the nodes in patches without constraints.
pub fn pixels_of_unconstrained(graph: &PixelGraph, constrained: &[u32]) -> Vec<bool> {
    let mut has = vec![false; graph.n_components()];
    for &n in constrained {
        has[graph.components()[n as usize] as usize] = true;
    }
    let mut out = vec![false; graph.width * graph.height];
    for (node, px) in graph.pixels().iter().enumerate() {
        if !has[graph.components()[node] as usize] {
            out[px[1] as usize * graph.width + px[0] as usize] = true;
        }
    }
    out
}

/// One user hint: at `pixel` the surface normal's image-plane part points toward `lean`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Hint {
    pub pixel: [i64; 2],
    pub lean: [f64; 2],
}

#[derive(Debug, Clone)]
struct HintsFile {
    hints: Vec<Hint>,
}

/// The hints of a parsed `hints.json`, or what is wrong with it in user words (the field
/// at fault named: `hint 2: lean must be two numbers [dx, dy], found [1,0,0]`).
fn hints_of(v: &serde_json::Value) -> std::result::Result<HintsFile, String> {
    const FORMAT: &str = r#"expected {"hints": [{"pixel": [col, row], "lean": [dx, dy]}, ...]}"#;
    let top = v
        .as_object()
        .ok_or_else(|| format!("not a hints file: {FORMAT}"))?;
    if let Some(k) = top.keys().find(|k| *k != "hints") {
        return Err(format!("unknown field {k:?}: {FORMAT}"));
    }
    let list = top
        .get("hints")
        .ok_or_else(|| format!("no \"hints\" list: {FORMAT}"))?
        .as_array()
        .ok_or_else(|| format!("\"hints\" must be a list: {FORMAT}"))?;
    let mut hints = Vec::with_capacity(list.len());
    for (k, h) in list.iter().enumerate() {
        let h = h.as_object().ok_or_else(|| {
            format!("hint {k} must be an object {{\"pixel\": [col, row], \"lean\": [dx, dy]}}")
        })?;
        if let Some(f) = h.keys().find(|f| *f != "pixel" && *f != "lean") {
            return Err(format!(
                "hint {k}: unknown field {f:?} (a hint has pixel and lean)"
            ));
        }
        let pair = |name: &str, what: &str| -> std::result::Result<Vec<f64>, String> {
            let field = h
                .get(name)
                .ok_or_else(|| format!("hint {k}: no {name} {what}"))?;
            match field.as_array() {
                Some(a) if a.len() == 2 && a.iter().all(serde_json::Value::is_number) => {
                    Ok(a.iter().filter_map(serde_json::Value::as_f64).collect())
                }
                _ => Err(format!(
                    "hint {k}: {name} must be two numbers {what}, found {field}"
                )),
            }
        };
        let pixel = pair("pixel", "[col, row]")?;
        if pixel.iter().any(|x| x.fract() != 0.0 || x.abs() > 1e9) {
            return Err(format!(
                "hint {k}: pixel must be whole numbers [col, row], found {}",
                h["pixel"]
            ));
        }
        let lean = pair("lean", "[dx, dy]")?;
        hints.push(Hint {
            pixel: [pixel[0] as i64, pixel[1] as i64],
            lean: [lean[0], lean[1]],
        });
    }
    Ok(HintsFile { hints })
}

/// Reads `hints.json` and refuses malformed files, hints outside the image or the mask,
/// and lean vectors that are zero or not finite.
pub fn load_hints(path: &Path, mask: &Mask) -> Result<Vec<Hint>> {
    let value: serde_json::Value = io::json::read_json(path)?;
    hints_from_json(&value, mask).map_err(|m| Error::bad_file(path, m))
}

/// The hints of a hints.json document checked against the mask (what [`load_hints`]
/// refuses, in the same words, without the file name).
pub fn hints_from_json(
    value: &serde_json::Value,
    mask: &Mask,
) -> std::result::Result<Vec<Hint>, String> {
    let file = hints_of(value)?;
    for (k, h) in file.hints.iter().enumerate() {
        let [c, r] = h.pixel;
        if c < 0 || r < 0 || c as usize >= mask.width || r as usize >= mask.height {
            return Err(format!(
                "hint {k}: pixel [{c}, {r}] is outside the {}x{} image",
                mask.width, mask.height
            ));
        }
        if !mask.get(c as usize, r as usize) {
            return Err(format!("hint {k}: pixel [{c}, {r}] is outside the mask"));
        }
        let n = h.lean[0].hypot(h.lean[1]);
        if !n.is_finite() || n == 0.0 {
            return Err(format!(
                "hint {k}: lean {:?} must be a finite nonzero vector",
                h.lean
            ));
        }
    }
    Ok(file.hints)
}
