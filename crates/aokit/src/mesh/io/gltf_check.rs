//! One validation pass over a glTF document before either glTF reader (plain scenes in
//! `gltf_io`, skinned characters in `animated::skin`) reads anything from it.
//!
//! The `gltf` crate (1.4) checks that indices name existing objects, enum values, and byteStride
//! within 4..=252, but not what its `Reader` relies on: an accessor outside its buffer view reads
//! as "absent" (`None`), a byteStride below the element size or an accessor type other than the
//! one a role expects panics (`unreachable!`, a slice assertion), a sparse accessor's `count`
//! sizes an allocation, animation channel targets are not checked at all (their node and path
//! are unwrapped), and `import_buffers` reads whatever a URI names to its end. So here:
//!
//! - buffers are resolved here, not by `gltf::import_buffers`: data URIs are decoded, external
//!   files must be regular files at least `byteLength` long and at most `byteLength` bytes are
//!   read;
//! - every accessor a reader uses has the type its role needs and lies within its buffer view,
//!   every such view within its buffer; sparse parts likewise, with strictly increasing indices
//!   below the accessor count;
//! - nodes form strict trees (one parent at most, a scene root is nobody's child, no cycles),
//!   at most [`MAX_NODE_DEPTH`] deep, so that walking them is linear in their number;
//! - node transforms are finite and rotations non-zero (non-unit rotations are normalized by
//!   [`local_matrix`] and [`unit_rotation`]);
//! - for characters, every animation channel targets an existing node through a path aokit
//!   reads (translation, rotation, scale; morph-target weights are skipped, see `skin`).

use super::ReferenceRoot;
use crate::error::{Error, Result};
use glam::{Mat4, Quat, Vec3, Vec4};
use gltf::accessor::{DataType, Dimensions};
use gltf::mesh::{Mode, Semantic};
use std::io::Read;
use std::path::{Path, PathBuf};

/// Deeper node hierarchies than this are refused: no real asset nests so deep, and the limit
/// bounds the work of composing transforms.
pub(crate) const MAX_NODE_DEPTH: usize = 256;

/// What the caller is going to read, so that only those accessors are checked.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Purpose {
    /// Plain meshes: positions, normals, indices and the texture-coordinate set `uv_set`.
    Scene { uv_set: usize },
    /// A skinned character: positions, normals, indices, `JOINTS_0`, `WEIGHTS_0`, inverse bind
    /// matrices and animations.
    Character,
}

/// A parsed, validated document and its buffers' bytes.
pub(crate) struct Loaded {
    pub doc: gltf::Document,
    pub buffers: Vec<Vec<u8>>,
}

/// Parses `bytes` (`.gltf` JSON or `.glb`), resolves the buffers (external ones against
/// `base`, inside `root`) and validates what `purpose` reads.
pub(crate) fn load(
    bytes: &[u8],
    base: Option<&Path>,
    root: &ReferenceRoot,
    purpose: Purpose,
) -> Result<Loaded> {
    let gltf::Gltf { document, blob } = parse(bytes)?;
    check_version(&document)?;
    let buffers = resolve_buffers(&document, base, root, blob)?;
    validate(&document, &buffers, purpose)?;
    Ok(Loaded {
        doc: document,
        buffers,
    })
}

/// Required extensions that change nothing aokit reads (positions, normals, indices, texture
/// coordinates, skins, node animations): materials, texture transforms and image formats,
/// lights, metadata. The `gltf` crate refuses every required extension it has no type for, so
/// an asset with `"extensionsRequired": ["KHR_materials_specular"]` could not be baked at all.
const REQUIRED_EXTENSIONS_READ: &[&str] = &[
    "KHR_texture_transform",
    "KHR_texture_basisu",
    "EXT_texture_webp",
    "EXT_texture_avif",
    "MSFT_texture_dds",
    "KHR_lights_punctual",
    "KHR_materials_variants",
    "KHR_xmp_json_ld",
    "KHR_animation_pointer",
];

/// Whether aokit reads a document that requires `extension` correctly without implementing
/// it: every `KHR_materials_*` and those of [`REQUIRED_EXTENSIONS_READ`]. Geometry extensions
/// (`KHR_draco_mesh_compression`, `EXT_meshopt_compression`, `KHR_mesh_quantization`,
/// `EXT_mesh_gpu_instancing`) and unknown ones are not: they may change what the positions
/// are.
fn required_extension_is_read(extension: &str) -> bool {
    extension.starts_with("KHR_materials_") || REQUIRED_EXTENSIONS_READ.contains(&extension)
}

/// The `gltf` crate's parse and validation, with aokit's rule for required extensions instead
/// of the crate's (which refuses all it has no type for).
pub(crate) fn parse(bytes: &[u8]) -> Result<gltf::Gltf> {
    use gltf::json::validation::{Error as Invalid, Validate};
    let gltf = gltf::Gltf::from_slice_without_validation(bytes)
        .map_err(|e| Error::format(format!("malformed glTF: {e}")))?;
    let json = gltf.document.as_json();
    if let Some(e) = json
        .extensions_required
        .iter()
        .find(|e| !required_extension_is_read(e))
    {
        return Err(Error::format(format!(
            "the asset requires the glTF extension {e}, which aokit does not read (it may change the geometry)"
        )));
    }
    let mut errors = Vec::new();
    json.validate(json, gltf::json::Path::new, &mut |path, error| {
        let path = path();
        let required = path.as_str().starts_with("extensionsRequired");
        if !(required && error == Invalid::Unsupported) {
            errors.push(format!(" {}: {error};", path.as_str()));
        }
    });
    if !errors.is_empty() {
        // Worded as the crate's own validation error.
        return Err(Error::format(format!(
            "malformed glTF: invalid glTF:{}",
            errors.concat()
        )));
    }
    Ok(gltf)
}

/// Refuses a document that is not glTF 2 (`asset.version` "1.0" or "3.0"): its meaning may
/// differ from what this reader assumes, and the `gltf` crate reads it without a word.
fn check_version(doc: &gltf::Document) -> Result<()> {
    let asset = &doc.as_json().asset;
    let major = |v: &str| v.split('.').next().map(str::to_string);
    for v in std::iter::once(&asset.version).chain(asset.min_version.as_ref()) {
        if major(v).as_deref() != Some("2") {
            return Err(Error::format(format!(
                "glTF version {v}: aokit reads glTF 2.x"
            )));
        }
    }
    Ok(())
}

/// The bytes of every buffer: the GLB chunk, a data URI, or a file beside the asset.
pub(crate) fn resolve_buffers(
    doc: &gltf::Document,
    base: Option<&Path>,
    root: &ReferenceRoot,
    mut blob: Option<Vec<u8>>,
) -> Result<Vec<Vec<u8>>> {
    doc.buffers()
        .map(|b| {
            let (i, want) = (b.index(), b.length());
            let data = match b.source() {
                gltf::buffer::Source::Bin => blob.take().ok_or_else(|| {
                    Error::format(format!(
                        "buffer {i} refers to the GLB binary chunk, which is missing"
                    ))
                })?,
                gltf::buffer::Source::Uri(uri) => read_uri(uri, base, root, Some(want))
                    .map_err(|m| Error::format(format!("buffer {i}: {m}")))?,
            };
            if data.len() < want {
                return Err(Error::format(format!(
                    "buffer {i} holds {} bytes, fewer than its byteLength {want}",
                    data.len()
                )));
            }
            Ok(data)
        })
        .collect()
}

/// The relative path a glTF URI that is not a data URI names: `file:` stripped, percent-decoded
/// (glTF URIs are percent-encoded: spaces and the like).
pub(crate) fn file_uri_path(uri: &str) -> std::result::Result<std::borrow::Cow<'_, str>, String> {
    let encoded = if let Some(rest) = uri.strip_prefix("file://") {
        rest
    } else if let Some(rest) = uri.strip_prefix("file:") {
        rest
    } else if uri.contains(':') {
        return Err(format!("unsupported URI scheme in '{uri}'"));
    } else {
        uri
    };
    urlencoding::decode(encoded).map_err(|_| format!("URI '{uri}' is not valid UTF-8"))
}

/// The file a glTF buffer's or image's URI names, relative to the glTF file's folder `base`, as
/// the loader reads it; `None` for a data URI or a URI the loader refuses (outside `root`
/// among them).
pub fn uri_file(uri: &str, base: &Path, root: &ReferenceRoot) -> Option<PathBuf> {
    if uri.starts_with("data:") {
        return None;
    }
    let decoded = file_uri_path(uri).ok()?;
    root.resolve(&decoded, uri, base).ok()
}

/// The bytes a glTF URI names: a base64 data URI, or a file (relative to `base`,
/// percent-decoded; `file:` URIs too) inside `root`. Files must be regular files (not `/dev/zero`, a FIFO or
/// a directory); with `length`, the file must hold at least that many bytes and no more are
/// read. The error is a message without the file name of the asset (the caller adds it).
pub(crate) fn read_uri(
    uri: &str,
    base: Option<&Path>,
    root: &ReferenceRoot,
    length: Option<usize>,
) -> std::result::Result<Vec<u8>, String> {
    if let Some(rest) = uri.strip_prefix("data:") {
        let (meta, payload) = rest
            .split_once(',')
            .ok_or_else(|| "malformed data URI (no ',')".to_string())?;
        if !meta.ends_with(";base64") {
            return Err("data URI is not base64".into());
        }
        use base64::Engine;
        return base64::engine::general_purpose::STANDARD
            .decode(payload)
            .map_err(|e| format!("data URI: {e}"));
    }
    let decoded = file_uri_path(uri)?;
    let Some(base) = base else {
        return Err(format!(
            "refers to the file '{decoded}', but the asset was read from memory"
        ));
    };
    let path: PathBuf = root.resolve(&decoded, uri, base)?;
    let shown = path.display();
    let meta = std::fs::metadata(&path)
        .map_err(|e| format!("{shown}: {}", Error::io(&path, &e).message))?;
    if !meta.is_file() {
        return Err(format!("{shown} is not a regular file"));
    }
    let available = usize::try_from(meta.len()).unwrap_or(usize::MAX);
    let want = match length {
        Some(n) if available < n => {
            return Err(format!(
                "{shown} has {available} bytes, fewer than the byteLength {n}"
            ))
        }
        Some(n) => n,
        None => available,
    };
    let file = std::fs::File::open(&path)
        .map_err(|e| format!("{shown}: {}", Error::io(&path, &e).message))?;
    // The file is regular and at least `want` bytes long, so the allocation is backed.
    let mut data = Vec::with_capacity(want);
    file.take(want as u64)
        .read_to_end(&mut data)
        .map_err(|e| format!("{shown}: {}", Error::io(&path, &e).message))?;
    if data.len() < want {
        return Err(format!("{shown} ended after {} bytes", data.len()));
    }
    Ok(data)
}

/// Checks what `purpose` will read from `doc` (see the module header).
pub(crate) fn validate(doc: &gltf::Document, buffers: &[Vec<u8>], purpose: Purpose) -> Result<()> {
    let check = Checker::new(buffers);
    check_nodes(doc)?;
    for mesh in doc.meshes() {
        for prim in mesh.primitives() {
            if !matches!(
                prim.mode(),
                Mode::Triangles | Mode::TriangleStrip | Mode::TriangleFan
            ) {
                continue;
            }
            let role =
                |what: &str| format!("{what} of mesh {} primitive {}", mesh.index(), prim.index());
            for (semantic, accessor) in prim.attributes() {
                let expected = match (&semantic, purpose) {
                    (Semantic::Positions | Semantic::Normals, _) => FLOAT_VEC3,
                    (Semantic::TexCoords(n), Purpose::Scene { uv_set })
                        if *n as usize == uv_set =>
                    {
                        TEXCOORD
                    }
                    (Semantic::Joints(0), Purpose::Character) => JOINTS,
                    (Semantic::Weights(0), Purpose::Character) => WEIGHTS,
                    _ => continue,
                };
                check.accessor(&accessor, &role(&semantic.to_string()), expected)?;
            }
            if let Some(accessor) = prim.indices() {
                check.accessor(&accessor, &role("indices"), INDICES)?;
            }
        }
    }
    if purpose == Purpose::Character {
        for skin in doc.skins() {
            if let Some(accessor) = skin.inverse_bind_matrices() {
                let role = format!("inverse bind matrices of skin {}", skin.index());
                check.accessor(&accessor, &role, FLOAT_MAT4)?;
            }
        }
        check_animations(doc, &check)?;
    }
    Ok(())
}

/// Checks the skin data that a rewrite of `doc` carries into its output unread by the scene
/// reader: each skinned primitive's `JOINTS_0` name joints of the skins that draw it and its
/// `WEIGHTS_0` are finite and not negative, and inverse bind matrices are finite. Without
/// it a file with NaN weights was baked with exit 0 and its NaN written out again (the
/// character reader refuses the same file).
pub(crate) fn check_kept_skins(doc: &gltf::Document, buffers: &[Vec<u8>]) -> Result<()> {
    let check = Checker::new(buffers);
    let data = |b: gltf::Buffer| buffers.get(b.index()).map(|d| &d[..]);
    for skin in doc.skins() {
        if let Some(accessor) = skin.inverse_bind_matrices() {
            let role = format!("inverse bind matrices of skin {}", skin.index());
            check.accessor(&accessor, &role, FLOAT_MAT4)?;
            let finite = skin
                .reader(data)
                .read_inverse_bind_matrices()
                .is_some_and(|mut m| m.all(|m| m.iter().flatten().all(|x| x.is_finite())));
            if !finite {
                return Err(Error::format(format!("{role}: not finite or unreadable")));
            }
        }
    }
    for node in doc.nodes() {
        let (Some(mesh), Some(skin)) = (node.mesh(), node.skin()) else {
            continue;
        };
        let joints = skin.joints().count();
        for prim in mesh.primitives() {
            let role =
                |what: &str| format!("{what} of mesh {} primitive {}", mesh.index(), prim.index());
            let reader = prim.reader(data);
            if let Some(accessor) = prim.get(&Semantic::Joints(0)) {
                check.accessor(&accessor, &role("JOINTS_0"), JOINTS)?;
                let beyond = reader
                    .read_joints(0)
                    .and_then(|j| j.into_u16().flatten().find(|&k| k as usize >= joints));
                if let Some(k) = beyond {
                    return Err(Error::format(format!(
                        "{} names joint {k} of skin {}, which has {joints}",
                        role("JOINTS_0"),
                        skin.index()
                    )));
                }
            }
            if let Some(accessor) = prim.get(&Semantic::Weights(0)) {
                check.accessor(&accessor, &role("WEIGHTS_0"), WEIGHTS)?;
                let bad = reader
                    .read_weights(0)
                    .is_some_and(|w| w.into_f32().flatten().any(|x| x < 0.0 || !x.is_finite()));
                if bad {
                    return Err(Error::format(format!(
                        "{}: a skin weight is negative or not finite",
                        role("WEIGHTS_0")
                    )));
                }
            }
        }
    }
    Ok(())
}

/// What an accessor of a role may be: the (component type, type) pairs and how to say so.
struct Expected {
    types: &'static [(DataType, Dimensions)],
    text: &'static str,
}

const FLOAT_VEC3: Expected = Expected {
    types: &[(DataType::F32, Dimensions::Vec3)],
    text: "float VEC3",
};
const FLOAT_MAT4: Expected = Expected {
    types: &[(DataType::F32, Dimensions::Mat4)],
    text: "float MAT4",
};
const FLOAT_SCALAR: Expected = Expected {
    types: &[(DataType::F32, Dimensions::Scalar)],
    text: "float SCALAR",
};
const TEXCOORD: Expected = Expected {
    types: &[
        (DataType::F32, Dimensions::Vec2),
        (DataType::U8, Dimensions::Vec2),
        (DataType::U16, Dimensions::Vec2),
    ],
    text: "float, unsigned byte or unsigned short VEC2",
};
const JOINTS: Expected = Expected {
    types: &[
        (DataType::U8, Dimensions::Vec4),
        (DataType::U16, Dimensions::Vec4),
    ],
    text: "unsigned byte or unsigned short VEC4",
};
const WEIGHTS: Expected = Expected {
    types: &[
        (DataType::F32, Dimensions::Vec4),
        (DataType::U8, Dimensions::Vec4),
        (DataType::U16, Dimensions::Vec4),
    ],
    text: "float, unsigned byte or unsigned short VEC4",
};
const INDICES: Expected = Expected {
    types: &[
        (DataType::U8, Dimensions::Scalar),
        (DataType::U16, Dimensions::Scalar),
        (DataType::U32, Dimensions::Scalar),
    ],
    text: "unsigned byte, short or int SCALAR",
};
const ROTATIONS: Expected = Expected {
    types: &[
        (DataType::F32, Dimensions::Vec4),
        (DataType::I8, Dimensions::Vec4),
        (DataType::U8, Dimensions::Vec4),
        (DataType::I16, Dimensions::Vec4),
        (DataType::U16, Dimensions::Vec4),
    ],
    text: "float or normalized integer VEC4",
};

struct Checker<'b> {
    buffers: &'b [Vec<u8>],
    sparse_only_limit: usize,
}

impl<'b> Checker<'b> {
    fn new(buffers: &'b [Vec<u8>]) -> Checker<'b> {
        Checker {
            buffers,
            // Sparse accessors without a buffer view are all zeros but for their sparse values,
            // so their count is backed by no bytes at all. A real file gives such an accessor
            // the count of its siblings (a morph target's vertex count), which dense accessors
            // back with at least one byte per element; so no more elements than the file's
            // buffers hold bytes is what a file can reasonably describe, and it bounds the
            // allocation to a small multiple of the file's size.
            sparse_only_limit: buffers.iter().map(Vec::len).sum(),
        }
    }

    fn accessor(&self, a: &gltf::Accessor, role: &str, expected: Expected) -> Result<()> {
        let what = format!("accessor {} ({role})", a.index());
        let fail = |m: String| Err(Error::format(format!("{what}: {m}")));
        let (data_type, dimensions) = (a.data_type(), a.dimensions());
        if !expected.types.contains(&(data_type, dimensions)) {
            return fail(format!(
                "{} {} is not {}",
                type_name(data_type),
                dimensions_name(dimensions),
                expected.text
            ));
        }
        let (count, elem) = (a.count(), a.size());
        if count == 0 {
            return fail("count is 0".into());
        }
        match a.view() {
            Some(view) => {
                self.range(&what, "byteOffset", a.offset(), count, elem, &view)?;
            }
            None if count > self.sparse_only_limit => {
                return fail(format!(
                    "count {count} without a buffer view is more than the {} bytes of the \
                     file's buffers can describe",
                    self.sparse_only_limit
                ))
            }
            None => {}
        }
        if let Some(sparse) = a.sparse() {
            let n = sparse.count();
            if n == 0 || n > count {
                return fail(format!(
                    "sparse count {n} is not between 1 and the accessor count {count}"
                ));
            }
            let indices = sparse.indices();
            let index_size = match indices.index_type() {
                gltf::accessor::sparse::IndexType::U8 => 1,
                gltf::accessor::sparse::IndexType::U16 => 2,
                gltf::accessor::sparse::IndexType::U32 => 4,
            };
            let view = indices.view();
            let (start, stride) = self.range(
                &what,
                "sparse indices byteOffset",
                indices.offset(),
                n,
                index_size,
                &view,
            )?;
            // The crate's sparse iterator only looks at the next index: indices out of order or
            // out of range would silently drop values.
            let bytes = &self.buffers[view.buffer().index()];
            let mut previous: Option<u32> = None;
            for k in 0..n {
                let at = start + k * stride;
                let index = match (index_size, bytes.get(at..at + index_size)) {
                    (1, Some(b)) => u32::from(b[0]),
                    (2, Some(b)) => u32::from(u16::from_le_bytes([b[0], b[1]])),
                    (_, Some(b)) => u32::from_le_bytes([b[0], b[1], b[2], b[3]]),
                    (_, None) => return fail(format!("sparse index {k} lies past its buffer")),
                };
                if index as usize >= count || previous.is_some_and(|p| index <= p) {
                    return fail(format!(
                        "sparse index {k} ({index}) is not increasing or not below the count {count}"
                    ));
                }
                previous = Some(index);
            }
            let values = sparse.values();
            self.range(
                &what,
                "sparse values byteOffset",
                values.offset(),
                n,
                elem,
                &values.view(),
            )?;
        }
        Ok(())
    }

    /// Checks that `count` elements of `elem` bytes from `offset` in `view` (at the view's
    /// stride) lie within the view, and the view within its buffer; returns the absolute
    /// start in the buffer and the stride.
    fn range(
        &self,
        what: &str,
        offset_name: &str,
        offset: usize,
        count: usize,
        elem: usize,
        view: &gltf::buffer::View,
    ) -> Result<(usize, usize)> {
        let v = view.index();
        let stride = view.stride().unwrap_or(elem);
        if stride < elem {
            return Err(Error::format(format!(
                "{what}: byteStride {stride} of buffer view {v} is less than the element size \
                 {elem}"
            )));
        }
        let buffer = view.buffer();
        let buffer_len = buffer
            .length()
            .min(self.buffers.get(buffer.index()).map_or(0, Vec::len));
        let view_end = view.offset().checked_add(view.length());
        if view_end.is_none_or(|end| end > buffer_len) {
            return Err(Error::format(format!(
                "{what}: buffer view {v} (byteOffset {} + byteLength {}) lies past buffer {} \
                 ({buffer_len} bytes)",
                view.offset(),
                view.length(),
                buffer.index()
            )));
        }
        let end = (count - 1)
            .checked_mul(stride)
            .and_then(|x| x.checked_add(elem))
            .and_then(|x| x.checked_add(offset));
        if end.is_none_or(|end| end > view.length()) {
            let span = if stride == elem {
                format!("{count} × {elem} bytes")
            } else {
                format!("{} × {stride} + {elem} bytes", count - 1)
            };
            return Err(Error::format(format!(
                "{what}: {offset_name} {offset} + {span} lies past buffer view {v} ({} bytes)",
                view.length()
            )));
        }
        Ok((view.offset() + offset, stride))
    }
}

/// The triangles a glTF document's JSON declares, for estimating a job before it is read: over
/// the nodes that draw a mesh, its triangle primitives' index counts (position counts where
/// unindexed). Read as plain JSON, before any validation; `None` where it is not JSON.
pub(super) fn declared_triangles(json: &[u8]) -> Option<usize> {
    let doc: serde_json::Value = serde_json::from_slice(json).ok()?;
    let empty = Vec::new();
    let list = |key: &str| doc.get(key).and_then(|v| v.as_array()).unwrap_or(&empty);
    let accessors = list("accessors");
    let count = |index: &serde_json::Value| {
        index
            .as_u64()
            .and_then(|i| accessors.get(i as usize))
            .and_then(|a| a.get("count"))
            .and_then(|c| c.as_u64())
            .unwrap_or(0) as usize
    };
    let triangles = |p: &serde_json::Value| {
        let corners = match p.get("indices") {
            Some(i) => count(i),
            None => p
                .get("attributes")
                .and_then(|a| a.get("POSITION"))
                .map_or(0, count),
        };
        match p.get("mode").and_then(|m| m.as_u64()).unwrap_or(4) {
            4 => corners / 3,
            5 | 6 => corners.saturating_sub(2),
            _ => 0,
        }
    };
    let per_mesh: Vec<usize> = list("meshes")
        .iter()
        .map(|m| {
            m.get("primitives")
                .and_then(|p| p.as_array())
                .map_or(0, |ps| {
                    ps.iter().map(triangles).fold(0, usize::saturating_add)
                })
        })
        .collect();
    Some(
        list("nodes")
            .iter()
            .filter_map(|n| n.get("mesh")?.as_u64())
            .map(|m| per_mesh.get(m as usize).copied().unwrap_or(0))
            .fold(0, usize::saturating_add),
    )
}

fn type_name(t: DataType) -> &'static str {
    match t {
        DataType::I8 => "byte",
        DataType::U8 => "unsigned byte",
        DataType::I16 => "short",
        DataType::U16 => "unsigned short",
        DataType::U32 => "unsigned int",
        DataType::F32 => "float",
    }
}

fn dimensions_name(d: Dimensions) -> &'static str {
    match d {
        Dimensions::Scalar => "SCALAR",
        Dimensions::Vec2 => "VEC2",
        Dimensions::Vec3 => "VEC3",
        Dimensions::Vec4 => "VEC4",
        Dimensions::Mat2 => "MAT2",
        Dimensions::Mat3 => "MAT3",
        Dimensions::Mat4 => "MAT4",
    }
}

/// Strict trees (the glTF specification's rule), not too deep, with finite transforms.
fn check_nodes(doc: &gltf::Document) -> Result<()> {
    let n = doc.nodes().len();
    let mut parent: Vec<Option<usize>> = vec![None; n];
    for node in doc.nodes() {
        for child in node.children() {
            let c = child.index();
            if let Some(p) = parent[c] {
                return Err(Error::format(format!(
                    "node {c} is reached twice (a child of node {p} and of node {}): glTF nodes \
                     must form trees",
                    node.index()
                )));
            }
            parent[c] = Some(node.index());
        }
    }
    for scene in doc.scenes() {
        let mut listed = vec![false; n];
        for root in scene.nodes() {
            let r = root.index();
            if let Some(p) = parent[r] {
                return Err(Error::format(format!(
                    "node {r} is a root of scene {} and also a child of node {p}",
                    scene.index()
                )));
            }
            if std::mem::replace(&mut listed[r], true) {
                return Err(Error::format(format!(
                    "node {r} is listed twice in scene {}",
                    scene.index()
                )));
            }
        }
    }
    // Depths along the (single) parent links; a chain that meets itself is a cycle.
    const UNSEEN: usize = usize::MAX;
    const ON_CHAIN: usize = usize::MAX - 1;
    let mut depth = vec![UNSEEN; n];
    let mut chain = Vec::new();
    for start in 0..n {
        chain.clear();
        let mut k = start;
        let top = loop {
            match depth[k] {
                UNSEEN => {}
                ON_CHAIN => {
                    return Err(Error::format(format!(
                        "node {k} is its own ancestor (the node hierarchy has a cycle)"
                    )))
                }
                d => break d + 1,
            }
            depth[k] = ON_CHAIN;
            chain.push(k);
            match parent[k] {
                Some(p) => k = p,
                None => break 0,
            }
        };
        for (i, &c) in chain.iter().rev().enumerate() {
            depth[c] = top + i;
            if depth[c] > MAX_NODE_DEPTH {
                return Err(Error::format(format!(
                    "node {c} is {} levels deep, more than {MAX_NODE_DEPTH}",
                    depth[c]
                )));
            }
        }
    }
    for node in doc.nodes() {
        let i = node.index();
        match node.transform() {
            gltf::scene::Transform::Matrix { matrix } => {
                if !matrix.iter().flatten().all(|x| x.is_finite()) {
                    return Err(Error::format(format!("node {i}: matrix is not finite")));
                }
            }
            gltf::scene::Transform::Decomposed {
                translation,
                rotation,
                scale,
            } => {
                if !Vec3::from(translation).is_finite() {
                    return Err(Error::format(format!(
                        "node {i}: translation is not finite"
                    )));
                }
                if !Vec3::from(scale).is_finite() {
                    return Err(Error::format(format!("node {i}: scale is not finite")));
                }
                if unit_rotation(rotation).is_none() {
                    return Err(Error::format(format!(
                        "node {i}: rotation {rotation:?} is zero or not finite"
                    )));
                }
            }
        }
    }
    Ok(())
}

/// The unit quaternion of `xyzw`, or `None` for a zero-length or non-finite one.
pub(crate) fn unit_rotation(xyzw: [f32; 4]) -> Option<Quat> {
    Vec4::from_array(xyzw).try_normalize().map(Quat::from_vec4)
}

/// A node's local transform; TRS rotations normalized (validated non-zero by [`validate`]).
pub(crate) fn local_matrix(node: &gltf::Node) -> Mat4 {
    match node.transform() {
        gltf::scene::Transform::Matrix { matrix } => Mat4::from_cols_array_2d(&matrix),
        gltf::scene::Transform::Decomposed {
            translation,
            rotation,
            scale,
        } => Mat4::from_scale_rotation_translation(
            Vec3::from(scale),
            unit_rotation(rotation).unwrap_or(Quat::IDENTITY),
            Vec3::from(translation),
        ),
    }
}

/// Animation channels: an existing node, a known path, and key times and values of the types
/// the crate's reader expects, within their buffers.
fn check_animations(doc: &gltf::Document, check: &Checker) -> Result<()> {
    let json = doc.as_json();
    let node_count = json.nodes.len();
    for (a, anim) in json.animations.iter().enumerate() {
        for (c, ch) in anim.channels.iter().enumerate() {
            let what = format!("animation {a} channel {c}");
            let node = ch.target.node.value();
            if node >= node_count {
                return Err(Error::format(format!(
                    "{what} targets node {node}, but there are {node_count} nodes"
                )));
            }
            use gltf::json::animation::Property;
            let output = match ch.target.path {
                gltf::json::validation::Checked::Valid(Property::Translation)
                | gltf::json::validation::Checked::Valid(Property::Scale) => FLOAT_VEC3,
                gltf::json::validation::Checked::Valid(Property::Rotation) => ROTATIONS,
                // Morph-target weights do not move a skinned character: skipped unread.
                gltf::json::validation::Checked::Valid(Property::MorphTargetWeights) => continue,
                gltf::json::validation::Checked::Invalid => {
                    return Err(Error::format(format!(
                        "{what} animates a path other than translation, rotation, scale or \
                         weights (an extension's?), which aokit cannot follow"
                    )))
                }
            };
            let sampler = anim
                .samplers
                .get(ch.sampler.value())
                .ok_or_else(|| Error::format(format!("{what} names a missing sampler")))?;
            let accessor = |index: gltf::json::Index<gltf::json::Accessor>| {
                doc.accessors()
                    .nth(index.value())
                    .ok_or_else(|| Error::format(format!("{what} names a missing accessor")))
            };
            check.accessor(
                &accessor(sampler.input)?,
                &format!("key times of {what}"),
                FLOAT_SCALAR,
            )?;
            check.accessor(
                &accessor(sampler.output)?,
                &format!("key values of {what}"),
                output,
            )?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use crate::animated::skin::Character;
    use crate::mesh::io::{load_bytes, Format};
    use glam::Vec3;
    use serde_json::{json, Value};

    /// The binary buffer of [`asset`]: one triangle with normals, u16 indices, joints and
    /// weights, and two animation keys (rotations and translations).
    fn bin() -> Vec<u8> {
        let f = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
        let mut b = f(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]); // 0..36 positions
        b.extend(f(&[0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0])); // 36..72 normals
        b.extend([0u16, 1, 2].iter().flat_map(|x| x.to_le_bytes())); // 72..78 indices
        b.extend([0, 0]);
        b.extend([0u8; 12]); // 80..92 joints
        b.extend(f(&[1.0, 0.0, 0.0, 0.0].repeat(3))); // 92..140 weights
        b.extend(f(&[0.0, 1.0])); // 140..148 key times
        b.extend(f(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0])); // 148..180 rotations
        b.extend(f(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0])); // 180..204 translations
        b
    }

    /// A skinned triangle (node 0, skin 0 with joint node 1) animated by one clip; the plain
    /// reader sees a triangle.
    fn asset() -> Value {
        let views: Vec<Value> = [
            (0, 36),
            (36, 36),
            (72, 6),
            (80, 12),
            (92, 48),
            (140, 8),
            (148, 32),
            (180, 24),
        ]
        .iter()
        .map(|&(o, l)| json!({"buffer": 0, "byteOffset": o, "byteLength": l}))
        .collect();
        json!({
            "asset": {"version": "2.0"},
            "scene": 0,
            "scenes": [{"nodes": [0, 1]}],
            "nodes": [{"mesh": 0, "skin": 0}, {"name": "joint"}],
            "skins": [{"joints": [1]}],
            "meshes": [{"primitives": [{
                "attributes": {"POSITION": 0, "NORMAL": 1, "JOINTS_0": 3, "WEIGHTS_0": 4},
                "indices": 2
            }]}],
            "accessors": [
                {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3", "min": [0.0, 0.0, 0.0], "max": [1.0, 1.0, 0.0]},
                {"bufferView": 1, "componentType": 5126, "count": 3, "type": "VEC3"},
                {"bufferView": 2, "componentType": 5123, "count": 3, "type": "SCALAR"},
                {"bufferView": 3, "componentType": 5121, "count": 3, "type": "VEC4"},
                {"bufferView": 4, "componentType": 5126, "count": 3, "type": "VEC4"},
                {"bufferView": 5, "componentType": 5126, "count": 2, "type": "SCALAR"},
                {"bufferView": 6, "componentType": 5126, "count": 2, "type": "VEC4"},
                {"bufferView": 7, "componentType": 5126, "count": 2, "type": "VEC3"}
            ],
            "animations": [{
                "name": "a",
                "samplers": [{"input": 5, "output": 6}, {"input": 5, "output": 7}],
                "channels": [
                    {"sampler": 0, "target": {"node": 1, "path": "rotation"}},
                    {"sampler": 1, "target": {"node": 1, "path": "translation"}}
                ]
            }],
            "bufferViews": views,
            "buffers": [{"byteLength": 204}]
        })
    }

    /// A GLB container of `json` and `bin`.
    fn glb(json: &Value, bin: &[u8]) -> Vec<u8> {
        let mut text = serde_json::to_vec(json).unwrap();
        while !text.len().is_multiple_of(4) {
            text.push(b' ');
        }
        let mut bin = bin.to_vec();
        while !bin.len().is_multiple_of(4) {
            bin.push(0);
        }
        let mut out = b"glTF".to_vec();
        out.extend(2u32.to_le_bytes());
        out.extend(((28 + text.len() + bin.len()) as u32).to_le_bytes());
        out.extend((text.len() as u32).to_le_bytes());
        out.extend(b"JSON");
        out.extend(text);
        out.extend((bin.len() as u32).to_le_bytes());
        out.extend(b"BIN\0");
        out.extend(bin);
        out
    }

    fn scene_error(json: &Value, bin: &[u8]) -> String {
        let e = load_bytes(&glb(json, bin), Format::Glb, None).unwrap_err();
        assert!(!e.message.contains('\n'));
        e.message
    }

    fn character_error(json: &Value, bin: &[u8]) -> String {
        Character::from_bytes(&glb(json, bin), None)
            .unwrap_err()
            .message
    }

    /// Both readers give an error containing every one of `needles`.
    fn both_refuse(json: &Value, bin: &[u8], needles: &[&str]) {
        for (reader, e) in [
            ("scene", scene_error(json, bin)),
            ("character", character_error(json, bin)),
        ] {
            for n in needles {
                assert!(e.contains(n), "{reader}: '{e}' lacks '{n}'");
            }
        }
    }

    /// Only glTF 2 is read: a document saying 1.0 or 3.0 (or needing 3.0) is refused by both
    /// readers rather than read as if it were 2.0; a primitive without indices says so when
    /// its vertex count is not a multiple of three.
    #[test]
    fn other_gltf_versions_are_refused() {
        for (key, version) in [
            ("version", "1.0"),
            ("version", "3.0"),
            ("minVersion", "3.0"),
        ] {
            let mut json = asset();
            json["asset"][key] = version.into();
            both_refuse(
                &json,
                &bin(),
                &[&format!("glTF version {version}"), "glTF 2.x"],
            );
        }
        let mut json = asset();
        json["asset"]["version"] = "2.1".into();
        load_bytes(&glb(&json, &bin()), Format::Glb, None).unwrap();
        let mut json = asset();
        json["meshes"][0]["primitives"][0]
            .as_object_mut()
            .unwrap()
            .remove("indices");
        json["accessors"][0]["count"] = 2.into();
        json["accessors"][1]["count"] = 2.into();
        json["meshes"][0]["primitives"][0]["attributes"]
            .as_object_mut()
            .unwrap()
            .retain(|k, _| k == "POSITION" || k == "NORMAL");
        let e = scene_error(&json, &bin());
        assert!(
            e.contains("2 vertices (no indices) is not a multiple of 3"),
            "{e}"
        );
    }

    #[test]
    fn the_fixture_loads_in_both_readers() {
        let scene = load_bytes(&glb(&asset(), &bin()), Format::Glb, None).unwrap();
        assert_eq!(scene.world_mesh().vertex_count(), 3);
        let c = Character::from_bytes(&glb(&asset(), &bin()), None).unwrap();
        assert_eq!(c.clips[0].channels.len(), 2);
        let posed = c.pose(&c.locals_at(0, 1.0));
        assert_eq!(posed.positions[1], Vec3::new(2.0, 0.0, 0.0));
        // Real files pass the plain reader's validation too.
        for name in ["CesiumMan.glb", "Fox.glb"] {
            let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../../assets/animated")
                .join(name);
            let scene = crate::mesh::io::load(&path).unwrap();
            assert!(scene.world_mesh().vertex_count() > 1000, "{name}");
        }
    }

    /// A rewrite keeps the skins, so the plain reader's bake must not copy bad skin data into
    /// its output: NaN or negative weights, joints beyond the skin, inverse bind matrices that
    /// are not finite are refused naming the file, and nothing is written.
    #[test]
    fn rewrites_refuse_skin_data_they_would_copy_unread() {
        let dir = tempfile::tempdir().unwrap();
        let output = dir.path().join("out.glb");
        let bake = |json: &Value, bin: &[u8]| {
            let input = dir.path().join("in.glb");
            std::fs::write(&input, glb(json, bin)).unwrap();
            let r = crate::mesh::io::add_vertex_occlusion(
                &input,
                &output,
                crate::mesh::io::VertexValues::Grey(&[1.0; 3]),
                None,
                &super::ReferenceRoot::default(),
            );
            (r.map(|_| ()).map_err(|e| e.to_string()), output.exists())
        };
        assert_eq!(bake(&asset(), &bin()), (Ok(()), true));
        std::fs::remove_file(&output).unwrap();
        let weight = |b: &mut Vec<u8>, x: f32| b[92..96].copy_from_slice(&x.to_le_bytes());
        for (x, needle) in [(f32::NAN, "not finite"), (-0.5, "negative")] {
            let mut b = bin();
            weight(&mut b, x);
            let (r, written) = bake(&asset(), &b);
            let e = r.unwrap_err();
            assert!(
                e.contains("in.glb") && e.contains("WEIGHTS_0") && e.contains(needle),
                "{e}"
            );
            assert!(!written);
        }
        let mut b = bin();
        b[80] = 7; // joint 7 of a one-joint skin
        let e = bake(&asset(), &b).0.unwrap_err();
        assert!(e.contains("names joint 7 of skin 0, which has 1"), "{e}");
        // The character reader names it in the file's numbering too (it said joint 65535).
        let e = character_error(&asset(), &b);
        assert!(e.contains("names joint 7 of a skin with 1"), "{e}");
        // Inverse bind matrices with a NaN (appended after the fixture's buffer).
        let mut json = asset();
        let mut b = bin();
        let mut m = [0.0f32; 16];
        m[0] = f32::NAN;
        b.extend(m.iter().flat_map(|x| x.to_le_bytes()));
        json["bufferViews"]
            .as_array_mut()
            .unwrap()
            .push(json!({"buffer": 0, "byteOffset": 204, "byteLength": 64}));
        json["accessors"]
            .as_array_mut()
            .unwrap()
            .push(json!({"bufferView": 8, "componentType": 5126, "count": 1, "type": "MAT4"}));
        json["buffers"][0]["byteLength"] = 268.into();
        json["skins"][0]["inverseBindMatrices"] = 8.into();
        let e = bake(&json, &b).0.unwrap_err();
        assert!(e.contains("inverse bind matrices of skin 0"), "{e}");
        assert!(!output.exists());
    }

    /// A node scaled to 0 on an axis (or a zero matrix) flattens its mesh: refused naming the
    /// object, not baked as zero normals that read open everywhere.
    #[test]
    fn singular_node_transforms_are_refused() {
        for node in [
            json!({"mesh": 0, "scale": [1.0, 1.0, 0.0]}),
            json!({"mesh": 0, "matrix": [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]}),
            json!({"mesh": 0, "scale": [0.0, 0.0, 0.0]}),
        ] {
            let mut json = asset();
            json["nodes"][0] = node.clone();
            let e = scene_error(&json, &bin());
            assert!(e.contains("singular transform"), "{node}: {e}");
        }
        // A small but regular scale is not singular.
        let mut json = asset();
        json["nodes"][0] = json!({"mesh": 0, "scale": [1e-3, 1.0, 1e-3]});
        load_bytes(&glb(&json, &bin()), Format::Glb, None).unwrap();
    }

    #[test]
    fn accessors_past_their_views_are_refused() {
        // Indices past the view read as "no indices" before; normals past it as "no normals".
        let mut j = asset();
        j["accessors"][2]["byteOffset"] = 4096.into();
        both_refuse(
            &j,
            &bin(),
            &[
                "accessor 2 (indices of mesh 0 primitive 0)",
                "byteOffset 4096 + 3 × 2 bytes lies past buffer view 2 (6 bytes)",
            ],
        );
        let mut j = asset();
        j["accessors"][1]["byteOffset"] = 24.into();
        both_refuse(
            &j,
            &bin(),
            &[
                "accessor 1 (NORMAL of mesh 0 primitive 0)",
                "past buffer view 1",
            ],
        );
        let mut j = asset();
        j["accessors"][0]["count"] = 1000.into();
        both_refuse(&j, &bin(), &["accessor 0 (POSITION", "1000 × 12 bytes"]);
        // A view past its buffer.
        let mut j = asset();
        j["bufferViews"][1]["byteLength"] = 100_000.into();
        both_refuse(
            &j,
            &bin(),
            &[
                "accessor 1 (NORMAL",
                "buffer view 1",
                "lies past buffer 0 (204 bytes)",
            ],
        );
        // A stride below the element size panicked the character loader.
        let mut j = asset();
        j["bufferViews"][0]["byteStride"] = 4.into();
        both_refuse(
            &j,
            &bin(),
            &["accessor 0 (POSITION", "byteStride 4", "element size 12"],
        );
    }

    #[test]
    fn float_or_vector_indices_are_refused() {
        let mut j = asset();
        j["accessors"][2]["componentType"] = 5126.into();
        both_refuse(
            &j,
            &bin(),
            &[
                "accessor 2 (indices",
                "float SCALAR is not unsigned byte, short or int SCALAR",
            ],
        );
        let mut j = asset();
        j["accessors"][3]["componentType"] = 5126.into();
        let e = character_error(&j, &bin());
        assert!(
            e.contains("accessor 3 (JOINTS_0") && e.contains("float VEC4"),
            "{e}"
        );
    }

    #[test]
    fn sparse_accessors_are_bounded_and_still_read() {
        // A sparse count of 2^31 asked for 26 GB.
        let mut j = asset();
        j["accessors"][0]["sparse"] = json!({"count": 1u64 << 31,
            "indices": {"bufferView": 2, "componentType": 5123},
            "values": {"bufferView": 1}});
        both_refuse(
            &j,
            &bin(),
            &[
                "accessor 0 (POSITION",
                "sparse count 2147483648 is not between 1 and the accessor count 3",
            ],
        );
        // Sparse-only (no view): the count cannot exceed what the buffers could describe.
        let mut j = asset();
        j["accessors"][0] = json!({"componentType": 5126, "count": 1u64 << 31, "type": "VEC3",
            "min": [0.0, 0.0, 0.0], "max": [1.0, 1.0, 0.0],
            "sparse": {"count": 1, "indices": {"bufferView": 2, "componentType": 5123}, "values": {"bufferView": 1}}});
        both_refuse(
            &j,
            &bin(),
            &[
                "accessor 0 (POSITION",
                "count 2147483648 without a buffer view",
                "204 bytes",
            ],
        );
        // Sparse values past their view.
        let mut j = asset();
        j["accessors"][0]["sparse"] = json!({"count": 3,
            "indices": {"bufferView": 2, "componentType": 5123},
            "values": {"bufferView": 1, "byteOffset": 12}});
        both_refuse(
            &j,
            &bin(),
            &[
                "accessor 0 (POSITION",
                "sparse values byteOffset 12 + 3 × 12 bytes lies past buffer view 1",
            ],
        );
        // Indices that do not increase would silently drop values.
        let mut j = asset();
        j["accessors"][0]["sparse"] = json!({"count": 2,
            "indices": {"bufferView": 5, "componentType": 5125},
            "values": {"bufferView": 1}});
        let mut b = bin();
        b[140..148].copy_from_slice(&[2, 0, 0, 0, 1, 0, 0, 0]);
        both_refuse(
            &j,
            &b,
            &[
                "accessor 0 (POSITION",
                "sparse index 1 (1) is not increasing",
            ],
        );
        // A well-formed sparse accessor still works: vertex 2 moves to the first normal's
        // value (0, 0, 1), its index being the third u16 of the indices view.
        let mut j = asset();
        j["accessors"][0]["sparse"] = json!({"count": 1,
            "indices": {"bufferView": 2, "byteOffset": 4, "componentType": 5123},
            "values": {"bufferView": 1}});
        let m = load_bytes(&glb(&j, &bin()), Format::Glb, None)
            .unwrap()
            .world_mesh();
        assert_eq!(m.positions[2], Vec3::Z);
    }

    #[test]
    fn nodes_must_form_strict_trees() {
        // Node 2 under both 0 and 1: a DAG whose paths multiply.
        let mut j = asset();
        j["nodes"] = json!([{"children": [2]}, {"children": [2]}, {"mesh": 0}]);
        j["scenes"] = json!([{"nodes": [0, 1]}]);
        j["skins"] = json!([{"joints": [2]}]);
        j["animations"] = json!([]);
        let e = scene_error(&j, &bin());
        assert!(e.contains("node 2 is reached twice"), "{e}");
        let e = character_error(&j, &bin());
        assert!(e.contains("node 2 is reached twice"), "{e}");
        // A scene root that is also a child.
        let mut j = asset();
        j["nodes"][0]["children"] = json!([1]);
        both_refuse(
            &j,
            &bin(),
            &["node 1 is a root of scene 0 and also a child of node 0"],
        );
        // A cycle, with and without a scene.
        for scenes in [json!([{"nodes": []}]), Value::Null] {
            let mut j = asset();
            j["nodes"][0]["children"] = json!([1]);
            j["nodes"][1]["children"] = json!([0]);
            j["scenes"] = scenes.clone();
            if scenes.is_null() {
                j.as_object_mut().unwrap().remove("scenes");
                j.as_object_mut().unwrap().remove("scene");
            } else {
                j["scene"] = 0.into();
            }
            both_refuse(&j, &bin(), &["its own ancestor", "cycle"]);
        }
        // Too deep a chain.
        let mut j = asset();
        let mut nodes: Vec<Value> = (0..300).map(|i| json!({"children": [i + 1]})).collect();
        nodes.push(json!({"mesh": 0}));
        j["nodes"] = nodes.into();
        j["scenes"] = json!([{"nodes": [0]}]);
        j["skins"] = json!([{"joints": [300]}]);
        j["animations"] = json!([]);
        both_refuse(&j, &bin(), &["levels deep, more than 256"]);
    }

    #[test]
    fn far_world_positions_are_refused_naming_the_node() {
        for (key, value) in [
            ("translation", json!([1e38, 0.0, 0.0])),
            ("scale", json!([1e38, 1.0, 1.0])),
            (
                "matrix",
                json!([
                    1e38, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0
                ]),
            ),
        ] {
            let mut j = asset();
            j["nodes"][0][key] = value;
            let e = scene_error(&j, &bin());
            assert!(
                e.contains("node 0") && e.contains("beyond ±1e9"),
                "{key}: {e}"
            );
        }
        // The character: a joint's rest translation or an animation key that far.
        let mut j = asset();
        j["nodes"][1]["translation"] = json!([1e20, 0.0, 0.0]);
        let e = character_error(&j, &bin());
        assert!(
            e.contains("joint 0 (node 1)") && e.contains("beyond ±1e9"),
            "{e}"
        );
        let mut b = bin();
        b[192..196].copy_from_slice(&1e25f32.to_le_bytes());
        let e = character_error(&asset(), &b);
        assert!(
            e.contains("joint 0 (node 1)") && e.contains("beyond ±1e9"),
            "{e}"
        );
    }

    #[test]
    fn zero_rotations_are_refused_and_others_normalized() {
        let mut j = asset();
        j["nodes"][1]["rotation"] = json!([0.0, 0.0, 0.0, 0.0]);
        both_refuse(
            &j,
            &bin(),
            &["node 1: rotation [0.0, 0.0, 0.0, 0.0] is zero or not finite"],
        );
        // A non-unit rotation is normalized: 90° about z, stored with length 2.
        let mut j = asset();
        j["nodes"][0]["rotation"] =
            json!([0.0, 0.0, std::f64::consts::SQRT_2, std::f64::consts::SQRT_2]);
        let m = load_bytes(&glb(&j, &bin()), Format::Glb, None)
            .unwrap()
            .world_mesh();
        assert!(
            (m.positions[1] - Vec3::Y).length() < 1e-6,
            "{}",
            m.positions[1]
        );
        // An animation key of zero length.
        let mut b = bin();
        b[176..180].copy_from_slice(&0f32.to_le_bytes());
        let e = character_error(&asset(), &b);
        assert!(
            e.contains("animation 0 ('a') channel 0") && e.contains("rotation key 1"),
            "{e}"
        );
    }

    #[test]
    fn animation_targets_are_checked() {
        // An extension's path, which the crate unwraps.
        let mut j = asset();
        j["animations"][0]["channels"][0]["target"]["path"] = "pointer".into();
        let e = character_error(&j, &bin());
        assert!(
            e.contains("animation 0 channel 0") && e.contains("path other than"),
            "{e}"
        );
        // A missing node, which the crate does not check either.
        let mut j = asset();
        j["animations"][0]["channels"][1]["target"]["node"] = 99.into();
        let e = character_error(&j, &bin());
        assert!(e.contains("animation 0 channel 1 targets node 99"), "{e}");
        // Morph-target weights are skipped unread, whatever their accessor holds.
        let mut j = asset();
        j["animations"][0]["samplers"][1]["output"] = 2.into();
        j["animations"][0]["channels"][1]["target"]["path"] = "weights".into();
        let c = Character::from_bytes(&glb(&j, &bin()), None).unwrap();
        assert_eq!(c.clips[0].channels.len(), 1);
        // And the plain reader ignores animations altogether.
        let mut j = asset();
        j["animations"][0]["channels"][0]["target"]["path"] = "pointer".into();
        assert!(load_bytes(&glb(&j, &bin()), Format::Glb, None).is_ok());
    }

    #[test]
    fn external_buffers_must_be_regular_files_long_enough() {
        use base64::Engine;
        let dir = tempfile::tempdir().unwrap();
        let with_uri = |uri: &str| {
            let mut j = asset();
            j["buffers"][0]["uri"] = uri.into();
            serde_json::to_vec(&j).unwrap()
        };
        let gltf_error = |uri: &str| {
            let e = load_bytes(&with_uri(uri), Format::Gltf, Some(dir.path()))
                .unwrap_err()
                .message;
            let c = Character::from_bytes(&with_uri(uri), Some(dir.path()))
                .unwrap_err()
                .message;
            (e, c)
        };
        std::fs::create_dir(dir.path().join("sub")).unwrap();
        let fifo = dir.path().join("fifo");
        let made = std::process::Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .is_ok_and(|s| s.success());
        // (`/dev/zero` lies outside the default root: see `references_stay_inside_their_root`.)
        let mut cases = vec!["sub"];
        if made {
            cases.push("fifo");
        }
        for uri in cases {
            let (e, c) = gltf_error(uri);
            for m in [e, c] {
                assert!(
                    m.contains("buffer 0") && m.contains("is not a regular file"),
                    "{uri}: {m}"
                );
            }
        }
        std::fs::write(dir.path().join("short.bin"), [0u8; 10]).unwrap();
        let (e, c) = gltf_error("short.bin");
        for m in [e, c] {
            assert!(m.contains("10 bytes, fewer than the byteLength 204"), "{m}");
        }
        // Relative, percent-decoded, longer than byteLength (only byteLength is read); and a
        // data URI.
        let mut long = bin();
        long.extend([7u8; 1000]);
        std::fs::write(dir.path().join("my file.bin"), &long).unwrap();
        let scene = load_bytes(&with_uri("my%20file.bin"), Format::Gltf, Some(dir.path())).unwrap();
        assert_eq!(scene.world_mesh().vertex_count(), 3);
        let doc = gltf::Gltf::from_slice(&with_uri("my%20file.bin")).unwrap();
        let buffers = super::resolve_buffers(
            &doc.document,
            Some(dir.path()),
            &super::ReferenceRoot::default(),
            None,
        )
        .unwrap();
        assert_eq!(buffers[0].len(), 204);
        let data = format!(
            "data:application/octet-stream;base64,{}",
            base64::engine::general_purpose::STANDARD.encode(bin())
        );
        assert!(Character::from_bytes(&with_uri(&data), None).is_ok());
        // An image that names a device, when its texture is rewritten.
        let mut j = asset();
        j["buffers"][0]["uri"] = data.into();
        j["images"] = json!([{"uri": "/dev/zero"}]);
        let input = dir.path().join("in.gltf");
        std::fs::write(&input, serde_json::to_vec(&j).unwrap()).unwrap();
        let e = crate::mesh::io::add_occlusion_texture(
            &input,
            &dir.path().join("out.glb"),
            &[1.0; 4],
            2,
            0,
            false,
            // Anywhere: the device check, not the root's, is under test.
            &super::ReferenceRoot::Anywhere,
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("in.gltf") && e.contains("is not a regular file"),
            "{e}"
        );
    }
}
