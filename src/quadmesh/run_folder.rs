//! What a quad mesher needs from a finished run folder: the pixel graph with its combed
//! transitions (`transitions.npy`), the combed 3D cross (`field3d.npy`) and the run's
//! texture coordinates (`st.npy`), checked against each other.
//!
//! `transitions.npy` is int8 (H, W, 2): `[row, col, 0]` is the transition p' in 0..4 of the
//! edge from pixel (col, row) to its right neighbour, `[row, col, 1]` that of the edge to its
//! upper neighbour (col, row - 1), and -1 where the edge does not exist. The run combed its
//! outputs ([`crate::param::comb`]), so p' is 0 except on the cut, and
//! T_{p'}(u_i, v_i) ~ (u_j, v_j) on the edge i -> j. The nodes are the pixels with at least one
//! edge (an isolated node carries no quad).
//!
//! [`transitions_array`] builds the same array from an in-memory graph (tests, and runs
//! made by this crate before it wrote the file).

use crate::domain::{EdgeDir, Lattice, Mask, PixelGraph, Transition};
use crate::error::{Error, Result};
use crate::io::npy::{read_f32, read_i8};
use std::path::{Path, PathBuf};

pub use crate::cross::export::NO_EDGE;

/// The parts of a run folder the quad mesher reads.
#[derive(Debug, Clone)]
pub struct RunField {
    pub dir: PathBuf,
    /// The graph of `transitions.npy` with its transitions set (fixed).
    pub graph: PixelGraph,
    /// The combed 3D cross per node, (x, y, z) each.
    pub uu: Vec<[f64; 3]>,
    pub vv: Vec<[f64; 3]>,
    /// The run's (s, t) per node, flat.
    pub st: Vec<f64>,
    /// The run's texture period, pixels per texture unit (`ParamParams::cell_px`).
    pub cell_px: f64,
    /// The run's sketch, if its record names one.
    pub sketch: Option<PathBuf>,
    /// Singularities the run reported (`singularities.json`, else run.json).
    pub singularities: Vec<[f64; 2]>,
}

/// The int8 (H, W, 2) transitions array of `graph` (layout in the module docs): the
/// pipeline's own writer, [`crate::cross::export::transitions_image`].
pub fn transitions_array(graph: &PixelGraph) -> Vec<i8> {
    crate::cross::export::transitions_image(graph)
}

/// The graph whose edges and transitions `t` (H, W, 2) describes, on `lattice`. Refuses
/// values outside -1..=3, edges that leave the image, and a -1 between two nodes.
pub fn graph_from_transitions(
    name: &Path,
    (w, h): (usize, usize),
    t: &[i8],
    lattice: Lattice,
) -> Result<PixelGraph> {
    let bad = |m: String| Error::bad_file(name, m);
    if let Some(k) = t.iter().position(|&p| !(NO_EDGE..=3).contains(&p)) {
        let p = k / 2;
        return Err(bad(format!(
            "transition {} at pixel [{}, {}] is not one of -1, 0, 1, 2, 3",
            t[k],
            p % w,
            p / w
        )));
    }
    let at = |c: usize, r: usize, s: usize| t[(r * w + c) * 2 + s];
    let mut node = vec![false; w * h];
    for r in 0..h {
        for c in 0..w {
            let (right, up) = (at(c, r, 0), at(c, r, 1));
            if right >= 0 {
                if c + 1 >= w {
                    return Err(bad(format!(
                        "pixel [{c}, {r}] has an edge to the right of the image"
                    )));
                }
                node[r * w + c] = true;
                node[r * w + c + 1] = true;
            }
            if up >= 0 {
                if r == 0 {
                    return Err(bad(format!("pixel [{c}, {r}] has an edge above the image")));
                }
                node[r * w + c] = true;
                node[(r - 1) * w + c] = true;
            }
        }
    }
    let mut graph = PixelGraph::build(&Mask::new(w, h, node), None, lattice);
    let mut edges = 0usize;
    for e in 0..graph.n_edges() as u32 {
        let [c, r] = graph
            .pixel(graph.edges()[e as usize][0])
            .map(|v| v as usize);
        let (slot, word) = match graph.edge_dir(e) {
            EdgeDir::Right => (0, "right"),
            EdgeDir::Up => (1, "upper"),
        };
        let p = at(c, r, slot);
        if p < 0 {
            return Err(bad(format!(
                "the edge from pixel [{c}, {r}] to its {word} neighbour is marked missing (-1) though both pixels are nodes"
            )));
        }
        graph.set_transition(
            e,
            Transition {
                p: p as i32,
                fixed: true,
            },
        );
        edges += 1;
    }
    debug_assert_eq!(edges, t.iter().filter(|&&p| p >= 0).count());
    Ok(graph)
}

/// The message for a file a run folder lacks.
fn missing(dir: &Path, file: &str, why: &str) -> Error {
    let layered = dir.join("layer_1").is_dir();
    let hint = if layered {
        format!(
            "; {} is a layered run: pass one of its layer folders ({}/layer_1, ...)",
            dir.display(),
            dir.display()
        )
    } else {
        String::new()
    };
    Error::input(format!("{}/{file} is missing: {why}{hint}", dir.display()))
}

const RERUN: &str = "the run stopped before the param stage or was written by an older bendfield; rerun it with this version";

/// Reads and checks a run folder (see the module docs). Every problem is one input error
/// naming the file.
pub fn read_run(dir: &Path) -> Result<RunField> {
    if !dir.is_dir() {
        return Err(Error::input(format!(
            "{}: not a folder (expected a bendfield run folder)",
            dir.display()
        )));
    }
    let record_path = dir.join("run.json");
    if !record_path.is_file() {
        return Err(missing(
            dir,
            "run.json",
            "not a bendfield run folder (the output of `bendfield run`)",
        ));
    }
    let record: serde_json::Value = crate::io::json::read_json(&record_path)?;
    for (file, why) in [
        ("st.npy", RERUN),
        ("transitions.npy", RERUN),
        ("field3d.npy", RERUN),
    ] {
        if !dir.join(file).is_file() {
            return Err(missing(dir, file, why));
        }
    }
    let t_path = dir.join("transitions.npy");
    let t = read_i8(&t_path)?;
    let (h, w) = match t.shape[..] {
        [h, w, 2] if h > 0 && w > 0 => (h, w),
        _ => {
            return Err(Error::bad_file(
                &t_path,
                format!("shape {:?}, expected (H, W, 2)", t.shape),
            ))
        }
    };
    let lattice = record
        .get("lattice")
        .and_then(|l| serde_json::from_value::<Lattice>(l.clone()).ok())
        .unwrap_or_default();
    let graph = graph_from_transitions(&t_path, (w, h), &t.data, lattice)?;
    if graph.n_nodes() == 0 {
        return Err(Error::bad_file(
            &t_path,
            "no edge at all: the run has no pixel graph to mesh",
        ));
    }
    let per_node = |file: &str, dim: usize| -> Result<Vec<f64>> {
        let path = dir.join(file);
        let a = read_f32(&path)?;
        if a.shape != [h, w, dim] {
            return Err(Error::bad_file(
                &path,
                format!(
                    "shape {:?} does not match transitions.npy's ({h}, {w}, {dim})",
                    a.shape
                ),
            ));
        }
        let mut out = Vec::with_capacity(dim * graph.n_nodes());
        for k in 0..graph.n_nodes() as u32 {
            let [c, r] = graph.pixel(k).map(|v| v as usize);
            let vals = &a.data[(r * w + c) * dim..(r * w + c + 1) * dim];
            if vals.iter().any(|x| !x.is_finite()) {
                return Err(Error::bad_file(
                    &path,
                    format!("no finite value at pixel [{c}, {r}], a node of transitions.npy"),
                ));
            }
            out.extend(vals.iter().map(|&x| x as f64));
        }
        Ok(out)
    };
    let st = per_node("st.npy", 2)?;
    let f3 = per_node("field3d.npy", 6)?;
    let uu = f3.chunks(6).map(|c| [c[0], c[1], c[2]]).collect();
    let vv = f3.chunks(6).map(|c| [c[3], c[4], c[5]]).collect();
    let cell_px = record
        .pointer("/parameters/params/param/settings/cell_px")
        .and_then(|v| v.as_f64())
        .filter(|c| c.is_finite() && *c > 0.0)
        .unwrap_or(crate::param::DEFAULT_CELL_PX);
    let sketch = record
        .pointer("/inputs/sketch")
        .and_then(|v| v.as_str())
        .map(PathBuf::from);
    Ok(RunField {
        dir: dir.to_path_buf(),
        graph,
        uu,
        vv,
        st,
        cell_px,
        sketch,
        singularities: read_singularities(dir, &record),
    })
}

/// Singularity centres (x, y, field frame) from `singularities.json` or else the record;
/// only drawn, so an unreadable list is no error.
fn read_singularities(dir: &Path, record: &serde_json::Value) -> Vec<[f64; 2]> {
    let list = crate::io::json::read_json::<serde_json::Value>(&dir.join("singularities.json"))
        .ok()
        .or_else(|| record.get("singularities").cloned());
    let items = match &list {
        Some(serde_json::Value::Array(a)) => a.clone(),
        Some(v) => v
            .get("singularities")
            .and_then(|s| s.as_array())
            .cloned()
            .unwrap_or_default(),
        None => Vec::new(),
    };
    items
        .iter()
        .filter_map(|s| {
            let c = s.get("center")?.as_array()?;
            Some([c.first()?.as_f64()?, c.get(1)?.as_f64()?])
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_array_round_trips_a_graph_with_holes() {
        let (w, h) = (7, 5);
        let inside = (0..w * h).map(|p| p % 3 != 1 || p / w == 2).collect();
        let mut g = PixelGraph::new(&Mask::new(w, h, inside));
        for e in 0..g.n_edges() as u32 {
            g.set_transition(
                e,
                Transition {
                    p: (e % 5) as i32 - 1,
                    fixed: true,
                },
            );
        }
        let t = transitions_array(&g);
        let back =
            graph_from_transitions(Path::new("t.npy"), (w, h), &t, Lattice::default()).unwrap();
        // Isolated nodes are dropped; every edge comes back with p mod 4.
        assert_eq!(back.n_edges(), g.n_edges());
        assert_eq!(transitions_array(&back), t);
    }

    #[test]
    fn inconsistent_arrays_are_refused_in_one_line() {
        let (w, h) = (3, 2);
        let mut t = vec![NO_EDGE; w * h * 2];
        t[(w - 1) * 2] = 0; // right edge of the last column of row 0
        let e = graph_from_transitions(Path::new("t.npy"), (w, h), &t, Lattice::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("right of the image"), "{e}");
        let mut t = vec![NO_EDGE; w * h * 2];
        t[(w + 0) * 2] = 0; // [0, 1] -> [1, 1]
        t[(w + 1) * 2] = 0; // [1, 1] -> [2, 1]
        t[(w + 1) * 2 + 1] = 0; // [1, 1] -> [1, 0]
        t[(w + 2) * 2 + 1] = 0; // [2, 1] -> [2, 0]
                                // [1, 0] and [2, 0] are nodes, their edge is -1.
        let e = graph_from_transitions(Path::new("t.npy"), (w, h), &t, Lattice::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("marked missing"), "{e}");
        t[0] = 7;
        let e = graph_from_transitions(Path::new("t.npy"), (w, h), &t, Lattice::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("not one of"), "{e}");
    }
}
