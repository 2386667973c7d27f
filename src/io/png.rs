//! PNG in (gray, RGB, RGBA; 8 or 16 bit) and out (RGB8, L8).

use crate::error::{Error, Result};
use image::{ImageBuffer, ImageFormat, Luma, Rgb};
use std::path::Path;

/// An RGB image with channels in [0, 1], row-major, row 0 at the top.
#[derive(Debug, Clone)]
pub struct RgbImage {
    pub width: usize,
    pub height: usize,
    pub data: Vec<[f32; 3]>,
}

/// A one-channel image with values in [0, 1], row-major, row 0 at the top.
#[derive(Debug, Clone)]
pub struct GrayImage {
    pub width: usize,
    pub height: usize,
    pub data: Vec<f32>,
}

fn open(path: &Path) -> Result<image::DynamicImage> {
    let bytes = super::input::read_input(path)?;
    // Read the header first: an image too large to decode is refused before decoding.
    let (w, h) = image::ImageReader::new(std::io::Cursor::new(&bytes))
        .with_guessed_format()
        .map_err(|e| Error::io(path, e))?
        .into_dimensions()
        .map_err(|e| Error::bad_file(path, format!("unreadable or corrupt PNG ({e})")))?;
    crate::memory::check(
        &format!("{}: {w}x{h} image", path.display()),
        w as u64 * h as u64 * crate::memory::DECODE_BYTES_PER_PIXEL,
    )?;
    let img = image::load_from_memory_with_format(&bytes, ImageFormat::Png)
        .or_else(|_| image::load_from_memory(&bytes))
        .map_err(|e| Error::bad_file(path, format!("unreadable or corrupt PNG ({e})")))?;
    if img.width() == 0 || img.height() == 0 {
        return Err(Error::bad_file(path, "image has zero size"));
    }
    Ok(img)
}

/// Reads any PNG as RGB in [0, 1]; alpha is composited over white (sketches are on paper).
pub fn read_rgb(path: &Path) -> Result<RgbImage> {
    Ok(rgb_of(&open(path)?))
}

/// The RGB values of a decoded image, alpha composited over white: the one conversion of
/// [`read_rgb`] and [`rgb_from_u8`], so that a file and its samples give the same floats
/// (the image crate's u8 -> f32 conversion is not always `v / 255` to the last bit).
fn rgb_of(img: &image::DynamicImage) -> RgbImage {
    let rgba = img.to_rgba32f();
    let (w, h) = rgba.dimensions();
    let data = rgba
        .pixels()
        .map(|p| {
            let a = p.0[3].clamp(0.0, 1.0);
            [0, 1, 2].map(|c| p.0[c].clamp(0.0, 1.0) * a + (1.0 - a))
        })
        .collect();
    RgbImage {
        width: w as usize,
        height: h as usize,
        data,
    }
}

/// Reads any PNG as luminance in [0, 1] (alpha composited over white).
pub fn read_gray(path: &Path) -> Result<GrayImage> {
    Ok(gray_of(&read_rgb(path)?))
}

/// The luminance of an RGB image (Rec. 709 weights), as [`read_gray`] reads a PNG.
pub fn gray_of(rgb: &RgbImage) -> GrayImage {
    let data = rgb
        .data
        .iter()
        .map(|p| 0.2126 * p[0] + 0.7152 * p[1] + 0.0722 * p[2])
        .collect();
    GrayImage {
        width: rgb.width,
        height: rgb.height,
        data,
    }
}

/// Reads a mask: a pixel is inside where its luminance is above one half.
pub fn read_mask(path: &Path) -> Result<crate::domain::Mask> {
    Ok(mask_of(&read_rgb(path)?))
}

/// The mask of an RGB image: inside where the luminance is above one half ([`read_mask`]).
pub fn mask_of(rgb: &RgbImage) -> crate::domain::Mask {
    let g = gray_of(rgb);
    let inside = g.data.iter().map(|&v| v > 0.5).collect();
    crate::domain::Mask::new(g.width, g.height, inside)
}

/// An RGB image from 8-bit samples (1 gray or 3 RGB channels per pixel, row-major), the
/// values [`read_rgb`] gives for a PNG holding the same samples.
pub fn rgb_from_u8(width: usize, height: usize, channels: usize, samples: &[u8]) -> RgbImage {
    let (w, h) = (width as u32, height as u32);
    let decoded = match channels {
        1 => ImageBuffer::from_raw(w, h, samples.to_vec()).map(image::DynamicImage::ImageLuma8),
        3 => ImageBuffer::from_raw(w, h, samples.to_vec()).map(image::DynamicImage::ImageRgb8),
        _ => None,
    };
    match decoded {
        Some(img) => rgb_of(&img),
        None => rgb_from_fn(width, height, channels, |k| samples[k] as f32 / 255.0),
    }
}

/// An RGB image from samples in [0, 1] (clamped; 1 or 3 channels per pixel, row-major).
pub fn rgb_from_f32(width: usize, height: usize, channels: usize, samples: &[f32]) -> RgbImage {
    rgb_from_fn(width, height, channels, |k| samples[k].clamp(0.0, 1.0))
}

fn rgb_from_fn(
    width: usize,
    height: usize,
    channels: usize,
    at: impl Fn(usize) -> f32,
) -> RgbImage {
    let data = (0..width * height)
        .map(|p| match channels {
            1 => [at(p); 3],
            _ => [0, 1, 2].map(|c| at(channels * p + c)),
        })
        .collect();
    RgbImage {
        width,
        height,
        data,
    }
}

/// Writes an 8-bit RGB PNG atomically; `data` holds `3 * width * height` bytes.
pub fn write_rgb8(path: &Path, width: usize, height: usize, data: &[u8]) -> Result<()> {
    let img: ImageBuffer<Rgb<u8>, &[u8]> = ImageBuffer::from_raw(width as u32, height as u32, data)
        .ok_or_else(|| Error::input(format!("{}: wrong buffer size", path.display())))?;
    encode(path, |c| img.write_to(c, ImageFormat::Png))
}

/// Writes an RGBA8 PNG atomically; `data` holds `4 * width * height` bytes.
pub fn write_rgba8(path: &Path, width: usize, height: usize, data: &[u8]) -> Result<()> {
    let img: ImageBuffer<image::Rgba<u8>, &[u8]> =
        ImageBuffer::from_raw(width as u32, height as u32, data)
            .ok_or_else(|| Error::input(format!("{}: wrong buffer size", path.display())))?;
    encode(path, |c| img.write_to(c, ImageFormat::Png))
}

/// Writes an 8-bit gray PNG atomically; `data` holds `width * height` bytes.
pub fn write_luma8(path: &Path, width: usize, height: usize, data: &[u8]) -> Result<()> {
    let img: ImageBuffer<Luma<u8>, &[u8]> =
        ImageBuffer::from_raw(width as u32, height as u32, data)
            .ok_or_else(|| Error::input(format!("{}: wrong buffer size", path.display())))?;
    encode(path, |c| img.write_to(c, ImageFormat::Png))
}

/// Writes a 16-bit gray PNG atomically (used by tests for 16-bit input).
pub fn write_luma16(path: &Path, width: usize, height: usize, data: &[u16]) -> Result<()> {
    let img: ImageBuffer<Luma<u16>, Vec<u16>> =
        ImageBuffer::from_raw(width as u32, height as u32, data.to_vec())
            .ok_or_else(|| Error::input(format!("{}: wrong buffer size", path.display())))?;
    encode(path, |c| img.write_to(c, ImageFormat::Png))
}

fn encode<F>(path: &Path, f: F) -> Result<()>
where
    F: FnOnce(&mut std::io::Cursor<Vec<u8>>) -> image::ImageResult<()>,
{
    let mut cursor = std::io::Cursor::new(Vec::new());
    f(&mut cursor).map_err(|e| Error::bad_file(path, format!("cannot encode PNG ({e})")))?;
    let bytes = cursor.into_inner();
    super::write_atomic(path, |w| w.write_all(&bytes))
}

/// Converts a value in [0, 1] to a byte, rounding to nearest.
pub fn to_u8(v: f32) -> u8 {
    (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8
}
