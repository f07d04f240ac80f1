//! The high-frequency gather of [`super::ScreenAo`], eight receivers of a row at a time.
//!
//! Every pixel's sphere (per depth-peeled layer) is stored as four planes — centre x, y, z in
//! view space and radius — in rows padded by empty spheres (radius 0), so that the near block
//! of a group of eight receivers is, per neighbour offset and layer, four unaligned vector
//! loads with no bounds tests: the lanes are eight receivers side by side, and their eight
//! neighbours at one offset lie side by side too. The scattered far samples are loaded lane
//! by lane but evaluated eight at a time. The arithmetic is the scalar method's, lane for lane
//! (the sphere's cap by [`cap_occlusion_x8`]); the near block multiplies visibilities instead
//! of summing logarithms, which is the same product without a logarithm per neighbour.
//!
//! A receiver's result depends only on its pixel (the groups are fixed eight-pixel spans of a
//! row and each lane's sample pattern is seeded by its pixel), so it is the same for any
//! number of threads.

use super::{ScreenAo, HORIZON_SLACK, NEAR_PIXELS};
use crate::cap::cap_occlusion_x8;
use crate::raster::gbuffer::{GBuffer, View};
use crate::sampling::{mix64, Rng};
use glam::Vec2;
use rayon::prelude::*;
use std::f32::consts::PI;
use wide::{f32x8, CmpGe, CmpGt, CmpLe, CmpLt};

/// Receivers per group, the vector width.
const LANES: usize = 8;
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

    /// Where row `y` (image rows, −PAD..height+PAD) of layer `l` starts, if it is stored.
    #[inline(always)]
    fn row(&self, l: usize, y: i64) -> Option<usize> {
        let yy = y + PAD as i64;
        (yy >= 0 && (yy as usize) < self.rows)
            .then(|| (l * self.rows + yy as usize) * 4 * self.stride)
    }

    /// The spheres of row `y`, columns `x..x + 8` of layer `l` as (centre x, y, z, radius);
    /// empty where outside the stored area.
    #[inline(always)]
    fn window(&self, l: usize, x: i64, y: i64) -> [f32x8; 4] {
        let Some(base) = self.row(l, y) else {
            return [f32x8::ZERO; 4];
        };
        let col = x + PAD as i64;
        let plane = |k: usize| -> f32x8 {
            let start = base + k * self.stride;
            if col >= 0 && col as usize + LANES <= self.stride {
                let s = start + col as usize;
                let lanes: [f32; LANES] = self.data[s..s + LANES].try_into().unwrap();
                f32x8::from(lanes)
            } else {
                let mut lanes = [0.0; LANES];
                for (j, v) in lanes.iter_mut().enumerate() {
                    let c = col + j as i64;
                    if c >= 0 && (c as usize) < self.stride {
                        *v = self.data[start + c as usize];
                    }
                }
                f32x8::from(lanes)
            }
        };
        [plane(0), plane(1), plane(2), plane(3)]
    }

    /// The sphere of pixel (`x`, `y`), inside the image, of layer `l`.
    #[inline(always)]
    fn sphere(&self, l: usize, x: usize, y: usize) -> [f32; 4] {
        let s = (l * self.rows + y + PAD) * 4 * self.stride + PAD + x;
        [0, 1, 2, 3].map(|k| self.data[s + k * self.stride])
    }
}

/// Eight receivers: view-space positions and normals, which lanes are covered pixels, and the
/// projected radius of `max_distance` in pixels.
struct Group {
    p: [f32x8; 3],
    n: [f32x8; 3],
    live: f32x8,
    r_px: [f32; LANES],
}

impl ScreenAo {
    /// The occlusion of eight spheres (`to` their centres from the receivers, radii `r`) at
    /// normals `n`, where `live`; what [`ScreenAo::sphere_occlusion`] gives lane by lane.
    #[inline(always)]
    fn sphere_occlusion_x8(&self, to: [f32x8; 3], r: f32x8, n: &[f32x8; 3], live: f32x8) -> f32x8 {
        let zero = f32x8::ZERO;
        let height = n[0] * to[0] + n[1] * to[1] + n[2] * to[2];
        let d2 = to[0] * to[0] + to[1] * to[1] + to[2] * to[2];
        let r2 = r * r;
        let reach = f32x8::splat(self.radius * self.radius);
        // Empty spheres, spheres beyond r_far, wholly below the horizon or around the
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
        let cos_b = height / d2.sqrt();
        let s2 = r2 / d2;
        let a = if self.eq14 {
            f32x8::splat(2.0) * (f32x8::ONE - (f32x8::ONE - s2).max(zero).sqrt()) * cos_b.max(zero)
        } else {
            let whole = (cos_b * cos_b).cmp_gt(s2);
            let above = s2 * cos_b.max(zero);
            if (whole | !live).all() {
                above
            } else {
                whole.blend(above, cap_occlusion_x8(cos_b, s2))
            }
        };
        live.blend(a, zero)
    }

    /// The receivers of row `y`, columns `x0..x0 + 8`.
    fn group(&self, g: &GBuffer, view: &View, x0: usize, y: usize) -> Group {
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
        for dy in -extent..=extent {
            if y + dy < 0 || y + dy >= field.height as i64 {
                continue;
            }
            for dx in -extent..=extent {
                let live = group.live & inside(dx, dy);
                if live.none() {
                    continue;
                }
                for l in 0..field.layers {
                    if l == 0 && dx == 0 && dy == 0 {
                        continue;
                    }
                    let [cx, cy, cz, r] = field.window(l, x0 + dx, y + dy);
                    let to = [cx - group.p[0], cy - group.p[1], cz - group.p[2]];
                    acc = self.accumulate(acc, self.sphere_occlusion_x8(to, r, &group.n, live));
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
        let near_part = acc.to_array();
        let live = group.live.to_array();
        let mut out = [0.0; LANES];
        for j in 0..LANES {
            if live[j].to_bits() == 0 {
                continue;
            }
            let far = self.sampled(field, group, x0 + j, y, j, near[j]);
            out[j] = if self.hf_multiply {
                1.0 - near_part[j] * far.exp()
            } else {
                near_part[j] + far
            };
        }
        out
    }

    /// Lane `j`'s far samples (pixel `x`, `y`): the area-weighted sum of their terms (log-
    /// visibilities, or occlusions), eight samples at a time.
    #[inline(always)]
    fn sampled(
        &self,
        field: &SphereField,
        group: &Group,
        x: usize,
        y: usize,
        j: usize,
        near: f32,
    ) -> f32 {
        let (lo, hi) = (near + 0.5, group.r_px[j]);
        if hi <= lo {
            return 0.0;
        }
        let (w, h) = (field.width as f32, field.height as f32);
        let i = y * field.width + x;
        let mut rng = Rng::new(mix64(self.seed ^ 0x5a), i as u64);
        let (turn, jitter) = (rng.next_f32(), rng.next_f32());
        let log_span = (hi / lo).ln();
        let step = log_span / self.samples as f32;
        let centre = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
        let dir = Vec2::from_angle(2.0 * PI * turn);
        let splat = |k: usize, v: &[f32x8; 3]| f32x8::splat(v[k].as_array_ref()[j]);
        let p = [0, 1, 2].map(|k| splat(k, &group.p));
        let n = [0, 1, 2].map(|k| splat(k, &group.n));
        let mut sum = f32x8::ZERO;
        for k0 in (0..self.samples as usize).step_by(LANES) {
            // Sample k: radius lo·e^{(jitter + k)·step}, angle 2π(turn + kφ), φ the golden
            // ratio's fraction; the turns come from the per-evaluation table.
            let k = f32x8::from(std::array::from_fn::<f32, LANES, _>(|m| (k0 + m) as f32));
            let rho = f32x8::splat(lo) * ((k + jitter) * step).exp();
            let [cos_k, sin_k] = self.turns[k0 / LANES];
            let dx = f32x8::splat(dir.x) * cos_k - f32x8::splat(dir.y) * sin_k;
            let dy = f32x8::splat(dir.x) * sin_k + f32x8::splat(dir.y) * cos_k;
            let qx = f32x8::splat(centre.x) + dx * rho;
            let qy = f32x8::splat(centre.y) + dy * rho;
            let counted = k.cmp_lt(f32x8::splat(self.samples as f32));
            let on_image = qx.cmp_ge(f32x8::ZERO)
                & qy.cmp_ge(f32x8::ZERO)
                & qx.cmp_lt(f32x8::splat(w))
                & qy.cmp_lt(f32x8::splat(h));
            let candidates = (counted & on_image).move_mask();
            if candidates == 0 {
                continue;
            }
            // Lane by lane: the pixel (a cast floors the non-negative coordinates; `floor`
            // itself is a library call per lane without SSE4.1), skipped where the near block
            // already gathered it exactly.
            let (qx, qy) = (qx.to_array(), qy.to_array());
            let mut pixels = [(0usize, 0usize); LANES];
            let mut live_lanes = [0.0f32; LANES];
            for m in 0..LANES {
                if candidates & (1 << m) == 0 {
                    continue;
                }
                let (px, py) = (qx[m] as usize, qy[m] as usize);
                if px.abs_diff(x).max(py.abs_diff(y)) as f32 > near {
                    pixels[m] = (px, py);
                    live_lanes[m] = f32::from_bits(u32::MAX);
                }
            }
            let live = f32x8::from(live_lanes);
            let mask = live.move_mask();
            if mask == 0 {
                continue;
            }
            let mut acc = f32x8::ZERO;
            for l in 0..field.layers {
                let mut s = [[0.0f32; LANES]; 4];
                for m in 0..LANES {
                    if mask & (1 << m) != 0 {
                        let v = field.sphere(l, pixels[m].0, pixels[m].1);
                        for c in 0..4 {
                            s[c][m] = v[c];
                        }
                    }
                }
                let [cx, cy, cz, r] = s.map(f32x8::from);
                let a = self.sphere_occlusion_x8([cx - p[0], cy - p[1], cz - p[2]], r, &n, live);
                acc += if self.hf_multiply {
                    // ln 1 need not be exactly 0 in the polynomial: masked lanes add nothing.
                    live.blend((f32x8::ONE - a.min(f32x8::splat(0.999))).ln(), f32x8::ZERO)
                } else {
                    a
                };
            }
            sum += acc * rho * rho;
        }
        sum.reduce_add() * 2.0 * PI * log_span / self.samples as f32
    }
}

/// The turns 2π·frac(kφ) of samples k = 0..count (φ the golden ratio's fraction) as cosines
/// and sines, eight samples per entry.
pub(super) fn golden_turns(count: usize) -> Vec<[f32x8; 2]> {
    (0..count.div_ceil(LANES))
        .map(|e| {
            let angle = |m: usize| {
                let k = (e * LANES + m) as f64;
                2.0 * std::f64::consts::PI * (k * 0.618_033_988_749_894_9).fract()
            };
            [
                f32x8::from(std::array::from_fn::<f32, LANES, _>(|m| {
                    angle(m).cos() as f32
                })),
                f32x8::from(std::array::from_fn::<f32, LANES, _>(|m| {
                    angle(m).sin() as f32
                })),
            ]
        })
        .collect()
}
