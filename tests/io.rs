//! File formats: PNG in every common layout, .npy round trips, atomic writes.

mod common;

use bendfield::io::{npy, png, write_atomic};
use image::{ImageBuffer, Luma, LumaA, Rgb, Rgba};

fn tmp(name: &str) -> common::TestDir {
    common::TestDir::empty("io", name)
}

#[test]
fn png_gray_rgb_rgba_8_and_16_bit_read_alike() {
    let d = tmp("png");
    let (w, h) = (5u32, 3u32);
    let level = |x: u32, y: u32| (x * 40 + y * 20) as u8;
    ImageBuffer::from_fn(w, h, |x, y| Luma([level(x, y)]))
        .save(d.join("l8.png"))
        .unwrap();
    ImageBuffer::from_fn(w, h, |x, y| Luma([level(x, y) as u16 * 257]))
        .save(d.join("l16.png"))
        .unwrap();
    ImageBuffer::from_fn(w, h, |x, y| Rgb([level(x, y); 3]))
        .save(d.join("rgb8.png"))
        .unwrap();
    ImageBuffer::from_fn(w, h, |x, y| Rgb([level(x, y) as u16 * 257; 3]))
        .save(d.join("rgb16.png"))
        .unwrap();
    ImageBuffer::from_fn(w, h, |x, y| {
        Rgba([level(x, y), level(x, y), level(x, y), 255])
    })
    .save(d.join("rgba8.png"))
    .unwrap();
    ImageBuffer::from_fn(w, h, |x, y| LumaA([level(x, y), 255]))
        .save(d.join("la8.png"))
        .unwrap();
    let reference = png::read_gray(&d.join("l8.png")).unwrap();
    for f in ["l16.png", "rgb8.png", "rgb16.png", "rgba8.png", "la8.png"] {
        let g = png::read_gray(&d.join(f)).unwrap();
        assert_eq!((g.width, g.height), (5, 3), "{f}");
        for (a, b) in g.data.iter().zip(&reference.data) {
            assert!((a - b).abs() < 1e-4, "{f}: {a} vs {b}");
        }
    }
    // Transparent pixels are paper: white.
    ImageBuffer::from_fn(w, h, |_, _| Rgba([0u8, 0, 0, 0]))
        .save(d.join("clear.png"))
        .unwrap();
    assert!(png::read_gray(&d.join("clear.png"))
        .unwrap()
        .data
        .iter()
        .all(|&v| (v - 1.0).abs() < 1e-6));
}

#[test]
fn npy_round_trip_keeps_nan_and_shape() {
    let d = tmp("npy");
    let data = vec![1.5f32, f32::NAN, -2.0, 0.0, 3.25, f32::NAN];
    npy::write_f32(&d.join("a.npy"), &[1, 3, 2], &data).unwrap();
    let back = npy::read_f32(&d.join("a.npy")).unwrap();
    assert_eq!(back.shape, vec![1, 3, 2]);
    for (a, b) in back.data.iter().zip(&data) {
        assert!(a == b || (a.is_nan() && b.is_nan()));
    }
    // The header is the one numpy writes for float32 C-order data.
    let bytes = std::fs::read(d.join("a.npy")).unwrap();
    let header = String::from_utf8_lossy(&bytes[..80]);
    assert!(
        header.contains("'descr': '<f4'") && header.contains("'fortran_order': False"),
        "{header}"
    );
    // float64 input is accepted and converted.
    {
        use npyz::WriterBuilder;
        let mut buf = Vec::new();
        let mut w = npyz::WriteOptions::<f64>::new()
            .default_dtype()
            .shape(&[2])
            .writer(&mut buf)
            .begin_nd()
            .unwrap();
        w.extend([0.5f64, -1.0]).unwrap();
        w.finish().unwrap();
        std::fs::write(d.join("f8.npy"), buf).unwrap();
    }
    assert_eq!(
        npy::read_f32(&d.join("f8.npy")).unwrap().data,
        vec![0.5, -1.0]
    );
    // A shape / data mismatch is an error, not a panic.
    assert!(npy::write_f32(&d.join("bad.npy"), &[2, 2], &[1.0]).is_err());
    assert!(!d.join("bad.npy").exists());
}

#[test]
fn failed_atomic_write_leaves_nothing_behind() {
    let d = tmp("atomic");
    let target = d.join("out.bin");
    std::fs::write(&target, b"old").unwrap();
    let r = write_atomic(&target, |w| {
        w.write_all(b"partial")?;
        Err(std::io::Error::other("disk full"))
    });
    assert!(r.is_err());
    assert_eq!(std::fs::read(&target).unwrap(), b"old");
    assert_eq!(
        std::fs::read_dir(&d).unwrap().count(),
        1,
        "temporary file removed"
    );
    write_atomic(&target, |w| w.write_all(b"new")).unwrap();
    assert_eq!(std::fs::read(&target).unwrap(), b"new");
}

/// Samples given in memory (the Python binding) give the very floats a PNG of the same
/// samples gives: the image crate's u8 -> f32 conversion is not `v / 255` to the last bit
/// (254 -> 0.9960785 against 0.99607843), and one such bit changed a whole sketch's field.
#[test]
fn samples_in_memory_read_as_the_same_png() {
    let dir = tmp("samples");
    let (w, h) = (16usize, 16usize);
    let gray: Vec<u8> = (0..w * h).map(|i| (i % 256) as u8).collect();
    let rgb: Vec<u8> = (0..3 * w * h).map(|i| ((i * 7) % 256) as u8).collect();
    let gpath = dir.join("gray.png");
    let cpath = dir.join("rgb.png");
    image::GrayImage::from_raw(w as u32, h as u32, gray.clone())
        .unwrap()
        .save(&gpath)
        .unwrap();
    image::RgbImage::from_raw(w as u32, h as u32, rgb.clone())
        .unwrap()
        .save(&cpath)
        .unwrap();
    use bendfield::io::png::{read_rgb, rgb_from_u8};
    assert_eq!(
        rgb_from_u8(w, h, 1, &gray).data,
        read_rgb(&gpath).unwrap().data
    );
    assert_eq!(
        rgb_from_u8(w, h, 3, &rgb).data,
        read_rgb(&cpath).unwrap().data
    );
}
