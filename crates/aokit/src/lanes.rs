//! Eight-lane vector helpers shared by the image-space passes (GTAO, the Shanmugam & Arikan
//! gathers, the edge-aware filter), which run eight pixels of a row side by side in
//! `wide::f32x8`: a 3-vector is three planes of lanes.

use wide::{f32x8, CmpGt};

/// Pixels per vector.
pub const LANES: usize = 8;

/// Eight 3-vectors as three planes of lanes.
#[inline(always)]
pub fn planes(v: &[[f32; 3]; LANES]) -> [f32x8; 3] {
    [0, 1, 2].map(|k| f32x8::from(std::array::from_fn::<f32, LANES, _>(|j| v[j][k])))
}

#[inline(always)]
pub fn dot(a: [f32x8; 3], b: [f32x8; 3]) -> f32x8 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[inline(always)]
pub fn cross(a: [f32x8; 3], b: [f32x8; 3]) -> [f32x8; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// Unit vectors, zero where the length is zero.
#[inline(always)]
pub fn normalize_or_zero(a: [f32x8; 3]) -> [f32x8; 3] {
    let len = dot(a, a).sqrt();
    let nonzero = len.cmp_gt(f32x8::ZERO);
    a.map(|c| nonzero.blend(c / len, f32x8::ZERO))
}
