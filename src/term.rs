//! Terms: the building blocks of every energy.
//!
//! A term is a weight (held by the [`crate::model::Model`]), an element set and a local
//! residual function r_e(x_e). Its energy is `weight * sum_e |r_e(x_e)|^2`. Local
//! Jacobians come from forward-mode automatic differentiation ([`AutoDiff`] wraps any
//! [`Residual`]) or are written by hand in [`Term::jacobian`]; [`check_jacobian`] compares
//! a hand version against autodiff, as the tests of every built-in term do. A term can
//! also be a closure over stencil elements ([`ClosureTerm`], [`crate::model::Model::add_elements`]).

mod closure;
pub mod cross_field;

use cross_field::CrossFieldTerm;

pub use closure::{ClosureTerm, ElementContext};
/// The dual number closure terms are written for, and the trait of its functions
/// (`sin`, `sqrt`, `powi`, ...).
pub use num_dual::{Dual64, DualNum};

/// The number type a [`Residual`] is written for: `f64` for values, a dual number for
/// derivatives. Any arithmetic and the usual functions (`sin`, `sqrt`, ...) work on it;
/// constants enter with `D::from(c)` or by multiplying with an `f64`.
pub trait Scalar: DualNum<Primitive = f64> + Copy {}
impl<T: DualNum<Primitive = f64> + Copy> Scalar for T {}

/// Largest number of local variables one element may read (the size of the stack buffers
/// used by autodiff).
pub const MAX_ARITY: usize = 64;

/// An energy term as the assembler sees it: elements, their variables, residuals and
/// local Jacobians. Object safe, so models hold `Box<dyn Term>`.
pub trait Term: Send + Sync {
    /// Name used in energy reports and specs.
    fn name(&self) -> &str;
    fn n_elements(&self) -> usize;
    /// Local variables per element.
    fn arity(&self) -> usize;
    /// Residuals per element.
    fn n_residuals(&self) -> usize;
    /// Global variable indices of element `e` (`arity` of them).
    fn variables(&self, e: usize, out: &mut [u32]);
    /// Residuals of element `e` at local values `x`.
    fn residuals(&self, e: usize, x: &[f64], r: &mut [f64]);
    /// Residuals and the local Jacobian (row-major, `n_residuals x arity`).
    fn jacobian(&self, e: usize, x: &[f64], r: &mut [f64], jac: &mut [f64]);
    /// True when the residuals are affine in the variables: the assembler then fills the
    /// term's part of J^T W J once and reuses it.
    fn is_linear(&self) -> bool {
        false
    }
    /// The structure the greedy cross-field solver of Eq. 5 needs, for terms of an energy
    /// over crosses [alpha, beta] that provide it (opt-in: `None` by default).
    fn cross_field(&self) -> Option<&dyn CrossFieldTerm> {
        None
    }
}

/// A residual functor in the style of Ceres: written once, generic over the number type,
/// so [`AutoDiff`] can differentiate it with dual numbers.
pub trait Residual: Send + Sync {
    fn name(&self) -> &str;
    fn n_elements(&self) -> usize;
    fn arity(&self) -> usize;
    fn n_residuals(&self) -> usize;
    fn variables(&self, e: usize, out: &mut [u32]);
    /// r_e(x); `D` is `f64` for values and a dual number for derivatives.
    fn eval<D: Scalar>(&self, e: usize, x: &[D], r: &mut [D]);
    fn is_linear(&self) -> bool {
        false
    }
    /// As [`Term::cross_field`]; the [`Term`] implementations forward it.
    fn cross_field(&self) -> Option<&dyn CrossFieldTerm> {
        None
    }
}

/// A [`Residual`] with a hand-written Jacobian, for hot built-in terms; it is a [`Term`] by
/// the blanket implementation below, and its tests compare it with autodiff
/// ([`check_jacobian`]).
pub trait HandJacobian: Residual {
    /// Residuals and the local Jacobian (row-major, `n_residuals x arity`).
    fn hand_jacobian(&self, e: usize, x: &[f64], r: &mut [f64], jac: &mut [f64]);
}

impl<T: HandJacobian> Term for T {
    fn name(&self) -> &str {
        Residual::name(self)
    }
    fn n_elements(&self) -> usize {
        Residual::n_elements(self)
    }
    fn arity(&self) -> usize {
        Residual::arity(self)
    }
    fn n_residuals(&self) -> usize {
        Residual::n_residuals(self)
    }
    fn variables(&self, e: usize, out: &mut [u32]) {
        Residual::variables(self, e, out)
    }
    fn residuals(&self, e: usize, x: &[f64], r: &mut [f64]) {
        self.eval(e, x, r)
    }
    fn jacobian(&self, e: usize, x: &[f64], r: &mut [f64], jac: &mut [f64]) {
        self.hand_jacobian(e, x, r, jac)
    }
    fn is_linear(&self) -> bool {
        Residual::is_linear(self)
    }
    fn cross_field(&self) -> Option<&dyn CrossFieldTerm> {
        Residual::cross_field(self)
    }
}

/// Turns a [`Residual`] into a [`Term`] with Jacobians by forward-mode autodiff: one pass
/// of `Dual64` numbers per local variable.
#[derive(Debug, Clone)]
pub struct AutoDiff<R>(pub R);

impl<R: Residual> Term for AutoDiff<R> {
    fn name(&self) -> &str {
        self.0.name()
    }
    fn n_elements(&self) -> usize {
        self.0.n_elements()
    }
    fn arity(&self) -> usize {
        self.0.arity()
    }
    fn n_residuals(&self) -> usize {
        self.0.n_residuals()
    }
    fn variables(&self, e: usize, out: &mut [u32]) {
        self.0.variables(e, out)
    }
    fn residuals(&self, e: usize, x: &[f64], r: &mut [f64]) {
        self.0.eval(e, x, r)
    }
    fn jacobian(&self, e: usize, x: &[f64], r: &mut [f64], jac: &mut [f64]) {
        autodiff_jacobian(&self.0, e, x, r, jac)
    }
    fn is_linear(&self) -> bool {
        self.0.is_linear()
    }
    fn cross_field(&self) -> Option<&dyn CrossFieldTerm> {
        self.0.cross_field()
    }
}

/// Local Jacobian of a [`Residual`] by forward-mode autodiff (row-major).
pub fn autodiff_jacobian<R: Residual + ?Sized>(
    res: &R,
    e: usize,
    x: &[f64],
    r: &mut [f64],
    jac: &mut [f64],
) {
    let (n, m) = (x.len(), r.len());
    assert!(
        n <= MAX_ARITY && m <= MAX_ARITY,
        "term {}: arity above MAX_ARITY",
        res.name()
    );
    let mut xd = [Dual64::new(0.0, 0.0); MAX_ARITY];
    let mut rd = [Dual64::new(0.0, 0.0); MAX_ARITY];
    for (d, &v) in xd.iter_mut().zip(x) {
        *d = Dual64::new(v, 0.0);
    }
    for k in 0..n {
        xd[k].eps = 1.0;
        res.eval(e, &xd[..n], &mut rd[..m]);
        xd[k].eps = 0.0;
        for i in 0..m {
            jac[i * n + k] = rd[i].eps;
        }
    }
    if n == 0 {
        res.eval(e, &xd[..0], &mut rd[..m]);
    }
    for i in 0..m {
        r[i] = rd[i].re;
    }
}

/// Largest absolute difference between a term's Jacobian and the autodiff Jacobian of a
/// reference residual over all elements, at local values taken from `x` (global vector).
pub fn check_jacobian<T: Term + ?Sized, R: Residual>(term: &T, reference: &R, x: &[f64]) -> f64 {
    let (n, m) = (term.arity(), term.n_residuals());
    let mut vars = vec![0u32; n];
    let mut xl = vec![0.0; n];
    let (mut r1, mut r2) = (vec![0.0; m], vec![0.0; m]);
    let (mut j1, mut j2) = (vec![0.0; n * m], vec![0.0; n * m]);
    let mut worst: f64 = 0.0;
    for e in 0..term.n_elements() {
        term.variables(e, &mut vars);
        for (l, &v) in xl.iter_mut().zip(&vars) {
            *l = x[v as usize];
        }
        term.jacobian(e, &xl, &mut r1, &mut j1);
        autodiff_jacobian(reference, e, &xl, &mut r2, &mut j2);
        for (a, b) in r1.iter().zip(&r2).chain(j1.iter().zip(&j2)) {
            worst = worst.max((a - b).abs());
        }
    }
    worst
}
