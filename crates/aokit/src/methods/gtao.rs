//! Ground-truth ambient occlusion (GTAO): horizon search on the depth buffer, with the
//! cosine-weighted slice integral in closed form.
//!
//! This work is based on: J. Jimenez, X. Wu, A. Pesce & A. Jarabo, "Practical Realtime
//! Strategies for Accurate Indirect Occlusion", SIGGRAPH 2016 course / Activision tech report
//! ATVI-TR-16-01 (beyond the report: today's engines' screen-space AO), following the structure of
//! Intel's XeGTAO (F. Cvetković 2021) for the slice set-up and distance falloff.
//!
//! Per pixel, with view-space position P, normal N and view vector V = −P/|P|, for each of
//! `slices` directions φ in the image (rotated per pixel by a hashed offset):
//! - the slice plane holds V and the image direction; N projected onto it has length |n_p| and
//!   signed angle n from V;
//! - `steps` samples per side along the direction, out to the projection of `max_distance`
//!   (quadratically spaced, at least 1.3 pixels out), give the horizon cosines
//!   `max cos(angle to V)` per side, each sample faded towards the tangent plane over the last
//!   `falloff` share of `max_distance` (so occluders beyond it count for nothing);
//! - the horizons h₀ ≤ 0 ≤ h₁, clamped to the hemisphere around n, give the slice's visibility in
//!   closed form (Jimenez et al. eq. 10): `|n_p|·¼·Σ_{h∈{h₀,h₁}} (cos n + 2h·sin n − cos(2h − n))`.
//!
//! Integrated over all slice angles this is the cosine-weighted visibility of eq. 1. With few
//! slices the plain average is not: on an open plane seen at 60°, two perpendicular slices give
//! 1.41 and 0.50. So by default (`normalize=1`) the sum is divided by the same slices' integral
//! with nothing occluding — exactly 1 on open surfaces, the same limit as slices grow, and far
//! less noise per pixel (measured in BENCHMARKS.md); `normalize=0` is the plain average.
//!
//! Falloff: 0.1 by default, not XeGTAO's 0.615 — eq. 1 with `max_distance` counts occluders up
//! to that distance at full weight, and the long fade made the demo view 3 % too bright (RMSE
//! against the reference at the medium preset: 0.077 with 0.615, 0.058 with 0.1).
//!
//! Options: `thickness` — the heuristic of Jimenez et al. §5: a sample below the current horizon
//! pulls it down by that blend (0 = the plain maximum), since thin occluders do not hide what lies
//! behind them; `multibounce` — an albedo for their cubic fit of interreflected occlusion
//! (0 = off, as eq. 1); `denoise` — passes of an edge-aware 5×5 filter guided by depth and normal.
//! Bent normals: the visibility-weighted mean of each slice's mid-horizon direction.
//!
//! Deviations: no temporal accumulation (each frame stands alone); background pixels never
//! occlude; `max_distance=inf` is replaced by a tenth of the scene's bounding-box diagonal, since a
//! screen-space search needs a radius. Results depend on the seed, never on the thread count.
//!
//! Implementation: eight pixels of a row run side by side in vector lanes (`wide::f32x8`, with
//! `sin n` and `cos(n ± π/2)` from `cos n` instead of trigonometry), and the taps read a
//! per-frame buffer of depth and normal side by side, the sample's position rebuilt on its
//! pixel-centre ray: a tap far along a slice is then one cache line rather than three.

use crate::error::{Error, Result};
use crate::mesh::Mesh;
use crate::method::{
    AoMethod, AoOutput, MethodInfo, ParamSpec, Params, Preset, Progress, ReceiverKind, Receivers,
    Scaling,
};
use crate::raster::denoise::EdgeAwareDenoiser;
use crate::raster::gbuffer::{self, screen_radius_default, GBuffer, View};
use crate::sampling::{mix64, Rng};
use crate::scene::Scene;
use glam::{Vec2, Vec3};
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::f32::consts::{FRAC_PI_2, PI};
use std::sync::Mutex;
use wide::{f32x8, CmpGe, CmpGt, CmpLe, CmpLt};

const PARAMS: &[ParamSpec] = &[
    ParamSpec {
        name: "max_distance",
        default: "inf",
        help: "occluders farther than this do not count (inf: a tenth of the scene's diagonal)",
    },
    ParamSpec {
        name: "slices",
        default: "2",
        help: "directions searched per pixel (1..=32)",
    },
    ParamSpec {
        name: "steps",
        default: "2",
        help: "samples per side of each direction (1..=64)",
    },
    ParamSpec {
        name: "falloff",
        default: "0.1",
        help: "share of max_distance over which occluders fade out (XeGTAO uses 0.615)",
    },
    ParamSpec {
        name: "thickness",
        default: "0",
        help: "thickness heuristic: blend towards lower samples (0 = off, < 1)",
    },
    ParamSpec {
        name: "multibounce",
        default: "0",
        help: "albedo for the multi-bounce fit (0 = off)",
    },
    ParamSpec {
        name: "denoise",
        default: "1",
        help: "passes of the edge-aware 5x5 filter (0 = off)",
    },
    ParamSpec {
        name: "normalize",
        default: "1",
        help: "1: divide by the same slices' open-hemisphere integral (exactly 1 when nothing occludes); 0: by the slice count",
    },
    ParamSpec {
        name: "seed",
        default: "0",
        help: "seed of the per-pixel rotation pattern",
    },
];

pub static INFO: MethodInfo = MethodInfo {
    name: "gtao",
    title: "Ground-truth ambient occlusion: horizon search in screen space (Jimenez et al.)",
    paper: "Jimenez, Wu, Pesce & Jarabo 2016, ATVI-TR-16-01 (beyond the report)",
    receivers: &[ReceiverKind::Pixels],
    params: PARAMS,
    presets: &[
        Preset {
            name: "low",
            params: "slices=1,steps=2",
            compare: true,
        },
        Preset {
            name: "medium",
            params: "slices=2,steps=2",
            compare: true,
        },
        Preset {
            name: "high",
            params: "slices=3,steps=3",
            compare: true,
        },
        Preset {
            name: "ultra",
            params: "slices=9,steps=3",
            compare: false,
        },
        Preset {
            name: "medium-raw",
            params: "slices=2,steps=2,denoise=0",
            compare: false,
        },
    ],
    inter_object: false,
    survey: None,
    complexity: "O(s_x s_y)",
    scaling: Scaling::Pixels,
};

/// The GTAO method.
pub struct GtaoAo {
    pub max_distance: f32,
    pub slices: u32,
    pub steps: u32,
    pub falloff: f32,
    pub thickness: f32,
    pub multibounce: f32,
    pub denoise: u32,
    pub normalize: bool,
    pub seed: u64,
    mesh: Option<Mesh>,
    radius: f32,
    /// Per pixel view depth (0 where nothing is seen) and view-space normal, refilled each
    /// frame and kept between frames.
    surfaces: Mutex<Vec<[f32; 4]>>,
    /// The denoise filter's scratch, kept between frames.
    denoiser: Mutex<EdgeAwareDenoiser>,
}

impl GtaoAo {
    pub fn from_params(p: &Params) -> Result<Self> {
        let max_distance = p.get_f32("max_distance", PARAMS)?;
        if max_distance <= 0.0 {
            return Err(Error::parameter("max_distance must be positive"));
        }
        let slices = p.get_u64("slices", PARAMS)?;
        let steps = p.get_u64("steps", PARAMS)?;
        if !(1..=32).contains(&slices) || !(1..=64).contains(&steps) {
            return Err(Error::parameter(
                "slices must be in 1..=32 and steps in 1..=64",
            ));
        }
        let falloff = p.get_f32("falloff", PARAMS)?;
        if !(falloff > 0.0 && falloff <= 1.0) {
            return Err(Error::parameter("falloff must be in (0, 1]"));
        }
        let thickness = p.get_f32("thickness", PARAMS)?;
        if !(0.0..1.0).contains(&thickness) {
            return Err(Error::parameter("thickness must be in [0, 1)"));
        }
        let multibounce = p.get_f32("multibounce", PARAMS)?;
        if !(0.0..=1.0).contains(&multibounce) {
            return Err(Error::parameter(
                "multibounce (an albedo) must be in [0, 1]",
            ));
        }
        let denoise = p.get_u64("denoise", PARAMS)?;
        if denoise > 8 {
            return Err(Error::parameter("denoise must be in 0..=8"));
        }
        let normalize = match p.get_u64("normalize", PARAMS)? {
            0 => false,
            1 => true,
            _ => return Err(Error::parameter("normalize must be 0 or 1")),
        };
        Ok(GtaoAo {
            normalize,
            max_distance,
            slices: slices as u32,
            steps: steps as u32,
            falloff,
            thickness,
            multibounce,
            denoise: denoise as u32,
            seed: p.get_u64("seed", PARAMS)?,
            mesh: None,
            radius: max_distance,
            surfaces: Mutex::new(Vec::new()),
            denoiser: Mutex::new(EdgeAwareDenoiser::default()),
        })
    }

    /// Visibility and bent normal (view space) of the pixels of row `y` from column `x0`, eight
    /// side by side in the lanes (fewer at the row's end), into `vis` and `bent`.
    fn pixels_x8(
        &self,
        surfaces: &[[f32; 4]],
        view: &View,
        (x0, y): (usize, usize),
        vis: &mut [f32],
        bent: &mut [Vec3],
    ) {
        let (w, h) = (view.width as usize, view.height as usize);
        let tangent = TangentPlanes::new(view);
        let lanes = LANES.min(w - x0);
        let mut p = [[0.0, 0.0, 1.0f32]; LANES];
        let mut n = [[0.0, 0.0, -1.0f32]; LANES];
        let mut live = [0.0f32; LANES];
        let mut jitter = [[0.0f32; LANES]; 2];
        for j in 0..lanes {
            let i = y * w + x0 + j;
            let [z, nx, ny, nz] = surfaces[i];
            if z > 0.0 {
                p[j] = tangent.centre(x0 + j, y, z);
                n[j] = [nx, ny, nz];
                live[j] = f32::from_bits(u32::MAX);
                let mut rng = Rng::new(mix64(self.seed), i as u64);
                jitter[0][j] = rng.next_f32();
                jitter[1][j] = rng.next_f32();
            }
        }
        let live = f32x8::from(live);
        let jitter = jitter.map(f32x8::from);
        if live.none() {
            vis[..lanes].fill(1.0);
            bent[..lanes].fill(Vec3::ZERO);
            return;
        }
        let p = planes(&p);
        let n = planes(&n);
        let p_len = dot(p, p).sqrt();
        let v = p.map(|c| -c / p_len);
        let (zero, one, splat) = (f32x8::ZERO, f32x8::ONE, f32x8::splat);
        let centre = [
            f32x8::from(std::array::from_fn::<f32, LANES, _>(|j| {
                (x0 + j) as f32 + 0.5
            })),
            splat(y as f32 + 0.5),
        ];
        let r = self.radius;
        // r / pixel_size(z), pixel_size(z) = 2·half.y·z / height.
        let r_px = splat(r * h as f32 / (2.0 * view.half.y)) / p[2];
        let falloff_range = self.falloff * r;
        let falloff_mul = splat(-1.0 / falloff_range);
        let falloff_add = splat((r - falloff_range) / falloff_range + 1.0);
        let min_s = splat(1.3) / r_px.max(splat(1e-6));
        let mut visibility = zero;
        let mut open = zero;
        let mut bent_sum = [zero; 3];
        for s in 0..self.slices {
            let phi = (splat(s as f32) + jitter[0]) * splat(PI / self.slices as f32);
            let (sin_phi, cos_phi) = phi.sin_cos();
            let omega = [cos_phi, -sin_phi]; // image y points down
            let dir_v = cos_phi * v[0] + sin_phi * v[1];
            let ortho = [
                cos_phi - v[0] * dir_v,
                sin_phi - v[1] * dir_v,
                -v[2] * dir_v,
            ];
            let axis = normalize_or_zero(cross(ortho, v));
            let n_axis = dot(n, axis);
            let projected = [0, 1, 2].map(|k| n[k] - axis[k] * n_axis);
            let len = dot(projected, projected).sqrt();
            let slice_live = live & len.cmp_ge(splat(1e-6));
            if slice_live.none() {
                continue;
            }
            let sign = dot(ortho, projected).cmp_lt(zero).blend(-one, one);
            let cos_n = (dot(projected, v) / len.max(splat(1e-6)))
                .max(-one)
                .min(one);
            let ang_n = fast_acos_x8(cos_n) * sign;
            // sin n and cos(n ± π/2) without trigonometry: n = ±acos(cos n).
            let sin_n = (one - cos_n * cos_n).max(zero).sqrt() * sign;
            let low = [-sin_n, sin_n];
            let mut horizon = low;
            for side in 0..2 {
                let toward = if side == 0 { one } else { -one };
                for k in 0..self.steps {
                    let t = (splat(k as f32) + jitter[1]) * splat(1.0 / self.steps as f32);
                    let reach = (t * t + min_s) * r_px * toward;
                    let q = [centre[0] + omega[0] * reach, centre[1] + omega[1] * reach];
                    // The samples march outwards: once outside the image, a lane stays out.
                    let inside = slice_live
                        & q[0].cmp_ge(zero)
                        & q[1].cmp_ge(zero)
                        & q[0].cmp_lt(splat(w as f32))
                        & q[1].cmp_lt(splat(h as f32));
                    if inside.none() {
                        break;
                    }
                    let (qx, qy) = (q[0].to_array(), q[1].to_array());
                    let inside_mask = inside.to_array();
                    let mut sp = [[0.0f32; 3]; LANES];
                    let mut sn = [[0.0f32; 3]; LANES];
                    let mut found = [0.0f32; LANES];
                    for j in 0..lanes {
                        if inside_mask[j] == 0.0 {
                            continue;
                        }
                        // Non-negative inside the image, so truncation is the floor.
                        let (sx, sy) = (qx[j] as usize, qy[j] as usize);
                        let [z, nx, ny, nz] = surfaces[sy * w + sx];
                        if z > 0.0 {
                            sp[j] = tangent.centre(sx, sy, z);
                            sn[j] = [nx, ny, nz];
                            found[j] = f32::from_bits(u32::MAX);
                        }
                    }
                    let found = f32x8::from(found);
                    if found.none() {
                        continue;
                    }
                    // The sample's surface is the pixel's, taken where the exact sub-pixel ray
                    // on the slice line meets that pixel's tangent plane: the snapped pixel
                    // centre lies off the slice plane, and at grazing angles its direction from
                    // P differs wildly from the slice's (an open plane would occlude itself).
                    let s_pos = tangent.meet(q, planes(&sp), planes(&sn));
                    let delta = [0, 1, 2].map(|k| s_pos[k] - p[k]);
                    let dist = dot(delta, delta).sqrt();
                    let valid = found & dist.cmp_gt(zero);
                    let c = dot(delta, v) / dist;
                    let weight = (dist * falloff_mul + falloff_add).max(zero).min(one);
                    let shc = low[side] + (c - low[side]) * weight;
                    let higher = shc.cmp_gt(horizon[side]);
                    let next = if self.thickness > 0.0 {
                        let thinned = horizon[side] + (shc - horizon[side]) * splat(self.thickness);
                        higher.blend(shc, thinned.max(low[side]))
                    } else {
                        higher.blend(shc, horizon[side])
                    };
                    horizon[side] = valid.blend(next, horizon[side]);
                }
            }
            let half_pi = splat(FRAC_PI_2);
            let h1 = ang_n + (fast_acos_x8(horizon[0]) - ang_n).min(half_pi);
            let h0 = ang_n + (-fast_acos_x8(horizon[1]) - ang_n).max(-half_pi);
            let arc = |hh: f32x8| {
                splat(0.25) * (cos_n + splat(2.0) * hh * sin_n - (splat(2.0) * hh - ang_n).cos())
            };
            let local = slice_live.blend(len * (arc(h0) + arc(h1)), zero);
            visibility += local;
            // The same slice with nothing above the tangent plane: h = n ∓ π/2.
            open += slice_live.blend(len * (cos_n + ang_n * sin_n), zero);
            let (sin_mid, cos_mid) = (splat(0.5) * (h0 + h1)).sin_cos();
            let ortho_unit = normalize_or_zero(ortho);
            for k in 0..3 {
                bent_sum[k] += (v[k] * cos_mid + ortho_unit[k] * sin_mid) * local;
            }
        }
        let norm = if self.normalize {
            open.cmp_gt(zero).blend(open, splat(self.slices as f32))
        } else {
            splat(self.slices as f32)
        };
        let mut result = (visibility / norm).max(zero).min(one);
        if self.multibounce > 0.0 {
            let rho = self.multibounce;
            let a = splat(2.0404 * rho - 0.3324);
            let b = splat(-4.7951 * rho + 0.6417);
            let c = splat(2.7552 * rho + 0.6903);
            result = result
                .max(((result * a + b) * result + c) * result)
                .min(one);
        }
        let result = live.blend(result, one).to_array();
        let bent_unit = normalize_or_zero(bent_sum).map(|c| live.blend(c, zero).to_array());
        for j in 0..lanes {
            vis[j] = result[j];
            bent[j] = Vec3::new(bent_unit[0][j], bent_unit[1][j], bent_unit[2][j]);
        }
    }
}

/// Pixels per vector: eight of a row side by side.
const LANES: usize = 8;

/// Eight 3-vectors as three planes of lanes.
#[inline(always)]
fn planes(v: &[[f32; 3]; LANES]) -> [f32x8; 3] {
    [0, 1, 2].map(|k| f32x8::from(std::array::from_fn::<f32, LANES, _>(|j| v[j][k])))
}

#[inline(always)]
fn dot(a: [f32x8; 3], b: [f32x8; 3]) -> f32x8 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[inline(always)]
fn cross(a: [f32x8; 3], b: [f32x8; 3]) -> [f32x8; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// Unit vectors, zero where the length is zero.
#[inline(always)]
fn normalize_or_zero(a: [f32x8; 3]) -> [f32x8; 3] {
    let len = dot(a, a).sqrt();
    let nonzero = len.cmp_gt(f32x8::ZERO);
    a.map(|c| nonzero.blend(c / len, f32x8::ZERO))
}

/// `acos` to within 7·10⁻⁵ rad (Abramowitz & Stegun 4.4.45, a cubic in |x| times √(1 − |x|)),
/// cheaper than `wide`'s; GTAO calls it three times per slice.
#[inline(always)]
fn fast_acos_x8(x: f32x8) -> f32x8 {
    let a = x.abs().min(f32x8::ONE);
    let poly = ((f32x8::splat(-0.018_729_3) * a + f32x8::splat(0.074_261_0)) * a
        - f32x8::splat(0.212_114_4))
        * a
        + f32x8::splat(1.570_728_8);
    let r = poly * (f32x8::ONE - a).sqrt();
    x.cmp_ge(f32x8::ZERO).blend(r, f32x8::PI - r)
}

/// Where view rays through continuous pixel positions meet tangent planes.
struct TangentPlanes {
    /// Pixel to image-plane coordinates at depth 1: `x·scale.x − half.x`, `half.y − y·scale.y`.
    scale: Vec2,
    half: Vec2,
}

impl TangentPlanes {
    /// The view-space point at depth `z` on the ray through pixel (`x`, `y`)'s centre: the
    /// G-buffer resolves every pixel there, so this is its `view_position` up to rounding.
    #[inline(always)]
    fn centre(&self, x: usize, y: usize, z: f32) -> [f32; 3] {
        [
            ((x as f32 + 0.5) * self.scale.x - self.half.x) * z,
            (self.half.y - (y as f32 + 0.5) * self.scale.y) * z,
            z,
        ]
    }

    fn new(view: &View) -> TangentPlanes {
        TangentPlanes {
            scale: Vec2::new(
                2.0 * view.half.x / view.width as f32,
                2.0 * view.half.y / view.height as f32,
            ),
            half: view.half,
        }
    }

    /// The points where the view rays through `q` meet the planes through `s` with normals
    /// `n` (view space); `s` itself where a ray runs nearly along its plane or the meeting
    /// point lies far from `s`.
    #[inline(always)]
    fn meet(&self, q: [f32x8; 2], s: [f32x8; 3], n: [f32x8; 3]) -> [f32x8; 3] {
        let splat = f32x8::splat;
        let dir = [
            q[0] * splat(self.scale.x) - splat(self.half.x),
            splat(self.half.y) - q[1] * splat(self.scale.y),
            f32x8::ONE,
        ];
        let denom = dot(dir, n);
        let t = dot(s, n) / denom;
        // NaN fails every test and keeps `s`.
        let ok = denom.abs().cmp_ge(splat(1e-3) * dot(dir, dir).sqrt())
            & t.cmp_gt(f32x8::ZERO)
            & (t - s[2]).abs().cmp_le(splat(0.5) * s[2]);
        [0, 1, 2].map(|k| ok.blend(dir[k] * t, s[k]))
    }
}

impl AoMethod for GtaoAo {
    fn info(&self) -> &MethodInfo {
        &INFO
    }

    fn params(&self) -> BTreeMap<String, String> {
        BTreeMap::from([
            ("max_distance".into(), self.radius.to_string()),
            ("slices".into(), self.slices.to_string()),
            ("steps".into(), self.steps.to_string()),
            ("falloff".into(), self.falloff.to_string()),
            ("thickness".into(), self.thickness.to_string()),
            ("multibounce".into(), self.multibounce.to_string()),
            ("denoise".into(), self.denoise.to_string()),
            ("normalize".into(), (self.normalize as u8).to_string()),
            ("seed".into(), self.seed.to_string()),
        ])
    }

    fn prepare(&mut self, scene: &Scene) -> Result<()> {
        let mesh = scene.world_mesh();
        self.radius = screen_radius_default(self.max_distance, &mesh);
        self.mesh = Some(mesh);
        Ok(())
    }

    fn memory_bytes(&self) -> usize {
        0
    }

    fn evaluate(&self, receivers: &Receivers, progress: Progress) -> Result<AoOutput> {
        let g = gbuffer::for_pixels("gtao", self.mesh.as_ref(), receivers)?;
        Ok(self.evaluate_gbuffer(&g, progress))
    }
}

impl GtaoAo {
    /// GTAO on a G-buffer already rendered (what a renderer would hand over each frame).
    pub fn evaluate_gbuffer(&self, g: &GBuffer, progress: Progress) -> AoOutput {
        let view = g.view();
        let w = g.width as usize;
        // Depth and normal side by side: a tap far along a slice then costs one cache line
        // instead of one in each of the G-buffer's triangle, position and normal arrays.
        // A poisoned lock only means another frame panicked; the buffer is refilled anyway.
        let mut surfaces = self.surfaces.lock().unwrap_or_else(|e| e.into_inner());
        surfaces.resize(g.len(), [0.0; 4]);
        surfaces.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
            for (x, out) in row.iter_mut().enumerate() {
                let i = y * w + x;
                *out = if g.covered(i) {
                    let n = g.view_normal[i];
                    [g.view_position[i].z, n.x, n.y, n.z]
                } else {
                    [0.0; 4]
                };
            }
        });
        let mut visibility = vec![1.0f32; g.len()];
        let mut bent = vec![Vec3::ZERO; g.len()];
        visibility
            .par_chunks_mut(w)
            .zip(bent.par_chunks_mut(w))
            .enumerate()
            .for_each(|(y, (vis_row, bent_row))| {
                for x0 in (0..w).step_by(LANES) {
                    let end = (x0 + LANES).min(w);
                    self.pixels_x8(
                        &surfaces,
                        &view,
                        (x0, y),
                        &mut vis_row[x0..end],
                        &mut bent_row[x0..end],
                    );
                }
                for b in bent_row.iter_mut() {
                    *b = view.right * b.x + view.up * b.y + view.forward * b.z;
                }
            });
        progress(g.len() as u64);
        if self.denoise > 0 {
            let mut denoiser = self.denoiser.lock().unwrap_or_else(|e| e.into_inner());
            visibility = denoiser.run(g, &visibility, self.denoise);
        }
        AoOutput {
            visibility,
            std_error: None,
            bent_normals: Some(bent),
            covered: Some((0..g.len()).map(|i| g.covered(i)).collect()),
            rays: 0,
            sh_transfer: None,
            radiance: None,
        }
    }
}

#[cfg(test)]
mod tests {
    use wide::f32x8;

    #[test]
    fn fast_acos_is_within_its_bound() {
        for k in 0..=250 {
            let x: [f32; 8] = std::array::from_fn(|j| (8 * k + j).min(2000) as f32 / 1000.0 - 1.0);
            let got = super::fast_acos_x8(f32x8::from(x)).to_array();
            for j in 0..8 {
                let err = (got[j] - x[j].acos()).abs();
                assert!(err < 1e-4, "acos({}): error {err}", x[j]);
            }
        }
    }
}
