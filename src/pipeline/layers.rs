//! Layered drawings (Sec. 8): each layer solved on its own into `OUT/layer_K`, then
//! composited into `OUT`, later layers in front.

use super::outputs::write_normal_pictures;
use super::params::RunParams;
use super::run::{check_sizes, run_layer, LayerImages, RunInputs, RUN_BYTES_PER_PIXEL};
use crate::domain::Mask;
use crate::error::{Error, Result};
use crate::io;
use crate::io::png::RgbImage;
use crate::pipeline::inputs::Hint;
use crate::pipeline::RunRecord;
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;

/// How many layers [`solve_layers`] solves at once: `params.layer_jobs`, or (0) one per
/// thread of the pool, never more than the layers.
pub fn layer_jobs(params: &RunParams, layers: usize) -> usize {
    let jobs = match params.layer_jobs {
        0 => rayon::current_num_threads(),
        n => n,
    };
    jobs.clamp(1, layers.max(1))
}

/// `jobs`, or fewer where the largest layers solved at once would not fit the memory the
/// guard sees: each layer is checked alone when it starts, but side by side their needs
/// add up.
fn affordable_layer_jobs(layers: &[RunInputs], jobs: usize) -> usize {
    if jobs <= 1 {
        return jobs;
    }
    // An unreadable limit is reported by the first layer's own check.
    let Ok(available) = crate::memory::available_bytes() else {
        return 1;
    };
    let mut needs: Vec<u64> = layers
        .iter()
        .map(|l| l.mask.count() as u64 * RUN_BYTES_PER_PIXEL)
        .collect();
    needs.sort_unstable_by(|a, b| b.cmp(a));
    let mut fits = jobs;
    while fits > 1 && needs.iter().take(fits).sum::<u64>() > available {
        fits -= 1;
    }
    if fits < jobs {
        crate::progress::note(&format!(
            "note: layers solved {fits} at a time, not {jobs}: {jobs} side by side would need about {} of memory, {} available",
            crate::memory::human_bytes(needs.iter().take(jobs).sum()),
            crate::memory::human_bytes(available)
        ));
    }
    fits
}

/// Every layer solved into `out/layer_K`, [`layer_jobs`] at a time; the results in layer
/// order. Concurrent layers go largest mask first (so the workers finish close together):
/// the sparse factorizations are sequential, so a second layer fills the core that one
/// layer leaves idle. Each layer's computation is the same whichever thread runs it, so
/// the outputs are the same bytes for any count. The first failing layer (in layer
/// order) is the error; the others stop taking new layers.
fn solve_layers(
    layers: &[RunInputs],
    params: &RunParams,
    out: &Path,
    record: &RunRecord,
) -> Result<Vec<(RunRecord, LayerImages)>> {
    let n = layers.len();
    let solve = |k: usize| -> Result<(RunRecord, LayerImages)> {
        let dir = out.join(format!("layer_{}", k + 1));
        crate::io::ensure_output_dir(&dir)?;
        crate::progress::set_level(k as u32 + 1);
        crate::progress::note(&format!("layer {} of {n}", k + 1));
        let mut layer_record = RunRecord::new(&record.command);
        layer_record.inputs = record
            .inputs
            .iter()
            .filter(|(key, _)| key.ends_with(&format!("[{}]", k + 1)))
            .map(|(a, b)| (a.clone(), b.clone()))
            .collect();
        let result = run_layer(&layers[k], params, Some(&dir), layer_record, None);
        crate::progress::set_level(0);
        result
    };
    let jobs = affordable_layer_jobs(layers, layer_jobs(params, n));
    if jobs == 1 {
        return (0..n).map(solve).collect();
    }
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by_key(|&k| std::cmp::Reverse(layers[k].mask.count()));
    let next = AtomicUsize::new(0);
    let failed = AtomicBool::new(false);
    let slots: Vec<Mutex<Option<Result<(RunRecord, LayerImages)>>>> =
        (0..n).map(|_| Mutex::new(None)).collect();
    std::thread::scope(|scope| {
        for _ in 0..jobs {
            scope.spawn(|| {
                while !failed.load(Ordering::Relaxed) {
                    let Some(&k) = order.get(next.fetch_add(1, Ordering::Relaxed)) else {
                        break;
                    };
                    let result = solve(k);
                    if result.is_err() {
                        failed.store(true, Ordering::Relaxed);
                    }
                    if let Ok(mut slot) = slots[k].lock() {
                        *slot = Some(result);
                    }
                }
            });
        }
    });
    let mut results: Vec<Option<Result<(RunRecord, LayerImages)>>> = slots
        .into_iter()
        .map(|s| s.into_inner().unwrap_or_else(|e| e.into_inner()))
        .collect();
    if let Some(k) = results.iter().position(|r| matches!(r, Some(Err(_)))) {
        if let Some(Err(e)) = results[k].take() {
            return Err(e);
        }
    }
    results
        .into_iter()
        .enumerate()
        .map(|(k, r)| {
            r.unwrap_or_else(|| {
                Err(Error::solver(
                    "layers",
                    format!("layer {} was not solved", k + 1),
                ))
            })
        })
        .collect()
}

/// The pixels inside any of the masks (of the first mask's size): where a hint of a
/// layered drawing may lie.
pub fn union_of_masks(masks: &[&Mask]) -> Mask {
    let Some(first) = masks.first() else {
        return Mask::new(0, 0, Vec::new());
    };
    let (w, h) = (first.width, first.height);
    let inside = (0..w * h)
        .map(|p| {
            masks
                .iter()
                .any(|m| m.width == w && m.height == h && m.inside[p])
        })
        .collect();
    Mask::new(w, h, inside)
}

/// The layers of a drawing as run inputs, each taking the hints that lie in its mask.
pub fn layers_with_hints(loaded: Vec<(RgbImage, Mask)>, hints: &[Hint]) -> Vec<RunInputs> {
    loaded
        .into_iter()
        .map(|(sketch, mask)| {
            let hints = hints
                .iter()
                .filter(|h| {
                    let (c, r) = (h.pixel[0] as usize, h.pixel[1] as usize);
                    c < mask.width && r < mask.height && mask.get(c, r)
                })
                .copied()
                .collect();
            RunInputs {
                sketch,
                mask,
                discontinuities: None,
                theta: None,
                hints,
            }
        })
        .collect()
}

/// Runs several (sketch, mask) layers independently (Sec. 8), each into `out/layer_K`
/// (K from 1), and composites them in order into `out`, later layers in front: a pixel
/// takes the values of the last layer whose result covers it. All inputs are checked
/// before any computation starts.
pub fn run_layers(
    layers: &[RunInputs],
    params: &RunParams,
    out: &Path,
    record: RunRecord,
) -> Result<RunRecord> {
    Ok(run_layers_with_images(layers, params, out, record)?.0)
}

/// The composite's record and arrays, and each layer's (empty for a single layer, whose
/// run writes straight into `out`).
pub type LayeredRun = (RunRecord, LayerImages, Vec<(RunRecord, LayerImages)>);

/// [`run_layers`], returning the arrays of the composite and of every layer too.
pub fn run_layers_with_images(
    layers: &[RunInputs],
    params: &RunParams,
    out: &Path,
    mut record: RunRecord,
) -> Result<LayeredRun> {
    let Some(first) = layers.first() else {
        return Err(Error::input("no layers given"));
    };
    let (w, h) = (first.mask.width, first.mask.height);
    for (k, layer) in layers.iter().enumerate() {
        check_sizes(layer, &format!("layer {}", k + 1))?;
        if (layer.mask.width, layer.mask.height) != (w, h) {
            return Err(Error::input(format!(
                "layer {} is {}x{} but layer 1 is {w}x{h}; layers must have the same size",
                k + 1,
                layer.mask.width,
                layer.mask.height
            )));
        }
    }
    if layers.len() == 1 {
        let (record, images) = run_layer(first, params, Some(out), record, None)?;
        return Ok((record, images, Vec::new()));
    }
    let mut composite = LayerImages {
        u: vec![f32::NAN; w * h * 2],
        v: vec![f32::NAN; w * h * 2],
        normals: None,
        field3d: None,
        transitions: vec![crate::cross::export::NO_EDGE; w * h * 2],
        singularities: Vec::new(),
        depth: None,
        st: None,
    };
    // The layer whose values each pixel shows (0: none): edges are kept only between two
    // pixels of one layer, so a line family never continues into another layer.
    let mut owner = vec![0usize; w * h];
    let mut each = Vec::with_capacity(layers.len());
    let mut sketch = vec![[1.0f32; 3]; w * h];
    let solved = solve_layers(layers, params, out, &record)?;
    for (k, (layer, (layer_record, images))) in layers.iter().zip(solved).enumerate() {
        for p in 0..w * h {
            for (a, b) in sketch[p].iter_mut().zip(layer.sketch.data[p]) {
                *a = a.min(b);
            }
            if !layer.mask.inside[p] {
                continue;
            }
            if images.u[2 * p].is_finite() {
                owner[p] = k + 1;
            }
            overwrite(&mut composite.u, &images.u, p, 2);
            overwrite(&mut composite.v, &images.v, p, 2);
            if let Some(n) = &images.normals {
                let c = composite
                    .normals
                    .get_or_insert_with(|| vec![f32::NAN; w * h * 3]);
                overwrite(c, n, p, 3);
            }
            if let Some(f) = &images.field3d {
                let c = composite
                    .field3d
                    .get_or_insert_with(|| vec![f32::NAN; w * h * 6]);
                overwrite(c, f, p, 6);
            }
        }
        composite
            .singularities
            .extend(images.singularities.iter().map(|e| {
                let mut e = *e;
                e.layer = Some(k + 1);
                e
            }));
        record.masked_pixels += layer_record.masked_pixels;
        record.constrained_pixels += layer_record.constrained_pixels;
        // The composite record carries every layer's warnings, so a reader of the top
        // run.json sees them.
        record.warnings.extend(
            layer_record
                .warnings
                .iter()
                .map(|w| format!("layer {}: {w}", k + 1)),
        );
        record.layers.push(layer_record.clone());
        each.push((layer_record, images));
    }
    record.image_size = [w, h];
    io::npy::write_f32(&out.join("u.npy"), &[h, w, 2], &composite.u)?;
    io::npy::write_f32(&out.join("v.npy"), &[h, w, 2], &composite.v)?;
    for p in 0..w * h {
        let k = owner[p];
        if k == 0 {
            continue;
        }
        let (c, r) = (p % w, p / w);
        for (slot, q) in [(0, (c + 1 < w).then(|| p + 1)), (1, (r > 0).then(|| p - w))] {
            if q.is_some_and(|q| owner[q] == k) {
                composite.transitions[2 * p + slot] = each[k - 1].1.transitions[2 * p + slot];
            }
        }
    }
    // A singularity shows only where its layer is in front.
    composite.singularities.retain(|e| {
        let [c, r] = e.pixel.map(|x| x as usize);
        e.layer.is_some_and(|k| owner[r * w + c] == k)
    });
    io::npy::write_i8(
        &out.join("transitions.npy"),
        &[h, w, 2],
        &composite.transitions,
    )?;
    io::json::write_json(&out.join("singularities.json"), &composite.singularities)?;
    record.outputs = ["u.npy", "v.npy", "transitions.npy", "singularities.json"]
        .map(String::from)
        .to_vec();
    write_composite_pictures(&composite, &sketch, params.hatching_spacing, w, h, out)?;
    record
        .outputs
        .extend(["hatching.png", "cuts.png"].map(String::from));
    if let Some(n) = &composite.normals {
        io::npy::write_f32(&out.join("normals.npy"), &[h, w, 3], n)?;
        write_normal_pictures(w, h, n, &sketch, out)?;
        record
            .outputs
            .extend(["normals.npy", "normal_map.png", "shading.png"].map(String::from));
    }
    if let Some(f) = &composite.field3d {
        io::npy::write_f32(&out.join("field3d.npy"), &[h, w, 6], f)?;
        record.outputs.push("field3d.npy".into());
    }
    record.outputs.push("run.json".into());
    io::json::write_json(&out.join("run.json"), &record)?;
    Ok((record, composite, each))
}

/// dst[p] = src[p] (dim values) when src has a finite value there.
fn overwrite(dst: &mut [f32], src: &[f32], p: usize, dim: usize) {
    let s = &src[p * dim..(p + 1) * dim];
    if s.iter().all(|x| x.is_finite()) {
        dst[p * dim..(p + 1) * dim].copy_from_slice(s);
    }
}

/// hatching.png and cuts.png of the composite: lines stop at layer borders, since the
/// composite's transitions join only pixels of one layer.
fn write_composite_pictures(
    composite: &LayerImages,
    sketch: &[[f32; 3]],
    spacing: f64,
    w: usize,
    h: usize,
    out: &Path,
) -> Result<()> {
    use crate::render::hatching::{self, HatchingField, HatchingStyle, SingularityMark};
    let pairs = |a: &[f32]| -> Vec<[f32; 2]> { a.chunks(2).map(|c| [c[0], c[1]]).collect() };
    let (u, v) = (pairs(&composite.u), pairs(&composite.v));
    let marks: Vec<SingularityMark> = composite
        .singularities
        .iter()
        .map(|s| SingularityMark {
            x: s.center[0],
            y: s.center[1],
            index: s.index,
        })
        .collect();
    let picture = hatching::hatching_field(
        sketch,
        &HatchingField {
            width: w,
            height: h,
            u: &u,
            v: &v,
            transitions: Some(&composite.transitions),
            singularities: &marks,
        },
        &HatchingStyle {
            spacing,
            ..HatchingStyle::default()
        },
    );
    io::png::write_rgb8(&out.join("hatching.png"), w, h, &picture)?;
    io::png::write_rgb8(
        &out.join("cuts.png"),
        w,
        h,
        &crate::render::cuts::cuts_picture(w, h, sketch, &composite.transitions, &marks),
    )
}
