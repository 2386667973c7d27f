//! Energy specs: the built-in specs, validation before computation (every message located
//! by line and column), overrides, the registry, and the z_harmonic term.

use bendfield::pipeline::run::{Preset, Stage};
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
fn default_spec_settings_are_the_parameter_structs_defaults() {
    // The Default impls are the only place a default is written: the built-in spec's
    // solver tables and [strokes] resolve to exactly them.
    use bendfield::pipeline::bend2d::Bend2dParams;
    use bendfield::pipeline::bend3d::Bend3dParams;
    use bendfield::sketch::StrokeParams;
    use bendfield::solvers::greedy_miq::GreedyParams;
    let json = |v: &dyn erased::Ser| v.json();
    for preset in [Preset::Clean, Preset::Default, Preset::Sketchy] {
        let p = spec::default_params(preset);
        assert_eq!(
            json(&p.strokes),
            json(&StrokeParams::with_sigma_s(preset.sigma_s()))
        );
        assert_eq!(
            json(&p.cross_field.settings),
            json(&GreedyParams::default())
        );
        assert_eq!(
            json(&p.bend2d.as_ref().unwrap().settings),
            json(&Bend2dParams::default())
        );
        assert_eq!(
            json(&p.bend3d.as_ref().unwrap().settings),
            json(&Bend3dParams::default())
        );
        assert_eq!(
            json(&p.height.as_ref().unwrap().settings),
            json(&bendfield::height::HeightParams::default())
        );
        assert_eq!(
            json(&p.param.as_ref().unwrap().settings),
            json(&bendfield::param::ParamParams::default())
        );
        assert_eq!(p.last_stage(), Stage::Param);
    }
}

/// serde_json of anything Serialize, behind a trait object.
mod erased {
    pub trait Ser {
        fn json(&self) -> serde_json::Value;
    }
    impl<T: serde::Serialize> Ser for T {
        fn json(&self) -> serde_json::Value {
            serde_json::to_value(self).unwrap()
        }
    }
}

fn weights(model: &bendfield::term_kind::StageModel) -> Vec<(String, f64)> {
    model
        .terms
        .iter()
        .map(|t| (t.name.clone(), t.weight))
        .collect()
}

#[test]
fn builtin_specs_parse_and_differ_as_documented() {
    let r = reg();
    let h = spec::load_builtin("harmonic", &r).unwrap();
    let p = spec::run_params(&h, Preset::Clean, &r).unwrap();
    let w = |k: &str, m: &bendfield::term_kind::StageModel| m.find(k).map(|t| t.weight);
    let (b2, b3) = (
        &p.bend2d.as_ref().unwrap().model,
        &p.bend3d.as_ref().unwrap().model,
    );
    assert_eq!(w("bend2d", b2), Some(0.0));
    assert_eq!(w("cross_harmonic", b2), Some(1.0));
    assert_eq!(
        w("vector_strokes", b2),
        Some(0.1),
        "the clean preset's w_strokes"
    );
    assert_eq!(w("bend3d", b3), Some(0.0));
    assert_eq!(w("z_harmonic", b3), Some(1.0));
    // The paper as published: the default with the stroke analysis of Sec. 4 alone, and
    // Eq. 4 as the last field stage.
    let pa = spec::run_params(
        &spec::load_builtin("paper", &r).unwrap(),
        Preset::Default,
        &r,
    )
    .unwrap();
    let d = spec::default_params(Preset::Default);
    assert_eq!(pa.strokes.orientation_kappa, 0.0);
    assert!(d.strokes.orientation_kappa > 0.0);
    assert!(pa.refine3d.is_none() && pa.integrate.is_none());
    let (mut a, b) = (erased::Ser::json(&pa), erased::Ser::json(&d));
    a["strokes"]["orientation_kappa"] = b["strokes"]["orientation_kappa"].clone();
    assert_eq!(
        a, b,
        "paper.toml differs from bendfield.toml beyond orientation_kappa"
    );
    let q = spec::load_builtin("quadmesh", &r).unwrap();
    let p = spec::run_params(&q, Preset::Default, &r).unwrap();
    assert_eq!(w("beta", &p.cross_field.model), Some(0.1));
    assert_eq!(p.last_stage(), Stage::Param);
    // Every stage lists every term the paper's Algorithm uses, in the order of the file.
    let d = spec::default_params(Preset::Default);
    assert_eq!(
        weights(&d.cross_field.model),
        [
            ("cross_smooth", 1.0),
            ("angle_strokes", 1.0),
            ("beta", 1e-6)
        ]
        .map(|(a, b)| (a.to_string(), b))
    );
    assert_eq!(
        weights(&d.bend2d.as_ref().unwrap().model),
        [
            ("bend2d", 1.0),
            ("vector_strokes", 0.25),
            ("cross_harmonic", 0.1)
        ]
        .map(|(a, b)| (a.to_string(), b))
    );
    assert_eq!(
        weights(&d.bend3d.as_ref().unwrap().model),
        [("bend3d", 1.0), ("foreshortening", 4.0)].map(|(a, b)| (a.to_string(), b))
    );
    assert!(d
        .bend3d
        .as_ref()
        .unwrap()
        .model
        .has_constraint("orthogonality"));
}

#[test]
fn a_term_line_left_out_is_a_term_left_out() {
    // Commenting out E_h in bend2d removes the term from the stage's model.
    let text = DEFAULT.replace(
        "[[stage.term]]\nkind = \"cross_harmonic\"",
        "# [[stage.term]]\n# kind = \"cross_harmonic\"",
    );
    let text = text.replace("weight = 0.1\n", "# weight = 0.1\n");
    assert_ne!(text, DEFAULT);
    let doc = spec::parse(&text, "t.toml", &reg()).unwrap();
    let p = spec::run_params(&doc, Preset::Default, &reg()).unwrap();
    let names: Vec<String> = weights(&p.bend2d.unwrap().model)
        .into_iter()
        .map(|t| t.0)
        .collect();
    assert_eq!(names, ["bend2d", "vector_strokes"]);
}

#[test]
fn docs_spec_reference_holds_the_generated_reference() {
    let doc = include_str!("../docs/spec_reference.md");
    let generated = spec::markdown::markdown(&reg());
    let start = doc
        .find(spec::markdown::BEGIN)
        .expect("docs/spec_reference.md has the generated part");
    let end = doc[start..]
        .find(spec::markdown::END)
        .expect("its end marker")
        + start;
    let in_docs = &doc[start..end + spec::markdown::END.len()];
    assert_eq!(
        in_docs.trim(),
        generated.trim(),
        "docs/spec_reference.md differs from `bendfield energies --markdown`: regenerate it"
    );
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
    let m = err(&DEFAULT.replace("name = \"cross_field\"", "name = \"cross_field\"\nfoo = 1"));
    assert!(m.contains("t.toml line 14, column 1"), "{m}");
    assert!(
        m.contains("unknown key \"foo\" (known: \"name\", \"variables\""),
        "{m}"
    );
    let m = err(&DEFAULT.replace("weight = 1e-6", "weight = 1e-6\nparms = {}"));
    assert!(
        m.contains("unknown key \"parms\" (did you mean \"params\"?") && m.contains("line "),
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
    // A constraint kind is not a term, a term kind is not a constraint.
    let m = err(&DEFAULT.replace("kind = \"foreshortening\"", "kind = \"orthogonality\""));
    assert!(
        m.contains("is a constraint kind") && m.contains("constraints = ["),
        "{m}"
    );
    let m = err(&DEFAULT.replace(
        "constraints = [\"orthogonality\"]",
        "constraints = [\"bend3d\"]",
    ));
    assert!(
        m.contains("is a term kind") && m.contains("line 51, column 16"),
        "{m}"
    );
    // Misspelt kinds get the nearest names.
    let m = err(&DEFAULT.replace("kind = \"beta\"", "kind = \"betta\""));
    assert!(m.contains("did you mean \"beta\""), "{m}");
}

#[test]
fn duplicated_term_names_are_rejected_and_names_tell_terms_apart() {
    let two = DEFAULT.replace(
        "kind = \"foreshortening\"",
        "kind = \"foreshortening\"\nweight = 1.0\n\n[[stage.term]]\nkind = \"foreshortening\"",
    );
    let m = err(&two);
    assert!(m.contains("two terms are named \"foreshortening\""), "{m}");
    let named = two.replacen(
        "[[stage.term]]\nkind = \"foreshortening\"\nweight = 1.0",
        "[[stage.term]]\nname = \"tilt\"\nkind = \"foreshortening\"\nweight = 1.0",
        1,
    );
    let doc = spec::parse(&named, "t.toml", &reg()).unwrap();
    let p = spec::run_params(&doc, Preset::Default, &reg()).unwrap();
    let names: Vec<String> = weights(&p.bend3d.unwrap().model)
        .into_iter()
        .map(|t| t.0)
        .collect();
    assert_eq!(names, ["bend3d", "tilt", "foreshortening"]);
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
    // A term on a stage that lacks its variables: beta on a cross field without beta.
    let m = err(&DEFAULT.replace(
        "variables = [\"alpha\", \"beta\"]",
        "variables = [\"alpha\"]",
    ));
    assert!(
        m.contains("term cross_smooth reads variable \"beta\""),
        "{m}"
    );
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
    assert_eq!(p.last_stage(), Stage::CrossField);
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
            "cross_field.beta.weight=1e-3".into(),
            "bend2d.solver.kind=alternating".into(),
        ],
        &r,
    )
    .unwrap();
    let p = spec::run_params(&doc, Preset::Default, &r).unwrap();
    let (b2, b3) = (p.bend2d.unwrap(), p.bend3d.unwrap());
    assert_eq!(b2.model.find("vector_strokes").unwrap().weight, 0.5);
    assert_eq!(b3.settings.max_outer, 7);
    assert_eq!(b3.model.find("z_harmonic").unwrap().weight, 0.3);
    assert_eq!(p.cross_field.model.find("beta").unwrap().weight, 1e-3);
    assert_eq!(
        b2.settings.solver,
        bendfield::pipeline::bend2d::Bend2dSolver::Alternating
    );
    for (bad, what) in [
        ("bend2d.vector_strokes.weight=-1", "negative"),
        ("bend2d.nothing.weight=1", "unknown key"),
        ("bend9.solver.kind=x", "unknown key"),
        ("bend2d.solver.iterations=nan", "whole number"),
        ("bend2d.solver.kind=x", "unknown solver"),
    ] {
        let m = spec::with_overrides(spec::default_spec(), &[bad.into()], &r)
            .unwrap_err()
            .to_string();
        assert!(
            m.contains(&format!("--set {bad}")) && m.contains(what),
            "{m}"
        );
    }
    // Keys that do not exist are answered with the nearest existing ones.
    for (bad, near) in [
        (
            "bend2d.cross_harmonic.wieght=1",
            "bend2d.cross_harmonic.weight",
        ),
        ("bend3d.solver.max_outr=3", "bend3d.solver.max_outer"),
        ("strokes.sigma_z=3", "strokes.sigma_s"),
        ("bend2d.eps_h=0.1", "bend2d.cross_harmonic.weight"),
    ] {
        let m = spec::with_overrides(spec::default_spec(), &[bad.into()], &r)
            .unwrap_err()
            .to_string();
        assert!(m.contains("unknown key") && m.contains(near), "{bad}: {m}");
    }
    assert!(spec::overrides::keys(&spec::default_spec(), &r)
        .contains(&"bend3d.foreshortening.weight".to_string()));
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
    assert_eq!(
        p.bend3d.unwrap().settings.branch_newton,
        BranchNewtonMode::Off
    );
    let m = err(&DEFAULT.replace(
        "branch_newton = \"after_relaxation\"",
        "branch_newton = \"sometimes\"",
    ));
    assert!(
        m.contains("t.toml line 52") && m.contains("branch_newton"),
        "{m}"
    );
}

#[test]
fn every_setting_is_documented_and_every_documented_key_exists() {
    use bendfield::spec::stages::{STAGES, STROKES};
    for (what, info) in
        std::iter::once(("[strokes]", &STROKES)).chain(STAGES.iter().map(|s| (s.name, &s.settings)))
    {
        let mut keys: Vec<String> = (info.defaults)().keys().cloned().collect();
        let mut docs: Vec<String> = info.docs.iter().map(|d| d.0.to_string()).collect();
        keys.sort();
        docs.sort();
        assert_eq!(keys, docs, "{what}: settings and their docs differ");
    }
}

/// Weights and number settings far outside what the solvers can resolve (subnormal ones
/// once hung the convergence plot) are refused before computing, naming the value.
#[test]
fn extreme_weights_and_settings_are_refused() {
    for (from, to) in [
        ("weight = 0.1\n", "weight = 1e-310\n"),
        ("weight = 0.1\n", "weight = 1e13\n"),
        ("plateau = 1e-3", "plateau = 1e-200"),
    ] {
        assert!(DEFAULT.contains(from), "{from}");
        let text = DEFAULT.replacen(from, to, 1);
        let err = spec::parse(&text, "t.toml", &reg())
            .and_then(|doc| spec::run_params(&doc, Preset::Default, &reg()))
            .unwrap_err()
            .to_string();
        assert!(err.contains("is outside"), "{to}: {err}");
        assert!(err.starts_with("t.toml line"), "{err}");
    }
    // Zero switches a term off and stays allowed.
    let text = DEFAULT.replacen("weight = 0.1\n", "weight = 0\n", 1);
    spec::parse(&text, "t.toml", &reg()).unwrap();
}
