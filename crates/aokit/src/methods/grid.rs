//! Proximity grids: per occluder, a voxel grid of how much of the sphere around each point the
//! occluder hides, looked up at receivers of other objects.
//!
//! This work is based on: M. Malmer, F. Malmer, U. Assarsson & N. Holzschuch, "Fast Precomputed
//! Ambient Occlusion for Proximity Shadows", Journal of Graphics Tools 12(2), 2007 (the report's
//! §2.2).
//!
//! Per voxel centre x, in the occluder's own frame: `a(x)`, the share of the *full* sphere of
//! directions whose rays from x hit the occluder (stratified uniform directions, aokit's ray
//! queries), and the mean of those directions, `d(x)`. The grid spans the occluder's bounding
//! box grown by the distance where a sphere of the occluder's bounding radius r would hide only
//! ε of the sphere, `a ≈ r²/(4D²)` (ERRATA §2.2, derived), i.e. `D = r/(2√ε)`. Voxels inside the
//! occluder (most of their rays' first hits are back faces — inside a closed mesh, or behind an
//! open one like a ground plane) take the mean of their nearest outside neighbours (§2.2.6). Values are rescaled, `a' = max(0, (a − ε)/(1 − ε))`, so they reach zero at
//! the border instead of stopping at ε. Look-ups are trilinear; outside the grid the occluder
//! counts for nothing.
//!
//! At a receiver with normal n: the simple mode takes occlusion `min(1, 2a)` (all occluded
//! directions assumed above the horizon); the directional mode treats the occluded directions as
//! a cone of the same solid angle, `cos α = 1 − 2a` (ERRATA, derived), about d, clipped by the
//! horizon with the exact cap form of ERRATA.md: `T_clip(a, n·d)`. Occluders combine
//! multiplicatively (eq. 7).
//!
//! In a scene, each instance's grid is built once in its own frame (`prepare`); a receiver of
//! instance j looks up every other instance's grid after moving its point and normal into that
//! instance's frame, so moving an occluder moves its shadow. Transforms are assumed similarities
//! (rotation, translation, uniform scale), under which the stored sphere shares do not change.
//! Receivers: the scene's vertices, and the pixels of a view (through the G-buffer).
//!
//! Values are stored in `bits` (8 by default, the paper's RGBA8: 32 KB for a 32³ grid without
//! directions, 128 KB with them); the method rounds to them as a loaded file would.
//!
//! The extent's ε trades the cut-off (the rescaling subtracts ε everywhere, a bright bias)
//! against voxel size. Measured on the shipped contact scene at 32³, the error is least at
//! ε = 0.004–0.005 and grows on either side (BENCHMARKS.md, section "Object space: AO fields
//! and proximity grids, 2026-12-12") — hence 0.005 by default, where the grid spans about 14
//! bounding radii. A large flat occluder is a poor fit for a grid whose voxels scale with its
//! size: a planar object (a ground, a wall) is therefore not gridded but occludes in closed form
//! ([`crate::planar`], Lambert's formula; the conformance matrix's ground-plane class,
//! BENCHMARKS). With a plane in play, eq. 7's product runs over the directions the planes leave
//! free (deviation: a ground and the objects on it are not independent occluders): in the
//! directional mode each grid's cone counts only for the share of it that no plane covers; the
//! simple mode has no direction and multiplies as eq. 7 does; the planes combine by their
//! union (see [`crate::occluder`]).
//!
//! Convex polyhedra (deviation, `closed_form=convex`, the default): a closed convex object of
//! at most 64 triangles (a crate, a slab, a prism) occludes in closed form too, by Lambert's
//! formula over the faces that face the receiver ([`crate::convex`]), and joins the planes'
//! union. A cone rounds a box's straight edges off: on the contact scene at t = 2 s with its
//! ground occluding, the bunny's flank beside the crate held the scene's largest errors (up to
//! 0.09 too dark); with the crate in closed form the grid's RMSE falls from 0.0104 to 0.0078
//! (BENCHMARKS, "Crates and slabs in closed form"). `closed_form=planes` keeps the planes only, `none`
//! builds a grid for every occluder, as the paper does (the report's Table 1 measures that).
//!
//! `max_distance` D (eq. 1's bound, beyond the paper): the precomputation's rays end at D, so a
//! voxel stores the share of the sphere hidden by the part of the occluder within D of it. No
//! point farther than D from the occluder's bounding box is within D of any of its parts, so
//! when D is nearer than the ε extent the grid spans the box grown by D instead, its border
//! values are exactly 0 and the ε rescaling is not applied (it would only subtract a bias). D is
//! converted into each occluder's frame (divided by its instance's scale) and the grid is built
//! for it: a grid precomputed for another D (or none) is not used for a bounded run, and the
//! reverse. A scene of one object is refused: inter-object AO there is 1 everywhere.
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
//! let method = registry::create("grid", &Params::parse_list("resolution=16,rays=256").unwrap()).unwrap();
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
use glam::{UVec3, Vec3};
use rayon::prelude::*;
use std::collections::BTreeMap;

crate::settings! {
    /// Settings of the proximity-grid method.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct GridSettings for "grid" {
        resolution: u32 = "32", "voxels per side", valid "in 8..=128" if |v| (8..=128).contains(v);
        mode: GridMode = "directional", "simple (2a) or directional (the cone clipped by the horizon)";
        epsilon: f32 = "0.005", "the grid ends where the occluder hides this share of the sphere",
            valid "in (0, 0.5)" if |v| *v > 0.0 && *v < 0.5;
        rays: u32 = "1024", "directions per voxel in the precomputation",
            valid "in 1..=65536" if |v| (1..=65536).contains(v);
        seed: u64 = "0", "seed of the precomputation's directions";
        bits: u32 = "8", "bits per stored value: 8 (the paper's RGBA8), 16 or 32 (f32)",
            valid "8, 16 or 32" if |v| matches!(v, 8 | 16 | 32);
        max_distance: f32 = "inf", "occluders farther than this from the receiver do not count (the grid is built for it)",
            unit "scene units", valid "positive" if |v| *v > 0.0;
        closed_form: ClosedForm = "convex", "occluders taken in closed form instead of a grid: convex (planes and closed convex polyhedra of at most 64 triangles), planes, or none";
    }
}

pub static INFO: MethodInfo = MethodInfo {
    name: "grid",
    title: "Proximity grids of rigid occluders (Malmer et al.)",
    paper: "Malmer, Malmer, Assarsson & Holzschuch 2007, JGT (report §2.2)",
    receivers: &[ReceiverKind::Vertices, ReceiverKind::Pixels],
    params: GridSettings::PARAMS,
    presets: &[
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
            name: "64",
            params: "resolution=64",
            compare: false,
        },
        Preset {
            name: "32-simple",
            params: "resolution=32,mode=simple",
            compare: true,
        },
    ],
    inter_object: true,
    survey: Some(SurveyRow {
        section: "2.2",
        family: "object",
        p: "+",
        i: "+",
        s: "+",
        d: "-",
    }),
    complexity: "O(n_o n_r)",
    scaling: Scaling::ObjectsAndReceivers,
    // Declared on the quick conformance corpus (eval::conformance; BENCHMARKS has the full
    // one): the largest error measured there, with a margin.
    conformance: crate::method::Conformance {
        vertices: Some(0.05),
        points: None,
        pixels: Some(0.07),
        limits: &[],
    },
};

/// The proximity-grid method over a scene's instances.
#[derive(Debug, Clone, Copy)]
pub struct GridAo {
    pub settings: GridSettings,
}

/// What a grid is built with: the parameters a precomputed file must match.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridBuild {
    pub resolution: u32,
    pub epsilon: f32,
    pub rays: u32,
    pub seed: u64,
    /// Bits per stored value (8, 16 or 32).
    pub bits: u8,
    /// Whether the mean occluded direction is stored (the directional mode needs it).
    pub directions: bool,
    /// Rays of the precomputation end here, in the occluder's frame (`f32::INFINITY`: none).
    pub max_distance: f32,
}

impl GridBuild {
    pub fn params(&self) -> BTreeMap<String, String> {
        BTreeMap::from([
            ("resolution".into(), self.resolution.to_string()),
            ("epsilon".into(), self.epsilon.to_string()),
            ("rays".into(), self.rays.to_string()),
            ("seed".into(), self.seed.to_string()),
            ("bits".into(), self.bits.to_string()),
            ("directions".into(), self.directions.to_string()),
            ("max_distance".into(), self.max_distance.to_string()),
        ])
    }

    /// Whether a grid built with `other` serves a method asking for `self` (directions stored
    /// but not needed are fine).
    fn served_by(&self, other: &GridBuild) -> bool {
        GridBuild {
            directions: self.directions || other.directions,
            ..*self
        } == *other
    }
}

impl GridAo {
    pub fn from_params(p: &Params) -> Result<Self> {
        Ok(GridAo {
            settings: GridSettings::from_params(p)?,
        })
    }

    /// The build for an instance of scale 1 (`max_distance` in world units).
    pub fn build(&self) -> GridBuild {
        let s = &self.settings;
        GridBuild {
            resolution: s.resolution,
            epsilon: s.epsilon,
            rays: s.rays,
            seed: s.seed,
            bits: s.bits as u8,
            directions: s.mode == GridMode::Directional,
            max_distance: s.max_distance,
        }
    }
}

impl AoMethod for GridAo {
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
        if mesh.triangles.is_empty() {
            return Err(Error::parameter("grid: an occluder needs triangles"));
        }
        let grid = ProximityGrid::build(mesh, self.build());
        Ok(Some(grid.to_file(fingerprint(mesh))))
    }
}

impl OccluderData for GridAo {
    type Data = ProximityGrid;

    fn name(&self) -> &'static str {
        INFO.name
    }

    fn max_distance(&self) -> f32 {
        self.settings.max_distance
    }

    fn closed_form(&self) -> ClosedForm {
        self.settings.closed_form
    }

    fn build(&self, inst: &Instance, print: u64, reach: f32) -> Result<ProximityGrid> {
        let build = GridBuild {
            max_distance: reach,
            ..GridAo::build(self)
        };
        let loaded = load_precomputed(inst, print, OccluderKind::Grid, |file| {
            let grid = ProximityGrid::from_file(file)?;
            Ok(build.served_by(&grid.build).then_some(grid))
        })?;
        Ok(loaded.unwrap_or_else(|| ProximityGrid::build(&inst.mesh, build)))
    }

    fn occlusion(&self, grid: &ProximityGrid, x: Vec3, n: Vec3) -> Occlusion {
        grid.occlusion_parts(x, n, self.settings.mode)
    }

    fn stored_bytes(grid: &ProximityGrid) -> usize {
        grid.stored_bytes()
    }
}

crate::choices! {
    /// How a grid value becomes occlusion at a receiver.
    pub enum GridMode {
        /// `min(1, 2a)`.
        Simple = "simple",
        /// `T_clip(a, n·d)`: the cone of solid angle `4πa` about d, clipped by the horizon.
        Directional = "directional",
    }
}
/// One occluder's proximity grid.
#[derive(Debug, Clone)]
pub struct ProximityGrid {
    pub build: GridBuild,
    /// The grid's lower corner and voxel size, in the occluder's frame.
    pub origin: Vec3,
    pub voxel: Vec3,
    /// Occluded share of the sphere per voxel, rescaled to reach zero at the border.
    pub occlusion: Vec<f32>,
    /// Mean occluded direction per voxel (unit, or zero where nothing is occluded); empty when
    /// built without directions.
    pub direction: Vec<Vec3>,
}

impl ProximityGrid {
    /// Builds the grid of `mesh` (`resolution³` voxels, `rays` directions per voxel), its
    /// values rounded to what `bits`-bit storage keeps.
    pub fn build(mesh: &Mesh, build: GridBuild) -> ProximityGrid {
        let GridBuild {
            resolution,
            epsilon,
            rays,
            seed,
            max_distance,
            ..
        } = build;
        let (lo, hi) = mesh.bounds();
        let centre = (lo + hi) * 0.5;
        let r = mesh
            .positions
            .iter()
            .map(|p| p.distance(centre))
            .fold(0.0, f32::max)
            .max(f32::MIN_POSITIVE);
        // The ε extent, or max_distance beyond the box when that is nearer (see the header).
        let bounded = max_distance < r / (2.0 * epsilon.sqrt());
        let grow = if bounded {
            max_distance
        } else {
            r / (2.0 * epsilon.sqrt())
        };
        let (glo, ghi) = (lo - Vec3::splat(grow), hi + Vec3::splat(grow));
        let n = resolution.max(2);
        // Voxel centres sit on a lattice whose outermost layer lies on the grid's faces, so
        // trilinear look-ups reach the border value exactly there.
        let voxel = (ghi - glo) / (n - 1) as f32;
        let bvh = Bvh::new(&mesh.positions, &mesh.triangles);
        let count = (n * n * n) as usize;
        let rays = rays.max(1) as usize;
        let cells: Vec<(f32, Vec3, bool)> = (0..count)
            .into_par_iter()
            .map_init(Vec::new, |u, i| {
                // Each voxel its own stratified directions: one pattern shared by all would
                // bias every voxel's mean direction the same way (a shadow shifted sideways).
                stratified_2d(&mut Rng::new(seed, i as u64), rays, u);
                let c = UVec3::new(i as u32 % n, (i as u32 / n) % n, i as u32 / (n * n));
                let x = glo + voxel * c.as_vec3();
                let (mut hits, mut back) = (0u32, 0u32);
                let mut sum = Vec3::ZERO;
                for d in u.iter().map(|&s| uniform_sphere(s)) {
                    if let Some(h) = bvh.closest_hit(x, d, 0.0, max_distance) {
                        let [a, b, cc] =
                            mesh.triangles[h.triangle as usize].map(|v| mesh.positions[v as usize]);
                        back += ((b - a).cross(cc - a).dot(d) > 0.0) as u32;
                        hits += 1;
                        sum += d;
                    }
                }
                // Inside when most first hits are back faces: inside a closed occluder, and
                // behind an open one such as a ground plane (whose far side would otherwise
                // store the opposite direction and cancel the near side's in interpolation).
                let inside = 2 * back > hits;
                (hits as f32 / rays as f32, sum.normalize_or_zero(), inside)
            })
            .collect();
        let mut occlusion: Vec<f32> = cells.iter().map(|c| c.0).collect();
        let mut direction: Vec<Vec3> = cells.iter().map(|c| c.1).collect();
        let mut inside: Vec<bool> = cells.iter().map(|c| c.2).collect();
        fill_interior(n, &mut occlusion, &mut direction, &mut inside);
        if !bounded {
            for a in &mut occlusion {
                *a = ((*a - epsilon) / (1.0 - epsilon)).max(0.0);
            }
        }
        quantize_in_place(&mut occlusion, build.bits);
        if build.directions {
            let mut xyz: [Vec<f32>; 3] =
                std::array::from_fn(|k| direction.iter().map(|d| d[k]).collect());
            for c in &mut xyz {
                quantize_in_place(c, build.bits);
            }
            direction = (0..direction.len())
                .map(|i| Vec3::new(xyz[0][i], xyz[1][i], xyz[2][i]))
                .collect();
        } else {
            direction = Vec::new();
        }
        ProximityGrid {
            build: GridBuild {
                resolution: n,
                ..build
            },
            origin: glo,
            voxel,
            occlusion,
            direction,
        }
    }

    /// Bytes of the stored values: one per voxel for the share, three more for a direction.
    pub fn stored_bytes(&self) -> usize {
        let channels = if self.direction.is_empty() { 1 } else { 4 };
        self.occlusion.len() * channels * self.build.bits as usize / 8
    }

    /// The grid as an occluder file for the mesh with fingerprint `mesh`.
    pub fn to_file(&self, mesh: u64) -> OccluderFile {
        let mut channels = vec![self.occlusion.clone()];
        if !self.direction.is_empty() {
            channels.extend((0..3).map(|k| self.direction.iter().map(|d| d[k]).collect()));
        }
        OccluderFile {
            kind: OccluderKind::Grid,
            bits: self.build.bits,
            fingerprint: mesh,
            params: self.build.params(),
            header: [self.origin.to_array(), self.voxel.to_array()].concat(),
            channels,
        }
    }

    /// The grid stored in an occluder file. Its checksum only proves the bytes are as written:
    /// every parameter and value is checked against what [`ProximityGrid::build`] can make, so
    /// a forged file is refused instead of giving NaN or garbage at look-up.
    pub fn from_file(file: &OccluderFile) -> Result<ProximityGrid> {
        let directions: bool = file.param("directions")?;
        let resolution: u64 = file.param("resolution")?;
        if !(2..=1024).contains(&resolution) {
            return Err(Error::format(format!(
                "grid resolution {resolution} is not in 2..=1024"
            )));
        }
        let build = GridBuild {
            resolution: resolution as u32,
            epsilon: file.param("epsilon")?,
            rays: file.param("rays")?,
            seed: file.param("seed")?,
            bits: file.bits,
            directions,
            max_distance: file.param_or("max_distance", f32::INFINITY)?,
        };
        if build.max_distance.is_nan() || build.max_distance <= 0.0 {
            return Err(Error::format(format!(
                "grid max_distance {} is not positive",
                build.max_distance
            )));
        }
        if !(build.epsilon > 0.0 && build.epsilon < 0.5) {
            return Err(Error::format(format!(
                "grid epsilon {} is not in (0, 0.5)",
                build.epsilon
            )));
        }
        if !(1..=65536).contains(&build.rays) {
            return Err(Error::format(format!(
                "grid rays {} is not in 1..=65536",
                build.rays
            )));
        }
        // At most 1024³: no overflow.
        let count = (resolution * resolution * resolution) as usize;
        let shape: &[usize] = if directions { &[count; 4] } else { &[count] };
        file.expect_shape(6, shape)?;
        let (origin, voxel) = match (file.header.get(0..3), file.header.get(3..6)) {
            (Some(o), Some(v)) => (Vec3::from_slice(o), Vec3::from_slice(v)),
            _ => return Err(Error::format("grid header too short")),
        };
        // Header floats are finite (the reader checks); the voxel must also have a size, and
        // the far corner must stay finite, or look-ups divide by zero or overflow.
        if voxel.min_element() <= 0.0 {
            return Err(Error::format(format!(
                "grid voxel size ({}, {}, {}) is not positive",
                voxel.x, voxel.y, voxel.z
            )));
        }
        if !(origin + voxel * (resolution - 1) as f32).is_finite() {
            return Err(Error::format("grid extent overflows (not finite)"));
        }
        // Stored shares lie in [0, 1] and direction components in [-1, 1]; quantization can
        // round the top of a list's range up by an ulp, hence the slack, then the clamp.
        const SLACK: f32 = 1e-6;
        let in_range = |values: &[f32], lo: f32, what: &str| -> Result<()> {
            match values
                .iter()
                .position(|v| !(lo - SLACK..=1.0 + SLACK).contains(v))
            {
                None => Ok(()),
                Some(i) => Err(Error::format(format!(
                    "grid {what} {} at voxel {i} is not in [{lo}, 1]",
                    values[i]
                ))),
            }
        };
        let channel = |k: usize| file.channels.get(k).map_or(&[][..], Vec::as_slice);
        in_range(channel(0), 0.0, "occlusion")?;
        let occlusion = channel(0).iter().map(|v| v.clamp(0.0, 1.0)).collect();
        let direction = if directions {
            for k in 1..4 {
                in_range(channel(k), -1.0, "direction")?;
            }
            let (x, y, z) = (channel(1), channel(2), channel(3));
            x.iter()
                .zip(y)
                .zip(z)
                .map(|((&x, &y), &z)| Vec3::new(x, y, z).clamp(Vec3::NEG_ONE, Vec3::ONE))
                .collect()
        } else {
            Vec::new()
        };
        Ok(ProximityGrid {
            build,
            origin,
            voxel,
            occlusion,
            direction,
        })
    }

    /// Trilinear `(a, d)` at `x` (occluder frame); zero outside the grid, and a zero direction
    /// when the grid has none.
    pub fn sample(&self, x: Vec3) -> (f32, Vec3) {
        let n = self.build.resolution;
        let g = (x - self.origin) / self.voxel;
        let max = (n - 1) as f32;
        if g.min_element() < 0.0 || g.max_element() > max {
            return (0.0, Vec3::ZERO);
        }
        let base = g.floor().min(Vec3::splat(max - 1.0));
        let f = g - base;
        let b = base.as_uvec3();
        let (mut a, mut d) = (0.0, Vec3::ZERO);
        for corner in 0..8u32 {
            let o = UVec3::new(corner & 1, (corner >> 1) & 1, corner >> 2);
            let w = [0, 1, 2]
                .map(|k| if o[k] == 1 { f[k] } else { 1.0 - f[k] })
                .iter()
                .product::<f32>();
            let c = b + o;
            let i = ((c.z * n + c.y) * n + c.x) as usize;
            a += self.occlusion[i] * w;
            if let Some(di) = self.direction.get(i) {
                d += *di * w;
            }
        }
        (a, d.normalize_or_zero())
    }

    /// Occlusion (eq. 1's, 1 = blocked) at a receiver at `x` with unit normal `normal`, both in
    /// the occluder's frame.
    pub fn occlusion_at(&self, x: Vec3, normal: Vec3, mode: GridMode) -> f32 {
        self.occlusion_parts(x, normal, mode).total()
    }

    /// [`ProximityGrid::occlusion_at`] as a cap (directional mode) or as occlusion of no known
    /// direction (simple mode).
    pub fn occlusion_parts(&self, x: Vec3, normal: Vec3, mode: GridMode) -> Occlusion {
        let (a, d) = self.sample(x);
        if a <= 0.0 {
            return Occlusion::default();
        }
        match mode {
            GridMode::Simple => Occlusion::ambient((2.0 * a).min(1.0)),
            // Without stored directions a grid can only answer in the simple mode.
            GridMode::Directional if self.direction.is_empty() => {
                Occlusion::ambient((2.0 * a).min(1.0))
            }
            GridMode::Directional => {
                let cos_alpha = 1.0 - 2.0 * a.min(0.5);
                Occlusion {
                    cap: cap_occlusion_f32(normal.dot(d), 1.0 - cos_alpha * cos_alpha),
                    axis: d,
                    cos_half_angle: cos_alpha,
                    ambient: 0.0,
                }
            }
        }
    }
}

/// Sets voxels inside the occluder from their outside neighbours, layer by layer inwards.
fn fill_interior(n: u32, a: &mut [f32], d: &mut [Vec3], inside: &mut [bool]) {
    let idx = |x: u32, y: u32, z: u32| ((z * n + y) * n + x) as usize;
    loop {
        let mut updates = Vec::new();
        for z in 0..n {
            for y in 0..n {
                for x in 0..n {
                    let i = idx(x, y, z);
                    if !inside[i] {
                        continue;
                    }
                    let (mut sa, mut sd, mut k) = (0.0, Vec3::ZERO, 0);
                    for (dx, dy, dz) in [
                        (1i32, 0i32, 0i32),
                        (-1, 0, 0),
                        (0, 1, 0),
                        (0, -1, 0),
                        (0, 0, 1),
                        (0, 0, -1),
                    ] {
                        let (qx, qy, qz) = (x as i32 + dx, y as i32 + dy, z as i32 + dz);
                        if qx < 0
                            || qy < 0
                            || qz < 0
                            || qx >= n as i32
                            || qy >= n as i32
                            || qz >= n as i32
                        {
                            continue;
                        }
                        let j = idx(qx as u32, qy as u32, qz as u32);
                        if !inside[j] {
                            sa += a[j];
                            sd += d[j];
                            k += 1;
                        }
                    }
                    if k > 0 {
                        updates.push((i, sa / k as f32, sd.normalize_or_zero()));
                    }
                }
            }
        }
        if updates.is_empty() {
            return;
        }
        for (i, va, vd) in updates {
            a[i] = va;
            d[i] = vd;
            inside[i] = false;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::shapes::uv_sphere;

    /// A sphere occluder has closed forms: it hides `(1 − √(1 − r²/D²))/2` of the sphere at
    /// distance D, in the cone pointing at its centre, and the directional mode's occlusion is
    /// then the exact cap occlusion at any normal.
    #[test]
    fn sphere_occluder_matches_the_closed_forms() {
        let r = 0.5f32;
        let mesh = uv_sphere(Vec3::ZERO, r, 48, 96);
        let eps = 0.01;
        let grid = ProximityGrid::build(
            &mesh,
            GridBuild {
                resolution: 32,
                epsilon: eps,
                rays: 512,
                seed: 7,
                bits: 32,
                directions: true,
                max_distance: f32::INFINITY,
            },
        );
        for dist in [0.7f32, 1.0, 1.6] {
            let x = Vec3::new(dist, 0.13, -0.07).normalize() * dist;
            let (a, d) = grid.sample(x);
            let raw = 0.5 * (1.0 - (1.0 - r * r / (dist * dist)).sqrt());
            let want = ((raw - eps) / (1.0 - eps)).max(0.0);
            assert!(
                (a - want).abs() < 0.01,
                "D = {dist}: a = {a}, closed form {want}"
            );
            assert!(d.dot(-x.normalize()) > 0.99, "direction {d} at {x}");
            for beta in [0.0f32, 60.0, 100.0] {
                let b = beta.to_radians();
                // A normal making angle β with the direction to the centre.
                let to = -x.normalize();
                let side = to.cross(Vec3::Y).normalize();
                let n = to * b.cos() + side * b.sin();
                let got = grid.occlusion_at(x, n, GridMode::Directional);
                let cos_alpha = 1.0 - 2.0 * want;
                let exact = cap_occlusion_f32(b.cos(), 1.0 - cos_alpha * cos_alpha);
                assert!(
                    (got - exact).abs() < 0.015,
                    "D {dist} β {beta}: {got} vs {exact}"
                );
            }
            let simple = grid.occlusion_at(x, -x.normalize(), GridMode::Simple);
            assert!((simple - (2.0 * want).min(1.0)).abs() < 0.02);
        }
        // Inside the occluder the values come from outside neighbours, never from nothing;
        // beyond the grid, and at its border, nothing.
        assert!(grid.sample(Vec3::ZERO).0 > 0.3);
        assert_eq!(grid.sample(Vec3::splat(100.0)).0, 0.0);
        let corner = grid.origin + Vec3::splat(1e-4);
        assert!(grid.sample(corner).0 < 1e-3);
    }

    /// With `max_distance` D the part of a sphere (radius r, centre at distance ρ) within D of
    /// a point is a cap about the centre's direction whose rim is where the sphere meets the
    /// ball of radius D, `cos θ_D = (ρ² + D² − r²)/(2ρD)`, or, once D passes the tangent length √(ρ² − r²), the tangent cone:
    /// it hides `(1 − cos θ)/2` of the sphere. No rescaling, and 0 beyond reach.
    #[test]
    fn bounded_sphere_occluder_matches_the_closed_forms() {
        let r = 0.5f32;
        let mesh = uv_sphere(Vec3::ZERO, r, 48, 96);
        for reach in [0.3f32, 1.0] {
            let grid = ProximityGrid::build(
                &mesh,
                GridBuild {
                    resolution: 32,
                    epsilon: 0.01,
                    rays: 512,
                    seed: 7,
                    bits: 32,
                    directions: true,
                    max_distance: reach,
                },
            );
            for dist in [0.6f32, 0.7, 1.0, 1.3] {
                let x = Vec3::new(dist, 0.13, -0.07).normalize() * dist;
                let tangent = (1.0 - r * r / (dist * dist)).sqrt();
                let rim = (dist * dist + reach * reach - r * r) / (2.0 * dist * reach);
                let want = if dist - r >= reach {
                    0.0
                } else {
                    // Beyond the tangent length the ball holds the whole visible cap.
                    0.5 * (1.0
                        - if reach * reach >= dist * dist - r * r {
                            tangent
                        } else {
                            rim
                        })
                };
                let (a, _) = grid.sample(x);
                assert!(
                    (a - want).abs() < 0.01,
                    "reach {reach}, ρ {dist}: a = {a}, closed form {want}"
                );
            }
            // The border lies D beyond the box: nothing there.
            let corner = grid.origin + Vec3::splat(1e-4);
            assert_eq!(grid.sample(corner).0, 0.0);
        }
    }

    fn small_grid() -> ProximityGrid {
        ProximityGrid::build(
            &uv_sphere(Vec3::ZERO, 0.5, 8, 16),
            GridBuild {
                resolution: 8,
                epsilon: 0.01,
                rays: 16,
                seed: 1,
                bits: 32,
                directions: true,
                max_distance: f32::INFINITY,
            },
        )
    }

    /// Forged files (as a file with a recomputed checksum would decode) are refused by what
    /// makes no sense, not by their checksum.
    #[test]
    fn forged_grid_files_are_refused() {
        let good = small_grid().to_file(7);
        let back = ProximityGrid::from_file(&OccluderFile::from_bytes(&good.to_bytes()).unwrap());
        assert_eq!(back.unwrap().occlusion.len(), 512);
        let refused = |f: &OccluderFile, want: &str| {
            // Through the bytes, as a forged file would come.
            let f = OccluderFile::from_bytes(&f.to_bytes()).unwrap();
            let e = ProximityGrid::from_file(&f).unwrap_err().message;
            assert!(e.contains(want), "{want}: {e}");
        };
        let mut f = good.clone();
        f.header[3] = 0.0;
        refused(&f, "voxel size (0,");
        let mut f = good.clone();
        f.header[5] = -0.1;
        refused(&f, "not positive");
        let mut f = good.clone();
        f.header[3] = 3e38;
        refused(&f, "extent overflows");
        let mut f = good.clone();
        f.channels[0][5] = 3.0;
        refused(&f, "occlusion 3 at voxel 5");
        let mut f = good.clone();
        f.channels[0][9] = -0.5;
        refused(&f, "occlusion -0.5 at voxel 9");
        let mut f = good.clone();
        f.channels[2][1] = 1e20;
        refused(&f, "direction");
        let mut f = good.clone();
        f.params.insert("epsilon".into(), "0".into());
        refused(&f, "epsilon 0");
        let mut f = good.clone();
        f.params.insert("rays".into(), "0".into());
        refused(&f, "rays 0");
        let mut f = good.clone();
        f.params.insert("resolution".into(), "1".into());
        refused(&f, "resolution 1");
    }
}
