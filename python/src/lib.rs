//! `bendfield._native`: the pipeline on numpy arrays, in memory
//! ([`bendfield::pipeline::run::run_in_memory`]), and `bendfield batch`. The Python
//! package (`bendfield/__init__.py`) wraps these in `run`, `Result` and `batch`.
//!
//! Inputs are checked with the command line's checks and messages (the argument's name in
//! place of the file's); every error, and any panic, reaches Python as one `ValueError` (a
//! panic as `RuntimeError`) line. Solves run with the GIL released.

use bendfield::cli::run::{params_of, PresetArg, RunArgs, StageArg};
use bendfield::io::png::{self, RgbImage};
use bendfield::pipeline::run::{run_in_memory, run_layers_in_memory, LayerImages, MemoryRun};
use bendfield::pipeline::{inputs, RunRecord};
use bendfield::spec::Registry;
use numpy::{PyArray1, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::PathBuf;

fn value_error(msg: impl Into<String>) -> PyErr {
    PyValueError::new_err(msg.into())
}

/// Samples of an array argument: (shape, samples in [0, 1] as f32) from uint8 (/255, as a
/// PNG is read) or float32 (clamped); any other dtype refused.
fn samples(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<(Vec<usize>, Vec<f32>)> {
    if let Ok(a) = obj.extract::<PyReadonlyArrayDyn<'_, u8>>() {
        let shape = a.shape().to_vec();
        let bytes: Vec<u8> = a.as_array().iter().copied().collect();
        return Ok((shape, bytes.iter().map(|&b| b as f32 / 255.0).collect()));
    }
    if let Ok(a) = obj.extract::<PyReadonlyArrayDyn<'_, f32>>() {
        return Ok((a.shape().to_vec(), a.as_array().iter().copied().collect()));
    }
    let dtype = obj
        .getattr("dtype")
        .and_then(|d| d.str().map(|s| s.to_string()))
        .unwrap_or_else(|_| {
            obj.get_type()
                .name()
                .map(|n| n.to_string())
                .unwrap_or_default()
        });
    Err(value_error(format!(
        "{name}: expected a uint8 or float32 numpy array, found {dtype}"
    )))
}

/// An image argument: (H, W) gray or (H, W, 3) RGB, uint8 or float32.
fn image(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<RgbImage> {
    let is_u8 = obj.extract::<PyReadonlyArrayDyn<'_, u8>>().is_ok();
    let (shape, data) = samples(name, obj)?;
    let (h, w, channels) = match shape[..] {
        [h, w] => (h, w, 1),
        [h, w, 1] => (h, w, 1),
        [h, w, 3] => (h, w, 3),
        _ => {
            return Err(value_error(format!(
                "{name}: expected an (H, W) gray or (H, W, 3) RGB array, found shape {shape:?}"
            )))
        }
    };
    if h == 0 || w == 0 {
        return Err(value_error(format!("{name}: image has zero size")));
    }
    if data.iter().any(|v| !v.is_finite()) {
        return Err(value_error(format!(
            "{name}: the image holds NaN or infinite values"
        )));
    }
    // uint8 samples take exactly the values the PNG reader gives them (v / 255).
    Ok(if is_u8 {
        let bytes: Vec<u8> = data.iter().map(|v| (v * 255.0).round() as u8).collect();
        png::rgb_from_u8(w, h, channels, &bytes)
    } else {
        png::rgb_from_f32(w, h, channels, &data)
    })
}

fn preset(name: &str) -> PyResult<PresetArg> {
    match name {
        "clean" => Ok(PresetArg::Clean),
        "default" => Ok(PresetArg::Default),
        "sketchy" => Ok(PresetArg::Sketchy),
        _ => Err(value_error(format!(
            "preset {name:?}: expected clean, default or sketchy"
        ))),
    }
}

fn stage(name: &str) -> PyResult<StageArg> {
    match name {
        "cross_field" => Ok(StageArg::CrossField),
        "bend2d" => Ok(StageArg::Bend2d),
        "bend3d" => Ok(StageArg::Bend3d),
        "height" => Ok(StageArg::Height),
        "param" => Ok(StageArg::Param),
        _ => Err(value_error(format!(
            "stop_after {name:?}: expected cross_field, bend2d, bend3d, height or param"
        ))),
    }
}

/// `bendfield run`'s arguments for the spec options (the images come as arrays).
fn run_args(
    preset_name: &str,
    energy: Option<String>,
    energy_text: Option<(String, String)>,
    set: Vec<String>,
    stop_after: Option<&str>,
) -> PyResult<RunArgs> {
    Ok(RunArgs {
        sketch: Vec::new(),
        mask: Vec::new(),
        layers: None,
        discontinuities: None,
        hints: None,
        theta: None,
        preset: preset(preset_name)?,
        energy: energy.map(PathBuf::from),
        energy_text,
        set,
        texture: None,
        hatching_spacing: bendfield::render::hatching::SPACING,
        stop_after: stop_after.map(stage).transpose()?,
        warm_start: None,
        out: PathBuf::from("."),
        force: false,
        json: false,
        layer_jobs: None,
        check_single_level: false,
    })
}

/// The pipeline as the command line runs it: factor sequentially, no spinners.
fn like_the_cli() {
    faer::set_global_parallelism(faer::Par::Seq);
    bendfield::progress::set_quiet(true);
}

/// Runs `f` catching a panic as an error line.
fn guarded<T>(f: impl FnOnce() -> bendfield::Result<T>) -> PyResult<T> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)) {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(e)) => Err(value_error(e.to_string())),
        Err(p) => {
            let msg = p
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| p.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "panic".into());
            Err(PyRuntimeError::new_err(format!(
                "internal error (a bug in bendfield): {msg}"
            )))
        }
    }
}

fn array<'py>(py: Python<'py>, data: Vec<f32>, shape: &[usize]) -> PyResult<Bound<'py, PyAny>> {
    Ok(PyArray1::from_vec(py, data)
        .reshape(shape.to_vec())?
        .into_any())
}

/// One progress-reporting run at a time: the library's progress sink is global.
static PROGRESS_RUN: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Runs `f` (the solve, GIL released) with the library's progress sink
/// (`bendfield::progress::set_sink`) sending every event to this thread, which calls
/// `callback(stage, event, iteration, seconds)` with the GIL. The first exception of the
/// callback is raised after the run (the solve is not interrupted).
fn with_progress<T: Send>(
    py: Python<'_>,
    callback: Py<PyAny>,
    f: impl FnOnce() -> PyResult<T> + Send,
) -> PyResult<T> {
    let (result, failure) = py.detach(|| {
        let _one = PROGRESS_RUN.lock().unwrap_or_else(|e| e.into_inner());
        let (tx, rx) = std::sync::mpsc::channel::<(String, &'static str, Option<u64>, f64)>();
        let sink_tx = std::sync::Mutex::new(tx);
        bendfield::progress::set_sink(Some(Box::new(move |e| {
            if let Ok(tx) = sink_tx.lock() {
                let _ = tx.send((e.stage.clone(), e.event, e.iteration, e.seconds));
            }
        })));
        let mut failure: Option<PyErr> = None;
        let result = std::thread::scope(|s| {
            let solve = s.spawn(|| {
                let r = f();
                // The sink (and with it the last sender) goes: the loop below ends.
                bendfield::progress::set_sink(None);
                r
            });
            for (stage, event, iter, seconds) in rx.iter() {
                if failure.is_none() {
                    Python::attach(|py| {
                        if let Err(e) = callback.call1(py, (stage, event, iter, seconds)) {
                            failure = Some(e);
                        }
                    });
                }
            }
            solve.join().unwrap_or_else(|_| {
                bendfield::progress::set_sink(None);
                Err(PyRuntimeError::new_err(
                    "internal error: the solve thread panicked",
                ))
            })
        });
        (result, failure)
    });
    match failure {
        Some(e) => Err(e),
        None => result,
    }
}

/// Theta (float32 stroke angles) checked against the mask as `--theta` is.
fn theta_arg(t: &Bound<'_, PyAny>, mask: &bendfield::domain::Mask) -> PyResult<Vec<f64>> {
    let Ok(a) = t.extract::<PyReadonlyArrayDyn<'_, f32>>() else {
        return Err(value_error(format!(
            "theta: expected a float32 numpy array, found {}",
            t.getattr("dtype")
                .and_then(|d| d.str().map(|s| s.to_string()))
                .unwrap_or_default()
        )));
    };
    let data: Vec<f32> = a.as_array().iter().copied().collect();
    inputs::theta_of(a.shape(), &data, mask).map_err(|m| value_error(format!("theta: {m}")))
}

/// A (sketch, mask) pair of array arguments, checked as the command line checks its PNGs
/// (`what` names them in messages: "sketch" or "layers[2].sketch").
fn layer_images(
    what: &str,
    sketch: &Bound<'_, PyAny>,
    mask: &Bound<'_, PyAny>,
) -> PyResult<(RgbImage, bendfield::domain::Mask)> {
    let (sketch_name, mask_name) = match what {
        "" => ("sketch".to_string(), "mask".to_string()),
        w => (format!("{w}.sketch"), format!("{w}.mask")),
    };
    let sketch = image(&sketch_name, sketch)?;
    let mask = png::mask_of(&image(&mask_name, mask)?);
    if mask.count() == 0 {
        return Err(value_error(format!(
            "{mask_name}: mask is empty (no pixel above 50% gray)"
        )));
    }
    if bendfield::sketch::is_blank(&sketch) {
        return Err(value_error(format!(
            "{sketch_name}: the sketch is blank (all white): there are no strokes to analyse"
        )));
    }
    if (sketch.width, sketch.height) != (mask.width, mask.height) {
        return Err(value_error(format!(
            "{sketch_name} is {}x{} but the mask is {}x{}",
            sketch.width, sketch.height, mask.width, mask.height
        )));
    }
    Ok((sketch, mask))
}

/// The arrays of one result as a dict (u, v, transitions, normals, field3d, depth, st,
/// singularities_json, singularities_file, record_json).
fn result_dict<'py>(
    py: Python<'py>,
    record: &RunRecord,
    images: LayerImages,
) -> PyResult<Bound<'py, PyDict>> {
    let [w, h] = record.image_size;
    let out = PyDict::new(py);
    out.set_item("u", array(py, images.u, &[h, w, 2])?)?;
    out.set_item("v", array(py, images.v, &[h, w, 2])?)?;
    out.set_item(
        "transitions",
        PyArray1::from_vec(py, images.transitions).reshape(vec![h, w, 2])?,
    )?;
    if let Some(n) = images.normals {
        out.set_item("normals", array(py, n, &[h, w, 3])?)?;
    }
    if let Some(f) = images.field3d {
        out.set_item("field3d", array(py, f, &[h, w, 6])?)?;
    }
    if let Some(d) = images.depth {
        out.set_item("depth", array(py, d, &[h, w])?)?;
    }
    if let Some(st) = images.st {
        out.set_item("st", array(py, st, &[h, w, 2])?)?;
    }
    out.set_item(
        "singularities_json",
        serde_json::to_string(&images.singularities).unwrap_or_default(),
    )?;
    out.set_item(
        "record_json",
        serde_json::to_string(record).unwrap_or_default(),
    )?;
    Ok(out)
}

/// Runs the pipeline in memory on one layer (`sketch`, `mask`) or on the layers of a
/// drawing (`layers`, a list of (sketch, mask) pairs, later layers in front). Returns a
/// dict of arrays (see [`result_dict`]), `files` (every file of the command line's output
/// folder: name to bytes) and, for layers, `layers` (one dict per layer).
#[pyfunction]
#[pyo3(signature = (sketch=None, mask=None, *, layers=None, hints_json=None, theta=None, preset="default", energy=None, energy_text=None, set=Vec::new(), stop_after=None, progress=None))]
#[allow(clippy::too_many_arguments)]
fn run<'py>(
    py: Python<'py>,
    sketch: Option<&Bound<'py, PyAny>>,
    mask: Option<&Bound<'py, PyAny>>,
    layers: Option<Vec<(Bound<'py, PyAny>, Bound<'py, PyAny>)>>,
    hints_json: Option<String>,
    theta: Option<&Bound<'py, PyAny>>,
    preset: &str,
    energy: Option<String>,
    energy_text: Option<(String, String)>,
    set: Vec<String>,
    stop_after: Option<&str>,
    progress: Option<Py<PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    like_the_cli();
    let registry = Registry::builtin();
    let args = run_args(preset, energy, energy_text, set, stop_after)?;
    let (params, resolved, origin, text) = guarded(|| params_of(&args, &registry))?;
    let loaded: Vec<(RgbImage, bendfield::domain::Mask)> = match (&layers, sketch, mask) {
        (Some(pairs), None, None) => {
            if pairs.is_empty() {
                return Err(value_error("layers: no layers given"));
            }
            if theta.is_some() {
                return Err(value_error(
                    "theta applies to a single layer; run layers one by one to use it",
                ));
            }
            pairs
                .iter()
                .enumerate()
                .map(|(k, (s, m))| layer_images(&format!("layers[{}]", k + 1), s, m))
                .collect::<PyResult<_>>()?
        }
        (None, Some(s), Some(m)) => vec![layer_images("", s, m)?],
        (Some(_), _, _) => {
            return Err(value_error(
                "give either sketch and mask or layers, not both",
            ))
        }
        (None, _, _) => return Err(value_error("sketch and mask are required (or layers)")),
    };
    let masks: Vec<&bendfield::domain::Mask> = loaded.iter().map(|(_, m)| m).collect();
    let hint_mask = bendfield::pipeline::run::union_of_masks(&masks);
    let theta = theta.map(|t| theta_arg(t, &loaded[0].1)).transpose()?;
    let hints = match hints_json {
        Some(text) => {
            let value: serde_json::Value = serde_json::from_str(&text)
                .map_err(|e| value_error(format!("hints: not JSON ({e})")))?;
            inputs::hints_from_json(&value, &hint_mask)
                .map_err(|m| value_error(format!("hints: {m}")))?
        }
        None => Vec::new(),
    };
    let layered = layers.is_some();
    let mut run_inputs = bendfield::pipeline::run::layers_with_hints(loaded, &hints);
    if let Some(theta) = theta {
        run_inputs[0].theta = Some(theta);
    }
    let solve = || {
        guarded(|| {
            let mut record = RunRecord::new("python run");
            let toml_text = resolved.to_toml();
            record.spec = toml::from_str::<toml::Value>(&toml_text)
                .ok()
                .and_then(|v| serde_json::to_value(v).ok());
            record.spec_toml = Some(toml_text);
            record.inputs.insert("energy".into(), origin.clone());
            record.input_sha256.insert(
                "energy".into(),
                bendfield::pipeline::provenance::sha256_hex(text.as_bytes()),
            );
            if layered {
                run_layers_in_memory(&run_inputs, &params, record)
            } else {
                run_in_memory(&run_inputs[0], &params, record)
            }
        })
    };
    let result: MemoryRun = match progress {
        Some(cb) => with_progress(py, cb, solve)?,
        None => py.detach(solve)?,
    };
    let out = result_dict(py, &result.record, result.images)?;
    let files = PyDict::new(py);
    for (name, bytes) in result.files {
        files.set_item(name, pyo3::types::PyBytes::new(py, &bytes))?;
    }
    out.set_item("files", files)?;
    let each = pyo3::types::PyList::empty(py);
    for (record, images) in result.layers {
        each.append(result_dict(py, &record, images)?)?;
    }
    out.set_item("layers", each)?;
    Ok(out)
}

/// Writes the files of an in-memory run (name to bytes, names '/'-separated) into `dir`,
/// each atomically, with the folders they need.
#[pyfunction]
fn save_files(py: Python<'_>, dir: PathBuf, files: Vec<(String, Vec<u8>)>) -> PyResult<()> {
    py.detach(|| {
        guarded(|| {
            bendfield::io::ensure_output_dir(&dir)?;
            for (name, bytes) in &files {
                let path = dir.join(name);
                if let Some(parent) = path.parent() {
                    bendfield::io::ensure_output_dir(parent)?;
                }
                bendfield::io::write_atomic(&path, |w| w.write_all(bytes))?;
            }
            Ok(())
        })
    })
}

/// `bendfield [--quiet] ARGS...` in-process (the command line's parser, checks and
/// outputs), with the GIL released: `batch` and file-based `run` from Python.
#[pyfunction]
#[pyo3(signature = (args, quiet=true))]
fn cli(py: Python<'_>, args: Vec<String>, quiet: bool) -> PyResult<()> {
    let mut all = vec!["bendfield".to_string()];
    if quiet {
        all.push("--quiet".into());
    }
    all.extend(args);
    py.detach(|| guarded(|| bendfield::cli::run_from(all, &Registry::builtin())))
}

fn json_of(v: &bendfield::spec::Value) -> serde_json::Value {
    use bendfield::spec::Value;
    match v {
        Value::Bool(b) => serde_json::Value::Bool(*b),
        Value::Number(x) => serde_json::Number::from_f64(*x)
            .map(serde_json::Value::Number)
            .unwrap_or_else(|| serde_json::Value::String(bendfield::term_kind::format_number(*x))),
        Value::Text(t) => serde_json::Value::String(t.clone()),
    }
}

fn table_json(
    entries: &[(
        bendfield::spec::document::Located<String>,
        bendfield::spec::document::Located<bendfield::spec::Value>,
    )],
) -> serde_json::Map<String, serde_json::Value> {
    entries
        .iter()
        .map(|(k, v)| (k.value.clone(), json_of(&v.value)))
        .collect()
}

/// Reads and checks an energy spec from TOML text as `bendfield run --energy` does
/// (`origin` names it in messages). Returns its contents as JSON text: name, description,
/// strokes, and the stages with their variables, constraints, solver and terms (each
/// term's name, kind, weight, params).
#[pyfunction]
fn spec_json(text: &str, origin: &str) -> PyResult<String> {
    use bendfield::spec::document::Weight;
    use serde_json::{json, Value as J};
    let registry = Registry::builtin();
    let doc = guarded(|| bendfield::spec::parse(text, origin, &registry))?;
    let stages: Vec<J> = doc
        .stages
        .iter()
        .map(|st| {
            let mut solver = table_json(&st.solver.settings);
            solver.insert("kind".into(), J::String(st.solver.kind.value.clone()));
            let terms: Vec<J> = st
                .terms
                .iter()
                .map(|t| {
                    let weight = match t.weight.value {
                        Weight::Number(x) => json_of(&bendfield::spec::Value::Number(x)),
                        Weight::Preset => J::String("preset".into()),
                    };
                    json!({
                        "name": t.name(),
                        "kind": t.kind.value,
                        "weight": weight,
                        "params": J::Object(table_json(&t.params)),
                    })
                })
                .collect();
            json!({
                "name": st.name.value,
                "variables": st.variables.iter().map(|v| v.value.clone()).collect::<Vec<_>>(),
                "constraints": st.constraints.iter().map(|v| v.value.clone()).collect::<Vec<_>>(),
                "solver": J::Object(solver),
                "terms": terms,
            })
        })
        .collect();
    let out = json!({
        "name": doc.name,
        "description": doc.description,
        "origin": doc.origin,
        "strokes": J::Object(table_json(&doc.strokes)),
        "stages": stages,
    });
    Ok(out.to_string())
}

/// Writes a float32 or int8 array as the command line writes its .npy files (the same
/// writer: the same header and bytes).
#[pyfunction]
fn save_npy(path: PathBuf, array: &Bound<'_, PyAny>) -> PyResult<()> {
    if let Ok(a) = array.extract::<PyReadonlyArrayDyn<'_, f32>>() {
        let data: Vec<f32> = a.as_array().iter().copied().collect();
        return guarded(|| bendfield::io::npy::write_f32(&path, a.shape(), &data));
    }
    if let Ok(a) = array.extract::<PyReadonlyArrayDyn<'_, i8>>() {
        let data: Vec<i8> = a.as_array().iter().copied().collect();
        return guarded(|| bendfield::io::npy::write_i8(&path, a.shape(), &data));
    }
    Err(value_error(format!(
        "{}: expected a float32 or int8 numpy array",
        path.display()
    )))
}

/// The text and origin of a built-in spec (`bendfield`, `harmonic`, ...), as `--energy
/// NAME` names it in run.json.
#[pyfunction]
fn builtin_spec(name: &str) -> PyResult<(String, String)> {
    match bendfield::spec::builtin::builtin(name) {
        Some((file, text)) => Ok((text.to_string(), format!("{file} (built-in)"))),
        None => {
            let names: Vec<&str> = bendfield::spec::builtin::BUILTIN
                .iter()
                .map(|b| b.0)
                .collect();
            Err(value_error(format!(
                "no built-in spec {name:?} (built-in: {})",
                names.join(", ")
            )))
        }
    }
}

/// TOML text of a JSON document (a spec given as a Python dict); a value TOML cannot hold
/// (null) is refused with its place.
#[pyfunction]
fn toml_of_json(text: &str) -> PyResult<String> {
    let value: serde_json::Value =
        serde_json::from_str(text).map_err(|e| value_error(format!("spec: not JSON ({e})")))?;
    fn find_null(v: &serde_json::Value, at: &str) -> Option<String> {
        match v {
            serde_json::Value::Null => Some(at.to_string()),
            serde_json::Value::Array(a) => a
                .iter()
                .enumerate()
                .find_map(|(i, x)| find_null(x, &format!("{at}[{i}]"))),
            serde_json::Value::Object(o) => o.iter().find_map(|(k, x)| {
                find_null(
                    x,
                    &if at.is_empty() {
                        k.clone()
                    } else {
                        format!("{at}.{k}")
                    },
                )
            }),
            _ => None,
        }
    }
    if !value.is_object() {
        return Err(value_error(
            "spec: expected a dict (the TOML spec's tables)",
        ));
    }
    if let Some(at) = find_null(&value, "") {
        return Err(value_error(format!(
            "spec: {at} is None, which TOML cannot hold"
        )));
    }
    let t: toml::Value =
        toml::Value::try_from(&value).map_err(|e| value_error(format!("spec: {e}")))?;
    toml::to_string(&t).map_err(|e| value_error(format!("spec: {e}")))
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(cli, m)?)?;
    m.add_function(wrap_pyfunction!(spec_json, m)?)?;
    m.add_function(wrap_pyfunction!(builtin_spec, m)?)?;
    m.add_function(wrap_pyfunction!(save_npy, m)?)?;
    m.add_function(wrap_pyfunction!(save_files, m)?)?;
    m.add_function(wrap_pyfunction!(toml_of_json, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
