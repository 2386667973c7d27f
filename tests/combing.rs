//! Combed outputs (issue 14): after `comb_in_place` + `rotate_frames`, neighbours inside a
//! cut patch agree without any permutation, the singularities are unchanged, and a
//! streamline that follows the exported transitions (the `transitions.npy` layout) stays
//! on one line family across the cut.

mod common;

use bendfield::cross::export::{transitions_image, NO_EDGE};
use bendfield::cross::singularities;
use bendfield::domain::{Mask, PixelGraph};
use bendfield::param::comb::{comb, comb_in_place, rotate_frames};
use common::bin;

fn tmp(name: &str) -> common::TestDir {
    common::tmp("comb", name)
}

const SIDE: usize = 48;

/// A disc with a +-1/4 singularity at its centre: alpha = theta / 4 and a skew that flips
/// sign once around the loop, beta = 0.3 cos(theta / 2), so the non-orthogonal cross is
/// continuous except where theta wraps. Each node gets a random label (a random T_r), as a
/// solver's output may, and the transitions are the best matchings.
fn singular_field() -> (PixelGraph, Vec<f64>, Vec<f64>) {
    let c = (SIDE as f64 - 1.0) / 2.0;
    let inside: Vec<bool> = (0..SIDE * SIDE)
        .map(|p| {
            let (x, y) = ((p % SIDE) as f64 - c, (p / SIDE) as f64 - c);
            x * x + y * y < (0.45 * SIDE as f64).powi(2)
        })
        .collect();
    let (graph, crosses) = common::quarter_singularity(&Mask::new(SIDE, SIDE, inside), c, c, 7);
    let (mut u, mut v) = (Vec::new(), Vec::new());
    for cr in &crosses {
        let [a, b] = cr.vectors();
        u.extend(a);
        v.extend(b);
    }
    (graph, u, v)
}

/// Per pixel (H, W, 2) arrays of the node vectors, NaN elsewhere.
fn images(graph: &PixelGraph, u: &[f64], v: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let (mut ui, mut vi) = (
        vec![f64::NAN; 2 * SIDE * SIDE],
        vec![f64::NAN; 2 * SIDE * SIDE],
    );
    for (k, &[c, r]) in graph.pixels().iter().enumerate() {
        let p = r as usize * SIDE + c as usize;
        ui[2 * p..2 * p + 2].copy_from_slice(&u[2 * k..2 * k + 2]);
        vi[2 * p..2 * p + 2].copy_from_slice(&v[2 * k..2 * k + 2]);
    }
    (ui, vi)
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

/// The q in 0..4 for which T_q (u_i, v_i) matches (u_j, v_j) best (the numpy check of the
/// docs: score_q = w_q(i).u_j + w_{q+1}(i).v_j).
fn best_matching(ui: &[f64], vi: &[f64], uj: &[f64], vj: &[f64]) -> usize {
    let scores = [
        dot(ui, uj) + dot(vi, vj),
        dot(vi, uj) - dot(ui, vj),
        -dot(ui, uj) - dot(vi, vj),
        -dot(vi, uj) + dot(ui, vj),
    ];
    (0..4)
        .max_by(|&a, &b| scores[a].total_cmp(&scores[b]))
        .unwrap()
}

#[test]
fn combing_leaves_no_swap_inside_a_patch_and_keeps_the_singularity() {
    let (mut graph, mut u, mut v) = singular_field();
    let before = singularities::find(&graph);
    assert_eq!(
        before.len(),
        1,
        "the test field has one singularity: {before:?}"
    );
    assert_eq!(before[0].index.abs(), 0.25);
    let (ui, vi) = images(&graph, &u, &v);
    let t_raw = transitions_image(&graph);
    let raw_mismatches = count_mismatches(&ui, &vi, &t_raw, false);
    let combing = comb_in_place(&mut graph);
    rotate_frames::<2>(&combing.rotation, &mut u, &mut v);
    assert_eq!(
        singularities::find(&graph),
        before,
        "combing moved a singularity"
    );
    assert!(
        comb(&graph).rotation.iter().all(|&r| r == 0),
        "combing twice changes nothing"
    );
    let (ui, vi) = images(&graph, &u, &v);
    let t = transitions_image(&graph);
    let cut = t.iter().filter(|&&x| x > 0).count();
    assert!(
        cut > 0 && cut < 2 * SIDE,
        "the cut is one line from the singularity: {cut} edges"
    );
    assert!(
        raw_mismatches > 100,
        "the scrambled labels disagree: {raw_mismatches}"
    );
    assert_eq!(
        count_mismatches(&ui, &vi, &t, true),
        0,
        "pairs inside a patch need no permutation"
    );
}

/// Neighbour pairs joined by an edge (with `inside_patch`: by an edge of transition 0)
/// whose vectors match best under a nonzero permutation, i.e. swap or flip as stored.
fn count_mismatches(ui: &[f64], vi: &[f64], t: &[i8], inside_patch: bool) -> usize {
    let mut bad = 0;
    for r in 0..SIDE {
        for c in 0..SIDE {
            let p = r * SIDE + c;
            for (slot, q) in [
                (0, (c + 1 < SIDE).then(|| p + 1)),
                (1, (r > 0).then(|| p - SIDE)),
            ] {
                let Some(q) = q else { continue };
                let tr = t[2 * p + slot];
                if tr == NO_EDGE || (inside_patch && tr != 0) {
                    continue;
                }
                let s = |a: &[f64], k: usize| a[2 * k..2 * k + 2].to_vec();
                if best_matching(&s(ui, p), &s(vi, p), &s(ui, q), &s(vi, q)) != 0 {
                    bad += 1;
                }
            }
        }
    }
    bad
}

/// The label of the same family after a move to a 4-neighbour (the rule of the docs'
/// numpy tracer): across i -> j with transition t, w_k(i) ~ w_{k - t}(j).
fn next_label(t: &[i8], (r, c): (usize, usize), (rr, cc): (usize, usize), k: i32) -> Option<i32> {
    let (tr, sign) = if (rr, cc) == (r, c + 1) {
        (t[2 * (r * SIDE + c)], -1)
    } else if cc + 1 == c && rr == r {
        (t[2 * (r * SIDE + cc)], 1)
    } else if rr + 1 == r && cc == c {
        (t[2 * (r * SIDE + c) + 1], -1)
    } else {
        (t[2 * (rr * SIDE + c) + 1], 1)
    };
    (tr != NO_EDGE).then(|| (k + sign * tr as i32).rem_euclid(4))
}

#[test]
fn a_streamline_that_follows_the_transitions_stays_on_its_family_across_the_cut() {
    let (mut graph, mut u, mut v) = singular_field();
    let combing = comb_in_place(&mut graph);
    rotate_frames::<2>(&combing.rotation, &mut u, &mut v);
    let (ui, vi) = images(&graph, &u, &v);
    let t = transitions_image(&graph);
    let vec_at = |p: usize, k: i32| {
        let w = if k % 2 == 0 { &ui } else { &vi };
        let s = if k >= 2 { -1.0 } else { 1.0 };
        let (x, y) = (s * w[2 * p], -s * w[2 * p + 1]); // image axes: y down
        let n = (x * x + y * y).sqrt();
        [x / n, y / n]
    };
    let mut crossings_total = 0;
    // Circles around the centre, started from several points and both families: every
    // line that reaches the cut must cross it without a kink.
    for (x0, y0) in [
        (36.0, 23.5),
        (23.5, 10.0),
        (11.0, 23.5),
        (23.5, 37.0),
        (33.0, 15.0),
    ] {
        for family in 0..2 {
            let (mut x, mut y, mut k) = (x0, y0, family);
            let (mut r, mut c) = ((y as f64).round() as usize, (x as f64).round() as usize);
            let mut last: Option<[f64; 2]> = None;
            for _ in 0..400 {
                let d = vec_at(r * SIDE + c, k);
                if let Some(l) = last {
                    let turn = (l[0] * d[0] + l[1] * d[1])
                        .clamp(-1.0, 1.0)
                        .acos()
                        .to_degrees();
                    assert!(turn < 20.0, "a {turn:.1} deg kink at pixel [{c}, {r}]");
                }
                last = Some(d);
                (x, y) = (x + 0.5 * d[0], y + 0.5 * d[1]);
                let (rr, cc) = (y.round() as usize, x.round() as usize);
                if rr >= SIDE || cc >= SIDE || graph.node_at(cc, rr).is_none() {
                    break;
                }
                let path = if rr != r && cc != c {
                    vec![(r, cc), (rr, cc)]
                } else {
                    vec![(rr, cc)]
                };
                let mut stopped = false;
                for step in path {
                    let crossed = match next_label(&t, (r, c), step, k) {
                        Some(k2) => k2 != k,
                        None => {
                            stopped = true;
                            break;
                        }
                    };
                    crossings_total += crossed as usize;
                    k = next_label(&t, (r, c), step, k).unwrap();
                    (r, c) = step;
                }
                if stopped {
                    break;
                }
            }
        }
    }
    assert!(crossings_total > 0, "no streamline reached the cut");
}

#[test]
fn a_run_writes_combed_fields_with_their_transitions() {
    let scene = tmp("scene");
    common::synth("wave", "120x90", &scene);
    // The 2D stages of a clean-preset run of the scene into `out`, with `extra` arguments.
    let run_2d = |out: &std::path::Path, extra: &[&str]| {
        let mut args = vec!["--preset", "clean", "--stop-after", "bend2d"];
        args.extend(extra);
        common::run_scene(&scene, out, &args)
    };
    let out = scene.join("run");
    let hints = scene.join("hints.json");
    run_2d(&out, &["--hints", hints.to_str().unwrap()]);
    let u = bendfield::io::npy::read_f32(&out.join("u.npy")).unwrap();
    let v = bendfield::io::npy::read_f32(&out.join("v.npy")).unwrap();
    let t = bendfield::io::npy::read_i8(&out.join("transitions.npy")).unwrap();
    assert_eq!(t.shape, vec![90, 120, 2]);
    let (w, h) = (120, 90);
    let (ui, vi): (Vec<f64>, Vec<f64>) = (
        u.data.iter().map(|&x| x as f64).collect(),
        v.data.iter().map(|&x| x as f64).collect(),
    );
    let mut inside = 0;
    let mut bad = 0;
    for r in 0..h {
        for c in 0..w {
            let p = r * w + c;
            for (slot, q) in [(0, (c + 1 < w).then(|| p + 1)), (1, (r > 0).then(|| p - w))] {
                let Some(q) = q else { continue };
                if t.data[2 * p + slot] != 0 {
                    continue;
                }
                inside += 1;
                let s = |a: &[f64], k: usize| a[2 * k..2 * k + 2].to_vec();
                bad +=
                    (best_matching(&s(&ui, p), &s(&vi, p), &s(&ui, q), &s(&vi, q)) != 0) as usize;
            }
        }
    }
    assert!(inside > 5000, "{inside} pairs inside patches");
    assert_eq!(bad, 0, "neighbours inside a patch swap or flip");
    let sing: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("singularities.json")).unwrap()).unwrap();
    assert_eq!(sing, serde_json::json!([]), "the wave has no singularity");
    let record: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("run.json")).unwrap()).unwrap();
    for f in [
        "transitions.npy",
        "singularities.json",
        "cuts.png",
        "hatching.png",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
        assert!(
            record["outputs"].as_array().unwrap().iter().any(|o| o == f),
            "{f} not listed"
        );
    }
    // --hatching-spacing: a wider spacing draws less ink; bad values are one-line errors.
    let wide = scene.join("wide");
    run_2d(&wide, &["--hatching-spacing", "25"]);
    let ink = |dir: &std::path::Path| {
        let img = image::open(dir.join("hatching.png")).unwrap().to_rgb8();
        img.pixels()
            .filter(|p| p[0] != p[1] || p[1] != p[2])
            .count()
    };
    assert!(ink(&wide) < ink(&out), "spacing 25 should ink less than 11");
    for bad in ["0", "-3", "nan", "1e9", "1"] {
        let dir = scene.join(format!("bad{bad}"));
        let res = bin()
            .args(["run", &format!("--hatching-spacing={bad}"), "--sketch"])
            .arg(scene.join("sketch.png"))
            .arg("--mask")
            .arg(scene.join("mask.png"))
            .arg("--out")
            .arg(&dir)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&res.stderr);
        assert!(!res.status.success(), "--hatching-spacing {bad} accepted");
        assert_eq!(
            err.lines().filter(|l| l.starts_with("error:")).count(),
            1,
            "{err}"
        );
        assert!(err.contains("--hatching-spacing"), "{err}");
        assert!(!dir.exists(), "output written for --hatching-spacing {bad}");
    }
}
