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
//! footprint the demo view came out 0.03 too dark: RMSE 0.110 against 0.047 at 32 samples.)
//! Deviation: the sphere is centred not at
//! the pixel's surface point but `r_i` behind it along the normal, tangent to the surface — a
//! sphere centred on the surface pokes half out of it, and with the exact cap every neighbour on
//! a flat plane then occludes (the demo view came out 0.26 too dark on average); tangent spheres
//! leave a plane open and occlude only where the surface rises above the receiver's horizon. A receiver P with normal n sums the occlusion of
//! the spheres of pixels whose points lie within `max_distance` (r_far), gathered over the disc
//! that r_far projects to — every pixel (`samples=0`) or `samples` random pixels of the disc,
//! scaled by the disc's pixel count over the sample count. Each sphere occludes by the exact
//! cosine-weighted cap of ERRATA.md (`formula=exact`; when the cap lies wholly above the horizon,
//! as a pixel's small sphere nearly always does, that is `r²/d²·cos β` with no trigonometry), or
//! by the paper's eq. 14, `S_Ω·max(n·PC, 0)/π` with `S_Ω = 2π(1 − √(1 − r²/d²))`
//! (`formula=eq14`, which over-estimates, ERRATA §4.1). The spheres' occlusions are summed as
//! eq. 15 writes (`hf_combine=sum`) or, by default, combined as independent occluders (eq. 7,
//! `hf_combine=multiply`), which stops overlapping caps from counting twice. Near pixels (a 5 × 5
//! block) are gathered exactly and the rest sampled in log-radius, so the many small, distant
//! spheres do not drown the few large, near ones in noise. Eight neighbouring receivers of a row
//! share one sample pattern (one cache line per sample instead of eight; each receiver's
//! estimate stays unbiased): at equal sample counts that costs about 1 % RMSE on the demo view
//! (hf16 0.0480 → 0.0485, hf32 0.0472 → 0.0477) and halves the far samples' time, so at equal
//! time it is the better estimator.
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
//! `min(1, A_hf + A_lf)` (both measured in BENCHMARKS.md).
//!
//! Depth peeling (§4.1.2, `layers`, 2 by default): the pixels of up to three more
//! depth-peeled layers ([`GBuffer::render_layers`]) are occluder spheres too, gathered at the
//! same neighbour pixels as the first layer's; a proxy sphere whose cluster any layer shows is
//! left to the high-frequency part. Measured (640×360, RMSE against the reference at 1024 rays,
//! BENCHMARKS.md): on the rigid-object scene at t = 2 one layer gives 0.0717 for both parts and
//! 0.0661 for the high-frequency part alone (the proxies of hidden surfaces double count), two
//! layers 0.0422 and 0.0444, three 0.0402; on the demo view 0.0374 → 0.0351. Where the visible
//! half of an object already covers its cap, as from the ground around a lone sphere resting on
//! a plane, the hidden half occludes directions already blocked and the product counts them
//! twice (ground 0.06–0.16 too dark there against 0.04 for one layer; `tests/it/screen.rs`). Two layers cost
//! about a third more time at 1280×720 (150 → 205 ms with the software G-buffer), so they are
//! the default and `hf16`/`hf32` (the paper's single ND-buffer pass) and `single-layer` keep one.
//!
//! Deviations: the GPU's billboards and blending become a tiled loop over pixels, and both
//! parts run eight receivers of a row at a time in vector lanes (`gather.rs`);
//! spheres more than `HORIZON_SLACK` of their radius below the horizon are skipped (a sliver
//! under 3·10⁻⁶ neglected).
//! `max_distance=inf` means a tenth of the scene's diagonal, as for GTAO.

mod gather;

use crate::error::{Error, Result};
use crate::mesh::Mesh;
use crate::method::{
    AoMethod, AoOutput, MethodInfo, ParamSpec, Params, Preset, Progress, ReceiverKind, Receivers,
    Scaling, SurveyRow,
};
use crate::raster::denoise::EdgeAwareDenoiser;
use crate::raster::gbuffer::{self, screen_radius_default, GBuffer, View};
use crate::scene::Scene;
use gather::SphereField;
use glam::{Vec2, Vec3};
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::f32::consts::PI;
use std::sync::Mutex;
use wide::f32x8;

const PARAMS: &[ParamSpec] = &[
    ParamSpec {
        name: "max_distance",
        default: "inf",
        help:
            "r_far: occluders farther than this do not count (inf: a tenth of the scene's diagonal)",
    },
    ParamSpec {
        name: "samples",
        default: "32",
        help: "random pixels gathered per receiver (0 = every pixel within r_far)",
    },
    ParamSpec {
        name: "formula",
        default: "exact",
        help: "sphere occlusion: exact (the cap closed form) or eq14 (the paper's)",
    },
    ParamSpec {
        name: "hf_combine",
        default: "multiply",
        help: "high-frequency pixel spheres: sum (eq. 15) or multiply (eq. 7 between them)",
    },
    ParamSpec {
        name: "spheres",
        default: "256",
        help: "proxy spheres of the low-frequency part (0 = off)",
    },
    ParamSpec {
        name: "epsilon",
        default: "0.01",
        help: "eq. 16: a sphere's influence ends where its cap's solid angle falls below this",
    },
    ParamSpec {
        name: "combine",
        default: "multiply",
        help: "joining the parts: multiply (visibilities) or clamp (sum of occlusions, at most 1)",
    },
    ParamSpec {
        name: "denoise",
        default: "1",
        help: "passes of the edge-aware 5x5 filter over the result (0 = off)",
    },
    ParamSpec {
        name: "layers",
        default: "2",
        help: "depth-peeled layers whose pixels are occluder spheres (§4.1.2; 1 = the visible surface only)",
    },
    ParamSpec {
        name: "seed",
        default: "0",
        help: "seed of the gather pattern",
    },
];

pub static INFO: MethodInfo = MethodInfo {
    name: "screen",
    title: "Image-space AO with sphere proxies (Shanmugam & Arikan)",
    paper: "Shanmugam & Arikan 2007, I3D (report §4.1)",
    receivers: &[ReceiverKind::Pixels],
    params: PARAMS,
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
        ],
    },
};

/// Pixels out to this distance (a 5 × 5 block) are gathered exactly before sampling. A 3 × 3
/// block would cut the 1280×720 high-frequency pass from about 70 to 50 ms over the G-buffer,
/// but the ground beside a resting sphere's contact then erred by 0.20 instead of under 0.12
/// (`tests/it/screen.rs` at the time, one 64-sample draw): the spheres of the pixels right beside a
/// contact loom largest.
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
    pub max_distance: f32,
    pub samples: u32,
    pub eq14: bool,
    pub hf_multiply: bool,
    pub spheres: u32,
    pub epsilon: f32,
    pub clamp: bool,
    pub denoise: u32,
    /// Depth-peeled layers gathered by the high-frequency part.
    pub layers: u32,
    pub seed: u64,
    radius: f32,
    mesh: Option<Mesh>,
    proxies: Vec<Sphere>,
    /// The proxy each triangle belongs to.
    cluster: Vec<u32>,
    /// The far samples' turns (cosine, sine).
    turns: Vec<[f32; 2]>,
    /// The per-pixel spheres' storage, kept between frames as a renderer keeps its buffers
    /// (a fresh 15 MB per layer at 1280×720 costs thousands of page faults every frame).
    field: Mutex<SphereField>,
    /// The denoise filter's scratch, kept between frames.
    denoiser: Mutex<EdgeAwareDenoiser>,
}

impl ScreenAo {
    pub fn from_params(p: &Params) -> Result<Self> {
        let max_distance = p.get_f32("max_distance", PARAMS)?;
        if max_distance <= 0.0 {
            return Err(Error::parameter("max_distance must be positive"));
        }
        let samples = p.get_u64("samples", PARAMS)?;
        if samples > 4096 {
            return Err(Error::parameter("samples must be in 0..=4096"));
        }
        let spheres = p.get_u64("spheres", PARAMS)?;
        if spheres > 65536 {
            return Err(Error::parameter("spheres must be in 0..=65536"));
        }
        let epsilon = p.get_f32("epsilon", PARAMS)?;
        if !(epsilon > 0.0 && epsilon < 2.0 * PI) {
            return Err(Error::parameter("epsilon must be in (0, 2π)"));
        }
        Ok(ScreenAo {
            max_distance,
            samples: samples as u32,
            eq14: p.get_choice("formula", PARAMS, &["exact", "eq14"])? == "eq14",
            hf_multiply: p.get_choice("hf_combine", PARAMS, &["sum", "multiply"])? == "multiply",
            spheres: spheres as u32,
            epsilon,
            clamp: p.get_choice("combine", PARAMS, &["multiply", "clamp"])? == "clamp",
            denoise: {
                let d = p.get_u64("denoise", PARAMS)?;
                if d > 8 {
                    return Err(Error::parameter("denoise must be in 0..=8"));
                }
                d as u32
            },
            layers: {
                let l = p.get_u64("layers", PARAMS)?;
                if !(1..=4).contains(&l) {
                    return Err(Error::parameter("layers must be in 1..=4"));
                }
                l as u32
            },
            seed: p.get_u64("seed", PARAMS)?,
            radius: max_distance,
            mesh: None,
            proxies: Vec::new(),
            cluster: Vec::new(),
            turns: gather::golden_turns(samples as usize),
            field: Mutex::new(SphereField::default()),
            denoiser: Mutex::new(EdgeAwareDenoiser::default()),
        })
    }

    /// The proxy spheres built by [`AoMethod::prepare`].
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

    /// Both parts on a G-buffer already rendered.
    pub fn evaluate_gbuffer(&self, g: &GBuffer, progress: Progress) -> AoOutput {
        self.evaluate_layers(std::slice::from_ref(g), progress)
    }

    /// Both parts on depth-peeled G-buffers (the first one's pixels are the receivers).
    pub fn evaluate_layers(&self, layers: &[GBuffer], progress: Progress) -> AoOutput {
        let g = &layers[0];
        let view = g.view();
        // A poisoned lock only means another frame panicked; the field is refilled anyway.
        let mut field = self.field.lock().unwrap_or_else(|e| e.into_inner());
        field.fill(layers, &view);
        // The low-frequency part first (when there is one), so that the high-frequency pass
        // writes the combined visibility straight into the output: one full-frame buffer fewer
        // to allocate and fault in per frame.
        let low = (!self.proxies.is_empty()).then(|| self.low_frequency(layers, &view));
        let w = g.width as usize;
        let mut visibility = vec![0.0f32; g.len()];
        visibility
            .par_chunks_mut(w)
            .enumerate()
            .for_each(|(y, row)| {
                self.high_frequency_row(g, &view, &field, y, row);
                for (x, v) in row.iter_mut().enumerate() {
                    let a = *v;
                    let b = low.as_ref().map_or(0.0, |l| l[y * w + x]);
                    let vis = if self.clamp {
                        1.0 - (a + b).min(1.0)
                    } else {
                        (1.0 - a.min(1.0)) * (1.0 - b)
                    };
                    *v = vis.clamp(0.0, 1.0);
                }
            });
        drop(field);
        progress(g.len() as u64);
        if self.denoise > 0 {
            let mut denoiser = self.denoiser.lock().unwrap_or_else(|e| e.into_inner());
            visibility = denoiser.run(g, &visibility, self.denoise);
        }
        let covered = Some((0..g.len()).map(|i| g.covered(i)).collect());
        AoOutput {
            visibility,
            std_error: None,
            bent_normals: None,
            covered,
            rays: 0,
            sh_transfer: None,
            radiance: None,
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
    fn info(&self) -> &MethodInfo {
        &INFO
    }

    fn params(&self) -> BTreeMap<String, String> {
        BTreeMap::from([
            ("max_distance".into(), self.radius.to_string()),
            ("samples".into(), self.samples.to_string()),
            (
                "formula".into(),
                if self.eq14 { "eq14" } else { "exact" }.into(),
            ),
            (
                "hf_combine".into(),
                if self.hf_multiply { "multiply" } else { "sum" }.into(),
            ),
            ("spheres".into(), self.spheres.to_string()),
            ("epsilon".into(), self.epsilon.to_string()),
            (
                "combine".into(),
                if self.clamp { "clamp" } else { "multiply" }.into(),
            ),
            ("denoise".into(), self.denoise.to_string()),
            ("layers".into(), self.layers.to_string()),
            ("seed".into(), self.seed.to_string()),
        ])
    }

    fn prepare(&mut self, scene: &Scene) -> Result<()> {
        let mesh = scene.world_mesh();
        self.radius = screen_radius_default(self.max_distance, &mesh);
        (self.proxies, self.cluster) = sphere_set(&mesh, self.spheres as usize);
        self.mesh = Some(mesh);
        Ok(())
    }

    fn memory_bytes(&self) -> usize {
        self.proxies.len() * std::mem::size_of::<Sphere>()
    }

    fn evaluate(&self, receivers: &Receivers, progress: Progress) -> Result<AoOutput> {
        let layers =
            gbuffer::for_pixels_layers("screen", self.mesh.as_ref(), receivers, self.layers)?;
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
