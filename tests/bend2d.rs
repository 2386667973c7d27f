//! E_bend2D (Eq. 3 / Eq. 6): the hand-written Jacobian of every residual mode agrees with
//! forward-mode autodiff of the same residuals, across transitions, on a skewed lattice and
//! at the mask's boundary.

mod common;

use bendfield::domain::{Lattice, Mask, PixelGraph, Transition};
use bendfield::term::{autodiff_jacobian, check_jacobian, Residual, Term};
use bendfield::terms::{Bend2d, Bend2dMode};
use bendfield::variables::Variables;
use common::Lcg;

/// A 5x4 mask with a notch (boundary stencils) and every transition 0..3 and negative.
fn graph(lattice: Lattice) -> PixelGraph {
    let mask = Mask::from_ascii("#####\n##.##\n#####\n####.");
    let mut g = PixelGraph::build(&mask, None, lattice);
    for e in 0..g.n_edges() as u32 {
        let p = (e as i32 * 7 % 9) - 4;
        g.set_transition(e, Transition { p, fixed: true });
    }
    g
}

fn random_pairs(rng: &mut Lcg, n: usize) -> Vec<[f64; 2]> {
    (0..n)
        .map(|_| [rng.range(-1.5, 1.5), rng.range(-1.5, 1.5)])
        .collect()
}

#[test]
fn hand_jacobian_matches_autodiff_in_every_mode() {
    let mut rng = Lcg(11);
    for lattice in [
        Lattice::default(),
        Lattice::skewed([1.0, 0.2], [0.4, 0.9]).unwrap(),
    ] {
        let g = graph(lattice);
        let mut vars = Variables::new(g.n_nodes());
        let (u, v) = (vars.add_block("u", 2), vars.add_block("v", 2));
        let x: Vec<f64> = (0..vars.len()).map(|_| rng.range(-2.0, 2.0)).collect();
        let (u0, v0) = (
            random_pairs(&mut rng, g.n_nodes()),
            random_pairs(&mut rng, g.n_nodes()),
        );
        let bilinear = Bend2d::new(&g, u, v, Bend2dMode::Bilinear);
        assert!(Residual::n_elements(&bilinear) > 0);
        for mode in [
            Bend2dMode::Bilinear,
            Bend2dMode::FrozenDirections {
                u0: u0.clone(),
                v0: v0.clone(),
            },
            Bend2dMode::FrozenDerivatives {
                u0: u0.clone(),
                v0: v0.clone(),
            },
        ] {
            let term = bilinear.with_mode(mode.clone());
            let worst = check_jacobian(&term, &term, &x);
            assert!(worst < 1e-12, "{mode:?}: |J_hand - J_autodiff| = {worst}");
        }
    }
}

#[test]
fn hand_residuals_are_the_evaluated_residuals() {
    // The assembler's gradient and the energies must see the same residual bits.
    let g = graph(Lattice::default());
    let mut vars = Variables::new(g.n_nodes());
    let (u, v) = (vars.add_block("u", 2), vars.add_block("v", 2));
    let mut rng = Lcg(5);
    let x: Vec<f64> = (0..12).map(|_| rng.range(-1.0, 1.0)).collect();
    let b = Bend2d::new(&g, u, v, Bend2dMode::Bilinear);
    let (mut r1, mut r2, mut j) = ([0.0; 4], [0.0; 4], [0.0; 48]);
    for e in 0..Residual::n_elements(&b) {
        Term::jacobian(&b, e, &x, &mut r1, &mut j);
        b.eval(e, &x, &mut r2);
        assert_eq!(r1, r2);
        autodiff_jacobian(&b, e, &x, &mut r2, &mut j);
        assert_eq!(r1, r2);
    }
}
