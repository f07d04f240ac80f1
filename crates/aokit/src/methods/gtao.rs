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
//! less noise per pixel (measured in BENCHMARKS.md, section "Image space: GTAO and Shanmugam &
//! Arikan, 2026-12-12"); `normalize=0` is the plain average.
//!
//! Falloff: 0.1 by default, not XeGTAO's 0.615 — eq. 1 with `max_distance` counts occluders up
//! to that distance at full weight, and the long fade made the demo view too bright, with a
//! larger error against the reference at the medium preset (BENCHMARKS.md, section "Image
//! space: GTAO and Shanmugam & Arikan, 2026-12-12").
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
//! Far taps read coarser levels of that buffer (`mips`, 4 by default; XeGTAO's depth MIP chain
//! and its sampling offset of 3.3, see `SurfaceLevels`), which stay in cache. Measured on the
//! close demo view, the levels cost only a little accuracy at the medium and high presets
//! (BENCHMARKS.md, section "Image space: GTAO and Shanmugam & Arikan, 2026-12-12", run E).
//!
//! # Example
//!
//! A ball resting on a floor, seen from above and aside: the pixels of the floor next to the
//! ball are darker than those far from it.
//!
//! ```
//! use aokit::method::{no_progress, Params, Receivers};
//! use aokit::{mesh::shapes, raster::Camera, registry, scene::Scene};
//! use glam::Vec3;
//!
//! let floor = shapes::plane_grid(Vec3::ZERO, 2.0, 16);
//! let ball = shapes::uv_sphere(Vec3::new(0.0, 0.5, 0.0), 0.5, 12, 24);
//! let scene = Scene::from_meshes(vec![floor, ball]);
//! let (lo, hi) = scene.world().bounds();
//! let camera = Camera::framing(lo, hi, 4.0 / 3.0, 40.0);
//! let method = registry::create("gtao", &Params::parse_list("").unwrap()).unwrap();
//! let mut prepared = method.prepare(&scene).unwrap();
//! let receivers = Receivers::Pixels { camera: &camera, width: 64, height: 48 };
//! let out = prepared.evaluate(&receivers, &no_progress).unwrap();
//! let covered = out.covered.as_ref().unwrap();
//! assert!(covered.iter().filter(|&&c| c).count() > 300);
//! let darkest = (0..out.visibility.len())
//!     .filter(|&i| covered[i])
//!     .map(|i| out.visibility[i])
//!     .fold(1.0f32, f32::min);
//! assert!(darkest < 0.8 && out.visibility.iter().all(|v| (0.0..=1.0).contains(v)));
//! ```

use crate::error::Result;
use crate::lanes::{cross, dot, normalize_or_zero, planes, LANES};
use crate::mesh::Mesh;
use crate::method::{
    AoMethod, AoOutput, MethodInfo, Params, PreparedAo, Preset, Progress, ReceiverKind, Receivers,
    Scaling,
};
use crate::raster::denoise::EdgeAwareDenoiser;
use crate::raster::gbuffer::{screen_radius_default, GBuffer, View};
use crate::sampling::{mix64, Rng};
use crate::scene::Scene;
use glam::{Vec2, Vec3};
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::f32::consts::{FRAC_PI_2, PI};
use std::sync::Arc;
use wide::{f32x8, CmpGe, CmpGt, CmpLe, CmpLt};

crate::settings! {
    /// Settings of GTAO.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct GtaoSettings for "gtao" {
        max_distance: f32 = "inf", "occluders farther than this do not count (inf: a tenth of the scene's diagonal)",
            unit "scene units", valid "positive" if |v| *v > 0.0;
        slices: u32 = "2", "directions searched per pixel", valid "in 1..=32" if |v| (1..=32).contains(v);
        steps: u32 = "2", "samples per side of each direction", valid "in 1..=64" if |v| (1..=64).contains(v);
        falloff: f32 = "0.1", "share of max_distance over which occluders fade out (XeGTAO uses 0.615)",
            valid "in (0, 1]" if |v| *v > 0.0 && *v <= 1.0;
        thickness: f32 = "0", "thickness heuristic: blend towards lower samples (0 = off, < 1)",
            valid "in [0, 1)" if |v| (0.0..1.0).contains(v);
        multibounce: f32 = "0", "albedo for the multi-bounce fit (0 = off)",
            valid "in [0, 1]" if |v| (0.0..=1.0).contains(v);
        denoise: u32 = "1", "passes of the edge-aware 5x5 filter (0 = off)", valid "in 0..=8" if |v| *v <= 8;
        mips: u32 = "4", "coarser depth-and-normal levels that far taps read (XeGTAO's depth MIPs; 0 = full resolution only)",
            valid "in 0..=6" if |v| *v <= 6;
        normalize: u32 = "1", "1: divide by the same slices' open-hemisphere integral (exactly 1 when nothing occludes); 0: by the slice count",
            valid "0 or 1" if |v| *v <= 1;
        seed: u64 = "0", "seed of the per-pixel rotation pattern";
    }
}

pub static INFO: MethodInfo = MethodInfo {
    name: "gtao",
    title: "Ground-truth ambient occlusion: horizon search in screen space (Jimenez et al.)",
    paper: "Jimenez, Wu, Pesce & Jarabo 2016, ATVI-TR-16-01 (beyond the report)",
    receivers: &[ReceiverKind::Pixels],
    params: GtaoSettings::PARAMS,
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
    // Declared on the quick conformance corpus (eval::conformance; BENCHMARKS has the full
    // one): the largest error measured there, with a margin.
    conformance: crate::method::Conformance {
        vertices: None,
        points: None,
        pixels: Some(0.07),
        limits: &[
            crate::method::KnownLimit {
                class: "rigid-objects",
                receivers: ReceiverKind::Pixels,
                rmse: 0.086,
                why: "occluders the view does not show (behind and under other objects) do not count",
            },
            crate::method::KnownLimit {
                class: "ground-plane",
                receivers: ReceiverKind::Pixels,
                rmse: 0.111,
                why: "occluders the view does not show (under and behind objects on the ground) do not count",
            },
            // The classes of eval::classes, measured on their reporting members.
            crate::method::KnownLimit {
                class: "touching-parts",
                receivers: ReceiverKind::Pixels,
                rmse: 0.106,
                why: "occluders the view does not show (under a table top, behind legs) do not count",
            },
            crate::method::KnownLimit {
                class: "deep-cavity",
                receivers: ReceiverKind::Pixels,
                rmse: 0.194,
                why: "the depth buffer is a height field: a slot's walls hidden from the view, and the depth behind them, do not count",
            },
        ],
    },
};

/// The GTAO method.
pub struct GtaoAo {
    pub settings: GtaoSettings,
}

impl GtaoAo {
    pub fn from_params(p: &Params) -> Result<Self> {
        Ok(GtaoAo {
            settings: GtaoSettings::from_params(p)?,
        })
    }
}

/// GTAO prepared for a scene.
pub struct PreparedGtao {
    s: GtaoSettings,
    mesh: Arc<Mesh>,
    /// The effective `max_distance` (a tenth of the scene's diagonal for `inf`).
    radius: f32,
    /// Per pixel view depth (0 where nothing is seen) and view-space normal, refilled each
    /// frame and kept between frames.
    surfaces: SurfaceLevels,
    /// The denoise filter's scratch, kept between frames.
    denoiser: EdgeAwareDenoiser,
}

impl PreparedGtao {
    fn new(s: GtaoSettings, scene: &Scene) -> Self {
        let mesh = Arc::clone(scene.world());
        PreparedGtao {
            s,
            radius: screen_radius_default(s.max_distance, &mesh),
            mesh,
            surfaces: SurfaceLevels::default(),
            denoiser: EdgeAwareDenoiser::default(),
        }
    }

    /// Visibility and bent normal (view space) of the pixels of row `y` from column `x0`, eight
    /// side by side in the lanes (fewer at the row's end), into `vis` and `bent`.
    fn pixels_x8(
        &self,
        levels: &SurfaceLevels,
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
            let [z, nx, ny, nz] = levels.full()[i];
            if z > 0.0 {
                p[j] = tangent.centre((x0 + j) as f32 + 0.5, y as f32 + 0.5, z);
                n[j] = [nx, ny, nz];
                live[j] = f32::from_bits(u32::MAX);
                let mut rng = Rng::new(mix64(self.s.seed), i as u64);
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
        // r / pixel_size(z), the pixel size growing in proportion to z.
        let r_px = splat(r / view.pixel_size(1.0)) / p[2];
        let falloff_range = self.s.falloff * r;
        let falloff_mul = splat(-1.0 / falloff_range);
        let falloff_add = splat((r - falloff_range) / falloff_range + 1.0);
        let min_s = splat(1.3) / r_px.max(splat(1e-6));
        let group = Group {
            levels,
            tangent: &tangent,
            size: (w, h),
            lanes,
            p,
            v,
            centre,
            reach: (r_px, min_s),
            jitter: jitter[1],
            falloff: (falloff_mul, falloff_add),
        };
        let mut visibility = zero;
        let mut open = zero;
        let mut bent_sum = [zero; 3];
        for s in 0..self.s.slices {
            let phi = (splat(s as f32) + jitter[0]) * splat(PI / self.s.slices as f32);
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
            let slice = Slice {
                live: slice_live,
                omega,
                low,
            };
            let horizon = [0, 1].map(|side| self.horizon(&group, &slice, side));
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
        let norm = if self.s.normalize == 1 {
            open.cmp_gt(zero).blend(open, splat(self.s.slices as f32))
        } else {
            splat(self.s.slices as f32)
        };
        let mut result = (visibility / norm).max(zero).min(one);
        if self.s.multibounce > 0.0 {
            let rho = self.s.multibounce;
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

    /// The highest horizon cosine (its fall-off applied) on `side` (0: along ω, 1: against it)
    /// of one slice of eight pixels, marching `steps` samples outwards from the pixels.
    #[inline(always)]
    fn horizon(&self, g: &Group, slice: &Slice, side: usize) -> f32x8 {
        let (zero, one, splat) = (f32x8::ZERO, f32x8::ONE, f32x8::splat);
        let (w, h) = g.size;
        let (r_px, min_s) = g.reach;
        let (falloff_mul, falloff_add) = g.falloff;
        let (p, v, centre, omega, low) = (g.p, g.v, g.centre, slice.omega, slice.low);
        let toward = if side == 0 { one } else { -one };
        let mut horizon = low[side];
        for k in 0..self.s.steps {
            let t = (splat(k as f32) + g.jitter) * splat(1.0 / self.s.steps as f32);
            let reach = (t * t + min_s) * r_px * toward;
            let q = [centre[0] + omega[0] * reach, centre[1] + omega[1] * reach];
            // The samples march outwards: once outside the image, a lane stays out.
            let inside = slice.live
                & q[0].cmp_ge(zero)
                & q[1].cmp_ge(zero)
                & q[0].cmp_lt(splat(w as f32))
                & q[1].cmp_lt(splat(h as f32));
            if inside.none() {
                break;
            }
            let (qx, qy) = (q[0].to_array(), q[1].to_array());
            let reach_px = reach.abs().to_array();
            let inside_mask = inside.to_array();
            let mut sp = [[0.0f32; 3]; LANES];
            let mut sn = [[0.0f32; 3]; LANES];
            let mut found = [0.0f32; LANES];
            for j in 0..g.lanes {
                if inside_mask[j] == 0.0 {
                    continue;
                }
                // Non-negative inside the image, so truncation is the floor.
                let (sx, sy) = (qx[j] as usize, qy[j] as usize);
                let (z, n, centre_px) = g.levels.tap(sx, sy, reach_px[j]);
                if z > 0.0 {
                    sp[j] = g.tangent.centre(centre_px[0], centre_px[1], z);
                    sn[j] = n;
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
            let s_pos = g.tangent.meet(q, planes(&sp), planes(&sn));
            let delta = [0, 1, 2].map(|k| s_pos[k] - p[k]);
            let dist = dot(delta, delta).sqrt();
            let valid = found & dist.cmp_gt(zero);
            let c = dot(delta, v) / dist;
            let weight = (dist * falloff_mul + falloff_add).max(zero).min(one);
            let shc = low[side] + (c - low[side]) * weight;
            let higher = shc.cmp_gt(horizon);
            let next = if self.s.thickness > 0.0 {
                let thinned = horizon + (shc - horizon) * splat(self.s.thickness);
                higher.blend(shc, thinned.max(low[side]))
            } else {
                higher.blend(shc, horizon)
            };
            horizon = valid.blend(next, horizon);
        }
        horizon
    }
}

/// Eight pixels side by side in a row, as [`PreparedGtao::horizon`] marches from them.
struct Group<'a> {
    levels: &'a SurfaceLevels,
    tangent: &'a TangentPlanes,
    /// The image's width and height.
    size: (usize, usize),
    /// Pixels in the group (fewer than eight at a row's end).
    lanes: usize,
    /// View-space points and unit directions to the eye.
    p: [f32x8; 3],
    v: [f32x8; 3],
    /// Pixel centres.
    centre: [f32x8; 2],
    /// The search radius in pixels, and the nearest step as a share of it.
    reach: (f32x8, f32x8),
    /// Per-pixel offset of the steps.
    jitter: f32x8,
    /// The fall-off's slope and offset.
    falloff: (f32x8, f32x8),
}

/// One slice direction of a group.
struct Slice {
    live: f32x8,
    /// Its direction in the image.
    omega: [f32x8; 2],
    /// The horizon cosines on either side when nothing occludes (the tangent plane).
    low: [f32x8; 2],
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
    /// The view-space point at depth `z` on the ray through continuous pixel position (`x`,
    /// `y`): at a pixel's centre that is its `view_position` up to rounding, since the G-buffer
    /// resolves every pixel there.
    #[inline(always)]
    fn centre(&self, x: f32, y: f32, z: f32) -> [f32; 3] {
        [
            (x * self.scale.x - self.half.x) * z,
            (self.half.y - y * self.scale.y) * z,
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

/// Per pixel view depth (0 where nothing is seen) and view-space normal side by side, so that a
/// tap far along a slice costs one cache line instead of one in each of the G-buffer's triangle,
/// position and normal arrays; then `mips` levels of half the size before, as XeGTAO's depth
/// MIP chain, for the far taps. A far tap misses the cache at full resolution (up to about 220
/// pixels away on a close 1280×720 view, in a 15 MB buffer); a level whose texels are as large as
/// the tap's distance over 2^3.3 is small enough to stay cached. Each texel of a level averages
/// the seen texels below it with XeGTAO's weights, which favour the farthest one — so a
/// silhouette's texel sits on the background rather than floating between the surfaces — and
/// drop any nearer than it by more than 0.75·`max_distance`.
#[derive(Default)]
struct SurfaceLevels {
    /// Width, height and texels of each level, the full resolution first.
    levels: Vec<(usize, usize, Vec<[f32; 4]>)>,
}

/// XeGTAO's `DepthMIPSamplingOffset` of 3.3: a tap `d` pixels away reads level
/// `floor(log2(d) − 3.3) = floor(log2(d·2^−3.3))`; this is 2^−3.3.
const MIP_SCALE: f32 = 0.101_531_54;

impl SurfaceLevels {
    fn fill(&mut self, g: &GBuffer, mips: usize, radius: f32) {
        let (w, h) = (g.width as usize, g.height as usize);
        self.levels.resize_with(mips + 1, Default::default);
        let full = &mut self.levels[0];
        full.0 = w;
        full.1 = h;
        full.2.resize(w * h, [0.0; 4]);
        full.2
            .par_chunks_mut(w.max(1))
            .enumerate()
            .for_each(|(y, row)| {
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
        let effect = 0.75 * radius;
        let falloff_range = 0.615 * effect;
        let falloff_mul = -1.0 / falloff_range;
        let falloff_add = effect * (1.0 - 0.615) / falloff_range + 1.0;
        for m in 1..=mips {
            let (below, above) = self.levels.split_at_mut(m);
            let (bw, bh, ref src) = below[m - 1];
            let (lw, lh) = (bw.div_ceil(2), bh.div_ceil(2));
            let level = &mut above[0];
            level.0 = lw;
            level.1 = lh;
            level.2.resize(lw * lh, [0.0; 4]);
            level
                .2
                .par_chunks_mut(lw.max(1))
                .enumerate()
                .for_each(|(ty, row)| {
                    for (tx, out) in row.iter_mut().enumerate() {
                        let children = [(0, 0), (1, 0), (0, 1), (1, 1)].map(|(dx, dy)| {
                            let (x, y) = ((2 * tx + dx).min(bw - 1), (2 * ty + dy).min(bh - 1));
                            src[y * bw + x]
                        });
                        let far = children.iter().fold(0.0f32, |m, c| m.max(c[0]));
                        if far <= 0.0 {
                            *out = [0.0; 4];
                            continue;
                        }
                        let (mut z, mut n, mut weight) = (0.0, Vec3::ZERO, 0.0);
                        for c in children.iter().filter(|c| c[0] > 0.0) {
                            let wt = ((far - c[0]) * falloff_mul + falloff_add).clamp(0.0, 1.0);
                            z += wt * c[0];
                            n += wt * Vec3::new(c[1], c[2], c[3]);
                            weight += wt;
                        }
                        let n = n.normalize_or_zero();
                        *out = [z / weight, n.x, n.y, n.z];
                    }
                });
        }
    }

    fn full(&self) -> &[[f32; 4]] {
        &self.levels[0].2
    }

    /// What a tap at pixel (`x`, `y`), `reach` pixels from its receiver, reads: depth (0 where
    /// nothing is seen), normal, and the centre of the texel in pixel coordinates.
    #[inline(always)]
    fn tap(&self, x: usize, y: usize, reach: f32) -> (f32, [f32; 3], [f32; 2]) {
        // floor(log2(reach) − offset) from the float's exponent; 0 below a pixel.
        let scaled = reach * MIP_SCALE;
        let exponent = ((scaled.to_bits() >> 23) & 0xff) as i32 - 127;
        let m = exponent.clamp(0, self.levels.len() as i32 - 1) as usize;
        let (lw, _, texels) = &self.levels[m];
        let (tx, ty) = (x >> m, y >> m);
        let [z, nx, ny, nz] = texels[ty * lw + tx];
        let size = (1usize << m) as f32;
        (
            z,
            [nx, ny, nz],
            [(tx as f32 + 0.5) * size, (ty as f32 + 0.5) * size],
        )
    }
}

impl AoMethod for GtaoAo {
    fn info(&self) -> &'static MethodInfo {
        &INFO
    }

    fn params(&self) -> BTreeMap<String, String> {
        self.settings.to_params()
    }

    fn prepare(&self, scene: &Scene) -> Result<Box<dyn PreparedAo>> {
        Ok(Box::new(PreparedGtao::new(self.settings, scene)))
    }
}

impl PreparedAo for PreparedGtao {
    fn memory_bytes(&self) -> usize {
        0
    }

    fn next_frame(&mut self, scene: &Scene) -> Result<()> {
        self.mesh = Arc::clone(scene.world());
        self.radius = screen_radius_default(self.s.max_distance, &self.mesh);
        Ok(())
    }

    fn evaluate(&mut self, receivers: &Receivers, progress: Progress) -> Result<AoOutput> {
        let g = receivers.gbuffer("gtao", &self.mesh)?;
        let view = g.view();
        let w = g.width as usize;
        self.surfaces.fill(&g, self.s.mips as usize, self.radius);
        let mut visibility = vec![1.0f32; g.len()];
        let mut bent = vec![Vec3::ZERO; g.len()];
        let this = &*self;
        visibility
            .par_chunks_mut(w)
            .zip(bent.par_chunks_mut(w))
            .enumerate()
            .for_each(|(y, (vis_row, bent_row))| {
                for x0 in (0..w).step_by(LANES) {
                    let end = (x0 + LANES).min(w);
                    this.pixels_x8(
                        &this.surfaces,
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
        if self.s.denoise > 0 {
            visibility = self.denoiser.run(&g, &visibility, self.s.denoise);
        }
        Ok(AoOutput {
            visibility,
            bent_normals: Some(bent),
            covered: Some((0..g.len()).map(|i| g.covered(i)).collect()),
            ..AoOutput::default()
        })
    }
}

#[cfg(test)]
mod tests {
    use super::SurfaceLevels;
    use crate::mesh::shapes::quad_grid;
    use crate::raster::{Camera, GBuffer};
    use glam::Vec3;
    use wide::f32x8;

    /// Two walls facing the camera, at depths 2 and 5, meeting near the image's middle column:
    /// coarser levels keep each wall's depth and normal away from the seam, the farther wall's
    /// depth on it (the nearer wall is more than 0.75·max_distance in front), and taps read the
    /// level their distance asks for.
    #[test]
    fn depth_levels_keep_the_far_side_of_a_step() {
        let mut mesh = quad_grid(
            Vec3::new(-4.0, -4.0, -2.0),
            Vec3::new(4.1, 0.0, 0.0),
            Vec3::new(0.0, 8.0, 0.0),
            2,
        );
        mesh.append(&quad_grid(
            Vec3::new(0.0, -10.0, -5.0),
            Vec3::new(10.0, 0.0, 0.0),
            Vec3::new(0.0, 20.0, 0.0),
            2,
        ));
        let camera = Camera {
            eye: Vec3::ZERO,
            target: Vec3::new(0.0, 0.0, -1.0),
            up: Vec3::Y,
            fov_y_deg: 60.0,
        };
        let (w, h) = (63, 40);
        let g = GBuffer::render(&mesh, &camera, w, h);
        // The first column that sees the far wall; odd, so that coarser texels straddle it.
        let seam = (0..w as usize)
            .find(|&x| g.view_position[x].z > 3.0)
            .unwrap();
        assert_eq!(seam % 2, 1, "seam at {seam}");
        let mut levels = SurfaceLevels::default();
        levels.fill(&g, 3, 1.0);
        assert_eq!(levels.levels.len(), 4);
        assert_eq!((levels.levels[3].0, levels.levels[3].1), (8, 5));
        for m in 1..=3 {
            let (lw, lh, texels) = &levels.levels[m];
            for ty in 0..*lh {
                for (tx, t) in texels[ty * lw..(ty + 1) * lw].iter().enumerate() {
                    let left = ((tx + 1) << m) <= seam;
                    let want = if left { 2.0 } else { 5.0 };
                    assert!(
                        (t[0] - want).abs() < 1e-3,
                        "level {m} texel ({tx}, {ty}): z {}",
                        t[0]
                    );
                    assert!(
                        (t[3] - 1.0).abs() < 1e-4 || (t[3] + 1.0).abs() < 1e-4,
                        "normal {t:?}"
                    );
                }
            }
        }
        // A tap 10 pixels out reads level 0; 20 pixels, level 1 (20·2^−3.3 = 2.03); 80, 3.
        for (reach, level) in [
            (0.5, 0),
            (10.0, 0),
            (20.0, 1),
            (45.0, 2),
            (80.0, 3),
            (500.0, 3),
        ] {
            let (_, _, centre) = levels.tap(40, 20, reach);
            let size = (1 << level) as f32;
            let want = [
                ((40 >> level) as f32 + 0.5) * size,
                ((20 >> level) as f32 + 0.5) * size,
            ];
            assert_eq!(centre, want, "reach {reach}");
        }
    }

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
