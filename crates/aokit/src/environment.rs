//! Environment maps: equirectangular (latitude–longitude) radiance, for lighting per-vertex
//! visibility the way §3.3.3 (4) and §3.2 (eq. 12) do.
//!
//! Convention: +Y is up (glTF). Texel (column `u`, row `v`) of a `w × h` map is the
//! direction with polar angle `θ = π·(v + ½)/h` from +Y and azimuth `φ = 2π·(u + ½)/w`
//! measured from +X towards −Z — the layout of three.js and Blender's equirectangular maps
//! (top row = zenith). LDR files (PNG, JPEG) are sRGB and decoded to linear; Radiance `.hdr`
//! files are linear already.

use crate::error::{Error, Result};
use crate::sh::{basis, Sh9, COEFFICIENTS};
use glam::Vec3;
use std::f32::consts::PI;
use std::path::Path;

/// Maps wider than this are box-filtered down on load: lighting needs the low frequencies only,
/// and the cap averages cost `texels × directions`.
const MAX_WIDTH: u32 = 256;

/// Linear radiance on a latitude–longitude grid.
#[derive(Debug, Clone)]
pub struct Environment {
    pub width: u32,
    pub height: u32,
    /// Row-major, row 0 at the zenith.
    pub texels: Vec<Vec3>,
}

fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

impl Environment {
    /// A map of `width × height` texels with radiance `f(direction)` at texel centres.
    #[cfg(test)]
    pub fn from_fn(width: u32, height: u32, f: impl Fn(Vec3) -> Vec3) -> Environment {
        let mut texels = Vec::with_capacity((width * height) as usize);
        for v in 0..height {
            for u in 0..width {
                texels.push(f(texel_direction(u, v, width, height)));
            }
        }
        Environment {
            width,
            height,
            texels,
        }
    }

    /// Loads an equirectangular PNG, JPEG or Radiance HDR file.
    pub fn load(path: &Path) -> Result<Environment> {
        let img = image::open(path).map_err(|e| match e {
            image::ImageError::IoError(io) => Error::io(path, &io),
            e => Error::format(format!("cannot read environment map: {e}")).with_path(path),
        })?;
        let hdr = path
            .extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| e.eq_ignore_ascii_case("hdr"));
        let rgb = img.to_rgb32f();
        let (w, h) = rgb.dimensions();
        if w < 1 || h < 1 {
            return Err(Error::format("environment map is empty").with_path(path));
        }
        let decode = |c: f32| if hdr { c } else { srgb_to_linear(c) };
        let texels: Vec<Vec3> = rgb
            .pixels()
            .map(|p| Vec3::new(decode(p[0]), decode(p[1]), decode(p[2])))
            .collect();
        if texels
            .iter()
            .any(|t| !t.is_finite() || t.min_element() < 0.0)
        {
            return Err(
                Error::format("environment map has negative or non-finite texels").with_path(path),
            );
        }
        let env = Environment {
            width: w,
            height: h,
            texels,
        }
        .downsampled(MAX_WIDTH);
        // Radiance so large that its integral over the sphere overflows f32 would light every
        // vertex infinitely: refused here, naming the map, not at the writer.
        if env.sh_projection().iter().any(|c| !c.is_finite()) {
            return Err(
                Error::format("environment map too bright to integrate in 32-bit floats")
                    .with_path(path),
            );
        }
        Ok(env)
    }

    /// Box-filters by an integer factor until the width is at most `max_width`.
    fn downsampled(self, max_width: u32) -> Environment {
        let f = self.width.div_ceil(max_width).max(1);
        if f == 1 {
            return self;
        }
        let (w, h) = (self.width / f, (self.height / f).max(1));
        let mut texels = Vec::with_capacity((w * h) as usize);
        for v in 0..h {
            for u in 0..w {
                let mut s = Vec3::ZERO;
                let mut n = 0.0;
                for y in v * f..((v + 1) * f).min(self.height) {
                    for x in u * f..(u + 1) * f {
                        s += self.texels[(y * self.width + x) as usize];
                        n += 1.0;
                    }
                }
                texels.push(s / n);
            }
        }
        Environment {
            width: w,
            height: h,
            texels,
        }
    }

    /// Solid angle of a texel in row `v`.
    fn texel_solid_angle(&self, v: u32) -> f32 {
        row_solid_angle(v, self.width, self.height)
    }

    /// Mean radiance over the cap around `dir` of solid angle `solid_angle` — the map blurred
    /// to the footprint of one light-sphere direction. Falls back to the nearest texel when
    /// the cap holds no texel centre.
    pub fn cap_average(&self, dir: Vec3, solid_angle: f32) -> Vec3 {
        let cos_alpha = 1.0 - solid_angle.clamp(0.0, 4.0 * PI) / (2.0 * PI);
        let mut sum = Vec3::ZERO;
        let mut weight = 0.0;
        let mut best = (f32::NEG_INFINITY, Vec3::ZERO);
        for v in 0..self.height {
            let dw = self.texel_solid_angle(v);
            for u in 0..self.width {
                let c = texel_direction(u, v, self.width, self.height).dot(dir);
                let t = self.texels[(v * self.width + u) as usize];
                if c >= cos_alpha {
                    sum += t * dw;
                    weight += dw;
                }
                if c > best.0 {
                    best = (c, t);
                }
            }
        }
        if weight > 0.0 {
            sum / weight
        } else {
            best.1
        }
    }

    /// Projection onto SH bands 0–2, per colour channel, of the map as constant over each
    /// texel. Each texel is integrated over a grid of at least [`SH_COLUMNS`] × `SH_COLUMNS / 2`
    /// points over the sphere: with one sample per texel a small map's bands 1–2 of a constant
    /// sky were far from zero (a white 2 × 1 map lit an open vertex 0.39, a 4 × 2 one 1.30).
    pub fn sh_projection(&self) -> [Vec3; COEFFICIENTS] {
        let (su, sv) = (
            SH_COLUMNS.div_ceil(self.width).max(1),
            (SH_COLUMNS / 2).div_ceil(self.height).max(1),
        );
        let (w, h) = (self.width * su, self.height * sv);
        let mut out = [Vec3::ZERO; COEFFICIENTS];
        for v in 0..h {
            let dw = row_solid_angle(v, w, h);
            for u in 0..w {
                let y: Sh9 = basis(texel_direction(u, v, w, h));
                let t = self.texels[((v / sv) * self.width + u / su) as usize];
                for (o, yk) in out.iter_mut().zip(y) {
                    *o += t * (yk * dw);
                }
            }
        }
        out
    }
}

/// Columns of the grid over which [`Environment::sh_projection`] integrates at least.
const SH_COLUMNS: u32 = 256;

/// Solid angle of a texel in row `v` of a `width` × `height` latitude–longitude map.
fn row_solid_angle(v: u32, width: u32, height: u32) -> f32 {
    let h = height as f32;
    let (t0, t1) = (PI * v as f32 / h, PI * (v + 1) as f32 / h);
    2.0 * PI / width as f32 * (t0.cos() - t1.cos())
}

/// The direction at the centre of texel (`u`, `v`).
pub fn texel_direction(u: u32, v: u32, width: u32, height: u32) -> Vec3 {
    let theta = PI * (v as f32 + 0.5) / height as f32;
    let phi = 2.0 * PI * (u as f32 + 0.5) / width as f32;
    let s = theta.sin();
    Vec3::new(s * phi.cos(), theta.cos(), -s * phi.sin())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sh::{dot_rgb, unoccluded_transfer};

    #[test]
    fn solid_angles_sum_to_the_sphere_and_caps_average() {
        let env = Environment::from_fn(64, 32, |d| Vec3::splat(d.y.max(0.0)));
        let total: f32 = (0..env.height)
            .map(|v| env.texel_solid_angle(v) * env.width as f32)
            .sum();
        assert!((total - 4.0 * PI).abs() < 1e-4);
        // Radiance y over the upper hemisphere: its mean over the hemisphere cap is 1/2.
        let up = env.cap_average(Vec3::Y, 2.0 * PI);
        assert!((up.x - 0.5).abs() < 0.01, "{up}");
        // A tiny cap falls back to the nearest texel.
        let tiny = env.cap_average(Vec3::Y, 1e-9);
        assert!(tiny.x > 0.99);
    }

    /// A uniform white sky lights an open surface 1 facing any way, whatever the map's size:
    /// with one sample per texel a 2 × 1 map gave 0.39 and a 4 × 2 one 1.30.
    #[test]
    fn a_white_sky_lights_one_on_maps_of_any_size() {
        for (w, h) in [(1, 1), (2, 1), (4, 2), (8, 4), (64, 32), (300, 150)] {
            let l = Environment::from_fn(w, h, |_| Vec3::ONE).sh_projection();
            for n in [
                Vec3::Y,
                Vec3::X,
                -Vec3::Z,
                Vec3::new(0.3, -0.5, 0.8).normalize(),
            ] {
                let got = dot_rgb(&l, &unoccluded_transfer(n));
                assert!((got.x - 1.0).abs() < 1e-4, "{w}x{h}, normal {n}: {got}");
            }
        }
    }

    /// A one-texel map is a uniform sky, not an empty one; a map whose integral overflows is
    /// refused naming it (it lit every vertex infinitely and failed at the writer).
    #[test]
    fn one_texel_maps_load_and_overflowing_ones_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let one = dir.path().join("one.png");
        image::RgbImage::from_pixel(1, 1, image::Rgb([255, 255, 255]))
            .save(&one)
            .unwrap();
        let l = Environment::load(&one).unwrap().sh_projection();
        let got = dot_rgb(&l, &unoccluded_transfer(Vec3::Y));
        assert!((got.x - 1.0).abs() < 1e-4, "{got}");
        let bright = dir.path().join("bright.hdr");
        let texel = image::Rgb([1e38f32, 1e38, 1e38]);
        let file = std::fs::File::create(&bright).unwrap();
        image::codecs::hdr::HdrEncoder::new(file)
            .encode(&vec![texel; 8 * 4], 8, 4)
            .unwrap();
        let e = Environment::load(&bright).unwrap_err().to_string();
        assert!(e.contains("bright.hdr") && e.contains("too bright"), "{e}");
    }

    /// A white sky over a black ground: SH-lit radiance is 1 facing up, 1/2 facing sideways,
    /// 0 facing down — exact for bands 0–2, whose band-2 zonal term of a hemisphere is zero.
    #[test]
    fn sky_lighting_through_sh_has_the_closed_form() {
        let env =
            Environment::from_fn(256, 128, |d| if d.y > 0.0 { Vec3::ONE } else { Vec3::ZERO });
        let l = env.sh_projection();
        for (n, want) in [
            (Vec3::Y, 1.0),
            (Vec3::X, 0.5),
            (Vec3::Z, 0.5),
            (-Vec3::Y, 0.0),
        ] {
            let got = dot_rgb(&l, &unoccluded_transfer(n));
            assert!((got.x - want).abs() < 0.01, "normal {n}: {got} vs {want}");
        }
        // Direction convention: +Y is the top row, azimuth from +X towards −Z.
        assert!(texel_direction(0, 0, 4, 2).y > 0.0);
        let d = texel_direction(0, 0, 1000, 1000);
        assert!(d.x > 0.0 && d.z < 0.0 && d.z.abs() < 0.01);
    }
}
