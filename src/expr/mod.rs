//! A small expression language for residuals, so an energy can be written in a spec file
//! and differentiated by autodiff without recompiling ([`crate::terms::expr::ExprTerm`]).
//!
//! # Grammar
//!
//! ```text
//! residuals := sep* expr (sep+ expr)* sep*
//! sep       := ';' | newline          (a newline continues the residual inside
//!                                      parentheses or after an operator or a comma)
//! expr      := product (('+' | '-') product)*
//! product   := unary (('*' | '/') unary)*
//! unary     := ('-' | '+') unary | power
//! power     := atom ('^' unary)?      (right-associative, binds tighter than unary
//!                                      minus: -x^2 = -(x^2); the exponent must be a
//!                                      constant)
//! atom      := number | name | name '(' expr (',' expr)* ')' | '(' expr ')'
//! number    := digits ['.' digits] [('e' | 'E') ['+' | '-'] digits]   (1, 0.5, .5, 1e-3)
//! name      := [A-Za-z_][A-Za-z0-9_.]*   (u.x, u_j.y, theta, pi)
//! ```
//! `#` starts a comment up to the end of the line.
//!
//! Functions: `sin cos tan asin acos atan tanh exp ln sqrt abs` (one argument),
//! `atan2(y, x) hypot(a, b) min(a, b) max(a, b) pow(a, n)` (two; `n` constant). `min`,
//! `max` and `abs` take the derivative of the branch they select.
//!
//! Names are resolved against a [`Scope`]: unknowns ([`Symbol::Var`]), per-element data
//! ([`Symbol::Data`]) and compile-time constants ([`Symbol::Const`]). Constant
//! subexpressions are folded; a division by a constant zero and a constant that is not
//! finite are compile errors.
//!
//! The compiled [`Program`] is a flat stack-machine list evaluated generically
//! ([`Program::eval`], `D` = f64 or a dual number) with fixed-size stacks, no allocation.
//! Subexpressions that read no unknown run in f64 and enter as constants, so functions of
//! data alone (`sqrt(w_stroke)` at 0) carry no NaN derivative part. [`Program::is_affine`]
//! tells whether every residual is affine in the unknowns (data count as constants).
//!
//! Errors carry the byte offset and length of the offending text in the source and a
//! one-line message ([`ExprError`]); [`ExprError::line_col`] turns the offset into a
//! 1-based line and column inside the source.

mod compile;
mod eval;
mod lexer;
mod parser;

pub use compile::{compile, Scope, Symbol};
pub use eval::{Func1, Func2, Instr, Op, Program, MAX_STACK};

/// An error in an expression: `len` bytes at byte `offset` of the source, and why.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{message}")]
pub struct ExprError {
    pub offset: usize,
    pub len: usize,
    pub message: String,
}

impl ExprError {
    pub fn new(offset: usize, len: usize, message: impl Into<String>) -> Self {
        ExprError {
            offset,
            len,
            message: message.into(),
        }
    }

    /// 1-based (line, column) of the error's start inside `src` (columns in characters),
    /// for callers that report positions in the file the source came from.
    pub fn line_col(&self, src: &str) -> (usize, usize) {
        let before = &src[..self.offset.min(src.len())];
        let line = before.matches('\n').count() + 1;
        let col = before.rsplit('\n').next().unwrap_or("").chars().count() + 1;
        (line, col)
    }
}
