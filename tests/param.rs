//! Texture parametrization (Sec. 8, E_param): iso-lines follow the ground-truth curvature
//! directions on a synthetic cylinder, combing undoes arbitrary chart changes, a
//! singular field is cut and stays finite, the term's Jacobian, outputs and bad input.

use bendfield::cross::{best_transition, singularities, Cross};
use bendfield::domain::{triangles, Mask, PixelGraph, Transition};
use bendfield::param::{
    comb, iso_line_alignment, parametrize, st_image, write_st_npy, ParamParams,
};
use bendfield::render::shading::Light;
use bendfield::render::texture::{texture, TexturePattern};
use bendfield::solvers::LinearMethod;
use bendfield::synth::{generate, SceneKind, SceneParams, SyntheticScene};
use bendfield::term::check_jacobian;
use bendfield::terms::ParamGradient;
use bendfield::variables::Variables;

mod common;

/// The ground-truth 2D cross of a scene: U and V (unit 3D) projected, per node.
fn gt_uv(s: &SyntheticScene, graph: &PixelGraph) -> (Vec<f64>, Vec<f64>) {
    let pick = |w: &[[f64; 3]]| {
        graph
            .pixels()
            .iter()
            .flat_map(|&[c, r]| {
                let a = w[r as usize * s.width + c as usize];
                [a[0], a[1]]
            })
            .collect::<Vec<f64>>()
    };
    (pick(&s.u3), pick(&s.v3))
}

#[test]
fn cylinder_iso_lines_follow_the_ground_truth_directions() {
    let s = generate(&SceneParams::new(SceneKind::Cylinder, 160, 160)).unwrap();
    let graph = PixelGraph::new(&s.mask);
    let (u, v) = gt_uv(&s, &graph);
    let params = ParamParams {
        cell_px: 8.0,
        ..Default::default()
    };
    let p = parametrize(&graph, &u, &v, &params).unwrap();
    assert!(p.st.iter().all(|x| x.is_finite()));
    assert_eq!(
        p.combing.n_cut(),
        0,
        "a field without transitions has no cut"
    );
    let a = iso_line_alignment(&graph, &p.st, &u, &v, &p.combing);
    eprintln!(
        "cylinder {}x{}: {} nodes, {} triangles, {} charts, {} filled; iso-s vs v {:.3} deg, iso-t vs u {:.3} deg (mean), max {:.2} deg, solve {:.3} s",
        s.width,
        s.height,
        graph.n_nodes(),
        p.triangles.len(),
        p.charts,
        p.filled_nodes,
        a.mean_s_deg,
        a.mean_t_deg,
        a.max_deg,
        p.record.seconds["total"]
    );
    assert!(a.samples > graph.n_nodes(), "about two triangles per node");
    assert!(a.mean_s_deg <= 3.0 && a.mean_t_deg <= 3.0, "{a:?}");
    // The diagonal of E_param: along v, t grows by 1 per cell_px pixels of unit 3D length.
    let energy = p.record.energy_after[0].energy / p.record.energy_before[0].energy;
    assert!(energy < 0.05, "E_param after / before = {energy}");
}

#[test]
fn combing_undoes_arbitrary_chart_changes() {
    let s = generate(&SceneParams::new(SceneKind::Cylinder, 96, 96)).unwrap();
    let mut graph = PixelGraph::new(&s.mask);
    let (u, v) = gt_uv(&s, &graph);
    let reference = parametrize(&graph, &u, &v, &ParamParams::default()).unwrap();
    // Re-express every node's cross in a random chart q_k, with transitions to match:
    // the cross at i in j's chart is T_{q_j - q_i} of its own.
    let mut rng = common::Lcg(7);
    let q: Vec<i32> = (0..graph.n_nodes())
        .map(|_| (rng.range(0.0, 4.0) as i32).min(3))
        .collect();
    let (mut u2, mut v2) = (u.clone(), v.clone());
    for k in 0..graph.n_nodes() {
        let (a, b) = bendfield::cross::transition::permute(
            q[k],
            [u[2 * k], u[2 * k + 1]],
            [v[2 * k], v[2 * k + 1]],
        );
        u2[2 * k..2 * k + 2].copy_from_slice(&a);
        v2[2 * k..2 * k + 2].copy_from_slice(&b);
    }
    for (e, &[i, j]) in graph.edges().to_vec().iter().enumerate() {
        // q_j - q_i plus a multiple of 4, which must not matter for vectors.
        let p = q[j as usize] - q[i as usize] + 4 * (e as i32 % 3 - 1);
        graph.set_transition(e as u32, Transition { p, fixed: true });
    }
    let combed = parametrize(&graph, &u2, &v2, &ParamParams::default()).unwrap();
    assert_eq!(combed.combing.n_cut(), 0);
    // Same parametrization up to the texture symmetry of the root's chart: compare the
    // alignment figures, which do not depend on it.
    let a = iso_line_alignment(&graph, &combed.st, &u2, &v2, &combed.combing);
    let b = iso_line_alignment(
        &PixelGraph::new(&s.mask),
        &reference.st,
        &u,
        &v,
        &reference.combing,
    );
    assert!((a.mean_deg - b.mean_deg).abs() < 1e-4, "{a:?} vs {b:?}");
}

/// An orthogonal cross of angle theta/4 around the centre of a full square: one index
/// 1/4 singularity, with the transitions the greedy solver would pick.
fn singular_field(n: usize) -> (PixelGraph, Vec<f64>, Vec<f64>) {
    let mut graph = PixelGraph::new(&Mask::full(n, n));
    let c = (n as f64 - 1.0) / 2.0 + 0.5;
    let crosses: Vec<Cross> = graph
        .pixels()
        .iter()
        .map(|&[col, row]| {
            let (x, y) = (col as f64 - c, c - row as f64);
            Cross {
                alpha: y.atan2(x) / 4.0,
                beta: 0.0,
            }
        })
        .collect();
    for (e, &[i, j]) in graph.edges().to_vec().iter().enumerate() {
        let (p, _) = best_transition(crosses[i as usize], crosses[j as usize]);
        graph.set_transition(e as u32, Transition { p, fixed: true });
    }
    let (mut u, mut v) = (Vec::new(), Vec::new());
    for x in &crosses {
        let [a, b] = x.vectors();
        u.extend(a);
        v.extend(b);
    }
    (graph, u, v)
}

#[test]
fn a_singular_field_is_cut_and_stays_finite() {
    let (graph, u, v) = singular_field(40);
    assert_eq!(singularities::find(&graph).len(), 1);
    let p = parametrize(&graph, &u, &v, &ParamParams::default()).unwrap();
    assert!(p.combing.n_cut() > 0, "a singularity leaves a cut");
    assert!(p.triangles_cut > 0);
    assert!(p.st.iter().all(|x| x.is_finite()));
    let a = iso_line_alignment(&graph, &p.st, &u, &v, &p.combing);
    eprintln!("singular field: {} cut edges, {a:?}", p.combing.n_cut());
    // Away from the cut the field is smooth and integrable enough to follow closely.
    assert!(a.mean_deg < 5.0, "{a:?}");
    // Combing is deterministic.
    let c = comb(&graph);
    assert_eq!(c, p.combing);
}

#[test]
fn param_hand_jacobian_matches_autodiff() {
    let graph = PixelGraph::new(&Mask::full(5, 4));
    let mut vars = Variables::new(graph.n_nodes());
    let st = vars.add_block("st", 2);
    let frames: Vec<([f64; 2], [f64; 2])> = (0..graph.n_nodes())
        .map(|k| {
            let a = 0.1 * k as f64;
            (
                [a.cos(), a.sin()],
                [-0.8 * (a + 0.3).sin(), 0.8 * (a + 0.3).cos()],
            )
        })
        .collect();
    let x: Vec<f64> = (0..vars.len()).map(|k| (k as f64 * 0.37).sin()).collect();
    for c in 0..2 {
        let term = ParamGradient::new(
            st,
            c,
            &triangles(&graph),
            &frames,
            graph.lattice.gradient_matrix(),
        );
        assert!(check_jacobian(&term, &term, &x) < 1e-14);
    }
}

#[test]
fn a_constant_skewed_cross_gives_the_exact_affine_map() {
    // [u v] constant: (s, t) = [u v]^{-1} (x, y) / cell is E_param's exact minimizer.
    let graph = PixelGraph::new(&Mask::full(12, 9));
    let (uu, vv) = ([0.9, 0.2], [0.4, 0.7]);
    let n = graph.n_nodes();
    let u: Vec<f64> = (0..n).flat_map(|_| uu).collect();
    let v: Vec<f64> = (0..n).flat_map(|_| vv).collect();
    let det = uu[0] * vv[1] - vv[0] * uu[1];
    let pos = |k: usize| {
        let [c, r] = graph.pixel(k as u32);
        (c as f64, (graph.height - 1 - r as usize) as f64)
    };
    let (x0, y0) = pos(0);
    for linear in [
        LinearMethod::Cholesky,
        LinearMethod::Pcg {
            tol: 1e-12,
            max_iters: 5000,
        },
        LinearMethod::AmgPcg {
            tol: 1e-12,
            max_iters: 500,
        },
    ] {
        let params = ParamParams {
            cell_px: 4.0,
            linear,
        };
        let p = parametrize(&graph, &u, &v, &params).unwrap();
        for k in 0..n {
            let (x, y) = pos(k);
            let (dx, dy) = ((x - x0) / 4.0, (y - y0) / 4.0);
            let s = (vv[1] * dx - vv[0] * dy) / det;
            let t = (-uu[1] * dx + uu[0] * dy) / det;
            assert!(
                (p.st[2 * k] - s).abs() < 1e-7 && (p.st[2 * k + 1] - t).abs() < 1e-7,
                "{}: node {k}",
                linear.name()
            );
        }
    }
}

#[test]
fn bad_inputs_are_refused() {
    let graph = PixelGraph::new(&Mask::full(4, 4));
    let n = graph.n_nodes();
    let u = vec![1.0; 2 * n];
    let v = vec![0.5; 2 * n];
    let p = ParamParams::default();
    assert!(parametrize(&graph, &u[..4], &v, &p).is_err());
    let bad = ParamParams { cell_px: 0.0, ..p };
    assert!(parametrize(&graph, &u, &v, &bad).is_err());
    let mut u_nan = u.clone();
    u_nan[6] = f64::NAN;
    let err = parametrize(&graph, &u_nan, &v, &p).unwrap_err();
    assert!(err.to_string().contains("pixel [3, 0]"), "{err}");
    // A degenerate (parallel) cross is no error: E_param is still a least-squares problem.
    let r = parametrize(&graph, &u, &u, &p).unwrap();
    assert!(r.st.iter().all(|x| x.is_finite()));
}

#[test]
fn st_npy_and_texture_picture() {
    let s = generate(&SceneParams::new(SceneKind::Cylinder, 64, 64)).unwrap();
    let graph = PixelGraph::new(&s.mask);
    let (u, v) = gt_uv(&s, &graph);
    let p = parametrize(&graph, &u, &v, &ParamParams::default()).unwrap();
    let dir = common::tmp("param", "st");
    let path = dir.join("st.npy");
    write_st_npy(&path, &graph, &p.st).unwrap();
    let back = bendfield::io::npy::read_f32(&path).unwrap();
    assert_eq!(back.shape, vec![64, 64, 2]);
    assert_eq!(back.data.len(), st_image(&graph, &p.st).len());
    for (i, inside) in s.mask.inside.iter().enumerate() {
        assert_eq!(back.data[2 * i].is_finite(), *inside);
    }
    assert!(write_st_npy(&path, &graph, &p.st[1..]).is_err());
    let st: Vec<[f32; 2]> = back.data.chunks(2).map(|c| [c[0], c[1]]).collect();
    let normals: Vec<[f32; 3]> = s.normals.iter().map(|n| n.map(|c| c as f32)).collect();
    let white = vec![[1.0f32; 3]; 64 * 64];
    let rgb = texture(
        64,
        64,
        &st,
        &normals,
        &white,
        &Light::default(),
        &TexturePattern::default(),
    );
    assert_eq!(rgb.len(), 3 * 64 * 64);
    // Both checker colors appear inside, white outside.
    let blue = (0..64 * 64)
        .filter(|&i| s.mask.inside[i] && rgb[3 * i + 2] > rgb[3 * i] + 30)
        .count();
    let cream = (0..64 * 64)
        .filter(|&i| s.mask.inside[i] && rgb[3 * i] >= rgb[3 * i + 2])
        .count();
    assert!(blue > 50 && cream > 50, "{blue} {cream}");
    assert!((0..64 * 64)
        .filter(|&i| !s.mask.inside[i])
        .all(|i| rgb[3 * i..3 * i + 3] == [255, 255, 255]));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn grid_triangles_cover_every_block_corner_with_three_nodes() {
    let graph = PixelGraph::new(&Mask::full(6, 5));
    assert_eq!(triangles(&graph).len(), 2 * 5 * 4);
    // An L of three pixels: only the lower-left triangle of the block.
    let l = PixelGraph::new(&Mask::from_ascii("#.\n##\n"));
    let t = triangles(&l);
    assert_eq!(t.len(), 1);
    assert_eq!(t[0].kind, bendfield::domain::TriangleKind::LowerLeft);
    // The mirrored L: only the upper-right one, made of the right and upper edges.
    let r = PixelGraph::new(&Mask::from_ascii("##\n.#\n"));
    let t = triangles(&r);
    assert_eq!(t.len(), 1);
    assert_eq!(t[0].kind, bendfield::domain::TriangleKind::UpperRight);
    let ur = r.node_at(1, 0).unwrap();
    assert_eq!(t[0].nodes[0], ur);
    for e in t[0].edges {
        assert!(r.edges()[e as usize].contains(&ur));
    }
}

#[test]
fn quads_of_a_constant_skewed_cross_are_its_parallelograms() {
    use bendfield::param::extract_quads;
    let graph = PixelGraph::new(&Mask::full(61, 49));
    let n = graph.n_nodes();
    let skew = 60f64.to_radians();
    let (uu, vv) = ([1.0, 0.0], [skew.cos(), skew.sin()]);
    let u: Vec<f64> = (0..n).flat_map(|_| uu).collect();
    let v: Vec<f64> = (0..n).flat_map(|_| vv).collect();
    let cell = 6.0;
    let p = parametrize(
        &graph,
        &u,
        &v,
        &ParamParams {
            cell_px: cell,
            ..Default::default()
        },
    )
    .unwrap();
    let q = extract_quads(&graph, &p, &u, &v).unwrap();
    let r = &q.report;
    eprintln!("{r:?}");
    // Area 60 x 48 px, a quad covers cell^2 sin(60): about 92 quads minus the border.
    let full = 60.0 * 48.0 / (cell * cell * skew.sin());
    assert!(
        r.quads as f64 > 0.6 * full && r.quads as f64 <= full,
        "{}",
        r.quads
    );
    assert_eq!(r.corner_angle_histogram.iter().sum::<usize>(), 4 * r.quads);
    // Half the corners at 60 degrees, half at 120.
    assert!(
        (r.corner_angle_min_deg - 60.0).abs() < 1e-6
            && (r.corner_angle_max_deg - 120.0).abs() < 1e-6
    );
    assert!(
        (r.corner_angle_mean_deg - 90.0).abs() < 1e-6
            && (r.corner_angle_std_deg - 30.0).abs() < 1e-6
    );
    assert!(r.edge_field_angle_mean_deg < 1e-6 && r.edge_field_angle_max_deg < 1e-5);
    for f in &q.mesh.faces {
        let [a, b] = [f[0], f[1]].map(|k| q.mesh.vertices[k as usize]);
        assert!(
            ((b[0] - a[0]).hypot(b[1] - a[1]) - cell).abs() < 1e-6,
            "edge length"
        );
    }
    let dir = common::tmp("param", "quads");
    bendfield::io::obj::write_obj(&dir.join("quads.obj"), &q.mesh, &[]).unwrap();
    let text = std::fs::read_to_string(dir.join("quads.obj")).unwrap();
    assert_eq!(
        text.lines().filter(|l| l.starts_with("f ")).count(),
        r.quads
    );
    assert!(text
        .lines()
        .filter(|l| l.starts_with("f "))
        .all(|l| l.split_whitespace().count() == 5));
    let _ = std::fs::remove_dir_all(&dir);
}

/// Fig. 23: a 60-degree parallelogram on a skewed lattice with boundary-aligned
/// constraints; the cross field solved by the greedy stage with each built-in spec's
/// harmonic parameters, parametrized and meshed.
fn skewed_quads(spec_name: &str) -> (bendfield::param::QuadReport, f64, f64) {
    use bendfield::domain::{Lattice, Mask, PixelGraph};
    let (w, h) = (96usize, 72usize);
    let skew = 60f64.to_radians();
    let (a1, a2) = ([1.0, 0.0], [skew.cos(), skew.sin()]);
    let lattice = Lattice::skewed(a1, a2).unwrap();
    let registry = bendfield::spec::Registry::builtin();
    let doc = bendfield::spec::load_builtin(spec_name, &registry).unwrap();
    let params =
        bendfield::spec::run_params(&doc, bendfield::pipeline::run::Preset::Default, &registry)
            .unwrap();
    let mut graph = PixelGraph::build(&Mask::full(w, h), None, lattice);
    let constraints = bendfield::param::quads::boundary_aligned_constraints(&graph, a1, a2);
    let field = bendfield::pipeline::cross_field::cross_field(
        &mut graph,
        &constraints,
        &params.cross_field.settings,
        &params.cross_field.model,
    )
    .unwrap();
    let pp = bendfield::param::ParamParams {
        cell_px: 12.0,
        ..Default::default()
    };
    let p = bendfield::param::parametrize(&graph, &field.u, &field.v, &pp).unwrap();
    let q = bendfield::param::extract_quads(&graph, &p, &field.u, &field.v).unwrap();
    let (mean, max) = bendfield::param::quads::edge_alignment_to_directions(&q.mesh, &[a1, a2]);
    (q.report, mean, max)
}

#[test]
fn skewed_lattice_quads_follow_the_sides_with_the_nonorthogonal_spec_only() {
    let (report, _, max) = skewed_quads("bendfield");
    assert!(report.quads > 20, "{report:?}");
    assert!(
        max <= 2.0,
        "non-orthogonal spec: quad edges {max} deg from a1/a2"
    );
    assert!((report.corner_angle_min_deg - 60.0).abs() < 2.0);
    let (ortho, mean, _) = skewed_quads("quadmesh");
    assert!(
        mean > 5.0,
        "quadmesh spec: edges only {mean} deg from the sides"
    );
    assert!(ortho.corner_angle_std_deg < report.corner_angle_std_deg / 2.0);
}
