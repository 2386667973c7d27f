//! Compose a new energy: a researcher's own term next to built-in ones.
//!
//! The new term asks a field u to be smooth along a fixed direction field d (here circles
//! around the image centre): E_along = sum_i |(grad u)_i d_i|^2, with grad u from forward
//! differences on the lattice. It is combined with the built-in stroke constraints and a
//! weak harmonic regularizer, minimized by the generic Levenberg-Marquardt loop, and the
//! energy of every term is printed. Run: `cargo run --release --example compose_energy`.

use bendfield::domain::{Mask, PixelGraph};
use bendfield::model::Model;
use bendfield::solvers::{
    gauss_newton::minimize, EnergyLog, GaussNewton, LinearMethod, ModelProblem,
};
use bendfield::stencil::Stencils;
use bendfield::term::{Residual, Scalar};
use bendfield::terms::{vector_strokes::StrokeConstraint, Harmonic, VectorStrokes};
use bendfield::variables::{Block, Variables};

/// Smoothness of `u` along the fixed directions `dir` (one per forward cell).
struct SmoothAlong {
    cells: Stencils,
    u: Block,
    dir: Vec<[f64; 2]>,
    grad: [[f64; 2]; 2], // lattice gradient matrix G: grad f = G (f_right - f, f_up - f)
}

impl Residual for SmoothAlong {
    fn name(&self) -> &str {
        "smooth_along"
    }
    fn n_elements(&self) -> usize {
        self.cells.len()
    }
    fn arity(&self) -> usize {
        6
    } // u at the cell's node, its right and its upper neighbour
    fn n_residuals(&self) -> usize {
        2
    }
    fn variables(&self, e: usize, out: &mut [u32]) {
        for (k, &n) in self.cells.element(e).iter().enumerate() {
            out[2 * k] = self.u.index(n, 0);
            out[2 * k + 1] = self.u.index(n, 1);
        }
    }
    fn eval<D: Scalar>(&self, e: usize, x: &[D], r: &mut [D]) {
        let [dx, dy] = self.dir[e];
        let g = self.grad;
        for c in 0..2 {
            let (d1, d2) = (x[2 + c] - x[c], x[4 + c] - x[c]);
            let (gx, gy) = (d1 * g[0][0] + d2 * g[0][1], d1 * g[1][0] + d2 * g[1][1]);
            r[c] = gx * dx + gy * dy;
        }
    }
}

fn main() -> bendfield::Result<()> {
    let (w, h) = (64, 64);
    let graph = PixelGraph::new(&Mask::full(w, h));
    let mut vars = Variables::new(graph.n_nodes());
    let u = vars.add_block("u", 2);
    let cells = Stencils::forward_cells(&graph);
    let centre = |n: u32| {
        let p = graph.pixel(n);
        (p[0] as f64 - 31.5, 31.5 - p[1] as f64)
    };
    let dir = (0..cells.len())
        .map(|e| {
            let (x, y) = centre(cells.id(e));
            let r = x.hypot(y).max(1e-9);
            [-y / r, x / r]
        })
        .collect();
    // Constraints: the tangent of the circles along one horizontal line of pixels.
    let strokes: Vec<StrokeConstraint> = (0..graph.n_nodes() as u32)
        .filter(|&n| graph.pixel(n)[1] == 16)
        .map(|n| {
            let (x, y) = centre(n);
            StrokeConstraint {
                node: n,
                theta: y.atan2(x) + std::f64::consts::FRAC_PI_2,
                weight: 1.0,
            }
        })
        .collect();
    let mut model = Model::new(vars);
    model.add_residual(
        1.0,
        SmoothAlong {
            cells,
            u,
            dir,
            grad: graph.lattice.gradient_matrix(),
        },
    );
    model.add_term(1.0, VectorStrokes::new(u, &strokes));
    model.add_term(1e-3, Harmonic::new(&graph, u));
    for e in model.energies() {
        println!("before  {:<14} {:>12.6}", e.name, e.energy);
    }
    let log = EnergyLog::new(
        model
            .terms()
            .iter()
            .map(|t| t.term.name().to_string())
            .collect(),
    );
    let problem = ModelProblem::new(model, LinearMethod::Cholesky);
    let (problem, report) = minimize(problem, GaussNewton::default(), 20, Some(log.clone()))?;
    for e in problem.model.energies() {
        println!("after   {:<14} {:>12.6}", e.name, e.energy);
    }
    println!(
        "{} iterations ({}), {} energy records",
        report.iterations,
        report.termination,
        log.snapshot().len()
    );
    Ok(())
}
