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

use crate::error::{Error, Result};
use crate::mesh::Mesh;
use crate::method::{
    AoMethod, AoOutput, MethodInfo, ParamSpec, Params, Preset, Progress, ReceiverKind, Receivers,
    Scaling,
};
use crate::raster::gbuffer::{self, edge_aware_denoise, screen_radius_default, GBuffer, View};
use crate::sampling::{mix64, Rng};
use crate::scene::Scene;
use glam::{Vec2, Vec3};
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::f32::consts::{FRAC_PI_2, PI};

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
        })
    }

    /// Visibility and bent normal (view space) at pixel `i` of `g`.
    fn pixel(&self, g: &GBuffer, view: &View, i: usize) -> (f32, Vec3) {
        let p = g.view_position[i];
        let n = g.view_normal[i];
        let v = -p.normalize();
        let (w, h) = (g.width as i64, g.height as i64);
        let centre = Vec2::new((i as i64 % w) as f32 + 0.5, (i as i64 / w) as f32 + 0.5);
        let r = self.radius;
        let r_px = r / view.pixel_size(p.z);
        let falloff_range = self.falloff * r;
        let falloff_mul = -1.0 / falloff_range;
        let falloff_add = (r - falloff_range) / falloff_range + 1.0;
        let min_s = 1.3 / r_px.max(1e-6);
        let mut rng = Rng::new(mix64(self.seed), i as u64);
        let (jitter_slice, jitter_step) = (rng.next_f32(), rng.next_f32());
        let mut visibility = 0.0;
        let mut open = 0.0;
        let mut bent = Vec3::ZERO;
        for s in 0..self.slices {
            let phi = (s as f32 + jitter_slice) * PI / self.slices as f32;
            let (sin_phi, cos_phi) = phi.sin_cos();
            let omega = Vec2::new(cos_phi, -sin_phi); // image y points down
            let dir = Vec3::new(cos_phi, sin_phi, 0.0);
            let ortho = dir - v * dir.dot(v);
            let axis = ortho.cross(v).normalize_or_zero();
            let projected = n - axis * n.dot(axis);
            let len = projected.length();
            if len < 1e-6 {
                continue;
            }
            let sign = if ortho.dot(projected) < 0.0 {
                -1.0
            } else {
                1.0
            };
            let cos_n = (projected.dot(v) / len).clamp(-1.0, 1.0);
            let ang_n = sign * fast_acos(cos_n);
            let low = [(ang_n + FRAC_PI_2).cos(), (ang_n - FRAC_PI_2).cos()];
            let mut horizon = low;
            for side in 0..2 {
                let dir_px = if side == 0 { omega } else { -omega };
                for k in 0..self.steps {
                    let mut t = (k as f32 + jitter_step) / self.steps as f32;
                    t = t * t + min_s;
                    let q = centre + dir_px * (t * r_px);
                    let (qx, qy) = (q.x.floor() as i64, q.y.floor() as i64);
                    if qx < 0 || qy < 0 || qx >= w || qy >= h {
                        break;
                    }
                    let j = (qy * w + qx) as usize;
                    if !g.covered(j) {
                        continue;
                    }
                    // The sample's surface is the pixel's, taken where the exact sub-pixel ray
                    // on the slice line meets that pixel's tangent plane: the snapped pixel
                    // centre lies off the slice plane, and at grazing angles its direction from
                    // P differs wildly from the slice's (an open plane would occlude itself).
                    let s_pos = on_tangent_plane(view, q, g.view_position[j], g.view_normal[j]);
                    let delta = s_pos - p;
                    let dist = delta.length();
                    if dist <= 0.0 {
                        continue;
                    }
                    let c = delta.dot(v) / dist;
                    let weight = (dist * falloff_mul + falloff_add).clamp(0.0, 1.0);
                    let shc = low[side] + (c - low[side]) * weight;
                    if shc > horizon[side] {
                        horizon[side] = shc;
                    } else if self.thickness > 0.0 {
                        horizon[side] += (shc - horizon[side]) * self.thickness;
                        horizon[side] = horizon[side].max(low[side]);
                    }
                }
            }
            let h1 = ang_n + (fast_acos(horizon[0]) - ang_n).min(FRAC_PI_2);
            let h0 = ang_n + (-fast_acos(horizon[1]) - ang_n).max(-FRAC_PI_2);
            let sin_n = ang_n.sin();
            let arc = |hh: f32| 0.25 * (cos_n + 2.0 * hh * sin_n - (2.0 * hh - ang_n).cos());
            let local = len * (arc(h0) + arc(h1));
            visibility += local;
            // The same slice with nothing above the tangent plane: h = n ∓ π/2.
            open += len * (cos_n + ang_n * sin_n);
            let mid = 0.5 * (h0 + h1);
            let ortho_unit = ortho.normalize_or_zero();
            bent += (v * mid.cos() + ortho_unit * mid.sin()) * local;
        }
        let norm = if self.normalize && open > 0.0 {
            open
        } else {
            self.slices as f32
        };
        let mut vis = (visibility / norm).clamp(0.0, 1.0);
        if self.multibounce > 0.0 {
            let rho = self.multibounce;
            let a = 2.0404 * rho - 0.3324;
            let b = -4.7951 * rho + 0.6417;
            let c = 2.7552 * rho + 0.6903;
            vis = vis.max(((vis * a + b) * vis + c) * vis).min(1.0);
        }
        (vis, bent.normalize_or_zero())
    }
}

/// `acos` to within 7·10⁻⁵ rad (Abramowitz & Stegun 4.4.45, a cubic in |x| times √(1 − |x|)),
/// several times faster than the library's; GTAO calls it three times per slice.
#[inline]
fn fast_acos(x: f32) -> f32 {
    let a = x.abs().min(1.0);
    let r =
        (((-0.018_729_3 * a + 0.074_261_0) * a - 0.212_114_4) * a + 1.570_728_8) * (1.0 - a).sqrt();
    if x >= 0.0 {
        r
    } else {
        PI - r
    }
}

/// The point where the view ray through continuous pixel position `q` meets the plane through
/// `s` with normal `n` (view space); `s` itself where the ray runs nearly along the plane.
#[inline]
fn on_tangent_plane(view: &View, q: Vec2, s: Vec3, n: Vec3) -> Vec3 {
    let ndc = Vec2::new(
        q.x / view.width as f32 * 2.0 - 1.0,
        1.0 - q.y / view.height as f32 * 2.0,
    );
    let dir = Vec3::new(ndc.x * view.half.x, ndc.y * view.half.y, 1.0);
    let denom = dir.dot(n);
    let t = s.dot(n) / denom;
    if denom.abs() < 1e-3 * dir.length() || t.is_nan() || t <= 0.0 || (t - s.z).abs() > 0.5 * s.z {
        s
    } else {
        dir * t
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
        let results: Vec<(f32, Vec3)> = (0..g.len())
            .into_par_iter()
            .with_min_len(1024)
            .map(|i| {
                if g.covered(i) {
                    self.pixel(g, &view, i)
                } else {
                    (1.0, Vec3::ZERO)
                }
            })
            .collect();
        progress(g.len() as u64);
        let mut visibility: Vec<f32> = results.iter().map(|r| r.0).collect();
        if self.denoise > 0 {
            visibility = edge_aware_denoise(g, &visibility, self.denoise);
        }
        let bent = results
            .iter()
            .map(|r| view.right * r.1.x + view.up * r.1.y + view.forward * r.1.z)
            .collect();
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
    #[test]
    fn fast_acos_is_within_its_bound() {
        for k in 0..=2000 {
            let x = k as f32 / 1000.0 - 1.0;
            let err = (super::fast_acos(x) - x.acos()).abs();
            assert!(err < 1e-4, "acos({x}): error {err}");
        }
    }
}
