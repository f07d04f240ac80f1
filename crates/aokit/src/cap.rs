//! Spherical caps: the exact cosine-weighted occlusion of a cap, which AO fields, proximity
//! grids and image-space AO all need, and the closed forms the tests check the reference with.
//!
//! This work is based on: S. Lagarde & C. de Rousiers, "Moving Frostbite to Physically Based
//! Rendering", SIGGRAPH 2014 course, §4.7.2.4 (illuminance of a sphere or disc light), as
//! restated in the report's ERRATA: with `s2 = sin²α` and β the angle of the cap's axis from
//! the normal, `F = π·s2·max(cos β, 0)` when `cos²β > s2` (cap wholly on one side of the
//! horizon), else with `x = sqrt(1/s2 − 1)`, `y = −x·cos β/sin β`, `s = sin β·sqrt(1 − y²)`:
//! `F = (cos β·acos y − x·s)·s2 + atan(s/x)`; occlusion `A = max(F, 0)/π`.

use wide::{f32x8, CmpEq, CmpGe, CmpGt};

/// Cosine-weighted occlusion (eq. 1's `ao`, in [0, 1]) of a spherical cap of half-angle α,
/// whose axis makes angle β with the normal. `sin2_alpha` = sin²α, `cos_beta` = cos β.
pub fn cap_occlusion(cos_beta: f64, sin2_alpha: f64) -> f64 {
    let s2 = sin2_alpha.clamp(0.0, 1.0);
    let c = cos_beta.clamp(-1.0, 1.0);
    if s2 == 0.0 {
        return 0.0;
    }
    if s2 >= 1.0 {
        // The cap is the whole hemisphere on the normal's side or beyond it.
        return 1.0;
    }
    let f = if c * c > s2 {
        std::f64::consts::PI * s2 * c.max(0.0)
    } else {
        let sin_b = (1.0 - c * c).sqrt();
        let x = (1.0 / s2 - 1.0).sqrt();
        let y = (-x * c / sin_b).clamp(-1.0, 1.0);
        let s = sin_b * (1.0 - y * y).sqrt();
        (c * y.acos() - x * s) * s2 + (s / x).atan()
    };
    (f.max(0.0) / std::f64::consts::PI).min(1.0)
}

/// [`cap_occlusion`] in single precision, for per-pixel loops (within 2·10⁻⁵ of it; tested).
#[inline]
pub fn cap_occlusion_f32(cos_beta: f32, sin2_alpha: f32) -> f32 {
    let s2 = sin2_alpha.clamp(0.0, 1.0);
    let c = cos_beta.clamp(-1.0, 1.0);
    if s2 == 0.0 {
        return 0.0;
    }
    if s2 >= 1.0 {
        return 1.0;
    }
    let f = if c * c > s2 {
        std::f32::consts::PI * s2 * c.max(0.0)
    } else {
        let sin_b = (1.0 - c * c).sqrt();
        let x = (1.0 / s2 - 1.0).sqrt();
        let y = (-x * c / sin_b).clamp(-1.0, 1.0);
        let s = sin_b * (1.0 - y * y).sqrt();
        (c * y.acos() - x * s) * s2 + (s / x).atan()
    };
    (f.max(0.0) / std::f32::consts::PI).min(1.0)
}

/// [`cap_occlusion_f32`] on eight caps at once, for the image-space gathers (within 2·10⁻⁵ of
/// [`cap_occlusion`]; tested). The partial-cap branch, with its arc cosine and arc tangent
/// (`wide`'s polynomial ones), runs only when some lane's cap straddles the horizon.
#[inline]
pub fn cap_occlusion_x8(cos_beta: f32x8, sin2_alpha: f32x8) -> f32x8 {
    let zero = f32x8::ZERO;
    let one = f32x8::ONE;
    let s2 = sin2_alpha.max(zero).min(one);
    let c = cos_beta.max(-one).min(one);
    let whole = (c * c).cmp_gt(s2);
    let above = f32x8::PI * s2 * c.max(zero);
    let f = if whole.all() {
        above
    } else {
        // Lanes whose cap lies wholly on one side compute garbage here, and blend drops it.
        let sin_b = (one - c * c).max(zero).sqrt();
        let x = (one / s2 - one).max(zero).sqrt();
        let y = (-x * c / sin_b).max(-one).min(one);
        let s = sin_b * (one - y * y).max(zero).sqrt();
        let partial = (c * y.acos() - x * s) * s2 + (s / x).atan();
        whole.blend(above, partial)
    };
    let a = (f.max(zero) / f32x8::PI).min(one);
    let a = s2.cmp_ge(one).blend(one, a);
    s2.cmp_eq(zero).blend(zero, a)
}

/// Occlusion of a sphere of radius `r` whose centre is at distance `d > r` in a direction
/// making cosine `cos_beta` with the normal.
pub fn sphere_occlusion(r: f64, d: f64, cos_beta: f64) -> f64 {
    cap_occlusion(cos_beta, (r * r) / (d * d))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The Monte-Carlo-checked values of the ERRATA: (α°, β°) → A.
    #[test]
    fn matches_the_checked_values() {
        for (a, b, want) in [
            (30.0, 0.0, 0.2500),
            (30.0, 60.0, 0.1250),
            (30.0, 90.0, 0.0288),
            (60.0, 45.0, 0.5395),
            (20.0, 100.0, 0.0017),
            (45.0, 120.0, 0.0074),
        ] {
            let (a, b): (f64, f64) = (f64::to_radians(a), f64::to_radians(b));
            let got = cap_occlusion(b.cos(), a.sin().powi(2));
            assert!((got - want).abs() < 6e-5, "α={a} β={b}: {got} vs {want}");
        }
    }

    /// Above the horizon the formula reduces to sin²α·cos β, the sphere-over-plane closed form.
    #[test]
    fn reduces_to_the_unclipped_form_and_is_continuous() {
        let got = sphere_occlusion(1.0, 4.0, 0.75);
        assert!((got - (1.0 / 16.0) * 0.75).abs() < 1e-12);
        let s2 = 0.3f64;
        let edge = s2.sqrt();
        let below = cap_occlusion(edge - 1e-9, s2);
        let above = cap_occlusion(edge + 1e-9, s2);
        assert!((below - above).abs() < 1e-6, "{below} {above}");
        assert_eq!(cap_occlusion(-0.99, 0.01), 0.0);
    }

    /// Eight lanes at once agree with the double-precision form, whether all lanes take the
    /// same branch or the lanes mix both (and the edge cases s2 = 0 and s2 ≥ 1).
    #[test]
    fn eight_lanes_match() {
        let mut cases = Vec::new();
        for a in 0..=90 {
            for b in (0..=180).step_by(3) {
                let (alpha, beta) = ((a as f64).to_radians(), (b as f64).to_radians());
                cases.push((beta.cos(), alpha.sin().powi(2)));
            }
        }
        cases.push((0.3, 1.5));
        let mut partial_seen = 0;
        for chunk in cases.chunks(8) {
            let mut c = [0.5f32; 8];
            let mut s2 = [0.0f32; 8];
            for (k, &(cb, sa)) in chunk.iter().enumerate() {
                c[k] = cb as f32;
                s2[k] = sa as f32;
            }
            let got = cap_occlusion_x8(f32x8::from(c), f32x8::from(s2)).to_array();
            for k in 0..8 {
                let want = cap_occlusion(c[k] as f64, s2[k] as f64);
                if (c[k] * c[k]) <= s2[k] && s2[k] > 0.0 && s2[k] < 1.0 {
                    partial_seen += 1;
                }
                assert!(
                    (got[k] as f64 - want).abs() < 2e-5,
                    "cos β {} sin²α {}: {} vs {want}",
                    c[k],
                    s2[k],
                    got[k]
                );
            }
        }
        assert!(partial_seen > 1000, "{partial_seen}");
    }

    #[test]
    fn single_precision_matches() {
        for a in 1..90 {
            for b in 0..=180 {
                let (alpha, beta) = ((a as f64).to_radians(), (b as f64).to_radians());
                let want = cap_occlusion(beta.cos(), alpha.sin().powi(2));
                let got = cap_occlusion_f32(beta.cos() as f32, alpha.sin().powi(2) as f32);
                assert!(
                    (got as f64 - want).abs() < 2e-5,
                    "α {a}° β {b}°: {got} vs {want}"
                );
            }
        }
    }
}
