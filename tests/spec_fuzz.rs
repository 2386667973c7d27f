//! 10,000 random and mutated spec files: none may panic, and every rejection must say
//! where (line and column) the problem is. A seeded generator, so failures reproduce.

use bendfield::pipeline::run::Preset;
use bendfield::spec::{self, Registry};
use std::panic::{catch_unwind, AssertUnwindSafe};

mod common;
use common::Xorshift as Rng;

const TOKENS: &[&str] = &[
    "=",
    "[",
    "]",
    "[[",
    "]]",
    "\"",
    "{",
    "}",
    ",",
    ".",
    "\n",
    "#",
    " ",
    "nan",
    "inf",
    "-inf",
    "-1",
    "0",
    "1e308",
    "1e-400",
    "3.5",
    "true",
    "\"preset\"",
    "[[stage]]\n",
    "[[stage.term]]\n",
    "kind = ",
    "weight = ",
    "params = { }",
    "variables = [",
    "solver = {",
    "name = ",
    "é",
    "\t",
    "cross_field",
    "bend2d",
    "bend3d",
    "z_harmonic",
    "beta",
    "u",
    "v",
    "z",
    "alpha",
    "gauss_newton",
    "augmented_lagrangian",
    "greedy_miq",
    "max_outer",
    "iterations",
    "unit_2d",
    "linear",
    "\"cholesky\"",
    "\"amg\"",
    "constraints = [\"orthogonality\"]",
    "[strokes]\n",
    "sigma_s = 3\n",
    "'''",
    "\"\"\"",
    "0x1F",
    "1979-05-27",
    "[1, 2]",
    "{ a = 1 }",
];

const WORDS: &[&str] = &[
    "cross_field",
    "bend2d",
    "bend3d",
    "lift",
    "cross_smooth",
    "angle_strokes",
    "beta",
    "bend2d",
    "vector_strokes",
    "cross_harmonic",
    "foreshortening",
    "z_harmonic",
    "unknown_kind",
    "u",
    "v",
    "z",
    "alpha",
    "w",
    "gauss_newton",
    "alternating",
    "frozen_directions",
    "augmented_lagrangian",
    "greedy_miq",
    "newton",
    "preset",
    "orthogonality",
    "name",
    "expr",
    "harmonic",
];

fn mutate(rng: &mut Rng, text: &str) -> String {
    let mut chars: Vec<char> = text.chars().collect();
    for _ in 0..1 + rng.below(4) {
        let n = chars.len().max(1);
        match rng.below(7) {
            0 => {
                let a = rng.below(n);
                let b = (a + 1 + rng.below(20)).min(chars.len());
                if a < b {
                    chars.drain(a..b);
                }
            }
            1 | 2 => {
                let at = rng.below(chars.len() + 1);
                let tok: Vec<char> = rng.pick(TOKENS).chars().collect();
                chars.splice(at..at, tok);
            }
            3 => {
                // Replace a quoted word by another known word.
                let s: String = chars.iter().collect();
                let quotes: Vec<usize> = s.match_indices('"').map(|(i, _)| i).collect();
                if quotes.len() >= 2 {
                    let k = rng.below(quotes.len() - 1);
                    let (a, b) = (quotes[k], quotes[k + 1]);
                    let s = format!("{}\"{}\"{}", &s[..a], rng.pick(WORDS), &s[b + 1..]);
                    chars = s.chars().collect();
                }
            }
            4 => {
                // Replace a number by a strange one.
                let s: String = chars.iter().collect();
                let digits: Vec<usize> = s
                    .char_indices()
                    .filter(|(_, c)| c.is_ascii_digit())
                    .map(|(i, _)| i)
                    .collect();
                if !digits.is_empty() {
                    let i = *rng.pick(&digits);
                    let strange = *rng.pick(&["-0.5", "nan", "inf", "-inf", "1e999", "\"x\"", "7"]);
                    let s = format!("{}{}{}", &s[..i], strange, &s[i + 1..]);
                    chars = s.chars().collect();
                }
            }
            5 => {
                // Swap or duplicate lines.
                let s: String = chars.iter().collect();
                let mut lines: Vec<&str> = s.lines().collect();
                if lines.len() > 2 {
                    let (a, b) = (rng.below(lines.len()), rng.below(lines.len()));
                    if rng.below(2) == 0 {
                        lines.swap(a, b);
                    } else {
                        let l = lines[a];
                        lines.insert(b, l);
                    }
                }
                chars = lines.join("\n").chars().collect();
            }
            _ => {
                // Random printable garbage.
                let at = rng.below(chars.len() + 1);
                let garbage: Vec<char> = (0..1 + rng.below(8))
                    .map(|_| char::from(32 + rng.below(95) as u8))
                    .collect();
                chars.splice(at..at, garbage);
            }
        }
    }
    chars.into_iter().collect()
}

/// A spec assembled from random pieces (valid and invalid).
fn random_spec(rng: &mut Rng) -> String {
    let stages = ["harmonic", "bend2d", "bend3d", "bogus"];
    let vars = ["alpha", "beta", "u", "v", "z", "w"];
    let solvers = [
        "greedy_miq",
        "gauss_newton",
        "alternating",
        "augmented_lagrangian",
        "x",
    ];
    let kinds = WORDS;
    let weights = [
        "1.0",
        "0",
        "0.25",
        "-1",
        "nan",
        "inf",
        "\"preset\"",
        "\"w\"",
        "2",
        "1e-6",
    ];
    let mut s = String::new();
    if rng.below(2) == 0 {
        s.push_str("name = \"random\"\n");
    }
    if rng.below(3) == 0 {
        s.push_str(&format!(
            "[strokes]\n{} = {}\n",
            rng.pick(&["sigma_s", "sigma_r", "bad"]),
            rng.pick(&weights)
        ));
    }
    for _ in 0..rng.below(4) {
        s.push_str(&format!("\n[[stage]]\nname = \"{}\"\n", rng.pick(&stages)));
        let nv = rng.below(3);
        let v: Vec<String> = (0..nv)
            .map(|_| format!("\"{}\"", rng.pick(&vars)))
            .collect();
        s.push_str(&format!("variables = [{}]\n", v.join(", ")));
        if rng.below(6) > 0 {
            s.push_str(&format!(
                "solver = {{ kind = \"{}\"{} }}\n",
                rng.pick(&solvers),
                rng.pick(&[
                    "",
                    ", iterations = 3",
                    ", max_outer = 2.5",
                    ", linear = \"amg\"",
                    ", foo = 1"
                ])
            ));
        }
        for _ in 0..rng.below(4) {
            s.push_str(&format!(
                "[[stage.term]]\nkind = \"{}\"\nweight = {}\n",
                rng.pick(kinds),
                rng.pick(&weights)
            ));
            if rng.below(4) == 0 {
                s.push_str("params = { block = \"z\" }\n");
            }
        }
    }
    s
}

fn located(msg: &str) -> bool {
    let Some(k) = msg.find(" line ") else {
        return false;
    };
    let rest = &msg[k + 6..];
    let digits: String = rest.chars().take_while(|c| c.is_ascii_digit()).collect();
    !digits.is_empty() && rest[digits.len()..].starts_with(", column ")
}

#[test]
fn ten_thousand_random_and_mutated_specs() {
    let registry = Registry::builtin();
    let seeds: Vec<String> = spec::builtin::BUILTIN
        .iter()
        .map(|(_, _, t)| t.to_string())
        .collect();
    let mut rng = Rng(0x5eed_b0d5_f1e1_d5u64);
    let (mut accepted, mut rejected) = (0usize, 0usize);
    const N: usize = 10_000;
    for case in 0..N {
        let text = if case % 4 == 3 {
            random_spec(&mut rng)
        } else {
            let seed = rng.pick(&seeds).clone();
            mutate(&mut rng, &seed)
        };
        let outcome = catch_unwind(AssertUnwindSafe(|| {
            let doc = spec::parse(&text, "fuzz.toml", &registry)?;
            let params = spec::run_params(&doc, Preset::Default, &registry)?;
            // An accepted spec must survive the trip through run.json.
            let back = spec::parse(&spec::resolved(&doc, &params).to_toml(), "back", &registry)
                .expect("a resolved spec reads back");
            spec::run_params(&back, Preset::Default, &registry)?;
            Ok::<(), bendfield::Error>(())
        }));
        match outcome {
            Err(_) => panic!("case {case} panicked on:\n{text}"),
            Ok(Ok(())) => accepted += 1,
            Ok(Err(e)) => {
                let msg = e.to_string();
                assert!(
                    located(&msg) && msg.starts_with("fuzz.toml line "),
                    "case {case}: rejection without line and column: {msg}\n---\n{text}"
                );
                assert!(
                    !msg.contains('\n'),
                    "case {case}: multi-line message {msg:?}"
                );
                rejected += 1;
            }
        }
    }
    eprintln!("spec fuzz: {N} cases, {accepted} accepted, {rejected} rejected (all located)");
    assert_eq!(accepted + rejected, N);
    assert!(accepted > 100 && rejected > 5000, "{accepted} / {rejected}");
}

#[test]
fn random_overrides_never_panic_and_name_their_set() {
    let registry = Registry::builtin();
    let mut rng = Rng(0xabcdef12345);
    let keys = [
        "bend2d",
        "bend3d",
        "cross_field",
        "strokes",
        "sigma_s",
        "foreshortening",
        "x",
        "solver",
        "weight",
        "kind",
        "beta",
        "z_harmonic",
        "max_outer",
        "",
    ];
    let values = [
        "1",
        "-1",
        "nan",
        "x",
        "true",
        "\"amg\"",
        "[1]",
        "",
        "1e400",
        "=",
        "gauss_newton",
    ];
    for case in 0..2_000 {
        let parts: Vec<&str> = (0..1 + rng.below(4)).map(|_| *rng.pick(&keys)).collect();
        let set = format!("{}={}", parts.join("."), rng.pick(&values));
        let r = catch_unwind(AssertUnwindSafe(|| {
            spec::with_overrides(spec::default_spec(), std::slice::from_ref(&set), &registry)
                .and_then(|d| spec::run_params(&d, Preset::Default, &registry))
        }));
        match r {
            Err(_) => panic!("case {case}: --set {set} panicked"),
            Ok(Err(e)) => {
                let m = e.to_string();
                assert!(m.contains("--set") || located(&m), "case {case}: {m}");
            }
            Ok(Ok(_)) => {}
        }
    }
}
