//! Name resolution, constant folding, affinity analysis and code generation: syntax trees
//! to a [`Program`].

use super::eval::{call1, call2, Func1, Func2, Instr, Op, Program, MAX_STACK};
use super::parser::{BinOp, Node, NodeKind};
use super::{lexer, parser, ExprError};

/// What a name stands for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Symbol {
    /// An unknown of the element (slot index).
    Var(usize),
    /// A per-element constant (slot index).
    Data(usize),
    /// A constant known when compiling (`pi`).
    Const(f64),
}

/// The names an expression may use.
#[derive(Debug, Clone, Default)]
pub struct Scope {
    names: Vec<(String, Symbol)>,
}

impl Scope {
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds (or redefines) a name.
    pub fn define(&mut self, name: &str, symbol: Symbol) {
        match self.names.iter_mut().find(|(n, _)| n == name) {
            Some(entry) => entry.1 = symbol,
            None => self.names.push((name.to_string(), symbol)),
        }
    }

    pub fn get(&self, name: &str) -> Option<Symbol> {
        self.names.iter().find(|(n, _)| n == name).map(|e| e.1)
    }

    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.names.iter().map(|(n, _)| n.as_str())
    }
}

/// Parses and compiles `src` against `scope`.
pub fn compile(src: &str, scope: &Scope) -> Result<Program, ExprError> {
    let tokens = lexer::lex(src)?;
    let trees = parser::parse(&tokens, src.len())?;
    let mut ops = Vec::new();
    let mut affine = Vec::with_capacity(trees.len());
    for (k, tree) in trees.iter().enumerate() {
        let ex = resolve(tree, scope)?;
        affine.push(ex.class() <= Class::Affine);
        let mut gen = Gen {
            ops: &mut ops,
            depth: 0,
            max: 0,
            fixed_depth: 0,
        };
        gen.emit(&ex);
        if gen.max > MAX_STACK {
            return Err(ExprError::new(
                tree.offset,
                tree.len,
                format!("residual needs more than {MAX_STACK} stack slots: simplify it"),
            ));
        }
        ops.push(Op::Store(k as u16));
    }
    Ok(Program {
        ops,
        n_residuals: trees.len(),
        affine,
    })
}

/// Resolved, folded expression.
#[derive(Debug, Clone)]
enum Ex {
    Const(f64),
    Var(u16),
    Data(u16),
    Neg(Box<Ex>),
    Bin(BinOp, Box<Ex>, Box<Ex>),
    Powi(Box<Ex>, i32),
    Powf(Box<Ex>, f64),
    F1(Func1, Box<Ex>),
    F2(Func2, Box<Ex>, Box<Ex>),
}

/// How an expression depends on the unknowns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Class {
    Fixed,
    Affine,
    Nonlinear,
}

impl Ex {
    fn class(&self) -> Class {
        match self {
            Ex::Const(_) | Ex::Data(_) => Class::Fixed,
            Ex::Var(_) => Class::Affine,
            Ex::Neg(a) => a.class(),
            Ex::Bin(op, a, b) => {
                let (ca, cb) = (a.class(), b.class());
                match op {
                    BinOp::Add | BinOp::Sub => ca.max(cb),
                    BinOp::Mul if ca == Class::Fixed || cb == Class::Fixed => ca.max(cb),
                    BinOp::Div if cb == Class::Fixed => ca,
                    _ if ca == Class::Fixed && cb == Class::Fixed => Class::Fixed,
                    _ => Class::Nonlinear,
                }
            }
            Ex::Powi(a, n) => match (a.class(), n) {
                (Class::Fixed, _) => Class::Fixed,
                (_, 0) => Class::Fixed,
                (c, 1) => c,
                _ => Class::Nonlinear,
            },
            Ex::Powf(a, _) | Ex::F1(_, a) => match a.class() {
                Class::Fixed => Class::Fixed,
                _ => Class::Nonlinear,
            },
            Ex::F2(_, a, b) => match a.class().max(b.class()) {
                Class::Fixed => Class::Fixed,
                _ => Class::Nonlinear,
            },
        }
    }

    fn constant(&self) -> Option<f64> {
        match self {
            Ex::Const(c) => Some(*c),
            _ => None,
        }
    }
}

const FUNCS1: &[(&str, Func1)] = &[
    ("sin", Func1::Sin),
    ("cos", Func1::Cos),
    ("tan", Func1::Tan),
    ("asin", Func1::Asin),
    ("acos", Func1::Acos),
    ("atan", Func1::Atan),
    ("tanh", Func1::Tanh),
    ("exp", Func1::Exp),
    ("ln", Func1::Ln),
    ("sqrt", Func1::Sqrt),
    ("abs", Func1::Abs),
];

const FUNCS2: &[(&str, Func2)] = &[
    ("atan2", Func2::Atan2),
    ("hypot", Func2::Hypot),
    ("min", Func2::Min),
    ("max", Func2::Max),
];

/// Every function name, for suggestions.
fn function_names() -> impl Iterator<Item = &'static str> {
    FUNCS1
        .iter()
        .map(|f| f.0)
        .chain(FUNCS2.iter().map(|f| f.0))
        .chain(["pow"])
}

fn resolve(node: &Node, scope: &Scope) -> Result<Ex, ExprError> {
    let err = |msg: String| ExprError::new(node.offset, node.len, msg);
    let ex = match &node.kind {
        NodeKind::Number(x) => Ex::Const(*x),
        NodeKind::Name(name) => match scope.get(name) {
            Some(Symbol::Var(k)) => Ex::Var(k as u16),
            Some(Symbol::Data(k)) => Ex::Data(k as u16),
            Some(Symbol::Const(c)) => Ex::Const(c),
            None if function_names().any(|f| f == name) => {
                return Err(err(format!("`{name}` is a function: write {name}(...)")))
            }
            None => {
                let near = nearest(name, scope.names());
                return Err(err(if near.is_empty() {
                    format!("unknown name `{name}` (no names are defined here)")
                } else {
                    format!("unknown name `{name}` (nearest known: {})", near.join(", "))
                }));
            }
        },
        NodeKind::Neg(a) => fold(Ex::Neg(Box::new(resolve(a, scope)?))),
        NodeKind::Binary(op, a, b) => {
            let (ea, eb) = (resolve(a, scope)?, resolve(b, scope)?);
            match op {
                BinOp::Pow => power(ea, eb, b)?,
                BinOp::Div if eb.constant() == Some(0.0) => {
                    return Err(ExprError::new(b.offset, b.len, "division by zero"))
                }
                _ => fold(Ex::Bin(*op, Box::new(ea), Box::new(eb))),
            }
        }
        NodeKind::Call {
            name,
            name_len,
            args,
        } => {
            let name_err = |msg: String| ExprError::new(node.offset, *name_len, msg);
            let want = if FUNCS1.iter().any(|f| f.0 == name) {
                1
            } else if name == "pow" || FUNCS2.iter().any(|f| f.0 == name) {
                2
            } else if scope.get(name).is_some() {
                return Err(name_err(format!("`{name}` is not a function")));
            } else {
                let near = nearest(name, function_names());
                return Err(name_err(format!(
                    "unknown function `{name}` (nearest known: {})",
                    near.join(", ")
                )));
            };
            if args.len() != want {
                return Err(err(format!(
                    "{name} takes {want} argument{}, found {}",
                    if want == 1 { "" } else { "s" },
                    args.len()
                )));
            }
            let mut ex: Vec<Ex> = args
                .iter()
                .map(|a| resolve(a, scope))
                .collect::<Result<_, _>>()?;
            if want == 1 {
                let f = FUNCS1.iter().find(|f| f.0 == name).unwrap().1;
                fold(Ex::F1(f, Box::new(ex.remove(0))))
            } else if name == "pow" {
                let exp = ex.pop().unwrap();
                power(ex.pop().unwrap(), exp, &args[1])?
            } else {
                let f = FUNCS2.iter().find(|f| f.0 == name).unwrap().1;
                let b = ex.pop().unwrap();
                fold(Ex::F2(f, Box::new(ex.pop().unwrap()), Box::new(b)))
            }
        }
    };
    // A constant that is already NaN or infinite (ln(0), sqrt(-1), 1e400) is a mistake
    // in the spec, better reported here than as a non-finite energy later.
    if let Some(c) = ex.constant() {
        if !c.is_finite() {
            return Err(err(format!("this constant evaluates to {c}")));
        }
    }
    Ok(ex)
}

/// base ^ exp with a constant exponent: an integer one becomes `powi`.
fn power(base: Ex, exp: Ex, exp_node: &Node) -> Result<Ex, ExprError> {
    let Some(n) = exp.constant() else {
        return Err(ExprError::new(
            exp_node.offset,
            exp_node.len,
            "the exponent must be a constant (write exp(b * ln(a)) for a variable one)",
        ));
    };
    let ex = if n.fract() == 0.0 && n.abs() <= i32::MAX as f64 {
        Ex::Powi(Box::new(base), n as i32)
    } else {
        Ex::Powf(Box::new(base), n)
    };
    Ok(fold(ex))
}

/// Evaluates a node whose operands are all constants.
fn fold(ex: Ex) -> Ex {
    let c = |e: &Ex| e.constant();
    let value = match &ex {
        Ex::Neg(a) => c(a).map(|a| -a),
        Ex::Bin(op, a, b) => match (c(a), c(b)) {
            (Some(a), Some(b)) => Some(match op {
                BinOp::Add => a + b,
                BinOp::Sub => a - b,
                BinOp::Mul => a * b,
                BinOp::Div => a / b,
                BinOp::Pow => a.powf(b),
            }),
            _ => None,
        },
        Ex::Powi(a, n) => c(a).map(|a| a.powi(*n)),
        Ex::Powf(a, n) => c(a).map(|a| a.powf(*n)),
        Ex::F1(f, a) => c(a).map(|a| call1(*f, a)),
        Ex::F2(f, a, b) => match (c(a), c(b)) {
            (Some(a), Some(b)) => Some(call2(*f, a, b)),
            _ => None,
        },
        _ => None,
    };
    value.map_or(ex, Ex::Const)
}

/// Post-order code generation with the depths of both stacks tracked.
struct Gen<'a> {
    ops: &'a mut Vec<Op>,
    depth: usize,
    max: usize,
    fixed_depth: usize,
}

impl Gen<'_> {
    /// Emits `ex` onto the main stack; a subtree that reads no unknown (and is more than
    /// a single push) runs on the fixed stack and is lifted.
    fn emit(&mut self, ex: &Ex) {
        let lifts = ex.class() == Class::Fixed && !matches!(ex, Ex::Const(_) | Ex::Data(_));
        if lifts {
            self.fixed_depth = 0;
            self.code(ex, true);
            self.ops.push(Op::Lift);
            self.grow(false, 1);
        } else {
            self.code(ex, false);
        }
    }

    fn grow(&mut self, fixed: bool, by: isize) {
        let d = if fixed {
            &mut self.fixed_depth
        } else {
            &mut self.depth
        };
        *d = d.checked_add_signed(by).expect("stack depth");
        self.max = self.max.max(*d);
    }

    fn put(&mut self, fixed: bool, instr: Instr, by: isize) {
        self.ops.push(if fixed {
            Op::Fixed(instr)
        } else {
            Op::Run(instr)
        });
        self.grow(fixed, by);
    }

    /// Code for `ex` on one stack; operands of a main-stack node go through [`Self::emit`].
    fn code(&mut self, ex: &Ex, fixed: bool) {
        let operand = |g: &mut Self, a: &Ex| {
            if fixed {
                g.code(a, true)
            } else {
                g.emit(a)
            }
        };
        match ex {
            Ex::Const(v) => self.put(fixed, Instr::Const(*v), 1),
            Ex::Var(k) => self.put(fixed, Instr::Var(*k), 1),
            Ex::Data(k) => self.put(fixed, Instr::Data(*k), 1),
            Ex::Neg(a) => {
                operand(self, a);
                self.put(fixed, Instr::Neg, 0);
            }
            Ex::Powi(a, n) => {
                operand(self, a);
                self.put(fixed, Instr::Powi(*n), 0);
            }
            Ex::Powf(a, n) => {
                operand(self, a);
                self.put(fixed, Instr::Powf(*n), 0);
            }
            Ex::F1(f, a) => {
                operand(self, a);
                self.put(fixed, Instr::Call1(*f), 0);
            }
            Ex::Bin(op, a, b) => {
                operand(self, a);
                operand(self, b);
                let instr = match op {
                    BinOp::Add => Instr::Add,
                    BinOp::Sub => Instr::Sub,
                    BinOp::Mul => Instr::Mul,
                    BinOp::Div => Instr::Div,
                    BinOp::Pow => unreachable!("powers are lowered to Powi / Powf"),
                };
                self.put(fixed, instr, -1);
            }
            Ex::F2(f, a, b) => {
                operand(self, a);
                operand(self, b);
                self.put(fixed, Instr::Call2(*f), -1);
            }
        }
    }
}

/// Up to three known names closest to `name` by edit distance (ties by name).
fn nearest<'a>(name: &str, known: impl Iterator<Item = &'a str>) -> Vec<String> {
    let mut scored: Vec<(usize, &str)> = known.map(|k| (edit_distance(name, k), k)).collect();
    scored.sort();
    scored.dedup();
    scored.iter().take(3).map(|(_, k)| k.to_string()).collect()
}

/// Levenshtein distance on bytes (names are ASCII).
fn edit_distance(a: &str, b: &str) -> usize {
    let (a, b) = (a.as_bytes(), b.as_bytes());
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    let mut cur = vec![0; b.len() + 1];
    for i in 1..=a.len() {
        cur[0] = i;
        for j in 1..=b.len() {
            let sub = prev[j - 1] + usize::from(a[i - 1] != b[j - 1]);
            cur[j] = sub.min(prev[j] + 1).min(cur[j - 1] + 1);
        }
        std::mem::swap(&mut prev, &mut cur);
    }
    prev[b.len()]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edit_distance_counts_single_edits() {
        assert_eq!(edit_distance("u_j.x", "u_j.x"), 0);
        assert_eq!(edit_distance("u_j.w", "u_j.x"), 1);
        assert_eq!(edit_distance("thta", "theta"), 1);
        assert_eq!(edit_distance("", "abc"), 3);
    }
}
