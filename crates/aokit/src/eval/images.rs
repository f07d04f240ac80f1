//! Pictures of results: grey AO images and error heat maps with a colour bar.

use crate::mesh::io::write_png_rgb8;
use crate::Result;
use std::path::Path;

/// The absolute error at which the heat maps of `compare --images` and the report saturate.
pub const HEAT_RANGE: f32 = 0.25;

/// Height in pixels of the colour bar under a heat map.
pub const BAR_ROWS: u32 = 12;

/// The "inferno" colour map (matplotlib), sampled at nine stops and interpolated linearly.
const INFERNO: [[f32; 3]; 9] = [
    [0.001, 0.000, 0.014],
    [0.110, 0.047, 0.290],
    [0.316, 0.071, 0.485],
    [0.509, 0.134, 0.507],
    [0.702, 0.212, 0.459],
    [0.878, 0.327, 0.349],
    [0.977, 0.506, 0.212],
    [0.992, 0.730, 0.196],
    [0.988, 0.998, 0.645],
];

/// The colour of `t` in [0, 1].
pub fn inferno(t: f32) -> [f32; 3] {
    let x = t.clamp(0.0, 1.0) * (INFERNO.len() - 1) as f32;
    let k = (x.floor() as usize).min(INFERNO.len() - 2);
    let f = x - k as f32;
    let (a, b) = (INFERNO[k], INFERNO[k + 1]);
    [0, 1, 2].map(|c| a[c] + (b[c] - a[c]) * f)
}

/// `|value − reference|` as a heat map: black at 0, pale yellow at `range` and above; pixels not
/// `covered` are mid grey. Below the image, a colour bar from 0 (left) to `range` (right) with
/// white ticks at quarters.
pub fn write_heat_map(
    path: &Path,
    width: u32,
    height: u32,
    values: &[f32],
    reference: &[f32],
    covered: &[bool],
    range: f32,
) -> Result<()> {
    let mut rgb: Vec<[f32; 3]> = values
        .iter()
        .zip(reference)
        .zip(covered)
        .map(|((&v, &r), &c)| {
            if c {
                inferno((v - r).abs() / range)
            } else {
                [0.5; 3]
            }
        })
        .collect();
    for row in 0..BAR_ROWS {
        for x in 0..width {
            let t = x as f32 / (width - 1).max(1) as f32;
            let tick = row < 4 && (0..=4).any(|q| x == q * (width - 1) / 4);
            rgb.push(if tick { [1.0; 3] } else { inferno(t) });
        }
    }
    write_png_rgb8(path, width, height + BAR_ROWS, &rgb)
}

/// Visibility as an 8-bit grey image (1 = white), uncovered pixels white.
pub fn write_grey(path: &Path, width: u32, height: u32, values: &[f32]) -> Result<()> {
    let rgb: Vec<[f32; 3]> = values.iter().map(|&v| [v.clamp(0.0, 1.0); 3]).collect();
    write_png_rgb8(path, width, height, &rgb)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn heat_map_has_the_bar_and_the_colours() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("h.png");
        let (w, h) = (8, 2);
        let reference = vec![0.5; 16];
        let mut values = vec![0.5; 16];
        values[1] = 0.75; // error 0.25 = the range: the top colour
        let mut covered = vec![true; 16];
        covered[2] = false;
        write_heat_map(&path, w, h, &values, &reference, &covered, 0.25).unwrap();
        let img = image::open(&path).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), (8, 2 + BAR_ROWS));
        assert_eq!(img.get_pixel(0, 0).0, [0, 0, 4]);
        assert_eq!(img.get_pixel(1, 0).0, [252, 254, 164]);
        assert_eq!(img.get_pixel(2, 0).0, [128, 128, 128]);
        // The bar: ticks at the ends, the colour ramp below them.
        assert_eq!(img.get_pixel(0, 2).0, [255, 255, 255]);
        assert_eq!(img.get_pixel(7, 2 + BAR_ROWS - 1).0, [252, 254, 164]);
    }
}
