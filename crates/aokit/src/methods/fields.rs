//! Ambient occlusion fields: per occluder, two cube maps of radial functions from which the
//! occluder's spherical cap, and so its occlusion, is read at any receiver around it.
//!
//! This work is based on: J. Kontkanen & S. Laine, "Ambient Occlusion Fields", Proc. ACM
//! SIGGRAPH Symposium on Interactive 3D Graphics and Games (I3D) 2005 (the report's §2.1).
//!
//! Precomputation, in the occluder's frame, about its centre c (the area-weighted centroid of
//! its surface, always inside its convex hull), with R its bounding radius about c and
//! distances in units of R:
//! - per cube-map texel direction ω: r₀(ω), the distance from c to the convex hull along ω. The
//!   hull is taken as the intersection of 1024 support half-spaces (Fibonacci-sphere normals):
//!   an outer bound of the true hull, exact where a support normal meets it, so samples at or
//!   beyond r₀ are never inside it.
//! - at radii r_i = r₀ + d_i, with the offsets d_i spaced logarithmically from 0.01 R to the far
//!   radius, the cap size Ω (eq. 2, steradians) and the mean occluded direction Γ (eq. 3), from
//!   `rays` directions over the full sphere with aokit's ray queries.
//! - Low-pass (§2.1.5): each texel's Ω and Γ are averaged over 4×4 sub-directions spanning the
//!   texel and half of each neighbour with tent weights — rendering at 4× resolution and
//!   downsampling with a tent kernel of two texels. Sub-directions are cube coordinates that may
//!   leave the face, turned into 3-D directions, so the filter crosses face seams seamlessly.
//!   Each sub-direction is sampled at its own hull distance plus d_i.
//! - Fit of eq. 4, `Ω̃(r) = 1/(a r² + b r + c)`, by least squares on Ω (a weighted linear fit of
//!   1/Ω as the start, then Gauss–Newton), and of eq. 5 (ERRATA), `Γ̃(r) = normalize(C₀ − r ω)`,
//!   minimizing the paper's `Σ (1 − Γ_i·Γ̃_i)²` (weighted by Ω_i) by Gauss–Newton from the
//!   better of the centre and the point nearest to the lines through r_i ω along Γ_i. (The
//!   lines alone fit directions only up to sign: near the hull their nearest point can fall
//!   beyond r_i ω and flip Γ̃ — measured, the visibility of the ground under the bunny's belly
//!   came out far off in a one-off measurement.)
//! - Stored: (a, b, c, r₀) and C₀, seven values per texel, quantized to `bits` (16 by default,
//!   as the paper's 16-bit fixed point; 8 and 32 also).
//!
//! Run time at a receiver x with normal n (the paper's fragment program): r = |x − c|, ω = the
//! direction; beyond the far radius nothing; the seven values by seamless bilinear look-up
//! (taps that fall off a face are read from the neighbouring face); `r_c = max(r, r₀)`,
//! `Ω̃ = 1/(a r_c² + b r_c + c)` clamped to [0, 2π], `Γ̃ = normalize(C₀ − r_c ω)`; the cap of
//! half-angle `cos α = 1 − Ω̃/2π` about Γ̃ gives the occlusion with the exact closed form of
//! ERRATA.md (in place of the paper's look-up table); inside the hull the fade of eqs. 8–9,
//! `t = (r/r₀)^p`, `A = t·A(r₀) + (1 − t)·A₀`; the occlusion fades to zero with a smoothstep
//! between 0.8 and 1 times the far radius. Occluders combine multiplicatively (eq. 7).
//!
//! The far radius is where a sphere of radius R would hide `epsilon` of the sphere,
//! `R/(2√ε)` (ERRATA §2.2, derived), the same rule as the proximity grid's extent. The paper's
//! free parameters (r_near, r_far, A₀, p) were not published. aokit's: the fade starts at 0.8
//! r_far; ε = 0.005 as the grid's (measured best there); A₀ = 0.5 and p = 2, which the shipped
//! contact scene does not discriminate (the same error for every A₀ in 0.25–1 and p in 1–4, few
//! receivers lying deep inside another object's hull). Measured on that scene, the cube-map
//! resolution hardly matters at 16 bits (8² does as well as 32²), while 8-bit values lose too
//! much of the rational coefficients (all in BENCHMARKS.md, section "Object space: AO fields
//! and proximity grids, 2026-12-12"). Deviations from the paper: the cap → occlusion table is
//! the exact closed form; C₀'s fit and the hull are as described above.
//!
//! Planar objects (a ground, a wall) get no field: a cube map about a plane as large as the
//! scene is far too coarse where objects stand on it; they occlude in closed form instead
//! ([`crate::planar`], Lambert's formula; the conformance matrix's ground-plane class,
//! BENCHMARKS). With a plane in play, eq. 7's product runs over the directions the planes
//! leave free (deviation: the product treats a ground and the objects standing on it as
//! independent, but the directions through an object's lower part meet the ground as well):
//! each field's cap counts only for the share of it that no plane covers, and the planes
//! combine by their union (see [`crate::occluder`]).
//!
//! Convex polyhedra (deviation, `closed_form=convex`, the default): a closed convex object of
//! at most 64 triangles (a crate, a slab, a prism) occludes in closed form too, by Lambert's
//! formula over the faces that face the receiver ([`crate::convex`]), and joins the planes'
//! union. A cap rounds a box's straight edges off: on the contact scene at t = 2 s with its
//! ground occluding, the bunny's flank beside the crate read up to 0.12 too dark, the scene's
//! largest errors; with the crate in closed form fields' RMSE falls from 0.0109 to 0.0059 (BENCHMARKS,
//! "Crates and slabs in closed form"). `closed_form=planes` keeps the planes only, `none`
//! builds a field for every occluder, as the paper does (the report's Table 1 measures that). Without planes it is eq. 7 as the paper has it.
//!
//! `max_distance` D (eq. 1's bound, beyond the paper): the precomputation's rays end at D, so
//! each texel's samples are the cap of the part of the occluder within D of the sample point,
//! and the sample radii end at D beyond the hull. A point farther than R + D from the centre is
//! beyond reach of every part of the occluder: the look-up answers 0 from there (in place of the
//! ε far radius and its fade, when that is nearer). Eq. 4's rational form cannot fall to zero at
//! a finite radius, as bounded occlusion does where the ball of radius D leaves the occluder:
//! fitted to bounded samples it missed `closed_forms.rs`'s sphere over a floor by more than that
//! test's tolerance. A bounded field therefore keeps eq. 4's fit of the *unbounded* Ω (the same
//! shells and rays as an unbounded field) and adds, per texel, the bounded cap's share of it at
//! 2 × `radii` more offsets, evenly spaced out to D beyond the hull (one closest hit per ray gives
//! both), which the look-up interpolates linearly and takes to 0 after the last; Γ (eq. 5) is
//! fitted to the bounded shells. The precomputation traces three times the rays of an unbounded
//! one (3 × `radii` shells instead of `radii`). D is converted into each occluder's frame
//! (divided by its instance's scale) and the field is built for it: a field precomputed for
//! another D (or none) is not used for a bounded run, and the reverse.
//! A scene of one object is refused: inter-object AO there is 1 everywhere.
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
//! let method = registry::create("fields", &Params::parse_list("resolution=8,rays=64").unwrap()).unwrap();
//! let mut prepared = method.prepare(&scene).unwrap();
//! let v = prepared.evaluate(&Receivers::Vertices, &no_progress).unwrap().visibility;
//! let world = scene.world();
//! let at = |p: Vec3| (0..v.len()).min_by(|&i, &j| {
//!     world.positions[i].distance(p).total_cmp(&world.positions[j].distance(p))
//! }).unwrap();
//! let (under, corner) = (v[at(Vec3::new(0.25, 0.0, 0.0))], v[at(Vec3::new(2.0, 0.0, 2.0))]);
//! assert!(under + 0.2 < corner, "{under} under the ball, {corner} at the corner");
//! ```

use crate::binfile::quantize_in_place;
use crate::cap::cap_occlusion_f32;
use crate::error::{Error, Result};
use crate::mesh::Mesh;
use crate::method::{
    AoMethod, MethodInfo, Params, PreparedAo, Preset, ReceiverKind, Scaling, SurveyRow,
};
use crate::occluder::{
    fingerprint, load_precomputed, ClosedForm, OccluderData, OccluderFile, OccluderKind, Occlusion,
    RigidOccluders,
};
use crate::raytrace::Bvh;
use crate::sampling::{stratified_2d, uniform_sphere, Rng};
use crate::scene::Instance;
use crate::scene::Scene;
use glam::{DMat3, DVec3, Vec3};
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::f32::consts::PI;

crate::choices! {
    /// The low-pass of the precomputed field.
    pub enum FieldFilter {
        /// A tent over 4× supersampled directions.
        Tent = "tent",
        /// Texel centres only.
        None = "none",
    }
}

crate::settings! {
    /// Settings of the AO-field method.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct FieldsSettings for "fields" {
        resolution: u32 = "32", "cube-map texels per face side", valid "in 4..=128" if |v| (4..=128).contains(v);
        radii: u32 = "8", "sample radii per texel for the radial fits", valid "in 3..=64" if |v| (3..=64).contains(v);
        rays: u32 = "512", "rays per texel and radius in the precomputation (over its 16 sub-directions)",
            valid "in 1..=65536" if |v| (1..=65536).contains(v);
        filter: FieldFilter = "tent", "low-pass of the precomputed field: tent (4x supersampled) or none (texel centres)";
        epsilon: f32 = "0.005", "the far radius: where the occluder's bounding sphere would hide this share of the sphere",
            valid "in (0, 0.25)" if |v| *v > 0.0 && *v < 0.25;
        a0: f32 = "0.5", "occlusion towards the centre of the convex hull (eqs. 8-9)",
            valid "in [0, 1]" if |v| (0.0..=1.0).contains(v);
        p: f32 = "2", "exponent of the fade inside the convex hull (eq. 8)",
            valid "in (0, 16]" if |v| *v > 0.0 && *v <= 16.0;
        bits: u32 = "16", "bits per stored value: 16 (the paper's fixed point), 8 or 32 (f32)",
            valid "8, 16 or 32" if |v| matches!(v, 8 | 16 | 32);
        seed: u64 = "0", "seed of the precomputation's rays";
        max_distance: f32 = "inf", "occluders farther than this from the receiver do not count (the field is built for it)",
            unit "scene units", valid "positive" if |v| *v > 0.0;
        closed_form: ClosedForm = "convex", "occluders taken in closed form instead of a field: convex (planes and closed convex polyhedra of at most 64 triangles), planes, or none";
    }
}

pub static INFO: MethodInfo = MethodInfo {
    name: "fields",
    title: "Ambient occlusion fields of rigid occluders (Kontkanen & Laine)",
    paper: "Kontkanen & Laine 2005, I3D (report §2.1)",
    receivers: &[ReceiverKind::Vertices, ReceiverKind::Pixels],
    params: FieldsSettings::PARAMS,
    presets: &[
        Preset {
            name: "8",
            params: "resolution=8",
            compare: true,
        },
        Preset {
            name: "16",
            params: "resolution=16",
            compare: true,
        },
        Preset {
            name: "32",
            params: "resolution=32",
            compare: true,
        },
        Preset {
            name: "32-8bit",
            params: "resolution=32,bits=8",
            compare: false,
        },
        Preset {
            name: "32-unfiltered",
            params: "resolution=32,filter=none",
            compare: false,
        },
    ],
    inter_object: true,
    survey: Some(SurveyRow {
        section: "2.1",
        family: "object",
        p: "+",
        i: "+",
        s: "-",
        d: "-",
    }),
    complexity: "O(n_o n_r)",
    scaling: Scaling::ObjectsAndReceivers,
    // Declared on the quick conformance corpus (eval::conformance; BENCHMARKS has the full
    // one): the largest error measured there, with a margin.
    conformance: crate::method::Conformance {
        vertices: Some(0.05),
        points: None,
        pixels: Some(0.05),
        limits: &[],
    },
};

/// What a field is built with: the parameters a precomputed file must match.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FieldBuild {
    pub resolution: u32,
    pub radii: u32,
    pub rays: u32,
    pub filtered: bool,
    pub epsilon: f32,
    pub bits: u8,
    pub seed: u64,
    /// Rays of the precomputation end here, in the occluder's frame (`f32::INFINITY`: none).
    pub max_distance: f32,
}

impl FieldBuild {
    pub fn params(&self) -> BTreeMap<String, String> {
        BTreeMap::from([
            ("resolution".into(), self.resolution.to_string()),
            ("radii".into(), self.radii.to_string()),
            ("rays".into(), self.rays.to_string()),
            (
                "filter".into(),
                if self.filtered { "tent" } else { "none" }.into(),
            ),
            ("epsilon".into(), self.epsilon.to_string()),
            ("bits".into(), self.bits.to_string()),
            ("seed".into(), self.seed.to_string()),
            ("max_distance".into(), self.max_distance.to_string()),
        ])
    }

    /// Offsets from the hull of eq. 4's sample radii, in units of the bounding radius: `radii`
    /// of them, logarithmic from 0.01 R to the ε far radius.
    fn fit_offsets(&self) -> Vec<f32> {
        log_spaced(0.01, 1.0 / (2.0 * self.epsilon.sqrt()), self.radii as usize)
    }

    /// Values per texel of a bounded field's table (none for an unbounded field).
    fn table_len(&self) -> usize {
        if self.max_distance.is_finite() {
            2 * self.radii as usize
        } else {
            0
        }
    }

    /// A bounded field's table offsets, in units of the bounding radius `radius`: twice
    /// `radii` of them, evenly spaced from the hull out to `max_distance` beyond it (or the far
    /// radius, if nearer). Evenly, not logarithmically: the share falls from 1 to 0 over a
    /// range of the order of D, wherever the ball of radius D starts to leave the occluder.
    fn offsets(&self, radius: f32) -> Vec<f32> {
        let d_max = self.far(radius).0.min(self.max_distance / radius);
        let count = self.table_len();
        (0..count)
            .map(|i| d_max * (i as f32 + 0.5) / count as f32)
            .collect()
    }

    /// The far radius in units of the bounding radius `radius`, and whether the occlusion fades
    /// out towards it (the ε radius) or ends there by itself (the reach of `max_distance`).
    fn far(&self, radius: f32) -> (f32, bool) {
        let epsilon = 1.0 / (2.0 * self.epsilon.sqrt());
        let reach = 1.0 + self.max_distance / radius;
        if reach < epsilon {
            (reach, false)
        } else {
            (epsilon, true)
        }
    }
}

/// The run-time parameters (not stored: they only shape the look-up).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FieldLookup {
    pub a0: f32,
    pub p: f32,
}

/// The AO-field method over a scene's instances.
#[derive(Debug, Clone, Copy)]
pub struct FieldsAo {
    pub settings: FieldsSettings,
}

impl FieldsAo {
    pub fn from_params(p: &Params) -> Result<Self> {
        Ok(FieldsAo {
            settings: FieldsSettings::from_params(p)?,
        })
    }

    /// The build for an instance of scale 1 (`max_distance` in world units).
    pub fn build(&self) -> FieldBuild {
        let s = &self.settings;
        FieldBuild {
            resolution: s.resolution,
            radii: s.radii,
            rays: s.rays,
            filtered: s.filter == FieldFilter::Tent,
            epsilon: s.epsilon,
            bits: s.bits as u8,
            seed: s.seed,
            max_distance: s.max_distance,
        }
    }

    /// The run-time parameters.
    pub fn lookup(&self) -> FieldLookup {
        FieldLookup {
            a0: self.settings.a0,
            p: self.settings.p,
        }
    }
}

impl AoMethod for FieldsAo {
    fn info(&self) -> &'static MethodInfo {
        &INFO
    }

    fn params(&self) -> BTreeMap<String, String> {
        self.settings.to_params()
    }

    fn prepare(&self, scene: &Scene) -> Result<Box<dyn PreparedAo>> {
        Ok(Box::new(RigidOccluders::new(*self, scene)?))
    }

    fn occluder_file(&self, mesh: &Mesh) -> Result<Option<OccluderFile>> {
        let field = OcclusionField::build(mesh, self.build())?;
        Ok(Some(field.to_file(fingerprint(mesh))))
    }
}

impl OccluderData for FieldsAo {
    type Data = OcclusionField;

    fn name(&self) -> &'static str {
        INFO.name
    }

    fn max_distance(&self) -> f32 {
        self.settings.max_distance
    }

    fn closed_form(&self) -> ClosedForm {
        self.settings.closed_form
    }

    fn build(&self, inst: &Instance, print: u64, reach: f32) -> Result<OcclusionField> {
        let build = FieldBuild {
            max_distance: reach,
            ..FieldsAo::build(self)
        };
        let loaded = load_precomputed(inst, print, OccluderKind::Fields, |file| {
            let field = OcclusionField::from_file(file)?;
            Ok((field.build == build).then_some(field))
        })?;
        match loaded {
            Some(field) => Ok(field),
            None => OcclusionField::build(&inst.mesh, build),
        }
    }

    fn occlusion(&self, field: &OcclusionField, x: Vec3, n: Vec3) -> Occlusion {
        field.occlusion_parts(x, n, self.lookup())
    }

    fn stored_bytes(field: &OcclusionField) -> usize {
        field.stored_bytes()
    }
}

/// Cube-face bases: the face's axis, and the directions of its u and v coordinates.
const FACES: [[Vec3; 3]; 6] = [
    [Vec3::X, Vec3::Y, Vec3::Z],
    [Vec3::NEG_X, Vec3::Y, Vec3::Z],
    [Vec3::Y, Vec3::Z, Vec3::X],
    [Vec3::NEG_Y, Vec3::Z, Vec3::X],
    [Vec3::Z, Vec3::X, Vec3::Y],
    [Vec3::NEG_Z, Vec3::X, Vec3::Y],
];

/// The face of direction `d` and its face coordinates (u, v) in [−1, 1].
fn face_uv(d: Vec3) -> (usize, f32, f32) {
    let a = d.abs();
    let m = if a.x >= a.y && a.x >= a.z {
        0
    } else if a.y >= a.z {
        1
    } else {
        2
    };
    let f = 2 * m + (d[m] < 0.0) as usize;
    let inv = 1.0 / a[m];
    (f, d.dot(FACES[f][1]) * inv, d.dot(FACES[f][2]) * inv)
}

/// The (unnormalized) direction at face coordinates (u, v), which may lie beyond the face.
fn face_dir(f: usize, u: f32, v: f32) -> Vec3 {
    FACES[f][0] + FACES[f][1] * u + FACES[f][2] * v
}

/// Index of the texel nearest to direction `d`.
fn texel_of(d: Vec3, res: u32) -> usize {
    let (f, u, v) = face_uv(d);
    let n = res as f32;
    let i = (((u + 1.0) * 0.5 * n) as u32).min(res - 1);
    let j = (((v + 1.0) * 0.5 * n) as u32).min(res - 1);
    (f * res as usize + j as usize) * res as usize + i as usize
}

/// The centre's face coordinate of texel `i` of `res`.
fn texel_centre(i: u32, res: u32) -> f32 {
    (i as f32 + 0.5) / res as f32 * 2.0 - 1.0
}

/// Seamless bilinear taps: four (texel index, weight) pairs for direction `d`.
fn bilinear_taps(d: Vec3, res: u32) -> [(usize, f32); 4] {
    let (f, u, v) = face_uv(d);
    let n = res as f32;
    let x = (u + 1.0) * 0.5 * n - 0.5;
    let y = (v + 1.0) * 0.5 * n - 0.5;
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (x - x0, y - y0);
    let (x0, y0) = (x0 as i32, y0 as i32);
    let r = res as i32;
    let tap = |i: i32, j: i32| -> usize {
        if (0..r).contains(&i) && (0..r).contains(&j) {
            (f * res as usize + j as usize) * res as usize + i as usize
        } else {
            // Off the face: the texel of the neighbouring face this direction falls in.
            let uu = (i as f32 + 0.5) / n * 2.0 - 1.0;
            let vv = (j as f32 + 0.5) / n * 2.0 - 1.0;
            texel_of(face_dir(f, uu, vv), res)
        }
    };
    [
        (tap(x0, y0), (1.0 - fx) * (1.0 - fy)),
        (tap(x0 + 1, y0), fx * (1.0 - fy)),
        (tap(x0, y0 + 1), (1.0 - fx) * fy),
        (tap(x0 + 1, y0 + 1), fx * fy),
    ]
}

/// An outer bound of a mesh's convex hull: support half-spaces `u·x ≤ h`.
struct HullBound {
    planes: Vec<(Vec3, f32)>,
}

impl HullBound {
    fn new(mesh: &Mesh, count: usize) -> HullBound {
        let golden = PI * (3.0 - 5f32.sqrt());
        let planes = (0..count)
            .map(|i| {
                let z = 1.0 - 2.0 * (i as f32 + 0.5) / count as f32;
                let s = (1.0 - z * z).max(0.0).sqrt();
                let phi = golden * i as f32;
                let u = Vec3::new(s * phi.cos(), s * phi.sin(), z);
                let h = mesh
                    .positions
                    .iter()
                    .map(|p| u.dot(*p))
                    .fold(f32::NEG_INFINITY, f32::max);
                (u, h)
            })
            .collect();
        HullBound { planes }
    }

    /// Distance from `c` (inside) to the bound along unit `w`.
    fn exit(&self, c: Vec3, w: Vec3) -> f32 {
        let mut t = f32::INFINITY;
        for &(u, h) in &self.planes {
            let uw = u.dot(w);
            if uw > 1e-6 {
                t = t.min((h - u.dot(c)) / uw);
            }
        }
        t.max(0.0)
    }
}

/// One occluder's AO field.
#[derive(Debug, Clone)]
pub struct OcclusionField {
    pub build: FieldBuild,
    /// The field's centre and bounding radius R, in the occluder's frame.
    pub centre: Vec3,
    pub radius: f32,
    /// Per texel (face-major, then rows): a, b, c (of r in units of R), r₀ (units of R).
    pub abc_r0: Vec<[f32; 4]>,
    /// Per texel: C₀ relative to the centre, in units of R.
    pub c0: Vec<Vec3>,
    /// Bounded fields only (empty otherwise): per texel, the bounded cap's share of eq. 4's
    /// unbounded one at each of the table's offsets from the hull (`FieldBuild::offsets`).
    pub omega_table: Vec<f32>,
}

/// Per-texel samples of the precomputation: the hull distance, the shells for eq. 4's fit,
/// and (bounded fields) the shells within `max_distance`.
struct TexelSamples {
    r0: f32,
    fit: Shells,
    near: Shells,
}

/// Cap sizes Ω and summed occluded directions per shell of sample points; `unbounded` is Ω
/// along unbounded rays, kept by the bounded shells only.
struct Shells {
    omega: Vec<f32>,
    sum: Vec<Vec3>,
    unbounded: Vec<f32>,
}

impl Shells {
    fn new(count: usize) -> Shells {
        Shells {
            omega: vec![0.0; count],
            sum: vec![Vec3::ZERO; count],
            unbounded: vec![0.0; count],
        }
    }

    /// One sub-direction's `rays` at shell `k`, of weight `share`: `hits` occluded, with the
    /// occluded directions summing to `sum`.
    fn add(&mut self, k: usize, share: f32, hits: u32, sum: Vec3, rays: usize) {
        self.omega[k] += share * 4.0 * PI * hits as f32 / rays as f32;
        self.sum[k] += share * sum / rays as f32;
    }

    /// Γ per shell (eq. 3): the mean occluded direction.
    fn directions(&self) -> Vec<Vec3> {
        self.sum.iter().map(|g| g.normalize_or_zero()).collect()
    }

    /// Bounded over unbounded cap size per shell (1 where nothing is hit at all).
    fn ratios(&self) -> impl Iterator<Item = f32> + '_ {
        self.omega.iter().zip(&self.unbounded).map(|(&b, &u)| {
            if u > 0.0 {
                (b / u).clamp(0.0, 1.0)
            } else {
                1.0
            }
        })
    }
}

impl OcclusionField {
    /// Precomputes the field of `mesh`.
    pub fn build(mesh: &Mesh, build: FieldBuild) -> Result<OcclusionField> {
        if mesh.triangles.is_empty() {
            return Err(Error::parameter("fields: an occluder needs triangles"));
        }
        let (centre, radius) = centre_and_radius(mesh);
        let hull = HullBound::new(mesh, 1024);
        let bvh = Bvh::new(&mesh.positions, &mesh.triangles);
        let res = build.resolution;
        let m = build.radii as usize;
        let bounded = build.max_distance.is_finite();
        // Shells of sample points at offsets from the hull: eq. 4's fit takes unbounded rays
        // (as an unbounded field's, drawing the same random numbers); a bounded field adds
        // shells out to max_distance where one closest hit per ray gives both the bounded and
        // the unbounded cap size, whose ratio it stores.
        let fit_offsets = build.fit_offsets();
        let bounded_offsets = if bounded {
            build.offsets(radius)
        } else {
            Vec::new()
        };
        // Sub-directions (face-coordinate offsets in texels) and their tent weights.
        let subs: Vec<(f32, f32, f32)> = if build.filtered {
            let o = [-0.75f32, -0.25, 0.25, 0.75];
            o.iter()
                .flat_map(|&a| {
                    o.iter()
                        .map(move |&b| (a, b, (1.0 - a.abs()) * (1.0 - b.abs())))
                })
                .collect()
        } else {
            vec![(0.0, 0.0, 1.0)]
        };
        let per_sub = (build.rays as usize).div_ceil(subs.len()).max(1);
        let texels = 6 * (res * res) as usize;
        let samples: Vec<TexelSamples> = (0..texels)
            .into_par_iter()
            .map(|t| {
                let f = t / (res * res) as usize;
                let (j, i) = ((t / res as usize) % res as usize, t % res as usize);
                let (u, v) = (texel_centre(i as u32, res), texel_centre(j as u32, res));
                let w = face_dir(f, u, v).normalize();
                let r0 = hull.exit(centre, w) / radius;
                let mut rng = Rng::new(build.seed, t as u64);
                let mut uv = Vec::new();
                let (mut dirs, mut blocked) = (Vec::new(), Vec::new());
                let mut fit = Shells::new(m);
                let mut near = Shells::new(bounded_offsets.len());
                let texel = 2.0 / res as f32;
                let weight_sum: f32 = subs.iter().map(|s| s.2).sum();
                for &(du, dv, weight) in &subs {
                    let ws = face_dir(f, u + du * texel, v + dv * texel).normalize();
                    let r0s = hull.exit(centre, ws) / radius;
                    let share = weight / weight_sum;
                    for (k, &d) in fit_offsets.iter().enumerate() {
                        let x = centre + ws * ((r0s + d) * radius);
                        stratified_2d(&mut rng, per_sub, &mut uv);
                        // One origin: a bundle (packets), answered as the single rays are.
                        dirs.clear();
                        dirs.extend(uv.iter().map(|&s| uniform_sphere(s)));
                        blocked.clear();
                        blocked.resize(dirs.len(), false);
                        bvh.occluded_bundle(x, &dirs, 0.0, f32::INFINITY, &mut blocked);
                        let (mut hits, mut sum) = (0u32, Vec3::ZERO);
                        for (&dir, _) in dirs.iter().zip(&blocked).filter(|(_, &b)| b) {
                            hits += 1;
                            sum += dir;
                        }
                        fit.add(k, share, hits, sum, per_sub);
                    }
                    for (k, &d) in bounded_offsets.iter().enumerate() {
                        let x = centre + ws * ((r0s + d) * radius);
                        stratified_2d(&mut rng, per_sub, &mut uv);
                        let (mut hits, mut within, mut sum) = (0u32, 0u32, Vec3::ZERO);
                        for &s in &uv {
                            let dir = uniform_sphere(s);
                            if let Some(hit) = bvh.closest_hit(x, dir, 0.0, f32::INFINITY) {
                                hits += 1;
                                if hit.t <= build.max_distance {
                                    within += 1;
                                    sum += dir;
                                }
                            }
                        }
                        near.add(k, share, within, sum, per_sub);
                        near.unbounded[k] += share * 4.0 * PI * hits as f32 / per_sub as f32;
                    }
                }
                TexelSamples { r0, fit, near }
            })
            .collect();
        let mut omega_table: Vec<f32> = Vec::new();
        let mut abc_r0: Vec<[f32; 4]> = Vec::with_capacity(texels);
        let mut c0 = Vec::with_capacity(texels);
        for (t, s) in samples.iter().enumerate() {
            let f = t / (res * res) as usize;
            let (j, i) = ((t / res as usize) % res as usize, t % res as usize);
            let w =
                face_dir(f, texel_centre(i as u32, res), texel_centre(j as u32, res)).normalize();
            let fit_radii: Vec<f32> = fit_offsets.iter().map(|d| s.r0 + d).collect();
            let [a, b, c] = fit_cap_size(&fit_radii, &s.fit.omega);
            abc_r0.push([a, b, c, s.r0]);
            if bounded {
                // Γ as the bounded occluder's: fitted on the bounded shells.
                let radii: Vec<f32> = bounded_offsets.iter().map(|d| s.r0 + d).collect();
                c0.push(fit_c0(w, &radii, &s.near.omega, &s.near.directions()));
                omega_table.extend(s.near.ratios());
            } else {
                c0.push(fit_c0(w, &fit_radii, &s.fit.omega, &s.fit.directions()));
            }
        }
        let mut field = OcclusionField {
            build,
            centre,
            radius,
            abc_r0,
            c0,
            omega_table,
        };
        field.quantize();
        Ok(field)
    }

    /// Rounds the stored values to `bits`.
    fn quantize(&mut self) {
        let mut channels = self.channels();
        for c in &mut channels {
            quantize_in_place(c, self.build.bits);
        }
        self.set_channels(&channels);
    }

    fn channels(&self) -> Vec<Vec<f32>> {
        let mut ch: Vec<Vec<f32>> = (0..4)
            .map(|k| self.abc_r0.iter().map(|t| t[k]).collect())
            .collect();
        ch.extend((0..3).map(|k| self.c0.iter().map(|c| c[k]).collect()));
        if !self.omega_table.is_empty() {
            let m = self.build.table_len();
            ch.extend((0..m).map(|k| {
                self.omega_table
                    .iter()
                    .skip(k)
                    .step_by(m)
                    .copied()
                    .collect()
            }));
        }
        ch
    }

    fn set_channels(&mut self, ch: &[Vec<f32>]) {
        let n = ch[0].len();
        self.abc_r0 = (0..n)
            .map(|i| [ch[0][i], ch[1][i], ch[2][i], ch[3][i]])
            .collect();
        self.c0 = (0..n)
            .map(|i| Vec3::new(ch[4][i], ch[5][i], ch[6][i]))
            .collect();
        let table = &ch[7.min(ch.len())..];
        self.omega_table = (0..n * table.len())
            .map(|j| table[j % table.len()][j / table.len()])
            .collect();
    }

    /// Bytes of the stored values: seven per texel.
    pub fn stored_bytes(&self) -> usize {
        (self.abc_r0.len() * 7 + self.omega_table.len()) * self.build.bits as usize / 8
    }

    /// The field as an occluder file for the mesh with fingerprint `mesh`.
    pub fn to_file(&self, mesh: u64) -> OccluderFile {
        OccluderFile {
            kind: OccluderKind::Fields,
            bits: self.build.bits,
            fingerprint: mesh,
            params: self.build.params(),
            header: vec![self.centre.x, self.centre.y, self.centre.z, self.radius],
            channels: self.channels(),
        }
    }

    /// The field stored in an occluder file. Its checksum only proves the bytes are as written:
    /// every parameter and value is checked against what [`OcclusionField::build`] can make,
    /// so a forged file is refused instead of giving NaN or garbage at look-up.
    pub fn from_file(file: &OccluderFile) -> Result<OcclusionField> {
        let resolution: u32 = file.param("resolution")?;
        if !(1..=1024).contains(&resolution) {
            return Err(Error::format(format!(
                "field resolution {resolution} is not in 1..=1024"
            )));
        }
        let filter: String = file.param("filter")?;
        if filter != "tent" && filter != "none" {
            return Err(Error::format(format!(
                "field filter '{filter}' is not tent or none"
            )));
        }
        let build = FieldBuild {
            resolution,
            radii: file.param("radii")?,
            rays: file.param("rays")?,
            filtered: filter == "tent",
            epsilon: file.param("epsilon")?,
            bits: file.bits,
            seed: file.param("seed")?,
            max_distance: file.param_or("max_distance", f32::INFINITY)?,
        };
        if build.max_distance.is_nan() || build.max_distance <= 0.0 {
            return Err(Error::format(format!(
                "field max_distance {} is not positive",
                build.max_distance
            )));
        }
        if !(build.epsilon > 0.0 && build.epsilon < 0.25) {
            return Err(Error::format(format!(
                "field epsilon {} is not in (0, 0.25)",
                build.epsilon
            )));
        }
        if !(3..=64).contains(&build.radii) || !(1..=65536).contains(&build.rays) {
            return Err(Error::format(format!(
                "field radii {} or rays {} out of range (3..=64, 1..=65536)",
                build.radii, build.rays
            )));
        }
        // At most 6 · 1024²: no overflow.
        let texels = 6 * (resolution * resolution) as usize;
        let table = build.table_len();
        file.expect_shape(4, &vec![texels; 7 + table])?;
        // Header floats are finite (the reader checks).
        let (centre, radius) = match file.header.as_slice() {
            [x, y, z, r] => (Vec3::new(*x, *y, *z), *r),
            _ => return Err(Error::format("field header of the wrong size")),
        };
        if radius <= 0.0 {
            return Err(Error::format(format!(
                "field radius {radius} must be positive"
            )));
        }
        // r₀, a distance from the centre, is never negative as built (a quantized list never
        // goes below its range's minimum, so no slack is needed).
        if let Some(i) = file.channels[3].iter().position(|&r0| r0 < 0.0) {
            return Err(Error::format(format!(
                "field hull distance {} at texel {i} is negative",
                file.channels[3][i]
            )));
        }
        // Shares of the cap lie in [0, 1] (a quantized list never leaves its range).
        for (k, ch) in file.channels[7..].iter().enumerate() {
            if let Some(i) = ch.iter().position(|o| !(0.0..=1.0).contains(o)) {
                return Err(Error::format(format!(
                    "field bounded share {} at texel {i}, radius {k} is not in [0, 1]",
                    ch[i]
                )));
            }
        }
        let mut field = OcclusionField {
            build,
            centre,
            radius,
            abc_r0: Vec::new(),
            c0: Vec::new(),
            omega_table: Vec::new(),
        };
        field.set_channels(&file.channels);
        Ok(field)
    }

    /// Occlusion (eq. 1's, 1 = blocked) at `x` with unit normal `normal`, both in the
    /// occluder's frame.
    pub fn occlusion_at(&self, x: Vec3, normal: Vec3, lookup: FieldLookup) -> f32 {
        self.occlusion_parts(x, normal, lookup).total()
    }

    /// [`OcclusionField::occlusion_at`] split into the cap's part (eq. 6's cap of Ω about Γ)
    /// and the interior fade's A₀ part, which has no direction.
    pub fn occlusion_parts(&self, x: Vec3, normal: Vec3, lookup: FieldLookup) -> Occlusion {
        let d = (x - self.centre) / self.radius;
        let (far, fade) = self.build.far(self.radius);
        let r2 = d.length_squared();
        if r2 >= far * far {
            return Occlusion::default();
        }
        let r = r2.sqrt();
        if r < 1e-6 {
            return Occlusion::ambient(lookup.a0);
        }
        let w = d / r;
        let (mut t4, mut c0) = ([0.0f32; 4], Vec3::ZERO);
        let taps = bilinear_taps(w, self.build.resolution);
        for &(i, wt) in &taps {
            for (acc, v) in t4.iter_mut().zip(self.abc_r0[i]) {
                *acc += v * wt;
            }
            c0 += self.c0[i] * wt;
        }
        let [a, b, c, r0] = t4;
        let rc = r.max(r0);
        let q = (a * rc + b) * rc + c;
        let mut omega = if q > 0.0 {
            (1.0 / q).min(2.0 * PI)
        } else {
            2.0 * PI
        };
        if !self.omega_table.is_empty() {
            omega *= self.bounded_share(&taps, rc - r0);
        }
        let g = (c0 - w * rc).normalize_or_zero();
        let cos_alpha = 1.0 - omega / (2.0 * PI);
        let mut occ = Occlusion {
            cap: if g == Vec3::ZERO {
                0.0
            } else {
                cap_occlusion_f32(normal.dot(g), 1.0 - cos_alpha * cos_alpha)
            },
            axis: g,
            cos_half_angle: cos_alpha,
            ambient: 0.0,
        };
        if r < r0 {
            let t = (r / r0).powf(lookup.p);
            occ = occ.scaled(t);
            occ.ambient = (1.0 - t) * lookup.a0;
        }
        let near = 0.8 * far;
        if fade && r > near {
            let s = ((far - r) / (far - near)).clamp(0.0, 1.0);
            occ = occ.scaled(s * s * (3.0 - 2.0 * s));
        }
        occ
    }
}

/// `count` values from `lo` to `hi`, evenly spaced in their logarithm.
fn log_spaced(lo: f32, hi: f32, count: usize) -> Vec<f32> {
    (0..count)
        .map(|i| lo * (hi / lo).powf(i as f32 / (count - 1) as f32))
        .collect()
}

impl OcclusionField {
    /// A bounded field's share of the unbounded cap at hull offset `d` (units of R): each
    /// tap's ratios interpolated linearly between the table's offsets, the first value before
    /// the first, and falling to zero after the last (where the ball of radius D leaves the
    /// occluder).
    fn bounded_share(&self, taps: &[(usize, f32); 4], d: f32) -> f32 {
        let offsets = self.build.offsets(self.radius);
        let m = offsets.len();
        let (k, t) = match offsets.iter().position(|&o| o > d) {
            Some(0) => (0, 0.0),
            Some(k) => (k - 1, (d - offsets[k - 1]) / (offsets[k] - offsets[k - 1])),
            None => return 0.0,
        };
        taps.iter()
            .map(|&(i, wt)| {
                let row = &self.omega_table[i * m..(i + 1) * m];
                let next = if k + 1 < m { row[k + 1] } else { 0.0 };
                wt * (row[k] + (next - row[k]) * t)
            })
            .sum()
    }
}

/// The area-weighted centroid of the surface and the largest vertex distance from it.
fn centre_and_radius(mesh: &Mesh) -> (Vec3, f32) {
    let (mut sum, mut area) = (DVec3::ZERO, 0.0f64);
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|i| mesh.positions[i as usize].as_dvec3());
        let w = (b - a).cross(c - a).length();
        sum += (a + b + c) / 3.0 * w;
        area += w;
    }
    let centre = if area > 0.0 {
        (sum / area).as_vec3()
    } else {
        mesh.positions[mesh.triangles[0][0] as usize]
    };
    let radius = mesh
        .positions
        .iter()
        .map(|p| p.distance(centre))
        .fold(0.0, f32::max)
        .max(1e-6);
    (centre, radius)
}

/// Least-squares fit of eq. 4, `Ω ≈ 1/(a r² + b r + c)`, to samples `(r_i, Ω_i)`.
fn fit_cap_size(radii: &[f32], omega: &[f32]) -> [f32; 3] {
    let basis = |r: f64| DVec3::new(r * r, r, 1.0);
    // Start: 1/Ω linear in the basis, weighted by Ω² (so residuals approximate those in Ω).
    let (mut m, mut rhs) = (DMat3::ZERO, DVec3::ZERO);
    let mut used = 0;
    for (&r, &o) in radii.iter().zip(omega) {
        let o = o as f64;
        if o > 1e-4 {
            let x = basis(r as f64);
            let w = o * o;
            m += outer(x, x) * w;
            rhs += x * (w / o);
            used += 1;
        }
    }
    if used < 3 {
        // Too little is ever hit to fit: nothing there (Ω̃ ≈ 0).
        return [0.0, 0.0, 1e6];
    }
    let mut p = solve(m, rhs).unwrap_or(DVec3::new(0.0, 0.0, 1e6));
    let positive = |p: DVec3| radii.iter().all(|&r| basis(r as f64).dot(p) > 0.0);
    if !positive(p) {
        p = DVec3::new(
            0.0,
            0.0,
            1.0 / omega.iter().copied().fold(1e-4f32, f32::max) as f64,
        );
    }
    let cost = |p: DVec3| -> f64 {
        radii
            .iter()
            .zip(omega)
            .map(|(&r, &o)| (o as f64 - 1.0 / basis(r as f64).dot(p)).powi(2))
            .sum()
    };
    // Gauss–Newton on the residuals in Ω, with step halving to keep the cost falling and the
    // quadratic positive at the samples.
    let mut best = cost(p);
    for _ in 0..20 {
        let (mut jtj, mut jte) = (DMat3::ZERO, DVec3::ZERO);
        for (&r, &o) in radii.iter().zip(omega) {
            let x = basis(r as f64);
            let q = x.dot(p);
            let e = o as f64 - 1.0 / q;
            let j = x * (1.0 / (q * q)); // d(−1/q)/dp = x/q², so de/dp = x/q²
            jtj += outer(j, j);
            jte += j * e;
        }
        let damp =
            DMat3::from_diagonal(DVec3::new(jtj.x_axis.x, jtj.y_axis.y, jtj.z_axis.z) * 1e-6);
        let Some(step) = solve(jtj + damp, -jte) else {
            break;
        };
        let mut s = 1.0;
        let mut improved = false;
        while s > 1e-4 {
            let cand = p + step * s;
            if positive(cand) {
                let c = cost(cand);
                if c < best {
                    p = cand;
                    best = c;
                    improved = true;
                    break;
                }
            }
            s *= 0.5;
        }
        if !improved {
            break;
        }
    }
    [p.x as f32, p.y as f32, p.z as f32]
}

/// Fit of eq. 5's characteristic point C₀ for direction `w`: least squares of the paper's
/// `Σ (1 − Γ_i·Γ̃_i)²`, weighted by Ω_i, by Gauss–Newton from the better of two starts: the
/// point nearest the lines through `r_i w` along `Γ_i`, and the centre.
fn fit_c0(w: Vec3, radii: &[f32], omega: &[f32], gamma: &[Vec3]) -> Vec3 {
    let w = w.as_dvec3();
    let samples: Vec<(DVec3, DVec3, f64)> = radii
        .iter()
        .zip(omega)
        .zip(gamma)
        .filter(|((_, &o), g)| o > 1e-4 && **g != Vec3::ZERO)
        .map(|((&r, &o), g)| (w * r as f64, g.as_dvec3(), o as f64))
        .collect();
    if samples.is_empty() {
        return Vec3::ZERO;
    }
    let cost = |c: DVec3| -> f64 {
        samples
            .iter()
            .map(|(p, g, o)| o * (1.0 - g.dot((c - *p).normalize_or_zero())).powi(2))
            .sum()
    };
    // The lines' nearest point fits directions only up to sign: near the hull it can land
    // beyond r_i w and flip Γ̃, so it is only a start, kept when it beats the centre.
    let (mut m, mut rhs) = (DMat3::ZERO, DVec3::ZERO);
    for (p, g, o) in &samples {
        let weight = o / p.length_squared().max(1e-6);
        let proj = DMat3::IDENTITY - outer(*g, *g);
        m += proj * weight;
        rhs += proj * *p * weight;
    }
    let lambda = 1e-6 * m.x_axis.x.max(m.y_axis.y).max(m.z_axis.z);
    let lines = solve(m + DMat3::IDENTITY * lambda, rhs).unwrap_or(DVec3::ZERO);
    let mut c = if cost(lines) < cost(DVec3::ZERO) {
        lines
    } else {
        DVec3::ZERO
    };
    let mut best = cost(c);
    for _ in 0..30 {
        let (mut jtj, mut jte) = (DMat3::ZERO, DVec3::ZERO);
        for (p, g, o) in &samples {
            let v = c - *p;
            let len = v.length().max(1e-9);
            let u = v / len;
            let e = 1.0 - g.dot(u);
            let j = -(*g - u * u.dot(*g)) / len;
            jtj += outer(j, j) * *o;
            jte += j * (e * o);
        }
        let damp = 1e-6 * (jtj.x_axis.x + jtj.y_axis.y + jtj.z_axis.z) + 1e-12;
        let Some(step) = solve(jtj + DMat3::IDENTITY * damp, -jte) else {
            break;
        };
        let mut s = 1.0;
        let mut improved = false;
        while s > 1e-4 {
            let cand = c + step * s;
            let k = cost(cand);
            if k < best {
                c = cand;
                best = k;
                improved = true;
                break;
            }
            s *= 0.5;
        }
        if !improved {
            break;
        }
    }
    c.as_vec3()
}

fn outer(a: DVec3, b: DVec3) -> DMat3 {
    DMat3::from_cols(a * b.x, a * b.y, a * b.z)
}

fn solve(m: DMat3, rhs: DVec3) -> Option<DVec3> {
    let det = m.determinant();
    (det.abs() > 1e-300 && det.is_finite()).then(|| m.inverse() * rhs)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::shapes::uv_sphere;

    #[test]
    fn cube_map_addressing_is_consistent_and_seamless() {
        let res = 8;
        for t in 0..6 * res * res {
            let f = t / (res * res);
            let (j, i) = ((t / res) % res, t % res);
            let d = face_dir(f as usize, texel_centre(i, res), texel_centre(j, res)).normalize();
            assert_eq!(texel_of(d, res), t as usize);
            // At a texel centre, bilinear taps put all weight on that texel.
            let taps = bilinear_taps(d, res);
            let w: f32 = taps
                .iter()
                .filter(|(k, _)| *k == t as usize)
                .map(|t| t.1)
                .sum();
            assert!((w - 1.0).abs() < 1e-4, "texel {t}: {w}");
        }
        // Across an edge between faces the taps reach the neighbouring face.
        let d = Vec3::new(1.0, 0.999, 0.1).normalize();
        let faces: Vec<usize> = bilinear_taps(d, res)
            .iter()
            .filter(|t| t.1 > 0.0)
            .map(|t| t.0 / (res * res) as usize)
            .collect();
        assert!(faces.contains(&0) && faces.contains(&2), "{faces:?}");
    }

    #[test]
    fn radial_fits_recover_a_rational_and_a_point() {
        let radii: Vec<f32> = (0..10).map(|i| 1.2 + i as f32 * 0.5).collect();
        let omega: Vec<f32> = radii
            .iter()
            .map(|&r| 1.0 / (0.3 * r * r + 0.1 * r + 0.05))
            .collect();
        let [a, b, c] = fit_cap_size(&radii, &omega);
        assert!((a - 0.3).abs() < 1e-3 && (b - 0.1).abs() < 3e-3 && (c - 0.05).abs() < 5e-3);
        let w = Vec3::new(0.0, 0.0, 1.0);
        let target = Vec3::new(0.2, -0.1, 0.3);
        let gamma: Vec<Vec3> = radii
            .iter()
            .map(|&r| (target - w * r).normalize())
            .collect();
        let c0 = fit_c0(w, &radii, &omega, &gamma);
        assert!(c0.distance(target) < 0.02, "{c0}");
    }

    /// A sphere occluder: Ω = 2π(1 − √(1 − R²/r²)) towards its centre, so the field's
    /// occlusion is the exact cap occlusion at every distance and normal.
    #[test]
    fn sphere_occluder_matches_the_closed_form() {
        let rad = 0.5f32;
        let mesh = uv_sphere(Vec3::ZERO, rad, 48, 96);
        let build = FieldBuild {
            resolution: 8,
            radii: 12,
            rays: 512,
            filtered: true,
            epsilon: 0.005,
            bits: 16,
            seed: 3,
            max_distance: f32::INFINITY,
        };
        let field = OcclusionField::build(&mesh, build).unwrap();
        assert!(field.centre.length() < 1e-3 && (field.radius - rad).abs() < 1e-3);
        let lookup = FieldLookup { a0: 0.5, p: 2.0 };
        for dist in [0.6f32, 0.8, 1.2, 2.0] {
            let x = Vec3::new(0.3, 0.8, -0.5).normalize() * dist;
            let to = -x.normalize();
            let side = to.cross(Vec3::Y).normalize();
            for beta in [0.0f32, 45.0, 90.0, 120.0] {
                let b = beta.to_radians();
                let n = to * b.cos() + side * b.sin();
                let got = field.occlusion_at(x, n, lookup);
                let want = cap_occlusion_f32(b.cos(), rad * rad / (dist * dist));
                assert!(
                    (got - want).abs() < 0.02,
                    "D {dist} β {beta}: {got} vs closed form {want}"
                );
            }
        }
        // Beyond the far radius the occluder counts for nothing.
        let far = build.far(rad).0 * rad;
        assert_eq!(
            field.occlusion_at(Vec3::X * far * 1.01, Vec3::NEG_X, lookup),
            0.0
        );
        assert!(field.occlusion_at(Vec3::X * far * 0.7, Vec3::NEG_X, lookup) > 0.0);
        // Inside, the fade goes to A₀ at the centre.
        assert!((field.occlusion_at(Vec3::splat(1e-4), Vec3::Y, lookup) - 0.5).abs() < 0.05);
    }

    /// With `max_distance` D the part of a sphere (radius a, centre at distance ρ) within D of
    /// a point is still a cap about the centre's direction: its rim is where the sphere meets
    /// the ball of radius D, `cos θ_D = (ρ² + D² − a²)/(2ρD)` (law of cosines), unless the
    /// tangent cone is narrower. The bounded field must follow that cap, and be 0 beyond reach.
    #[test]
    fn bounded_sphere_occluder_matches_the_closed_form() {
        let rad = 0.5f32;
        let mesh = uv_sphere(Vec3::ZERO, rad, 48, 96);
        let lookup = FieldLookup { a0: 0.5, p: 2.0 };
        for reach in [0.3f32, 1.0] {
            let build = FieldBuild {
                resolution: 8,
                radii: 12,
                rays: 512,
                filtered: true,
                epsilon: 0.005,
                bits: 16,
                seed: 3,
                max_distance: reach,
            };
            let field = OcclusionField::build(&mesh, build).unwrap();
            let mut worst = 0.0f32;
            for dist in [0.55f32, 0.6, 0.7, 0.8, 1.0, 1.2, 1.4] {
                let x = Vec3::new(0.3, 0.8, -0.5).normalize() * dist;
                let to = -x.normalize();
                let side = to.cross(Vec3::Y).normalize();
                let tangent = (1.0 - rad * rad / (dist * dist)).sqrt();
                let rim = (dist * dist + reach * reach - rad * rad) / (2.0 * dist * reach);
                // Beyond the tangent length the ball holds the whole visible cap.
                let cos_alpha = if reach * reach >= dist * dist - rad * rad {
                    tangent
                } else {
                    rim
                };
                for beta in [0.0f32, 45.0, 90.0, 120.0] {
                    let b = beta.to_radians();
                    let n = to * b.cos() + side * b.sin();
                    let got = field.occlusion_at(x, n, lookup);
                    let want = if dist - rad >= reach {
                        0.0
                    } else {
                        cap_occlusion_f32(b.cos(), 1.0 - cos_alpha * cos_alpha)
                    };
                    worst = worst.max((got - want).abs());
                    assert!(
                        (got - want).abs() < 0.03,
                        "reach {reach}, ρ {dist}, β {beta}: {got} vs closed form {want}"
                    );
                }
            }
            // Nothing beyond R + D from the centre.
            let out = Vec3::X * (rad + reach) * 1.001;
            assert_eq!(field.occlusion_at(out, Vec3::NEG_X, lookup), 0.0);
            eprintln!("reach {reach}: worst {worst}");
        }
    }

    /// Forged files (as a file with a recomputed checksum would decode) are refused by what
    /// makes no sense, not by their checksum.
    #[test]
    fn forged_field_files_are_refused() {
        let build = FieldBuild {
            resolution: 2,
            radii: 3,
            rays: 4,
            filtered: false,
            epsilon: 0.01,
            bits: 32,
            seed: 0,
            max_distance: f32::INFINITY,
        };
        let field = OcclusionField::build(&uv_sphere(Vec3::ZERO, 0.5, 6, 12), build).unwrap();
        let good = field.to_file(7);
        assert!(OcclusionField::from_file(&good).is_ok());
        let refused = |f: &OccluderFile, want: &str| {
            let f = OccluderFile::from_bytes(&f.to_bytes()).unwrap();
            let e = OcclusionField::from_file(&f).unwrap_err().message;
            assert!(e.contains(want), "{want}: {e}");
        };
        let mut f = good.clone();
        f.header[3] = 0.0;
        refused(&f, "radius 0 must be positive");
        let mut f = good.clone();
        f.channels[3][4] = -1.0;
        refused(&f, "hull distance -1 at texel 4");
        let mut f = good.clone();
        f.params.insert("filter".into(), "gauss".into());
        refused(&f, "filter 'gauss'");
        let mut f = good.clone();
        f.params.insert("radii".into(), "0".into());
        refused(&f, "radii 0");
        let mut f = good.clone();
        f.params.insert("epsilon".into(), "0.5".into());
        refused(&f, "epsilon 0.5");
        let mut f = good.clone();
        f.header.push(1.0);
        refused(&f, "wrong shape");
    }
}
