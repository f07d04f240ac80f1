//! The high-frequency gather of [`super::ScreenAo`] (on its prepared state), eight receivers of a row at a time.
//!
//! Every pixel's sphere (per depth-peeled layer) is stored as four planes — centre x, y, z in
//! view space and radius — in rows padded by empty spheres (radius 0), so that the near block
//! of a group of eight receivers is, per neighbour offset and layer, four unaligned vector
//! loads with no bounds tests: the lanes are eight receivers side by side, and their eight
//! neighbours at one offset lie side by side too. The far samples share one offset pattern
//! per group, so they are window loads too (see [`PreparedScreen::sampled`]: scattered per-pixel
//! samples missed the cache one by one, and cost much more; BENCHMARKS.md, section "Image
//! space: GTAO and Shanmugam & Arikan, 2026-12-12", run D). The arithmetic is the scalar
//! method's, lane for lane (the sphere's cap by [`cap_occlusion_x8`]); the near block
//! multiplies visibilities instead of summing logarithms, which is the same product without a
//! logarithm per neighbour.
//!
//! A receiver's result depends only on its pixel (the groups are fixed eight-pixel spans of a
//! row and each group's sample pattern is seeded by its first pixel), so it is the same for any
//! number of threads.

use super::{PreparedScreen, HORIZON_SLACK, NEAR_PIXELS};
use crate::cap::cap_occlusion_x8;
use crate::lanes::{dot, LANES};
use crate::raster::gbuffer::{GBuffer, View};
use crate::sampling::{mix64, Rng};
use rayon::prelude::*;
use std::f32::consts::PI;
use wide::{f32x8, CmpGt, CmpLe, CmpLt};

/// Empty spheres beside the image on every side: the near block never leaves the arrays.
const PAD: usize = NEAR_PIXELS as usize;

/// Every pixel's occluder sphere, layer after layer, in padded structure-of-arrays form.
#[derive(Default)]
pub(super) struct SphereField {
    width: usize,
    height: usize,
    /// Floats per row of one plane: the image's width, `PAD` on the left and `PAD + LANES` on
    /// the right (so the last group's loads stay inside).
    stride: usize,
    /// Rows per layer: the image's height and `PAD` above and below.
    rows: usize,
    layers: usize,
    /// Row after row, layer after layer; each row is four planes of `stride` floats.
    data: Vec<f32>,
}

impl SphereField {
    /// Fills the field from depth-peeled G-buffers, reusing its allocation when the size
    /// stays: each pixel's sphere has the cross-section of half its footprint on the surface
    /// and sits tangent behind it (see the method's header); pixels that see nothing and the
    /// padding get radius 0.
    pub(super) fn fill(&mut self, layers: &[GBuffer], view: &View) {
        let g = &layers[0];
        let (w, h) = (g.width as usize, g.height as usize);
        self.width = w;
        self.height = h;
        self.stride = w + 2 * PAD + LANES;
        self.rows = h + 2 * PAD;
        self.layers = layers.len();
        let row_len = 4 * self.stride;
        self.data.resize(self.layers * self.rows * row_len, 0.0);
        let rows = self.rows;
        self.data
            .par_chunks_mut(row_len)
            .enumerate()
            .for_each(|(k, row)| {
                row.fill(0.0);
                let (l, yy) = (k / rows, k % rows);
                if yy < PAD || yy >= PAD + h {
                    return;
                }
                let layer = &layers[l];
                let (cx, rest) = row.split_at_mut(w + 2 * PAD + LANES);
                let (cy, rest) = rest.split_at_mut(w + 2 * PAD + LANES);
                let (cz, r) = rest.split_at_mut(w + 2 * PAD + LANES);
                let first = (yy - PAD) * w;
                for x in 0..w {
                    let i = first + x;
                    if !layer.covered(i) {
                        continue;
                    }
                    let p = layer.view_position[i];
                    let n = layer.view_normal[i];
                    let cos = n.dot(-p.normalize()).abs().max(0.25);
                    let radius = view.pixel_size(p.z) * (1.0 / (2.0 * PI * cos)).sqrt();
                    let c = p - n * radius;
                    (cx[PAD + x], cy[PAD + x], cz[PAD + x], r[PAD + x]) = (c.x, c.y, c.z, radius);
                }
            });
    }

    /// The spheres of row `y` (inside the image), columns `x..x + 8` of layer `l` as (centre
    /// x, y, z, radius); empty outside the stored area. Within `PAD` of the image (the near
    /// block) that is four unaligned loads.
    #[inline(always)]
    fn window(&self, l: usize, x: i64, y: usize) -> [f32x8; 4] {
        let row = (l * self.rows + y + PAD) * 4 * self.stride;
        let col = x + PAD as i64;
        if col < 0 || col as usize + LANES > self.stride {
            return self.window_clipped(row, col);
        }
        let start = row + col as usize;
        [0, 1, 2, 3].map(|k| {
            let s = start + k * self.stride;
            let lanes: [f32; LANES] = self.data[s..s + LANES].try_into().unwrap();
            f32x8::from(lanes)
        })
    }

    /// [`SphereField::window`] reaching beyond the padding (the all-pixels gather), lane by lane.
    #[cold]
    fn window_clipped(&self, row: usize, col: i64) -> [f32x8; 4] {
        [0, 1, 2, 3].map(|k| {
            let lanes = std::array::from_fn::<f32, LANES, _>(|j| {
                let c = col + j as i64;
                if c >= 0 && (c as usize) < self.stride {
                    self.data[row + k * self.stride + c as usize]
                } else {
                    0.0
                }
            });
            f32x8::from(lanes)
        })
    }
}

/// Eight receivers: view-space positions and normals, which lanes are covered pixels, and the
/// projected radius of `max_distance` in pixels.
pub(super) struct Group {
    pub(super) p: [f32x8; 3],
    pub(super) n: [f32x8; 3],
    pub(super) live: f32x8,
    r_px: [f32; LANES],
}

impl PreparedScreen {
    /// The occlusion of eight spheres (`to` their centres from the receivers, radii `r`) at
    /// normals `n`, where `live` and the centre lies within `√reach2`: the exact cap of
    /// ERRATA.md (or eq. 14 with `formula=eq14`).
    #[inline(always)]
    pub(super) fn sphere_occlusion_x8(
        &self,
        to: [f32x8; 3],
        r: f32x8,
        n: &[f32x8; 3],
        live: f32x8,
        reach2: f32x8,
    ) -> f32x8 {
        let zero = f32x8::ZERO;
        let height = dot(*n, to);
        let d2 = dot(to, to);
        let r2 = r * r;
        let reach = reach2;
        // Empty spheres, spheres out of reach, wholly below the horizon or around the
        // receiver add nothing.
        let mut live = live
            & r.cmp_gt(zero)
            & d2.cmp_lt(reach)
            & height.cmp_gt(-r * f32x8::splat(HORIZON_SLACK))
            & d2.cmp_gt(r2);
        if self.eq14 {
            live &= height.cmp_gt(zero);
        }
        if live.none() {
            return zero;
        }
        let d = d2.sqrt();
        let a = if self.eq14 {
            let (cos_b, s2) = (height / d, r2 / d2);
            f32x8::splat(2.0) * (f32x8::ONE - (f32x8::ONE - s2).max(zero).sqrt()) * cos_b.max(zero)
        } else {
            // cos²β > sin²α is h² > r²; below the horizon was ruled out, so the cap lies wholly
            // above it exactly where h > r, and then sin²α·cos β = r²·h/d³: one division.
            let whole = height.cmp_gt(r);
            let above = r2 * height / (d2 * d);
            if (whole | !live).all() {
                above
            } else {
                whole.blend(above, cap_occlusion_x8(height / d, r2 / d2))
            }
        };
        live.blend(a, zero)
    }

    /// The receivers of row `y`, columns `x0..x0 + 8`.
    pub(super) fn group(&self, g: &GBuffer, view: &View, x0: usize, y: usize) -> Group {
        let mut p = [[0.0f32; LANES]; 3];
        let mut n = [[0.0f32; LANES]; 3];
        let mut live = [0.0f32; LANES];
        let mut r_px = [0.0f32; LANES];
        let w = g.width as usize;
        for j in 0..LANES.min(w - x0) {
            let i = y * w + x0 + j;
            if !g.covered(i) {
                continue;
            }
            let (pi, ni) = (g.view_position[i], g.view_normal[i]);
            for k in 0..3 {
                p[k][j] = pi[k];
                n[k][j] = ni[k];
            }
            live[j] = f32::from_bits(u32::MAX);
            r_px[j] = self.radius / view.pixel_size(pi.z);
        }
        Group {
            p: p.map(f32x8::from),
            n: n.map(f32x8::from),
            live: f32x8::from(live),
            r_px,
        }
    }

    /// What one vector of sphere occlusions adds to the accumulated terms: visibilities
    /// multiplied (`hf_combine=multiply`) or occlusions summed.
    #[inline(always)]
    fn accumulate(&self, acc: f32x8, a: f32x8) -> f32x8 {
        if self.hf_multiply {
            acc * (f32x8::ONE - a.min(f32x8::splat(0.999)))
        } else {
            acc + a
        }
    }

    /// High-frequency occlusion of row `y`'s covered pixels into `out` (one value per pixel of
    /// the row; 0 where a pixel sees nothing).
    pub(super) fn high_frequency_row(
        &self,
        g: &GBuffer,
        view: &View,
        field: &SphereField,
        y: usize,
        out: &mut [f32],
    ) {
        let w = g.width as usize;
        for x0 in (0..w).step_by(LANES) {
            let group = self.group(g, view, x0, y);
            let lanes = LANES.min(w - x0);
            if group.live.none() {
                out[x0..x0 + lanes].fill(0.0);
                continue;
            }
            let occlusion = if self.samples == 0 {
                self.every_pixel(field, &group, x0, y)
            } else {
                self.near_and_sampled(field, &group, x0, y)
            };
            out[x0..x0 + lanes].copy_from_slice(&occlusion[..lanes]);
        }
    }

    /// The spheres of the block of pixels around each receiver where `inside(dx, dy, lane)`,
    /// offsets up to `extent`, every layer (the receiver's own first-layer sphere left out):
    /// the accumulated terms (a product of visibilities or a sum of occlusions).
    #[inline(always)]
    fn block(
        &self,
        field: &SphereField,
        group: &Group,
        x0: usize,
        y: usize,
        extent: i64,
        inside: impl Fn(i64, i64) -> f32x8,
    ) -> f32x8 {
        let mut acc = if self.hf_multiply {
            f32x8::ONE
        } else {
            f32x8::ZERO
        };
        let (x0, y) = (x0 as i64, y as i64);
        let reach2 = f32x8::splat(self.radius * self.radius);
        for dy in -extent..=extent {
            if y + dy < 0 || y + dy >= field.height as i64 {
                continue;
            }
            let row = (y + dy) as usize;
            for dx in -extent..=extent {
                let live = group.live & inside(dx, dy);
                if live.none() {
                    continue;
                }
                for l in 0..field.layers {
                    if l == 0 && dx == 0 && dy == 0 {
                        continue;
                    }
                    let [cx, cy, cz, r] = field.window(l, x0 + dx, row);
                    let to = [cx - group.p[0], cy - group.p[1], cz - group.p[2]];
                    let a = self.sphere_occlusion_x8(to, r, &group.n, live, reach2);
                    acc = self.accumulate(acc, a);
                }
            }
        }
        acc
    }

    /// The occlusion from the terms: `1 − product` or the sum.
    #[inline(always)]
    fn occlusion_of(&self, acc: f32x8) -> f32x8 {
        if self.hf_multiply {
            f32x8::ONE - acc
        } else {
            acc
        }
    }

    /// `samples=0`: every pixel whose centre lies within the projected r_far.
    fn every_pixel(&self, field: &SphereField, group: &Group, x0: usize, y: usize) -> [f32; LANES] {
        let r_px = f32x8::from(group.r_px);
        let extent = group.r_px.iter().fold(0.0f32, |m, &r| m.max(r)).ceil() as i64;
        let acc = self.block(field, group, x0, y, extent, |dx, dy| {
            f32x8::splat((dx * dx + dy * dy) as f32).cmp_le(r_px * r_px)
        });
        self.occlusion_of(acc).to_array()
    }

    /// The near block gathered exactly, then `samples` pixels per receiver stratified in
    /// log-radius beyond it (see the method's header).
    fn near_and_sampled(
        &self,
        field: &SphereField,
        group: &Group,
        x0: usize,
        y: usize,
    ) -> [f32; LANES] {
        // Each lane's near block shrinks where r_far projects to fewer pixels than it spans.
        let near: [f32; LANES] = group.r_px.map(|r| (NEAR_PIXELS as f32).min(r.floor()));
        let near_v = f32x8::from(near);
        let extent = near.iter().fold(0.0f32, |m, &r| m.max(r)) as i64;
        let acc = self.block(field, group, x0, y, extent, |dx, dy| {
            f32x8::splat(dx.abs().max(dy.abs()) as f32).cmp_le(near_v)
        });
        let far = self.sampled(field, group, x0, y, near_v);
        let occlusion = if self.hf_multiply {
            f32x8::ONE - acc * far.exp()
        } else {
            acc + far
        };
        group.live.blend(occlusion, f32x8::ZERO).to_array()
    }

    /// The far samples of the eight receivers (pixels `x0..x0 + 8` of row `y`, near blocks of
    /// half-width `near`), a receiver per lane: the area-weighted sums of their terms (log-
    /// visibilities, or occlusions).
    ///
    /// The eight receivers share one pattern of pixel offsets, drawn log-uniformly in radius
    /// between the smallest near block and the largest projected r_far of the group, so each
    /// sample is eight neighbouring spheres read with one window load instead of eight
    /// scattered ones (far samples otherwise miss the cache one by one). For every lane the
    /// estimate stays unbiased: samples beyond its own r_far add nothing (the reach test), and
    /// samples inside its own near block are left out, since the block counted them.
    #[inline(always)]
    fn sampled(
        &self,
        field: &SphereField,
        group: &Group,
        x0: usize,
        y: usize,
        near: f32x8,
    ) -> f32x8 {
        let live = group.live.to_array();
        let near_px = near.to_array();
        let (mut lo, mut hi) = (f32::INFINITY, 0.0f32);
        for j in 0..LANES {
            if live[j].to_bits() != 0 {
                lo = lo.min(near_px[j] + 0.5);
                hi = hi.max(group.r_px[j]);
            }
        }
        if hi <= lo {
            return f32x8::ZERO;
        }
        let mut rng = Rng::new(mix64(self.seed ^ 0x5a), (y * field.width + x0) as u64);
        let (turn, jitter) = (rng.next_f32(), rng.next_f32());
        let log_span = (hi / lo).ln();
        let step = log_span / self.samples as f32;
        // Sample k: radius lo·e^{(jitter + k)·step}, stepped by multiplication, and angle
        // 2π(turn + kφ), φ the golden ratio's fraction, from the per-evaluation table.
        let mut rho = lo * (jitter * step).exp();
        let ratio = step.exp();
        let (dir_y, dir_x) = (2.0 * PI * turn).sin_cos();
        let reach2 = f32x8::splat(self.radius * self.radius);
        let mut sum = f32x8::ZERO;
        for &[cos_k, sin_k] in &self.turns {
            let offset_x = (dir_x * cos_k - dir_y * sin_k) * rho;
            let offset_y = (dir_x * sin_k + dir_y * cos_k) * rho;
            let weight = rho * rho;
            rho *= ratio;
            // Every lane's sample pixel is floor(its centre + offset): the same whole offset.
            let (dx, dy) = (round_to_i64(offset_x), round_to_i64(offset_y));
            let row = y as i64 + dy;
            if row < 0 || row >= field.height as i64 {
                continue;
            }
            let ring = dx.abs().max(dy.abs()) as f32;
            let counted = group.live & f32x8::splat(ring).cmp_gt(near);
            if counted.none() {
                continue;
            }
            let mut acc = f32x8::ZERO;
            for l in 0..field.layers {
                let [cx, cy, cz, r] = field.window(l, x0 as i64 + dx, row as usize);
                let to = [cx - group.p[0], cy - group.p[1], cz - group.p[2]];
                let a = self.sphere_occlusion_x8(to, r, &group.n, counted, reach2);
                acc += if self.hf_multiply {
                    // ln 1 need not be exactly 0 in the polynomial: masked lanes add nothing.
                    counted.blend((f32x8::ONE - a.min(f32x8::splat(0.999))).ln(), f32x8::ZERO)
                } else {
                    a
                };
            }
            sum += acc * f32x8::splat(weight);
        }
        sum * f32x8::splat(2.0 * PI * log_span / self.samples as f32)
    }
}

/// `floor(v + 0.5)` without the library call `floor` is without SSE4.1.
#[inline(always)]
fn round_to_i64(v: f32) -> i64 {
    let t = v + 0.5;
    let i = t as i64;
    if (i as f32) > t {
        i - 1
    } else {
        i
    }
}

/// The turns 2π·frac(kφ) of samples k = 0..count (φ the golden ratio's fraction) as cosine
/// and sine.
pub(super) fn golden_turns(count: usize) -> Vec<[f32; 2]> {
    (0..count)
        .map(|k| {
            let angle = 2.0 * std::f64::consts::PI * (k as f64 * 0.618_033_988_749_894_9).fract();
            [angle.cos() as f32, angle.sin() as f32]
        })
        .collect()
}
