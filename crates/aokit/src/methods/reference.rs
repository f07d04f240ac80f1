//! The reference: Monte Carlo ray tracing of the report's eq. 1.
//!
//! This work is based on:
//! - Knecht, "State of the Art Report on Ambient Occlusion", 2007, §1.2, eq. 1:
//!   `A(p, n) = 1/π ∫_Ω V(p, ω) max(n·ω, 0) dω`; aokit reports visibility `1 − A`;
//! - M. Pharr, W. Jakob & G. Humphreys, "Physically Based Rendering", 4th ed., `AOIntegrator`
//!   (cosine sampling, a maximum distance, normalized so fully visible is one).
//!
//! Estimator: `N` directions drawn with density `cos θ / π` (Malley's method on stratified
//! points, [`crate::sampling::stratified_2d`]), so visibility is the fraction of rays that leave
//! without a hit closer than `max_distance`. Its standard error is reported with the i.i.d.
//! formula `sqrt(v̂(1 − v̂)/(N − 1))`; stratification only lowers the true error, so the figure
//! is conservative. The bent normal is the mean unoccluded direction.
//!
//! Receivers: vertices (with the mesh's normals; vertices that no face uses get 1), points with
//! normals, and pixels (the first hit of the pixel-centre ray, with the interpolated normal
//! turned to face the camera; background pixels get 1 and `covered = false`).
//!
//! Inter-object AO: `occluders=others` counts only the other objects (instances) of the scene
//! as occluders of each receiver — the quantity AO fields and proximity grids compute; objects
//! marked receiver-only (`Instance::occluder` false) occlude nothing then.
//! `occluders=own` is the converse, self-occlusion only: each object as if it were alone
//! (what a method without inter-object occlusion can at best reach).
//!
//! Deviations: none from eq. 1. Rays below the geometric surface (possible where an
//! interpolated normal differs from the face normal) hit that surface and count as blocked,
//! as they would in a renderer.
//!
//! # Example
//!
//! A ball resting on a floor: the floor darkens under the ball and stays open at its corner.
//!
//! ```
//! use aokit::method::{no_progress, Params, Receivers};
//! use aokit::{mesh::shapes, registry, scene::Scene};
//! use glam::Vec3;
//!
//! let floor = shapes::plane_grid(Vec3::ZERO, 2.0, 16);
//! let ball = shapes::uv_sphere(Vec3::new(0.0, 0.5, 0.0), 0.5, 12, 24);
//! let scene = Scene::from_meshes(vec![floor, ball]);
//! let method = registry::create("reference", &Params::parse_list("samples=64").unwrap()).unwrap();
//! let mut prepared = method.prepare(&scene).unwrap();
//! let v = prepared.evaluate(&Receivers::Vertices, &no_progress).unwrap().visibility;
//! let world = scene.world();
//! let at = |p: Vec3| (0..v.len()).min_by(|&i, &j| {
//!     world.positions[i].distance(p).total_cmp(&world.positions[j].distance(p))
//! }).unwrap();
//! let (under, corner) = (v[at(Vec3::new(0.25, 0.0, 0.0))], v[at(Vec3::new(2.0, 0.0, 2.0))]);
//! assert!(under + 0.2 < corner, "{under} under the ball, {corner} at the corner");
//! ```

use crate::error::{Error, Result};
use crate::mesh::Mesh;
use crate::method::{
    AoMethod, AoOutput, MethodInfo, Params, PreparedAo, Preset, Progress, ReceiverKind, Receivers,
    Scaling,
};
use crate::raytrace::Bvh;
use crate::sampling::{cosine_hemisphere, orthonormal_basis, stratified_2d, Rng};
use crate::scene::Scene;
use glam::Vec3;
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::sync::Arc;

pub const DEFAULT_SAMPLES: u32 = 256;
/// Rays per receiver at most: each thread holds one receiver's directions (12 bytes a ray).
pub const MAX_SAMPLES: u32 = 1 << 24;

pub static INFO: MethodInfo = MethodInfo {
    name: "reference",
    title: "Monte Carlo ray-traced reference (eq. 1)",
    paper: "Knecht 2007, §1.2 eq. 1; Pharr, Jakob & Humphreys, PBR 4th ed. (AOIntegrator)",
    receivers: &[
        ReceiverKind::Vertices,
        ReceiverKind::Points,
        ReceiverKind::Pixels,
    ],
    params: ReferenceSettings::PARAMS,
    presets: &[
        Preset {
            name: "preview",
            params: "samples=16",
            compare: true,
        },
        Preset {
            name: "draft",
            params: "samples=64",
            compare: true,
        },
        Preset {
            name: "default",
            params: "samples=256",
            compare: true,
        },
        Preset {
            name: "final",
            params: "samples=1024",
            compare: false,
        },
    ],
    inter_object: false,
    survey: None,
    complexity: "O(n_r N log n_t)",
    scaling: Scaling::Vertices,
    // Declared on the quick conformance corpus (eval::conformance; BENCHMARKS has the full
    // one): the largest error measured there, with a margin.
    conformance: crate::method::Conformance {
        vertices: Some(0.012),
        points: Some(0.012),
        pixels: Some(0.012),
        limits: &[],
    },
};

crate::settings! {
    /// Settings of the reference estimator.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct ReferenceSettings for "reference" {
        samples: u32 = "256", "rays per receiver (cosine-weighted, stratified)", unit "rays",
            valid "in 1..=16777216" if |v| (1..=MAX_SAMPLES).contains(v);
        /// `inf` is exactly eq. 1.
        max_distance: f32 = "inf", "occluders farther than this are ignored (scene units; inf = eq. 1)",
            unit "scene units", valid "positive" if |v| *v > 0.0;
        seed: u64 = "0", "random seed; results depend only on it and the receiver index";
        occluders: OccluderSet = "all", "all; others: only other objects of the scene occlude (inter-object AO); own: only the receiver's own object (self-occlusion)";
    }
}

crate::choices! {
    /// Which of a scene's objects (instances) may occlude a receiver.
    pub enum OccluderSet {
        /// Every triangle of the scene: eq. 1.
        All = "all",
        /// Only the other objects (receiver-only objects excluded): inter-object AO, the
        /// quantity AO fields and proximity grids compute.
        Others = "others",
        /// Only the receiver's own object: self-occlusion, each object as if it were alone.
        Own = "own",
    }
}

/// One receiver's estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    pub visibility: f32,
    pub std_error: f32,
    pub bent_normal: Vec3,
}

/// The reference method: a BVH over the scene and the estimator above.
pub struct ReferenceAo {
    pub settings: ReferenceSettings,
}

impl ReferenceAo {
    pub fn new(settings: ReferenceSettings) -> Self {
        ReferenceAo { settings }
    }

    pub fn from_params(p: &Params) -> Result<Self> {
        Ok(Self::new(ReferenceSettings::from_params(p)?))
    }
}

/// The reference prepared for a scene: the scene's shared BVH and, unless every triangle
/// occludes, per instance a BVH of the triangles that may occlude it (None if there are none)
/// with the instance of each world vertex and triangle.
pub struct PreparedReference {
    settings: ReferenceSettings,
    bvh: Arc<Bvh>,
    mesh: Arc<Mesh>,
    per_object: Vec<Option<Bvh>>,
    vertex_object: Vec<u32>,
    triangle_object: Vec<u32>,
}

impl PreparedReference {
    pub fn new(settings: ReferenceSettings, scene: &Scene) -> Self {
        let mesh = Arc::clone(scene.world());
        let bvh = Arc::clone(scene.bvh());
        let set = settings.occluders;
        let (mut per_object, mut vertex_object, mut triangle_object) =
            (Vec::new(), Vec::new(), Vec::new());
        if set != OccluderSet::All {
            (vertex_object, triangle_object) = scene.object_ids();
            let instances = scene.instances();
            per_object = (0..instances.len())
                .map(|k| {
                    let occludes = |o: u32| match set {
                        OccluderSet::Own => o == k as u32,
                        _ => o != k as u32 && instances[o as usize].occluder,
                    };
                    let tris: Vec<[u32; 3]> = mesh
                        .triangles
                        .iter()
                        .zip(&triangle_object)
                        .filter(|(_, &o)| occludes(o))
                        .map(|(t, _)| *t)
                        .collect();
                    (!tris.is_empty()).then(|| Bvh::new(&mesh.positions, &tris))
                })
                .collect();
        }
        PreparedReference {
            settings,
            bvh,
            mesh,
            per_object,
            vertex_object,
            triangle_object,
        }
    }

    /// The scene's BVH.
    pub fn bvh(&self) -> &Bvh {
        &self.bvh
    }

    /// Estimates visibility at `p` with unit normal `n`; `stream` selects the random stream.
    /// `scratch` holds the sample points between calls (no allocation per receiver).
    pub fn estimate(&self, p: Vec3, n: Vec3, stream: u64, scratch: &mut Scratch) -> Estimate {
        estimate(
            &self.bvh,
            &self.settings,
            RayStart::Offset(self.bvh.offset_origin(p, n)),
            n,
            stream,
            scratch,
        )
    }
}

/// The reference's three outputs, written by index from the tasks of a parallel loop
/// ([`PreparedReference::at_points`]).
struct Outputs {
    visibility: *mut f32,
    std_error: *mut f32,
    bent_normals: *mut Vec3,
}

// SAFETY: the tasks write disjoint indices (see `Outputs::write`'s caller).
unsafe impl Sync for Outputs {}

impl Outputs {
    /// # Safety
    /// `i` is within the outputs, and no other task writes it.
    unsafe fn write(&self, i: usize, e: Estimate) {
        *self.visibility.add(i) = e.visibility;
        *self.std_error.add(i) = e.std_error;
        *self.bent_normals.add(i) = e.bent_normal;
    }
}

/// Where a receiver's rays start.
#[derive(Clone, Copy)]
enum RayStart {
    /// An origin already offset from the surface (for points computed from a hit).
    Offset(Vec3),
    /// A corner of the mesh, offset in the tree's own frame
    /// ([`Bvh::occluded_bundle_from_corner`]).
    Corner(Vec3),
}

/// Per-thread buffers of the estimator, reused from receiver to receiver.
#[derive(Default)]
pub struct Scratch {
    points: Vec<[f32; 2]>,
    dirs: Vec<Vec3>,
    occluded: Vec<bool>,
}

/// The estimator proper. The receiver's rays share their origin, so they go to the BVH as one
/// bundle.
fn estimate(
    bvh: &Bvh,
    s: &ReferenceSettings,
    start: RayStart,
    n: Vec3,
    stream: u64,
    scratch: &mut Scratch,
) -> Estimate {
    let mut rng = Rng::new(s.seed, stream);
    stratified_2d(&mut rng, s.samples as usize, &mut scratch.points);
    let (t, b) = orthonormal_basis(n);
    scratch.dirs.clear();
    scratch.dirs.extend(scratch.points.iter().map(|&u| {
        let l = cosine_hemisphere(u);
        t * l.x + b * l.y + n * l.z
    }));
    scratch.occluded.clear();
    scratch.occluded.resize(scratch.dirs.len(), false);
    match start {
        RayStart::Offset(origin) => bvh.occluded_bundle(
            origin,
            &scratch.dirs,
            0.0,
            s.max_distance,
            &mut scratch.occluded,
        ),
        RayStart::Corner(p) => bvh.occluded_bundle_from_corner(
            p,
            n,
            &scratch.dirs,
            0.0,
            s.max_distance,
            &mut scratch.occluded,
        ),
    }
    let mut open = 0u32;
    let mut bent = Vec3::ZERO;
    for (&d, &blocked) in scratch.dirs.iter().zip(&scratch.occluded) {
        if !blocked {
            open += 1;
            bent += d;
        }
    }
    let count = s.samples as f32;
    let v = open as f32 / count;
    let std_error = if s.samples > 1 {
        (v * (1.0 - v) / (count - 1.0)).sqrt()
    } else {
        0.5
    };
    Estimate {
        visibility: v,
        std_error,
        bent_normal: bent.normalize_or_zero(),
    }
}

/// Chunk of receivers handed to one task: large enough to amortize scheduling, small enough
/// to balance two cores on meshes whose cost varies across the surface.
const CHUNK: usize = 64;

impl AoMethod for ReferenceAo {
    fn info(&self) -> &'static MethodInfo {
        &INFO
    }

    fn params(&self) -> BTreeMap<String, String> {
        self.settings.to_params()
    }

    fn prepare(&self, scene: &Scene) -> Result<Box<dyn PreparedAo>> {
        Ok(Box::new(PreparedReference::new(self.settings, scene)))
    }
}

impl PreparedAo for PreparedReference {
    fn memory_bytes(&self) -> usize {
        self.bvh.memory_bytes()
    }

    fn shared_use(&self) -> crate::scene::SharedUse {
        crate::scene::SharedUse {
            world: true,
            bvh: true,
        }
    }

    fn next_frame(&mut self, scene: &Scene) -> Result<()> {
        *self = PreparedReference::new(self.settings, scene);
        Ok(())
    }

    fn evaluate(&mut self, receivers: &Receivers, progress: Progress) -> Result<AoOutput> {
        self.evaluate_at(receivers, progress)
    }
}

impl PreparedReference {
    fn evaluate_at(&self, receivers: &Receivers, progress: Progress) -> Result<AoOutput> {
        let (bvh, mesh) = (&*self.bvh, &*self.mesh);
        let s = &self.settings;
        match *receivers {
            // The reference traces each pixel's own ray: a rendered G-buffer gives only the view.
            Receivers::Rendered(layers) => {
                let g = layers
                    .first()
                    .ok_or_else(|| Error::parameter("reference: no rendered G-buffer given"))?;
                self.evaluate_at(
                    &Receivers::Pixels {
                        camera: &g.camera,
                        width: g.width,
                        height: g.height,
                    },
                    progress,
                )
            }
            Receivers::Vertices => {
                Ok(self.at_points(&mesh.positions, &mesh.normals, true, progress))
            }
            Receivers::Points { positions, normals } => {
                if s.occluders != OccluderSet::All {
                    return Err(Error::parameter(format!(
                        "reference: occluders={} needs vertex or pixel receivers (points belong to no object)",
                        s.occluders.name()
                    )));
                }
                if positions.len() != normals.len() {
                    return Err(Error::parameter("points and normals differ in count"));
                }
                if positions.iter().chain(normals).any(|v| !v.is_finite()) {
                    return Err(Error::parameter(
                        "receiver points and normals must be finite",
                    ));
                }
                let unit: Vec<Vec3> = normals.iter().map(|n| n.normalize_or_zero()).collect();
                Ok(self.at_points(positions, &unit, false, progress))
            }
            Receivers::Pixels {
                camera,
                width,
                height,
            } => {
                camera.validate().map_err(Error::parameter)?;
                let view = crate::raster::gbuffer::View::new(camera, width, height);
                let count = width as usize * height as usize;
                let results: Vec<(Estimate, bool)> = (0..count)
                    .into_par_iter()
                    .with_min_len(CHUNK)
                    .map_init(Scratch::default, |scratch, i| {
                        let (x, y) = ((i % width as usize) as u32, (i / width as usize) as u32);
                        let (o, d) = view.ray(x, y);
                        let r = match bvh.closest_hit(o, d, 0.0, f32::INFINITY) {
                            None => (
                                Estimate {
                                    visibility: 1.0,
                                    std_error: 0.0,
                                    bent_normal: Vec3::ZERO,
                                },
                                false,
                            ),
                            Some(hit) => {
                                let (p, ng, ns) = crate::raster::gbuffer::surface_point(
                                    mesh,
                                    mesh.triangles[hit.triangle as usize],
                                    hit.u,
                                    hit.v,
                                    d,
                                );
                                let object = (self.settings.occluders != OccluderSet::All)
                                    .then(|| self.triangle_object[hit.triangle as usize]);
                                let e = match self.occluders_of(object) {
                                    Some(occ) => estimate(
                                        occ,
                                        s,
                                        RayStart::Offset(bvh.offset_origin(p, ng)),
                                        ns,
                                        i as u64,
                                        scratch,
                                    ),
                                    None => Estimate {
                                        visibility: 1.0,
                                        std_error: 0.0,
                                        bent_normal: Vec3::ZERO,
                                    },
                                };
                                (e, true)
                            }
                        };
                        if i % CHUNK == CHUNK - 1 {
                            progress(CHUNK as u64);
                        }
                        r
                    })
                    .collect();
                let covered_n = results.iter().filter(|r| r.1).count() as u64;
                Ok(AoOutput {
                    visibility: results.iter().map(|r| r.0.visibility).collect(),
                    std_error: Some(results.iter().map(|r| r.0.std_error).collect()),
                    bent_normals: Some(results.iter().map(|r| r.0.bent_normal).collect()),
                    covered: Some(results.iter().map(|r| r.1).collect()),
                    rays: count as u64 + covered_n * s.samples as u64,
                    ..AoOutput::default()
                })
            }
        }
    }
}

impl PreparedReference {
    /// The BVH whose triangles may occlude a receiver on `object` (None: nothing may).
    fn occluders_of(&self, object: Option<u32>) -> Option<&Bvh> {
        match object {
            Some(k) if self.settings.occluders != OccluderSet::All => {
                self.per_object[k as usize].as_ref()
            }
            _ => Some(&self.bvh),
        }
    }

    /// `corners`: the points are the mesh's vertices, exact in the tree's frame (offset there);
    /// else points given in world coordinates, whose own rounding there the offset must cover
    /// (a centroid computed 10⁴ from the origin lies off its triangle by f32's rounding at 10⁴).
    fn at_points(
        &self,
        positions: &[Vec3],
        normals: &[Vec3],
        corners: bool,
        progress: Progress,
    ) -> AoOutput {
        let s = &self.settings;
        let objects = (s.occluders != OccluderSet::All).then_some(&self.vertex_object);
        // Traced in the order of a Morton curve over the points (`spatial_order`: on a mesh
        // whose vertex order is not spatial, twice as fast), each with its own random stream,
        // so the estimates are those of any order. Written straight into the outputs by index:
        // a vector of estimates beside them held 20 more bytes per vertex at a bake's peak.
        let order = crate::raytrace::spatial_order(positions);
        let n = positions.len();
        let mut visibility = vec![0f32; n];
        let mut std_error = vec![0f32; n];
        let mut bent_normals = vec![Vec3::ZERO; n];
        let out = Outputs {
            visibility: visibility.as_mut_ptr(),
            std_error: std_error.as_mut_ptr(),
            bent_normals: bent_normals.as_mut_ptr(),
        };
        order
            .par_iter()
            .enumerate()
            .with_min_len(CHUNK)
            .for_each_init(Scratch::default, |scratch, (j, &i)| {
                let i = i as usize;
                let n = normals[i];
                let occluders = self.occluders_of(objects.map(|o| o[i]));
                let r = match occluders {
                    // No face uses this vertex (or the caller gave no direction), or no other
                    // object may occlude it: nothing to occlude.
                    Some(bvh) if n != Vec3::ZERO => {
                        let start = if corners {
                            RayStart::Corner(positions[i])
                        } else {
                            RayStart::Offset(bvh.offset_origin(positions[i], n))
                        };
                        estimate(bvh, s, start, n, i as u64, scratch)
                    }
                    _ => Estimate {
                        visibility: 1.0,
                        std_error: 0.0,
                        bent_normal: Vec3::ZERO,
                    },
                };
                // SAFETY: `order` is a permutation of `0..n` (`spatial_order`), so each index
                // is written by exactly one task, and the outputs outlive the loop.
                unsafe { out.write(i, r) };
                if j % CHUNK == CHUNK - 1 {
                    progress(CHUNK as u64);
                }
            });
        let traced = normals.iter().filter(|n| **n != Vec3::ZERO).count() as u64;
        AoOutput {
            visibility,
            std_error: Some(std_error),
            bent_normals: Some(bent_normals),
            rays: traced * s.samples as u64,
            ..AoOutput::default()
        }
    }
}
