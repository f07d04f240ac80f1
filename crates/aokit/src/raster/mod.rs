//! Cameras (and, for the image-space methods, rasterization).

mod camera;
pub mod denoise;
pub mod depth;
pub mod gbuffer;

pub use camera::Camera;
pub use depth::DepthMap;
pub use gbuffer::GBuffer;

use glam::Vec2;

/// The one scan conversion of the depth maps and the G-buffer: calls `visit(x, y, [w0, w1, w2])`
/// for every texel centre `(x + ½, y + ½)` inside the triangle `[a, b, c]` (edges inclusive),
/// with its barycentric weights, over columns `0..width` and rows `rows`. A triangle whose
/// signed area is below `min_area` in magnitude (seen edge-on), or not finite, covers nothing.
#[inline]
pub(crate) fn scan_triangle(
    [a, b, c]: [Vec2; 3],
    min_area: f32,
    width: u32,
    rows: std::ops::Range<u32>,
    mut visit: impl FnMut(u32, u32, [f32; 3]),
) {
    let area = (b - a).perp_dot(c - a);
    if area.abs() < min_area || !area.is_finite() {
        return;
    }
    let lo = a.min(b).min(c);
    let hi = a.max(b).max(c);
    let x0 = ((lo.x - 0.5).ceil().max(0.0)) as u32;
    let x1 = ((hi.x - 0.5).floor().min(width as f32 - 1.0)) as i64;
    let y0 = ((lo.y - 0.5).ceil().max(rows.start as f32)) as u32;
    let y1 = ((hi.y - 0.5).floor().min(rows.end as f32 - 1.0)) as i64;
    if x1 < x0 as i64 || y1 < y0 as i64 {
        return;
    }
    let inv = 1.0 / area;
    for y in y0..=y1 as u32 {
        for x in x0..=x1 as u32 {
            let q = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
            let w1 = (q - a).perp_dot(c - a) * inv;
            let w2 = (b - a).perp_dot(q - a) * inv;
            let w0 = 1.0 - w1 - w2;
            if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
                continue;
            }
            visit(x, y, [w0, w1, w2]);
        }
    }
}
