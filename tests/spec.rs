//! Energy specs: the built-in specs, validation before computation (every message located
//! by line and column), overrides, the registry, and the z_harmonic term.

use bendfield::pipeline::run::{Preset, RunParams, Stage};
use bendfield::spec::{self, Registry};

fn reg() -> Registry {
    Registry::builtin()
}

fn err(text: &str) -> String {
    match spec::parse(text, "t.toml", &reg()) {
        Ok(_) => panic!("accepted:\n{text}"),
        Err(e) => e.to_string(),
    }
}

const DEFAULT: &str = include_str!("../energies/bendfield.toml");

#[test]
fn default_spec_gives_the_current_default_parameters() {
    for preset in [Preset::Clean, Preset::Default, Preset::Sketchy] {
        let doc = spec::load_builtin("bendfield", &reg()).unwrap();
        let p = spec::run_params(&doc, preset, &reg()).unwrap();
        let old = RunParams::from_preset(preset);
        assert_eq!(
            serde_json::to_value(&p).unwrap(),
            serde_json::to_value(&old).unwrap(),
            "{preset:?}"
        );
    }
}

#[test]
fn builtin_specs_parse_and_differ_as_documented() {
    let r = reg();
    let h = spec::load_builtin("harmonic", &r).unwrap();
    let p = spec::run_params(&h, Preset::Clean, &r).unwrap();
    assert_eq!(p.bend2d.w_bend, 0.0);
    assert_eq!(p.bend2d.eps_h, 1.0);
    assert_eq!(p.bend2d.w_strokes, 0.1);
    assert_eq!(p.bend3d.w_bend, 0.0);
    assert_eq!(p.bend3d.extra.len(), 1);
    assert_eq!(p.bend3d.extra[0].kind.kind(), "z_harmonic");
    let q = spec::load_builtin("quadmesh", &r).unwrap();
    let p = spec::run_params(&q, Preset::Default, &r).unwrap();
    assert_eq!(p.harmonic.w_beta, 0.1);
    assert_eq!(p.stop_after, Stage::Bend3d);
}

#[test]
fn to_toml_round_trips() {
    let r = reg();
    for (name, _, _) in spec::builtin::BUILTIN {
        let doc = spec::load_builtin(name, &r).unwrap();
        let again = spec::parse(&doc.to_toml(), "again", &r).unwrap();
        assert_eq!(again.to_toml(), doc.to_toml());
        let (a, b) = (
            spec::run_params(&doc, Preset::Default, &r).unwrap(),
            spec::run_params(&again, Preset::Default, &r).unwrap(),
        );
        assert_eq!(
            serde_json::to_value(&a).unwrap(),
            serde_json::to_value(&b).unwrap()
        );
    }
}

#[test]
fn unknown_keys_are_rejected_with_line_and_column() {
    let m = err(&DEFAULT.replace("name = \"harmonic\"", "name = \"harmonic\"\nfoo = 1"));
    assert!(m.contains("t.toml line 14, column 1"), "{m}");
    assert!(m.contains("unknown field `foo`"), "{m}");
    let m = err(&DEFAULT.replace("weight = 1e-6", "weight = 1e-6\nparms = {}"));
    assert!(
        m.contains("unknown field `parms`") && m.contains("line "),
        "{m}"
    );
    let m = err(&DEFAULT.replace("iterations = 10", "iteratons = 10"));
    assert!(m.contains("unknown key \"iteratons\""), "{m}");
    assert!(m.contains("column"), "{m}");
    let m = err(&DEFAULT.replace("[strokes]", "[strokes]\nsigma = 3"));
    assert!(
        m.contains("t.toml line 10, column 1: [strokes]: unknown key \"sigma\""),
        "{m}"
    );
}

#[test]
fn unknown_term_kinds_are_rejected() {
    let m = err(&DEFAULT.replace("kind = \"beta\"", "kind = \"betta\""));
    assert!(m.contains("unknown term kind \"betta\""), "{m}");
    assert!(m.contains("t.toml line 26, column 8"), "{m}");
    let m = err(&DEFAULT.replace("kind = \"beta\"", "kind = \"bend3d\""));
    assert!(m.contains("belongs to stage"), "{m}");
}

#[test]
fn bad_weights_are_rejected() {
    for (w, what) in [
        ("-0.1", "negative"),
        ("nan", "not finite"),
        ("inf", "not finite"),
        ("-inf", "not finite"),
        ("\"heavy\"", "a weight is a number"),
        ("[1.0]", "expected a number"),
    ] {
        let m = err(&DEFAULT.replace("weight = 0.1\n", &format!("weight = {w}\n")));
        assert!(m.contains(what), "{w}: {m}");
        assert!(m.contains("t.toml line 45, column 10"), "{w}: {m}");
    }
    let m = err(&DEFAULT.replace("weight = 4.0", "weight = \"preset\""));
    assert!(m.contains("only for bend2d's vector_strokes"), "{m}");
}

#[test]
fn variables_a_stage_does_not_have_are_rejected() {
    let m = err(&DEFAULT.replace("variables = [\"z\"]", "variables = [\"z\", \"w\"]"));
    assert!(m.contains("stage bend3d has no variable \"w\""), "{m}");
    assert!(m.contains("line 50, column 19"), "{m}");
    let m = err(&DEFAULT.replace("variables = [\"u\", \"v\"]", "variables = [\"u\"]"));
    assert!(m.contains("reads variable \"v\""), "{m}");
    assert!(m.contains("line 36, column 8"), "{m}");
}

#[test]
fn stages_out_of_order_and_solvers_are_checked() {
    let m = err("[[stage]]\nname = \"bend2d\"\nvariables = [\"u\", \"v\"]\nsolver = { kind = \"gauss_newton\" }\n");
    assert!(m.contains("line 2, column 8") && m.contains("order"), "{m}");
    let m = err(&DEFAULT.replace("kind = \"gauss_newton\"", "kind = \"newton\""));
    assert!(m.contains("unknown solver \"newton\""), "{m}");
    let m = err(&DEFAULT.replace("max_outer = 20", "max_outer = 2.5"));
    assert!(m.contains("whole number"), "{m}");
    let m = err("");
    assert!(m.contains("line 1, column 1") && m.contains("stage"), "{m}");
    let m = err(&DEFAULT.replace("name = \"bend2d\"", "name = \"bend2\""));
    assert!(m.contains("unknown stage"), "{m}");
}

#[test]
fn a_prefix_of_the_pipeline_stops_early() {
    let cut = DEFAULT.split("# (2ii)").next().unwrap();
    let doc = spec::parse(cut, "t.toml", &reg()).unwrap();
    let p = spec::run_params(&doc, Preset::Default, &reg()).unwrap();
    assert_eq!(p.stop_after, Stage::Harmonic);
}

#[test]
fn overrides_set_weights_settings_and_add_terms() {
    let r = reg();
    let doc = spec::default_spec();
    let doc = spec::with_overrides(
        doc,
        &[
            "bend2d.vector_strokes.weight=0.5".into(),
            "bend3d.solver.max_outer=7".into(),
            "bend3d.z_harmonic.weight=0.3".into(),
            "harmonic.beta.weight=1e-3".into(),
            "bend2d.solver.kind=alternating".into(),
        ],
        &r,
    )
    .unwrap();
    let p = spec::run_params(&doc, Preset::Default, &r).unwrap();
    assert_eq!(p.bend2d.w_strokes, 0.5);
    assert_eq!(p.bend3d.max_outer, 7);
    assert_eq!(p.bend3d.extra[0].weight, 0.3);
    assert_eq!(p.harmonic.w_beta, 1e-3);
    assert!(serde_json::to_string(&p.bend2d)
        .unwrap()
        .contains("alternating"));
    for (bad, what) in [
        ("bend2d.vector_strokes.weight=-1", "negative"),
        ("bend2d.nothing.weight=1", "unknown term kind"),
        ("bend9.solver.kind=x", "no stage"),
        ("bend2d.solver.iterations=nan", "whole number"),
    ] {
        let m = spec::with_overrides(spec::default_spec(), &[bad.into()], &r)
            .unwrap_err()
            .to_string();
        assert!(
            m.contains(&format!("--set {bad}")) && m.contains(what),
            "{m}"
        );
    }
    assert!(spec::overrides::is_spec_key("a.b.c=1"));
    assert!(!spec::overrides::is_spec_key("harmonic.w_beta=1"));
}

#[test]
fn z_harmonic_jacobian_matches_autodiff_and_vanishes_on_constants() {
    use bendfield::domain::{Lattice, Mask, PixelGraph};
    use bendfield::term::{check_jacobian, Residual};
    use bendfield::variables::Variables;
    let mask = Mask::new(6, 5, vec![true; 30]);
    let graph = PixelGraph::build(&mask, None, Lattice::default());
    let mut vars = Variables::new(graph.n_nodes());
    let z = vars.add_block("z", 2);
    let t = bendfield::terms::ZHarmonic::new(&graph, z);
    let x: Vec<f64> = (0..vars.len()).map(|k| (k as f64 * 0.37).sin()).collect();
    assert!(check_jacobian(&t, &t, &x) < 1e-12);
    // Identity transitions: a constant field has zero energy.
    let c: Vec<f64> = (0..vars.len())
        .map(|k| if k % 2 == 0 { 0.3 } else { -0.2 })
        .collect();
    let mut vs = [0u32; 2];
    let mut r = [0.0];
    for e in 0..t.n_elements() {
        Residual::variables(&t, e, &mut vs);
        t.eval(e, &[c[vs[0] as usize], c[vs[1] as usize]], &mut r);
        assert!(r[0].abs() < 1e-15);
    }
}

#[test]
fn bend3d_branch_newton_mode_is_read_and_checked() {
    use bendfield::pipeline::bend3d::BranchNewtonMode;
    let off = DEFAULT.replace(
        "branch_newton = \"after_relaxation\"",
        "branch_newton = \"off\"",
    );
    assert_ne!(off, DEFAULT, "the default spec names the mode");
    let doc = spec::parse(&off, "t.toml", &reg()).unwrap();
    let p = spec::run_params(&doc, Preset::Default, &reg()).unwrap();
    assert_eq!(p.bend3d.branch_newton, BranchNewtonMode::Off);
    let m = err(&DEFAULT.replace(
        "branch_newton = \"after_relaxation\"",
        "branch_newton = \"sometimes\"",
    ));
    assert!(
        m.contains("t.toml line 52") && m.contains("branch_newton"),
        "{m}"
    );
}
