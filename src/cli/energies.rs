//! `bendfield energies`: the built-in energy specs, the stages with their variables,
//! solvers and settings, and every term and constraint kind.

use crate::spec::{self, Registry};
use crate::Result;
use clap::Args;

#[derive(Args, Debug)]
pub struct EnergiesArgs {
    /// Print the TOML text of this built-in spec (bendfield, paper, harmonic, quadmesh,
    /// refine3d, integrable) instead.
    #[arg(long)]
    show: Option<String>,
    /// Print the reference as Markdown (the generated part of docs/spec_reference.md).
    #[arg(long, conflicts_with = "show")]
    markdown: bool,
}

pub fn run(a: EnergiesArgs, registry: &Registry) -> Result<()> {
    if let Some(name) = a.show {
        spec::load_builtin(&name, registry)?;
        let (_, text) = spec::builtin::builtin(&name).expect("loaded above");
        print!("{text}");
        return Ok(());
    }
    if a.markdown {
        print!("{}", spec::markdown::markdown(registry));
        return Ok(());
    }
    print!("{}", listing(registry)?);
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
    s.push('\n');
    s.push_str(&spec::markdown::text(registry));
    Ok(s)
}
