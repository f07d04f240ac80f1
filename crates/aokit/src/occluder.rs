//! Precomputed rigid occluders, shared by the two object-space methods (AO fields and proximity
//! grids): the per-instance bookkeeping of a scene, the receiver loop, and the versioned file
//! that stores one occluder's precomputed data.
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
//!
//! # File format (`aokit precompute`)
//!
//! Little-endian binary: the magic `AOKITOCC`, format version (u32), kind (u8: 1 fields,
//! 2 grid), bits per stored value (u8: 8, 16 or 32), two reserved bytes, the fingerprint of the
//! mesh it was built for (u64), the build parameters as a JSON object (u32 length + UTF-8), the
//! header floats (u32 count + f32s: grid origin, voxel size and so on), then the channels (u32
//! count; each: u32 length, f32 min, f32 max, then the values quantized linearly between min
//! and max — u8, u16 or f32), and last an FNV-1a checksum (u64) of everything before it. A
//! wrong magic, version or kind, a short file and a checksum mismatch are each refused with a
//! one-line error naming the file.

use crate::binfile::{self, fnv1a, fnv1a_extend};
use crate::error::{Error, Result};
use crate::mesh::Mesh;
use crate::method::{AoOutput, Receivers};
use crate::planar::PlanarOccluder;
use crate::raster::gbuffer;
use crate::scene::Scene;
use glam::{Affine3A, Mat3, Vec3};
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::path::Path;

/// What kind of data an occluder file holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OccluderKind {
    Fields = 1,
    Grid = 2,
}

impl OccluderKind {
    pub fn name(self) -> &'static str {
        match self {
            OccluderKind::Fields => "fields",
            OccluderKind::Grid => "grid",
        }
    }
}

/// One occluding instance: the method's precomputed data, or, for a planar object (a ground,
/// a wall), its triangles in closed form ([`PlanarOccluder`]), which a field or grid as large as
/// the plane resolves far too coarsely.
enum Occluder<T> {
    Built(T),
    Planar(PlanarOccluder),
}

/// The instances of a scene with their precomputed occluder data (`None` for instances that
/// occlude nothing: receiver-only ones).
pub struct RigidOccluders<T> {
    occluders: Vec<Option<Occluder<T>>>,
    /// Fingerprint of each instance's mesh and its `max_distance` in its own frame, to keep
    /// data across frames of a rigid animation.
    prints: Vec<(u64, u32)>,
    /// Per instance: `max_distance` in the instance's frame (world bound / uniform scale).
    reach: Vec<f32>,
    /// Per instance: world → instance frame, and the linear part for normals.
    to_local: Vec<(Affine3A, Mat3)>,
    mesh: Option<Mesh>,
    vertex_object: Vec<u32>,
    triangle_object: Vec<u32>,
}

impl<T> Default for RigidOccluders<T> {
    fn default() -> Self {
        RigidOccluders {
            occluders: Vec::new(),
            prints: Vec::new(),
            reach: Vec::new(),
            to_local: Vec::new(),
            mesh: None,
            vertex_object: Vec::new(),
            triangle_object: Vec::new(),
        }
    }
}

impl<T: Send + Sync> RigidOccluders<T> {
    /// Builds (or loads) every occluding instance's data with `build`, given the instance's
    /// index, its mesh's fingerprint and `max_distance` (world units, `f32::INFINITY` for none)
    /// in the instance's own frame; receiver-only instances get none. Called again for another
    /// frame of the same objects, it keeps the data of every instance whose mesh and local
    /// bound are unchanged and only takes the new transforms: precomputation happens once per
    /// occluder.
    pub fn prepare(
        &mut self,
        scene: &Scene,
        max_distance: f32,
        build: impl Fn(usize, u64, f32) -> Result<T>,
    ) -> Result<()> {
        // Transforms are similarities: the length of any column is the uniform scale.
        let reach: Vec<f32> = scene
            .instances
            .iter()
            .map(|i| max_distance / i.transform.matrix3.x_axis.length())
            .collect();
        let prints: Vec<(u64, u32)> = scene
            .instances
            .iter()
            .zip(&reach)
            .map(|(i, r)| (fingerprint(&i.mesh), r.to_bits()))
            .collect();
        let mut old = std::mem::take(&mut self.occluders);
        let mut occluders = Vec::with_capacity(prints.len());
        for (k, inst) in scene.instances.iter().enumerate() {
            let kept = (self.prints.get(k) == Some(&prints[k]))
                .then(|| old.get_mut(k).and_then(Option::take))
                .flatten();
            occluders.push(match (inst.occluder, kept) {
                (false, _) => None,
                (true, Some(data)) => Some(data),
                (true, None) => Some(match PlanarOccluder::detect(&inst.mesh) {
                    Some(plane) => Occluder::Planar(plane),
                    None => Occluder::Built(build(k, prints[k].0, reach[k])?),
                }),
            });
        }
        self.occluders = occluders;
        self.prints = prints;
        self.reach = reach;
        self.to_local = scene
            .instances
            .iter()
            .map(|inst| {
                let inv = inst.transform.inverse();
                (inv, Mat3::from(inv.matrix3))
            })
            .collect();
        (self.vertex_object, self.triangle_object) = scene.object_ids();
        self.mesh = Some(scene.world_mesh());
        Ok(())
    }

    /// The occluders' precomputed data, in instance order (planar occluders have none).
    pub fn occluders(&self) -> impl Iterator<Item = &T> {
        self.occluders.iter().flatten().filter_map(|o| match o {
            Occluder::Built(data) => Some(data),
            Occluder::Planar(_) => None,
        })
    }

    /// Bytes of the planar occluders' triangles.
    pub fn planar_bytes(&self) -> usize {
        self.occluders
            .iter()
            .flatten()
            .map(|o| match o {
                Occluder::Built(_) => 0,
                Occluder::Planar(p) => p.memory_bytes(),
            })
            .sum()
    }

    /// Visibility at world point `p` with unit normal `n` on instance `own`: every other
    /// occluder's occlusion (`occlusion(data, local point, local normal)`) combined
    /// multiplicatively (the report's eq. 7).
    pub fn visibility(
        &self,
        p: Vec3,
        n: Vec3,
        own: u32,
        occlusion: &(impl Fn(&T, Vec3, Vec3) -> f32 + Sync),
    ) -> f32 {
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
                Occluder::Built(data) => occlusion(data, x, nl),
                Occluder::Planar(plane) => plane.occlusion(x, nl, reach),
            };
            v *= 1.0 - o.clamp(0.0, 1.0);
        }
        v
    }

    /// Visibility at the scene's vertices or at a view's pixels.
    pub fn evaluate(
        &self,
        method: &str,
        receivers: &Receivers,
        occlusion: impl Fn(&T, Vec3, Vec3) -> f32 + Sync,
    ) -> Result<AoOutput> {
        let mesh = self
            .mesh
            .as_ref()
            .ok_or_else(|| Error::parameter(format!("{method}: evaluate() before prepare()")))?;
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
                            self.visibility(mesh.positions[i], n, self.vertex_object[i], &occlusion)
                        }
                    })
                    .collect(),
                None,
            ),
            Receivers::Pixels { .. } | Receivers::Rendered(_) => {
                let g = gbuffer::for_pixels(method, Some(mesh), receivers)?;
                let v = (0..g.len())
                    .into_par_iter()
                    .with_min_len(1024)
                    .map(|i| {
                        if g.covered(i) {
                            let own = self.triangle_object[g.triangle[i] as usize];
                            self.visibility(g.position[i], g.normal[i], own, &occlusion)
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
        Ok(AoOutput {
            visibility,
            std_error: None,
            bent_normals: None,
            covered,
            rays: 0,
            sh_transfer: None,
            radiance: None,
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
    let occluders = scene.instances.iter().filter(|i| i.occluder).count();
    if scene.instances.len() < 2 || occluders == 0 {
        return Err(Error::parameter(format!(
            "method '{method}' computes occlusion between objects (inter-object AO) and this scene has {} object(s), {occluders} of them occluding: every value would be 1; use a self-occlusion method (reference, hemiraster, lightsphere, discs) or a scene of several objects (a scene file or a glTF file with several meshes)",
            scene.instances.len()
        )));
    }
    Ok(())
}

/// The data of the first of `inst.precomputed` that holds `kind` data `accept` takes (it
/// returns `None` for data built with other parameters); files of another kind are skipped, and
/// one that cannot be read, or was made for another mesh than `print`, is an error naming it.
pub fn load_precomputed<T>(
    inst: &crate::scene::Instance,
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

/// Bits per stored value, as a parameter: 8, 16 or 32 (f32, unquantized).
pub fn parse_bits(value: u64) -> Result<u8> {
    match value {
        8 | 16 | 32 => Ok(value as u8),
        _ => Err(Error::parameter(format!(
            "bits must be 8, 16 or 32, got {value}"
        ))),
    }
}

/// One occluder's precomputed data as stored in a file.
#[derive(Debug, Clone, PartialEq)]
pub struct OccluderFile {
    pub kind: OccluderKind,
    pub bits: u8,
    pub fingerprint: u64,
    /// The parameters it was built with.
    pub params: BTreeMap<String, String>,
    pub header: Vec<f32>,
    /// Values per channel, already quantized to `bits` (see [`crate::binfile::quantize_in_place`]).
    pub channels: Vec<Vec<f32>>,
}

const MAGIC: &[u8; 8] = b"AOKITOCC";
/// The occluder-file version this aokit reads and writes.
pub const FILE_VERSION: u32 = 1;

impl OccluderFile {
    /// Bytes of the stored values (what the method keeps per occluder at run time).
    pub fn payload_bytes(&self) -> usize {
        let per = self.bits as usize / 8;
        self.channels.iter().map(|c| c.len() * per).sum()
    }

    /// The file's bytes.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut b = binfile::begin(MAGIC, FILE_VERSION);
        b.reserve(self.payload_bytes() + 256);
        b.push(self.kind as u8);
        b.push(self.bits);
        b.extend_from_slice(&[0, 0]);
        b.extend_from_slice(&self.fingerprint.to_le_bytes());
        let json = serde_json::to_string(&self.params).expect("string map serializes");
        binfile::put_str(&mut b, &json);
        binfile::put_f32s(&mut b, &self.header);
        binfile::put_count(&mut b, self.channels.len());
        for c in &self.channels {
            binfile::put_quantized(&mut b, c, self.bits);
        }
        binfile::seal(b)
    }

    /// Parses a file's bytes.
    pub fn from_bytes(bytes: &[u8]) -> Result<OccluderFile> {
        let mut r = binfile::open(bytes, MAGIC, "aokit occluder file", FILE_VERSION)?;
        let kind = match r.u8()? {
            1 => OccluderKind::Fields,
            2 => OccluderKind::Grid,
            k => return Err(Error::format(format!("unknown occluder kind {k}"))),
        };
        let bits = r.u8()?;
        if !matches!(bits, 8 | 16 | 32) {
            return Err(Error::format(format!(
                "{bits} bits per value is not 8, 16 or 32"
            )));
        }
        r.take(2)?;
        let fingerprint = r.u64()?;
        let params: BTreeMap<String, String> = serde_json::from_str(&r.string()?)
            .map_err(|e| Error::format(format!("parameters: {e}")))?;
        let header = r.f32s()?;
        // Each channel holds at least its count and range (12 bytes).
        let channel_count = r.count_of(12, "channels")?;
        let channels = (0..channel_count)
            .map(|_| r.quantized(bits))
            .collect::<Result<_>>()?;
        r.finish("the last channel")?;
        Ok(OccluderFile {
            kind,
            bits,
            fingerprint,
            params,
            header,
            channels,
        })
    }

    /// Writes the file atomically.
    pub fn write(&self, path: &Path) -> Result<()> {
        let bytes = self.to_bytes();
        crate::mesh::io::write_atomic(path, |w| w.write_all(&bytes))
    }

    /// Reads a file, of kind `expect` when given, built for the mesh with fingerprint `mesh`
    /// when given.
    pub fn read(
        path: &Path,
        expect: Option<OccluderKind>,
        mesh: Option<u64>,
    ) -> Result<OccluderFile> {
        let bytes = binfile::read_regular(path)?;
        let file = OccluderFile::from_bytes(&bytes).map_err(|e| e.with_path(path))?;
        if let Some(k) = expect {
            if k != file.kind {
                return Err(Error::format(format!(
                    "holds {} data, not {}",
                    file.kind.name(),
                    k.name()
                ))
                .with_path(path));
            }
        }
        if let Some(m) = mesh {
            if m != file.fingerprint {
                return Err(Error::format(format!(
                    "precomputed for another mesh (fingerprint {:016x}, this mesh {m:016x})",
                    file.fingerprint
                ))
                .with_path(path));
            }
        }
        Ok(file)
    }

    /// A build parameter, parsed.
    pub fn param<T: std::str::FromStr>(&self, name: &str) -> Result<T> {
        let s = self.params.get(name).ok_or_else(|| {
            Error::format(format!(
                "{} data without the parameter '{name}'",
                self.kind.name()
            ))
        })?;
        s.parse()
            .map_err(|_| Error::format(format!("parameter '{name}' = '{s}' is malformed")))
    }

    /// A build parameter, parsed, or `default` when the file does not hold it (files written
    /// before the parameter existed).
    pub fn param_or<T: std::str::FromStr>(&self, name: &str, default: T) -> Result<T> {
        if self.params.contains_key(name) {
            self.param(name)
        } else {
            Ok(default)
        }
    }

    /// Checks the header and channel sizes a loader expects.
    pub fn expect_shape(&self, header: usize, channels: &[usize]) -> Result<()> {
        let got: Vec<usize> = self.channels.iter().map(Vec::len).collect();
        if self.header.len() != header || got != channels {
            return Err(Error::format(format!(
                "{} data of the wrong shape ({} header values, channels {:?}; expected {header}, {:?})",
                self.kind.name(),
                self.header.len(),
                got,
                channels
            )));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::binfile::quantize_in_place;

    fn sample() -> OccluderFile {
        let mut a: Vec<f32> = (0..100).map(|i| (i as f32 * 0.37).sin()).collect();
        let range = quantize_in_place(&mut a, 16);
        assert!(range.0 < -0.99 && range.1 > 0.99);
        OccluderFile {
            kind: OccluderKind::Grid,
            bits: 16,
            fingerprint: 0x1234_5678_9abc_def0,
            params: BTreeMap::from([("resolution".into(), "32".into())]),
            header: vec![1.0, -2.5, 3.0],
            channels: vec![a, vec![0.5; 7]],
        }
    }

    #[test]
    fn round_trip_keeps_every_value() {
        for bits in [8u8, 16, 32] {
            let mut f = sample();
            f.bits = bits;
            for c in &mut f.channels {
                quantize_in_place(c, bits);
            }
            let back = OccluderFile::from_bytes(&f.to_bytes()).unwrap();
            assert_eq!(back.params, f.params);
            assert_eq!(back.header, f.header);
            for (x, y) in back.channels.iter().zip(&f.channels) {
                for (a, b) in x.iter().zip(y) {
                    assert!((a - b).abs() < 1e-6, "{bits} bits: {a} vs {b}");
                }
            }
            assert_eq!(f.payload_bytes(), 107 * bits as usize / 8);
        }
    }

    #[test]
    fn bad_files_are_refused() {
        let good = sample().to_bytes();
        let msg = |b: &[u8]| OccluderFile::from_bytes(b).unwrap_err().message;
        assert!(msg(&good[..good.len() - 1]).contains("checksum"));
        assert!(msg(&good[..20]).contains("truncated"));
        assert!(msg(b"hello world").contains("magic"));
        let mut v2 = good.clone();
        v2[8] = 2;
        assert!(msg(&v2).contains("version 2"));
        let mut flipped = good.clone();
        let mid = flipped.len() / 2;
        flipped[mid] ^= 0x40;
        assert!(msg(&flipped).contains("checksum"));
        let dir = std::env::temp_dir().join(format!("aokit-occ-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("x.aogrid");
        sample().write(&path).unwrap();
        let e = OccluderFile::read(&path, Some(OccluderKind::Fields), None).unwrap_err();
        assert!(
            e.to_string()
                .contains("x.aogrid: holds grid data, not fields"),
            "{e}"
        );
        let e = OccluderFile::read(&path, None, Some(7)).unwrap_err();
        assert!(e.to_string().contains("another mesh"), "{e}");
        assert!(
            OccluderFile::read(&path, Some(OccluderKind::Grid), Some(0x1234_5678_9abc_def0))
                .is_ok()
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn forged_counts_and_paths_are_refused() {
        // A channel count the bytes cannot back, under a recomputed checksum.
        let mut f = sample();
        f.channels.clear();
        let mut b = f.to_bytes();
        b.truncate(b.len() - 8);
        let n = b.len() - 4;
        b[n..].copy_from_slice(&u32::MAX.to_le_bytes());
        let e = OccluderFile::from_bytes(&binfile::seal(b))
            .unwrap_err()
            .message;
        assert!(e.contains("4294967295 channels"), "{e}");
        let dir = tempfile::tempdir().unwrap();
        let e = OccluderFile::read(dir.path(), None, None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("not a regular file"), "{e}");
    }
}
