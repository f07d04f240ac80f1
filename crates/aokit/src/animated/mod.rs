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
pub mod skin;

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
    out.features = set
        .poses
        .iter()
        .map(|p| {
            Ok(pose_features(
                c,
                &c.locals_at(c.clip_index(&p.clip)?, p.time),
                encoding,
            ))
        })
        .collect::<Result<_>>()?;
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
    let mut m = registry::create(
        "reference",
        &Params::new().with("samples", samples).with("seed", seed),
    )?;
    m.prepare(&scene)?;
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
    let mut set = PoseSet {
        poses: poses.to_vec(),
        features: Vec::new(),
        visibility: Vec::new(),
    };
    for p in poses {
        let locals = c.locals_at(c.clip_index(&p.clip)?, p.time);
        set.features.push(pose_features(c, &locals, encoding));
        set.visibility
            .push(reference_visibility(c, &locals, samples, seed)?);
    }
    Ok(set)
}

const CACHE_MAGIC: &[u8; 8] = b"AOKITREF";
/// The reference-cache version this aokit reads and writes.
pub const CACHE_VERSION: u32 = 1;

/// [`pose_set`] through a cache file: poses already in `cache` (same character, samples and
/// seed) are read from it, the others computed, and the file rewritten with all of them. The
/// cache: magic `AOKITREF`, version, the character's fingerprint, samples, seed, then per pose
/// its clip, time and visibility, and an FNV-1a checksum.
pub fn cached_pose_set(
    c: &Character,
    poses: &[PoseRef],
    encoding: Encoding,
    samples: u32,
    seed: u64,
    cache: Option<&Path>,
) -> Result<PoseSet> {
    let Some(path) = cache else {
        return pose_set(c, poses, encoding, samples, seed);
    };
    let print = crate::occluder::fingerprint(&c.rest);
    let mut known: Vec<(PoseRef, Vec<f32>)> = Vec::new();
    if path.exists() {
        let bytes = std::fs::read(path).map_err(|e| Error::io(path, &e))?;
        known = read_cache(&bytes, print, samples, seed, c.rest.vertex_count())
            .map_err(|e| e.with_path(path))?;
    }
    let mut set = PoseSet {
        poses: poses.to_vec(),
        features: Vec::new(),
        visibility: Vec::new(),
    };
    let mut added = false;
    for p in poses {
        let locals = c.locals_at(c.clip_index(&p.clip)?, p.time);
        set.features.push(pose_features(c, &locals, encoding));
        let hit = known
            .iter()
            .find(|(k, _)| k.clip == p.clip && k.time.to_bits() == p.time.to_bits());
        let v = match hit {
            Some((_, v)) => v.clone(),
            None => {
                let v = reference_visibility(c, &locals, samples, seed)?;
                known.push((p.clone(), v.clone()));
                added = true;
                v
            }
        };
        set.visibility.push(v);
    }
    if added {
        let mut b = Vec::new();
        b.extend_from_slice(CACHE_MAGIC);
        put_u32(&mut b, CACHE_VERSION);
        b.extend_from_slice(&print.to_le_bytes());
        put_u32(&mut b, samples);
        b.extend_from_slice(&seed.to_le_bytes());
        put_u32(&mut b, known.len() as u32);
        for (p, v) in &known {
            put_str(&mut b, &p.clip);
            b.extend_from_slice(&p.time.to_le_bytes());
            put_f32s(&mut b, v);
        }
        let sum = crate::occluder::fnv1a(&b);
        b.extend_from_slice(&sum.to_le_bytes());
        crate::mesh::io::write_atomic(path, |w| w.write_all(&b))?;
    }
    Ok(set)
}

fn read_cache(
    bytes: &[u8],
    print: u64,
    samples: u32,
    seed: u64,
    vertices: usize,
) -> Result<Vec<(PoseRef, Vec<f32>)>> {
    if bytes.len() < 8 || &bytes[..8] != CACHE_MAGIC {
        return Err(Error::format(
            "not an aokit reference cache (no AOKITREF magic)",
        ));
    }
    let mut r = ByteReader {
        bytes,
        at: 8,
        end: bytes.len(),
    };
    let version = r.u32()?;
    if version != CACHE_VERSION {
        return Err(Error::format(format!(
            "aokit reference cache version {version}; this aokit reads version {CACHE_VERSION}"
        )));
    }
    if bytes.len() < 20 {
        return Err(Error::format("file ends early (truncated)"));
    }
    r.end = bytes.len() - 8;
    let sum = u64::from_le_bytes(bytes[r.end..].try_into().expect("8 bytes"));
    if crate::occluder::fnv1a(&bytes[..r.end]) != sum {
        return Err(Error::format(
            "checksum mismatch (the file is truncated or damaged)",
        ));
    }
    if r.u64()? != print {
        return Err(Error::format("a reference cache of another character"));
    }
    let (s, sd) = (r.u32()?, r.u64()?);
    if s != samples || sd != seed {
        return Err(Error::format(format!(
            "a reference cache of {s} samples and seed {sd}, not {samples} and {seed}: use another file"
        )));
    }
    let n = r.count()?;
    let mut out = Vec::new();
    for _ in 0..n.min(1 << 20) {
        let clip = r.string()?;
        let time = r.f32()?;
        let v = r.f32s()?;
        if v.len() != vertices {
            return Err(Error::format("a cached pose of the wrong size"));
        }
        out.push((PoseRef { clip, time }, v));
    }
    Ok(out)
}

/// A learned pose → per-vertex visibility model.
pub trait PoseModel: Send + Sync {
    /// The registered name (`linear`, `clustered`).
    fn name(&self) -> &'static str;
    /// Visibility per vertex for a pose's features, into `out` (no allocation).
    fn evaluate_into(&self, features: &[f32], out: &mut [f32]);
    /// Bytes of the model's coefficients.
    fn bytes(&self) -> usize;
    /// The model's parameters.
    fn params(&self) -> BTreeMap<String, String>;
    /// Serializes the model's coefficients (after the common header of a model file).
    fn write_body(&self, out: &mut Vec<u8>);
}

/// A registered model kind.
pub struct ModelEntry {
    pub name: &'static str,
    pub help: &'static str,
    /// The pose features it uses unless told otherwise (its paper's).
    pub default_features: Encoding,
    pub params: &'static [crate::method::ParamSpec],
    pub train: fn(&PoseSet, &Params) -> Result<Box<dyn PoseModel>>,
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
        read_body: |r| Ok(Box::new(linear::LinearModel::read_body(r)?)),
    },
    ModelEntry {
        name: "clustered",
        help: "Kirk & Arikan 2007: pose clusters with PCA and per-cluster linear maps, vertex clusters, blended across clusters",
        default_features: Encoding::Handles,
        params: clustered::PARAMS,
        train: |s, p| Ok(Box::new(clustered::ClusteredModel::train(s, p)?)),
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
pub const MODEL_VERSION: u32 = 1;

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
        let mut b = Vec::new();
        b.extend_from_slice(MODEL_MAGIC);
        put_u32(&mut b, MODEL_VERSION);
        put_str(&mut b, self.model.name());
        put_str(&mut b, self.encoding.name());
        b.extend_from_slice(&self.character.to_le_bytes());
        put_u32(&mut b, self.vertices as u32);
        put_u32(&mut b, self.poses.len() as u32);
        for p in &self.poses {
            put_str(&mut b, &p.clip);
            b.extend_from_slice(&p.time.to_le_bytes());
        }
        self.model.write_body(&mut b);
        let sum = crate::occluder::fnv1a(&b);
        b.extend_from_slice(&sum.to_le_bytes());
        b
    }

    pub fn from_bytes(bytes: &[u8]) -> Result<ModelFile> {
        if bytes.len() < 8 || &bytes[..8] != MODEL_MAGIC {
            return Err(Error::format("not an aokit pose model (no AOKITPOS magic)"));
        }
        let mut r = ByteReader {
            bytes,
            at: 8,
            end: bytes.len(),
        };
        let version = r.u32()?;
        if version != MODEL_VERSION {
            return Err(Error::format(format!(
                "aokit pose model version {version}; this aokit reads version {MODEL_VERSION}"
            )));
        }
        if bytes.len() < 20 {
            return Err(Error::format("file ends early (truncated)"));
        }
        r.end = bytes.len() - 8;
        let sum = u64::from_le_bytes(bytes[r.end..].try_into().expect("8 bytes"));
        if crate::occluder::fnv1a(&bytes[..r.end]) != sum {
            return Err(Error::format(
                "checksum mismatch (the file is truncated or damaged)",
            ));
        }
        let name = r.string()?;
        let entry = model_entry(&name).map_err(|e| Error::format(e.message))?;
        let encoding = Encoding::parse(&r.string()?).map_err(|e| Error::format(e.message))?;
        let character = r.u64()?;
        let vertices = r.u32()? as usize;
        let count = r.u32()? as usize;
        let mut poses = Vec::new();
        for _ in 0..count.min(1 << 20) {
            let clip = r.string()?;
            let time = r.f32()?;
            poses.push(PoseRef { clip, time });
        }
        let model = (entry.read_body)(&mut r)?;
        if r.at != r.end {
            return Err(Error::format("unexpected bytes after the model"));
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
        let bytes = std::fs::read(path).map_err(|e| Error::io(path, &e))?;
        let m = ModelFile::from_bytes(&bytes).map_err(|e| e.with_path(path))?;
        if let Some(c) = character {
            if crate::occluder::fingerprint(&c.rest) != m.character
                || c.rest.vertex_count() != m.vertices
            {
                return Err(Error::format("trained on another character").with_path(path));
            }
        }
        Ok(m)
    }
}

fn put_u32(b: &mut Vec<u8>, v: u32) {
    b.extend_from_slice(&v.to_le_bytes());
}

/// Appends a length-prefixed UTF-8 string.
pub fn put_str(b: &mut Vec<u8>, s: &str) {
    put_u32(b, s.len() as u32);
    b.extend_from_slice(s.as_bytes());
}

/// Appends a length-prefixed list of f32.
pub fn put_f32s(b: &mut Vec<u8>, v: &[f32]) {
    put_u32(b, v.len() as u32);
    for x in v {
        b.extend_from_slice(&x.to_le_bytes());
    }
}

/// Appends a length-prefixed run of bytes.
pub fn put_bytes(b: &mut Vec<u8>, v: &[u8]) {
    put_u32(b, v.len() as u32);
    b.extend_from_slice(v);
}

/// Appends a list of f32 as 16-bit fixed point over its range (count, min, max, values).
pub fn put_q16(b: &mut Vec<u8>, v: &[f32]) {
    let (lo, hi) = v
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, z), &x| {
            (a.min(x), z.max(x))
        });
    let (lo, hi) = if lo.is_finite() { (lo, hi) } else { (0.0, 0.0) };
    put_u32(b, v.len() as u32);
    b.extend_from_slice(&lo.to_le_bytes());
    b.extend_from_slice(&hi.to_le_bytes());
    for &x in v {
        let q = if hi > lo {
            ((x - lo) / (hi - lo) * 65535.0).round()
        } else {
            0.0
        };
        b.extend_from_slice(&(q as u16).to_le_bytes());
    }
}

/// Appends a u32.
pub fn put_count(b: &mut Vec<u8>, v: usize) {
    put_u32(b, v as u32);
}

/// Reads what the writers above wrote, refusing to run past the end.
pub struct ByteReader<'a> {
    bytes: &'a [u8],
    at: usize,
    end: usize,
}

impl<'a> ByteReader<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8]> {
        if self.end - self.at < n {
            return Err(Error::format("file ends early (truncated)"));
        }
        let s = &self.bytes[self.at..self.at + n];
        self.at += n;
        Ok(s)
    }
    pub fn u32(&mut self) -> Result<u32> {
        Ok(u32::from_le_bytes(self.take(4)?.try_into().expect("4")))
    }
    pub fn count(&mut self) -> Result<usize> {
        Ok(self.u32()? as usize)
    }
    fn u64(&mut self) -> Result<u64> {
        Ok(u64::from_le_bytes(self.take(8)?.try_into().expect("8")))
    }
    fn f32(&mut self) -> Result<f32> {
        Ok(f32::from_le_bytes(self.take(4)?.try_into().expect("4")))
    }
    pub fn string(&mut self) -> Result<String> {
        let n = self.count()?;
        String::from_utf8(self.take(n)?.to_vec()).map_err(|_| Error::format("bad string"))
    }
    /// A length-prefixed run of bytes.
    pub fn byte_run(&mut self) -> Result<&'a [u8]> {
        let n = self.count()?;
        self.take(n)
    }
    /// A list written by [`put_q16`].
    pub fn q16s(&mut self) -> Result<Vec<f32>> {
        let n = self.count()?;
        let (lo, hi) = (self.f32()?, self.f32()?);
        if !lo.is_finite() || !hi.is_finite() {
            return Err(Error::format("a model range is not finite"));
        }
        let raw = self.take(
            n.checked_mul(2)
                .ok_or_else(|| Error::format("bad length"))?,
        )?;
        Ok(raw
            .chunks_exact(2)
            .map(|c| lo + u16::from_le_bytes([c[0], c[1]]) as f32 / 65535.0 * (hi - lo))
            .collect())
    }
    /// A length-prefixed list of f32, all finite.
    pub fn f32s(&mut self) -> Result<Vec<f32>> {
        let n = self.count()?;
        let raw = self.take(
            n.checked_mul(4)
                .ok_or_else(|| Error::format("bad length"))?,
        )?;
        let v: Vec<f32> = raw
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        if v.iter().any(|x| !x.is_finite()) {
            return Err(Error::format("a model coefficient is not finite"));
        }
        Ok(v)
    }
}
