//! Warm start after an edit (issue 12): `bendfield run ... --warm-start PREVIOUS_OUT`.
//!
//! A finished run folder holds a consistent (field, transitions) pair: u.npy, v.npy and
//! field3d.npy are the *combed* crosses and transitions.npy the transitions of that combed
//! field (docs/outputs.md). [`WarmStart::open`] reads and checks them against the new
//! run before any computation (same mask file, same image size, same resolved spec and
//! preset, arrays of the right shape and finite at every node of the previous graph);
//! [`WarmStart::prepare`] then maps them onto the new run's pixel graph:
//!
//! - every edge of the new graph must be an edge of the previous one (the new graph may
//!   lose edges, e.g. to an added discontinuity stroke, but not gain any: a new edge has no
//!   transition). Otherwise the run falls back to a cold run with a warning;
//! - the transitions come from transitions.npy, so the greedy cross field (Eq. 5) is
//!   skipped and bend2d starts from the previous (u, v);
//! - the combed gauge is changed at the constrained nodes: E_strokes of Eq. 6 pulls u
//!   (not v, -u or -v) toward the stroke direction, so each constrained node takes the
//!   quarter turn of its cross that brings u nearest to its stroke direction (the gauge the
//!   greedy solver leaves), and the transitions of its edges follow (p_ij + s_j - s_i, as in
//!   [`crate::param::comb::comb_in_place`]). [`Prepared::ungauge`] undoes it before the
//!   final combing, so an unchanged graph combs into the previous run's frames;
//! - bend3d starts from the previous field3d.npy (U, V) instead of the TRW-S lift when the
//!   hints did not change: U's tilt is carried over to the new 2D field (U ~ s U_prev with
//!   s fitting the image-plane parts) and projected onto the new hyperbola
//!   u.v + u_z v_z = 0 along its branch ([`HyperbolaBranch::through`]).

use crate::cross::singularities::Singularity;
use crate::cross::transition::permute;
use crate::domain::{EdgeDir, Lattice, Mask, PixelGraph, Transition};
use crate::error::{Error, Result};
use crate::io::npy::{read_f32, read_i8};
use crate::solvers::branch_newton::HyperbolaBranch;
use crate::terms::vector_strokes::StrokeConstraint;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// What the new run expects of the previous one.
pub struct Expected<'a> {
    /// The new run's mask file, its decoded mask and its SHA-256.
    pub mask_path: &'a Path,
    pub mask: &'a Mask,
    pub mask_sha256: &'a str,
    /// The new run's resolved spec as run.json's `spec_toml` holds it.
    pub spec_toml: &'a str,
    /// The new run's preset word (`default`, `clean`, `sketchy`).
    pub preset: &'a str,
    /// The new run's hints digest (None without --hints).
    pub hints_sha256: Option<&'a str>,
    /// Whether the new run goes past bend2d (then field3d.npy is needed).
    pub needs_field3d: bool,
}

/// A previous run's arrays, checked.
#[derive(Debug, Clone)]
pub struct WarmStart {
    pub dir: PathBuf,
    pub width: usize,
    pub height: usize,
    /// transitions.npy, (H, W, 2) int8, -1 where no edge.
    pub transitions: Vec<i8>,
    /// u.npy and v.npy, (H, W, 2).
    pub u: Vec<f32>,
    pub v: Vec<f32>,
    /// field3d.npy, (H, W, 6), when the new run needs it.
    pub field3d: Option<Vec<f32>>,
    /// The previous run's singularity indices by cell (col, row) (exact; transitions.npy
    /// holds the transitions mod 4 only).
    pub singularities: BTreeMap<(u32, u32), f64>,
    /// Whether the previous run had the same hints (then its lift is reused).
    pub same_hints: bool,
}

/// The previous field on the new graph.
pub struct Prepared {
    /// Per node (x, y) pairs, in the warm gauge.
    pub u: Vec<f64>,
    pub v: Vec<f64>,
    /// Previous unit U and V per node, warm gauge (None when field3d was not read).
    pub uu: Option<Vec<[f64; 3]>>,
    pub vv: Option<Vec<[f64; 3]>>,
    /// Quarter turn applied at each node (0..4).
    pub gauge: Vec<u8>,
    pub singularities: Vec<Singularity>,
    /// Edges of the previous graph that the new one lacks.
    pub edges_dropped: usize,
    pub edges: usize,
}

fn missing(dir: &Path, file: &str) -> Error {
    Error::input(format!(
        "--warm-start {}: {file} is missing: not a complete single-layer `bendfield run` folder",
        dir.display()
    ))
}

/// The first line where two texts differ, for a spec mismatch.
fn first_difference(old: &str, new: &str) -> String {
    let (mut a, mut b) = (old.lines(), new.lines());
    let mut k = 1;
    loop {
        match (a.next(), b.next()) {
            (Some(x), Some(y)) if x == y => k += 1,
            (x, y) => {
                return format!(
                    "line {k}: `{}` there, `{}` here",
                    x.unwrap_or("(end)").trim(),
                    y.unwrap_or("(end)").trim()
                )
            }
        }
    }
}

impl WarmStart {
    /// Reads `dir` and checks it against the new run; every problem is one line naming the
    /// file and the mismatch.
    pub fn open(dir: &Path, want: &Expected) -> Result<WarmStart> {
        if !dir.is_dir() {
            return Err(Error::input(format!(
                "--warm-start {}: no such folder (expected the output folder of an earlier `bendfield run`)",
                dir.display()
            )));
        }
        let record_path = dir.join("run.json");
        if !record_path.is_file() {
            return Err(missing(dir, "run.json"));
        }
        let record: serde_json::Value = crate::io::json::read_json(&record_path)?;
        let bad = |m: String| Error::bad_file(&record_path, m);
        if record
            .get("layers")
            .and_then(|l| l.as_array())
            .is_some_and(|l| !l.is_empty())
        {
            return Err(bad(
                "a layered run: --warm-start takes a single-layer run".into()
            ));
        }
        let (w, h) = (want.mask.width, want.mask.height);
        let size = record
            .get("image_size")
            .and_then(|s| serde_json::from_value::<[usize; 2]>(s.clone()).ok());
        if size != Some([w, h]) {
            return Err(bad(match size {
                Some([pw, ph]) => format!(
                    "the previous run is {pw}x{ph} pixels but the mask {} is {w}x{h}",
                    want.mask_path.display()
                ),
                None => "no image_size: not a run record of this version".into(),
            }));
        }
        let digest = |k: &str| {
            record
                .pointer(&format!("/input_sha256/{k}"))
                .and_then(|v| v.as_str())
                .map(str::to_string)
        };
        match digest("mask") {
            Some(d) if d == want.mask_sha256 => {}
            Some(_) => {
                let prev = record
                    .pointer("/inputs/mask")
                    .and_then(|v| v.as_str())
                    .unwrap_or("?");
                return Err(bad(format!(
                    "another sketch's run: its mask {prev} differs from {} (SHA-256)",
                    want.mask_path.display()
                )));
            }
            None => return Err(bad("no mask digest (input_sha256.mask)".into())),
        }
        let spec = record
            .get("spec_toml")
            .and_then(|v| v.as_str())
            .unwrap_or("");
        if spec != want.spec_toml {
            return Err(bad(format!(
                "the previous run's spec differs from this run's, {}",
                first_difference(spec, want.spec_toml)
            )));
        }
        let preset = record
            .pointer("/replay/preset")
            .and_then(|v| v.as_str())
            .unwrap_or("");
        if preset != want.preset {
            return Err(bad(format!(
                "the previous run used --preset {preset}, this one --preset {}",
                want.preset
            )));
        }
        let same_hints = digest("hints").as_deref() == want.hints_sha256;
        let mut files = vec!["u.npy", "v.npy", "transitions.npy"];
        if want.needs_field3d {
            files.push("field3d.npy");
        }
        for f in &files {
            if !dir.join(f).is_file() {
                return Err(missing(dir, f));
            }
        }
        let t_path = dir.join("transitions.npy");
        let t = read_i8(&t_path)?;
        if t.shape != [h, w, 2] {
            return Err(Error::bad_file(
                &t_path,
                format!("shape {:?}, expected ({h}, {w}, 2)", t.shape),
            ));
        }
        let previous = crate::quadmesh::run_folder::graph_from_transitions(
            &t_path,
            (w, h),
            &t.data,
            Lattice::default(),
        )?;
        let per_pixel = |file: &str, dim: usize| -> Result<Vec<f32>> {
            let path = dir.join(file);
            let a = read_f32(&path)?;
            if a.shape != [h, w, dim] {
                return Err(Error::bad_file(
                    &path,
                    format!("shape {:?}, expected ({h}, {w}, {dim})", a.shape),
                ));
            }
            for k in 0..previous.n_nodes() as u32 {
                let [c, r] = previous.pixel(k).map(|x| x as usize);
                let p = r * w + c;
                if a.data[p * dim..(p + 1) * dim]
                    .iter()
                    .any(|x| !x.is_finite())
                {
                    return Err(Error::bad_file(
                        &path,
                        format!(
                            "no finite value at pixel [{c}, {r}], a node of the previous run's graph (transitions.npy)"
                        ),
                    ));
                }
            }
            Ok(a.data)
        };
        let u = per_pixel("u.npy", 2)?;
        let v = per_pixel("v.npy", 2)?;
        let field3d = if want.needs_field3d {
            Some(per_pixel("field3d.npy", 6)?)
        } else {
            None
        };
        let singularities = record
            .get("singularities")
            .and_then(|s| s.as_array())
            .map(|list| {
                list.iter()
                    .filter_map(|s| {
                        Some((
                            (
                                s.get("col")?.as_u64()? as u32,
                                s.get("row")?.as_u64()? as u32,
                            ),
                            s.get("index")?.as_f64()?,
                        ))
                    })
                    .collect()
            })
            .unwrap_or_default();
        Ok(WarmStart {
            dir: dir.to_path_buf(),
            width: w,
            height: h,
            transitions: t.data,
            u,
            v,
            field3d,
            singularities,
            same_hints,
        })
    }

    /// Maps the previous field onto `graph` (the new run's, transitions not yet set) and
    /// sets its transitions. `Err(reason)` when the graph has an edge or node the previous
    /// run lacks: the caller then runs cold.
    pub fn prepare(
        &self,
        graph: &mut PixelGraph,
        constraints: &[StrokeConstraint],
    ) -> std::result::Result<Prepared, String> {
        let (w, h) = (self.width, self.height);
        if (graph.width, graph.height) != (w, h) {
            return Err(format!(
                "the graph is {}x{}, the previous run {w}x{h}",
                graph.width, graph.height
            ));
        }
        let n = graph.n_nodes();
        let (mut u, mut v) = (Vec::with_capacity(2 * n), Vec::with_capacity(2 * n));
        for k in 0..n as u32 {
            let [c, r] = graph.pixel(k).map(|x| x as usize);
            let p = r * w + c;
            let (a, b) = (&self.u[2 * p..2 * p + 2], &self.v[2 * p..2 * p + 2]);
            if a.iter().chain(b).any(|x| !x.is_finite()) {
                return Err(format!(
                    "pixel [{c}, {r}] is a node of this run's graph but has no value in the previous run"
                ));
            }
            u.extend(a.iter().map(|&x| x as f64));
            v.extend(b.iter().map(|&x| x as f64));
        }
        let mut p_of = Vec::with_capacity(graph.n_edges());
        for e in 0..graph.n_edges() as u32 {
            let [c, r] = graph
                .pixel(graph.edges()[e as usize][0])
                .map(|x| x as usize);
            let (slot, word) = match graph.edge_dir(e) {
                EdgeDir::Right => (0, "right"),
                EdgeDir::Up => (1, "upper"),
            };
            let p = self.transitions[(r * w + c) * 2 + slot];
            if p < 0 {
                return Err(format!(
                    "the edge from pixel [{c}, {r}] to its {word} neighbour is new (the edit changed the pixel graph)"
                ));
            }
            p_of.push(p as i32);
        }
        let previous_edges = self.transitions.iter().filter(|&&p| p >= 0).count();
        // The gauge of the greedy solver: u nearest the stroke direction at constraints.
        let mut gauge = vec![0u8; n];
        for c in constraints {
            let k = c.node as usize;
            let d = [c.theta.cos(), c.theta.sin()];
            let (a, b) = ([u[2 * k], u[2 * k + 1]], [v[2 * k], v[2 * k + 1]]);
            let dist = |q: i32| {
                let (x, _) = permute(q, a, b);
                (x[0] - d[0]).powi(2) + (x[1] - d[1]).powi(2)
            };
            gauge[k] = (0..4).min_by(|&p, &q| dist(p).total_cmp(&dist(q))).unwrap() as u8;
        }
        crate::param::comb::rotate_frames::<2>(&gauge, &mut u, &mut v);
        for (e, &[i, j]) in graph.edges().to_vec().iter().enumerate() {
            graph.set_transition(
                e as u32,
                Transition {
                    p: p_of[e] + gauge[j as usize] as i32 - gauge[i as usize] as i32,
                    fixed: true,
                },
            );
        }
        let (uu, vv) = match &self.field3d {
            Some(f) => {
                let (mut uu, mut vv) = (Vec::with_capacity(n), Vec::with_capacity(n));
                for k in 0..n as u32 {
                    let [c, r] = graph.pixel(k).map(|x| x as usize);
                    let q = &f[(r * w + c) * 6..(r * w + c + 1) * 6];
                    let a = [q[0] as f64, q[1] as f64, q[2] as f64];
                    let b = [q[3] as f64, q[4] as f64, q[5] as f64];
                    let (a, b) = permute(gauge[k as usize] as i32, a, b);
                    uu.push(a);
                    vv.push(b);
                }
                (Some(uu), Some(vv))
            }
            None => (None, None),
        };
        let singularities = crate::cross::singularities::find(graph)
            .into_iter()
            .filter_map(|mut s| {
                match self.singularities.get(&(s.col, s.row)) {
                    Some(&index) => s.index = index,
                    None => {
                        // Loop sum of transitions mod 4, as -1, 0, 1 or 2 quarter turns.
                        let sum = (-4.0 * s.index).round() as i32;
                        let r = (sum + 1).rem_euclid(4) - 1;
                        if r == 0 {
                            return None;
                        }
                        s.index = -(r as f64) / 4.0;
                    }
                }
                Some(s)
            })
            .collect();
        Ok(Prepared {
            u,
            v,
            uu,
            vv,
            gauge,
            singularities,
            edges_dropped: previous_edges - graph.n_edges(),
            edges: graph.n_edges(),
        })
    }
}

impl Prepared {
    /// bend3d's start for the 2D field (u, v) of this run (per node (x, y) pairs, warm
    /// gauge): the previous U, V tilted onto (u, v) and projected onto U.V = 0.
    pub fn lift(&self, u: &[f64], v: &[f64]) -> Option<(Vec<[f64; 3]>, Vec<[f64; 3]>)> {
        let (pu, pv) = (self.uu.as_ref()?, self.vv.as_ref()?);
        let n = pu.len();
        let (mut uu, mut vv) = (Vec::with_capacity(n), Vec::with_capacity(n));
        let z_of = |prev: [f64; 3], a: [f64; 2]| {
            // U ~ s U_prev with s fitting the image-plane parts.
            let xy2 = prev[0] * prev[0] + prev[1] * prev[1];
            if xy2 < 1e-12 {
                0.0
            } else {
                (prev[0] * a[0] + prev[1] * a[1]) / xy2 * prev[2]
            }
        };
        for k in 0..n {
            let (a, b) = ([u[2 * k], u[2 * k + 1]], [v[2 * k], v[2 * k + 1]]);
            let (uz, vz) = (z_of(pu[k], a), z_of(pv[k], b));
            let c = a[0] * b[0] + a[1] * b[1];
            let (branch, t) = HyperbolaBranch::through(c, uz, vz);
            let z = branch.eval(t).z;
            uu.push([a[0], a[1], z[0]]);
            vv.push([b[0], b[1], z[1]]);
        }
        Some((uu, vv))
    }

    /// Undoes the warm gauge on the 2D frames (per node (x, y) pairs) before the run's
    /// final combing.
    pub fn ungauge_2d(&self, u: &mut [f64], v: &mut [f64]) {
        let back: Vec<u8> = self.gauge.iter().map(|&s| (4 - s) % 4).collect();
        crate::param::comb::rotate_frames::<2>(&back, u, v);
    }

    /// Undoes the warm gauge on the 3D frames.
    pub fn ungauge_3d(&self, uu: &mut [[f64; 3]], vv: &mut [[f64; 3]]) {
        for ((a, b), &s) in uu.iter_mut().zip(vv.iter_mut()).zip(&self.gauge) {
            (*a, *b) = permute(-(s as i32), *a, *b);
        }
    }

    /// Undoes the warm gauge on the graph's transitions.
    pub fn ungauge_graph(&self, graph: &mut PixelGraph) {
        for (e, &[i, j]) in graph.edges().to_vec().iter().enumerate() {
            let mut t = graph.transition(e as u32);
            t.p -= self.gauge[j as usize] as i32 - self.gauge[i as usize] as i32;
            graph.set_transition(e as u32, t);
        }
    }
}
