//! Animated characters: skinned glTF ([`skin`]), the per-pose reference AO they are trained on,
//! pose features, and the learned pose → AO models of the report's §5 ([`linear`], Kontkanen &
//! Aila 2006; [`clustered`], Kirk & Arikan 2007), each behind [`PoseModel`] and named in
//! [`MODELS`].
//!
//! Pose features (eq. 17's j): per skin joint below the skeleton's roots, its local rotation
//! relative to its rest rotation, `R_rest⁻¹ · R`, encoded as the nine entries of the rotation
//! matrix (linear in the rotation's effect on bone directions, and free of wrap-around) or as
//! a unit quaternion with w ≥ 0 (four numbers, but double-covered rotations flip sign near
//! 180°); or as Kirk & Arikan's handles (`handles`): each joint's position, in units of the
//! character's size, and the direction of its local x axis, both in the frame of the joint
//! that moves the whole mesh (six numbers per joint); then the constant 1 of §5.1.4. Joints whose subtree holds every weighted joint (the
//! root, and a hip under a weightless root) are left out: their rotation moves the whole
//! character rigidly, which its self-occlusion ignores, and would only give the models
//! directions to extrapolate along.

pub mod clustered;
pub mod linear;
pub mod select;
pub mod skin;

use crate::binfile::{self, ByteReader};
use crate::error::{Error, Result};
use crate::method::{no_progress, Params, Receivers};
use crate::registry;
use glam::Mat3;
use skin::{Character, Trs};
use std::collections::BTreeMap;
use std::path::Path;

/// How joint rotations become features.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Encoding {
    Matrix,
    Quaternion,
    Handles,
}

impl Encoding {
    pub fn parse(s: &str) -> Result<Encoding> {
        match s {
            "matrix" => Ok(Encoding::Matrix),
            "quaternion" => Ok(Encoding::Quaternion),
            "handles" => Ok(Encoding::Handles),
            _ => Err(Error::parameter(format!(
                "features '{s}' is not matrix, quaternion or handles"
            ))),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Encoding::Matrix => "matrix",
            Encoding::Quaternion => "quaternion",
            Encoding::Handles => "handles",
        }
    }
}

/// [`pose_features`] of each of `poses`.
pub fn poses_features(
    c: &Character,
    poses: &[PoseRef],
    encoding: Encoding,
) -> Result<Vec<Vec<f32>>> {
    poses
        .iter()
        .map(|p| {
            let k = c.clip_index(&p.clip)?;
            Ok(pose_features(c, &c.locals_at(k, p.time), encoding))
        })
        .collect()
}

/// Eq. 17's animation parameters of a pose, with the constant 1 last.
pub fn pose_features(c: &Character, locals: &[Trs], encoding: Encoding) -> Vec<f32> {
    let mut f = Vec::new();
    match encoding {
        Encoding::Matrix | Encoding::Quaternion => {
            let rel = c.relative_rotations(locals);
            for &k in &c.feature_joints {
                let q = rel[k];
                if encoding == Encoding::Matrix {
                    f.extend(Mat3::from_quat(q).to_cols_array());
                } else {
                    let q = if q.w < 0.0 { -q } else { q };
                    f.extend(q.to_array());
                }
            }
        }
        Encoding::Handles => {
            // Kirk & Arikan's handles: each joint's position and the direction of its local x
            // axis, in the frame of the joint that moves the whole mesh (or the scene's).
            let g = c.globals(locals);
            let frame = c
                .frame_joint
                .map_or(glam::Mat4::IDENTITY, |k| g[c.joints[k]]);
            let inv = frame.inverse();
            let size = c.size.max(1e-6);
            for &k in &c.feature_joints {
                let m = inv * g[c.joints[k]];
                let p = m.transform_point3(glam::Vec3::ZERO);
                let x = m.transform_vector3(glam::Vec3::X).normalize_or_zero();
                f.extend((p / size).to_array());
                f.extend(x.to_array());
            }
        }
    }
    f.push(1.0);
    f
}

/// The same poses with the features of another encoding (the reference AO is unchanged).
pub fn with_features(c: &Character, set: &PoseSet, encoding: Encoding) -> Result<PoseSet> {
    let mut out = set.clone();
    out.features = poses_features(c, &set.poses, encoding)?;
    Ok(out)
}

/// A pose of a clip: which clip, and when.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseRef {
    pub clip: String,
    pub time: f32,
}

/// Reference per-vertex visibility of posed meshes, and their features.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseSet {
    pub poses: Vec<PoseRef>,
    pub features: Vec<Vec<f32>>,
    pub visibility: Vec<Vec<f32>>,
}

fn feature_distance(a: &[f32], b: &[f32]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| ((x - y) as f64).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// The training poses' spacing: the median distance from a training pose's features to its
/// nearest other one's.
fn spacing_of(training: &[Vec<f32>]) -> f64 {
    let mut own: Vec<f64> = (0..training.len())
        .map(|k| {
            training
                .iter()
                .enumerate()
                .filter(|(j, _)| *j != k)
                .map(|(_, t)| feature_distance(&training[k], t))
                .fold(f64::INFINITY, f64::min)
        })
        .filter(|d| d.is_finite())
        .collect();
    own.sort_by(f64::total_cmp);
    own.get(own.len() / 2).copied().unwrap_or(0.0)
}

/// How far poses lie from a model's training poses in its feature space: for each pose, the
/// distance from its features to the nearest training pose's, over the training poses' own
/// spacing (the median distance from a training pose to its nearest other one). Near 0.5 a
/// pose lies between training poses as the grid's midpoints do; well above 1 it lies beyond
/// them, where a model extrapolates ([`Guard`]).
#[derive(Debug, Clone, PartialEq)]
pub struct PoseDistances {
    /// The training poses' median spacing, in feature units.
    pub spacing: f64,
    /// Per pose, its nearest training pose's distance over `spacing`.
    pub ratios: Vec<f64>,
}

impl PoseDistances {
    /// The median and the largest ratio (0 for no poses).
    pub fn median_and_max(&self) -> (f64, f64) {
        let mut r = self.ratios.clone();
        r.sort_by(f64::total_cmp);
        (
            r.get(r.len() / 2).copied().unwrap_or(0.0),
            r.last().copied().unwrap_or(0.0),
        )
    }
}

/// A pose model's evaluation that does not extrapolate. A model fits its training poses; a
/// pose far from all of them (a clip it never saw lies tens of training spacings away) gets
/// from a linear or clustered fit values that are anything, clamped to 0 or 1. So beyond [`BLEND_FROM`] spacings from the
/// nearest training pose, the model's value blends towards its values at the
/// [`BLEND_POSES`] nearest training poses (inverse-distance weighted) — where it reproduces the
/// training AO to within its held-back error — and is wholly theirs from [`BLEND_TO`]
/// spacings. Between training poses (where held-out times of trained clips lie) nothing
/// changes; BENCHMARKS ("Pose models on a clip left out") has the errors with and without.
pub struct Guard {
    training: Vec<Vec<f32>>,
    spacing: f64,
}

/// Distance (in training spacings) from the nearest training pose at which blending starts.
pub const BLEND_FROM: f64 = 1.5;
/// Distance at which the value is wholly the nearest training poses'.
pub const BLEND_TO: f64 = 3.0;
/// Training poses blended towards.
pub const BLEND_POSES: usize = 4;

impl Guard {
    /// A guard of the training poses of these features.
    pub fn new(training: Vec<Vec<f32>>) -> Guard {
        let spacing = spacing_of(&training);
        Guard { training, spacing }
    }

    /// The guard of a model file's training poses, their features computed on `c`.
    pub fn of_file(c: &Character, file: &ModelFile) -> Result<Guard> {
        Ok(Guard::new(poses_features(c, &file.poses, file.encoding)?))
    }

    /// How far the poses of these features lie from the training poses.
    pub fn distances(&self, poses: &[Vec<f32>]) -> PoseDistances {
        let ratios = poses
            .iter()
            .map(|x| self.nearest(x) / self.spacing.max(f64::MIN_POSITIVE))
            .collect();
        PoseDistances {
            spacing: self.spacing,
            ratios,
        }
    }

    /// The distance from `x` to the nearest training pose's features.
    fn nearest(&self, x: &[f32]) -> f64 {
        self.training
            .iter()
            .map(|t| feature_distance(x, t))
            .fold(f64::INFINITY, f64::min)
    }

    /// `model` at features `x` into `out`, blended towards the nearest training poses' values
    /// away from them; `scratch` holds one evaluation (no allocation once grown).
    pub fn evaluate_into(
        &self,
        model: &dyn PoseModel,
        x: &[f32],
        out: &mut [f32],
        scratch: &mut Vec<f32>,
    ) {
        model.evaluate_into(x, out);
        if self.training.len() < 2 || self.spacing.is_nan() || self.spacing <= 0.0 {
            return;
        }
        let mut nearest: Vec<(f64, usize)> = self
            .training
            .iter()
            .enumerate()
            .map(|(k, t)| (feature_distance(x, t), k))
            .collect();
        nearest.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let ratio = nearest[0].0 / self.spacing;
        if ratio <= BLEND_FROM {
            return;
        }
        let keep = ((BLEND_TO - ratio) / (BLEND_TO - BLEND_FROM)).clamp(0.0, 1.0) as f32;
        let near = &nearest[..BLEND_POSES.min(nearest.len())];
        let weights: Vec<f64> = near.iter().map(|(d, _)| 1.0 / d.max(1e-12)).collect();
        let total: f64 = weights.iter().sum();
        for o in out.iter_mut() {
            *o *= keep;
        }
        scratch.resize(out.len(), 0.0);
        for ((_, k), w) in near.iter().zip(&weights) {
            model.evaluate_into(&self.training[*k], scratch);
            let w = (1.0 - keep) * (*w / total) as f32;
            for (o, s) in out.iter_mut().zip(scratch.iter()) {
                *o += w * s;
            }
        }
    }
}

/// `frames` times spread over a clip, both ends included, or the frames strictly between
/// (midpoints) when `between` — poses a model trained on the first set never saw.
pub fn clip_times(c: &Character, clip: usize, frames: u32, between: bool) -> Vec<f32> {
    let d = c.clips[clip].duration();
    let n = frames.max(1);
    if n == 1 {
        return vec![if between { d * 0.5 } else { 0.0 }];
    }
    let step = d / (n - 1) as f32;
    if between {
        (0..n - 1).map(|i| (i as f32 + 0.5) * step).collect()
    } else {
        (0..n).map(|i| i as f32 * step).collect()
    }
}

/// The reference visibility of one pose (self-occlusion, eq. 1) at `samples` rays per vertex.
pub fn reference_visibility(
    c: &Character,
    locals: &[Trs],
    samples: u32,
    seed: u64,
) -> Result<Vec<f32>> {
    let mesh = c.pose(locals);
    let scene = crate::scene::Scene::from_mesh(mesh, Default::default());
    let m = registry::create(
        "reference",
        &Params::new().with("samples", samples).with("seed", seed),
    )?;
    let mut m = m.prepare(&scene)?;
    Ok(m.evaluate(&Receivers::Vertices, &no_progress)?.visibility)
}

/// Computes the reference and features of `poses`.
pub fn pose_set(
    c: &Character,
    poses: &[PoseRef],
    encoding: Encoding,
    samples: u32,
    seed: u64,
) -> Result<PoseSet> {
    cached_pose_set(c, poses, encoding, samples, seed, None)
}

const CACHE_MAGIC: &[u8; 8] = b"AOKITREF";
/// The reference-cache version this aokit reads and writes.
pub const CACHE_VERSION: u32 = 1;

/// [`pose_set`] through a cache file: poses already in `cache` (same character, samples and
/// seed) are read from it, the others computed, and the file rewritten with all of them.
pub fn cached_pose_set(
    c: &Character,
    poses: &[PoseRef],
    encoding: Encoding,
    samples: u32,
    seed: u64,
    cache: Option<&Path>,
) -> Result<PoseSet> {
    let mut store = ReferenceStore::open(c, samples, seed, cache)?;
    let set = store.pose_set(poses, encoding, &|| {})?;
    store.save()?;
    Ok(set)
}

/// Per-pose reference AO of one character at one sample count and seed, computed once: poses
/// are kept in memory and, with a file, across runs. The file: magic `AOKITREF`, version, the
/// character's fingerprint, samples, seed, then per pose its clip, time and visibility, and an
/// FNV-1a checksum.
pub struct ReferenceStore<'c> {
    c: &'c Character,
    pub samples: u32,
    pub seed: u64,
    print: u64,
    known: Vec<(PoseRef, Vec<f32>)>,
    /// Per known pose: read from the file and not yet counted in `reused`.
    from_file: Vec<bool>,
    path: Option<std::path::PathBuf>,
    /// Poses computed since the file was last written.
    unsaved: usize,
    /// Poses traced, and distinct poses found in the file, over the store's life.
    pub computed: usize,
    pub reused: usize,
}

impl<'c> ReferenceStore<'c> {
    /// A store backed by `path` when given (read if it exists; written by [`Self::save`]).
    pub fn open(
        c: &'c Character,
        samples: u32,
        seed: u64,
        path: Option<&Path>,
    ) -> Result<ReferenceStore<'c>> {
        let print = crate::occluder::fingerprint(&c.rest);
        let mut known = Vec::new();
        if let Some(path) = path.filter(|p| p.exists()) {
            let bytes = binfile::read_regular(path)?;
            known = read_cache(&bytes, print, samples, seed, c.rest.vertex_count())
                .map_err(|e| e.with_path(path))?;
        }
        Ok(ReferenceStore {
            c,
            samples,
            seed,
            print,
            from_file: vec![true; known.len()],
            known,
            path: path.map(Path::to_path_buf),
            unsaved: 0,
            computed: 0,
            reused: 0,
        })
    }

    fn find(&self, p: &PoseRef) -> Option<usize> {
        self.known
            .iter()
            .position(|(k, _)| k.clip == p.clip && k.time.to_bits() == p.time.to_bits())
    }

    /// How many of `poses` would have to be traced.
    pub fn missing(&self, poses: &[PoseRef]) -> usize {
        poses.iter().filter(|p| self.find(p).is_none()).count()
    }

    /// The features and reference AO of `poses`; `traced` is called after each pose traced.
    pub fn pose_set(
        &mut self,
        poses: &[PoseRef],
        encoding: Encoding,
        traced: &dyn Fn(),
    ) -> Result<PoseSet> {
        let mut set = PoseSet {
            poses: poses.to_vec(),
            features: Vec::with_capacity(poses.len()),
            visibility: Vec::with_capacity(poses.len()),
        };
        for p in poses {
            let locals = self.c.locals_at(self.c.clip_index(&p.clip)?, p.time);
            set.features.push(pose_features(self.c, &locals, encoding));
            let v = match self.find(p) {
                Some(k) => {
                    if std::mem::replace(&mut self.from_file[k], false) {
                        self.reused += 1;
                    }
                    self.known[k].1.clone()
                }
                None => {
                    let v = reference_visibility(self.c, &locals, self.samples, self.seed)?;
                    self.known.push((p.clone(), v.clone()));
                    self.from_file.push(false);
                    self.unsaved += 1;
                    self.computed += 1;
                    traced();
                    v
                }
            };
            set.visibility.push(v);
        }
        Ok(set)
    }

    /// Writes the file (atomically) if poses were traced since it was last written.
    pub fn save(&mut self) -> Result<()> {
        let Some(path) = self.path.as_deref().filter(|_| self.unsaved > 0) else {
            return Ok(());
        };
        let mut b = binfile::begin(CACHE_MAGIC, CACHE_VERSION);
        b.extend_from_slice(&self.print.to_le_bytes());
        binfile::put_u32(&mut b, self.samples);
        b.extend_from_slice(&self.seed.to_le_bytes());
        binfile::put_count(&mut b, self.known.len());
        for (p, v) in &self.known {
            binfile::put_str(&mut b, &p.clip);
            b.extend_from_slice(&p.time.to_le_bytes());
            binfile::put_f32s(&mut b, v);
        }
        let b = binfile::seal(b);
        crate::mesh::io::write_atomic(path, |w| w.write_all(&b))?;
        self.unsaved = 0;
        Ok(())
    }
}

fn read_cache(
    bytes: &[u8],
    print: u64,
    samples: u32,
    seed: u64,
    vertices: usize,
) -> Result<Vec<(PoseRef, Vec<f32>)>> {
    let mut r = binfile::open(bytes, CACHE_MAGIC, "aokit reference cache", CACHE_VERSION)?;
    if r.u64()? != print {
        return Err(Error::format("a reference cache of another character"));
    }
    let (s, sd) = (r.u32()?, r.u64()?);
    if s != samples || sd != seed {
        return Err(Error::format(format!(
            "a reference cache of {s} samples and seed {sd}, not {samples} and {seed}: use another file"
        )));
    }
    // Each pose: its clip name's length, its time and its list's length.
    let n = r.count_of(12, "cached poses")?;
    let mut out = Vec::with_capacity(n);
    for k in 0..n {
        let clip = r.string()?;
        let time = r.finite_f32("a cached pose's time")?;
        let v = r.f32s()?;
        if v.len() != vertices {
            return Err(Error::format(format!(
                "cached pose {k} has {} vertices but the character has {vertices}",
                v.len()
            )));
        }
        // The reference writes open rays / rays, which IEEE division keeps exactly in [0, 1]:
        // no slack. (NaN is refused by `f32s`, and by this test too.)
        if let Some(i) = v.iter().position(|x| !(0.0..=1.0).contains(x)) {
            return Err(Error::format(format!(
                "cached pose {k}: visibility {} at vertex {i} is not in [0, 1]",
                v[i]
            )));
        }
        out.push((PoseRef { clip, time }, v));
    }
    r.finish("the last cached pose")?;
    Ok(out)
}

/// A learned pose → per-vertex visibility model.
pub trait PoseModel: Send + Sync {
    /// The registered name (`linear`, `clustered`).
    fn name(&self) -> &'static str;
    /// Vertices it predicts (`evaluate_into` writes that many).
    fn vertices(&self) -> usize;
    /// Pose features it takes (the constant 1 included).
    fn features(&self) -> usize;
    /// Visibility per vertex for a pose's features, into `out` (no allocation).
    fn evaluate_into(&self, features: &[f32], out: &mut [f32]);
    /// Bytes of the model's coefficients.
    fn bytes(&self) -> usize;
    /// The model's parameters.
    fn params(&self) -> BTreeMap<String, String>;
    /// Serializes the model's coefficients (after the common header of a model file).
    fn write_body(&self, out: &mut Vec<u8>);
}

/// What a model's training may keep between calls on one training set (see
/// [`ModelEntry::train_reusing`]).
pub type TrainingScratch = Option<Box<dyn std::any::Any + Send>>;

/// A registered model kind.
pub struct ModelEntry {
    pub name: &'static str,
    pub help: &'static str,
    /// The pose features it uses unless told otherwise (its paper's).
    pub default_features: Encoding,
    pub params: &'static [crate::method::ParamSpec],
    pub train: fn(&PoseSet, &Params) -> Result<Box<dyn PoseModel>>,
    /// [`Self::train`], keeping what does not depend on the searched settings in the scratch
    /// for the next call on the same training set (the same model as `train` gives).
    pub train_reusing: fn(&PoseSet, &Params, &mut TrainingScratch) -> Result<Box<dyn PoseModel>>,
    /// The settings training searches by held-back error ([`select`]), in order, with the
    /// values tried.
    pub search: &'static [(&'static str, &'static [&'static str])],
    /// Whether a searched value suits a training set of so many poses.
    pub admits: fn(&str, &str, usize) -> bool,
    /// Whether the fit takes every feature as it is, so that more features than training
    /// poses leave it underdetermined (a model that first reduces its features to fewer
    /// directions than poses is never so).
    pub fits_every_feature: bool,
    pub read_body: fn(&mut ByteReader) -> Result<Box<dyn PoseModel>>,
}

/// Every model kind.
pub const MODELS: &[ModelEntry] = &[
    ModelEntry {
        name: "linear",
        help: "Kontkanen & Aila 2006: T = J⁺A, one dot product per vertex (ridge=1e-3)",
        default_features: Encoding::Matrix,
        params: linear::PARAMS,
        train: |s, p| Ok(Box::new(linear::LinearModel::train(s, p)?)),
        train_reusing: |s, p, _| Ok(Box::new(linear::LinearModel::train(s, p)?)),
        search: &[("ridge", &["1e-4", "1e-3", "1e-2", "1e-1"])],
        admits: |_, _, _| true,
        fits_every_feature: true,
        read_body: |r| Ok(Box::new(linear::LinearModel::read_body(r)?)),
    },
    ModelEntry {
        name: "clustered",
        help: "Kirk & Arikan 2007: vertex clusters with a few AO signals each, driven by a PCA of the pose and linear maps (one global, and per pose cluster a correction blended across clusters)",
        // Rotation matrices, not the paper's handles: on the characters the defaults were
        // chosen on, handles gave 0.0335 against 0.0236 (RobotExpressive) and 0.0204 against
        // 0.0181 (Fox) held-back RMSE, and the same on CesiumMan (BENCHMARKS).
        default_features: Encoding::Matrix,
        params: clustered::PARAMS,
        train: |s, p| Ok(Box::new(clustered::ClusteredModel::train(s, p)?)),
        train_reusing: |s, p, scratch| {
            Ok(Box::new(clustered::ClusteredModel::train_reusing(
                s, p, scratch,
            )?))
        },
        // The global map's ridge, then whether pose clusters' corrections help. `components`
        // is not searched: with the ridge shrinking faint directions, keeping every direction
        // did best on all three tuning characters.
        search: &[
            ("ridge", &["1e-4", "1e-3", "1e-2"]),
            ("clusters", &["1", "4", "16"]),
        ],
        // At least four poses per pose cluster, so that each has a PCA to fit.
        admits: |name, value, poses| {
            let n = value.parse::<usize>().unwrap_or(usize::MAX);
            match name {
                "clusters" => n * 4 <= poses.max(4),
                _ => true,
            }
        },
        fits_every_feature: false,
        read_body: |r| Ok(Box::new(clustered::ClusteredModel::read_body(r)?)),
    },
];

pub fn model_entry(name: &str) -> Result<&'static ModelEntry> {
    MODELS.iter().find(|m| m.name == name).ok_or_else(|| {
        let names: Vec<&str> = MODELS.iter().map(|m| m.name).collect();
        Error::parameter(format!(
            "unknown model '{name}' (known: {})",
            names.join(", ")
        ))
    })
}

/// A trained model with what it was trained on.
pub struct ModelFile {
    pub model: Box<dyn PoseModel>,
    pub encoding: Encoding,
    /// Fingerprint of the character's rest mesh.
    pub character: u64,
    pub vertices: usize,
    /// Training poses.
    pub poses: Vec<PoseRef>,
}

const MODEL_MAGIC: &[u8; 8] = b"AOKITPOS";
/// The model-file version this aokit reads and writes.
pub const MODEL_VERSION: u32 = 2;

impl std::fmt::Debug for ModelFile {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ModelFile")
            .field("model", &self.model.name())
            .field("encoding", &self.encoding)
            .field("vertices", &self.vertices)
            .field("poses", &self.poses.len())
            .finish()
    }
}

impl ModelFile {
    /// The file's bytes: magic, version (u32), model name, encoding, character fingerprint,
    /// vertex count, training poses, the model's body, and an FNV-1a checksum of all of it.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut b = binfile::begin(MODEL_MAGIC, MODEL_VERSION);
        binfile::put_str(&mut b, self.model.name());
        binfile::put_str(&mut b, self.encoding.name());
        b.extend_from_slice(&self.character.to_le_bytes());
        binfile::put_count(&mut b, self.vertices);
        binfile::put_count(&mut b, self.poses.len());
        for p in &self.poses {
            binfile::put_str(&mut b, &p.clip);
            b.extend_from_slice(&p.time.to_le_bytes());
        }
        self.model.write_body(&mut b);
        binfile::seal(b)
    }

    pub fn from_bytes(bytes: &[u8]) -> Result<ModelFile> {
        let mut r = binfile::open(bytes, MODEL_MAGIC, "aokit pose model", MODEL_VERSION)?;
        let name = r.string()?;
        let entry = model_entry(&name).map_err(|e| Error::format(e.message))?;
        let encoding = Encoding::parse(&r.string()?).map_err(|e| Error::format(e.message))?;
        let character = r.u64()?;
        let vertices = r.count()?;
        // Each pose: its clip name's length and its time.
        let count = r.count_of(8, "training poses")?;
        let mut poses = Vec::with_capacity(count);
        for _ in 0..count {
            let clip = r.string()?;
            let time = r.finite_f32("a training pose's time")?;
            poses.push(PoseRef { clip, time });
        }
        let model = (entry.read_body)(&mut r)?;
        r.finish("the model")?;
        if model.vertices() != vertices {
            return Err(Error::format(format!(
                "pose model: the file states {vertices} vertices but its {} model has {}",
                name,
                model.vertices()
            )));
        }
        Ok(ModelFile {
            model,
            encoding,
            character,
            vertices,
            poses,
        })
    }

    pub fn write(&self, path: &Path) -> Result<()> {
        let bytes = self.to_bytes();
        crate::mesh::io::write_atomic(path, |w| w.write_all(&bytes))
    }

    /// Reads a model file, checking that it was trained on `character` (when given).
    pub fn read(path: &Path, character: Option<&Character>) -> Result<ModelFile> {
        let bytes = binfile::read_regular(path)?;
        let m = ModelFile::from_bytes(&bytes).map_err(|e| e.with_path(path))?;
        if let Some(c) = character {
            m.check_character(c).map_err(|e| e.with_path(path))?;
        }
        Ok(m)
    }

    /// Checks that the model applies to `c`: the vertices it predicts, the features its
    /// encoding makes of `c`'s joints, and the rest mesh it was trained on.
    pub fn check_character(&self, c: &Character) -> Result<()> {
        // Another character is the common mistake; mismatched sizes under the right
        // fingerprint mean a forged or damaged file.
        if crate::occluder::fingerprint(&c.rest) != self.character {
            return Err(Error::format("trained on another character"));
        }
        let vertices = c.rest.vertex_count();
        if self.model.vertices() != vertices {
            return Err(Error::format(format!(
                "pose model: {} vertices but the character has {vertices}",
                self.model.vertices()
            )));
        }
        let features = pose_features(c, &c.rest_locals, self.encoding).len();
        if self.model.features() != features {
            return Err(Error::format(format!(
                "pose model: {} features but the character's {} features are {features}",
                self.model.features(),
                self.encoding.name()
            )));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use linear::LinearModel;

    fn linear(features: usize, vertices: usize) -> LinearModel {
        LinearModel {
            features,
            vertices,
            ridge: 1e-3,
            t: vec![0.25; features * vertices],
        }
    }

    fn file(model: LinearModel, vertices: usize) -> ModelFile {
        ModelFile {
            model: Box::new(model),
            encoding: Encoding::Matrix,
            character: 1,
            vertices,
            poses: vec![PoseRef {
                clip: "walk".into(),
                time: 0.5,
            }],
        }
    }

    /// The guard leaves poses among the training poses (and up to 1.5 spacings beyond them) to
    /// the model; far from all of them it gives the model's values at the four nearest
    /// training poses, inverse-distance weighted, instead of its extrapolation, and halfway
    /// through the blend half of each.
    #[test]
    fn the_guard_blends_towards_the_nearest_training_poses_far_from_them() {
        // Features (x, 1); training poses at x = 0, 0.1, …, 1 (spacing 0.1); AO = 0.3x + 0.2.
        let training: Vec<Vec<f32>> = (0..=10).map(|k| vec![k as f32 * 0.1, 1.0]).collect();
        let model = LinearModel {
            features: 2,
            vertices: 1,
            ridge: 0.0,
            t: vec![0.3, 0.2],
        };
        let guard = Guard::new(training.clone());
        let raw = |x: &[f32]| {
            let mut out = [0.0];
            model.evaluate_into(x, &mut out);
            out[0]
        };
        let guarded = |x: &[f32]| {
            let (mut out, mut scratch) = ([0.0], Vec::new());
            guard.evaluate_into(&model, x, &mut out, &mut scratch);
            out[0]
        };
        for x in [0.05f32, 0.55, 1.1, 1.14] {
            assert_eq!(guarded(&[x, 1.0]), raw(&[x, 1.0]), "{x}");
        }
        let mix = |x: f32| {
            let near = [10usize, 9, 8, 7];
            let w: Vec<f32> = near.iter().map(|&k| 1.0 / (x - 0.1 * k as f32)).collect();
            let total: f32 = w.iter().sum();
            near.iter()
                .zip(&w)
                .map(|(&k, w)| w / total * raw(&training[k]))
                .sum::<f32>()
        };
        // 5 spacings beyond the last training pose: wholly the nearest poses' values, within
        // the range the model reproduces there (0.41–0.5), not its extrapolation (0.65).
        let far = guarded(&[1.5, 1.0]);
        assert!((far - mix(1.5)).abs() < 1e-5, "{far} {}", mix(1.5));
        assert!(
            far <= raw(&[1.0, 1.0]) && far < raw(&[1.5, 1.0]) - 0.1,
            "{far}"
        );
        // 2.25 spacings: halfway through the blend.
        let half = guarded(&[1.225, 1.0]);
        let want = 0.5 * raw(&[1.225, 1.0]) + 0.5 * mix(1.225);
        assert!((half - want).abs() < 1e-4, "{half} {want}");
    }

    fn cesium_man() -> Character {
        let path =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/animated/CesiumMan.glb");
        Character::load(&path).unwrap()
    }

    /// The body of a model file (`what` first), without the checksum: for forging.
    fn unsealed(f: &ModelFile) -> Vec<u8> {
        let mut b = f.to_bytes();
        b.truncate(b.len() - 8);
        b
    }

    #[test]
    fn model_dimensions_must_agree_with_the_file_and_the_character() {
        // The file's vertex count and its model's disagree.
        let e = ModelFile::from_bytes(&file(linear(4, 50), 40).to_bytes())
            .unwrap_err()
            .message;
        assert!(
            e.contains("states 40 vertices but its linear model has 50"),
            "{e}"
        );
        // A model that agrees with itself but not with the character it is applied to: it
        // used to index past the caller's buffer (linear.rs) or read features it was not given.
        let c = cesium_man();
        let n = c.rest.vertex_count();
        let features = pose_features(&c, &c.rest_locals, Encoding::Matrix).len();
        // Forged with the character's own fingerprint: only the sizes give them away.
        let forged = |model: LinearModel, vertices: usize| {
            let mut f = file(model, vertices);
            f.character = crate::occluder::fingerprint(&c.rest);
            ModelFile::from_bytes(&f.to_bytes()).unwrap()
        };
        let m = forged(linear(features, n + 7), n + 7);
        let e = m.check_character(&c).unwrap_err().message;
        assert_eq!(
            e,
            format!("pose model: {} vertices but the character has {n}", n + 7)
        );
        let m = forged(linear(features + 2, n), n);
        let e = m.check_character(&c).unwrap_err().message;
        assert!(
            e.contains(&format!(
                "{} features but the character's matrix features are {features}",
                features + 2
            )),
            "{e}"
        );
        let m = ModelFile::from_bytes(&file(linear(features, n), n).to_bytes()).unwrap();
        let e = m.check_character(&c).unwrap_err().message;
        assert!(e.contains("another character"), "{e}");
    }

    #[test]
    fn forged_linear_models_are_refused() {
        let good = file(linear(3, 5), 5);
        let body_at = unsealed(&good).len() - (4 + 4 + (4 + 4) + (4 + 15 * 4));
        let forged = |edit: &dyn Fn(&mut Vec<u8>)| {
            let mut b = unsealed(&good);
            edit(&mut b);
            ModelFile::from_bytes(&binfile::seal(b))
                .unwrap_err()
                .message
        };
        // More features than coefficients.
        let e = forged(&|b| b[body_at..body_at + 4].copy_from_slice(&4u32.to_le_bytes()));
        assert!(
            e.contains("15 coefficients for 4 features × 5 vertices"),
            "{e}"
        );
        // Dimensions whose product overflows cannot match any list.
        let e = forged(&|b| {
            b[body_at..body_at + 4].copy_from_slice(&u32::MAX.to_le_bytes());
            b[body_at + 4..body_at + 8].copy_from_slice(&u32::MAX.to_le_bytes());
        });
        assert!(e.contains("wrong shape"), "{e}");
        let e = forged(&|b| b[body_at..body_at + 4].copy_from_slice(&0u32.to_le_bytes()));
        assert!(e.contains("0 features"), "{e}");
        // A ridge outside [0, 1).
        let e = forged(&|b| b[body_at + 12..body_at + 16].copy_from_slice(&(-1f32).to_le_bytes()));
        assert!(e.contains("ridge"), "{e}");
        // A training-pose count the bytes cannot back (the count follows the vertex count).
        let at = 8 + 4 + (4 + 6) + (4 + 6) + 8 + 4;
        let e = forged(&|b| b[at..at + 4].copy_from_slice(&u32::MAX.to_le_bytes()));
        assert!(e.contains("4294967295 training poses"), "{e}");
        // A pose time that is not finite.
        let e = forged(&|b| b[at + 4 + 8..at + 4 + 12].copy_from_slice(&f32::NAN.to_le_bytes()));
        assert!(e.contains("time is not finite"), "{e}");
    }

    fn cache(poses: &[(&str, f32, Vec<f32>)], count: Option<u32>) -> Vec<u8> {
        let mut b = binfile::begin(CACHE_MAGIC, CACHE_VERSION);
        b.extend_from_slice(&7u64.to_le_bytes());
        binfile::put_u32(&mut b, 16);
        b.extend_from_slice(&3u64.to_le_bytes());
        binfile::put_u32(&mut b, count.unwrap_or(poses.len() as u32));
        for (clip, time, v) in poses {
            binfile::put_str(&mut b, clip);
            b.extend_from_slice(&time.to_le_bytes());
            binfile::put_f32s(&mut b, v);
        }
        binfile::seal(b)
    }

    #[test]
    fn forged_reference_caches_are_refused() {
        let read = |b: &[u8]| read_cache(b, 7, 16, 3, 3);
        let good = cache(&[("walk", 0.0, vec![0.0, 0.5, 1.0])], None);
        assert_eq!(read(&good).unwrap().len(), 1);
        for bad in [3e38f32, -5.0, 1.0000001] {
            let b = cache(&[("walk", 0.0, vec![0.0, bad, 1.0])], None);
            let e = read(&b).unwrap_err().message;
            assert!(
                e.contains(&format!("visibility {bad} at vertex 1 is not in [0, 1]")),
                "{e}"
            );
        }
        let e = read(&cache(&[("walk", 0.0, vec![0.5; 4])], None))
            .unwrap_err()
            .message;
        assert!(e.contains("4 vertices but the character has 3"), "{e}");
        let e = read(&cache(&[("walk", f32::INFINITY, vec![0.5; 3])], None))
            .unwrap_err()
            .message;
        assert!(e.contains("time is not finite"), "{e}");
        let e = read(&cache(&[("walk", 0.0, vec![0.5; 3])], Some(u32::MAX)))
            .unwrap_err()
            .message;
        assert!(e.contains("4294967295 cached poses"), "{e}");
        // Fewer poses stated than stored: the rest used to be ignored.
        let b = cache(
            &[("walk", 0.0, vec![0.5; 3]), ("walk", 1.0, vec![0.5; 3])],
            Some(1),
        );
        let e = read(&b).unwrap_err().message;
        assert!(
            e.contains("unexpected bytes after the last cached pose"),
            "{e}"
        );
    }
}
