//! The integrability priors over bend3d's z components (`src/terms/integrability.rs`):
//! Frobenius' n . curl n and the slopes' curl p_y - q_x vanish (to the discretization's
//! order) on the normals of a height field and not on a field with curl; neither depends on
//! the chart of the cross nor on a quarter turn of the image; the slopes' curl is affine.

use bendfield::domain::{Mask, PixelGraph};
use bendfield::model::Model;
use bendfield::terms::integrability::{Integrability, IntegrabilityForm};
use bendfield::variables::Variables;

mod common;

const PRIORS: [IntegrabilityForm; 2] = [IntegrabilityForm::Frobenius, IntegrabilityForm::SlopeCurl];

fn energy_of(prior: IntegrabilityForm, graph: &PixelGraph, u: &[f64], v: &[f64], z: &[f64]) -> f64 {
    let mut vars = Variables::new(graph.n_nodes());
    let zb = vars.add_block("z", 2);
    vars.block_values_mut(zb).copy_from_slice(z);
    let mut model = Model::new(vars);
    model.add_residual(1.0, Integrability::new(graph, zb, u, v, prior));
    model.energies()[0].energy
}

fn square(side: usize) -> Mask {
    Mask::new(side, side, vec![true; side * side])
}

/// The cross (u, v) = ((1, 0), (0, 1)) lifted with u_z = d_x h, v_z = d_y h: N = U x V =
/// (-h_x, -h_y, 1), the normals of the height field h, plus `swirl` (-y, x) on (u_z, v_z),
/// a slope field with curl 2 swirl.
fn height_field_cross(
    graph: &PixelGraph,
    side: usize,
    swirl: f64,
) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let n = graph.n_nodes();
    let (mut u, mut v, mut z) = (vec![0.0; 2 * n], vec![0.0; 2 * n], vec![0.0; 2 * n]);
    let c0 = side as f64 / 2.0;
    for k in 0..n {
        let [c, r] = graph.pixel(k as u32);
        // Field frame: x right, y up (rows go down).
        let (x, y) = (c as f64 - c0, c0 - r as f64);
        // h = 0.02 (x^2 + 2 y^2) + 0.3 sin(0.2 x) cos(0.15 y)
        let hx = 0.04 * x + 0.06 * (0.2 * x).cos() * (0.15 * y).cos();
        let hy = 0.08 * y - 0.045 * (0.2 * x).sin() * (0.15 * y).sin();
        u[2 * k] = 1.0;
        v[2 * k + 1] = 1.0;
        z[2 * k] = hx - swirl * y;
        z[2 * k + 1] = hy + swirl * x;
    }
    (u, v, z)
}

#[test]
fn height_field_normals_are_integrable_and_a_curl_is_not() {
    let side = 24;
    let graph = PixelGraph::new(&square(side));
    for prior in PRIORS {
        let (u, v, z) = height_field_cross(&graph, side, 0.0);
        let integrable = energy_of(prior, &graph, &u, &v, &z);
        // A swirl of 0.01 turns the slopes by a sixth to a quarter of what the height
        // field's curvature does over a pixel (0.04-0.08).
        let (u, v, z) = height_field_cross(&graph, side, 0.01);
        let curled = energy_of(prior, &graph, &u, &v, &z);
        assert!(
            curled > 0.0 && integrable < 0.005 * curled,
            "{prior:?}: integrable {integrable} vs curled {curled}"
        );
    }
}

#[test]
fn integrability_does_not_depend_on_the_chart_of_the_cross() {
    let side = 12;
    let graph = PixelGraph::new(&square(side));
    let (u, v, z) = height_field_cross(&graph, side, 0.03);
    // (U, V) -> (V, -U) at every other node: N = U x V is the same.
    let (mut u2, mut v2, mut z2) = (u.clone(), v.clone(), z.clone());
    for k in (0..graph.n_nodes()).step_by(2) {
        u2[2 * k] = v[2 * k];
        u2[2 * k + 1] = v[2 * k + 1];
        v2[2 * k] = -u[2 * k];
        v2[2 * k + 1] = -u[2 * k + 1];
        z2[2 * k] = z[2 * k + 1];
        z2[2 * k + 1] = -z[2 * k];
    }
    for prior in PRIORS {
        let a = energy_of(prior, &graph, &u, &v, &z);
        let b = energy_of(prior, &graph, &u2, &v2, &z2);
        assert!(
            a > 0.0 && (a - b).abs() <= 1e-12 * a,
            "{prior:?}: {a} vs {b}"
        );
    }
}

#[test]
fn integrability_is_invariant_under_a_quarter_turn_of_the_image() {
    let mask = Mask::from_ascii(
        "\
.######.
########
###..###
########
.######.
",
    );
    let graph = PixelGraph::new(&mask);
    let w = mask.width;
    let turned = common::turned_a_quarter(&mask);
    let graph2 = PixelGraph::new(&turned);
    let n = graph.n_nodes();
    let mut seed = 7u64;
    let mut rnd = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    };
    let u: Vec<f64> = (0..2 * n).map(|_| rnd()).collect();
    let v: Vec<f64> = (0..2 * n).map(|_| rnd()).collect();
    let z: Vec<f64> = (0..2 * n).map(|_| rnd()).collect();
    let (u2, v2, z2) = common::turned_z_field(&graph, &graph2, w, (&u, &v, &z));
    for prior in PRIORS {
        let a = energy_of(prior, &graph, &u, &v, &z);
        let b = energy_of(prior, &graph2, &u2, &v2, &z2);
        assert!(
            a > 0.0 && (a - b).abs() <= 1e-12 * a,
            "{prior:?}: {a} vs {b}"
        );
    }
}

/// The slopes' curl is affine in (u_z, v_z) (the assembler fills it once): its residuals
/// at the midpoint of two states are the mean of theirs.
#[test]
fn slope_curl_is_affine() {
    use bendfield::term::Residual;
    let side = 10;
    let graph = PixelGraph::new(&square(side));
    let (u, v, za) = height_field_cross(&graph, side, 0.02);
    let (_, _, zb) = height_field_cross(&graph, side, -0.05);
    let mut vars = Variables::new(graph.n_nodes());
    let block = vars.add_block("z", 2);
    let term = Integrability::new(&graph, block, &u, &v, IntegrabilityForm::SlopeCurl);
    assert!(term.is_linear());
    let mut idx = [0u32; 6];
    for e in 0..term.n_elements() {
        term.variables(e, &mut idx);
        let local = |z: &[f64]| idx.map(|i| z[i as usize]);
        let (xa, xb) = (local(&za), local(&zb));
        let xm: [f64; 6] = std::array::from_fn(|k| 0.5 * (xa[k] + xb[k]));
        let (mut ra, mut rb, mut rm) = ([0.0], [0.0], [0.0]);
        term.eval(e, &xa, &mut ra);
        term.eval(e, &xb, &mut rb);
        term.eval(e, &xm, &mut rm);
        let mean = 0.5 * (ra[0] + rb[0]);
        assert!(
            (rm[0] - mean).abs() <= 1e-12 * (1.0 + mean.abs()),
            "element {e}"
        );
    }
}
