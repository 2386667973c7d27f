//! `bendfield energies`: the built-in energy specs, the stages with their variables and
//! solvers, and every term kind with its equation and parameters.

use bendfield::spec::{self, stages::STAGES, Registry};
use bendfield::Result;
use clap::Args;

#[derive(Args, Debug)]
pub struct EnergiesArgs {
    /// Print the TOML text of this built-in spec (bendfield, harmonic, quadmesh) instead.
    #[arg(long)]
    show: Option<String>,
}

pub fn run(a: EnergiesArgs) -> Result<()> {
    let registry = Registry::builtin();
    if let Some(name) = a.show {
        let doc = spec::load_builtin(&name, &registry)?;
        let (_, text) = spec::builtin::builtin(&name).expect("loaded above");
        let _ = doc;
        print!("{text}");
        return Ok(());
    }
    print!("{}", listing(&registry)?);
    Ok(())
}

/// The whole listing (also used by the tests).
pub fn listing(registry: &Registry) -> Result<String> {
    let mut s = String::from("Built-in energy specs (bendfield run --energy NAME or FILE):\n");
    for (name, file, _) in spec::builtin::BUILTIN {
        let doc = spec::load_builtin(name, registry)?;
        s.push_str(&format!(
            "  {name:<10} {file}\n             {}\n",
            doc.description
        ));
    }
    s.push_str("\nStages, in pipeline order:\n");
    for st in STAGES {
        s.push_str(&format!(
            "  {}: {}\n    variables: {}\n",
            st.name,
            st.doc,
            st.variables.join(", ")
        ));
        if !st.constraints.is_empty() {
            s.push_str(&format!("    constraints: {}\n", st.constraints.join(", ")));
        }
        for solver in st.solvers {
            s.push_str(&format!("    solver {}: {}\n", solver.kind, solver.doc));
            for p in solver.settings {
                s.push_str(&format!(
                    "      {} ({}, default {}): {}\n",
                    p.name,
                    p.kind.describe(),
                    p.default,
                    p.doc
                ));
            }
        }
    }
    s.push_str("\nTerm kinds ([[stage.term]] kind = ..., weight = ..., params = { ... }):\n");
    for k in registry.kinds() {
        s.push_str(&format!(
            "  {} [{}] {}\n    {}\n    variables: {}\n",
            k.kind(),
            k.stages().join(", "),
            k.equation(),
            k.doc(),
            k.variables(&Default::default()).join(", ")
        ));
        for p in k.params() {
            s.push_str(&format!(
                "    param {} ({}, default {}): {}\n",
                p.name,
                p.kind.describe(),
                p.default,
                p.doc
            ));
        }
    }
    Ok(s)
}
