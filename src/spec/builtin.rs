//! The built-in specs of `energies/`, embedded so `bendfield run` works from any folder.

/// (name, file name, TOML text), the default first.
pub const BUILTIN: &[(&str, &str, &str)] = &[
    (
        "bendfield",
        "energies/bendfield.toml",
        include_str!("../../energies/bendfield.toml"),
    ),
    (
        "paper",
        "energies/paper.toml",
        include_str!("../../energies/paper.toml"),
    ),
    (
        "harmonic",
        "energies/harmonic.toml",
        include_str!("../../energies/harmonic.toml"),
    ),
    (
        "refine3d",
        "energies/refine3d.toml",
        include_str!("../../energies/refine3d.toml"),
    ),
    (
        "integrable",
        "energies/integrable.toml",
        include_str!("../../energies/integrable.toml"),
    ),
    (
        "quadmesh",
        "energies/quadmesh.toml",
        include_str!("../../energies/quadmesh.toml"),
    ),
];

/// The text of a built-in spec by name (`bendfield`, `paper`, `harmonic`, `refine3d`, `integrable`, `quadmesh`) or file name.
pub fn builtin(name: &str) -> Option<(&'static str, &'static str)> {
    BUILTIN
        .iter()
        .find(|(n, f, _)| *n == name || *f == name || f.ends_with(&format!("/{name}")))
        .map(|(_, f, t)| (*f, *t))
}
