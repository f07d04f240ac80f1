//! Real spherical harmonics of bands 0–2 (9 coefficients), for transfer vectors (the report's
//! eq. 12) and environment lighting.
//!
//! Basis order and constants as in Sloan, "Stupid Spherical Harmonics Tricks" (2008):
//! `y0 = 0.282095`, `y1..3 = 0.488603·(y, z, x)`, `y4 = 1.092548·xy`, `y5 = 1.092548·yz`,
//! `y6 = 0.315392·(3z² − 1)`, `y7 = 1.092548·xz`, `y8 = 0.546274·(x² − y²)`.
//!
//! Convention for transfer: `T_k = 1/π ∫ V(ω) max(0, n·ω) y_k(ω) dω` (a white Lambertian
//! receiver), so that under an environment of radiance `L(ω) = Σ L_k y_k(ω)` the outgoing
//! radiance is `Σ_k L_k T_k`, and under a constant environment of radiance 1 it is the
//! visibility.

use glam::{Mat3, Vec3};

/// Coefficients of bands 0–2.
pub const COEFFICIENTS: usize = 9;

/// A 9-coefficient SH vector.
pub type Sh9 = [f32; COEFFICIENTS];

const C0: f32 = 0.282_094_8;
const C1: f32 = 0.488_602_5;
const C2: f32 = 1.092_548_4;
const C3: f32 = 0.315_391_6;
const C4: f32 = 0.546_274_2;

/// The 9 basis functions at unit direction `d`.
pub fn basis(d: Vec3) -> Sh9 {
    [
        C0,
        C1 * d.y,
        C1 * d.z,
        C1 * d.x,
        C2 * d.x * d.y,
        C2 * d.y * d.z,
        C3 * (3.0 * d.z * d.z - 1.0),
        C2 * d.x * d.z,
        C4 * (d.x * d.x - d.y * d.y),
    ]
}

/// `Σ_i basis(d_i)` over unit directions given only through their moments: the count
/// `Σ 1`, `Σ d_i` and `Σ d_i d_iᵀ`. Every band-0..2 function is a polynomial of degree ≤ 2
/// in `d`, so the moments determine the sum exactly — and moments rotate as `R·m1` and
/// `R·M2·Rᵀ`, which spares a rotation of SH coefficients.
pub fn sum_from_moments(count: f32, first: Vec3, second: Mat3) -> Sh9 {
    let s = |i: usize, j: usize| second.col(j)[i];
    [
        C0 * count,
        C1 * first.y,
        C1 * first.z,
        C1 * first.x,
        C2 * s(0, 1),
        C2 * s(1, 2),
        C3 * (3.0 * s(2, 2) - count),
        C2 * s(0, 2),
        C4 * (s(0, 0) - s(1, 1)),
    ]
}

/// The transfer vector of an unoccluded receiver with normal `n`: the clamped cosine's zonal
/// coefficients `1/π·(π·y0, 2π/3·y1, π/4·y2)` rotated to `n` (Ramamoorthi & Hanrahan 2001).
pub fn unoccluded_transfer(n: Vec3) -> Sh9 {
    let y = basis(n);
    let band = [1.0, 2.0 / 3.0, 0.25];
    let mut t = [0.0; COEFFICIENTS];
    for (k, tk) in t.iter_mut().enumerate() {
        let l = match k {
            0 => 0,
            1..=3 => 1,
            _ => 2,
        };
        *tk = band[l] * y[k];
    }
    t
}

/// `Σ_k a_k b_k` for each colour channel of `a`.
pub fn dot_rgb(a: &[Vec3; COEFFICIENTS], b: &Sh9) -> Vec3 {
    a.iter().zip(b).map(|(l, t)| *l * *t).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampling::{stratified_2d, uniform_sphere, Rng};

    /// Monte Carlo over the sphere: the basis is orthonormal, moments reproduce direct sums,
    /// and the unoccluded transfer matches its definition.
    #[test]
    fn orthonormal_moments_and_clamped_cosine() {
        let mut rng = Rng::new(3, 0);
        let mut u = Vec::new();
        stratified_2d(&mut rng, 1 << 16, &mut u);
        let dirs: Vec<Vec3> = u.iter().map(|&u| uniform_sphere(u)).collect();
        let w = 4.0 * std::f32::consts::PI / dirs.len() as f32;
        let mut gram = [[0f64; 9]; 9];
        for &d in &dirs {
            let y = basis(d);
            for i in 0..9 {
                for j in 0..9 {
                    gram[i][j] += (y[i] * y[j] * w) as f64;
                }
            }
        }
        for (i, row) in gram.iter().enumerate() {
            for (j, &g) in row.iter().enumerate() {
                let want = if i == j { 1.0 } else { 0.0 };
                assert!((g - want).abs() < 0.01, "<y{i}, y{j}> = {g}");
            }
        }
        let subset = &dirs[..1000];
        let mut direct = [0f32; 9];
        let (mut m1, mut m2) = (Vec3::ZERO, Mat3::ZERO);
        for &d in subset {
            for (s, y) in direct.iter_mut().zip(basis(d)) {
                *s += y;
            }
            m1 += d;
            m2 += Mat3::from_cols(d * d.x, d * d.y, d * d.z);
        }
        let from_moments = sum_from_moments(subset.len() as f32, m1, m2);
        for k in 0..9 {
            assert!(
                (direct[k] - from_moments[k]).abs() < 1e-2,
                "coefficient {k}"
            );
        }
        let n = Vec3::new(0.3, -0.5, 0.8).normalize();
        let mut mc = [0f64; 9];
        for &d in &dirs {
            let c = n.dot(d).max(0.0);
            for (s, y) in mc.iter_mut().zip(basis(d)) {
                *s += (c * y * w / std::f32::consts::PI) as f64;
            }
        }
        let closed = unoccluded_transfer(n);
        for k in 0..9 {
            assert!(
                (mc[k] as f32 - closed[k]).abs() < 3e-3,
                "T{k}: {} vs {}",
                mc[k],
                closed[k]
            );
        }
        assert!((closed[0] - 0.282_094_8).abs() < 1e-6);
    }
}
