//! Skinned glTF characters: the node hierarchy, one skin, its animation clips, and linear blend
//! skinning to posed vertex positions and normals.
//!
//! What is read: every triangle primitive, concatenated in node order — those of skinned nodes
//! with `JOINTS_0`/`WEIGHTS_0` and their skin's inverse bind matrices (identity when absent,
//! as the glTF specification says), under any skin (skins over the same joint nodes share
//! their pose features); those of plain nodes the scene draws (a robot's rigid parts hung
//! under its joints, a prop) as rigid bones of their own node, stored in the rest pose, so
//! that they follow every transform above them; the nodes' rest transforms (TRS, or a matrix,
//! decomposed); every animation as a clip of translation, rotation and scale channels with
//! `LINEAR` (rotations by normalized spherical interpolation), `STEP` or `CUBICSPLINE`
//! interpolation (Hermite with tangents scaled by the key interval, rotations normalized after),
//! clamped to the clip's first and last key outside it. Morph-target weights are ignored: they do
//! not move a skinned character's shadows. Channels of any other path (an extension's) are
//! refused, since they might move a joint in a way aokit would not follow.
//!
//! The file is validated first (`mesh::io::gltf_check`: accessors, buffers, node trees,
//! transforms, animation targets). Rotations, rest or keyed, that are not unit length are
//! normalized; zero or non-finite ones are refused. At load, [`Character::from_parts`] also
//! proves that no clip can pose a vertex beyond [`crate::mesh::MAX_COORDINATE`], so that
//! posing needs no per-frame check.
//!
//! Skinning is glTF's: a vertex's position is `Σ wᵢ · (G(jointᵢ) · IBMᵢ) · p`, with G the joint
//! node's global transform; the transform of the node holding the mesh is ignored (the
//! specification says so for skinned meshes). Normals use the inverse transpose of the blended
//! matrix. Weights that do not sum to 1 are normalized, and counted in
//! [`Character::normalized_weights`] so that callers can say so once.

use crate::error::{Error, Result};
use crate::mesh::io::{gltf_check, ReferenceRoot};
use crate::mesh::Mesh;
use glam::{Mat3, Mat4, Quat, Vec3, Vec4};
use std::path::Path;

/// A node's local transform.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Trs {
    pub translation: Vec3,
    pub rotation: Quat,
    pub scale: Vec3,
}

impl Trs {
    pub fn matrix(&self) -> Mat4 {
        Mat4::from_scale_rotation_translation(self.scale, self.rotation, self.translation)
    }
}

/// How a channel interpolates between keys.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Interpolation {
    Linear,
    Step,
    CubicSpline,
}

/// Which part of a node's transform a channel drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Path3 {
    Translation,
    Rotation,
    Scale,
}

/// One animated property of one node.
#[derive(Debug, Clone)]
pub struct Channel {
    pub node: usize,
    pub path: Path3,
    pub interpolation: Interpolation,
    pub times: Vec<f32>,
    /// Per key: the value (xyz, or a quaternion's xyzw); for cubic splines three per key:
    /// in-tangent, value, out-tangent.
    pub values: Vec<Vec4>,
}

/// One animation.
#[derive(Debug, Clone)]
pub struct Clip {
    pub name: String,
    pub start: f32,
    pub end: f32,
    pub channels: Vec<Channel>,
}

impl Clip {
    pub fn duration(&self) -> f32 {
        self.end - self.start
    }
}

/// A skinned character.
#[derive(Debug, Clone)]
pub struct Character {
    /// The bind-pose mesh (positions and normals in mesh space, as stored).
    pub rest: Mesh,
    /// Per vertex: four joints (indices into `joints`) and their weights (summing to 1).
    pub vertex_joints: Vec<[u16; 4]>,
    pub vertex_weights: Vec<[f32; 4]>,
    /// Per node: its parent and rest transform.
    pub parents: Vec<Option<usize>>,
    pub rest_locals: Vec<Trs>,
    /// The skin's joints (node indices) and inverse bind matrices.
    pub joints: Vec<usize>,
    pub inverse_bind: Vec<Mat4>,
    pub clips: Vec<Clip>,
    /// Vertices whose weights did not sum to 1 (within 1e-3) and were normalized.
    pub normalized_weights: usize,
    /// Parents before children: the order in which global transforms are computed.
    order: Vec<usize>,
    /// The joints whose motion the pose features describe (see `feature_joints`).
    pub feature_joints: Vec<usize>,
    /// The deepest joint that moves the whole skinned mesh rigidly (its frame is the handles'
    /// frame), if any.
    pub frame_joint: Option<usize>,
    /// The rest mesh's bounding radius.
    pub size: f32,
}

impl Character {
    /// Loads a skinned character from a glTF file (`.glb` or `.gltf`), its external files
    /// inside the default [`ReferenceRoot`].
    pub fn load(path: &Path) -> Result<Character> {
        Self::load_within(path, &ReferenceRoot::default())
    }

    /// [`Character::load`] with the external files inside `root`.
    pub fn load_within(path: &Path, root: &ReferenceRoot) -> Result<Character> {
        let gltf_ext = path
            .extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| e.eq_ignore_ascii_case("glb") || e.eq_ignore_ascii_case("gltf"));
        if !gltf_ext {
            return Err(Error::format(
                "not a skinned character (a skinned character is a .glb or .gltf file)",
            )
            .with_path(path));
        }
        let bytes = std::fs::read(path).map_err(|e| Error::io(path, &e))?;
        Self::from_bytes_within(&bytes, path.parent(), root).map_err(|e| e.with_path(path))
    }

    /// A character from a glTF file's bytes; external files resolve against `base`, inside the
    /// default [`ReferenceRoot`].
    pub fn from_bytes(bytes: &[u8], base: Option<&Path>) -> Result<Character> {
        Self::from_bytes_within(bytes, base, &ReferenceRoot::default())
    }

    /// [`Character::from_bytes`] with the external files inside `root`.
    pub fn from_bytes_within(
        bytes: &[u8],
        base: Option<&Path>,
        root: &ReferenceRoot,
    ) -> Result<Character> {
        // The `gltf` crate's own validation indexes unchecked (an out-of-range POSITION
        // accessor panics inside `Gltf::from_slice`): a malformed file must give an error, as
        // the mesh reader's does.
        std::panic::catch_unwind(|| Self::from_bytes_unguarded(bytes, base, root))
            .unwrap_or_else(|_| Err(Error::format("malformed glTF (the parser gave up)")))
    }

    fn from_bytes_unguarded(
        bytes: &[u8],
        base: Option<&Path>,
        root: &ReferenceRoot,
    ) -> Result<Character> {
        // One validation pass (accessor types and bounds, buffers, node trees, transforms,
        // animation targets) before anything is read: see `mesh::io::gltf_check`.
        let loaded = gltf_check::load(bytes, base, root, gltf_check::Purpose::Character)?;
        let (doc, buffers) = (&loaded.doc, &loaded.buffers);
        let data = |b: gltf::Buffer| buffers.get(b.index()).map(|d| &d[..]);
        if doc.skins().next().is_none() {
            return Err(Error::format("no skin: not a skinned character"));
        }
        let node_count = doc.nodes().len();
        let mut parents = vec![None; node_count];
        for n in doc.nodes() {
            for c in n.children() {
                parents[c.index()] = Some(n.index());
            }
        }
        let rest_locals = rest_locals(doc)?;

        // Every mesh the character draws, concatenated: skinned primitives under their skin's
        // joints, and meshes on plain nodes (a robot's rigid parts hung under its joints) as
        // rigid bones of their own node. Skins that share joint nodes share features.
        let order = topological_order(&parents)?;
        let rest_globals = globals_in(&order, &parents, &rest_locals);
        let in_scene = scene_nodes(doc);
        let mut bones = Bones::default();
        let mut skin_bones: Vec<Option<Vec<u16>>> = vec![None; doc.skins().len()];
        let (mut positions, mut normals, mut triangles) = (Vec::new(), Vec::new(), Vec::new());
        let (mut vertex_joints, mut vertex_weights) = (Vec::new(), Vec::new());
        let clips = doc
            .animations()
            .map(|a| read_clip(doc, &a, &data))
            .collect::<Result<Vec<_>>>()?;
        let mut animated = vec![false; node_count];
        for ch in clips.iter().flat_map(|c| &c.channels) {
            animated[ch.node] = true;
        }
        for node in doc.nodes() {
            let Some(mesh) = node.mesh() else {
                continue;
            };
            // Rigid meshes follow the scene, as the mesh reader does; skinned ones are placed
            // by their joints wherever their node is.
            let rigid_map: Option<Mat4> = match node.skin() {
                Some(s) => {
                    if skin_bones[s.index()].is_none() {
                        skin_bones[s.index()] = Some(bones.add_skin(&s, &data)?);
                    }
                    None
                }
                None if in_scene[node.index()] => Some(rest_globals[node.index()]),
                None => continue,
            };
            for prim in mesh.primitives() {
                if prim.mode() != gltf::mesh::Mode::Triangles {
                    continue;
                }
                let count = prim
                    .get(&gltf::mesh::Semantic::Positions)
                    .map_or(0, |a| a.count());
                if positions.len() + count > crate::raytrace::MAX_TRIANGLES {
                    return Err(Error::format(format!(
                        "the character has more than {} vertices",
                        crate::raytrace::MAX_TRIANGLES
                    )));
                }
                let r = prim.reader(data);
                let mut p: Vec<Vec3> = r
                    .read_positions()
                    .ok_or_else(|| Error::format("a primitive has no POSITION"))?
                    .map(Vec3::from)
                    .collect();
                let base = positions.len() as u32;
                let (j, w): (Vec<[u16; 4]>, Vec<[f32; 4]>) = match (&rigid_map, node.skin()) {
                    (None, Some(s)) => {
                        let map = skin_bones[s.index()].as_ref().expect("added above");
                        skin_influences(&r, map)?
                    }
                    _ => {
                        let bone = bones.add_rigid(
                            node.index(),
                            rest_globals[node.index()],
                            animated[node.index()],
                        )?;
                        (
                            vec![[bone, 0, 0, 0]; p.len()],
                            vec![[1.0, 0.0, 0.0, 0.0]; p.len()],
                        )
                    }
                };
                if j.len() != p.len() || w.len() != p.len() {
                    return Err(Error::format("JOINTS_0/WEIGHTS_0 do not match POSITION"));
                }
                let mut n: Option<Vec<Vec3>> =
                    r.read_normals().map(|it| it.map(Vec3::from).collect());
                // Validated: a NORMAL accessor that is present is read, never silently absent.
                if n.is_none() && prim.get(&gltf::mesh::Semantic::Normals).is_some() {
                    return Err(Error::format("a primitive's NORMAL cannot be read"));
                }
                if let Some(m) = rigid_map {
                    // Rigid parts are stored in the rest pose, so that the rest mesh is the
                    // assembled character; their bone undoes that placement.
                    p.iter_mut().for_each(|x| *x = m.transform_point3(*x));
                    let nm = Mat3::from_mat4(m).inverse().transpose();
                    for x in n.iter_mut().flatten() {
                        *x = (nm * *x).normalize_or_zero();
                    }
                }
                let idx = primitive_indices(&r, &prim, p.len())?;
                triangles.extend(
                    idx.chunks_exact(3)
                        .map(|c| [c[0] + base, c[1] + base, c[2] + base]),
                );
                normals.extend(n.unwrap_or_else(|| vec![Vec3::ZERO; p.len()]));
                positions.extend(p);
                vertex_joints.extend(j);
                vertex_weights.extend(w);
            }
        }
        if positions.is_empty() {
            return Err(Error::format("no triangle primitive in the scene"));
        }
        let had_normals = normals.iter().all(|n| *n != Vec3::ZERO);
        let (rest, _) =
            Mesh::from_parts(positions, triangles, had_normals.then_some(normals), None)?;
        Character::assemble(
            rest,
            vertex_joints,
            vertex_weights,
            parents,
            rest_locals,
            bones,
            clips,
        )
    }

    /// A character from its parts: checks joints and weights, normalizes the weights.
    #[allow(clippy::too_many_arguments)]
    ///
    /// Also proves that posing cannot go wrong (see `Character::check_pose_bounds`): rest
    /// transforms, inverse bind matrices and key values must be finite, rotations non-zero
    /// (rotation keys and rest rotations are normalized), and no clip at any time may move a
    /// vertex beyond [`crate::mesh::MAX_COORDINATE`].
    pub fn from_parts(
        rest: Mesh,
        vertex_joints: Vec<[u16; 4]>,
        vertex_weights: Vec<[f32; 4]>,
        parents: Vec<Option<usize>>,
        rest_locals: Vec<Trs>,
        joints: Vec<usize>,
        inverse_bind: Vec<Mat4>,
        clips: Vec<Clip>,
    ) -> Result<Character> {
        let feature = vec![true; joints.len()];
        let bones = Bones {
            nodes: joints,
            inverse_bind,
            feature,
        };
        Self::assemble(
            rest,
            vertex_joints,
            vertex_weights,
            parents,
            rest_locals,
            bones,
            clips,
        )
    }

    /// [`Character::from_parts`] with bones that may be left out of the pose features.
    fn assemble(
        rest: Mesh,
        vertex_joints: Vec<[u16; 4]>,
        mut vertex_weights: Vec<[f32; 4]>,
        parents: Vec<Option<usize>>,
        mut rest_locals: Vec<Trs>,
        bones: Bones,
        mut clips: Vec<Clip>,
    ) -> Result<Character> {
        let Bones {
            nodes: joints,
            inverse_bind,
            feature,
        } = bones;
        let n = rest.vertex_count();
        if vertex_joints.len() != n || vertex_weights.len() != n {
            return Err(Error::format("skin attributes do not match the vertices"));
        }
        if parents.len() != rest_locals.len()
            || joints.iter().any(|&j| j >= parents.len())
            || inverse_bind.len() != joints.len()
        {
            return Err(Error::format("the skin's joints do not match the nodes"));
        }
        for (i, t) in rest_locals.iter_mut().enumerate() {
            let rotation = Vec4::from(t.rotation).try_normalize();
            match rotation {
                Some(r) if t.translation.is_finite() && t.scale.is_finite() => {
                    t.rotation = Quat::from_vec4(r)
                }
                _ => {
                    return Err(Error::format(format!(
                        "node {i}: its rest transform is not finite or its rotation is zero"
                    )))
                }
            }
        }
        if let Some(k) = inverse_bind.iter().position(|m| !m.is_finite()) {
            return Err(Error::format(format!(
                "the inverse bind matrix of joint {k} is not finite"
            )));
        }
        for clip in &mut clips {
            for (c, ch) in clip.channels.iter_mut().enumerate() {
                check_channel(ch, parents.len())
                    .map_err(|m| Error::format(format!("clip '{}' channel {c}: {m}", clip.name)))?;
            }
        }
        let order = topological_order(&parents)?;
        let mut normalized_weights = 0;
        for (j, w) in vertex_joints.iter().zip(vertex_weights.iter_mut()) {
            if j.iter().any(|&k| k as usize >= joints.len()) {
                return Err(Error::format(format!(
                    "a vertex names joint {} of a skin with {}",
                    j.iter().max().unwrap(),
                    joints.len()
                )));
            }
            if w.iter().any(|x| !x.is_finite() || *x < 0.0) {
                return Err(Error::format("a skin weight is negative or not finite"));
            }
            let sum: f32 = w.iter().sum();
            if sum <= 0.0 {
                return Err(Error::format("a vertex has skin weights summing to 0"));
            }
            if (sum - 1.0).abs() > 1e-3 {
                normalized_weights += 1;
            }
            for x in w.iter_mut() {
                *x /= sum;
            }
        }
        let mut c = Character {
            rest,
            vertex_joints,
            vertex_weights,
            parents,
            rest_locals,
            joints,
            inverse_bind,
            clips,
            normalized_weights,
            order,
            feature_joints: Vec::new(),
            frame_joint: None,
            size: 0.0,
        };
        let (features, frame) = feature_joints(&c, &feature);
        c.feature_joints = features;
        c.frame_joint = frame;
        let (lo, hi) = c.rest.bounds();
        c.size = (hi - lo).length() * 0.5;
        c.check_pose_bounds()?;
        Ok(c)
    }

    /// Proves at load time that [`Character::pose`] cannot produce a position beyond
    /// [`crate::mesh::MAX_COORDINATE`] (or a non-finite one) for any clip at any time, so that
    /// posing needs no per-frame check or error path.
    ///
    /// The bound is conservative: per node, the largest scale and translation of the rest
    /// pose and of every key (cubic splines: values plus tangents times the key interval,
    /// which bounds the Hermite curve), composed down the hierarchy (rotations are unit) into
    /// bounds on each global transform's linear part and translation; per vertex, the joints
    /// that weigh it with their inverse bind matrices. Every intermediate magnitude must also
    /// stay below [`INTERMEDIATE_LIMIT`], so that no f32 product along the way overflows.
    fn check_pose_bounds(&self) -> Result<()> {
        let n = self.parents.len();
        let len = |v: Vec3| v.as_dvec3().length();
        let mut scale: Vec<f64> = self.rest_locals.iter().map(|t| len(t.scale)).collect();
        let mut translation: Vec<f64> = self
            .rest_locals
            .iter()
            .map(|t| len(t.translation))
            .collect();
        for clip in &self.clips {
            for ch in &clip.channels {
                let b = channel_bound(ch);
                match ch.path {
                    Path3::Translation => translation[ch.node] = translation[ch.node].max(b),
                    Path3::Scale => scale[ch.node] = scale[ch.node].max(b),
                    Path3::Rotation => {}
                }
            }
        }
        // Bounds on the operator norm of each global transform's linear part and on its
        // translation.
        let (mut linear, mut offset) = (vec![0.0f64; n], vec![0.0f64; n]);
        for &k in &self.order {
            let (pl, po) = match self.parents[k] {
                Some(p) => (linear[p], offset[p]),
                None => (1.0, 0.0),
            };
            linear[k] = pl * scale[k];
            offset[k] = po + pl * translation[k];
            let worst = scale[k].max(translation[k]).max(linear[k]).max(offset[k]);
            if worst.is_nan() || worst > INTERMEDIATE_LIMIT {
                return Err(Error::format(format!(
                    "node {k}: its transform could reach {worst:e} in the rest pose or a clip, \
                     beyond what can be composed in f32"
                )));
            }
        }
        // Per joint: bounds on the columns of G(joint) · IBM as used by `transform_point3`
        // (xyz of each column; the IBM's fourth row multiplies the global translation).
        let columns: Vec<[f64; 4]> = self
            .joints
            .iter()
            .zip(&self.inverse_bind)
            .map(|(&j, m)| {
                std::array::from_fn(|l| {
                    let col = m.col(l);
                    linear[j] * len(col.truncate()) + offset[j] * f64::from(col.w.abs())
                })
            })
            .collect();
        let limit = f64::from(crate::mesh::MAX_COORDINATE);
        for (v, ((p, js), ws)) in self
            .rest
            .positions
            .iter()
            .zip(&self.vertex_joints)
            .zip(&self.vertex_weights)
            .enumerate()
        {
            let p = p.as_dvec3().abs();
            for (&j, &w) in js.iter().zip(ws) {
                if w <= 0.0 {
                    continue;
                }
                let c = columns[j as usize];
                let bound = p.x * c[0] + p.y * c[1] + p.z * c[2] + c[3];
                // NaN compares false: refused too.
                let within = bound <= limit && c.iter().all(|&x| x <= INTERMEDIATE_LIMIT);
                if !within {
                    return Err(Error::format(format!(
                        "vertex {v}: posed by joint {j} (node {}), it could reach {bound:e}, \
                         beyond ±1e9 scene units (its inverse bind matrix, the rest pose or a \
                         clip's keys are too large)",
                        self.joints[j as usize]
                    )));
                }
            }
        }
        Ok(())
    }

    /// The index of the clip called `name`, or the list of names in the error.
    pub fn clip_index(&self, name: &str) -> Result<usize> {
        self.clips
            .iter()
            .position(|c| c.name == name)
            .ok_or_else(|| {
                if self.clips.is_empty() {
                    return Error::parameter(format!(
                        "the character has no animation clips (asked for clip '{name}')"
                    ));
                }
                let names: Vec<&str> = self.clips.iter().map(|c| c.name.as_str()).collect();
                Error::parameter(format!("no clip '{name}' (clips: {})", names.join(", ")))
            })
    }

    /// Every node's local transform in `clip` at time `t` (seconds from the clip's start).
    /// A NaN time is taken as the clip's start.
    pub fn locals_at(&self, clip: usize, t: f32) -> Vec<Trs> {
        let mut locals = self.rest_locals.clone();
        let c = &self.clips[clip];
        let time = if t.is_nan() { c.start } else { c.start + t };
        for ch in &c.channels {
            let v = sample(ch, time);
            let l = &mut locals[ch.node];
            match ch.path {
                Path3::Translation => l.translation = v.truncate(),
                Path3::Scale => l.scale = v.truncate(),
                // A cubic spline between keys of opposite sign can pass through zero: the key
                // before then (unit, validated) stands in.
                Path3::Rotation => {
                    l.rotation = Quat::from_vec4(v.try_normalize().unwrap_or_else(|| {
                        let k = ch.times.partition_point(|&x| x <= time).saturating_sub(1);
                        key_value(ch, k)
                    }))
                }
            }
        }
        locals
    }

    /// Global transforms of every node from local ones.
    pub fn globals(&self, locals: &[Trs]) -> Vec<Mat4> {
        globals_in(&self.order, &self.parents, locals)
    }

    /// Skinning matrices (`G(joint) · IBM`) of every joint.
    pub fn skinning_matrices(&self, locals: &[Trs]) -> Vec<Mat4> {
        let g = self.globals(locals);
        self.joints
            .iter()
            .zip(&self.inverse_bind)
            .map(|(&j, ibm)| g[j] * *ibm)
            .collect()
    }

    /// The mesh posed by `locals`: linear blend skinning of positions and normals.
    pub fn pose(&self, locals: &[Trs]) -> Mesh {
        let m = self.skinning_matrices(locals);
        let mut mesh = self.rest.clone();
        for (i, (p, n)) in mesh
            .positions
            .iter_mut()
            .zip(mesh.normals.iter_mut())
            .enumerate()
        {
            let mut blend = Mat4::ZERO;
            for (&j, &w) in self.vertex_joints[i].iter().zip(&self.vertex_weights[i]) {
                if w > 0.0 {
                    blend += m[j as usize] * w;
                }
            }
            *p = blend.transform_point3(*p);
            let normal_matrix = Mat3::from_mat4(blend).inverse().transpose();
            *n = (normal_matrix * *n).normalize_or_zero();
        }
        mesh
    }

    /// Each joint's local rotation relative to its rest rotation (`R_rest⁻¹ · R`).
    pub fn relative_rotations(&self, locals: &[Trs]) -> Vec<Quat> {
        self.joints
            .iter()
            .map(|&j| self.rest_locals[j].rotation.inverse() * locals[j].rotation)
            .collect()
    }
}

/// The joints whose motion is a pose feature — every candidate bone (a skin joint, or an
/// animated node that holds a rigid mesh) except those whose subtree holds every bone that
/// carries weight: rotating such a joint (a root, or a hip under a weightless root) moves the
/// whole mesh rigidly, which its self-occlusion ignores — and the deepest of those excluded.
fn feature_joints(c: &Character, candidates: &[bool]) -> (Vec<usize>, Option<usize>) {
    let mut weighted = vec![false; c.joints.len()];
    for (j, w) in c.vertex_joints.iter().zip(&c.vertex_weights) {
        for (&jj, &ww) in j.iter().zip(w) {
            if ww > 0.0 {
                weighted[jj as usize] = true;
            }
        }
    }
    let below = |node: usize, top: usize| {
        let mut n = Some(node);
        while let Some(x) = n {
            if x == top {
                return true;
            }
            n = c.parents[x];
        }
        false
    };
    let depth = |node: usize| {
        let (mut d, mut n) = (0, c.parents[node]);
        while let Some(x) = n {
            d += 1;
            n = c.parents[x];
        }
        d
    };
    let global: Vec<bool> = (0..c.joints.len())
        .map(|k| {
            (0..c.joints.len())
                .filter(|&w| weighted[w])
                .all(|w| below(c.joints[w], c.joints[k]))
        })
        .collect();
    let candidate = |k: usize| candidates[k];
    let features = (0..c.joints.len())
        .filter(|&k| candidate(k) && !global[k])
        .collect();
    let frame = (0..c.joints.len())
        .filter(|&k| candidate(k) && global[k])
        .max_by_key(|&k| depth(c.joints[k]));
    (features, frame)
}

/// Global transforms of every node, visiting `order` (parents first).
fn globals_in(order: &[usize], parents: &[Option<usize>], locals: &[Trs]) -> Vec<Mat4> {
    let mut g = vec![Mat4::IDENTITY; locals.len()];
    for &n in order {
        let m = locals[n].matrix();
        g[n] = match parents[n] {
            Some(p) => g[p] * m,
            None => m,
        };
    }
    g
}

/// Which nodes the default scene (else the first) draws; every node when there is no scene.
fn scene_nodes(doc: &gltf::Document) -> Vec<bool> {
    let n = doc.nodes().len();
    let Some(scene) = doc.default_scene().or_else(|| doc.scenes().next()) else {
        return vec![true; n];
    };
    let mut seen = vec![false; n];
    // Node trees are validated acyclic with one parent each: each node is pushed once.
    let mut stack: Vec<gltf::Node> = scene.nodes().collect();
    while let Some(node) = stack.pop() {
        if !std::mem::replace(&mut seen[node.index()], true) {
            stack.extend(node.children());
        }
    }
    seen
}

/// The character's bones: a node and its inverse bind matrix each (skin joints, and the nodes
/// of rigid meshes), and whether its motion may be a pose feature.
#[derive(Default)]
struct Bones {
    nodes: Vec<usize>,
    inverse_bind: Vec<Mat4>,
    feature: Vec<bool>,
}

impl Bones {
    /// The bone of `node` bound by `ibm`, added if new. Only one bone per node is a feature
    /// candidate, so skins over the same joints do not repeat their features.
    fn bone(&mut self, node: usize, ibm: Mat4, feature: bool) -> Result<u16> {
        let k = match (0..self.nodes.len())
            .find(|&k| self.nodes[k] == node && self.inverse_bind[k] == ibm)
        {
            Some(k) => k,
            None => {
                if self.nodes.len() >= u16::MAX as usize {
                    return Err(Error::format(format!(
                        "more than {} bones (skin joints and rigid parts)",
                        u16::MAX - 1
                    )));
                }
                self.nodes.push(node);
                self.inverse_bind.push(ibm);
                self.feature.push(false);
                self.nodes.len() - 1
            }
        };
        let claimed = (0..self.nodes.len()).any(|b| self.feature[b] && self.nodes[b] == node);
        if feature && !claimed {
            self.feature[k] = true;
        }
        Ok(k as u16)
    }

    /// A skin's joints as bones: the bone of each joint index.
    fn add_skin<'s>(
        &mut self,
        skin: &gltf::Skin,
        data: &(impl for<'x> Fn(gltf::Buffer<'x>) -> Option<&'s [u8]> + Clone),
    ) -> Result<Vec<u16>> {
        let joints: Vec<usize> = skin.joints().map(|n| n.index()).collect();
        if joints.is_empty() || joints.len() >= u16::MAX as usize {
            return Err(Error::format(format!(
                "skin {} has no joints or too many",
                skin.index()
            )));
        }
        let inverse_bind: Vec<Mat4> = match (
            skin.inverse_bind_matrices(),
            skin.reader(data.clone()).read_inverse_bind_matrices(),
        ) {
            (_, Some(it)) => it.map(|m| Mat4::from_cols_array_2d(&m)).collect(),
            (None, None) => vec![Mat4::IDENTITY; joints.len()],
            (Some(a), None) => {
                return Err(Error::format(format!(
                    "accessor {} (inverse bind matrices) cannot be read",
                    a.index()
                )))
            }
        };
        if inverse_bind.len() != joints.len() || inverse_bind.iter().any(|m| !m.is_finite()) {
            return Err(Error::format(format!(
                "the inverse bind matrices of skin {} do not match its joints or are not finite",
                skin.index()
            )));
        }
        joints
            .iter()
            .zip(inverse_bind)
            .map(|(&node, ibm)| self.bone(node, ibm, true))
            .collect()
    }

    /// The bone of a rigid mesh on `node`, whose vertices are stored in the rest pose
    /// (`rest_global` applied); a feature candidate only if an animation moves that node.
    fn add_rigid(&mut self, node: usize, rest_global: Mat4, animated: bool) -> Result<u16> {
        let ibm = rest_global.inverse();
        if !ibm.is_finite() {
            return Err(Error::format(format!(
                "node {node}: its rest transform cannot be inverted"
            )));
        }
        self.bone(node, ibm, animated)
    }
}

/// Each node's rest transform (TRS is validated finite with a non-zero rotation; a matrix must
/// decompose: a zero scale column does not).
fn rest_locals(doc: &gltf::Document) -> Result<Vec<Trs>> {
    doc.nodes()
        .map(|n| {
            let (t, r, s) = n.transform().decomposed();
            let trs = gltf_check::unit_rotation(r).map(|rotation| Trs {
                translation: Vec3::from(t),
                rotation,
                scale: Vec3::from(s),
            });
            trs.filter(|t| t.translation.is_finite() && t.scale.is_finite())
                .ok_or_else(|| {
                    Error::format(format!(
                        "node {}: its matrix does not decompose into a finite translation, \
                         rotation and scale",
                        n.index()
                    ))
                })
        })
        .collect()
}

/// A primitive's triangle indices, checked against its `vertices`.
fn primitive_indices<'a, 's, F>(
    r: &gltf::mesh::Reader<'a, 's, F>,
    prim: &gltf::Primitive,
    vertices: usize,
) -> Result<Vec<u32>>
where
    F: Clone + Fn(gltf::Buffer<'a>) -> Option<&'s [u8]>,
{
    let idx: Vec<u32> = match (r.read_indices(), prim.indices()) {
        (Some(it), _) => it.into_u32().collect(),
        (None, None) => (0..vertices as u32).collect(),
        (None, Some(_)) => return Err(Error::format("a primitive's indices cannot be read")),
    };
    if !idx.len().is_multiple_of(3) {
        return Err(Error::format("indices are not a multiple of 3"));
    }
    if let Some(&bad) = idx.iter().find(|&&i| i as usize >= vertices) {
        return Err(Error::format(format!("index {bad} is out of range")));
    }
    Ok(idx)
}

/// A skinned primitive's four joints (as the character's bones, through the skin's `map`) and
/// weights per vertex.
#[allow(clippy::type_complexity)]
fn skin_influences<'a, 's, F>(
    r: &gltf::mesh::Reader<'a, 's, F>,
    map: &[u16],
) -> Result<(Vec<[u16; 4]>, Vec<[f32; 4]>)>
where
    F: Clone + Fn(gltf::Buffer<'a>) -> Option<&'s [u8]>,
{
    let j: Vec<[u16; 4]> = r
        .read_joints(0)
        .ok_or_else(|| Error::format("a skinned primitive has no JOINTS_0"))?
        .into_u16()
        .collect();
    let w = r
        .read_weights(0)
        .ok_or_else(|| Error::format("a skinned primitive has no WEIGHTS_0"))?
        .into_f32()
        .collect();
    // Joint indices are the skin's; bones are the character's. One beyond the skin is named
    // here, in the file's numbering (mapped, it read as joint 65535).
    if let Some(k) = j.iter().flatten().find(|&&k| k as usize >= map.len()) {
        return Err(Error::format(format!(
            "a vertex names joint {k} of a skin with {}",
            map.len()
        )));
    }
    let j = j.into_iter().map(|q| q.map(|k| map[k as usize])).collect();
    Ok((j, w))
}

/// Parents before children; an error for a cycle.
fn topological_order(parents: &[Option<usize>]) -> Result<Vec<usize>> {
    let n = parents.len();
    let mut depth = vec![usize::MAX; n];
    for start in 0..n {
        let mut chain = Vec::new();
        let mut k = start;
        while depth[k] == usize::MAX {
            chain.push(k);
            if chain.len() > n {
                return Err(Error::format("the node hierarchy has a cycle"));
            }
            match parents[k] {
                Some(p) => k = p,
                None => break,
            }
        }
        let mut d = if depth[k] == usize::MAX {
            0
        } else {
            depth[k] + 1
        };
        for &c in chain.iter().rev() {
            if depth[c] == usize::MAX {
                depth[c] = d;
                d += 1;
            }
        }
    }
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by_key(|&i| depth[i]);
    Ok(order)
}

/// One glTF animation as a clip. Target nodes and paths come from the validated JSON (the
/// crate's accessors for them unwrap); morph-target weight channels are skipped unread.
fn read_clip<'a>(
    doc: &gltf::Document,
    a: &gltf::Animation<'a>,
    data: &(impl Fn(gltf::Buffer<'a>) -> Option<&'a [u8]> + Clone),
) -> Result<Clip> {
    use gltf::animation::util::ReadOutputs;
    use gltf::json::{animation::Property, validation::Checked};
    let json = doc
        .as_json()
        .animations
        .get(a.index())
        .ok_or_else(|| Error::format("a missing animation"))?;
    let name = a
        .name()
        .map(str::to_string)
        .unwrap_or_else(|| format!("animation{}", a.index()));
    let mut channels = Vec::new();
    let (mut start, mut end) = (f32::INFINITY, f32::NEG_INFINITY);
    for (c, (ch, target)) in a.channels().zip(&json.channels).enumerate() {
        let what = || format!("animation {} ('{name}') channel {c}", a.index());
        let fail = |m: &str| Err(Error::format(format!("{}: {m}", what())));
        let node = target.target.node.value();
        match target.target.path {
            Checked::Valid(Property::MorphTargetWeights) => continue,
            Checked::Valid(_) => {}
            Checked::Invalid => return fail("animates an unknown path"),
        }
        let interpolation = match ch.sampler().interpolation() {
            gltf::animation::Interpolation::Linear => Interpolation::Linear,
            gltf::animation::Interpolation::Step => Interpolation::Step,
            gltf::animation::Interpolation::CubicSpline => Interpolation::CubicSpline,
        };
        let r = ch.reader(data.clone());
        let Some(inputs) = r.read_inputs() else {
            return fail("its key times cannot be read");
        };
        let times: Vec<f32> = inputs.collect();
        let Some(outputs) = r.read_outputs() else {
            return fail("its values cannot be read");
        };
        let (path, mut values): (Path3, Vec<Vec4>) = match outputs {
            ReadOutputs::Translations(it) => (
                Path3::Translation,
                it.map(|v| Vec3::from(v).extend(0.0)).collect(),
            ),
            ReadOutputs::Scales(it) => (
                Path3::Scale,
                it.map(|v| Vec3::from(v).extend(0.0)).collect(),
            ),
            ReadOutputs::Rotations(it) => {
                (Path3::Rotation, it.into_f32().map(Vec4::from).collect())
            }
            ReadOutputs::MorphTargetWeights(_) => continue,
        };
        let per_key = if interpolation == Interpolation::CubicSpline {
            3
        } else {
            1
        };
        if times.is_empty() || values.len() != times.len() * per_key {
            return fail("its key times and values do not match");
        }
        if times.iter().any(|t| !t.is_finite()) || times.windows(2).any(|w| w[1] <= w[0]) {
            return fail("its key times must increase");
        }
        if let Some(k) = values.iter().position(|v| !v.is_finite()) {
            return fail(&format!("value {k} is not finite"));
        }
        if path == Path3::Rotation {
            // Non-unit rotation keys are normalized (the spline's tangents are kept as they
            // are, its result is normalized when sampled); a zero one has no direction.
            for k in 0..times.len() {
                let v = &mut values[per_key * k + per_key / 2];
                match v.try_normalize() {
                    Some(unit) => *v = unit,
                    None => return fail(&format!("rotation key {k} is {v} (zero length)")),
                }
            }
        }
        start = start.min(times[0]);
        end = end.max(times[times.len() - 1]);
        channels.push(Channel {
            node,
            path,
            interpolation,
            times,
            values,
        });
    }
    if channels.is_empty() {
        start = 0.0;
        end = 0.0;
    }
    Ok(Clip {
        name,
        start,
        end,
        channels,
    })
}

/// Larger magnitudes than this in a pose's intermediate transforms are refused: sums of a few
/// products each below it stay far from f32's 3.4e38.
const INTERMEDIATE_LIMIT: f64 = 1e30;

/// Checks one channel of a clip given to [`Character::from_parts`]: an existing node, keys
/// that increase, values that match them and are finite, rotation keys non-zero (normalized
/// here; cubic-spline tangents are kept).
fn check_channel(ch: &mut Channel, nodes: usize) -> std::result::Result<(), String> {
    if ch.node >= nodes {
        return Err(format!("targets node {} of {nodes}", ch.node));
    }
    let per_key = if ch.interpolation == Interpolation::CubicSpline {
        3
    } else {
        1
    };
    if ch.times.is_empty() || ch.values.len() != ch.times.len() * per_key {
        return Err("key times and values do not match".into());
    }
    if ch.times.iter().any(|t| !t.is_finite()) || ch.times.windows(2).any(|w| w[1] <= w[0]) {
        return Err("key times must increase".into());
    }
    if let Some(k) = ch.values.iter().position(|v| !v.is_finite()) {
        return Err(format!("value {k} is not finite"));
    }
    if ch.path == Path3::Rotation {
        for k in 0..ch.times.len() {
            let v = &mut ch.values[per_key * k + per_key / 2];
            *v = v
                .try_normalize()
                .ok_or_else(|| format!("rotation key {k} is zero"))?;
        }
    }
    Ok(())
}

/// The value of key `k` (the middle element of a cubic spline's triple).
fn key_value(ch: &Channel, k: usize) -> Vec4 {
    if ch.interpolation == Interpolation::CubicSpline {
        ch.values[3 * k + 1]
    } else {
        ch.values[k]
    }
}

/// A bound on the length of the xyz part of `ch`'s value at any time.
fn channel_bound(ch: &Channel) -> f64 {
    let len = |v: Vec4| v.truncate().as_dvec3().length();
    let keys = (0..ch.times.len())
        .map(|k| len(key_value(ch, k)))
        .fold(0.0, f64::max);
    if ch.interpolation != Interpolation::CubicSpline {
        return keys;
    }
    // Hermite basis: the value weights lie in [0, 1], the tangent weights in [-4/27, 4/27].
    (0..ch.times.len().saturating_sub(1))
        .map(|k| {
            let dt = f64::from(ch.times[k + 1] - ch.times[k]);
            len(ch.values[3 * k + 1])
                + len(ch.values[3 * k + 4])
                + (len(ch.values[3 * k + 2]) + len(ch.values[3 * k + 3])) * dt
        })
        .fold(keys, f64::max)
}

/// A channel's value at `time` (clamped to its keys).
fn sample(ch: &Channel, time: f32) -> Vec4 {
    let n = ch.times.len();
    let cubic = ch.interpolation == Interpolation::CubicSpline;
    let value = |k: usize| {
        if cubic {
            ch.values[3 * k + 1]
        } else {
            ch.values[k]
        }
    };
    if time <= ch.times[0] || n == 1 {
        return value(0);
    }
    if time >= ch.times[n - 1] {
        return value(n - 1);
    }
    let k = ch.times.partition_point(|&t| t <= time) - 1;
    let (t0, t1) = (ch.times[k], ch.times[k + 1]);
    let dt = t1 - t0;
    let u = (time - t0) / dt;
    match ch.interpolation {
        Interpolation::Step => value(k),
        Interpolation::Linear => {
            let (a, b) = (value(k), value(k + 1));
            if ch.path == Path3::Rotation {
                let (qa, qb) = (Quat::from_vec4(a), Quat::from_vec4(b));
                Vec4::from(qa.slerp(qb, u))
            } else {
                a.lerp(b, u)
            }
        }
        Interpolation::CubicSpline => {
            // glTF's Hermite spline: tangents are per second, scaled by the key interval.
            let p0 = ch.values[3 * k + 1];
            let m0 = ch.values[3 * k + 2] * dt;
            let p1 = ch.values[3 * (k + 1) + 1];
            let m1 = ch.values[3 * (k + 1)] * dt;
            let (u2, u3) = (u * u, u * u * u);
            p0 * (2.0 * u3 - 3.0 * u2 + 1.0)
                + m0 * (u3 - 2.0 * u2 + u)
                + p1 * (-2.0 * u3 + 3.0 * u2)
                + m1 * (u3 - u2)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn channel(interpolation: Interpolation, times: Vec<f32>, values: Vec<Vec4>) -> Channel {
        Channel {
            node: 0,
            path: Path3::Translation,
            interpolation,
            times,
            values,
        }
    }

    #[test]
    fn interpolation_modes() {
        let v = |x: f32| Vec4::new(x, 0.0, 0.0, 0.0);
        let lin = channel(Interpolation::Linear, vec![0.0, 1.0], vec![v(0.0), v(2.0)]);
        assert_eq!(sample(&lin, 0.25).x, 0.5);
        assert_eq!(sample(&lin, -1.0).x, 0.0);
        assert_eq!(sample(&lin, 5.0).x, 2.0);
        let step = channel(Interpolation::Step, vec![0.0, 1.0], vec![v(0.0), v(2.0)]);
        assert_eq!(sample(&step, 0.99).x, 0.0);
        // A cubic spline with zero tangents is smoothstep between the values; with tangents
        // matching a line it is that line.
        let flat = channel(
            Interpolation::CubicSpline,
            vec![0.0, 2.0],
            vec![v(0.0), v(0.0), v(0.0), v(0.0), v(1.0), v(0.0)],
        );
        assert!((sample(&flat, 1.0).x - 0.5).abs() < 1e-6);
        assert!((sample(&flat, 0.5).x - 0.15625).abs() < 1e-6);
        let line = channel(
            Interpolation::CubicSpline,
            vec![0.0, 2.0],
            vec![v(0.5), v(0.0), v(0.5), v(0.5), v(1.0), v(0.5)],
        );
        assert!((sample(&line, 0.5).x - 0.25).abs() < 1e-6);
    }

    /// A one-joint triangle with `clip`.
    fn triangle(clip: Clip) -> Result<Character> {
        let (rest, _) = Mesh::from_parts(
            vec![Vec3::ZERO, Vec3::X, Vec3::Y],
            vec![[0, 1, 2]],
            None,
            None,
        )
        .unwrap();
        let identity = Trs {
            translation: Vec3::ZERO,
            rotation: Quat::IDENTITY,
            scale: Vec3::ONE,
        };
        Character::from_parts(
            rest,
            vec![[0; 4]; 3],
            vec![[1.0, 0.0, 0.0, 0.0]; 3],
            vec![None],
            vec![identity],
            vec![0],
            vec![Mat4::IDENTITY],
            vec![clip],
        )
    }

    fn clip(channel: Channel) -> Clip {
        Clip {
            name: "c".into(),
            start: 0.0,
            end: 1.0,
            channels: vec![channel],
        }
    }

    /// A cubic spline from q to −q with zero tangents passes through zero halfway: the pose
    /// stays finite (it was NaN).
    #[test]
    fn a_cubic_rotation_through_zero_stays_finite() {
        let q = Vec4::new(0.0, 0.0, 0.0, 1.0);
        let c = triangle(clip(Channel {
            path: Path3::Rotation,
            ..channel(
                Interpolation::CubicSpline,
                vec![0.0, 1.0],
                vec![Vec4::ZERO, q, Vec4::ZERO, Vec4::ZERO, -q, Vec4::ZERO],
            )
        }))
        .unwrap();
        let locals = c.locals_at(0, 0.5);
        assert!(locals[0].rotation.is_finite(), "{}", locals[0].rotation);
        assert!(c.pose(&locals).positions.iter().all(|p| p.is_finite()));
        assert!(c.locals_at(0, f32::NAN)[0].rotation.is_finite());
    }

    /// Posing is proven bounded at load: keys that would carry vertices beyond ±1e9 (or
    /// overflow f32 on the way) are refused, zero rotation keys too.
    #[test]
    fn clips_that_could_pose_out_of_range_are_refused() {
        let v = |x: f32| Vec4::new(x, 0.0, 0.0, 0.0);
        let far = triangle(clip(channel(
            Interpolation::Linear,
            vec![0.0, 1.0],
            vec![v(0.0), v(2e9)],
        )));
        let e = far.unwrap_err().message;
        assert!(
            e.contains("joint 0 (node 0)") && e.contains("beyond ±1e9"),
            "{e}"
        );
        // A cubic spline whose tangents overshoot, though its keys are small.
        let overshoot = triangle(clip(channel(
            Interpolation::CubicSpline,
            vec![0.0, 1.0],
            vec![v(0.0), v(0.0), v(1e12), v(0.0), v(0.0), v(0.0)],
        )));
        assert!(overshoot.unwrap_err().message.contains("beyond ±1e9"));
        let huge_scale = triangle(clip(Channel {
            path: Path3::Scale,
            ..channel(Interpolation::Step, vec![0.0], vec![Vec4::splat(1e35)])
        }));
        assert!(huge_scale.unwrap_err().message.contains("node 0"));
        let zero = triangle(clip(Channel {
            path: Path3::Rotation,
            ..channel(Interpolation::Linear, vec![0.0], vec![Vec4::ZERO])
        }));
        let e = zero.unwrap_err().message;
        assert!(
            e.contains("clip 'c' channel 0: rotation key 0 is zero"),
            "{e}"
        );
        // Ordinary keys pass.
        assert!(triangle(clip(channel(
            Interpolation::Linear,
            vec![0.0, 1.0],
            vec![v(0.0), v(5.0)]
        )))
        .is_ok());
    }

    #[test]
    fn parents_come_first() {
        let parents = vec![Some(2), None, Some(1), Some(0)];
        let order = topological_order(&parents).unwrap();
        let pos = |n: usize| order.iter().position(|&x| x == n).unwrap();
        assert!(pos(1) < pos(2) && pos(2) < pos(0) && pos(0) < pos(3));
        assert!(topological_order(&[Some(1), Some(0)]).is_err());
    }
}
