//! Sampling: counter-based random numbers, stratified 2-D points, hemisphere mappings.
//!
//! Randomness is a pure function of `(seed, receiver index, sample index)`, never of thread
//! scheduling, so results are bit-identical for any thread count.

use glam::Vec3;

/// SplitMix64 finalizer: a high-quality 64-bit mix (Steele, Lea & Flood 2014).
#[inline]
pub fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// A small counter-based generator: a stream per `(seed, stream)` pair.
#[derive(Debug, Clone)]
pub struct Rng {
    state: u64,
}

impl Rng {
    pub fn new(seed: u64, stream: u64) -> Self {
        Rng {
            state: mix64(seed ^ mix64(stream.wrapping_add(0x9e37_79b9_7f4a_7c15))),
        }
    }

    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9e37_79b9_7f4a_7c15);
        mix64(self.state)
    }

    /// Uniform in [0, 1).
    #[inline]
    pub fn next_f32(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 * (1.0 / (1u64 << 24) as f32)
    }
}

/// Van der Corput radical inverse in base 2, in [0, 1).
#[inline]
pub fn radical_inverse_2(i: u32) -> f32 {
    (i.reverse_bits() >> 8) as f32 * (1.0 / (1u32 << 24) as f32)
}

/// `n` stratified points in the unit square for one receiver, written into `out`.
///
/// For square `n` (16, 64, 256, 4096, …) a jittered `m×m` grid, ordered so that consecutive
/// samples are neighbours (coherent rays); otherwise a Hammersley set with a random
/// toroidal shift (Cranley–Patterson rotation). Both are unbiased for any fixed integrand.
pub fn stratified_2d(rng: &mut Rng, n: usize, out: &mut Vec<[f32; 2]>) {
    out.clear();
    let m = (n as f64).sqrt().round() as usize;
    if m * m == n {
        // Strata in 4×2 tiles (row-major inside a tile) where the grid allows, so that each run
        // of eight samples covers a compact patch of the hemisphere: ray packets of eight stay
        // coherent. Otherwise plain row-major.
        let (tw, th) = if m.is_multiple_of(4) { (4, 2) } else { (m, 1) };
        let inv = 1.0 / m as f32;
        for tj in (0..m).step_by(th) {
            for ti in (0..m).step_by(tw) {
                for j in tj..tj + th {
                    for i in ti..ti + tw {
                        let x = (i as f32 + rng.next_f32()) * inv;
                        let y = (j as f32 + rng.next_f32()) * inv;
                        out.push([x.min(ONE_MINUS_EPS), y.min(ONE_MINUS_EPS)]);
                    }
                }
            }
        }
    } else {
        let (sx, sy) = (rng.next_f32(), rng.next_f32());
        for k in 0..n {
            let x = ((k as f32 + 0.5) / n as f32 + sx).fract();
            let y = (radical_inverse_2(k as u32) + sy).fract();
            out.push([x, y]);
        }
    }
}

const ONE_MINUS_EPS: f32 = 1.0 - f32::EPSILON / 2.0;

/// Shirley–Chiu concentric map from the unit square to the unit disc (area-preserving).
#[inline]
pub fn concentric_disk(u: [f32; 2]) -> [f32; 2] {
    let a = 2.0 * u[0] - 1.0;
    let b = 2.0 * u[1] - 1.0;
    if a == 0.0 && b == 0.0 {
        return [0.0, 0.0];
    }
    // The angle within each wedge stays in [-π/4, π/4], where short polynomials are exact to
    // about an ulp; libm's general `sincosf` cost 4 % of a bake.
    if a.abs() > b.abs() {
        let (s, c) = sin_cos_quarter(std::f32::consts::FRAC_PI_4 * (b / a));
        [a * c, a * s]
    } else {
        // φ = π/2 − x: cos φ = sin x, sin φ = cos x.
        let (s, c) = sin_cos_quarter(std::f32::consts::FRAC_PI_4 * (a / b));
        [b * s, b * c]
    }
}

/// `(sin x, cos x)` for |x| ≤ π/4 (Cephes `sinf`/`cosf` minimax polynomials).
#[inline]
fn sin_cos_quarter(x: f32) -> (f32, f32) {
    let z = x * x;
    let s = x + x * z * (-1.666_665_5e-1 + z * (8.332_161e-3 + z * -1.951_529_6e-4));
    let c = 1.0 - 0.5 * z + z * z * (4.166_664_6e-2 + z * (-1.388_731_6e-3 + z * 2.443_315_7e-5));
    (s, c)
}

/// Cosine-weighted direction on the +z hemisphere (Malley's method); pdf = cos θ / π.
#[inline]
pub fn cosine_hemisphere(u: [f32; 2]) -> Vec3 {
    let [x, y] = concentric_disk(u);
    let z = (1.0 - x * x - y * y).max(0.0).sqrt();
    Vec3::new(x, y, z)
}

/// Uniform direction on the unit sphere.
#[inline]
pub fn uniform_sphere(u: [f32; 2]) -> Vec3 {
    let z = 1.0 - 2.0 * u[0];
    let r = (1.0 - z * z).max(0.0).sqrt();
    let phi = 2.0 * std::f32::consts::PI * u[1];
    Vec3::new(r * phi.cos(), r * phi.sin(), z)
}

/// An orthonormal basis `(t, b)` around unit `n`, branch-free and continuous except at one
/// direction (Duff et al. 2017, "Building an Orthonormal Basis, Revisited").
#[inline]
pub fn orthonormal_basis(n: Vec3) -> (Vec3, Vec3) {
    let sign = 1.0f32.copysign(n.z);
    let a = -1.0 / (sign + n.z);
    let b = n.x * n.y * a;
    (
        Vec3::new(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x),
        Vec3::new(b, sign + n.y * n.y * a, -n.y),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quarter_sin_cos_matches_libm() {
        for k in -1000..=1000 {
            let x = std::f32::consts::FRAC_PI_4 * k as f32 / 1000.0;
            let (s, c) = sin_cos_quarter(x);
            assert!((s - x.sin()).abs() <= 2.0 * f32::EPSILON, "sin {x}");
            assert!((c - x.cos()).abs() <= 2.0 * f32::EPSILON, "cos {x}");
        }
        // The disc map lands on the unit circle at the square's border.
        for &u in &[
            [1.0f32, 0.5],
            [0.0, 0.5],
            [0.5, 1.0],
            [0.5, 0.0],
            [1.0, 1.0],
            [0.9, 0.05],
        ] {
            let [x, y] = concentric_disk(u);
            let r = (2.0 * u[0] - 1.0).abs().max((2.0 * u[1] - 1.0).abs());
            assert!(((x * x + y * y).sqrt() - r).abs() < 1e-6);
        }
    }

    #[test]
    fn basis_is_orthonormal() {
        let mut rng = Rng::new(1, 2);
        for _ in 0..1000 {
            let n = uniform_sphere([rng.next_f32(), rng.next_f32()]);
            let (t, b) = orthonormal_basis(n);
            assert!((t.length() - 1.0).abs() < 1e-5 && (b.length() - 1.0).abs() < 1e-5);
            assert!(t.dot(n).abs() < 1e-5 && b.dot(n).abs() < 1e-5 && t.dot(b).abs() < 1e-5);
        }
    }

    #[test]
    fn cosine_hemisphere_has_the_right_moments() {
        // E[cos θ] = 2/3 under the cosine pdf; E[cos² θ] = 1/2.
        let mut rng = Rng::new(7, 0);
        let mut pts = Vec::new();
        stratified_2d(&mut rng, 256 * 256, &mut pts);
        let (mut m1, mut m2) = (0.0f64, 0.0f64);
        for &u in &pts {
            let d = cosine_hemisphere(u);
            assert!((d.length() - 1.0).abs() < 1e-5 && d.z >= 0.0);
            m1 += d.z as f64;
            m2 += (d.z * d.z) as f64;
        }
        let n = pts.len() as f64;
        assert!((m1 / n - 2.0 / 3.0).abs() < 1e-4, "{}", m1 / n);
        assert!((m2 / n - 0.5).abs() < 1e-4, "{}", m2 / n);
    }

    #[test]
    fn stratified_points_fill_each_stratum_once() {
        let mut rng = Rng::new(3, 9);
        let mut pts = Vec::new();
        stratified_2d(&mut rng, 64, &mut pts);
        let mut seen = [false; 64];
        for p in &pts {
            let cell = (p[1] * 8.0) as usize * 8 + (p[0] * 8.0) as usize;
            assert!(!seen[cell]);
            seen[cell] = true;
        }
        stratified_2d(&mut rng, 100 - 1, &mut pts);
        assert_eq!(pts.len(), 99);
        assert!(pts
            .iter()
            .all(|p| (0.0..1.0).contains(&p[0]) && (0.0..1.0).contains(&p[1])));
    }

    #[test]
    fn rng_streams_differ_and_repeat() {
        let a: Vec<u64> = (0..4)
            .map(|_| 0)
            .scan(Rng::new(5, 1), |r, _: u64| Some(r.next_u64()))
            .collect();
        let b: Vec<u64> = (0..4)
            .map(|_| 0)
            .scan(Rng::new(5, 1), |r, _: u64| Some(r.next_u64()))
            .collect();
        let c: Vec<u64> = (0..4)
            .map(|_| 0)
            .scan(Rng::new(5, 2), |r, _: u64| Some(r.next_u64()))
            .collect();
        assert_eq!(a, b);
        assert_ne!(a, c);
    }
}
