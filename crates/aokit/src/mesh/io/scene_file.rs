//! aokit scene files: several meshes with rigid transforms that change over time, written by
//! hand as JSON (`.json`).
//!
//! ```json
//! {
//!   "aokit_scene": 1,
//!   "duration": 4.0,
//!   "objects": [
//!     { "name": "ground", "shape": "plane", "size": 3.0 },
//!     { "name": "bunny", "mesh": "../stanford-bunny.obj", "scale": 6.0,
//!       "translation": [0.0, -0.2, 0.0] },
//!     { "name": "crate", "shape": "box", "size": [0.4, 0.4, 0.4],
//!       "keys": [ { "time": 0.0, "translation": [1.0, 0.2, 0.0] },
//!                 { "time": 2.0, "translation": [0.45, 0.2, 0.0], "rotation_deg": [0, 30, 0] },
//!                 { "time": 4.0, "translation": [1.0, 0.2, 0.0] } ] }
//!   ]
//! }
//! ```
//!
//! Each object is a mesh file (`mesh`, OBJ/PLY/glTF, relative to the scene file) or a built-in
//! shape (`shape`: `plane` of side `size` in the y = 0 plane, facing +y; `box` of extents `size`
//! standing on y = 0; `sphere` of `radius`). `"up": "z"` (x, y or z, optionally signed; +y when
//! absent) turns the built-in shapes to stand on the plane across that axis instead, and is the
//! up direction cameras frame the scene with; mesh files are placed as they are. Its transform: `scale` (a number or `[x, y, z]`),
//! then `rotation` (a unit quaternion `[x, y, z, w]`, as glTF) or `rotation_deg` (Euler angles
//! in degrees, applied X then Y then Z), then `translation`. `keys` animate it: each key has a
//! `time` (seconds, increasing) and any of the transform fields, the rest taken from the
//! object's own; between keys translation and scale interpolate linearly and rotation
//! spherically; before the first key and after the last the transform holds. `"receiver": false`
//! makes an object an occluder only: it occludes, but vertex and texture bakes write visibility
//! 1 for it and comparisons leave it out. `"occluder": false`
//! makes an object a receiver only for inter-object AO (the proximity grid, AO fields and the
//! reference's `occluders=others`): it is shadowed by the others but casts nothing on them, which
//! is how a ground plane is treated in the papers (a field or grid around a plane is as large as
//! the plane and far too coarse at the objects standing on it). `precomputed` (a file name or a
//! list, relative to the scene file) names files written by `aokit precompute fields|grid` for the
//! object's mesh; the method uses one whose build parameters match its own and precomputes
//! otherwise. `duration` (default
//! the last key's time) is the animation's length.
//!
//! Limits, so that a hostile file is refused with a one-line error naming the object: mesh and
//! precomputed paths must be regular files (not `/dev/zero`, a FIFO or a folder); at most
//! [`MAX_OBJECTS`] objects; shape sizes as [`shapes::check_size`] allows; scales finite and
//! positive, rotations unit quaternions, and every pose must keep the object's bounds within
//! ±[`MAX_COORDINATE`] and its size at least [`shapes::MIN_SIZE`]. Between keys rotation can
//! swing a corner further than at any key, so an animated object must also fit in the ball
//! `|translation| + scale · (its radius about its own origin)` for the largest of each over
//! its keys.

use super::ReferenceRoot;
use crate::error::{Error, Result};
use crate::mesh::{check_placed, shapes, Mesh, MeshStats, MAX_COORDINATE};
use crate::scene::{Instance, Scene};
use glam::{Affine3A, EulerRot, Quat, Vec3};
use serde_json::Value;
use std::path::Path;

/// The version this aokit reads and writes.
pub const VERSION: u64 = 1;

/// The most objects a scene file holds: each can be a built-in shape of about a thousand
/// vertices made from twenty bytes of text, so the count is what bounds memory.
pub const MAX_OBJECTS: usize = 4096;

/// A rigid transform: scale, then rotation, then translation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub translation: Vec3,
    pub rotation: Quat,
    pub scale: Vec3,
}

impl Pose {
    pub fn affine(&self) -> Affine3A {
        Affine3A::from_scale_rotation_translation(self.scale, self.rotation, self.translation)
    }

    fn lerp(&self, other: &Pose, t: f32) -> Pose {
        let t = t.clamp(0.0, 1.0);
        Pose {
            translation: self.translation.lerp(other.translation, t),
            rotation: self.rotation.slerp(other.rotation, t),
            scale: self.scale.lerp(other.scale, t),
        }
    }
}

/// One object of a scene file.
#[derive(Debug, Clone)]
pub struct SceneObject {
    pub name: String,
    pub mesh: Mesh,
    pub pose: Pose,
    /// Keyframes `(time, pose)`, times strictly increasing.
    pub keys: Vec<(f32, Pose)>,
    /// Casts occlusion on other objects (`"occluder": false` makes it a receiver only).
    pub occluder: bool,
    /// Its own AO is wanted (`"receiver": false` makes it an occluder only).
    pub receiver: bool,
    /// Precomputed occluder files for its mesh, resolved against the scene file's folder.
    pub precomputed: Vec<std::path::PathBuf>,
}

impl SceneObject {
    /// The pose at time `t`.
    pub fn pose_at(&self, t: f32) -> Pose {
        match self.keys.as_slice() {
            [] => self.pose,
            [(_, only)] => *only,
            keys => {
                if t <= keys[0].0 {
                    return keys[0].1;
                }
                for w in keys.windows(2) {
                    let ((t0, p0), (t1, p1)) = (w[0], w[1]);
                    if t <= t1 {
                        // In f64: with times near ±f32::MAX, `t1 − t0` would overflow to
                        // infinity and the fraction become NaN.
                        let s = (t as f64 - t0 as f64) / (t1 as f64 - t0 as f64);
                        return p0.lerp(&p1, s as f32);
                    }
                }
                keys[keys.len() - 1].1
            }
        }
    }
}

/// A loaded scene file.
#[derive(Debug, Clone)]
pub struct SceneFile {
    pub objects: Vec<SceneObject>,
    pub duration: f32,
    pub stats: MeshStats,
    /// The file's `"up"` axis (+Y when it says none).
    pub up: Vec3,
}

impl SceneFile {
    /// The scene at time `t` (seconds).
    pub fn at(&self, t: f32) -> Scene {
        Scene::new(
            self.objects
                .iter()
                .map(|o| Instance {
                    name: o.name.clone(),
                    mesh: std::sync::Arc::new(o.mesh.clone()),
                    transform: o.pose_at(t).affine(),
                    occluder: o.occluder,
                    receiver: o.receiver,
                    precomputed: o.precomputed.clone(),
                })
                .collect(),
            self.stats.clone(),
            Some(self.up),
        )
    }

    /// `frames` times evenly spread over the animation, both ends included (one frame: 0).
    pub fn frame_times(&self, frames: u32) -> Vec<f32> {
        match frames {
            0 => Vec::new(),
            1 => vec![0.0],
            n => (0..n)
                .map(|i| self.duration * i as f32 / (n - 1) as f32)
                .collect(),
        }
    }
}

fn err(what: impl Into<String>) -> Error {
    Error::format(what.into())
}

/// Refuses a key of the JSON object `v` that `known` does not list: a misspelt key
/// (`"translaton"`) would otherwise be ignored and the object left where it was, with exit 0.
fn known_keys(v: &Value, known: &[&str], what: &str) -> Result<()> {
    let Some(map) = v.as_object() else {
        return Err(err(format!("{what} must be a JSON object")));
    };
    match map.keys().find(|k| !known.contains(&k.as_str())) {
        Some(k) => Err(err(format!(
            "{what}: unknown key \"{k}\" (known: {})",
            known.join(", ")
        ))),
        None => Ok(()),
    }
}

/// The keys of a pose: an object's own or one of its animation keys.
const POSE_KEYS: [&str; 4] = ["translation", "rotation", "rotation_deg", "scale"];

fn number(v: &Value, what: &str) -> Result<f32> {
    let x = v
        .as_f64()
        .ok_or_else(|| err(format!("{what}: expected a number, got {v}")))? as f32;
    if !x.is_finite() {
        return Err(err(format!("{what}: not a finite number")));
    }
    Ok(x)
}

fn vec3(v: &Value, what: &str) -> Result<Vec3> {
    match v.as_array().map(|a| a.as_slice()) {
        Some([x, y, z]) => Ok(Vec3::new(
            number(x, what)?,
            number(y, what)?,
            number(z, what)?,
        )),
        _ => Err(err(format!("{what}: expected [x, y, z]"))),
    }
}

/// The transform fields of `v`, defaulting to `base`.
fn pose(v: &Value, base: Pose, what: &str) -> Result<Pose> {
    let mut p = base;
    if let Some(t) = v.get("translation") {
        p.translation = vec3(t, &format!("{what}: translation"))?;
    }
    match (v.get("rotation"), v.get("rotation_deg")) {
        (Some(_), Some(_)) => {
            return Err(err(format!(
                "{what}: give rotation or rotation_deg, not both"
            )))
        }
        (Some(q), None) => {
            let a = q
                .as_array()
                .filter(|a| a.len() == 4)
                .ok_or_else(|| err(format!("{what}: rotation must be [x, y, z, w]")))?;
            let c: Vec<f32> = a
                .iter()
                .map(|x| number(x, &format!("{what}: rotation")))
                .collect::<Result<_>>()?;
            let q = Quat::from_xyzw(c[0], c[1], c[2], c[3]);
            if (q.length() - 1.0).abs() > 1e-3 {
                return Err(err(format!(
                    "{what}: rotation is not a unit quaternion (length {})",
                    q.length()
                )));
            }
            p.rotation = q.normalize();
        }
        (None, Some(e)) => {
            let d = vec3(e, &format!("{what}: rotation_deg"))?;
            // Extrinsic X, then Y, then Z: R = Rz · Ry · Rx.
            p.rotation = Quat::from_euler(
                EulerRot::ZYX,
                d.z.to_radians(),
                d.y.to_radians(),
                d.x.to_radians(),
            );
        }
        (None, None) => {}
    }
    if let Some(s) = v.get("scale") {
        p.scale = match s.as_f64() {
            Some(_) => Vec3::splat(number(s, &format!("{what}: scale"))?),
            None => vec3(s, &format!("{what}: scale"))?,
        };
        if p.scale.min_element() <= 0.0 {
            return Err(err(format!("{what}: scale must be positive")));
        }
    }
    Ok(p)
}

fn shape(o: &Value, kind: &str, what: &str) -> Result<Mesh> {
    let mesh = match kind {
        "plane" => {
            let size = o
                .get("size")
                .map_or(Ok(2.0), |s| number(s, &format!("{what}: size")))?;
            shapes::try_plane_grid(Vec3::ZERO, size * 0.5, 16)
        }
        "box" => {
            let size = match o.get("size") {
                None => Vec3::ONE,
                Some(s) if s.is_number() => Vec3::splat(number(s, &format!("{what}: size"))?),
                Some(s) => vec3(s, &format!("{what}: size"))?,
            };
            let half = Vec3::new(size.x * 0.5, 0.0, size.z * 0.5);
            shapes::try_box_mesh(-half, half + Vec3::new(0.0, size.y, 0.0), false)
        }
        "sphere" => {
            let r = o
                .get("radius")
                .map_or(Ok(0.5), |s| number(s, &format!("{what}: radius")))?;
            shapes::try_uv_sphere(Vec3::ZERO, r, 24, 48)
        }
        other => {
            return Err(err(format!(
                "{what}: unknown shape '{other}' (plane, box, sphere)"
            )))
        }
    };
    mesh.map_err(|e| err(format!("{what}: {}", e.message)))
}

/// Refuses a path that is not a regular file (`field` names it in the message): a device such
/// as `/dev/zero` would be read until memory runs out, a FIFO would hang. A missing file is
/// left to the reader, whose message says so.
fn regular_file(path: &Path, what: &str, field: &str) -> Result<()> {
    match std::fs::metadata(path) {
        Ok(m) if !m.is_file() => Err(err(format!(
            "{what}: {field} '{}' is not a regular file",
            path.display()
        ))),
        _ => Ok(()),
    }
}

/// Checks that `mesh` under `pose` stays within the coordinate limit and keeps a size
/// (`when` says which pose, for the message). The corners of its bounds bound every vertex.
fn check_placement(mesh: &Mesh, pose: &Pose, what: &str, when: &str) -> Result<()> {
    let (lo, hi) = mesh.bounds();
    check_placed(mesh, &pose.affine()).map_err(|e| {
        err(format!(
            "{what}{when}: its bounds reach beyond ±{MAX_COORDINATE:e} scene units ({})",
            e.message
        ))
    })?;
    let size = ((hi - lo) * pose.scale).max_element();
    if size.is_nan() || size < shapes::MIN_SIZE {
        return Err(err(format!(
            "{what}{when}: scaled to size {size:?}, below the smallest size {:e}",
            shapes::MIN_SIZE
        )));
    }
    Ok(())
}

/// Checks the poses between `keys`: the object stays in the ball of the largest translation
/// plus the largest scale times its radius about its own origin, whatever the rotation.
fn check_between_keys(mesh: &Mesh, keys: &[(f32, Pose)], what: &str) -> Result<()> {
    let (lo, hi) = mesh.bounds();
    let radius = lo.abs().max(hi.abs()).length() as f64;
    let (mut t, mut s) = (0.0f64, 0.0f64);
    for (_, p) in keys {
        t = t.max(p.translation.as_dvec3().length());
        s = s.max(p.scale.max_element() as f64);
    }
    let reach = t + s * radius;
    if reach > MAX_COORDINATE as f64 {
        return Err(err(format!(
            "{what}: between keys it can reach {reach:e} scene units from the origin, beyond ±{MAX_COORDINATE:e}"
        )));
    }
    Ok(())
}

/// An up axis by name: `x`, `y`, `z`, optionally signed (`+z`, `-y`).
pub fn parse_up(s: &str) -> Result<Vec3> {
    let (sign, axis) = match s.as_bytes().first() {
        Some(b'-') => (-1.0, &s[1..]),
        Some(b'+') => (1.0, &s[1..]),
        _ => (1.0, s),
    };
    let v = match axis {
        "x" | "X" => Vec3::X,
        "y" | "Y" => Vec3::Y,
        "z" | "Z" => Vec3::Z,
        _ => {
            return Err(Error::parameter(format!(
                "'{s}' is not an axis (x, y or z, optionally signed: -z)"
            )))
        }
    };
    Ok(v * sign)
}

/// Parses a scene file's text; mesh paths resolve against `base`, inside the default
/// [`ReferenceRoot`].
pub fn parse(text: &str, base: &Path) -> Result<SceneFile> {
    parse_within(text, base, &ReferenceRoot::default())
}

/// [`parse`] with the meshes' own references (a glTF's buffers) inside `root`. The scene
/// file's paths themselves are the user's, as a batch manifest's are, and taken as written.
pub fn parse_within(text: &str, base: &Path, root: &ReferenceRoot) -> Result<SceneFile> {
    let v: Value = serde_json::from_str(text).map_err(|e| err(format!("not valid JSON: {e}")))?;
    if !v.is_object() {
        return Err(err("not an aokit scene (no \"aokit_scene\": 1)"));
    }
    let version = v
        .get("aokit_scene")
        .and_then(Value::as_u64)
        .ok_or_else(|| err("not an aokit scene (no \"aokit_scene\": 1)"))?;
    if version != VERSION {
        return Err(err(format!(
            "aokit scene version {version}; this aokit reads version {VERSION}"
        )));
    }
    let list = v
        .get("objects")
        .and_then(Value::as_array)
        .filter(|a| !a.is_empty())
        .ok_or_else(|| err("\"objects\" must be a non-empty list"))?;
    if list.len() > MAX_OBJECTS {
        return Err(err(format!(
            "{} objects; a scene holds at most {MAX_OBJECTS}",
            list.len()
        )));
    }
    known_keys(
        &v,
        &["aokit_scene", "objects", "up", "duration"],
        "the scene",
    )?;
    let up = match v.get("up") {
        None => Vec3::Y,
        Some(Value::String(u)) => parse_up(u).map_err(|e| err(format!("\"up\": {e}")))?,
        Some(other) => {
            return Err(err(format!(
                "\"up\" must be an axis name such as \"z\" or \"-y\", not {other}"
            )))
        }
    };
    // Built-in shapes stand on the plane through the origin across `up`.
    let upright = Quat::from_rotation_arc(Vec3::Y, up);
    let identity = Pose {
        translation: Vec3::ZERO,
        rotation: Quat::IDENTITY,
        scale: Vec3::ONE,
    };
    let mut objects = Vec::with_capacity(list.len());
    let mut stats = MeshStats::default();
    let mut last_key = 0.0f32;
    for (k, o) in list.iter().enumerate() {
        let name = o
            .get("name")
            .and_then(Value::as_str)
            .map_or_else(|| format!("object{k}"), str::to_string);
        let what = format!("object '{name}'");
        let shape_keys: &[&str] = match o.get("shape").and_then(Value::as_str) {
            Some("plane") | Some("box") => &["size"],
            Some("sphere") => &["radius"],
            _ => &[],
        };
        let object_keys = [
            "name",
            "mesh",
            "shape",
            "keys",
            "occluder",
            "receiver",
            "precomputed",
        ];
        let known: Vec<&str> = object_keys
            .iter()
            .chain(&POSE_KEYS)
            .chain(shape_keys)
            .copied()
            .collect();
        known_keys(o, &known, &what)?;
        let mesh = match (
            o.get("mesh").and_then(Value::as_str),
            o.get("shape").and_then(Value::as_str),
        ) {
            (Some(file), None) => {
                // The scene file is the user's own, as a batch manifest is: its paths are
                // taken as written; the meshes' own references are confined by `root`.
                let path = base.join(file);
                if matches!(
                    path.extension().and_then(|e| e.to_str()),
                    Some(e) if e.eq_ignore_ascii_case("json")
                ) {
                    return Err(err(format!("{what}: a scene cannot contain a scene")));
                }
                regular_file(&path, &what, "mesh")?;
                let options = super::LoadOptions {
                    root: root.clone(),
                    ..Default::default()
                };
                let scene = super::load_with(&path, &options)?;
                stats.merge(&scene.stats);
                scene.world_mesh()
            }
            (None, Some(kind)) => shape(o, kind, &what)?.rotated(upright),
            _ => {
                return Err(err(format!(
                    "{what}: give exactly one of \"mesh\" (a file) or \"shape\""
                )))
            }
        };
        let pose0 = pose(o, identity, &what)?;
        let mut keys = Vec::new();
        if let Some(list) = o.get("keys") {
            let list = list
                .as_array()
                .ok_or_else(|| err(format!("{what}: keys must be a list")))?;
            for key in list {
                let known: Vec<&str> = std::iter::once("time").chain(POSE_KEYS).collect();
                known_keys(key, &known, &format!("{what}: a key"))?;
                let t = number(
                    key.get("time")
                        .ok_or_else(|| err(format!("{what}: every key needs a time")))?,
                    &format!("{what}: time"),
                )?;
                if let Some(&(prev, _)) = keys.last() {
                    if t <= prev {
                        return Err(err(format!("{what}: key times must increase")));
                    }
                }
                keys.push((t, pose(key, pose0, &format!("{what} at t={t}"))?));
                last_key = last_key.max(t);
            }
        }
        if keys.is_empty() {
            check_placement(&mesh, &pose0, &what, "")?;
        } else {
            for (t, p) in &keys {
                check_placement(&mesh, p, &what, &format!(" at t={t}"))?;
            }
            if keys.len() > 1 {
                check_between_keys(&mesh, &keys, &what)?;
            }
        }
        let flag = |key: &str| match o.get(key) {
            None => Ok(true),
            Some(Value::Bool(b)) => Ok(*b),
            Some(_) => Err(err(format!("{what}: {key} must be true or false"))),
        };
        let (occluder, receiver) = (flag("occluder")?, flag("receiver")?);
        let precomputed = match o.get("precomputed") {
            None => Vec::new(),
            Some(Value::String(s)) => vec![base.join(s)],
            Some(Value::Array(list)) => list
                .iter()
                .map(|f| {
                    f.as_str()
                        .map(|s| base.join(s))
                        .ok_or_else(|| err(format!("{what}: precomputed must list file names")))
                })
                .collect::<Result<_>>()?,
            Some(_) => {
                return Err(err(format!(
                    "{what}: precomputed must be a file name or a list of them"
                )))
            }
        };
        for p in &precomputed {
            regular_file(p, &what, "precomputed")?;
        }
        objects.push(SceneObject {
            name,
            mesh,
            pose: pose0,
            keys,
            occluder,
            receiver,
            precomputed,
        });
    }
    // With every pose checked above, this makes any frame posed from the file one that
    // `Scene::check_world` accepts: no need to check frame by frame.
    let triangles: usize = objects.iter().map(|o| o.mesh.triangles.len()).sum();
    if triangles > crate::raytrace::MAX_TRIANGLES {
        return Err(err(format!(
            "{triangles} triangles in the scene: aokit handles at most {}",
            crate::raytrace::MAX_TRIANGLES
        )));
    }
    let duration = match v.get("duration") {
        Some(d) => number(d, "duration")?,
        None => last_key,
    };
    if duration < 0.0 {
        return Err(err("duration must not be negative"));
    }
    Ok(SceneFile {
        objects,
        duration,
        stats,
        up,
    })
}

/// Loads a scene file.
pub fn load_scene_file(path: &Path) -> Result<SceneFile> {
    load_scene_file_within(path, &ReferenceRoot::default())
}

/// [`load_scene_file`] with the files it names inside `root`.
pub fn load_scene_file_within(path: &Path, root: &ReferenceRoot) -> Result<SceneFile> {
    crate::binfile::check_regular(path)?;
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, &e))?;
    parse_within(&text, path.parent().unwrap_or(Path::new(".")), root)
        .map_err(|e| e.with_path(path))
}

#[cfg(test)]
mod tests {
    use super::*;

    const SCENE: &str = r#"{
        "aokit_scene": 1,
        "objects": [
            { "name": "ground", "shape": "plane", "size": 4 },
            { "name": "crate", "shape": "box", "size": [0.4, 0.4, 0.4],
              "keys": [ { "time": 0, "translation": [1, 0, 0] },
                        { "time": 2, "translation": [0, 0, 0], "rotation_deg": [0, 90, 0] } ] }
        ]
    }"#;

    /// `"receiver": false` makes an object an occluder only; anything but a boolean is refused.
    #[test]
    fn receiver_flags_are_read() {
        let s = SCENE.replacen(r#""size": 4 }"#, r#""size": 4, "receiver": false }"#, 1);
        let scene = parse(&s, Path::new(".")).unwrap().at(0.0);
        let flags: Vec<(bool, bool)> = scene
            .instances()
            .iter()
            .map(|i| (i.occluder, i.receiver))
            .collect();
        assert_eq!(flags, [(true, false), (true, true)]);
        assert_eq!(
            scene.receiving_vertices().iter().filter(|&&r| !r).count(),
            { scene.instances()[0].mesh.vertex_count() }
        );
        let bad = SCENE.replacen(r#""size": 4 }"#, r#""size": 4, "receiver": "no" }"#, 1);
        let e = parse(&bad, Path::new(".")).unwrap_err().message;
        assert!(e.contains("receiver must be true or false"), "{e}");
    }

    /// `"up": "z"` stands the built-in shapes on the z = 0 plane (mesh files stay as they are)
    /// and tells cameras; a bad axis is refused by name.
    #[test]
    fn up_turns_the_built_in_shapes() {
        let z = SCENE.replacen("\"objects\"", "\"up\": \"z\", \"objects\"", 1);
        let scene = parse(&z, Path::new(".")).unwrap().at(0.0);
        assert_eq!(scene.up, Some(Vec3::Z));
        let (lo, hi) = scene.instances()[0].mesh.bounds();
        assert!(
            lo.z.abs() < 1e-6 && hi.z.abs() < 1e-6,
            "the ground lies in z = 0"
        );
        assert!((hi.x - lo.x - 4.0).abs() < 1e-5 && (hi.y - lo.y - 4.0).abs() < 1e-5);
        assert!(scene.instances()[0]
            .mesh
            .normals
            .iter()
            .all(|n| n.z > 0.999));
        let (lo, hi) = scene.instances()[1].mesh.bounds();
        assert!(
            lo.z.abs() < 1e-6 && (hi.z - 0.4).abs() < 1e-5,
            "the crate stands on it"
        );
        let plain = parse(SCENE, Path::new(".")).unwrap().at(0.0);
        assert_eq!(plain.up, Some(Vec3::Y));
        let bad = SCENE.replacen("\"objects\"", "\"up\": \"w\", \"objects\"", 1);
        let e = parse(&bad, Path::new(".")).unwrap_err().message;
        assert!(e.contains("\"up\": 'w' is not an axis"), "{e}");
    }

    #[test]
    fn keys_interpolate_and_hold() {
        let s = parse(SCENE, Path::new(".")).unwrap();
        assert_eq!(s.duration, 2.0);
        let crate_ = &s.objects[1];
        assert_eq!(crate_.pose_at(-1.0).translation, Vec3::X);
        assert!((crate_.pose_at(1.0).translation - Vec3::new(0.5, 0.0, 0.0)).length() < 1e-6);
        let half = crate_.pose_at(1.0).rotation;
        let want = Quat::from_rotation_y(45f32.to_radians());
        assert!(half.angle_between(want) < 1e-4);
        assert_eq!(crate_.pose_at(5.0).translation, Vec3::ZERO);
        // The scene at t = 2: the box turned 90° about y, centred at the origin, on the ground.
        let mesh = s.at(2.0).world_mesh();
        let (lo, hi) = mesh.bounds();
        assert!((hi.y - 0.4).abs() < 1e-5 && lo.y.abs() < 1e-5);
        assert_eq!(s.frame_times(3), vec![0.0, 1.0, 2.0]);
    }

    #[test]
    fn bad_scenes_are_rejected_with_a_reason() {
        let base = Path::new(".");
        for (text, want) in [
            ("{", "not valid JSON"),
            (r#"{"objects": []}"#, "not an aokit scene"),
            (r#"{"aokit_scene": 2, "objects": []}"#, "version 2"),
            (r#"{"aokit_scene": 1, "objects": []}"#, "non-empty"),
            (
                r#"{"aokit_scene": 1, "objects": [{"shape": "cone"}]}"#,
                "unknown shape",
            ),
            (
                r#"{"aokit_scene": 1, "objects": [{"shape": "box", "mesh": "a.obj"}]}"#,
                "exactly one",
            ),
            (
                r#"{"aokit_scene": 1, "objects": [{"mesh": "missing.obj"}]}"#,
                "no such file",
            ),
            (
                r#"{"aokit_scene": 1, "objects": [{"shape": "box", "scale": 0}]}"#,
                "scale must be positive",
            ),
            (
                r#"{"aokit_scene": 1, "objects": [{"shape": "box", "rotation": [0, 0, 0, 2]}]}"#,
                "unit quaternion",
            ),
            (
                r#"{"aokit_scene": 1, "objects": [{"shape": "box", "keys": [{"time": 1}, {"time": 1}]}]}"#,
                "must increase",
            ),
            // A misspelt key is refused by name, at every level, rather than ignored (the box
            // stayed at the origin, with exit 0).
            (
                r#"{"aokit_scene": 1, "objects": [{"shape": "box", "translaton": [0, 5, 0]}]}"#,
                r#"unknown key "translaton""#,
            ),
            (
                r#"{"aokit_scene": 1, "duraton": 2, "objects": [{"shape": "box"}]}"#,
                r#"the scene: unknown key "duraton""#,
            ),
            (
                r#"{"aokit_scene": 1, "objects": [{"shape": "box", "keys": [{"time": 0, "rotaton": [0, 0, 0, 1]}]}]}"#,
                r#"a key: unknown key "rotaton""#,
            ),
            (
                r#"{"aokit_scene": 1, "objects": [{"shape": "box", "radius": 2}]}"#,
                r#"unknown key "radius""#,
            ),
            (r#"[1, 2]"#, "not an aokit scene"),
        ] {
            let e = parse(text, base)
                .err()
                .unwrap_or_else(|| panic!("accepted {text}"));
            assert!(e.to_string().contains(want), "{text}: {e}");
        }
    }

    fn one(object: &str) -> String {
        format!(r#"{{"aokit_scene": 1, "objects": [{object}]}}"#)
    }

    #[test]
    fn hostile_sizes_and_transforms_are_refused() {
        let base = Path::new(".");
        for (object, want) in [
            // These used to panic in shapes.rs.
            (
                r#"{"name": "b", "shape": "box", "size": 1e-30}"#,
                "object 'b': box: size x 1e-30 is below the smallest size 1e-7",
            ),
            (
                r#"{"name": "s", "shape": "sphere", "radius": 1e-20}"#,
                "object 's': sphere: radius 1e-20 is below",
            ),
            (
                r#"{"name": "p", "shape": "plane", "size": 1e38}"#,
                "object 'p': plane: size 1e38 is above the largest coordinate 1e9",
            ),
            (
                r#"{"name": "p", "shape": "plane", "size": 1e300}"#,
                "not a finite number",
            ),
            (
                r#"{"name": "b", "shape": "box", "size": [1, 0, 1]}"#,
                "box: size y 0.0 must be positive",
            ),
            (
                r#"{"name": "b", "shape": "box", "scale": 1e-30}"#,
                "object 'b': scaled to size 1e-30, below the smallest size 1e-7",
            ),
            (
                r#"{"name": "b", "shape": "box", "translation": [2e9, 0, 0]}"#,
                "object 'b': its bounds reach beyond ±1e9 scene units",
            ),
            (
                r#"{"name": "b", "shape": "box", "scale": 3e38}"#,
                "object 'b': its bounds reach beyond ±1e9",
            ),
            (
                r#"{"name": "b", "shape": "box",
                    "keys": [{"time": 0}, {"time": 1, "translation": [0, 0, 5e9]}]}"#,
                "object 'b' at t=1: its bounds reach beyond",
            ),
            (
                r#"{"name": "b", "shape": "box", "scale": 6e8, "translation": [6e8, 0, 0],
                    "keys": [{"time": 0}, {"time": 1, "rotation_deg": [0, 0, 180]}]}"#,
                "object 'b': between keys it can reach",
            ),
            (
                r#"{"shape": "box", "rotation": [0, 0, 0, 0]}"#,
                "not a unit quaternion",
            ),
            (
                r#"{"shape": "box", "keys": [{"time": 1}, {"time": 0}]}"#,
                "must increase",
            ),
        ] {
            let text = one(object);
            let e = parse(&text, base)
                .err()
                .unwrap_or_else(|| panic!("accepted {text}"));
            assert!(e.to_string().contains(want), "{text}: {e}");
        }
        let many = vec![r#"{"shape": "box"}"#; MAX_OBJECTS + 1].join(",");
        let e = parse(&one(&many), base).unwrap_err().to_string();
        assert!(
            e.contains("4097 objects; a scene holds at most 4096"),
            "{e}"
        );
        // The supported range of sizes still loads: 1e-6 and 1e6 scenes.
        for size in ["1e-6", "1e6"] {
            let text = one(&format!(
                r#"{{"shape": "sphere", "radius": {size}}}, {{"shape": "box", "size": {size}}},
                   {{"shape": "plane", "size": {size}, "scale": 2}}"#
            ));
            let s = parse(&text, base).unwrap_or_else(|e| panic!("{size}: {e}"));
            crate::mesh::check_coordinates(&s.at(0.0).world_mesh().positions).unwrap();
        }
    }

    #[test]
    fn extreme_key_times_interpolate_to_finite_poses() {
        let text = one(
            r#"{"shape": "box", "keys": [{"time": -3e38, "translation": [0, 0, 0]},
                                          {"time": 3e38, "translation": [1, 0, 0]}]}"#,
        );
        let s = parse(&text, Path::new(".")).unwrap();
        for t in [2e38f32, 0.0, -2e38] {
            let p = s.objects[0].pose_at(t);
            assert!(
                p.translation.is_finite() && p.rotation.is_finite(),
                "{t}: {p:?}"
            );
        }
        assert!((s.objects[0].pose_at(0.0).translation.x - 0.5).abs() < 1e-6);
    }

    #[test]
    fn paths_that_are_not_regular_files_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::create_dir(dir.path().join("folder.obj")).unwrap();
        let e = parse(&one(r#"{"name": "m", "mesh": "folder.obj"}"#), dir.path())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("object 'm': mesh '") && e.contains("folder.obj' is not a regular file"),
            "{e}"
        );
        let e = parse(
            &one(r#"{"name": "m", "shape": "box", "precomputed": ["folder.obj"]}"#),
            dir.path(),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("object 'm': precomputed '"), "{e}");
        #[cfg(unix)]
        {
            // A mesh path that names /dev/zero through a link was read until memory ran out.
            std::os::unix::fs::symlink("/dev/zero", dir.path().join("zero.obj")).unwrap();
            let e = parse(&one(r#"{"name": "z", "mesh": "zero.obj"}"#), dir.path())
                .unwrap_err()
                .to_string();
            assert!(e.contains("zero.obj' is not a regular file"), "{e}");
            let e = parse(&one(r#"{"name": "z", "mesh": "/dev/zero"}"#), dir.path())
                .unwrap_err()
                .to_string();
            assert!(
                e.contains("object 'z': mesh '/dev/zero' is not a regular file"),
                "{e}"
            );
        }
        std::fs::create_dir(dir.path().join("scene.json")).unwrap();
        let e = load_scene_file(&dir.path().join("scene.json"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("scene.json: not a regular file"), "{e}");
    }
}
