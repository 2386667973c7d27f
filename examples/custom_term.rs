//! A term kind written in Rust, registered in one line, and the whole `bendfield` command
//! line with it: its specs name the new kind like any built-in one.
//!
//! `unit_v`: sum_i (|v_i|^2 - 1)^2 in the bend2d stage, pulling the free-length 2D
//! BendField of Eq. 6 toward unit length. One closure over a node stencil; its Jacobian
//! comes from forward-mode autodiff.
//!
//!     cargo run --release --example custom_term -- energies        # lists unit_v
//!     cargo run --release --example custom_term -- run --energy examples/unit_v.toml \
//!         --sketch S.png --mask M.png --out OUT

use bendfield::prelude::*;
use bendfield::term::ClosureTerm;

const UNIT_LENGTH: SimpleKind = SimpleKind {
    kind: "unit_v",
    equation: "examples/custom_term.rs (not in the paper)",
    doc: "(|v_i|^2 - 1)^2 per node: pulls v to unit length",
    stages: &["bend2d"],
    variables: &["v"],
    weight: WeightScale::PerPixel,
    build: |ctx| {
        let v = ctx.block("v")?;
        let term = ClosureTerm::new("unit_v", Stencils::nodes(ctx.graph), &[v], |x, _| {
            [x[0] * x[0] + x[1] * x[1] - 1.0]
        });
        Ok(Box::new(term))
    },
};

fn main() {
    let mut registry = Registry::builtin();
    registry.register(UNIT_LENGTH);
    bendfield::cli::main_with(registry)
}
