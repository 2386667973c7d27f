//! Seeded mutation fuzzing of every input reader (issue 16): PNG sketches and masks, hints
//! JSON, theta .npy arrays and replay records. For each case: no panic, bounded time, and a
//! rejection is one line.
//!
//! CI runs `FUZZ_CASES` (default 2,000) cases per reader; the benchmark-style run is
//! `BENDFIELD_FUZZ_CASES=25000 cargo test --release --test input_fuzz -- --nocapture`
//! (100,000 cases in all), which prints the count and the slowest case per reader.

use bendfield::domain::Mask;
use bendfield::pipeline::inputs::{load_hints, load_mask, load_theta};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;
use std::time::{Duration, Instant};

const FUZZ_CASES: usize = 2_000;
/// No case may take longer (a reader that loops or reads without limit fails here).
const MAX_CASE: Duration = Duration::from_secs(5);

fn cases() -> usize {
    std::env::var("BENDFIELD_FUZZ_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(FUZZ_CASES)
}

mod common;
use common::Xorshift as Rng;

/// A mutation of `seed`: byte flips, insertions, deletions, truncation, splices of
/// `tokens`.
fn mutate(rng: &mut Rng, seed: &[u8], tokens: &[&[u8]]) -> Vec<u8> {
    let mut b = seed.to_vec();
    for _ in 0..1 + rng.below(6) {
        match rng.below(6) {
            0 if !b.is_empty() => {
                let i = rng.below(b.len());
                b[i] ^= 1 << rng.below(8);
            }
            1 if !b.is_empty() => {
                let i = rng.below(b.len());
                b[i] = rng.next() as u8;
            }
            2 => {
                let i = rng.below(b.len() + 1);
                b.insert(i, rng.next() as u8);
            }
            3 if !b.is_empty() => {
                let i = rng.below(b.len());
                let n = 1 + rng.below(16.min(b.len() - i));
                b.drain(i..i + n);
            }
            4 => {
                let n = rng.below(b.len() + 1);
                b.truncate(n);
            }
            _ if !tokens.is_empty() => {
                let t = tokens[rng.below(tokens.len())];
                let i = rng.below(b.len() + 1);
                b.splice(i..i, t.iter().copied());
            }
            _ => {}
        }
    }
    b
}

fn scratch(name: &str) -> common::TestDir {
    common::TestDir::empty("fuzz", name)
}

/// Runs `read` on `cases()` mutations of `seed` written to a file; checks no panic, bounded
/// time and one-line errors; returns (accepted, rejected).
fn fuzz<T>(
    name: &str,
    seed: &[u8],
    tokens: &[&[u8]],
    read: impl Fn(&Path) -> bendfield::Result<T>,
) -> (usize, usize) {
    let dir = scratch(name);
    let file = dir.join("case");
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15 ^ name.len() as u64);
    let (mut ok, mut refused, mut slowest) = (0, 0, Duration::ZERO);
    let n = cases();
    for case in 0..n {
        let bytes = if case == 0 {
            seed.to_vec()
        } else {
            mutate(&mut rng, seed, tokens)
        };
        std::fs::write(&file, &bytes).unwrap();
        let t = Instant::now();
        let result = catch_unwind(AssertUnwindSafe(|| read(&file)));
        let took = t.elapsed();
        slowest = slowest.max(took);
        assert!(took < MAX_CASE, "{name} case {case}: {took:?}");
        match result {
            Err(_) => panic!("{name} case {case} panicked on {} bytes", bytes.len()),
            Ok(Ok(_)) => ok += 1,
            Ok(Err(e)) => {
                let m = e.to_string();
                assert!(
                    !m.contains('\n') && !m.is_empty(),
                    "{name} case {case}: {m:?}"
                );
                refused += 1;
            }
        }
    }
    eprintln!("{name}: {n} cases, {ok} accepted, {refused} refused, slowest {slowest:?}");
    let _ = std::fs::remove_dir_all(&dir);
    assert!(ok >= 1, "{name}: the unmutated seed must be accepted");
    (ok, refused)
}

fn png_bytes(w: u32, h: u32, rgb: bool) -> Vec<u8> {
    let mut out = Vec::new();
    let enc = image::codecs::png::PngEncoder::new(&mut out);
    let (data, kind) = if rgb {
        let d: Vec<u8> = (0..w * h * 3).map(|i| (i * 37 % 256) as u8).collect();
        (d, image::ExtendedColorType::Rgb8)
    } else {
        let d: Vec<u8> = (0..w * h)
            .map(|i| if i % 5 < 3 { 255 } else { 0 })
            .collect();
        (d, image::ExtendedColorType::L8)
    };
    image::ImageEncoder::write_image(enc, &data, w, h, kind).unwrap();
    out
}

fn full_mask(w: usize, h: usize) -> Mask {
    Mask::new(w, h, vec![true; w * h])
}

#[test]
fn png_sketch_and_mask_readers() {
    let tokens: &[&[u8]] = &[b"IHDR", b"IDAT", b"IEND", &[0xff; 8], &[0; 8]];
    fuzz(
        "sketch_png",
        &png_bytes(12, 9, true),
        tokens,
        bendfield::io::png::read_rgb,
    );
    fuzz("mask_png", &png_bytes(12, 9, false), tokens, load_mask);
}

#[test]
fn hints_json_reader() {
    let seed = br#"{"hints": [{"pixel": [3, 4], "lean": [0.6, -0.8]}, {"pixel": [10, 1], "lean": [-1, 0]}]}"#;
    let tokens: &[&[u8]] = &[
        b"{",
        b"}",
        b"[",
        b"]",
        b",",
        b":",
        b"\"",
        b"1e400",
        b"-1",
        b"NaN",
        b"null",
        b"true",
        b"\"pixel\"",
        b"\"lean\"",
        b"[1,2,3]",
        b"0.5",
    ];
    let mask = full_mask(16, 8);
    fuzz("hints_json", seed, tokens, |p| load_hints(p, &mask));
}

fn npy_bytes(h: usize, w: usize) -> Vec<u8> {
    let header = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': ({h}, {w}), }}");
    let mut head = header.into_bytes();
    while (10 + head.len() + 1) % 64 != 0 {
        head.push(b' ');
    }
    head.push(b'\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&(head.len() as u16).to_le_bytes());
    out.extend_from_slice(&head);
    for i in 0..h * w {
        let v: f32 = if i % 3 == 0 { f32::NAN } else { 0.1 * i as f32 };
        out.extend_from_slice(&v.to_le_bytes());
    }
    out
}

#[test]
fn theta_npy_reader() {
    let tokens: &[&[u8]] = &[
        b"'descr'",
        b"'<f8'",
        b"'|u1'",
        b"True",
        b"(",
        b")",
        b",",
        b"999999999999",
        b"'shape'",
    ];
    let mask = full_mask(6, 5);
    fuzz("theta_npy", &npy_bytes(5, 6), tokens, |p| {
        load_theta(p, &mask)
    });
}

#[test]
fn replay_record_reader() {
    // A real record, from a run of a small Rust-generated scene.
    let dir = scratch("replay-seed");
    let scene = dir.join("scene");
    let out = dir.join("out");
    let run = |args: &[&str]| {
        let mut all = vec!["bendfield"];
        all.extend_from_slice(args);
        bendfield::cli::run_from(all, &bendfield::spec::Registry::builtin()).unwrap()
    };
    let s = |p: &Path| p.display().to_string();
    run(&[
        "synth",
        "--kind",
        "cylinder",
        "--size",
        "40x40",
        "--out",
        &s(&scene),
    ]);
    run(&[
        "run",
        "--sketch",
        &s(&scene.join("sketch.png")),
        "--mask",
        &s(&scene.join("mask.png")),
        "--out",
        &s(&out),
    ]);
    let seed = std::fs::read(out.join("run.json")).unwrap();
    let tokens: &[&[u8]] = &[
        b"\"replay\"",
        b"\"preset\"",
        b"\"sketch\"",
        b"null",
        b"[]",
        b"{}",
        b"\"clean\"",
        b"\"x\"",
        b"\"replay_sha256\"",
        b",",
    ];
    fuzz("replay_json", &seed, tokens, |p| {
        let text = bendfield::io::input::read_input_text(p)?;
        let record: serde_json::Value = serde_json::from_str(&text)
            .map_err(|e| bendfield::Error::bad_file(p, format!("malformed JSON ({e})")))?;
        bendfield::cli::replay::verify(p, &record)
    });
    let _ = std::fs::remove_dir_all(&dir);
}
