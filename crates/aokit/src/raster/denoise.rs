//! The edge-aware 5×5 filter the image-space methods smooth their per-pixel results with.
//!
//! Neighbours count with a spatial Gaussian (σ = 1.5 pixels) times a plane weight
//! `1/(1 + t² + t⁴)` (t: their distance from the pixel's tangent plane, in units of two pixel
//! footprints; a rational stand-in for a Gaussian, whose `exp` per tap cost more than the rest of
//! the filter) times a normal weight `(n·n')⁸`, so the filter smooths along surfaces and stops at
//! creases and depth edges. Pixels that see nothing keep their value and contribute nothing.
//!
//! Eight pixels of a row are filtered side by side in vector lanes: the G-buffer's positions and
//! normals and the values are copied once into planes padded by two empty pixels on every side
//! (normal 0, so their weight is 0), and each of the 25 taps is then seven unaligned loads with no
//! bounds tests. The sums run in the same order as a pixel-by-pixel loop would, so a pixel's
//! result depends only on its neighbourhood, never on the thread count.

use crate::lanes::{dot, LANES};
use crate::raster::gbuffer::GBuffer;
use rayon::prelude::*;
use wide::{f32x8, CmpGt};

/// The filter's reach, and the empty pixels beside the image on every side.
const PAD: usize = 2;
/// Planes per row: view-space position x, y, z, normal x, y, z, the value being filtered.
const PLANES: usize = 7;
const VALUE: usize = 6;

/// The filter's scratch: the padded planes, kept between frames so that a frame does not fault
/// in fresh memory.
#[derive(Default)]
pub struct EdgeAwareDenoiser {
    width: usize,
    height: usize,
    /// Floats per plane row: the image's width, `PAD` on the left, `PAD + LANES` on the right.
    stride: usize,
    data: Vec<f32>,
}

impl EdgeAwareDenoiser {
    /// `passes` of the filter over per-pixel `values` of `g`'s pixels.
    pub fn run(&mut self, g: &GBuffer, values: &[f32], passes: u32) -> Vec<f32> {
        let mut cur = values.to_vec();
        if passes == 0 || g.is_empty() {
            return cur;
        }
        self.fill(g);
        let mut next = vec![0.0f32; cur.len()];
        for _ in 0..passes {
            self.set_values(&cur);
            self.pass(g, &cur, &mut next);
            std::mem::swap(&mut cur, &mut next);
        }
        cur
    }

    /// Copies positions and normals into the planes; padding and pixels that see nothing get 0.
    fn fill(&mut self, g: &GBuffer) {
        let (w, h) = (g.width as usize, g.height as usize);
        self.width = w;
        self.height = h;
        self.stride = w + 2 * PAD + LANES;
        let row_len = PLANES * self.stride;
        self.data.resize((h + 2 * PAD) * row_len, 0.0);
        let stride = self.stride;
        self.data
            .par_chunks_mut(row_len)
            .enumerate()
            .for_each(|(yy, row)| {
                row.fill(0.0);
                if yy < PAD || yy >= PAD + h {
                    return;
                }
                let first = (yy - PAD) * w;
                for x in 0..w {
                    let i = first + x;
                    if !g.covered(i) {
                        continue;
                    }
                    let (p, n) = (g.view_position[i], g.view_normal[i]);
                    for (k, v) in [p.x, p.y, p.z, n.x, n.y, n.z].into_iter().enumerate() {
                        row[k * stride + PAD + x] = v;
                    }
                }
            });
    }

    fn set_values(&mut self, values: &[f32]) {
        let (w, stride) = (self.width, self.stride);
        let row_len = PLANES * stride;
        self.data
            .par_chunks_mut(row_len)
            .skip(PAD)
            .take(self.height)
            .zip(values.par_chunks(w))
            .for_each(|(row, v)| {
                row[VALUE * stride + PAD..VALUE * stride + PAD + w].copy_from_slice(v);
            });
    }

    /// Eight consecutive floats of plane `k` of padded row `yy` from padded column `col`.
    #[inline(always)]
    fn load(&self, yy: usize, k: usize, col: usize) -> f32x8 {
        let s = (yy * PLANES + k) * self.stride + col;
        let lanes: [f32; LANES] = self.data[s..s + LANES].try_into().unwrap();
        f32x8::from(lanes)
    }

    fn pass(&self, g: &GBuffer, cur: &[f32], next: &mut [f32]) {
        let w = self.width;
        let view = g.view();
        // 1 / (2 · pixel size at depth z) = this / z.
        let scale_over_z = 1.0 / (2.0 * view.pixel_size(1.0));
        let spatial: [f32; 25] = std::array::from_fn(|k| {
            let (dx, dy) = ((k % 5) as f32 - 2.0, (k / 5) as f32 - 2.0);
            (-(dx * dx + dy * dy) / 4.5).exp()
        });
        next.par_chunks_mut(w).enumerate().for_each(|(y, out)| {
            let yy = y + PAD;
            for x0 in (0..w).step_by(LANES) {
                let end = (x0 + LANES).min(w);
                // Background keeps its value: most of a frame may see nothing.
                if (y * w + x0..y * w + end).all(|i| !g.covered(i)) {
                    out[x0..end].copy_from_slice(&cur[y * w + x0..y * w + end]);
                    continue;
                }
                let col = PAD + x0;
                let p = [0, 1, 2].map(|k| self.load(yy, k, col));
                let n = [3, 4, 5].map(|k| self.load(yy, k, col));
                // Pixels that see nothing have z = 0 and normal 0: no weight anywhere.
                let scale = f32x8::splat(scale_over_z) / p[2].max(f32x8::splat(1e-30));
                let (mut sum, mut weight) = (f32x8::ZERO, f32x8::ZERO);
                for (k, &spatial_k) in spatial.iter().enumerate() {
                    let (ty, tx) = (yy + k / 5 - PAD, col + k % 5 - PAD);
                    let q = [0, 1, 2].map(|c| self.load(ty, c, tx));
                    let nq = [3, 4, 5].map(|c| self.load(ty, c, tx));
                    let plane = dot([0, 1, 2].map(|c| q[c] - p[c]), n).abs() * scale;
                    let cos = dot(n, nq).max(f32x8::ZERO);
                    let (c2, pl2) = (cos * cos, plane * plane);
                    let c8 = (c2 * c2) * (c2 * c2);
                    let wt = f32x8::splat(spatial_k) * c8 / (f32x8::ONE + pl2 * (f32x8::ONE + pl2));
                    sum += self.load(ty, VALUE, tx) * wt;
                    weight += wt;
                }
                let smoothed = (sum / weight).to_array();
                let has_weight = weight.cmp_gt(f32x8::ZERO).to_array();
                for (j, o) in out[x0..end].iter_mut().enumerate() {
                    let i = y * w + x0 + j;
                    *o = if has_weight[j] != 0.0 && g.covered(i) {
                        smoothed[j]
                    } else {
                        cur[i]
                    };
                }
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::shapes::{plane_grid, uv_sphere};
    use crate::raster::Camera;
    use glam::Vec3;

    /// The filter one pixel at a time, as it was before it was vectorized.
    fn pixel_by_pixel(g: &GBuffer, values: &[f32], passes: u32) -> Vec<f32> {
        let view = g.view();
        let (w, h) = (g.width as i64, g.height as i64);
        let spatial: Vec<f32> = (-2..=2)
            .flat_map(|dy: i64| {
                (-2..=2).map(move |dx: i64| (-((dx * dx + dy * dy) as f32) / 4.5).exp())
            })
            .collect();
        let mut cur = values.to_vec();
        for _ in 0..passes {
            cur = (0..g.len())
                .into_par_iter()
                .with_min_len(1024)
                .map(|i| {
                    if !g.covered(i) {
                        return cur[i];
                    }
                    let (x, y) = (i as i64 % w, i as i64 / w);
                    let (p, n) = (g.view_position[i], g.view_normal[i]);
                    let scale = 1.0 / (2.0 * view.pixel_size(p.z));
                    let (mut sum, mut weight) = (0.0, 0.0);
                    for dy in -2..=2i64 {
                        for dx in -2..=2i64 {
                            let (qx, qy) = (x + dx, y + dy);
                            if qx < 0 || qy < 0 || qx >= w || qy >= h {
                                continue;
                            }
                            let j = (qy * w + qx) as usize;
                            if !g.covered(j) {
                                continue;
                            }
                            let plane = (g.view_position[j] - p).dot(n).abs() * scale;
                            let nn = n.dot(g.view_normal[j]).max(0.0).powi(8);
                            let wt = spatial[((dy + 2) * 5 + dx + 2) as usize] * nn
                                / (1.0 + plane * plane * (1.0 + plane * plane));
                            sum += cur[j] * wt;
                            weight += wt;
                        }
                    }
                    if weight > 0.0 {
                        sum / weight
                    } else {
                        cur[i]
                    }
                })
                .collect();
        }
        cur
    }

    /// The vectorized filter gives what the pixel-by-pixel loop gives, on a sphere over a plane
    /// (creases, depth edges, background, a row width that is not a multiple of eight).
    #[test]
    fn matches_the_pixel_by_pixel_filter() {
        let mut mesh = plane_grid(Vec3::ZERO, 4.0, 8);
        mesh.append(&uv_sphere(Vec3::new(0.0, 0.6, 0.0), 0.5, 24, 48));
        let camera = Camera {
            eye: Vec3::new(0.3, 1.0, 2.5),
            target: Vec3::new(0.0, 0.3, 0.0),
            up: Vec3::Y,
            fov_y_deg: 60.0,
        };
        let g = GBuffer::render(&mesh, &camera, 93, 61);
        let values: Vec<f32> = (0..g.len())
            .map(|i| {
                ((i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 40) as f32 / (1u64 << 24) as f32
            })
            .collect();
        let mut denoiser = EdgeAwareDenoiser::default();
        for passes in [1, 2] {
            let want = pixel_by_pixel(&g, &values, passes);
            let got = denoiser.run(&g, &values, passes);
            let worst = want
                .iter()
                .zip(&got)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0f32, f32::max);
            assert!(worst < 1e-5, "{passes} passes: differs by {worst}");
            let changed = values
                .iter()
                .zip(&got)
                .filter(|(a, b)| (*a - *b).abs() > 0.01)
                .count();
            assert!(
                changed > g.len() / 2,
                "the filter smooths: {changed} pixels changed"
            );
        }
    }
}
