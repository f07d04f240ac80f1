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
