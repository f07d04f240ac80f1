//! Greyscale PNG output (linear values, 1 = white = open).

use crate::error::{Error, Result};
use image::codecs::png::PngEncoder;
use image::{ImageBuffer, Luma};
use std::path::Path;

fn check(width: u32, height: u32, values: &[f32]) -> Result<()> {
    if values.len() != width as usize * height as usize {
        return Err(Error::parameter(format!(
            "{} values for a {width}x{height} image",
            values.len()
        )));
    }
    if values.iter().any(|v| !v.is_finite()) {
        return Err(Error::parameter(
            "refusing to write non-finite pixel values",
        ));
    }
    Ok(())
}

/// Writes values in [0, 1] (clamped) as a 16-bit greyscale PNG.
pub fn write_png_gray16(path: &Path, width: u32, height: u32, values: &[f32]) -> Result<()> {
    check(width, height, values)?;
    let data: Vec<u16> = values
        .iter()
        .map(|v| (v.clamp(0.0, 1.0) * 65535.0 + 0.5) as u16)
        .collect();
    let img =
        ImageBuffer::<Luma<u16>, _>::from_raw(width, height, data).expect("size checked above");
    super::write_atomic(path, |w| {
        img.write_with_encoder(PngEncoder::new(w))
            .map_err(std::io::Error::other)
    })
}

/// Writes values in [0, 1] (clamped) as an 8-bit greyscale PNG.
pub fn write_png_gray8(path: &Path, width: u32, height: u32, values: &[f32]) -> Result<()> {
    check(width, height, values)?;
    let data: Vec<u8> = values.iter().map(|&v| super::ply::unit_to_u8(v)).collect();
    let img =
        ImageBuffer::<Luma<u8>, _>::from_raw(width, height, data).expect("size checked above");
    super::write_atomic(path, |w| {
        img.write_with_encoder(PngEncoder::new(w))
            .map_err(std::io::Error::other)
    })
}

/// Encodes values in [0, 1] (clamped) as an 8-bit greyscale PNG in memory (for embedding).
pub fn encode_png_gray8(width: u32, height: u32, values: &[f32]) -> Result<Vec<u8>> {
    check(width, height, values)?;
    let data: Vec<u8> = values.iter().map(|&v| super::ply::unit_to_u8(v)).collect();
    let img =
        ImageBuffer::<Luma<u8>, _>::from_raw(width, height, data).expect("size checked above");
    let mut out = Vec::new();
    img.write_with_encoder(PngEncoder::new(&mut out))
        .map_err(|e| Error::format(e.to_string()))?;
    Ok(out)
}

/// Encodes RGB triples in [0, 1] (clamped) as an 8-bit RGB PNG in memory.
pub fn encode_png_rgb8(width: u32, height: u32, rgb: &[[f32; 3]]) -> Result<Vec<u8>> {
    let flat: Vec<f32> = rgb.iter().flatten().copied().collect();
    if rgb.len() != width as usize * height as usize || flat.iter().any(|v| !v.is_finite()) {
        return Err(Error::parameter("RGB image size or values are invalid"));
    }
    let data: Vec<u8> = flat.iter().map(|&v| super::ply::unit_to_u8(v)).collect();
    let img = ImageBuffer::<image::Rgb<u8>, _>::from_raw(width, height, data)
        .expect("size checked above");
    let mut out = Vec::new();
    img.write_with_encoder(PngEncoder::new(&mut out))
        .map_err(|e| Error::format(e.to_string()))?;
    Ok(out)
}

/// Writes RGB triples in [0, 1] as an 8-bit RGB PNG (bent-normal maps).
pub fn write_png_rgb8(path: &Path, width: u32, height: u32, rgb: &[[f32; 3]]) -> Result<()> {
    let bytes = encode_png_rgb8(width, height, rgb)?;
    super::write_atomic(path, |w| w.write_all(&bytes))
}
