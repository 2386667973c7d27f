//! The compiled form: a flat stack-machine program over all residuals, evaluated for any
//! [`Scalar`] (f64 for values, dual numbers for autodiff) without allocation.

use crate::term::Scalar;

/// Deepest operand stack a program may need (checked when compiling).
pub const MAX_STACK: usize = 16;

/// One-argument functions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Func1 {
    Sin,
    Cos,
    Tan,
    Asin,
    Acos,
    Atan,
    Tanh,
    Exp,
    Ln,
    Sqrt,
    Abs,
}

/// Two-argument functions (`pow` becomes [`Instr::Powi`] / [`Instr::Powf`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Func2 {
    Atan2,
    Hypot,
    Min,
    Max,
}

/// One stack-machine instruction, acting on the top of a stack.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Instr {
    Const(f64),
    /// Push local unknown k.
    Var(u16),
    /// Push per-element constant k.
    Data(u16),
    Neg,
    Add,
    Sub,
    Mul,
    Div,
    Powi(i32),
    Powf(f64),
    Call1(Func1),
    Call2(Func2),
}

/// A program step. Subexpressions that read no unknown run on a separate f64 stack and
/// are lifted as constants: evaluated on dual numbers, `sqrt(w_stroke)` at w_stroke = 0
/// would get a NaN derivative part (0 * inf) although it does not depend on the unknowns.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Op {
    /// On the main stack (f64 or dual numbers).
    Run(Instr),
    /// On the f64 stack of fixed values.
    Fixed(Instr),
    /// Pop the f64 stack, push the value onto the main stack.
    Lift,
    /// Pop the main stack into residual k.
    Store(u16),
}

/// Compiled residuals: evaluate with [`Program::eval`].
#[derive(Debug, Clone, PartialEq)]
pub struct Program {
    pub(super) ops: Vec<Op>,
    pub(super) n_residuals: usize,
    /// Per residual: affine in the unknowns (constants and per-element data count as
    /// fixed).
    pub(super) affine: Vec<bool>,
}

impl Program {
    pub fn n_residuals(&self) -> usize {
        self.n_residuals
    }

    /// True when every residual is affine in the unknowns.
    pub fn is_affine(&self) -> bool {
        self.affine.iter().all(|&a| a)
    }

    /// Whether residual `k` is affine in the unknowns.
    pub fn residual_is_affine(&self, k: usize) -> bool {
        self.affine[k]
    }

    /// The instructions (for inspection and tests).
    pub fn ops(&self) -> &[Op] {
        &self.ops
    }

    /// Unknown slots read, sorted, without repeats.
    pub fn vars_used(&self) -> Vec<usize> {
        self.slots_used(|op| match op {
            Op::Run(Instr::Var(k)) => Some(*k as usize),
            _ => None,
        })
    }

    /// Data slots read, sorted, without repeats.
    pub fn data_used(&self) -> Vec<usize> {
        self.slots_used(|op| match op {
            Op::Run(Instr::Data(k)) | Op::Fixed(Instr::Data(k)) => Some(*k as usize),
            _ => None,
        })
    }

    fn slots_used(&self, pick: impl Fn(&Op) -> Option<usize>) -> Vec<usize> {
        let mut s: Vec<usize> = self.ops.iter().filter_map(pick).collect();
        s.sort_unstable();
        s.dedup();
        s
    }

    /// Renumbers unknown and data slots densely (in increasing slot order), so `vars` and
    /// `consts` of [`Self::eval`] hold only what is read. Returns the original slot of each
    /// new index: (unknowns, data).
    pub fn compact(&mut self) -> (Vec<usize>, Vec<usize>) {
        (self.compact_vars(), self.compact_data())
    }

    /// The unknown half of [`Self::compact`].
    pub fn compact_vars(&mut self) -> Vec<usize> {
        let used = self.vars_used();
        for op in &mut self.ops {
            if let Op::Run(Instr::Var(k)) | Op::Fixed(Instr::Var(k)) = op {
                *k = dense_index(&used, *k);
            }
        }
        used
    }

    /// The data half of [`Self::compact`].
    pub fn compact_data(&mut self) -> Vec<usize> {
        let used = self.data_used();
        for op in &mut self.ops {
            if let Op::Run(Instr::Data(k)) | Op::Fixed(Instr::Data(k)) = op {
                *k = dense_index(&used, *k);
            }
        }
        used
    }

    /// One program per residual, each storing into residual 0, with the slots of this
    /// one (compact each to narrow its unknowns to what that residual reads).
    pub fn split(&self) -> Vec<Program> {
        let mut out = Vec::with_capacity(self.n_residuals);
        let mut ops = Vec::new();
        for op in &self.ops {
            if let Op::Store(k) = *op {
                ops.push(Op::Store(0));
                out.push(Program {
                    ops: std::mem::take(&mut ops),
                    n_residuals: 1,
                    affine: vec![self.affine[k as usize]],
                });
            } else {
                ops.push(*op);
            }
        }
        out
    }

    /// Evaluates every residual: `vars` are the element's unknowns, `consts` its data,
    /// both indexed by slot.
    pub fn eval<D: Scalar>(&self, vars: &[D], consts: &[f64], out: &mut [D]) {
        self.eval_with(|k| vars[k], consts, out)
    }

    /// As [`Self::eval`] with unknown k read as `load(k)`, so a caller can transform its
    /// variables (a change of chart) without copying them into a buffer first.
    #[inline]
    pub fn eval_with<D: Scalar>(&self, load: impl Fn(usize) -> D, consts: &[f64], out: &mut [D]) {
        let mut stack = [D::from(0.0); MAX_STACK];
        let mut fixed = [0.0f64; MAX_STACK];
        let (mut sp, mut fp) = (0usize, 0usize);
        let no_unknowns = |_| unreachable!("fixed code reads no unknowns");
        for op in &self.ops {
            match *op {
                Op::Run(i) => step(i, &mut stack, &mut sp, &load, consts),
                Op::Fixed(i) => step(i, &mut fixed, &mut fp, &no_unknowns, consts),
                Op::Lift => {
                    fp -= 1;
                    stack[sp] = D::from(fixed[fp]);
                    sp += 1;
                }
                Op::Store(k) => {
                    sp -= 1;
                    out[k as usize] = stack[sp];
                }
            }
        }
    }
}

/// Position of `slot` in the sorted list of used slots.
fn dense_index(used: &[usize], slot: u16) -> u16 {
    used.binary_search(&(slot as usize))
        .expect("slot listed as used") as u16
}

/// Executes one instruction on `stack` (top at `*sp - 1`).
#[inline(always)]
fn step<D: Scalar>(
    instr: Instr,
    stack: &mut [D; MAX_STACK],
    sp: &mut usize,
    load: &impl Fn(usize) -> D,
    consts: &[f64],
) {
    let push = |stack: &mut [D; MAX_STACK], sp: &mut usize, v: D| {
        stack[*sp] = v;
        *sp += 1;
    };
    match instr {
        Instr::Const(c) => push(stack, sp, D::from(c)),
        Instr::Var(k) => push(stack, sp, load(k as usize)),
        Instr::Data(k) => push(stack, sp, D::from(consts[k as usize])),
        Instr::Neg => stack[*sp - 1] = -stack[*sp - 1],
        Instr::Powi(n) => stack[*sp - 1] = stack[*sp - 1].powi(n),
        Instr::Powf(n) => stack[*sp - 1] = stack[*sp - 1].powf(n),
        Instr::Call1(f) => stack[*sp - 1] = call1(f, stack[*sp - 1]),
        Instr::Add | Instr::Sub | Instr::Mul | Instr::Div | Instr::Call2(_) => {
            *sp -= 1;
            let (a, b) = (stack[*sp - 1], stack[*sp]);
            stack[*sp - 1] = match instr {
                Instr::Add => a + b,
                Instr::Sub => a - b,
                Instr::Mul => a * b,
                Instr::Div => a / b,
                Instr::Call2(f) => call2(f, a, b),
                _ => unreachable!(),
            };
        }
    }
}

pub(super) fn call1<D: Scalar>(f: Func1, a: D) -> D {
    match f {
        Func1::Sin => a.sin(),
        Func1::Cos => a.cos(),
        Func1::Tan => a.tan(),
        Func1::Asin => a.asin(),
        Func1::Acos => a.acos(),
        Func1::Atan => a.atan(),
        Func1::Tanh => a.tanh(),
        Func1::Exp => a.exp(),
        Func1::Ln => a.ln(),
        Func1::Sqrt => a.sqrt(),
        Func1::Abs => {
            if a.re() < 0.0 {
                -a
            } else {
                a
            }
        }
    }
}

pub(super) fn call2<D: Scalar>(f: Func2, a: D, b: D) -> D {
    match f {
        Func2::Atan2 => atan2(a, b),
        Func2::Hypot => (a * a + b * b).sqrt(),
        Func2::Min => {
            if b.re() < a.re() {
                b
            } else {
                a
            }
        }
        Func2::Max => {
            if b.re() > a.re() {
                b
            } else {
                a
            }
        }
    }
}

/// atan2(y, x) with derivatives that stay finite wherever (x, y) != 0: num_dual's version
/// differentiates atan(y / x), which breaks at x = 0. Differentiate atan(y/x) or
/// -atan(x/y), whichever divides by the larger magnitude, and correct the value by the
/// constant branch offset.
fn atan2<D: Scalar>(y: D, x: D) -> D {
    let (yr, xr) = (y.re(), x.re());
    let exact = yr.atan2(xr);
    let branch = if xr.abs() >= yr.abs() {
        (y / x).atan()
    } else {
        -(x / y).atan()
    };
    if !(xr != 0.0 || yr != 0.0) {
        return D::from(exact);
    }
    branch + (exact - branch.re())
}
