//! The light sphere: per-vertex visibility from depth maps rendered along many directions.
//!
//! This work is based on: M. Sattler, R. Sarlette, G. Zachmann & R. Klein, "Hardware-accelerated
//! ambient occlusion computation", VMV 2004 (the report's §3.3), in the depth-map form MeshLab's
//! ambient-occlusion filter uses.
//!
//! Directions `l_j`: the vertices of an octahedron subdivided `level` times (6, 18, 66, 258,
//! 1026, … directions), each weighted by its solid angle `w_j` — a third of the spherical area of
//! the subdivided faces around it, so `Σ w_j = 4π` exactly (ERRATA: the directions are not equal
//! in solid angle). Per direction an orthographic depth map of the whole scene (`resolution²`,
//! covering its bounding sphere) gives `V_ij`: vertex i sees direction j when no surface lies
//! above it in the map, up to a bias. Eq. 13 with the ERRATA's indices and normalization:
//! `visibility_i = 1/π · Σ_j w_j · V_ij · max(0, n_i·l_j)`, except that π — the exact cosine
//! integral — is replaced by the directions' own quadrature of it, `Σ_j w_j · max(0, n_i·l_j)`,
//! within about 1 % of π: a vertex that sees every direction is then exactly 1 (an open plane
//! read 0.992 with π), and the quadrature's error cancels between numerator and denominator.
//!
//! Bias against acne: a vertex is lit when its height along `l_j` is within
//! `bias · texel · (1 + tan θ)` of the map's nearest surface (θ the angle between `n_i` and
//! `l_j`; the tangent is capped at 10): a constant texel-sized offset plus a slope-scaled one.
//!
//! The vertex's own faces: a depth map cannot tell the faces at a vertex from the vertex (their
//! height there is the vertex's, within the bias), so a direction that leaves through one of
//! them — behind an adjacent face at a concave crease, such as the inside edge of a box — would
//! pass the depth test. A lit direction is therefore also traced against the triangles at the
//! vertex's position and their neighbours that rise above its tangent plane, from just above
//! it (exactly); the inside of a closed box is then exactly 0, where the depth test alone left
//! it far too open. A direction steeper than the highest elevation at which the vertex sees any
//! of those triangles (bounded exactly per triangle: its corners' spherical triangle, or its
//! wedge when the vertex is a corner) skips the test. On the bunny (a noisy scan: most vertices
//! have a neighbour above their tangent plane) the test lengthens the evaluation and lowers the
//! error against the reference (BENCHMARKS.md, section "Robustness: origin offsets, degenerate
//! input, the vertex-ring tests, hostile files, 2026-12-16").
//!
//! Surfaces near the vertex: the depth test cannot tell a surface within its bias of the vertex
//! from the vertex, so another part's face where parts touch (the ground under a crate's
//! corner, a wall standing on the ground), a tooth against a lip or a lid on a box passed it
//! and read open — the leak, one-sided (too open) on a few per cent of the vertices of props
//! and characters. Every triangle that passes within `NEAR_TEXELS` (2) biased texels of a vertex
//! therefore joins its ring and is tested exactly like the ring, from the ring test's start
//! moved in front of surfaces through it as the reference's rays start
//! ([`crate::raytrace::Bvh::contact_clearance`]); found through the scene's BVH (the one
//! the reference traces, built once per pose and shared). BENCHMARKS ("Real assets: contacts, the light sphere's leak and four new classes")
//! has the errors before and after.
//!
//! Scale: maps cover the scene's bounding sphere, so texels (and the bias) grow with the scene,
//! not with its detail. Occluders a few texels away from a vertex over a scene-sized ground,
//! beyond the near triangles' reach, are still judged by the depth test alone: raise
//! `resolution` for such scenes.
//!
//! Environment lighting (§3.3.3, 4): with `environment=FILE` (an equirectangular PNG, JPEG or
//! HDR, +Y up) each direction carries `I_j`, the map averaged over the cap of solid angle `w_j`
//! around `l_j` — the map blurred to the footprint of one direction — and the vertex radiance of
//! a white Lambertian surface is `1/π · Σ_j w_j · V_ij · max(0, n_i·l_j) · I_j` (ERRATA eq. 13).
//!
//! Progressive refinement (§3.3.3, 3): subdivision level L's directions begin with level L−1's
//! (subdivision appends midpoints), so [`Progressive`] keeps each rendered direction's vertex
//! visibility bits and, when asked for a finer level on a resting mesh, renders only the new
//! directions; [`Progressive::moved`] discards them when the mesh moves. Its result at a level
//! is bit-identical to a direct evaluation at that level (tested).
//!
//! `max_distance` (eq. 1's bound): a direction is occluded only when the depth map's surface lies
//! above the vertex by at most the distance, as range-checked SSAO does; the vertex-ring test
//! counts hits within it. A depth map keeps only the surface nearest the light, so where
//! several surfaces lie along a direction the outermost decides: a nearer occluder within the
//! distance behind a farther one beyond it is missed. The bound is therefore an upper bound on
//! visibility — exact for one occluding layer (tested on a square over a plane); where layers
//! overlap its error is not measured.
//!
//! Deviations: occlusion queries of 2004 are replaced by depth maps (as MeshLab does). Vertices
//! that no face uses get 1.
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
//! let method = registry::create("lightsphere", &Params::parse_list("level=2,resolution=128").unwrap()).unwrap();
//! let mut prepared = method.prepare(&scene).unwrap();
//! let v = prepared.evaluate(&Receivers::Vertices, &no_progress).unwrap().visibility;
//! let world = scene.world();
//! let at = |p: Vec3| (0..v.len()).min_by(|&i, &j| {
//!     world.positions[i].distance(p).total_cmp(&world.positions[j].distance(p))
//! }).unwrap();
//! let (under, corner) = (v[at(Vec3::new(0.25, 0.0, 0.0))], v[at(Vec3::new(2.0, 0.0, 2.0))]);
//! assert!(under + 0.2 < corner, "{under} under the ball, {corner} at the corner");
//! ```

use crate::environment::Environment;
use crate::error::{Error, Result};
use crate::mesh::Mesh;
use crate::method::{
    AoMethod, AoOutput, MethodInfo, Params, PreparedAo, Preset, Progress, ReceiverKind, Receivers,
    Scaling, SurveyRow,
};
use crate::raster::DepthMap;
use crate::raytrace::Bvh;
use crate::scene::Scene;
use glam::Vec3;
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;

crate::settings! {
    /// Settings of the light sphere.
    #[derive(Debug, Clone, PartialEq)]
    pub struct LightSphereSettings for "lightsphere" {
        level: u32 = "3", "octahedron subdivisions: 0..=6 give 6, 18, 66, 258, 1026, 4098, 16386 directions",
            valid "in 0..=6" if |v| *v <= 6;
        resolution: u32 = "512", "depth-map side in texels (MeshLab's default 512)", unit "texels",
            valid "in 16..=8192" if |v| (16..=8192).contains(v);
        bias: f32 = "1.5", "depth bias in texels (plus the slope-scaled part)", unit "texels",
            valid "a finite non-negative number" if |v| *v >= 0.0 && v.is_finite();
        environment: Option<PathBuf> = "", "equirectangular map (PNG, JPEG or HDR) to light the vertices with, blurred per direction";
        max_distance: f32 = "inf", "occluders higher above the vertex than this along a direction do not count (the depth map's outermost surface decides: an upper bound on visibility where surfaces overlap)",
            unit "scene units", valid "positive" if |v| *v > 0.0;
    }
}

pub static INFO: MethodInfo = MethodInfo {
    name: "lightsphere",
    title: "Light sphere: depth maps from many directions (Sattler et al.)",
    paper: "Sattler, Sarlette, Zachmann & Klein 2004, VMV (report §3.3)",
    receivers: &[ReceiverKind::Vertices],
    params: LightSphereSettings::PARAMS,
    presets: &[
        Preset {
            name: "18x256",
            params: "level=1,resolution=256",
            compare: false,
        },
        Preset {
            name: "18x512",
            params: "level=1,resolution=512",
            compare: false,
        },
        Preset {
            name: "18x1024",
            params: "level=1,resolution=1024",
            compare: false,
        },
        Preset {
            name: "66x256",
            params: "level=2,resolution=256",
            compare: true,
        },
        Preset {
            name: "66x512",
            params: "level=2,resolution=512",
            compare: false,
        },
        Preset {
            name: "66x1024",
            params: "level=2,resolution=1024",
            compare: false,
        },
        Preset {
            name: "258x256",
            params: "level=3,resolution=256",
            compare: false,
        },
        Preset {
            name: "258x512",
            params: "level=3,resolution=512",
            compare: true,
        },
        Preset {
            name: "258x1024",
            params: "level=3,resolution=1024",
            compare: false,
        },
        Preset {
            name: "1026x256",
            params: "level=4,resolution=256",
            compare: false,
        },
        Preset {
            name: "1026x512",
            params: "level=4,resolution=512",
            compare: false,
        },
        Preset {
            name: "1026x1024",
            params: "level=4,resolution=1024",
            compare: true,
        },
    ],
    inter_object: false,
    survey: Some(SurveyRow {
        section: "3.3",
        family: "vertex",
        p: "-",
        i: "+",
        s: "+",
        d: "+",
    }),
    complexity: "O(n_l)",
    scaling: Scaling::Directions {
        param: "level",
        counts: &[(1, 18), (2, 66), (3, 258), (4, 1026)],
    },
    // Declared on the quick conformance corpus (eval::conformance; BENCHMARKS has the full
    // one): the largest error measured there, with a margin.
    conformance: crate::method::Conformance {
        vertices: Some(0.06),
        points: None,
        pixels: None,
        limits: &[],
    },
};

/// Directions of an octahedron subdivided `level` times, with their solid angles (sum 4π).
pub fn octahedron_directions(level: u32) -> (Vec<Vec3>, Vec<f32>) {
    let mut verts = vec![Vec3::X, -Vec3::X, Vec3::Y, -Vec3::Y, Vec3::Z, -Vec3::Z];
    let mut faces: Vec<[usize; 3]> = vec![
        [0, 2, 4],
        [2, 1, 4],
        [1, 3, 4],
        [3, 0, 4],
        [2, 0, 5],
        [1, 2, 5],
        [3, 1, 5],
        [0, 3, 5],
    ];
    for _ in 0..level {
        let mut mid: std::collections::HashMap<(usize, usize), usize> =
            std::collections::HashMap::new();
        let mut midpoint = |a: usize, b: usize, verts: &mut Vec<Vec3>| {
            *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
                verts.push((verts[a] + verts[b]).normalize());
                verts.len() - 1
            })
        };
        let mut next = Vec::with_capacity(faces.len() * 4);
        for [a, b, c] in faces {
            let (ab, bc, ca) = (
                midpoint(a, b, &mut verts),
                midpoint(b, c, &mut verts),
                midpoint(c, a, &mut verts),
            );
            next.extend([[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]);
        }
        faces = next;
    }
    let mut weights = vec![0f64; verts.len()];
    for f in &faces {
        let [a, b, c] = f.map(|i| verts[i].as_dvec3());
        // Van Oosterom & Strackee: tan(Ω/2) = |a·(b×c)| / (1 + a·b + b·c + c·a).
        let omega = 2.0
            * a.dot(b.cross(c))
                .abs()
                .atan2(1.0 + a.dot(b) + b.dot(c) + c.dot(a));
        for &i in f {
            weights[i] += omega / 3.0;
        }
    }
    (verts, weights.into_iter().map(|w| w as f32).collect())
}

/// The light-sphere method.
pub struct LightSphereAo {
    pub settings: LightSphereSettings,
    /// The environment map, read when the method is created (so a missing file is refused
    /// before any work).
    map: Option<Arc<Environment>>,
}

impl LightSphereAo {
    pub fn from_params(p: &Params) -> Result<Self> {
        let settings = LightSphereSettings::from_params(p)?;
        let map = match &settings.environment {
            Some(path) => Some(Arc::new(Environment::load(path)?)),
            None => None,
        };
        Ok(LightSphereAo { settings, map })
    }
}

/// The light sphere prepared for a scene: nothing is precomputed (§3.3), the depth maps are
/// rendered at evaluation.
pub struct PreparedLightSphere {
    s: LightSphereSettings,
    map: Option<Arc<Environment>>,
    mesh: Arc<Mesh>,
    /// The scene's BVH of `mesh` (shared with other methods): the near triangles of [`Rings`].
    bvh: Arc<Bvh>,
}

/// Directions handed to one task: each task owns one depth map and sums its directions in
/// order, and the tasks' sums are added in order, so results do not depend on thread count.
const DIRECTIONS_PER_TASK: usize = 8;

impl AoMethod for LightSphereAo {
    fn info(&self) -> &'static MethodInfo {
        &INFO
    }

    fn params(&self) -> BTreeMap<String, String> {
        self.settings.to_params()
    }

    fn prepare(&self, scene: &Scene) -> Result<Box<dyn PreparedAo>> {
        Ok(Box::new(PreparedLightSphere {
            s: self.settings.clone(),
            map: self.map.clone(),
            mesh: Arc::clone(scene.world()),
            bvh: Arc::clone(scene.bvh()),
        }))
    }
}

impl PreparedAo for PreparedLightSphere {
    fn memory_bytes(&self) -> usize {
        0
    }

    fn next_frame(&mut self, scene: &Scene) -> Result<()> {
        self.mesh = Arc::clone(scene.world());
        self.bvh = Arc::clone(scene.bvh());
        Ok(())
    }

    fn evaluate(&mut self, receivers: &Receivers, progress: Progress) -> Result<AoOutput> {
        if !matches!(receivers, Receivers::Vertices) {
            return Err(Error::parameter("lightsphere: only vertex receivers"));
        }
        let mesh = &*self.mesh;
        let (dirs, weights) = octahedron_directions(self.s.level);
        let radiances = self
            .map
            .as_ref()
            .map(|m| direction_radiances(m, &dirs, &weights));
        let renderer = Renderer::new(
            mesh,
            &self.bvh,
            self.s.resolution,
            self.s.bias,
            self.s.max_distance,
        );
        let sums: Vec<ChunkSum> = dirs
            .par_chunks(DIRECTIONS_PER_TASK)
            .enumerate()
            .map(|(c, ds)| {
                let bits = renderer.render(ds);
                progress(0);
                let range = c * DIRECTIONS_PER_TASK..c * DIRECTIONS_PER_TASK + ds.len();
                chunk_sum(
                    mesh,
                    ds,
                    &weights[range.clone()],
                    &bits,
                    radiances.as_ref().map(|r| &r[range]),
                )
            })
            .collect();
        progress(mesh.vertex_count() as u64);
        Ok(finish(mesh, &sums))
    }
}

/// The radiance each direction carries: the map averaged over its solid angle.
fn direction_radiances(map: &Environment, dirs: &[Vec3], weights: &[f32]) -> Vec<Vec3> {
    dirs.par_iter()
        .zip(weights)
        .map(|(&l, &w)| map.cap_average(l, w))
        .collect()
}

/// Renders depth maps and tests vertices against them.
struct Renderer<'a> {
    mesh: &'a Mesh,
    resolution: u32,
    bias: f32,
    max_distance: f32,
    centre: Vec3,
    radius: f32,
    rings: Rings,
}

/// Per vertex, the triangles with a corner at its position (UV and normal seams included) and
/// their neighbours — what a depth map cannot tell apart from the vertex itself: the other half
/// of a quad whose diagonal misses the vertex lies in the same plane as the half that has it —
/// and every other triangle that passes within [`NEAR_TEXELS`] depth-map texels of it (another
/// part's surface where parts touch, a tooth against a lip: the depth test's bias let those
/// through), as far as they rise above the vertex's tangent plane.
struct Rings {
    start: Vec<u32>,
    triangles: Vec<u32>,
    /// Per vertex, where its ring test starts, relative to it: [`RING_LIFT`] of the ring's
    /// extent along its normal, then clear of other surfaces through that point, as the
    /// reference's rays start ([`crate::raytrace::Bvh::contact_clearance`]).
    origin: Vec<Vec3>,
    /// Per vertex, the sine of the highest elevation above its tangent plane at which it sees
    /// a ring triangle (from the vertex itself; from the lifted start every point sits lower):
    /// a direction steeper than that cannot meet the ring, and skips the test.
    horizon: Vec<f32>,
}

/// The largest `d·n` over the unit directions `d` of the great-circle arc from `u` to `v`
/// (unit vectors, less than π apart): at an end, or where `n` projects onto the arc's plane.
fn arc_max(u: Vec3, v: Vec3, n: Vec3) -> f32 {
    let mut m = u.dot(n).max(v.dot(n));
    let k = u.cross(v);
    let q = n - k * (n.dot(k) / k.length_squared().max(f32::MIN_POSITIVE));
    if q.length_squared() > 0.0 {
        let q = q.normalize();
        if u.cross(q).dot(k) >= 0.0 && q.cross(v).dot(k) >= 0.0 {
            m = m.max(q.dot(n));
        }
    }
    m
}

/// The largest elevation sine `d·n` at which the vertex at the origin sees triangle
/// `corners` (relative to it): over the spherical triangle of its corners' directions, or over
/// the planar wedge of directions when one corner is the vertex itself.
fn highest_elevation(corners: [Vec3; 3], n: Vec3) -> f32 {
    let at_vertex = corners.iter().position(|c| *c == Vec3::ZERO);
    let dirs: Vec<Vec3> = corners
        .iter()
        .filter(|c| **c != Vec3::ZERO)
        .map(|c| c.normalize())
        .collect();
    match (at_vertex, dirs.as_slice()) {
        (Some(_), [u, v]) => arc_max(*u, *v, n),
        (None, [u, v, w]) => {
            let (a, b, c) = (n.dot(u.cross(*v)), n.dot(v.cross(*w)), n.dot(w.cross(*u)));
            if (a >= 0.0 && b >= 0.0 && c >= 0.0) || (a <= 0.0 && b <= 0.0 && c <= 0.0) {
                return 1.0; // the normal points into the triangle
            }
            arc_max(*u, *v, n)
                .max(arc_max(*v, *w, n))
                .max(arc_max(*w, *u, n))
        }
        // Degenerate (two corners at the vertex): nothing to see but keep the test.
        _ => 1.0,
    }
}

/// Slack on [`Rings::horizon`] for rounding in the bound and the edge widening of the test.
const HORIZON_MARGIN: f32 = 1e-3;

impl Rings {
    /// `near`: how close another triangle of `bvh` (`mesh`'s) must pass to a vertex to join
    /// its ring.
    fn new(mesh: &Mesh, bvh: &Bvh, near: f32) -> Rings {
        let points: Vec<[f32; 3]> = mesh.positions.iter().map(|p| p.to_array()).collect();
        let (unique, remap) = meshopt::generate_vertex_remap(&points, None);
        // One-rings by welded position (compressed rows).
        let mut first = vec![0u32; unique + 1];
        for t in &mesh.triangles {
            for &i in t {
                first[remap[i as usize] as usize + 1] += 1;
            }
        }
        for k in 1..first.len() {
            first[k] += first[k - 1];
        }
        let mut fill = first.clone();
        let mut one = vec![0u32; first[unique] as usize];
        for (ti, t) in mesh.triangles.iter().enumerate() {
            for &i in t {
                let w = remap[i as usize] as usize;
                one[fill[w] as usize] = ti as u32;
                fill[w] += 1;
            }
        }
        let ring = |w: usize| &one[first[w] as usize..first[w + 1] as usize];
        // Two-rings, per welded position, sorted and without repeats.
        let mut start = vec![0u32; unique + 1];
        let mut triangles = Vec::new();
        let mut scratch = Vec::new();
        for w in 0..unique {
            scratch.clear();
            for &t in ring(w) {
                for &k in &mesh.triangles[t as usize] {
                    scratch.extend_from_slice(ring(remap[k as usize] as usize));
                }
            }
            scratch.sort_unstable();
            scratch.dedup();
            triangles.extend_from_slice(&scratch);
            start[w + 1] = triangles.len() as u32;
        }
        // Per vertex, the triangles of its position's two-ring and those passing near it that
        // rise above its tangent plane: only those can meet a ray that leaves just above the
        // vertex upwards (on flat and convex ground the list is empty and the test costs
        // nothing).
        let mut per_vertex = Vec::new();
        let mut bounds = Vec::with_capacity(mesh.vertex_count() + 1);
        let mut origin = Vec::with_capacity(mesh.vertex_count());
        let mut horizon = Vec::with_capacity(mesh.vertex_count());
        let mut candidates = Vec::new();
        bounds.push(0u32);
        for (i, (&p, &n)) in mesh.positions.iter().zip(&mesh.normals).enumerate() {
            let w = remap[i] as usize;
            candidates.clear();
            candidates.extend_from_slice(&triangles[start[w] as usize..start[w + 1] as usize]);
            if n != Vec3::ZERO {
                bvh.triangles_near(p, near, &mut candidates);
                candidates.sort_unstable();
                candidates.dedup();
            }
            let (mut extent, mut high) = (0f32, -1f32);
            for &t in &candidates {
                let corners = mesh.triangles[t as usize].map(|k| mesh.positions[k as usize] - p);
                extent = corners
                    .iter()
                    .fold(extent, |e, v| e.max(v.abs().max_element()));
                if corners.iter().any(|v| v.dot(n) > 0.0) {
                    per_vertex.push(t);
                    high = high.max(highest_elevation(corners, n));
                }
            }
            bounds.push(per_vertex.len() as u32);
            let lift = extent * RING_LIFT;
            let clear = bvh.contact_clearance(p + n * lift, 0.5 * lift, 2.0 * lift);
            origin.push(n * lift + clear);
            horizon.push(high + HORIZON_MARGIN);
        }
        Rings {
            start: bounds,
            triangles: per_vertex,
            origin,
            horizon,
        }
    }

    /// Whether the ray leaving vertex `i` (position `p`, normal `n`) along `l` runs into one of
    /// the triangles at its position: the inside edge or corner of a box, where the adjacent
    /// faces block everything behind their planes. The ray starts a tiny lift along `n` above
    /// the vertex, in coordinates relative to it (exact at any offset), as the reference's do.
    /// Hits count up to `max_distance` along the ray.
    fn blocks(&self, mesh: &Mesh, i: usize, p: Vec3, n: Vec3, l: Vec3, max_distance: f32) -> bool {
        let ring = &self.triangles[self.start[i] as usize..self.start[i + 1] as usize];
        if ring.is_empty() || l.dot(n) > self.horizon[i] {
            return false;
        }
        let corners = |t: u32| mesh.triangles[t as usize].map(|k| mesh.positions[k as usize] - p);
        let origin = self.origin[i];
        ring.iter().any(|&t| {
            let [a, b, c] = corners(t);
            // Wholly behind the ray's start: it cannot be hit (most of the ring, for most
            // directions; cheaper than the full test).
            if a.dot(l) <= 0.0 && b.dot(l) <= 0.0 && c.dot(l) <= 0.0 {
                return false;
            }
            let (e1, e2) = (b - a, c - a);
            let q = l.cross(e2);
            let det = e1.dot(q);
            if det == 0.0 {
                return false;
            }
            let inv = 1.0 / det;
            let s = origin - a;
            let u = s.dot(q) * inv;
            let r = s.cross(e1);
            let v = l.dot(r) * inv;
            // Edges count a little wide: a ray between two ring triangles must not slip
            // through the crack Möller–Trumbore's rounding leaves along their shared edge.
            const EDGE: f32 = 1e-5;
            let t = e2.dot(r) * inv;
            u >= -EDGE && v >= -EDGE && u + v <= 1.0 + EDGE && t > 0.0 && t < max_distance
        })
    }
}

/// How near, in depth-map texels times the bias, another triangle must pass to a vertex to be
/// tested exactly with its ring: the depth test cannot tell surfaces within its bias of the
/// vertex from the vertex (the slope-scaled part grows the reach of grazing directions further;
/// those carry little cosine weight).
const NEAR_TEXELS: f32 = 2.0;

/// The lift of a vertex's ring test, as a share of its ring's extent.
const RING_LIFT: f32 = 1.0 / 65_536.0;

/// One bit per vertex: set where the vertex faces the direction and passes its depth test.
type VertexBits = Vec<u64>;

impl<'a> Renderer<'a> {
    /// `bvh`: of `mesh`'s triangles.
    fn new(mesh: &'a Mesh, bvh: &Bvh, resolution: u32, bias: f32, max_distance: f32) -> Self {
        let (lo, hi) = mesh.bounds();
        let radius = (hi - lo).length() * 0.5 * 1.01;
        let texel = 2.0 * radius / resolution as f32;
        Renderer {
            mesh,
            resolution,
            bias,
            max_distance,
            centre: (lo + hi) * 0.5,
            radius,
            rings: Rings::new(mesh, bvh, NEAR_TEXELS * bias * texel),
        }
    }

    /// The visibility bits of each direction in `dirs`, rendered with one depth map.
    fn render(&self, dirs: &[Vec3]) -> Vec<VertexBits> {
        let mesh = self.mesh;
        let n = mesh.vertex_count();
        let mut map = DepthMap::new(self.resolution, dirs[0], self.centre, self.radius);
        let mut projected = Vec::with_capacity(n);
        dirs.iter()
            .map(|&l| {
                map.reset(l, self.centre, self.radius);
                map.rasterize(&mesh.positions, &mesh.triangles, &mut projected);
                let mut bits = vec![0u64; n.div_ceil(64)];
                for (i, (&p, &nrm)) in mesh.positions.iter().zip(&mesh.normals).enumerate() {
                    let c = nrm.dot(l);
                    if c <= 0.0 {
                        continue;
                    }
                    let tan = ((1.0 - c * c).max(0.0).sqrt() / c).min(10.0);
                    let slack = self.bias * map.texel * (1.0 + tan);
                    let above = map.nearest_height(p) - map.height(p);
                    if (above <= slack || above > self.max_distance)
                        && !self.rings.blocks(mesh, i, p, nrm, l, self.max_distance)
                    {
                        bits[i / 64] |= 1 << (i % 64);
                    }
                }
                bits
            })
            .collect()
    }
}

/// Per vertex, `Σ_j w_j V_ij max(0, n_i·l_j)` over one chunk of directions, the same weighted
/// by the directions' radiances when there is an environment, and the cosine lobe
/// `Σ_j w_j max(0, n_i·l_j)` that the sum reaches when nothing is occluded.
struct ChunkSum {
    visibility: Vec<f32>,
    radiance: Option<Vec<Vec3>>,
    lobe: Vec<f32>,
}

fn chunk_sum(
    mesh: &Mesh,
    dirs: &[Vec3],
    weights: &[f32],
    bits: &[VertexBits],
    radiances: Option<&[Vec3]>,
) -> ChunkSum {
    let n = mesh.vertex_count();
    let mut visibility = vec![0f32; n];
    let mut lobe = vec![0f32; n];
    let mut radiance = radiances.map(|_| vec![Vec3::ZERO; n]);
    for (j, ((&l, &w), b)) in dirs.iter().zip(weights).zip(bits).enumerate() {
        for (i, nrm) in mesh.normals.iter().enumerate() {
            let c = w * nrm.dot(l);
            if c <= 0.0 {
                continue;
            }
            // The same additions in the same order as the lobe's: an open vertex's sum equals
            // its lobe bit for bit.
            lobe[i] += c;
            if b[i / 64] & (1 << (i % 64)) != 0 {
                visibility[i] += c;
                if let (Some(r), Some(e)) = (radiance.as_mut(), radiances) {
                    r[i] += e[j] * c;
                }
            }
        }
    }
    ChunkSum {
        visibility,
        radiance,
        lobe,
    }
}

/// Adds the chunks in order (so the result does not depend on how they were scheduled) and
/// normalizes by the quadrature's own cosine lobe rather than by its exact value π: the
/// directions integrate the lobe only to within about 1 % (an open plane read 0.992), and a
/// vertex that sees every direction must be exactly 1.
fn finish(mesh: &Mesh, sums: &[ChunkSum]) -> AoOutput {
    let n = mesh.vertex_count();
    let mut visibility = vec![0f32; n];
    let mut lobe = vec![0f32; n];
    let mut radiance = sums
        .first()
        .and_then(|s| s.radiance.as_ref())
        .map(|_| vec![Vec3::ZERO; n]);
    for c in sums {
        for (v, s) in visibility.iter_mut().zip(&c.visibility) {
            *v += *s;
        }
        for (v, s) in lobe.iter_mut().zip(&c.lobe) {
            *v += *s;
        }
        if let (Some(r), Some(cr)) = (radiance.as_mut(), c.radiance.as_ref()) {
            for (v, s) in r.iter_mut().zip(cr) {
                *v += *s;
            }
        }
    }
    // No lobe: an unused vertex (no normal), or a normal no direction faces.
    let open = |lobe: f32| lobe <= 0.0;
    for (v, &l) in visibility.iter_mut().zip(&lobe) {
        *v = if open(l) {
            1.0
        } else {
            (*v / l).clamp(0.0, 1.0)
        };
    }
    if let Some(r) = radiance.as_mut() {
        for (v, &l) in r.iter_mut().zip(&lobe) {
            *v = if open(l) {
                Vec3::ZERO
            } else {
                (*v / l).max(Vec3::ZERO)
            };
        }
    }
    AoOutput {
        visibility,
        radiance,
        ..AoOutput::default()
    }
}

/// Progressive refinement of the light sphere on one mesh (§3.3.3, 3): coarse while the mesh
/// moves, finer when it rests, rendering each direction once per pose.
pub struct Progressive {
    pub resolution: u32,
    pub bias: f32,
    /// Visibility bits of the directions rendered since the mesh last moved, in direction order.
    bits: Vec<VertexBits>,
    /// Depth maps rendered in all, for cost accounting.
    pub rendered: usize,
}

impl Progressive {
    pub fn new(resolution: u32, bias: f32) -> Self {
        Progressive {
            resolution,
            bias,
            bits: Vec::new(),
            rendered: 0,
        }
    }

    /// The mesh moved or deformed: what was rendered no longer holds.
    pub fn moved(&mut self) {
        self.bits.clear();
    }

    /// Directions rendered for the current pose.
    pub fn directions_done(&self) -> usize {
        self.bits.len()
    }

    /// Visibility (and nothing else) at subdivision `level` for `mesh`, rendering only the
    /// directions of that level not rendered since the last [`Progressive::moved`].
    pub fn evaluate(&mut self, mesh: &Mesh, level: u32) -> Vec<f32> {
        let (dirs, weights) = octahedron_directions(level);
        if self.bits.len() < dirs.len() {
            // A mesh without a scene: its own BVH, for the near triangles of the rings.
            let bvh = Bvh::new(&mesh.positions, &mesh.triangles);
            let renderer = Renderer::new(mesh, &bvh, self.resolution, self.bias, f32::INFINITY);
            // Each depth map is cleared per direction, so bits do not depend on grouping.
            let fresh: Vec<Vec<VertexBits>> = dirs[self.bits.len()..]
                .par_chunks(DIRECTIONS_PER_TASK)
                .map(|ds| renderer.render(ds))
                .collect();
            self.rendered += dirs.len() - self.bits.len();
            self.bits.extend(fresh.into_iter().flatten());
        }
        let sums: Vec<ChunkSum> = dirs
            .par_chunks(DIRECTIONS_PER_TASK)
            .enumerate()
            .map(|(c, ds)| {
                let range = c * DIRECTIONS_PER_TASK..c * DIRECTIONS_PER_TASK + ds.len();
                chunk_sum(mesh, ds, &weights[range.clone()], &self.bits[range], None)
            })
            .collect();
        finish(mesh, &sums).visibility
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn direction_counts_and_weights() {
        for (level, count) in [(0, 6), (1, 18), (2, 66), (3, 258), (4, 1026)] {
            let (d, w) = octahedron_directions(level);
            assert_eq!(d.len(), count);
            let total: f32 = w.iter().sum();
            assert!(
                (total - 4.0 * std::f32::consts::PI).abs() < 1e-3,
                "level {level}: Σw = {total}"
            );
            assert!(d.iter().all(|v| (v.length() - 1.0).abs() < 1e-5));
        }
        // Subdivision appends: each level's directions begin with the previous level's, which
        // is what lets progressive refinement reuse them.
        for level in 1..5 {
            let (coarse, _) = octahedron_directions(level - 1);
            let (fine, _) = octahedron_directions(level);
            assert_eq!(&fine[..coarse.len()], &coarse[..]);
        }
        // The weighted cosine lobe integrates to about π (the sums are normalized by the lobe
        // itself, so that an open vertex is exactly 1).
        let (d, w) = octahedron_directions(4);
        let lobe: f32 = d.iter().zip(&w).map(|(l, &w)| w * l.z.max(0.0)).sum();
        assert!((lobe - std::f32::consts::PI).abs() < 0.01, "{lobe}");
    }
}
