//! Every mask pixel gets a value (issue 16): stroke pixels that touch the rest of the mask
//! only diagonally (the Rust-generated cylinder at 96 px has two, at [80, 55] and [81, 56])
//! are filled like the other discontinuity pixels, not left NaN.

mod common;

use bendfield::pipeline::run::{self, Preset, RunInputs};
use bendfield::pipeline::RunRecord;
use bendfield::synth::{generate, SceneKind, SceneParams};

#[test]
fn no_mask_pixel_is_left_nan() {
    let scene = generate(&SceneParams::new(SceneKind::Cylinder, 96, 96)).unwrap();
    let out = common::tmp("nan", "run");
    let inputs = RunInputs::from_scene(&scene).unwrap();
    let params = bendfield::spec::default_params(Preset::Default);
    let record = run::run(&inputs, &params, &out, RunRecord::new("test")).unwrap();
    for (file, dim) in [
        ("u.npy", 2),
        ("v.npy", 2),
        ("normals.npy", 3),
        ("field3d.npy", 6),
    ] {
        let array = bendfield::io::npy::read_f32(&out.join(file)).unwrap();
        assert_eq!(array.shape, [96, 96, dim]);
        let data = array.data;
        let nan: Vec<usize> = (0..96 * 96)
            .filter(|&p| {
                scene.mask.inside[p] && data[p * dim..(p + 1) * dim].iter().any(|x| x.is_nan())
            })
            .collect();
        assert!(
            nan.is_empty(),
            "{file}: NaN at pixels {:?}",
            &nan[..nan.len().min(5)]
        );
    }
    assert!(record.warnings.iter().all(|w| !w.contains("have no value")));
    std::fs::remove_dir_all(&out).unwrap();
}
