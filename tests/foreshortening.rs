//! Strongly foreshortened views (issue 13): a cylinder and an arch pitched 30 and 60 deg
//! toward the viewer, run with the default spec (`--preset clean`, the scene's hints) and
//! scored against their exact normals and directions. The directions hold at every pitch;
//! the normals' error grows with the pitch (the minimal-foreshortening term of Eq. 4 pulls
//! the normals toward the viewer: docs/refine3d.md, "Foreshortened views"). The bounds are
//! the errors measured at 200 px when this test was written plus about a fifth, so a change
//! that worsens these views fails here, and one that improves them should lower the bounds.

mod common;
use common::{bin, ok};

/// (kind, pitch deg, normals mean bound, directions mean bound), degrees.
const VIEWS: [(&str, i32, f64, f64); 4] = [
    // measured 2026-12-18: normals 7.10, directions 2.89
    ("cylinder", 30, 8.5, 3.5),
    // 16.53, 3.13
    ("cylinder", 60, 20.0, 3.8),
    // 5.89, 2.37
    ("arch", 30, 7.0, 2.9),
    // 25.05, 5.15 (the arch's far end is nearly edge-on at 60 deg)
    ("arch", 60, 30.0, 6.2),
];

fn scored(kind: &str, pitch: i32) -> serde_json::Value {
    let d = common::tmp("foreshortening", &format!("{kind}-{pitch}"));
    let scene = d.join("scene");
    ok(bin()
        .args([
            "--quiet", "synth", "--kind", kind, "--size", "200x200", "--pitch",
        ])
        .arg(pitch.to_string())
        .arg("--out")
        .arg(&scene)
        .output()
        .unwrap());
    let out = d.join("run");
    let hints = scene.join("hints.json");
    common::run_scene(
        &scene,
        &out,
        &["--preset", "clean", "--hints", hints.to_str().unwrap()],
    );
    let score = bin()
        .args(["score", "--json"])
        .arg(&scene)
        .arg(&out)
        .output()
        .unwrap();
    assert!(score.status.success());
    serde_json::from_slice(&score.stdout).unwrap()
}

#[test]
fn foreshortened_views_keep_their_directions_and_bounded_normals() {
    let mut normals = Vec::new();
    for (kind, pitch, normals_bound, directions_bound) in VIEWS {
        let s = scored(kind, pitch);
        let n = s["normals"]["mean_deg"].as_f64().unwrap();
        let d = s["directions"]["mean_deg"].as_f64().unwrap();
        eprintln!("{kind} pitch {pitch}: normals {n:.2}, directions {d:.2} deg");
        assert!(d < directions_bound, "{kind} {pitch}: directions {d:.2}");
        assert!(
            n < normals_bound,
            "{kind} {pitch}: normals {n:.2} >= {normals_bound}"
        );
        normals.push(n);
    }
    // The gap the issue names: the steeper view is the worse one, for both shapes.
    assert!(
        normals[1] > normals[0] && normals[3] > normals[2],
        "{normals:?}"
    );
}
