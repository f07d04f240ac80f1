//! Precomputed rigid occluders, shared by the two object-space methods (AO fields and proximity
//! grids): the per-instance bookkeeping of a scene and the receiver loop. The versioned file
//! that stores one occluder's precomputed data is [`crate::precomputed`].
//!
//! A planar occluding instance (a ground, a wall: [`PlanarOccluder::detect`]) is not built at all:
//! it occludes in closed form, by Lambert's formula ([`crate::planar`]).
//!
//! Combination (the report's eq. 7 multiplies the occluders' visibilities, which treats their
//! occlusion as independent). A plane is the one occluder whose covered directions are known
//! exactly, and objects stand on it: the directions through an object's lower part go on to
//! meet the ground, so multiplying counts them as independent when they are wholly covered
//! twice. On a scene of four objects on a ground that alone put 0.034 RMSE between the exact
//! occlusions of the two and their union (t = 2 s of `assets/scenes/contact.json` with the
//! ground occluding). So with planes in play the product runs over the directions the planes
//! leave free: with F the planes' visibility (their product) and, per object, its cap's
//! occlusion `c` and the cosine-weighted share φ of the cap that meets no plane,
//!
//! `V = F · Π (1 − min(1, c·φ / F + a))`,
//!
//! with `a` the object's occlusion of no known direction (a field's fade to A₀, a simple-mode
//! grid), taken as spread like the free directions. An object wholly above the ground's
//! horizon (φ = 1) then subtracts its whole cap from F, as ray tracing does, and one seen
//! only against the ground (φ = 0) nothing; without planes it is eq. 7 unchanged. φ is a
//! quadrature of [`CAP_DIRECTIONS`] directions spread evenly over the cap (a golden-angle
//! spiral), each traced against the planes exactly ([`crate::planar::PlaneRays::blocks`]); caps that
//! cannot reach any plane's side skip it. At most [`MAX_PLANES`] planes (and convex polyhedra,
//! [`crate::convex`]) take part at a receiver, those that occlude it most; any further ones
//! multiply as in eq. 7. F itself is the planes' union,
//! not their product: a floor and a ceiling cover disjoint directions and their occlusions add,
//! two coplanar grounds the same ones (a ball between a ground and a ceiling:
//! RMSE 0.050 by the product, 0.0037 by the union). Each plane adds its exact occlusion times the
//! share of its directions no plane before it covers, from a cosine-weighted quadrature of the
//! hemisphere ([`HEMISPHERE_DIRECTIONS`]); one plane alone is exact.
//!
//! Each occluder's data lives in its own frame and is built once; a receiver of instance j looks
//! up every *other* occluding instance after moving its point and normal into that instance's
//! frame, so moving an occluder moves its shadow. Transforms are assumed similarities (rotation,
//! translation, uniform scale), under which solid angles and occluded shares do not change; a
//! uniform scale s is carried by scaling the look-up point, which is exact for both methods'
//! data (they store shares of the sphere and directions, both scale-free).

use crate::binfile::{fnv1a, fnv1a_extend};
use crate::convex::{ConvexOccluder, ConvexRays};
use crate::error::{Error, Result};
use crate::mesh::Mesh;
use crate::method::{AoOutput, PreparedAo, Progress, Receivers};
use crate::planar::{PlanarOccluder, PlaneRays};
pub use crate::precomputed::{OccluderFile, OccluderKind};
use crate::scene::{Instance, Scene};
use glam::{Affine3A, DVec3, Mat3, Vec3};
use rayon::prelude::*;
use std::sync::Arc;

crate::choices! {
    /// Which occluders skip the method's field or grid and occlude in closed form.
    pub enum ClosedForm {
        /// Planes ([`PlanarOccluder`]) and closed convex polyhedra of at most
        /// [`crate::convex::MAX_TRIANGLES`] triangles ([`ConvexOccluder`]).
        Convex = "convex",
        /// Planes only.
        Planes = "planes",
        /// None: every occluder through the method's own data, as its paper has it.
        None = "none",
    }
}

/// One occluding instance: the method's precomputed data, or its triangles in closed form.
enum Occluder<T> {
    Built(T),
    Exact(Box<Exact>),
}

/// An occluder whose covered directions are known exactly: a planar object (a ground, a wall),
/// which a field or grid as large as the plane resolves far too coarsely, or a convex
/// polyhedron (a crate, a slab), whose straight edges a cap rounds off.
enum Exact {
    Plane(PlanarOccluder),
    Convex(ConvexOccluder),
}

impl Exact {
    /// `mesh` in closed form, when it is of a kind that `closed_form` takes so.
    fn detect(mesh: &Mesh, closed_form: ClosedForm) -> Option<Exact> {
        match closed_form {
            ClosedForm::None => None,
            ClosedForm::Planes => PlanarOccluder::detect(mesh).map(Exact::Plane),
            ClosedForm::Convex => PlanarOccluder::detect(mesh)
                .map(Exact::Plane)
                .or_else(|| ConvexOccluder::detect(mesh).map(Exact::Convex)),
        }
    }

    /// Where a receiver at `p` with unit normal `n` sees the occluder from (the contact
    /// convention: [`PlanarOccluder::eye`]).
    fn eye(&self, p: Vec3, n: Vec3) -> DVec3 {
        let (p, n) = (p.as_dvec3(), n.as_dvec3());
        match self {
            Exact::Plane(o) => o.eye(p, n),
            Exact::Convex(o) => o.eye(p, n),
        }
    }

    fn occlusion(&self, p: Vec3, n: Vec3, max_distance: f32) -> f32 {
        match self {
            Exact::Plane(o) => o.occlusion(p, n, max_distance),
            Exact::Convex(o) => o.occlusion(p, n, max_distance),
        }
    }

    fn rays(
        &self,
        p: DVec3,
        frame: [DVec3; 3],
        sin_half: f64,
        reach: f64,
    ) -> Option<ExactRays<'_>> {
        match self {
            Exact::Plane(o) => o.rays(p, frame, sin_half, reach).map(ExactRays::Plane),
            Exact::Convex(o) => o.rays(p, frame, sin_half, reach).map(ExactRays::Convex),
        }
    }

    fn memory_bytes(&self) -> usize {
        match self {
            Exact::Plane(o) => o.memory_bytes(),
            Exact::Convex(o) => o.memory_bytes(),
        }
    }
}

/// One receiver's rays against one exact occluder.
enum ExactRays<'a> {
    Plane(PlaneRays<'a>),
    Convex(ConvexRays<'a>),
}

impl ExactRays<'_> {
    fn blocks(&self, w: DVec3) -> bool {
        match self {
            ExactRays::Plane(r) => r.blocks(w),
            ExactRays::Convex(r) => r.blocks(w),
        }
    }
}

/// Directions of the quadrature over a cap that finds the share of it no plane covers. Chosen on
/// exact sphere caps beside a ground (the test below), where nothing but the quadrature errs:
/// RMSE 0.0052, 0.0032, 0.0019 and 0.0013 against ray tracing at 16, 32, 64 and 128 directions
/// (the last the ray tracing's own noise); 64 is the first under 0.002, a fifth of the
/// 0.01 that fields aim at on such scenes.
pub const CAP_DIRECTIONS: usize = 64;

/// Caps that occlude less than this take [`SMALL_CAP_DIRECTIONS`] directions: the quadrature's
/// error scales with the cap's occlusion (at 16 directions the free share errs by about 0.03,
/// so by 0.0015 of visibility here), and most receivers see most objects small.
pub const SMALL_CAP: f32 = 0.05;
pub const SMALL_CAP_DIRECTIONS: usize = 16;

/// Exact occluders per receiver (those that occlude it most) whose covered directions are taken
/// out of the other occluders' caps.
pub const MAX_PLANES: usize = 8;

/// One occluder's occlusion at a receiver, split by what is known of its directions.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Occlusion {
    /// The cosine-weighted share of the receiver's hemisphere covered by a cap of directions.
    pub cap: f32,
    /// The cap's unit axis, in the occluder's frame, and the cosine of its half-angle.
    pub axis: Vec3,
    pub cos_half_angle: f32,
    /// Occlusion whose directions are not known.
    pub ambient: f32,
}

impl Occlusion {
    /// Occlusion by directions not known.
    pub fn ambient(ambient: f32) -> Occlusion {
        Occlusion {
            ambient,
            ..Occlusion::default()
        }
    }

    /// Both parts scaled by `s`.
    pub fn scaled(self, s: f32) -> Occlusion {
        Occlusion {
            cap: self.cap * s,
            ambient: self.ambient * s,
            ..self
        }
    }

    /// The whole occlusion, as eq. 7 multiplies it.
    pub fn total(&self) -> f32 {
        self.cap + self.ambient
    }
}

/// What an object-space method precomputes per rigid occluder and how it looks the data up:
/// the two methods (fields, grid) differ only in this.
pub trait OccluderData: Send + Sync {
    /// One occluder's precomputed data, in the occluder's own frame.
    type Data: Send + Sync;
    /// The method's registry name, for errors.
    fn name(&self) -> &'static str;
    /// `max_distance` in world units (`f32::INFINITY` for none).
    fn max_distance(&self) -> f32;
    /// Builds (or loads from its precomputed files) the data of `inst`, whose mesh has
    /// fingerprint `print`, for `reach`: `max_distance` in the instance's own frame.
    fn build(&self, inst: &Instance, print: u64, reach: f32) -> Result<Self::Data>;
    /// Which occluders skip `build` and occlude in closed form.
    fn closed_form(&self) -> ClosedForm;
    /// The occlusion of `data` at local point `x` with local unit normal `n`.
    fn occlusion(&self, data: &Self::Data, x: Vec3, n: Vec3) -> Occlusion;
    /// Bytes `data` holds.
    fn stored_bytes(data: &Self::Data) -> usize;
}

/// An object-space method prepared for a scene: the instances with their precomputed occluder
/// data (`None` for instances that occlude nothing: receiver-only ones).
pub struct RigidOccluders<M: OccluderData> {
    method: M,
    occluders: Vec<Option<Occluder<M::Data>>>,
    /// Fingerprint of each instance's mesh and its `max_distance` in its own frame, to keep
    /// data across frames of a rigid animation.
    prints: Vec<(u64, u32)>,
    /// Per instance: `max_distance` in the instance's frame (world bound / uniform scale).
    reach: Vec<f32>,
    /// Per instance: world → instance frame, and the linear part for normals.
    to_local: Vec<(Affine3A, Mat3)>,
    /// Per instance: the linear part of instance → world, for cap axes.
    to_world: Vec<Mat3>,
    mesh: Arc<Mesh>,
    vertex_object: Vec<u32>,
    triangle_object: Vec<u32>,
}

impl<M: OccluderData> RigidOccluders<M> {
    /// Builds (or loads) every occluding instance's data; receiver-only instances get none.
    pub fn new(method: M, scene: &Scene) -> Result<Self> {
        let mut prepared = RigidOccluders {
            method,
            occluders: Vec::new(),
            prints: Vec::new(),
            reach: Vec::new(),
            to_local: Vec::new(),
            to_world: Vec::new(),
            mesh: Arc::clone(scene.world()),
            vertex_object: Vec::new(),
            triangle_object: Vec::new(),
        };
        prepared.take_frame(scene)?;
        Ok(prepared)
    }

    /// Takes `scene` as the next frame of the same objects: keeps the data of every instance
    /// whose mesh and local bound are unchanged and only takes the new transforms, so
    /// precomputation happens once per occluder.
    fn take_frame(&mut self, scene: &Scene) -> Result<()> {
        let instances = scene.instances();
        // Transforms are similarities: the length of any column is the uniform scale.
        let max_distance = self.method.max_distance();
        let reach: Vec<f32> = instances
            .iter()
            .map(|i| max_distance / i.transform.matrix3.x_axis.length())
            .collect();
        let prints: Vec<(u64, u32)> = instances
            .iter()
            .zip(&reach)
            .map(|(i, r)| (fingerprint(&i.mesh), r.to_bits()))
            .collect();
        let mut old = std::mem::take(&mut self.occluders);
        let mut occluders = Vec::with_capacity(prints.len());
        for (k, inst) in instances.iter().enumerate() {
            let kept = (self.prints.get(k) == Some(&prints[k]))
                .then(|| old.get_mut(k).and_then(Option::take))
                .flatten();
            occluders.push(match (inst.occluder, kept) {
                (false, _) => None,
                (true, Some(data)) => Some(data),
                (true, None) => Some(match Exact::detect(&inst.mesh, self.method.closed_form()) {
                    Some(exact) => {
                        // Its precomputed files are not needed, but a bad or mismatched one is
                        // still the user's error to hear of.
                        for path in &inst.precomputed {
                            OccluderFile::read(path, None, Some(prints[k].0))?;
                        }
                        Occluder::Exact(Box::new(exact))
                    }
                    None => Occluder::Built(self.method.build(inst, prints[k].0, reach[k])?),
                }),
            });
        }
        self.occluders = occluders;
        self.prints = prints;
        self.reach = reach;
        self.to_local = instances
            .iter()
            .map(|inst| {
                let inv = inst.transform.inverse();
                (inv, Mat3::from(inv.matrix3))
            })
            .collect();
        self.to_world = instances
            .iter()
            .map(|inst| Mat3::from(inst.transform.matrix3))
            .collect();
        (self.vertex_object, self.triangle_object) = scene.object_ids();
        self.mesh = Arc::clone(scene.world());
        Ok(())
    }

    /// The occluders' precomputed data, in instance order (planar occluders have none).
    pub fn occluders(&self) -> impl Iterator<Item = &M::Data> {
        self.occluders.iter().flatten().filter_map(|o| match o {
            Occluder::Built(data) => Some(data),
            Occluder::Exact(_) => None,
        })
    }

    /// Visibility at world point `p` with unit normal `n` on instance `own`: every other
    /// occluder's occlusion combined multiplicatively (the report's eq. 7), over the directions
    /// the planes leave free when planes occlude (see the module header).
    pub fn visibility(&self, p: Vec3, n: Vec3, own: u32) -> f32 {
        let local = |k: usize| {
            let (inv, lin) = &self.to_local[k];
            (inv.transform_point3(p), (*lin * n).normalize_or_zero())
        };
        // The exact occluders first (planes, convex polyhedra): their visibility F, of the
        // MAX_PLANES that occlude most here (those are traced against the caps; any others
        // multiply apart, as in eq. 7).
        let mut untraced = 1.0f32;
        let mut planes: [Option<ReceiverPlane<'_>>; MAX_PLANES] = Default::default();
        let mut occlusion = [0f32; MAX_PLANES];
        let mut active = 0;
        for (k, data) in self.others(own) {
            let Occluder::Exact(plane) = data else {
                continue;
            };
            let (x, nl) = local(k);
            let eye = plane.eye(x, nl);
            let o = plane
                .occlusion(eye.as_vec3(), nl, self.reach[k])
                .clamp(0.0, 1.0);
            if o <= 0.0 {
                continue;
            }
            let slot = if active < MAX_PLANES {
                active += 1;
                active - 1
            } else {
                // Full: the least of those kept, or this one, multiplies apart.
                let least = (0..MAX_PLANES)
                    .min_by(|&a, &b| occlusion[a].total_cmp(&occlusion[b]))
                    .expect("MAX_PLANES > 0");
                if occlusion[least] >= o {
                    untraced *= 1.0 - o;
                    continue;
                }
                untraced *= 1.0 - occlusion[least];
                least
            };
            planes[slot] = Some(ReceiverPlane {
                plane,
                at: eye,
                to_local: self.to_local[k].1.as_dmat3(),
                reach: self.reach[k] as f64,
            });
            occlusion[slot] = o;
        }
        let mut free = match active {
            0 => 1.0,
            1 => 1.0 - occlusion[0],
            _ => 1.0, // the union's, below
        };
        let planes = &planes[..active];
        if active > 1 {
            free = 1.0 - planes_union(planes, &occlusion[..active], n);
        }
        let mut v = 1.0f32;
        for (k, data) in self.others(own) {
            let Occluder::Built(data) = data else {
                continue;
            };
            let (x, nl) = local(k);
            let o = self.method.occlusion(data, x, nl);
            let share = if planes.is_empty() {
                o.total()
            } else if free <= 0.0 {
                1.0
            } else {
                let phi = if o.cap > 0.0 {
                    let axis = (self.to_world[k] * o.axis).normalize_or_zero();
                    let spiral: &[_] = if o.cap < SMALL_CAP {
                        &SMALL_CAP_SPIRAL[..]
                    } else {
                        &CAP_SPIRAL[..]
                    };
                    free_share(planes, n, axis, o.cos_half_angle, spiral)
                } else {
                    1.0
                };
                o.cap * phi / free + o.ambient
            };
            v *= 1.0 - share.clamp(0.0, 1.0);
        }
        untraced * free * v
    }

    /// The occluders of every instance but `own`, with their instance index.
    fn others(&self, own: u32) -> impl Iterator<Item = (usize, &Occluder<M::Data>)> {
        self.occluders
            .iter()
            .enumerate()
            .filter(move |&(k, _)| k as u32 != own)
            .filter_map(|(k, data)| Some((k, data.as_ref()?)))
    }
}

/// A plane that occludes a receiver: the receiver's point in the plane's frame, and that frame.
struct ReceiverPlane<'a> {
    plane: &'a Exact,
    at: DVec3,
    /// World → the plane's frame, linear part.
    to_local: glam::DMat3,
    /// `max_distance` in the plane's frame.
    reach: f64,
}

impl ReceiverPlane<'_> {
    /// For a convex occluder, a cap of directions from the receiver that holds it
    /// ([`ConvexOccluder::cone`]), in the world frame: its unit axis and the sine of its
    /// half-angle. `None` for a plane, which no cap holds, and where the cap would be about a
    /// hemisphere: the hemisphere's quadrature serves there.
    fn cap(&self) -> Option<(DVec3, f64)> {
        let Exact::Convex(convex) = self.plane else {
            return None;
        };
        let (axis, sin_half) = convex.cone(self.at)?;
        // World → local is a similarity: its transpose takes local directions back.
        Some(((self.to_local.transpose() * axis).normalize(), sin_half))
    }

    /// [`PlanarOccluder::rays`] for directions in the world frame `frame`, moved into the plane's
    /// (transforms are similarities: a frame stays orthonormal once rescaled).
    fn rays(&self, frame: [DVec3; 3], sin_half: f64) -> Option<ExactRays<'_>> {
        let frame = frame.map(|e| (self.to_local * e).normalize_or_zero());
        self.plane.rays(self.at, frame, sin_half, self.reach)
    }
}

/// The occlusion by the union of `planes` (the exact occluders, each with the receiver in its
/// frame), whose exact occlusions one by one are `occlusion`: a floor and a ceiling cover
/// disjoint directions and add, two coplanar grounds cover the same ones and count once, a
/// crate hides part of the ground behind it, where eq. 7's product gets all three wrong. Each
/// occluder (the largest first) adds its exact occlusion times the share of its directions that
/// none before it covers. For a plane that share comes from [`HEMISPHERE_DIRECTIONS`]
/// cosine-weighted directions about `n`; for a convex polyhedron, from [`CAP_DIRECTIONS`]
/// directions over a cap that holds it ([`ConvexOccluder::cone`]), cosine-weighted and only
/// those that meet it counted: its directions all lie there, where a hemisphere's quadrature
/// spends most of its directions elsewhere. The count was chosen on a crate on a ground
/// against ray tracing (the test below): RMSE 0.0023, 0.0017 and 0.0013 at 32, 64 and 128
/// directions; 64, as for objects' caps, is the first under 0.002. (The bounding sphere's cap
/// instead of the corners' cone: 0.0019 at 64.) From inside its cone of 80°, a polyhedron's
/// share comes from the hemisphere's directions, as a plane's does.
fn planes_union(planes: &[Option<ReceiverPlane<'_>>], occlusion: &[f32], n: Vec3) -> f32 {
    let mut order: [usize; MAX_PLANES] = std::array::from_fn(|i| i);
    let order = &mut order[..planes.len()];
    order.sort_by(|&a, &b| occlusion[b].total_cmp(&occlusion[a]));
    let slots: [Option<&ReceiverPlane<'_>>; MAX_PLANES] =
        std::array::from_fn(|slot| order.get(slot).and_then(|&j| planes[j].as_ref()));
    let slots = &slots[..order.len()];
    // The cap that holds each convex occluder after the first (`None` for planes).
    let caps: [Option<(DVec3, f64)>; MAX_PLANES] = std::array::from_fn(|slot| {
        (slot > 0)
            .then(|| slots.get(slot).copied().flatten()?.cap())
            .flatten()
    });
    let n = n.as_dvec3();
    // Shares of the planes after the first, from the hemisphere's directions; the occluders
    // after the last such plane need not be traced there.
    let last_plane = (1..slots.len())
        .rev()
        .find(|&slot| slots[slot].is_some() && caps[slot].is_none());
    let (mut hit, mut first) = ([0u32; MAX_PLANES], [0u32; MAX_PLANES]);
    if let Some(last) = last_plane {
        let (t1, t2) = n.any_orthonormal_pair();
        let rays: [Option<ExactRays<'_>>; MAX_PLANES] = std::array::from_fn(|slot| {
            (slot <= last)
                .then(|| slots[slot]?.rays([n, t1, t2], 1.0))
                .flatten()
        });
        for &(u, c, s) in HEMISPHERE_SPIRAL.iter() {
            // Cosine-weighted: the spiral's equal areas of the unit disc, lifted (Malley).
            let sin_t = u.sqrt();
            let w = DVec3::new((1.0 - u).max(0.0).sqrt(), sin_t * c, sin_t * s);
            let mut covered = false;
            for (slot, r) in rays[..=last].iter().enumerate() {
                if r.as_ref().is_some_and(|r| r.blocks(w)) {
                    hit[slot] += 1;
                    first[slot] += !covered as u32;
                    covered = true;
                }
            }
        }
    }
    let union: f32 = order
        .iter()
        .enumerate()
        .map(|(slot, &j)| {
            let share = match caps[slot] {
                _ if slot == 0 => 1.0,
                Some((axis, sin_half)) => {
                    convex_share(&slots[..=slot], n, axis, sin_half, &CAP_SPIRAL[..])
                }
                None if hit[slot] > 0 => first[slot] as f32 / hit[slot] as f32,
                None => 1.0, // too small for the directions to find: counted whole
            };
            occlusion[j] * share
        })
        .sum();
    union.clamp(0.0, 1.0)
}

/// The cosine-weighted share (about world normal `n`) of the directions of the convex
/// occluder last in `slots` that none of the others covers: [`CAP_DIRECTIONS`] directions over
/// the cap that holds it (world `axis`, half-angle of sine `sin_half`), those that meet it
/// counted.
fn convex_share(
    slots: &[Option<&ReceiverPlane<'_>>],
    n: DVec3,
    axis: DVec3,
    sin_half: f64,
    spiral: &[(f64, f64, f64)],
) -> f32 {
    let (own, before) = slots.split_last().expect("one slot at least");
    let (t1, t2) = axis.any_orthonormal_pair();
    let frame = [axis, t1, t2];
    let Some(own) = own.and_then(|r| r.rays(frame, sin_half)) else {
        return 1.0;
    };
    let cos_half = (1.0 - sin_half * sin_half).max(0.0).sqrt();
    let cap = Cap {
        frame,
        cos_half,
        sin_half,
    };
    uncovered_share(before.iter().flatten().copied(), Some(&own), n, cap, spiral)
}

/// The cosine-weighted share (about world normal `n`) of the cap of world axis `axis` and
/// half-angle cosine `cos_half` that none of `planes` covers: a quadrature over the cap's
/// directions `spiral` ([`spiral`]).
fn free_share(
    planes: &[Option<ReceiverPlane<'_>>],
    n: Vec3,
    axis: Vec3,
    cos_half: f32,
    spiral: &[(f64, f64, f64)],
) -> f32 {
    if axis == Vec3::ZERO {
        return 1.0;
    }
    let cos_half = cos_half.clamp(-1.0, 1.0) as f64;
    let sin_half = (1.0 - cos_half * cos_half).max(0.0).sqrt();
    let axis = axis.as_dvec3();
    let (t1, t2) = axis.any_orthonormal_pair();
    let cap = Cap {
        frame: [axis, t1, t2],
        cos_half,
        sin_half,
    };
    uncovered_share(planes.iter().flatten(), None, n.as_dvec3(), cap, spiral)
}

/// A cap of directions: its world frame (axis first) and its half-angle's cosine and sine.
#[derive(Clone, Copy)]
struct Cap {
    frame: [DVec3; 3],
    cos_half: f64,
    sin_half: f64,
}

/// The quadrature both shares above take: over the directions `spiral` of `cap` (equal areas:
/// cos θ uniform in [cos α, 1], the golden angle around), cosine-weighted about `n`, the share
/// that none of `blockers` covers; with `only`, of the directions that meet it alone. 1 where
/// no blocker can reach the cap, or where no direction counts (too small to find: counted
/// whole).
fn uncovered_share<'a, 'b: 'a>(
    blockers: impl Iterator<Item = &'a ReceiverPlane<'b>>,
    only: Option<&ExactRays<'_>>,
    n: DVec3,
    cap: Cap,
    spiral: &[(f64, f64, f64)],
) -> f32 {
    let mut rays: [Option<ExactRays<'_>>; MAX_PLANES] = Default::default();
    let mut count = 0;
    for r in blockers {
        if let Some(r) = r.rays(cap.frame, cap.sin_half) {
            rays[count] = Some(r);
            count += 1;
        }
    }
    if count == 0 {
        return 1.0;
    }
    let [axis, t1, t2] = cap.frame;
    let weight = DVec3::new(n.dot(axis), n.dot(t1), n.dot(t2));
    let (mut seen, mut open) = (0.0, 0.0);
    for &(u, c, s) in spiral {
        let cos_t = 1.0 - (1.0 - cap.cos_half) * u;
        let sin_t = (1.0 - cos_t * cos_t).max(0.0).sqrt();
        let w = DVec3::new(cos_t, sin_t * c, sin_t * s);
        let cosine = weight.dot(w);
        if cosine <= 0.0 || only.is_some_and(|r| !r.blocks(w)) {
            continue;
        }
        seen += cosine;
        if !rays[..count].iter().flatten().any(|r| r.blocks(w)) {
            open += cosine;
        }
    }
    if seen > 0.0 {
        (open / seen) as f32
    } else {
        1.0
    }
}

/// `N` directions spread evenly over a cap, as (u, cos φ, sin φ): u = (i + ½)/N the share of
/// the cap's area nearer its axis, φ = i times the golden angle (so no two line up).
fn spiral<const N: usize>() -> [(f64, f64, f64); N] {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    std::array::from_fn(|i| {
        let (s, c) = (i as f64 * golden).sin_cos();
        ((i as f64 + 0.5) / N as f64, c, s)
    })
}

/// Directions over the hemisphere by which the union of several planes is found.
pub const HEMISPHERE_DIRECTIONS: usize = 256;

static HEMISPHERE_SPIRAL: std::sync::LazyLock<[(f64, f64, f64); HEMISPHERE_DIRECTIONS]> =
    std::sync::LazyLock::new(spiral::<HEMISPHERE_DIRECTIONS>);
static CAP_SPIRAL: std::sync::LazyLock<[(f64, f64, f64); CAP_DIRECTIONS]> =
    std::sync::LazyLock::new(spiral::<CAP_DIRECTIONS>);
static SMALL_CAP_SPIRAL: std::sync::LazyLock<[(f64, f64, f64); SMALL_CAP_DIRECTIONS]> =
    std::sync::LazyLock::new(spiral::<SMALL_CAP_DIRECTIONS>);

impl<M: OccluderData> PreparedAo for RigidOccluders<M> {
    /// The stored data of every built occluder plus the planar occluders' triangles.
    fn memory_bytes(&self) -> usize {
        self.occluders
            .iter()
            .flatten()
            .map(|o| match o {
                Occluder::Built(data) => M::stored_bytes(data),
                Occluder::Exact(p) => p.memory_bytes(),
            })
            .sum()
    }

    fn next_frame(&mut self, scene: &Scene) -> Result<()> {
        self.take_frame(scene)
    }

    /// Visibility at the scene's vertices or at a view's pixels.
    fn evaluate(&mut self, receivers: &Receivers, progress: Progress) -> Result<AoOutput> {
        let method = self.method.name();
        let mesh = &*self.mesh;
        let (visibility, covered) = match *receivers {
            Receivers::Vertices => (
                (0..mesh.vertex_count())
                    .into_par_iter()
                    .with_min_len(256)
                    .map(|i| {
                        let n = mesh.normals[i];
                        if n == Vec3::ZERO {
                            1.0
                        } else {
                            self.visibility(mesh.positions[i], n, self.vertex_object[i])
                        }
                    })
                    .collect(),
                None,
            ),
            Receivers::Pixels { .. } | Receivers::Rendered(_) => {
                let g = receivers.gbuffer(method, mesh)?;
                let v = (0..g.len())
                    .into_par_iter()
                    .with_min_len(1024)
                    .map(|i| {
                        if g.covered(i) {
                            let own = self.triangle_object[g.triangle[i] as usize];
                            self.visibility(g.position[i], g.normal[i], own)
                        } else {
                            1.0
                        }
                    })
                    .collect();
                (v, Some((0..g.len()).map(|i| g.covered(i)).collect()))
            }
            Receivers::Points { .. } => {
                return Err(Error::parameter(format!(
                    "{method}: vertex or pixel receivers only (points belong to no object)"
                )))
            }
        };
        progress(0);
        Ok(AoOutput {
            visibility,
            covered,
            ..AoOutput::default()
        })
    }
}

/// Refuses scenes on which an inter-object method (occlusion by the *other* objects only) can
/// only answer 1 everywhere: one object, or no object that occludes. Such a result would read
/// as "fully open" with RMSE 0 against a reference of other objects only. The commands that
/// run a method a user chose call it; the methods themselves still answer 1 there, which the
/// report's self-occlusion tables measure on purpose (the survey's "s" column).
pub fn check_inter_object(scene: &Scene, method: &crate::method::MethodInfo) -> Result<()> {
    if !method.inter_object {
        return Ok(());
    }
    let method = method.name;
    let occluders = scene.instances().iter().filter(|i| i.occluder).count();
    if scene.instances().len() < 2 || occluders == 0 {
        return Err(Error::parameter(format!(
            "method '{method}' computes occlusion between objects (inter-object AO) and this scene has {} object(s), {occluders} of them occluding: every value would be 1; use a self-occlusion method (reference, hemiraster, lightsphere, discs) or a scene of several objects (a scene file or a glTF file with several meshes)",
            scene.instances().len()
        )));
    }
    Ok(())
}

/// The data of the first of `inst.precomputed` that holds `kind` data `accept` takes (it
/// returns `None` for data built with other parameters); files of another kind are skipped, and
/// one that cannot be read, or was made for another mesh than `print`, is an error naming it.
pub fn load_precomputed<T>(
    inst: &Instance,
    print: u64,
    kind: OccluderKind,
    accept: impl Fn(&OccluderFile) -> Result<Option<T>>,
) -> Result<Option<T>> {
    for path in &inst.precomputed {
        let file = OccluderFile::read(path, None, Some(print))?;
        if file.kind == kind {
            if let Some(data) = accept(&file).map_err(|e| e.with_path(path))? {
                return Ok(Some(data));
            }
        }
    }
    Ok(None)
}

/// Identifies a mesh's geometry (positions and triangles), so that precomputed data is never
/// applied to a mesh it was not built for.
pub fn fingerprint(mesh: &Mesh) -> u64 {
    let mut h = fnv1a(&[]);
    for p in &mesh.positions {
        for c in p.to_array() {
            h = fnv1a_extend(h, &c.to_le_bytes());
        }
    }
    for t in &mesh.triangles {
        for i in t {
            h = fnv1a_extend(h, &i.to_le_bytes());
        }
    }
    h
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cap::cap_occlusion_f32;
    use crate::mesh::shapes::{plane_grid, uv_sphere};
    use crate::sampling::{cosine_hemisphere, orthonormal_basis, stratified_2d, Rng};
    use glam::Quat;

    /// Exact spheres: an occluder's cap is the sphere itself (axis to its centre, sin α = r/d),
    /// so that the only error left is the combination's.
    struct Spheres;

    impl OccluderData for Spheres {
        type Data = (Vec3, f32);
        fn name(&self) -> &'static str {
            "spheres"
        }
        fn max_distance(&self) -> f32 {
            f32::INFINITY
        }
        fn build(&self, inst: &Instance, _: u64, _: f32) -> Result<(Vec3, f32)> {
            let (lo, hi) = inst.mesh.bounds();
            Ok(((lo + hi) * 0.5, (hi.y - lo.y) * 0.5))
        }
        fn occlusion(&self, &(c, r): &(Vec3, f32), x: Vec3, n: Vec3) -> Occlusion {
            let to = c - x;
            let sin2 = (r / to.length()).powi(2).min(1.0);
            let axis = to.normalize();
            Occlusion {
                cap: cap_occlusion_f32(n.dot(axis), sin2),
                axis,
                cos_half_angle: (1.0 - sin2).sqrt(),
                ambient: 0.0,
            }
        }
        fn stored_bytes(_: &(Vec3, f32)) -> usize {
            0
        }
        fn closed_form(&self) -> ClosedForm {
            ClosedForm::Convex
        }
    }

    /// The share of `rays` stratified cosine-weighted directions about `n` (seeded by
    /// `seed`) that `blocked` lets through.
    fn open_share(n: Vec3, rays: usize, seed: (u64, u64), blocked: impl Fn(Vec3) -> bool) -> f32 {
        let mut u = Vec::new();
        stratified_2d(&mut Rng::new(seed.0, seed.1), rays, &mut u);
        let (t1, t2) = orthonormal_basis(n);
        let open = u
            .iter()
            .filter(|&&u| {
                let l = cosine_hemisphere(u);
                !blocked(t1 * l.x + t2 * l.y + n * l.z)
            })
            .count();
        open as f32 / rays as f32
    }

    /// Whether the ray from `p` along `d` meets the square |x|, |z| ≤ `half` of the plane y = `h`.
    fn meets_square(p: Vec3, d: Vec3, h: f32, half: f32) -> bool {
        let t = (h - p.y) / d.y;
        let q = p + d * t;
        t > 0.0 && q.x.abs() <= half && q.z.abs() <= half
    }

    /// The `i`-th of `count` directions spread over the sphere (a Fibonacci spiral).
    fn spiral_direction(i: usize, count: usize) -> Vec3 {
        let z = 1.0 - 2.0 * (i as f32 + 0.5) / count as f32;
        let a = i as f32 * 2.399_963;
        Vec3::new(
            (1.0 - z * z).sqrt() * a.cos(),
            z,
            (1.0 - z * z).sqrt() * a.sin(),
        )
    }

    /// Ray-traced visibility of `p` (normal `n`) against a sphere and the square |x|, |z| ≤ half
    /// of the plane y = 0, all in one frame.
    fn traced(p: Vec3, n: Vec3, (c, r): (Vec3, f32), half: f32, rays: usize) -> f32 {
        open_share(n, rays, (7, 0), |d| {
            let oc = p - c;
            let b = oc.dot(d);
            let disc = b * b - (oc.length_squared() - r * r);
            let sphere = disc >= 0.0 && -b + disc.sqrt() > 0.0;
            sphere || meets_square(p, d, 0.0, half)
        })
    }

    /// A sphere standing on a square ground beside a receiving sphere that stands on it too:
    /// combining the exact occlusions of the two by eq. 7's product counts the directions
    /// through the sphere's lower part twice; taking the sphere's cap over the directions the
    /// ground leaves free comes within the quadrature's error of ray tracing. The scene is
    /// rotated, scaled and moved as a whole, so that the frames are tested as well.
    #[test]
    fn caps_combine_with_a_plane_over_the_directions_it_leaves_free() {
        let half = 2.0;
        let sphere = (Vec3::new(0.0, 0.5, 0.0), 0.5);
        let own = (Vec3::new(1.0, 0.35, 0.2), 0.35);
        let mut scene = Scene::from_meshes(vec![
            plane_grid(Vec3::ZERO, half, 1),
            uv_sphere(sphere.0, sphere.1, 24, 48),
            uv_sphere(own.0, own.1, 12, 24),
        ]);
        let place = Affine3A::from_scale_rotation_translation(
            Vec3::splat(2.0),
            Quat::from_euler(glam::EulerRot::XYZ, 0.3, 0.5, -0.2),
            Vec3::new(5.0, -3.0, 2.0),
        );
        for inst in scene.instances_mut() {
            inst.transform = place;
        }
        let occluders = RigidOccluders::new(Spheres, &scene).unwrap();
        let plane = PlanarOccluder::detect(&plane_grid(Vec3::ZERO, half, 1)).unwrap();
        let lin = Mat3::from(place.matrix3);
        let (mut combined, mut product, mut count) = (0.0, 0.0, 0);
        for i in 0..160 {
            // Receivers over the receiving sphere (a Fibonacci spiral), in its own frame…
            let dir = spiral_direction(i, 160);
            let (p, n) = (own.0 + dir * own.1 * 1.0001, dir);
            let truth = traced(p, n, sphere, half, 65536);
            // …and in the world, where the method sees them.
            let got = occluders.visibility(place.transform_point3(p), (lin * n).normalize(), 2);
            let eq7 = (1.0 - plane.occlusion(p, n, f32::INFINITY))
                * (1.0 - Spheres.occlusion(&sphere, p, n).total());
            combined += (got - truth).powi(2);
            product += (eq7 - truth).powi(2);
            count += 1;
        }
        let (combined, product) = (
            (combined / count as f32).sqrt(),
            (product / count as f32).sqrt(),
        );
        // Measured at CAP_DIRECTIONS 16, 32, 64, 128 (every cap alike): 0.0052, 0.0032, 0.0019,
        // 0.0013 (the last the reference's own noise); 0.0020 with caps under SMALL_CAP at 16;
        // eq. 7's product 0.031.
        assert!(
            combined < 0.003,
            "over the free directions: RMSE {combined}"
        );
        assert!(product > 0.02, "eq. 7's product: RMSE {product}");
    }

    /// A floor and a ceiling (disjoint directions: their occlusions add), and a floor given
    /// twice (the same directions: it counts once), against ray tracing; eq. 7's product gets
    /// the first too bright and the second too dark.
    #[test]
    fn planes_combine_by_their_union() {
        let half = 2.0;
        let floor = || plane_grid(Vec3::ZERO, half, 1);
        let ceiling = || plane_grid(Vec3::new(0.0, 1.0, 0.0), half, 2);
        let receiver = || uv_sphere(Vec3::new(0.3, 0.5, -0.2), 0.05, 4, 8);
        for (name, planes, heights) in [
            (
                "floor and ceiling",
                vec![floor(), ceiling()],
                vec![0.0, 1.0],
            ),
            ("a floor twice", vec![floor(), floor()], vec![0.0]),
        ] {
            let mut meshes = planes.clone();
            meshes.push(receiver());
            let occluders = RigidOccluders::new(Spheres, &Scene::from_meshes(meshes)).unwrap();
            let exact: Vec<PlanarOccluder> = planes
                .iter()
                .map(|m| PlanarOccluder::detect(m).unwrap())
                .collect();
            let (mut union, mut product, mut count) = (0.0, 0.0, 0);
            for i in 0..64 {
                let n = spiral_direction(i, 64);
                let p = Vec3::new(0.3, 0.2 + 0.6 * (i as f32 / 64.0), -0.2);
                let open = open_share(n, 16384, (11, i as u64), |d| {
                    heights.iter().any(|&h| meets_square(p, d, h, half))
                });
                let got = occluders.visibility(p, n, 2);
                let each: f32 = exact
                    .iter()
                    .map(|plane| 1.0 - plane.occlusion(p, n, f32::INFINITY))
                    .product();
                union += (got - open).powi(2);
                product += (each - open).powi(2);
                count += 1;
            }
            let (union, product) = (
                (union / count as f32).sqrt(),
                (product / count as f32).sqrt(),
            );
            // Measured: 0.0005 and 0.0003 (eq. 7's product: 0.094 and 0.190).
            assert!(union < 0.004, "{name}: RMSE {union}");
            assert!(product > 0.05, "{name}: eq. 7's product RMSE {product}");
        }
    }

    /// Whether the ray from `p` along `d` meets the box `[lo, hi]` (slabs).
    fn meets_box(p: Vec3, d: Vec3, lo: Vec3, hi: Vec3) -> bool {
        let (a, b) = ((lo - p) / d, (hi - p) / d);
        let (enter, exit) = (a.min(b).max_element(), a.max(b).min_element());
        enter <= exit && exit > 0.0
    }

    /// A crate standing on a ground, both in closed form, their union against ray tracing from
    /// receivers all round the crate (beside its faces, over its top, at its foot, far off):
    /// the only error left is the quadrature of the directions the ground and the crate share.
    /// Moved, turned and scaled as a whole, so that the frames are tested too.
    #[test]
    fn a_convex_occluder_and_a_plane_combine_by_their_union() {
        let half = 2.0;
        let (lo, hi) = (Vec3::new(-0.3, 0.0, -0.2), Vec3::new(0.3, 0.5, 0.2));
        let crate_mesh = crate::mesh::shapes::box_mesh(lo, hi, false);
        let receiver = uv_sphere(Vec3::new(1.5, 0.1, 1.5), 0.05, 4, 8);
        let mut scene =
            Scene::from_meshes(vec![plane_grid(Vec3::ZERO, half, 1), crate_mesh, receiver]);
        let place = Affine3A::from_scale_rotation_translation(
            Vec3::splat(0.5),
            Quat::from_euler(glam::EulerRot::XYZ, -0.4, 0.2, 0.7),
            Vec3::new(-2.0, 1.0, 3.0),
        );
        for inst in scene.instances_mut() {
            inst.transform = place;
        }
        let occluders = RigidOccluders::new(Spheres, &scene).unwrap();
        assert!(
            occluders
                .occluders
                .iter()
                .flatten()
                .all(|o| matches!(o, Occluder::Exact(_))),
            "the ground and the crate in closed form"
        );
        let lin = Mat3::from(place.matrix3);
        let (mut sum, mut product, mut count) = (0.0, 0.0, 0);
        for i in 0..192 {
            let n = spiral_direction(i, 192);
            // Points on a spiral about the crate, 0.02 to 1.2 from its surface, above the ground.
            let around = spiral_direction((i * 7) % 192, 192);
            let mut p = Vec3::new(0.0, 0.25, 0.0) + around * (0.45 + 1.2 * (i as f32 / 192.0));
            p.y = p.y.abs().max(0.02);
            if (p.cmpge(lo - 0.02) & p.cmple(hi + 0.02)).all() {
                continue;
            }
            let truth = open_share(n, 16384, (13, i as u64), |d| {
                meets_box(p, d, lo, hi) || meets_square(p, d, 0.0, half)
            });
            let got = occluders.visibility(place.transform_point3(p), (lin * n).normalize(), 2);
            let exact: Vec<f32> = occluders
                .occluders
                .iter()
                .take(2)
                .map(|o| match o {
                    Some(Occluder::Exact(e)) => e.occlusion(p, n, f32::INFINITY),
                    _ => unreachable!(),
                })
                .collect();
            let eq7 = (1.0 - exact[0]) * (1.0 - exact[1]);
            sum += (got - truth).powi(2);
            product += (eq7 - truth).powi(2);
            count += 1;
        }
        let (rmse, product) = ((sum / count as f32).sqrt(), (product / count as f32).sqrt());
        println!("{count} receivers: union RMSE {rmse}, product {product}");
        // Measured: 0.0017 (0.0023 and 0.0013 with 32 and 128 directions in the crate's cone);
        // eq. 7's product 0.021.
        assert!(rmse < 0.003, "the union: RMSE {rmse}");
        assert!(product > 0.01, "eq. 7's product: RMSE {product}");
    }
}
