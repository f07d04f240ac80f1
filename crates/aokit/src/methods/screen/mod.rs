//! Image-space ambient occlusion with sphere proxies: a high-frequency part gathered from the
//! ND-buffer and a low-frequency part from sphere approximations of the objects.
//!
//! This work is based on: P. Shanmugam & O. Arikan, "Hardware Accelerated Ambient Occlusion
//! Techniques on GPUs", I3D 2007 (the report's §4.1).
//!
//! High frequency (eq. 15): every covered pixel i of the G-buffer is a sphere ⟨Q_i, r_i⟩ whose
//! cross-section is half the pixel's footprint on the surface, `r_i = s(z)·√(1/(2π·|cos θ_i|))`
//! (s(z) the pixel size at depth z, θ_i the angle between the surface normal and the view ray,
//! |cos θ_i| ≥ 0.25): a flat patch seen from all over a hemisphere shows on average half its
//! area (E[cos γ] = ½), a sphere its whole cross-section from everywhere. (With the full
//! footprint the demo view came out too dark, with a much larger error at 32 samples, in a
//! one-off measurement.) Deviation: the sphere is centred not at the pixel's surface point but `r_i`
//! behind it along the normal, tangent to the surface — a sphere centred on the surface pokes
//! half out of it, and with the exact cap every neighbour on a flat plane then occludes (the
//! demo view came out far too dark on average); tangent spheres leave a plane
//! open and occlude only where the surface rises above the receiver's horizon. A receiver P
//! with normal n sums the occlusion of the spheres of pixels whose points lie within
//! `max_distance` (r_far), gathered over the disc that r_far projects to — every pixel
//! (`samples=0`) or `samples` random pixels of the disc, scaled by the disc's pixel count over
//! the sample count. Each sphere occludes by the exact cosine-weighted cap of ERRATA.md
//! (`formula=exact`; when the cap lies wholly above the horizon, as a pixel's small sphere
//! nearly always does, that is `r²/d²·cos β` with no trigonometry), or
//! by the paper's eq. 14, `S_Ω·max(n·PC, 0)/π` with `S_Ω = 2π(1 − √(1 − r²/d²))`
//! (`formula=eq14`, which over-estimates, ERRATA §4.1). The spheres' occlusions are summed as
//! eq. 15 writes (`hf_combine=sum`) or, by default, combined as independent occluders (eq. 7,
//! `hf_combine=multiply`), which stops overlapping caps from counting twice. Near pixels (a 5 × 5
//! block) are gathered exactly and the rest sampled in log-radius, so the many small, distant
//! spheres do not drown the few large, near ones in noise. Eight neighbouring receivers of a row
//! share one sample pattern (one cache line per sample instead of eight; each receiver's
//! estimate stays unbiased): at equal sample counts that costs a little accuracy on the demo
//! view and saves much of the far samples' time, so at equal time it is the better estimator
//! (BENCHMARKS.md, section "Image space: GTAO and Shanmugam & Arikan, 2026-12-12", run D).
//!
//! Low frequency: a sphere set per scene (`spheres`, 0 = off) from an area-weighted k-means of
//! the triangles (deterministic farthest-point seeds, 8 rounds; no sphere-tree library for
//! Rust exists). Each cluster becomes the sphere whose cross-section is the cluster's area,
//! tangent to the cluster from behind: radius `√(A/π)`, centre pushed `r` against the cluster's
//! mean normal. A sphere counts at receivers within its influence radius `d_far` of eq. 16
//! (`ε` = `epsilon`) and whose nearest point lies within `max_distance`; it is splatted as the
//! screen disc that ball projects to, and spheres combine multiplicatively (eq. 7). To avoid
//! counting an occluder twice, only spheres whose own triangles the G-buffer does not show (off
//! screen or hidden behind other surfaces, tested at five pixels where each touches its cluster)
//! enter the low-frequency part; visible ones are the high-frequency part's. The parts combine
//! (`combine`) multiplicatively, `(1 − A_hf)(1 − A_lf)`, or as a clamped sum of occlusions,
//! `min(1, A_hf + A_lf)` (both measured in BENCHMARKS.md, section "Image space: GTAO and
//! Shanmugam & Arikan, 2026-12-12").
//!
//! Depth peeling (§4.1.2, `layers`, 2 by default): the pixels of up to three more
//! depth-peeled layers ([`GBuffer::render_layers`]) are occluder spheres too, gathered at the
//! same neighbour pixels as the first layer's; a proxy sphere whose cluster any layer shows is
//! left to the high-frequency part. Measured (RMSE against the reference; BENCHMARKS.md,
//! section "Image space: GTAO and Shanmugam & Arikan, 2026-12-12", run C): on the rigid-object
//! scene at t = 2 with one layer both parts do worse than the high-frequency part alone (the
//! proxies of hidden surfaces double count); with two layers both parts beat the
//! high-frequency part alone at one layer or two, and a third layer helps a little more; on
//! the demo view a second layer helps too. Where the visible half of an object already covers
//! its cap, as from the ground around a lone sphere resting on a plane, the hidden half
//! occludes directions already blocked and the product counts them twice (the ground comes out
//! darker there than with one layer; bounded in `tests/it/screen.rs`). A second layer costs a
//! moderate share more time (same section, run C), which its accuracy repays, so two are the
//! default and `hf16`/`hf32` (the paper's single ND-buffer pass) and `single-layer` keep one.
//!
//! Deviations: the GPU's billboards and blending become a tiled loop over pixels, and both
//! parts run eight receivers of a row at a time in vector lanes (`gather.rs`);
//! spheres more than `HORIZON_SLACK` of their radius below the horizon are skipped (a sliver
//! under 3·10⁻⁶ neglected).
//! `max_distance=inf` means a tenth of the scene's diagonal, as for GTAO.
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
//! let method = registry::create("screen", &Params::parse_list("").unwrap()).unwrap();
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

mod gather;

use crate::error::Result;
use crate::mesh::Mesh;
use crate::method::{
    AoMethod, AoOutput, MethodInfo, Params, PreparedAo, Preset, Progress, ReceiverKind, Receivers,
    Scaling, SurveyRow,
};
use crate::raster::denoise::EdgeAwareDenoiser;
use crate::raster::gbuffer::{screen_radius_default, GBuffer, View};
use crate::scene::Scene;
use gather::SphereField;
use glam::{Vec2, Vec3};
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::f32::consts::PI;
use std::sync::Arc;
use wide::f32x8;

crate::choices! {
    /// The occlusion of one sphere.
    pub enum SphereFormula {
        /// The spherical cap's closed form (ERRATA).
        Exact = "exact",
        /// The paper's eq. 14.
        Eq14 = "eq14",
    }
}

crate::choices! {
    /// How the high-frequency pixel spheres combine.
    pub enum HfCombine {
        /// Eq. 15.
        Sum = "sum",
        /// Eq. 7 between them.
        Multiply = "multiply",
    }
}

crate::choices! {
    /// How the two parts join.
    pub enum PartsCombine {
        /// Their visibilities multiply.
        Multiply = "multiply",
        /// Their occlusions add, at most 1.
        Clamp = "clamp",
    }
}

crate::settings! {
    /// Settings of the Shanmugam & Arikan method.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct ScreenSettings for "screen" {
        max_distance: f32 = "inf", "r_far: occluders farther than this do not count (inf: a tenth of the scene's diagonal)",
            unit "scene units", valid "positive" if |v| *v > 0.0;
        samples: u32 = "32", "random pixels gathered per receiver (0 = every pixel within r_far)",
            valid "in 0..=4096" if |v| *v <= 4096;
        formula: SphereFormula = "exact", "sphere occlusion: exact (the cap closed form) or eq14 (the paper's)";
        hf_combine: HfCombine = "multiply", "high-frequency pixel spheres: sum (eq. 15) or multiply (eq. 7 between them)";
        spheres: u32 = "256", "proxy spheres of the low-frequency part (0 = off)",
            valid "in 0..=65536" if |v| *v <= 65536;
        epsilon: f32 = "0.01", "eq. 16: a sphere's influence ends where its cap's solid angle falls below this",
            valid "in (0, 2π)" if |v| *v > 0.0 && *v < 2.0 * PI, applies "spheres > 0" if |s| s.spheres > 0;
        combine: PartsCombine = "multiply", "joining the parts: multiply (visibilities) or clamp (sum of occlusions, at most 1)",
            applies "spheres > 0" if |s| s.spheres > 0;
        denoise: u32 = "1", "passes of the edge-aware 5x5 filter over the result (0 = off)",
            valid "in 0..=8" if |v| *v <= 8;
        layers: u32 = "2", "depth-peeled layers whose pixels are occluder spheres (§4.1.2; 1 = the visible surface only)",
            valid "in 1..=4" if |v| (1..=4).contains(v);
        seed: u64 = "0", "seed of the gather pattern";
    }
}

pub static INFO: MethodInfo = MethodInfo {
    name: "screen",
    title: "Image-space AO with sphere proxies (Shanmugam & Arikan)",
    paper: "Shanmugam & Arikan 2007, I3D (report §4.1)",
    receivers: &[ReceiverKind::Pixels],
    params: ScreenSettings::PARAMS,
    presets: &[
        Preset {
            name: "hf16",
            params: "samples=16,spheres=0,layers=1",
            compare: true,
        },
        Preset {
            name: "hf32",
            params: "samples=32,spheres=0,layers=1",
            compare: true,
        },
        Preset {
            name: "default",
            params: "",
            compare: true,
        },
        Preset {
            name: "clamp",
            params: "combine=clamp",
            compare: true,
        },
        Preset {
            name: "sum",
            params: "hf_combine=sum",
            compare: true,
        },
        Preset {
            name: "single-layer",
            params: "layers=1",
            compare: true,
        },
        Preset {
            name: "eq14",
            params: "formula=eq14",
            compare: true,
        },
        Preset {
            name: "all-pixels",
            params: "samples=0",
            compare: false,
        },
    ],
    inter_object: false,
    survey: Some(SurveyRow {
        section: "4.1",
        family: "image",
        p: "≪",
        i: "+",
        s: "+",
        d: "+",
    }),
    complexity: "O(s_x s_y)",
    scaling: Scaling::Pixels,
    // Declared on the quick conformance corpus (eval::conformance; BENCHMARKS has the full
    // one): the largest error measured there, with a margin.
    conformance: crate::method::Conformance {
        vertices: None,
        points: None,
        pixels: Some(0.075),
        limits: &[
            crate::method::KnownLimit {
                class: "ground-plane",
                receivers: ReceiverKind::Pixels,
                rmse: 0.081,
                why: "occluders the view does not show (under and behind objects on the ground) do not count",
            },
            // The classes of eval::classes, measured on their reporting members.
            crate::method::KnownLimit {
                class: "touching-parts",
                receivers: ReceiverKind::Pixels,
                rmse: 0.087,
                why: "occluders the view does not show (under a table top, behind legs) do not count",
            },
            crate::method::KnownLimit {
                class: "deep-cavity",
                receivers: ReceiverKind::Pixels,
                rmse: 0.077,
                why: "the depth buffer is a height field: a slot's walls hidden from the view do not count",
            },
        ],
    },
};

/// Pixels out to this distance (a 5 × 5 block) are gathered exactly before sampling. A 3 × 3
/// block would make the high-frequency pass faster, but the ground beside a resting sphere's
/// contact then erred by more than `tests/it/screen.rs` allowed at the time (one 64-sample
/// draw; BENCHMARKS.md, section "Image space: GTAO and Shanmugam & Arikan, 2026-12-12", run
/// B): the spheres of the pixels right beside a contact loom largest.
const NEAR_PIXELS: i64 = 2;

/// A sphere whose centre lies more than this fraction of its radius below the receiver's
/// horizon adds nothing. The pixel spheres of a flat surface sit tangent to it, so their
/// height is `−r` up to rounding; with an exact `−r` test rounding sends nearly every one into
/// the partial-cap branch (an arc cosine and an arc tangent) for a sliver worth nothing. The
/// sliver neglected is below 3·10⁻⁶ wherever the receiver is not within 1 % of the sphere's
/// radius from its surface (`sin α ≤ 0.99`; tested).
const HORIZON_SLACK: f32 = 0.999;

/// A proxy sphere.
#[derive(Debug, Clone, Copy)]
pub struct Sphere {
    pub centre: Vec3,
    pub radius: f32,
    /// The cluster's area-weighted centroid, where the sphere touches it.
    pub anchor: Vec3,
}

/// The Shanmugam & Arikan method.
pub struct ScreenAo {
    pub settings: ScreenSettings,
}

impl ScreenAo {
    pub fn from_params(p: &Params) -> Result<Self> {
        Ok(ScreenAo {
            settings: ScreenSettings::from_params(p)?,
        })
    }
}

/// The method prepared for a scene: the proxy spheres, and the buffers a renderer keeps
/// between frames.
pub struct PreparedScreen {
    max_distance: f32,
    samples: u32,
    eq14: bool,
    hf_multiply: bool,
    spheres: u32,
    epsilon: f32,
    clamp: bool,
    denoise: u32,
    /// Depth-peeled layers gathered by the high-frequency part.
    layers: u32,
    seed: u64,
    /// The effective `max_distance` (a tenth of the scene's diagonal for `inf`).
    radius: f32,
    mesh: Arc<Mesh>,
    proxies: Vec<Sphere>,
    /// The proxy each triangle belongs to.
    cluster: Vec<u32>,
    /// The far samples' turns (cosine, sine).
    turns: Vec<[f32; 2]>,
    /// The per-pixel spheres' storage, kept between frames as a renderer keeps its buffers
    /// (a fresh 15 MB per layer at 1280×720 costs thousands of page faults every frame).
    field: SphereField,
    /// The denoise filter's scratch, kept between frames.
    denoiser: EdgeAwareDenoiser,
}

impl PreparedScreen {
    fn new(s: &ScreenSettings, scene: &Scene) -> Self {
        let mesh = Arc::clone(scene.world());
        let (proxies, cluster) = sphere_set(&mesh, s.spheres as usize);
        PreparedScreen {
            max_distance: s.max_distance,
            samples: s.samples,
            eq14: s.formula == SphereFormula::Eq14,
            hf_multiply: s.hf_combine == HfCombine::Multiply,
            spheres: s.spheres,
            epsilon: s.epsilon,
            clamp: s.combine == PartsCombine::Clamp,
            denoise: s.denoise,
            layers: s.layers,
            seed: s.seed,
            radius: screen_radius_default(s.max_distance, &mesh),
            mesh,
            proxies,
            cluster,
            turns: gather::golden_turns(s.samples as usize),
            field: SphereField::default(),
            denoiser: EdgeAwareDenoiser::default(),
        }
    }

    /// The proxy spheres.
    pub fn proxies(&self) -> &[Sphere] {
        &self.proxies
    }

    /// Low-frequency occlusion per pixel from the proxy spheres, splatted per 16×16 tile.
    fn low_frequency(&self, layers: &[GBuffer], view: &View) -> Vec<f32> {
        const TILE: i64 = 16;
        let g = &layers[0];
        let (w, h) = (g.width as i64, g.height as i64);
        let (tw, th) = ((w + TILE - 1) / TILE, (h + TILE - 1) / TILE);
        let mut bins: Vec<Vec<u32>> = vec![Vec::new(); (tw * th) as usize];
        let sin_far = (1.0 - (1.0 - self.epsilon / (2.0 * PI)).powi(2)).sqrt();
        let mut influence = Vec::with_capacity(self.proxies.len());
        for (k, s) in self.proxies.iter().enumerate() {
            let c = view.to_view(s.centre);
            // eq. 16, and no farther than max_distance beyond the sphere's surface.
            let d_far = (s.radius / sin_far).min(self.radius + s.radius);
            influence.push((c, d_far));
            if s.radius <= 0.0
                || !hidden(
                    layers,
                    view,
                    view.to_view(s.anchor),
                    s.radius,
                    k as u32,
                    &self.cluster,
                )
            {
                continue; // its surface is in the G-buffer: the high-frequency part counts it
            }
            let dist = c.length();
            let (x0, y0, x1, y1) = if dist <= d_far * 1.001 || c.z <= d_far {
                (0, 0, tw - 1, th - 1)
            } else {
                let centre = view.to_pixel(c);
                let angular = (d_far / dist).asin();
                let r_px = angular.tan() * view.height as f32 * 0.5 / view.half.y * 1.1 + 1.0;
                let lo = ((centre - r_px) / TILE as f32).floor();
                let hi = ((centre + r_px) / TILE as f32).floor();
                if hi.x < 0.0 || hi.y < 0.0 || lo.x >= tw as f32 || lo.y >= th as f32 {
                    continue;
                }
                (
                    (lo.x.max(0.0)) as i64,
                    (lo.y.max(0.0)) as i64,
                    (hi.x as i64).min(tw - 1),
                    (hi.y as i64).min(th - 1),
                )
            };
            for ty in y0..=y1 {
                for tx in x0..=x1 {
                    bins[(ty * tw + tx) as usize].push(k as u32);
                }
            }
        }
        let tiles: Vec<Vec<(usize, f32)>> = bins
            .par_iter()
            .enumerate()
            .map(|(t, bin)| {
                let (tx, ty) = (t as i64 % tw, t as i64 / tw);
                let mut out = Vec::new();
                if bin.is_empty() {
                    return out;
                }
                // Eight pixels of a tile row at a time (the tiles are 16 wide).
                for y in ty * TILE..((ty + 1) * TILE).min(h) {
                    for x0 in (tx * TILE..((tx + 1) * TILE).min(w)).step_by(8) {
                        let group = self.group(g, view, x0 as usize, y as usize);
                        if group.live.none() {
                            continue;
                        }
                        let mut vis = f32x8::ONE;
                        for &k in bin {
                            let (c, d_far) = influence[k as usize];
                            let to = [0, 1, 2].map(|a| f32x8::splat(c[a]) - group.p[a]);
                            let r = f32x8::splat(self.proxies[k as usize].radius);
                            let reach2 = f32x8::splat(d_far * d_far);
                            let a = self.sphere_occlusion_x8(to, r, &group.n, group.live, reach2);
                            vis *= f32x8::ONE - a.min(f32x8::ONE);
                        }
                        let occlusion = (f32x8::ONE - vis).to_array();
                        let live = group.live.to_array();
                        for j in 0..8.min((w - x0) as usize) {
                            if live[j].to_bits() != 0 {
                                out.push(((y * w + x0) as usize + j, occlusion[j]));
                            }
                        }
                    }
                }
                out
            })
            .collect();
        let mut occlusion = vec![0.0; g.len()];
        for (i, a) in tiles.into_iter().flatten() {
            occlusion[i] = a;
        }
        occlusion
    }

    /// Both parts on depth-peeled G-buffers (the first one's pixels are the receivers).
    fn evaluate_layers(&mut self, layers: &[GBuffer], progress: Progress) -> AoOutput {
        let g = &layers[0];
        let view = g.view();
        let mut field = std::mem::take(&mut self.field);
        field.fill(layers, &view);
        // The low-frequency part first (when there is one), so that the high-frequency pass
        // writes the combined visibility straight into the output: one full-frame buffer fewer
        // to allocate and fault in per frame.
        let low = (!self.proxies.is_empty()).then(|| self.low_frequency(layers, &view));
        let w = g.width as usize;
        let mut visibility = vec![0.0f32; g.len()];
        let this = &*self;
        visibility
            .par_chunks_mut(w)
            .enumerate()
            .for_each(|(y, row)| {
                this.high_frequency_row(g, &view, &field, y, row);
                for (x, v) in row.iter_mut().enumerate() {
                    let a = *v;
                    let b = low.as_ref().map_or(0.0, |l| l[y * w + x]);
                    let vis = if this.clamp {
                        1.0 - (a + b).min(1.0)
                    } else {
                        (1.0 - a.min(1.0)) * (1.0 - b)
                    };
                    *v = vis.clamp(0.0, 1.0);
                }
            });
        self.field = field;
        progress(g.len() as u64);
        if self.denoise > 0 {
            visibility = self.denoiser.run(g, &visibility, self.denoise);
        }
        AoOutput {
            visibility,
            covered: Some((0..g.len()).map(|i| g.covered(i)).collect()),
            ..AoOutput::default()
        }
    }
}

/// Whether proxy sphere `k` is missing from the G-buffer: its own cluster's triangles show at
/// none of five pixels around where it touches its cluster (`c`, view space; there and half its
/// radius along each image axis), because it is off screen, behind the camera or hidden behind
/// other surfaces — so that only the low-frequency part can account for it. A sphere whose
/// triangles are visible is the high-frequency part's, and counting it again would darken
/// twice.
fn hidden(layers: &[GBuffer], view: &View, c: Vec3, radius: f32, k: u32, cluster: &[u32]) -> bool {
    let g = &layers[0];
    if c.z <= radius {
        return true;
    }
    let q = view.to_pixel(c);
    let spread = 0.5 * radius / view.pixel_size(c.z);
    for off in [(0.0, 0.0), (1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)] {
        let p = q + Vec2::new(off.0, off.1) * spread;
        let (x, y) = (p.x.floor() as i64, p.y.floor() as i64);
        if x < 0 || y < 0 || x >= g.width as i64 || y >= g.height as i64 {
            continue;
        }
        let i = (y * g.width as i64 + x) as usize;
        // Shown by any peeled layer: the high-frequency part has its pixels.
        if layers
            .iter()
            .any(|l| l.covered(i) && cluster[l.triangle[i] as usize] == k)
        {
            return false;
        }
    }
    true
}

/// The low-frequency proxies: an area-weighted k-means of the triangles into `count` clusters,
/// each the sphere of the cluster's area tangent to it from behind.
pub fn sphere_set(mesh: &Mesh, count: usize) -> (Vec<Sphere>, Vec<u32>) {
    let all: Vec<(Vec3, Vec3, f32)> = mesh
        .triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| mesh.positions[i as usize]);
            let cr = (b - a).cross(c - a);
            ((a + b + c) / 3.0, cr.normalize_or_zero(), 0.5 * cr.length())
        })
        .collect();
    let ids: Vec<usize> = (0..all.len()).filter(|&t| all[t].2 > 0.0).collect();
    let tris: Vec<(Vec3, Vec3, f32)> = ids.iter().map(|&t| all[t]).collect();
    let count = count.min(tris.len());
    if count == 0 {
        return (Vec::new(), vec![NO_CLUSTER; mesh.triangles.len()]);
    }
    // Farthest-point seeds from the first triangle: deterministic and spread out.
    let mut centres = vec![tris[0].0];
    let mut nearest: Vec<f32> = tris
        .iter()
        .map(|t| t.0.distance_squared(centres[0]))
        .collect();
    while centres.len() < count {
        let (far, _) =
            nearest.iter().enumerate().fold(
                (0, -1.0),
                |best, (i, &d)| if d > best.1 { (i, d) } else { best },
            );
        let c = tris[far].0;
        centres.push(c);
        for (n, t) in nearest.iter_mut().zip(&tris) {
            *n = n.min(t.0.distance_squared(c));
        }
    }
    let mut assign = vec![0usize; tris.len()];
    for _ in 0..8 {
        assign = tris
            .par_iter()
            .map(|t| {
                centres
                    .iter()
                    .enumerate()
                    .fold((0, f32::INFINITY), |best, (k, c)| {
                        let d = t.0.distance_squared(*c);
                        if d < best.1 {
                            (k, d)
                        } else {
                            best
                        }
                    })
                    .0
            })
            .collect();
        let mut sum = vec![(Vec3::ZERO, 0.0f32); count];
        for (t, &k) in tris.iter().zip(&assign) {
            sum[k].0 += t.0 * t.2;
            sum[k].1 += t.2;
        }
        for (c, s) in centres.iter_mut().zip(&sum) {
            if s.1 > 0.0 {
                *c = s.0 / s.1;
            }
        }
    }
    let mut acc = vec![(Vec3::ZERO, Vec3::ZERO, 0.0f32); count];
    for (t, &k) in tris.iter().zip(&assign) {
        acc[k].0 += t.0 * t.2;
        acc[k].1 += t.1 * t.2;
        acc[k].2 += t.2;
    }
    // Clusters keep their index (an empty one becomes a zero sphere that occludes nothing).
    let spheres = acc
        .into_iter()
        .map(|(c, n, area)| {
            if area <= 0.0 {
                return Sphere {
                    centre: Vec3::ZERO,
                    radius: 0.0,
                    anchor: Vec3::ZERO,
                };
            }
            let radius = (area / PI).sqrt();
            Sphere {
                centre: c / area - n.normalize_or_zero() * radius,
                radius,
                anchor: c / area,
            }
        })
        .collect();
    let mut cluster = vec![NO_CLUSTER; mesh.triangles.len()];
    for (&t, &k) in ids.iter().zip(&assign) {
        cluster[t] = k as u32;
    }
    (spheres, cluster)
}

/// Cluster id of a triangle the sphere set left out (zero area).
const NO_CLUSTER: u32 = u32::MAX;

impl AoMethod for ScreenAo {
    fn info(&self) -> &'static MethodInfo {
        &INFO
    }

    fn params(&self) -> BTreeMap<String, String> {
        self.settings.to_params()
    }

    fn prepare(&self, scene: &Scene) -> Result<Box<dyn PreparedAo>> {
        Ok(Box::new(PreparedScreen::new(&self.settings, scene)))
    }
}

impl PreparedAo for PreparedScreen {
    fn memory_bytes(&self) -> usize {
        self.proxies.len() * std::mem::size_of::<Sphere>()
    }

    fn next_frame(&mut self, scene: &Scene) -> Result<()> {
        let mesh = Arc::clone(scene.world());
        self.radius = screen_radius_default(self.max_distance, &mesh);
        (self.proxies, self.cluster) = sphere_set(&mesh, self.spheres as usize);
        self.mesh = mesh;
        Ok(())
    }

    fn evaluate(&mut self, receivers: &Receivers, progress: Progress) -> Result<AoOutput> {
        let layers = receivers.gbuffer_layers("screen", &self.mesh, self.layers)?;
        Ok(self.evaluate_layers(&layers, progress))
    }
}

#[cfg(test)]
mod tests {
    use super::HORIZON_SLACK;
    use crate::cap::cap_occlusion;

    /// What the horizon slack neglects: the cap of a sphere whose centre lies `HORIZON_SLACK·r`
    /// below the horizon, seen from anywhere up to `sin α = 0.99`.
    #[test]
    fn horizon_slack_neglects_a_sliver() {
        let mut worst = 0.0f64;
        for i in 1..=990 {
            let sin_a = i as f64 / 1000.0;
            let cos_b = -(HORIZON_SLACK as f64) * sin_a;
            worst = worst.max(cap_occlusion(cos_b, sin_a * sin_a));
        }
        assert!(worst < 3e-6, "neglected {worst}");
        assert!(worst > 1e-6, "the sliver is not empty: {worst}");
    }
}
