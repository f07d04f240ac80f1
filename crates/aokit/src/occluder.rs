//! Precomputed rigid occluders, shared by the two object-space methods (AO fields and proximity
//! grids): the per-instance bookkeeping of a scene and the receiver loop. The versioned file
//! that stores one occluder's precomputed data is [`crate::precomputed`].
//!
//! A planar occluding instance (a ground, a wall: [`PlanarOccluder::detect`]) is not built at all:
//! it occludes in closed form, by Lambert's formula ([`crate::planar`]).
//!
//! Each occluder's data lives in its own frame and is built once; a receiver of instance j looks
//! up every *other* occluding instance after moving its point and normal into that instance's
//! frame, so moving an occluder moves its shadow. Transforms are assumed similarities (rotation,
//! translation, uniform scale), under which solid angles and occluded shares do not change; a
//! uniform scale s is carried by scaling the look-up point, which is exact for both methods'
//! data (they store shares of the sphere and directions, both scale-free).

use crate::binfile::{fnv1a, fnv1a_extend};
use crate::error::{Error, Result};
use crate::mesh::Mesh;
use crate::method::{AoOutput, PreparedAo, Progress, Receivers};
use crate::planar::PlanarOccluder;
pub use crate::precomputed::{OccluderFile, OccluderKind};
use crate::scene::{Instance, Scene};
use glam::{Affine3A, Mat3, Vec3};
use rayon::prelude::*;
use std::sync::Arc;

/// One occluding instance: the method's precomputed data, or, for a planar object (a ground,
/// a wall), its triangles in closed form ([`PlanarOccluder`]), which a field or grid as large as
/// the plane resolves far too coarsely.
enum Occluder<T> {
    Built(T),
    Planar(PlanarOccluder),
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
    /// The occlusion of `data` at local point `x` with local unit normal `n`.
    fn occlusion(&self, data: &Self::Data, x: Vec3, n: Vec3) -> f32;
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
                (true, None) => Some(match PlanarOccluder::detect(&inst.mesh) {
                    Some(plane) => Occluder::Planar(plane),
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
        (self.vertex_object, self.triangle_object) = scene.object_ids();
        self.mesh = Arc::clone(scene.world());
        Ok(())
    }

    /// The occluders' precomputed data, in instance order (planar occluders have none).
    pub fn occluders(&self) -> impl Iterator<Item = &M::Data> {
        self.occluders.iter().flatten().filter_map(|o| match o {
            Occluder::Built(data) => Some(data),
            Occluder::Planar(_) => None,
        })
    }

    /// Visibility at world point `p` with unit normal `n` on instance `own`: every other
    /// occluder's occlusion combined multiplicatively (the report's eq. 7).
    pub fn visibility(&self, p: Vec3, n: Vec3, own: u32) -> f32 {
        let mut v = 1.0;
        for (k, ((data, (inv, lin)), &reach)) in self
            .occluders
            .iter()
            .zip(&self.to_local)
            .zip(&self.reach)
            .enumerate()
        {
            let Some(data) = data else { continue };
            if k as u32 == own {
                continue;
            }
            let x = inv.transform_point3(p);
            let nl = (*lin * n).normalize_or_zero();
            let o = match data {
                Occluder::Built(data) => self.method.occlusion(data, x, nl),
                Occluder::Planar(plane) => plane.occlusion(x, nl, reach),
            };
            v *= 1.0 - o.clamp(0.0, 1.0);
        }
        v
    }
}

impl<M: OccluderData> PreparedAo for RigidOccluders<M> {
    /// The stored data of every built occluder plus the planar occluders' triangles.
    fn memory_bytes(&self) -> usize {
        self.occluders
            .iter()
            .flatten()
            .map(|o| match o {
                Occluder::Built(data) => M::stored_bytes(data),
                Occluder::Planar(p) => p.memory_bytes(),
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
