//! Height fields from normals (Fig. 22): accuracy on the synthetic wave, the slope clamp,
//! patches, bad input, and the OBJ surface read back by a small parser.

mod common;

use bendfield::domain::{Mask, PixelGraph};
use bendfield::height::{
    edge_slopes, integrate_normals, normal_slope, surface_mesh, write_surface_obj, HeightParams,
    MIN_NORMAL_Z,
};
use bendfield::solvers::LinearMethod;
use bendfield::synth::{generate, SceneKind, SceneParams};
use bendfield::term::check_jacobian;
use bendfield::terms::HeightSlope;
use bendfield::variables::Variables;

fn temp_dir(name: &str) -> common::TestDir {
    common::TestDir::empty("height", name)
}

/// Fits est ~ a * truth + b_patch (one scale, one offset per patch) by least squares and
/// returns the RMS of the residual (in the truth's units) divided by the range and by the
/// std of `truth`, and the fitted scale a.
fn fit_error(est: &[f64], truth: &[f64], patch: &[u32], n_patches: usize) -> (f64, f64, f64) {
    let mut mean_e = vec![0.0; n_patches];
    let mut mean_t = vec![0.0; n_patches];
    let mut count = vec![0.0; n_patches];
    for k in 0..est.len() {
        let p = patch[k] as usize;
        mean_e[p] += est[k];
        mean_t[p] += truth[k];
        count[p] += 1.0;
    }
    for p in 0..n_patches {
        mean_e[p] /= count[p];
        mean_t[p] /= count[p];
    }
    let (mut num, mut den) = (0.0, 0.0);
    for k in 0..est.len() {
        let p = patch[k] as usize;
        num += (truth[k] - mean_t[p]) * (est[k] - mean_e[p]);
        den += (truth[k] - mean_t[p]).powi(2);
    }
    let a = num / den;
    let rms = (est
        .iter()
        .zip(truth)
        .zip(patch)
        .map(|((e, t), &p)| {
            let p = p as usize;
            (e - mean_e[p] - a * (t - mean_t[p])).powi(2)
        })
        .sum::<f64>()
        / est.len() as f64)
        .sqrt();
    let (lo, hi) = truth
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &t| {
            (l.min(t), h.max(t))
        });
    let mt = truth.iter().sum::<f64>() / truth.len() as f64;
    let std = (truth.iter().map(|t| (t - mt).powi(2)).sum::<f64>() / truth.len() as f64).sqrt();
    // The fitted scale is in the estimate's units: compare in the truth's units.
    (rms / a.abs() / (hi - lo), rms / a.abs() / std, a)
}

#[test]
fn wave_depth_matches_truth_up_to_scale_and_offset() {
    let s = generate(&SceneParams::new(SceneKind::Wave, 192, 160)).unwrap();
    let graph = PixelGraph::new(&s.mask);
    let normals: Vec<[f64; 3]> = graph
        .pixels()
        .iter()
        .map(|&[c, r]| s.normals[r as usize * s.width + c as usize])
        .collect();
    let truth: Vec<f64> = graph
        .pixels()
        .iter()
        .map(|&[c, r]| s.depth[r as usize * s.width + c as usize])
        .collect();
    let h = integrate_normals(&graph, &normals, &HeightParams::default()).unwrap();
    assert!(h.depth.iter().all(|z| z.is_finite()));
    let (by_range, by_std, scale) =
        fit_error(&h.depth, &truth, graph.components(), graph.n_components());
    eprintln!(
        "wave {}x{}: {} nodes, {} patches, {} clamped; relative RMS depth error {:.3}% of the range, {:.3}% of the std",
        s.width,
        s.height,
        graph.n_nodes(),
        graph.n_components(),
        h.clamped_nodes,
        100.0 * by_range,
        100.0 * by_std
    );
    assert!(
        by_range <= 0.02,
        "relative RMS error {by_range} > 2% of the depth range"
    );
    // Depth comes out in pixels, the truth in view units: the scale is the view's.
    assert!(
        (scale / s.view.scale - 1.0).abs() < 0.01,
        "scale {scale} vs {}",
        s.view.scale
    );
}

#[test]
fn a_plane_integrates_exactly_and_cholesky_agrees_with_amg() {
    // z = 0.3 x - 0.2 y (y up): n ~ (-0.3, 0.2, 1).
    let graph = PixelGraph::new(&Mask::full(20, 14));
    let n = [-0.3, 0.2, 1.0];
    let normals = vec![n; graph.n_nodes()];
    for linear in [LinearMethod::Cholesky, HeightParams::default().linear] {
        let h = integrate_normals(&graph, &normals, &HeightParams { linear }).unwrap();
        let [c0, r0] = graph.pixel(0);
        for k in 0..graph.n_nodes() {
            let [c, r] = graph.pixel(k as u32);
            let dx = c as f64 - c0 as f64;
            let dy = r0 as f64 - r as f64; // rows grow downward, y up
            let want = 0.3 * dx - 0.2 * dy;
            assert!(
                (h.depth[k] - want).abs() < 1e-6,
                "{}: node {k} z {} want {want}",
                linear.name(),
                h.depth[k]
            );
        }
    }
}

#[test]
fn each_patch_is_integrated_on_its_own_with_its_first_node_at_zero() {
    let mask = Mask::from_ascii(
        "
####..####
####..####
####..####
",
    );
    let graph = PixelGraph::new(&mask);
    assert_eq!(graph.n_components(), 2);
    let normals = vec![[0.1, 0.0, 1.0]; graph.n_nodes()];
    let h = integrate_normals(&graph, &normals, &HeightParams::default()).unwrap();
    let firsts: Vec<usize> = (0..2)
        .map(|p| {
            graph
                .components()
                .iter()
                .position(|&c| c == p as u32)
                .unwrap()
        })
        .collect();
    for f in firsts {
        assert_eq!(h.depth[f], 0.0);
    }
    // Slope -0.1 along x in both patches.
    let k = graph.node_at(3, 0).unwrap() as usize;
    assert!((h.depth[k] - (-0.3)).abs() < 1e-8);
    let k = graph.node_at(9, 2).unwrap() as usize;
    assert!((h.depth[k] - (-0.3)).abs() < 1e-8);
}

#[test]
fn grazing_normals_are_clamped_and_bad_normals_are_refused() {
    let (g, clamped) = normal_slope([1.0, 0.0, 0.0]).unwrap();
    assert!(clamped);
    let slope = g[0].hypot(g[1]);
    assert!(
        slope <= 1.0 / MIN_NORMAL_Z && slope > 0.9 / MIN_NORMAL_Z,
        "{slope}"
    );
    assert!(g[0] < 0.0, "a normal leaning +x means z falls along +x");
    let (g, clamped) = normal_slope([0.0, 0.6, 0.8]).unwrap();
    assert!(!clamped && g[0].abs() < 1e-15 && (g[1] + 0.75).abs() < 1e-12);
    assert!(normal_slope([f64::NAN, 0.0, 1.0]).is_none());
    assert!(normal_slope([0.0, 0.0, 0.0]).is_none());

    let graph = PixelGraph::new(&Mask::full(4, 4));
    let mut normals = vec![[0.0, 0.0, 1.0]; graph.n_nodes()];
    normals[5] = [f64::NAN; 3];
    let err = integrate_normals(&graph, &normals, &HeightParams::default()).unwrap_err();
    assert!(err.to_string().contains("pixel [1, 1]"), "{err}");
    assert!(integrate_normals(&graph, &normals[..3], &HeightParams::default()).is_err());
    assert!(surface_mesh(&graph, &[0.0; 3], None).is_err());
}

#[test]
fn height_slope_hand_jacobian_matches_autodiff() {
    let graph = PixelGraph::new(&Mask::full(5, 4));
    let mut vars = Variables::new(graph.n_nodes());
    let z = vars.add_block("z", 1);
    let normals: Vec<[f64; 3]> = (0..graph.n_nodes())
        .map(|k| [0.1 * (k % 3) as f64, -0.05 * k as f64 / 20.0, 1.0])
        .collect();
    let (slopes, _) = edge_slopes(&graph, &normals).unwrap();
    let term = HeightSlope::new(z, graph.edges().to_vec(), slopes);
    let x: Vec<f64> = (0..vars.len()).map(|k| (k as f64 * 0.37).sin()).collect();
    assert!(check_jacobian(&term, &term, &x) < 1e-14);
}

/// A minimal OBJ reader: `v x y z`, `vn x y z`, `f a b c` or `f a//n ...` (1-based).
struct Obj {
    v: Vec<[f64; 3]>,
    vn: Vec<[f64; 3]>,
    f: Vec<Vec<usize>>,
}

fn parse_obj(text: &str) -> Obj {
    let mut obj = Obj {
        v: vec![],
        vn: vec![],
        f: vec![],
    };
    for line in text.lines() {
        let mut it = line.split_whitespace();
        let xyz = |it: std::str::SplitWhitespace| {
            let c: Vec<f64> = it.map(|s| s.parse().unwrap()).collect();
            assert_eq!(c.len(), 3, "{line}");
            [c[0], c[1], c[2]]
        };
        match it.next() {
            Some("v") => obj.v.push(xyz(it)),
            Some("vn") => obj.vn.push(xyz(it)),
            Some("f") => obj.f.push(
                it.map(|s| {
                    let mut parts = s.split("//");
                    let a: usize = parts.next().unwrap().parse().unwrap();
                    if let Some(b) = parts.next() {
                        assert_eq!(a, b.parse::<usize>().unwrap());
                    }
                    a - 1
                })
                .collect(),
            ),
            Some("#") | None => {}
            Some(other) => panic!("unexpected OBJ record {other}"),
        }
    }
    obj
}

#[test]
fn surface_obj_round_trips() {
    let s = generate(&SceneParams::new(SceneKind::Wave, 64, 48)).unwrap();
    let graph = PixelGraph::new(&s.mask);
    let normals: Vec<[f64; 3]> = graph
        .pixels()
        .iter()
        .map(|&[c, r]| s.normals[r as usize * s.width + c as usize])
        .collect();
    let h = integrate_normals(&graph, &normals, &HeightParams::default()).unwrap();
    let dir = temp_dir("obj");
    let path = dir.join("surface.obj");
    write_surface_obj(&path, &graph, &h.depth, Some(&normals)).unwrap();
    let mesh = surface_mesh(&graph, &h.depth, Some(&normals)).unwrap();
    let obj = parse_obj(&std::fs::read_to_string(&path).unwrap());
    assert_eq!(obj.v.len(), graph.n_nodes());
    assert_eq!(obj.vn.len(), graph.n_nodes());
    assert_eq!(obj.f.len(), mesh.faces.len());
    assert!(
        obj.f.len() > graph.n_nodes(),
        "about two triangles per node"
    );
    for (k, v) in obj.v.iter().enumerate() {
        let [c, r] = graph.pixel(k as u32);
        assert_eq!(v[0], c as f64);
        assert_eq!(v[1], (graph.height - 1 - r as usize) as f64);
        assert_eq!(v[2], h.depth[k], "exact round trip of f64");
    }
    for f in &obj.f {
        assert_eq!(f.len(), 3);
        let [a, b, c] = [f[0], f[1], f[2]].map(|i| obj.v[i]);
        let area = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
        assert!(
            area > 0.0,
            "faces wind counterclockwise seen from the viewer"
        );
    }
    for n in &obj.vn {
        assert!((n[0] * n[0] + n[1] * n[1] + n[2] * n[2] - 1.0).abs() < 1e-9 && n[2] > 0.0);
    }
    // No temporary file is left beside the output.
    let names: Vec<_> = std::fs::read_dir(&dir).unwrap().collect();
    assert_eq!(names.len(), 1);
    let _ = std::fs::remove_dir_all(&dir);
}
