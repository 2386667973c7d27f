//! A new term kind, end to end: written here in Rust, registered with one line, used from
//! an energy spec in TOML, and run through the whole pipeline on a synthetic scene.
//!
//! The term: `unit_length`, sum_i (|x_i|^2 - 1)^2 over one 2-vector block of the bend2d
//! stage (`u` or `v`, parameter `block`), which pulls the free-length 2D BendField of
//! Eq. 6 towards unit length. Its Jacobian comes from forward-mode autodiff
//! ([`bendfield::term::AutoDiff`]).
//!
//!     cargo run --release --example custom_term [-- OUT_DIR]

use bendfield::error::Result;
use bendfield::pipeline::run::{self, Preset, RunInputs};
use bendfield::pipeline::RunRecord;
use bendfield::spec::registry::TermParams;
use bendfield::spec::{self, ParamInfo, ParamType, Registry, StageContext, TermKind, Value};
use bendfield::synth::{generate, SceneKind, SceneParams};
use bendfield::term::{AutoDiff, Residual, Scalar, Term};
use bendfield::variables::Block;

/// The residual: one element per node, |x|^2 - 1.
struct UnitLength {
    block: Block,
}

impl Residual for UnitLength {
    fn name(&self) -> &str {
        "unit_length"
    }
    fn n_elements(&self) -> usize {
        self.block.n_nodes
    }
    fn arity(&self) -> usize {
        2
    }
    fn n_residuals(&self) -> usize {
        1
    }
    fn variables(&self, e: usize, out: &mut [u32]) {
        out[0] = self.block.index(e as u32, 0);
        out[1] = self.block.index(e as u32, 1);
    }
    fn eval<D: Scalar>(&self, _e: usize, x: &[D], r: &mut [D]) {
        r[0] = x[0] * x[0] + x[1] * x[1] - D::from(1.0);
    }
}

/// The term kind: what the spec names, its parameters, how it is built.
struct UnitLengthKind;

const PARAMS: &[ParamInfo] = &[ParamInfo {
    name: "block",
    kind: ParamType::Choice(&["u", "v"]),
    required: false,
    doc: "the field pulled to unit length",
}];

fn block_of(params: &TermParams) -> String {
    params
        .get("block")
        .and_then(Value::as_str)
        .unwrap_or("u")
        .to_string()
}

impl TermKind for UnitLengthKind {
    fn kind(&self) -> &'static str {
        "unit_length"
    }
    fn equation(&self) -> &'static str {
        "examples/custom_term.rs (not in the paper)"
    }
    fn doc(&self) -> &'static str {
        "(|x_i|^2 - 1)^2 per node: pulls u or v to unit length"
    }
    fn stages(&self) -> &'static [&'static str] {
        &["bend2d"]
    }
    fn variables(&self, params: &TermParams) -> Vec<String> {
        vec![block_of(params)]
    }
    fn params(&self) -> &'static [ParamInfo] {
        PARAMS
    }
    fn build(&self, ctx: &StageContext, params: &TermParams) -> Result<Box<dyn Term>> {
        ctx.block(&block_of(params))
            .map(|block| Box::new(AutoDiff(UnitLength { block })) as Box<dyn Term>)
    }
}

fn main() -> Result<()> {
    // One registration line.
    let mut registry = Registry::builtin();
    registry.register(UnitLengthKind);

    // The default spec with the new term in its bend2d stage, as a researcher would write
    // it in a file of their own.
    let default = spec::builtin::builtin("bendfield").expect("built in").1;
    let text = default.replace(
        "# (3) Local 3D lift",
        "[[stage.term]]\nkind = \"unit_length\"\nweight = 0.5\nparams = { block = \"v\" }\n\n# (3) Local 3D lift",
    );
    let doc = spec::parse(&text, "custom.toml", &registry)?;
    let params = spec::run_params(&doc, Preset::Clean, &registry)?;

    // A mistake in the new term's parameters is caught before any computation, located.
    let typo = text.replace("block = \"v\"", "block = \"w\"");
    if let Err(e) = spec::parse(&typo, "custom.toml", &registry) {
        println!("rejected as expected: {e}");
    }

    let scene = generate(&SceneParams::new(SceneKind::Cylinder, 64, 64))?;
    let inputs = RunInputs {
        sketch: bendfield::sketch::rgb_image_from_bytes(
            scene.width,
            scene.height,
            &scene.sketch_rgb,
        )?,
        mask: scene.mask.clone(),
        discontinuities: None,
        theta: None,
        hints: scene
            .hints
            .iter()
            .map(|h| bendfield::pipeline::inputs::Hint {
                pixel: [h.pixel[0] as i64, h.pixel[1] as i64],
                lean: h.lean,
            })
            .collect(),
    };
    let out = std::env::args()
        .nth(1)
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| std::env::temp_dir().join("bendfield-custom-term"));
    bendfield::io::ensure_output_dir(&out)?;
    let record = run::run(&inputs, &params, &out, RunRecord::new("custom_term"))?;
    for stage in &record.stages {
        for e in &stage.energy_after {
            println!(
                "{:>8} {:>16} weight {:<10} energy {:.6e}",
                stage.name, e.name, e.weight, e.energy
            );
        }
    }
    println!("outputs in {}", out.display());
    Ok(())
}
