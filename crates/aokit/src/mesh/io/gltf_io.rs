//! glTF 2.0 reader (`.gltf` with external or embedded buffers, and `.glb`, through the `gltf`
//! crate) and writer.
//!
//! Reading: the default scene (else the first, else every root node) is walked with node
//! transforms composed, and with the `extras` flag `{"aokit": {"occluder": false}}` inherited
//! down the tree (a node's own flag overrides its parent's): such instances receive but do not
//! occlude other objects, as a scene file's `"occluder": false`; each triangle primitive becomes one [`Instance`] in walk order, so
//! per-vertex results are the primitives' vertices concatenated in that order. Strips and fans
//! are converted to triangles; points and lines are skipped and counted. The document is first
//! validated by [`super::gltf_check`] (accessors, buffers, node trees, transforms): node
//! rotations that are not unit length are normalized, zero or non-finite ones refused, and an
//! instance whose world-space positions lie beyond [`crate::mesh::MAX_COORDINATE`] is refused
//! naming its node.
//!
//! Writing: one mesh in world space (the scene's transforms applied) with `POSITION`, `NORMAL`,
//! `COLOR_0` (visibility as linear grey floats, exact, which viewers multiply into the base
//! colour). No application-specific `_VISIBILITY` attribute: the `gltf` crate, a common reader,
//! rejects such semantics, and `COLOR_0` already holds the exact float.
//!
//! Rewriting ([`add_vertex_occlusion`], [`add_occlusion_texture`]): the input's JSON is edited
//! as the file holds it, never through the `gltf` crate's typed model, so every extension,
//! extra and value aokit does not change comes back verbatim (no defaults added, integers kept
//! integers), `extensionsUsed` and `extensionsRequired` included. What changes: the buffers are
//! merged into one (their `name`s and `extras` go with them), images by URI are embedded, new
//! accessors, views, images, samplers and textures are appended, and a replaced
//! `occlusionTexture` keeps its `strength`, extras and extensions but not a
//! `KHR_texture_transform` (the bake is in the untransformed UV set).

use super::{gltf_check, ReferenceRoot};
use crate::error::{Error, Result};
use crate::mesh::{Mesh, MeshStats};
use crate::scene::{Instance, Scene};
use glam::{Affine3A, Mat4, Vec2, Vec3};
use gltf::mesh::Mode;
use std::path::Path;

/// A node reached by the scene walk, with its world transform and inherited occluder flag.
struct Placed<'a> {
    node: gltf::Node<'a>,
    world: Mat4,
    occluder: bool,
    receiver: bool,
}

/// The nodes of the default scene (else the first, else every root node) in the order the
/// reader makes instances of their primitives: depth first, children in order. The writers
/// that put results back into the document walk it the same way.
fn walk(doc: &gltf::Document) -> Result<Vec<Placed<'_>>> {
    // The node graph is a forest of strict trees (validated), so each node is walked once.
    let roots: Vec<gltf::Node> = match doc.default_scene().or_else(|| doc.scenes().next()) {
        Some(scene) => scene.nodes().collect(),
        None => {
            let mut is_child = vec![false; doc.nodes().len()];
            for n in doc.nodes() {
                for c in n.children() {
                    is_child[c.index()] = true;
                }
            }
            doc.nodes().filter(|n| !is_child[n.index()]).collect()
        }
    };
    let mut placed = Vec::new();
    let mut stack: Vec<(gltf::Node, Mat4, NodeFlags)> = roots
        .into_iter()
        .rev()
        .map(|n| (n, Mat4::IDENTITY, NodeFlags::default()))
        .collect();
    while let Some((node, parent, inherited)) = stack.pop() {
        let world = parent * gltf_check::local_matrix(&node);
        let own = node_flags(&node)?;
        let flags = NodeFlags {
            occluder: own.occluder.or(inherited.occluder),
            receiver: own.receiver.or(inherited.receiver),
        };
        if !world.is_finite() {
            return Err(Error::format(format!(
                "node {} has a non-finite world transform",
                node.index()
            )));
        }
        for child in node.children().collect::<Vec<_>>().into_iter().rev() {
            stack.push((child, world, flags));
        }
        placed.push(Placed {
            node,
            world,
            occluder: flags.occluder.unwrap_or(true),
            receiver: flags.receiver.unwrap_or(true),
        });
    }
    Ok(placed)
}

/// Whether the reader makes an instance of a primitive of this mode (triangles, strips and
/// fans; points and lines are skipped).
fn is_triangles(mode: Mode) -> bool {
    matches!(
        mode,
        Mode::Triangles | Mode::TriangleStrip | Mode::TriangleFan
    )
}

pub(super) fn read_gltf(
    bytes: &[u8],
    base: Option<&Path>,
    root: &ReferenceRoot,
    uv_set: usize,
) -> Result<Scene> {
    let loaded = gltf_check::load(bytes, base, root, gltf_check::Purpose::Scene { uv_set })?;
    let (doc, buffers) = (&loaded.doc, &loaded.buffers);
    // glTF is +Y up by definition (glTF 2.0, "Coordinate System and Units").
    let mut out = Scene::default();
    out.up = Some(Vec3::Y);
    out.stats.normals_from_file = true;
    let mut skipped_primitives = 0;
    for Placed {
        node,
        world,
        occluder,
        receiver,
    } in walk(doc)?
    {
        if let Some(mesh) = node.mesh() {
            for prim in mesh.primitives() {
                let name = format!(
                    "{}/{}",
                    node.name()
                        .or(mesh.name())
                        .map(str::to_string)
                        .unwrap_or_else(|| format!("node{}", node.index())),
                    prim.index()
                );
                let Some((m, s)) = read_primitive(&prim, buffers, uv_set).map_err(|e| {
                    Error::format(format!(
                        "mesh {} primitive {}: {}",
                        mesh.index(),
                        prim.index(),
                        e.message
                    ))
                })?
                else {
                    skipped_primitives += 1;
                    continue;
                };
                let transform = Affine3A::from_mat4(world);
                // Positions far out (a translation or scale of 1e38) would overflow later, in
                // the BVH: refuse them here, naming the node.
                let placed: Vec<Vec3> = m
                    .positions
                    .iter()
                    .map(|&p| transform.transform_point3(p))
                    .collect();
                crate::mesh::check_coordinates(&placed).map_err(|e| {
                    Error::format(format!(
                        "node {} (mesh {} primitive {}) in world space: {}",
                        node.index(),
                        mesh.index(),
                        prim.index(),
                        e.message
                    ))
                })?;
                out.stats.merge(&s);
                out.instances_mut().push(Instance {
                    name,
                    mesh: std::sync::Arc::new(m),
                    transform,
                    occluder,
                    receiver,
                    precomputed: Vec::new(),
                });
            }
        }
    }
    if out.instances().is_empty() {
        return Err(Error::format(if skipped_primitives > 0 {
            "no triangle primitives (only points or lines)"
        } else {
            "no meshes in the scene"
        }));
    }
    Ok(out)
}

/// A node's `extras.aokit` flags, each unset where the node says nothing (then inherited).
#[derive(Debug, Clone, Copy, Default)]
struct NodeFlags {
    occluder: Option<bool>,
    receiver: Option<bool>,
}

/// The node's `extras.aokit` flags: `{"aokit": {"occluder": false}}` makes its meshes, and those
/// of its descendants that do not say otherwise, receivers only; `"receiver": false` occluders
/// only. Other keys under `aokit` are refused rather than ignored.
fn node_flags(node: &gltf::Node) -> Result<NodeFlags> {
    let mut flags = NodeFlags::default();
    let Some(raw) = node.extras().as_ref() else {
        return Ok(flags);
    };
    let bad = |what: String| Error::format(format!("node {} extras: {what}", node.index()));
    let value: serde_json::Value =
        serde_json::from_str(raw.get()).map_err(|e| bad(format!("not JSON ({e})")))?;
    let Some(aokit) = value.get("aokit") else {
        return Ok(flags); // other tools' extras
    };
    let map = aokit
        .as_object()
        .ok_or_else(|| bad("'aokit' must be an object".into()))?;
    for (key, v) in map {
        let slot = match key.as_str() {
            "occluder" => &mut flags.occluder,
            "receiver" => &mut flags.receiver,
            other => {
                return Err(bad(format!(
                    "unknown key 'aokit.{other}' (aokit reads 'occluder' and 'receiver')"
                )))
            }
        };
        *slot = Some(
            v.as_bool()
                .ok_or_else(|| bad(format!("aokit.{key} must be true or false, got {v}")))?,
        );
    }
    Ok(flags)
}

/// Reads `accessor`'s data through `read`, which the validation pass guarantees to succeed for
/// a present accessor; a `None` then would be a silent "absent", so it is an error.
fn present<T>(
    accessor: Option<gltf::Accessor>,
    role: &str,
    read: impl FnOnce() -> Option<T>,
) -> Result<Option<T>> {
    match accessor {
        None => Ok(None),
        Some(a) => read().map(Some).ok_or_else(|| {
            Error::format(format!("accessor {} ({role}) cannot be read", a.index()))
        }),
    }
}

fn read_primitive(
    prim: &gltf::Primitive,
    buffers: &[Vec<u8>],
    uv_set: usize,
) -> Result<Option<(Mesh, MeshStats)>> {
    use gltf::mesh::Semantic;
    let mode = prim.mode();
    if !is_triangles(mode) {
        return Ok(None);
    }
    let reader = prim.reader(|b| buffers.get(b.index()).map(|d| &d[..]));
    let positions: Vec<Vec3> = present(prim.get(&Semantic::Positions), "POSITION", || {
        reader.read_positions()
    })?
    .ok_or_else(|| Error::format("no POSITION attribute"))?
    .map(Vec3::from)
    .collect();
    let normals: Option<Vec<Vec3>> = present(prim.get(&Semantic::Normals), "NORMAL", || {
        reader.read_normals()
    })?
    .map(|it| it.map(Vec3::from).collect());
    let uvs: Option<Vec<Vec2>> = present(
        prim.get(&Semantic::TexCoords(uv_set as u32)),
        "TEXCOORD",
        || reader.read_tex_coords(uv_set as u32),
    )?
    .map(|it| it.into_f32().map(Vec2::from).collect());
    let indexed = prim.indices().is_some();
    let indices: Vec<u32> = match present(prim.indices(), "indices", || reader.read_indices())? {
        Some(it) => it.into_u32().collect(),
        None => (0..positions.len() as u32).collect(),
    };
    let counted = if indexed {
        "indices"
    } else {
        "vertices (no indices)"
    };
    let triangles: Vec<[u32; 3]> = match mode {
        Mode::Triangles => {
            if !indices.len().is_multiple_of(3) {
                return Err(Error::format(format!(
                    "{} {counted} is not a multiple of 3",
                    indices.len()
                )));
            }
            indices
                .chunks_exact(3)
                .map(|c| [c[0], c[1], c[2]])
                .collect()
        }
        Mode::TriangleStrip => (2..indices.len())
            .map(|i| {
                if i % 2 == 0 {
                    [indices[i - 2], indices[i - 1], indices[i]]
                } else {
                    [indices[i - 1], indices[i - 2], indices[i]]
                }
            })
            .collect(),
        _ => (2..indices.len())
            .map(|i| [indices[0], indices[i - 1], indices[i]])
            .collect(),
    };
    Mesh::from_parts(positions, triangles, normals, uvs).map(Some)
}

/// glTF buffer-view targets.
const ARRAY_BUFFER: u32 = 34962;
const ELEMENT_ARRAY_BUFFER: u32 = 34963;

fn f32_bytes(values: impl IntoIterator<Item = f32>) -> Vec<u8> {
    values.into_iter().flat_map(f32::to_le_bytes).collect()
}

fn u32_bytes(values: impl IntoIterator<Item = u32>) -> Vec<u8> {
    values.into_iter().flat_map(u32::to_le_bytes).collect()
}

/// The `bufferViews` of one buffer: `((offset, length), target)` each.
fn buffer_views_json(views: &[((usize, usize), Option<u32>)]) -> Vec<serde_json::Value> {
    views
        .iter()
        .map(|&((off, len), target)| {
            let mut v = serde_json::json!({"buffer": 0, "byteOffset": off, "byteLength": len});
            if let Some(t) = target {
                v["target"] = t.into();
            }
            v
        })
        .collect()
}

/// A unit normal for every vertex: unused vertices carry a zero one, which glTF forbids.
fn unit_normals(mesh: &Mesh) -> impl Iterator<Item = f32> + '_ {
    mesh.normals
        .iter()
        .flat_map(|&n| if n == Vec3::ZERO { Vec3::Y } else { n }.to_array())
}

/// Writes `mesh` with per-vertex visibility as a `.glb` (binary) or `.gltf` (JSON with the buffer
/// embedded as a data URI), chosen by the extension of `path`.
pub fn write_gltf(path: &Path, mesh: &Mesh, visibility: &[f32]) -> Result<()> {
    super::check_values(visibility, mesh.vertex_count())?;
    let grey: Vec<Vec3> = visibility.iter().map(|&v| Vec3::splat(v)).collect();
    write_gltf_rgb(path, mesh, &grey)
}

/// Writes `mesh` with one linear RGB colour per vertex in `COLOR_0` (clamped to [0, 1], as
/// glTF's float colours are), `.glb` or `.gltf` by the extension of `path`.
pub fn write_gltf_rgb(path: &Path, mesh: &Mesh, rgb: &[Vec3]) -> Result<()> {
    if rgb.len() != mesh.vertex_count() || rgb.iter().any(|c| !c.is_finite()) {
        return Err(Error::parameter(
            "one finite RGB value per vertex is needed",
        ));
    }
    super::ply::check_finite_geometry(mesh)?;
    let binary = path
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("glb"));
    let n = mesh.vertex_count();
    let mut bin: Vec<u8> = Vec::with_capacity(n * 36 + mesh.triangles.len() * 12);
    let views = [
        (
            push_aligned(
                &mut bin,
                &f32_bytes(mesh.positions.iter().flat_map(|p| p.to_array())),
            ),
            Some(ARRAY_BUFFER),
        ),
        (
            push_aligned(&mut bin, &f32_bytes(unit_normals(mesh))),
            Some(ARRAY_BUFFER),
        ),
        (
            push_aligned(
                &mut bin,
                &f32_bytes(
                    rgb.iter()
                        .flat_map(|c| c.clamp(Vec3::ZERO, Vec3::ONE).to_array()),
                ),
            ),
            Some(ARRAY_BUFFER),
        ),
        (
            push_aligned(
                &mut bin,
                &u32_bytes(mesh.triangles.iter().flatten().copied()),
            ),
            Some(ELEMENT_ARRAY_BUFFER),
        ),
    ];
    let total = bin.len();
    let (lo, hi) = mesh.bounds();
    let buffer_views = buffer_views_json(&views);
    let buffer = if binary {
        serde_json::json!({"byteLength": total})
    } else {
        use base64::Engine;
        serde_json::json!({
            "byteLength": total,
            "uri": format!("data:application/octet-stream;base64,{}", base64::engine::general_purpose::STANDARD.encode(&bin)),
        })
    };
    let json = serde_json::json!({
        "asset": {"version": "2.0", "generator": format!("aokit {}", env!("CARGO_PKG_VERSION"))},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0, "name": "aokit"}],
        "meshes": [{"primitives": [{
            "attributes": {"POSITION": 0, "NORMAL": 1, "COLOR_0": 2},
            "indices": 3,
            "mode": 4
        }]}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": n, "type": "VEC3",
             "min": lo.to_array(), "max": hi.to_array()},
            {"bufferView": 1, "componentType": 5126, "count": n, "type": "VEC3"},
            {"bufferView": 2, "componentType": 5126, "count": n, "type": "VEC3"},
            {"bufferView": 3, "componentType": 5125, "count": mesh.triangles.len() * 3, "type": "SCALAR"}
        ],
        "bufferViews": buffer_views,
        "buffers": [buffer],
    });
    super::write_atomic(path, |w| {
        if binary {
            write_glb(w, &json, &bin)
        } else {
            w.write_all(&serde_json::to_vec(&json).expect("JSON of plain values serializes"))
        }
    })
}

/// A GLB file's bytes: `json` and `bin` in the container (for generated test assets and corpora).
pub fn glb_bytes(json: &serde_json::Value, bin: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    write_glb(&mut out, json, bin).expect("writing to memory does not fail");
    out
}

/// The GLB container: a JSON chunk and one binary chunk, each padded to 4 bytes.
fn write_glb(
    w: &mut dyn std::io::Write,
    json: &serde_json::Value,
    bin: &[u8],
) -> std::io::Result<()> {
    let text = serde_json::to_vec(json).expect("JSON of plain values serializes");
    let json_len = text.len().div_ceil(4) * 4;
    let bin_len = bin.len().div_ceil(4) * 4;
    let total_len = 12 + 8 + json_len + if bin.is_empty() { 0 } else { 8 + bin_len };
    w.write_all(b"glTF")?;
    w.write_all(&2u32.to_le_bytes())?;
    w.write_all(&(total_len as u32).to_le_bytes())?;
    w.write_all(&(json_len as u32).to_le_bytes())?;
    w.write_all(b"JSON")?;
    w.write_all(&text)?;
    w.write_all(&vec![b' '; json_len - text.len()])?;
    if !bin.is_empty() {
        w.write_all(&(bin_len as u32).to_le_bytes())?;
        w.write_all(b"BIN\0")?;
        w.write_all(bin)?;
        w.write_all(&vec![0u8; bin_len - bin.len()])?;
    }
    Ok(())
}

/// Appends `bytes` to `bin` at a 4-byte boundary and returns `(offset, length)`.
fn push_aligned(bin: &mut Vec<u8>, bytes: &[u8]) -> (usize, usize) {
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let off = bin.len();
    bin.extend_from_slice(bytes);
    (off, bytes.len())
}

/// Writes `mesh` (with corner UVs) as a new GLB whose material's `occlusionTexture` is the PNG
/// `occlusion_png` (R channel, 1 = unoccluded). Vertices are split where a position carries
/// several UVs (glTF attributes are per vertex). The texture's sampler clamps to the edge, or
/// with `repeat` repeats (glTF's default wrap, REPEAT 10497), as UVs outside `[0, 1]` that were
/// baked wrapped into one tile need.
pub fn write_textured_glb(
    path: &Path,
    mesh: &Mesh,
    occlusion_png: &[u8],
    repeat: bool,
) -> Result<()> {
    let uvs = mesh
        .corner_uvs
        .as_ref()
        .ok_or_else(|| Error::parameter("a textured GLB needs texture coordinates"))?;
    super::ply::check_finite_geometry(mesh)?;
    if uvs.iter().flatten().any(|uv| !uv.is_finite()) {
        return Err(Error::parameter(
            "refusing to write non-finite texture coordinates",
        ));
    }
    let mut index_of: std::collections::HashMap<(u32, [u32; 2]), u32> =
        std::collections::HashMap::new();
    let (mut pos, mut nrm, mut tex, mut indices) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for (t, corner) in mesh.triangles.iter().zip(uvs) {
        for k in 0..3 {
            let key = (t[k], corner[k].to_array().map(f32::to_bits));
            let next = pos.len() as u32;
            let i = *index_of.entry(key).or_insert_with(|| {
                pos.push(mesh.positions[t[k] as usize]);
                let n = mesh.normals[t[k] as usize];
                nrm.push(if n == Vec3::ZERO { Vec3::Y } else { n });
                tex.push(corner[k]);
                next
            });
            indices.push(i);
        }
    }
    let mut bin = Vec::new();
    let views = [
        (
            push_aligned(&mut bin, &f32_bytes(pos.iter().flat_map(|p| p.to_array()))),
            Some(ARRAY_BUFFER),
        ),
        (
            push_aligned(&mut bin, &f32_bytes(nrm.iter().flat_map(|p| p.to_array()))),
            Some(ARRAY_BUFFER),
        ),
        (
            push_aligned(&mut bin, &f32_bytes(tex.iter().flat_map(|p| p.to_array()))),
            Some(ARRAY_BUFFER),
        ),
        (
            push_aligned(&mut bin, &u32_bytes(indices.iter().copied())),
            Some(ELEMENT_ARRAY_BUFFER),
        ),
        (push_aligned(&mut bin, occlusion_png), None),
    ];
    let buffer_views = buffer_views_json(&views);
    let (lo, hi) = crate::mesh::bounds_of(&pos);
    // CLAMP_TO_EDGE or REPEAT.
    let wrap = if repeat { 10497 } else { 33071 };
    let json = serde_json::json!({
        "asset": {"version": "2.0", "generator": format!("aokit {}", env!("CARGO_PKG_VERSION"))},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0, "name": "aokit"}],
        "meshes": [{"primitives": [{
            "attributes": {"POSITION": 0, "NORMAL": 1, "TEXCOORD_0": 2},
            "indices": 3,
            "material": 0,
            "mode": 4
        }]}],
        "materials": [{
            "name": "aokit ambient occlusion",
            "pbrMetallicRoughness": {"baseColorFactor": [1.0, 1.0, 1.0, 1.0], "metallicFactor": 0.0, "roughnessFactor": 1.0},
            "occlusionTexture": {"index": 0, "texCoord": 0}
        }],
        "textures": [{"sampler": 0, "source": 0}],
        "samplers": [{"magFilter": 9729, "minFilter": 9987, "wrapS": wrap, "wrapT": wrap}],
        "images": [{"bufferView": 4, "mimeType": "image/png", "name": "occlusion"}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": pos.len(), "type": "VEC3", "min": lo.to_array(), "max": hi.to_array()},
            {"bufferView": 1, "componentType": 5126, "count": pos.len(), "type": "VEC3"},
            {"bufferView": 2, "componentType": 5126, "count": pos.len(), "type": "VEC2"},
            {"bufferView": 3, "componentType": 5125, "count": indices.len(), "type": "SCALAR"}
        ],
        "bufferViews": buffer_views,
        "buffers": [{"byteLength": bin.len()}],
    });
    super::write_atomic(path, |w| write_glb(w, &json, &bin))
}

/// What [`add_occlusion_texture`] did to the materials.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct OcclusionSummary {
    /// Materials that got the texture.
    pub materials: usize,
    /// Of those, how many had an occlusion texture before (replaced).
    pub replaced: usize,
    /// Of those, how many had the AO written into the R channel of their ORM texture.
    pub packed_orm: usize,
}

/// Rewrites the glTF asset `input` as a GLB at `output` with the AO bake (`size × size`
/// visibility values, row 0 at the top) as every used material's `occlusionTexture` (reading UV
/// set `uv_set`), keeping everything else: nodes, meshes, materials, textures and images
/// (external and data-URI images are embedded, all buffers merged into the one GLB buffer).
/// Primitives without a material get a default one. With `pack_orm`, a material whose
/// `metallicRoughnessTexture` reads the same UV set gets the AO in that image's R channel
/// (resampled bilinearly to its resolution, G and B kept) as one ORM texture for both slots.
pub fn add_occlusion_texture(
    input: &Path,
    output: &Path,
    ao: &[f32],
    size: u32,
    uv_set: usize,
    pack_orm: bool,
    root: &ReferenceRoot,
) -> Result<OcclusionSummary> {
    let occlusion_png = super::encode_png_gray8(size, size, ao)?;
    let Rewrite {
        mut root,
        mut bin,
        mut views,
    } = Rewrite::open(input, root)?;
    let (off, len) = push_aligned(&mut bin, &occlusion_png);
    views.push(serde_json::json!({"buffer": 0, "byteOffset": off, "byteLength": len}));
    let view = views.len() - 1;
    let push = |root: &mut serde_json::Value, key: &str, item: serde_json::Value| -> usize {
        if !root[key].is_array() {
            root[key] = serde_json::json!([]);
        }
        let arr = root[key].as_array_mut().unwrap();
        arr.push(item);
        arr.len() - 1
    };
    let image = push(
        &mut root,
        "images",
        serde_json::json!({"bufferView": view, "mimeType": "image/png", "name": "aokit occlusion"}),
    );
    // No wrapS/wrapT: glTF's default, REPEAT, so UVs outside [0, 1] baked wrapped into one
    // tile read what was baked for them.
    let sampler = push(
        &mut root,
        "samplers",
        serde_json::json!({"magFilter": 9729, "minFilter": 9987}),
    );
    let texture = push(
        &mut root,
        "textures",
        serde_json::json!({"sampler": sampler, "source": image}),
    );
    // Every material a primitive uses gets the texture; primitives without one get a default.
    let mut used = std::collections::BTreeSet::new();
    let mut default_material = None;
    let mesh_count = root["meshes"].as_array().map_or(0, Vec::len);
    for m in 0..mesh_count {
        let prim_count = root["meshes"][m]["primitives"]
            .as_array()
            .map_or(0, Vec::len);
        for p in 0..prim_count {
            let mat = match root["meshes"][m]["primitives"][p]["material"].as_u64() {
                Some(i) => i as usize,
                None => *default_material.get_or_insert_with(|| {
                    push(&mut root, "materials", serde_json::json!({"name": "aokit default", "pbrMetallicRoughness": {"metallicFactor": 0.0}}))
                }),
            };
            root["meshes"][m]["primitives"][p]["material"] = mat.into();
            used.insert(mat);
        }
    }
    let mut summary = OcclusionSummary {
        materials: used.len(),
        ..Default::default()
    };
    // ORM textures already rebuilt with AO, by original texture index.
    let mut packed: std::collections::HashMap<u64, usize> = std::collections::HashMap::new();
    for &m in &used {
        if root["materials"][m].get("occlusionTexture").is_some() {
            summary.replaced += 1;
        }
        let mr = root["materials"][m]["pbrMetallicRoughness"]["metallicRoughnessTexture"].clone();
        let orm_texture = match (pack_orm, mr["index"].as_u64()) {
            // A transformed ORM texture is not in the bake's UV layout: it keeps its image.
            (true, Some(t))
                if mr["texCoord"].as_u64().unwrap_or(0) as usize == uv_set
                    && mr["extensions"].get("KHR_texture_transform").is_none() =>
            {
                let new = match packed.get(&t) {
                    Some(&n) => n,
                    None => {
                        let n =
                            pack_ao_into_orm(&mut root, &mut bin, &mut views, t as usize, ao, size)
                                .map_err(|e| e.with_path(input))?;
                        packed.insert(t, n);
                        n
                    }
                };
                summary.packed_orm += 1;
                root["materials"][m]["pbrMetallicRoughness"]["metallicRoughnessTexture"]["index"] =
                    new.into();
                Some(new)
            }
            _ => None,
        };
        // A replaced occlusion texture keeps the material's `strength` and extras (the
        // artist's), not its texture transform (the bake is in the untransformed UV set).
        let mut occlusion =
            serde_json::json!({"index": orm_texture.unwrap_or(texture), "texCoord": uv_set});
        let old = &root["materials"][m]["occlusionTexture"];
        for key in ["strength", "extras"] {
            if let Some(v) = old.get(key) {
                occlusion[key] = v.clone();
            }
        }
        if let Some(ext) = old.get("extensions").and_then(|e| e.as_object()) {
            let kept: serde_json::Map<String, serde_json::Value> = ext
                .iter()
                .filter(|(k, _)| *k != "KHR_texture_transform")
                .map(|(k, v)| (k.clone(), v.clone()))
                .collect();
            if !kept.is_empty() {
                occlusion["extensions"] = kept.into();
            }
        }
        root["materials"][m]["occlusionTexture"] = occlusion;
    }
    Rewrite { root, bin, views }.finish(output)?;
    Ok(summary)
}

/// The document's JSON as the file holds it (a `.gltf`, or a GLB's JSON chunk), not as the
/// `gltf` crate models it: its typed document drops extensions and extras it has no type for
/// (`KHR_materials_specular`, vendor extensions) and writes defaults back (`alphaMode`,
/// `doubleSided`, sampler wraps, integers as floats), so a rewrite edits this value instead and
/// every member it does not touch comes back verbatim.
fn raw_json(bytes: &[u8]) -> Result<serde_json::Value> {
    let json: std::borrow::Cow<[u8]> = if bytes.starts_with(b"glTF") {
        gltf::Glb::from_slice(bytes)
            .map_err(|e| Error::format(format!("malformed GLB: {e}")))?
            .json
    } else {
        bytes.into()
    };
    let root: serde_json::Value = serde_json::from_slice(&json)
        .map_err(|e| Error::format(format!("malformed glTF JSON: {e}")))?;
    if !root.is_object() {
        return Err(Error::format("glTF JSON is not an object"));
    }
    Ok(root)
}

/// A glTF document being extended: its JSON, with every buffer merged into one binary buffer
/// and every image moved into it, so that new accessors and images can be appended.
struct Rewrite {
    root: serde_json::Value,
    bin: Vec<u8>,
    views: Vec<serde_json::Value>,
}

impl Rewrite {
    /// Reads `input` (`.gltf` with its files inside `root`, or `.glb`) with the readers'
    /// checks.
    fn open(input: &Path, root: &ReferenceRoot) -> Result<Rewrite> {
        let bytes = std::fs::read(input).map_err(|e| Error::io(input, &e))?;
        let gltf = gltf_check::parse(&bytes).map_err(|e| e.with_path(input))?;
        // Resolved with the readers' checks (regular files, at most byteLength bytes read).
        let buffers = gltf_check::resolve_buffers(&gltf.document, input.parent(), root, gltf.blob)
            .map_err(|e| e.with_path(input))?;
        Self::new(&bytes, &gltf.document, &buffers, input, root)
    }

    /// The document `doc` parsed from `bytes` (the file `input`), with its resolved `buffers`
    /// (images by URI are read relative to `input`'s folder, inside `root`).
    fn new(
        bytes: &[u8],
        doc: &gltf::Document,
        buffers: &[Vec<u8>],
        input: &Path,
        refs: &ReferenceRoot,
    ) -> Result<Rewrite> {
        // The skins are carried over unread by the scene reader: checked here, for every
        // rewrite.
        gltf_check::check_kept_skins(doc, buffers).map_err(|e| e.with_path(input))?;
        let base = input.parent();
        let mut root = raw_json(bytes).map_err(|e| e.with_path(input))?;
        let mut bin: Vec<u8> = Vec::new();
        let mut buffer_offset = Vec::new();
        for b in buffers {
            // 16-byte boundaries keep every accessor's component alignment.
            while !bin.len().is_multiple_of(16) {
                bin.push(0);
            }
            buffer_offset.push(bin.len());
            bin.extend_from_slice(b);
        }
        let views = root
            .get_mut("bufferViews")
            .and_then(|v| v.as_array_mut())
            .map(std::mem::take)
            .unwrap_or_default();
        let mut views: Vec<serde_json::Value> = views
            .into_iter()
            .map(|mut v| {
                let b = v["buffer"].as_u64().unwrap_or(0) as usize;
                let off = v["byteOffset"].as_u64().unwrap_or(0) as usize
                    + buffer_offset.get(b).copied().unwrap_or(0);
                v["buffer"] = 0.into();
                v["byteOffset"] = off.into();
                v
            })
            .collect();
        // Images stored by URI (files beside the input, or data URIs) move into the buffer.
        // (`get_mut`, not indexing: indexing a missing key would insert a null.)
        if let Some(images) = root.get_mut("images").and_then(|i| i.as_array_mut()) {
            for img in images.iter_mut() {
                let Some(uri) = img.get("uri").and_then(|u| u.as_str()).map(str::to_string) else {
                    continue;
                };
                // Files must be regular files (not a device or a FIFO), as for buffers.
                let data = gltf_check::read_uri(&uri, base.or(Some(Path::new("."))), refs, None)
                    .map_err(|m| Error::format(format!("image: {m}")).with_path(input))?;
                let mime = match uri.strip_prefix("data:") {
                    Some(rest) => rest
                        .split([';', ','])
                        .next()
                        .filter(|m| !m.is_empty())
                        .unwrap_or("image/png")
                        .to_string(),
                    None => {
                        let lower = uri.to_ascii_lowercase();
                        if lower.ends_with(".jpg") || lower.ends_with(".jpeg") {
                            "image/jpeg".to_string()
                        } else {
                            "image/png".to_string()
                        }
                    }
                };
                let (off, len) = push_aligned(&mut bin, &data);
                views.push(serde_json::json!({"buffer": 0, "byteOffset": off, "byteLength": len}));
                let obj = img.as_object_mut().expect("an image is an object");
                obj.remove("uri");
                obj.insert("bufferView".into(), (views.len() - 1).into());
                obj.insert("mimeType".into(), mime.into());
            }
        }
        Ok(Rewrite { root, bin, views })
    }

    /// Appends `bytes` as a new buffer view (of `target`, if any); returns its index.
    fn push_view(&mut self, bytes: &[u8], target: Option<u32>) -> usize {
        let (off, len) = push_aligned(&mut self.bin, bytes);
        let mut view = serde_json::json!({"buffer": 0, "byteOffset": off, "byteLength": len});
        if let Some(t) = target {
            view["target"] = t.into();
        }
        self.views.push(view);
        self.views.len() - 1
    }

    /// Appends `item` to the top-level array `key`; returns its index.
    fn push(&mut self, key: &str, item: serde_json::Value) -> usize {
        if !self.root[key].is_array() {
            self.root[key] = serde_json::json!([]);
        }
        let arr = self.root[key].as_array_mut().expect("made an array");
        arr.push(item);
        arr.len() - 1
    }

    /// Writes the document: a GLB, or for a `.gltf` path a JSON file with the buffer as a
    /// data URI (one self-contained file either way).
    fn finish(mut self, output: &Path) -> Result<()> {
        let text = output
            .extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| e.eq_ignore_ascii_case("gltf"));
        self.root["bufferViews"] = std::mem::take(&mut self.views).into();
        self.root["buffers"] = if text {
            use base64::Engine;
            serde_json::json!([{
                "byteLength": self.bin.len(),
                "uri": format!("data:application/octet-stream;base64,{}", base64::engine::general_purpose::STANDARD.encode(&self.bin)),
            }])
        } else {
            serde_json::json!([{"byteLength": self.bin.len()}])
        };
        let (root, bin) = (self.root, self.bin);
        super::write_atomic(output, |w| {
            if text {
                w.write_all(&serde_json::to_vec(&root).expect("JSON of plain values serializes"))
            } else {
                write_glb(w, &root, &bin)
            }
        })
    }
}

/// Per-vertex values to put back into a glTF document, one slice per instance of the scene
/// the reader made of it (its triangle primitives in walk order, each in its own vertex order).
pub enum VertexValues<'a> {
    /// One value per vertex (visibility or occlusion).
    Grey(&'a [f32]),
    /// One linear RGB colour per vertex (environment-lit radiance).
    Rgb(&'a [Vec3]),
}

/// What [`add_vertex_occlusion`] wrote.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct VertexAoSummary {
    /// Primitives given the attribute.
    pub primitives: usize,
    /// The attribute names used (`COLOR_0` where a primitive had none, else `_AO`, or the one
    /// asked for).
    pub attributes: std::collections::BTreeSet<String>,
    /// Meshes copied because several nodes instance them and their AO differs per instance.
    pub meshes_copied: usize,
    /// Primitives whose existing attribute of the asked-for name was replaced.
    pub replaced: usize,
}

/// Refuses a vertex attribute name aokit may not write: `COLOR_n`, or an application-specific
/// name starting with `_` (glTF 2.0, "Meshes").
pub fn check_attribute_name(name: &str) -> Result<()> {
    let color = name
        .strip_prefix("COLOR_")
        .is_some_and(|n| !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()));
    let application = name.starts_with('_') && name.len() > 1;
    if !(color || application) {
        return Err(Error::parameter(format!(
            "attribute '{name}' is neither COLOR_n nor an application-specific name starting with '_' (glTF 2.0, Meshes)"
        )));
    }
    Ok(())
}

/// Rewrites the glTF document `input` into `output` with everything kept — nodes, meshes,
/// materials, textures, skins, animations, extras — and per-vertex AO added to every triangle
/// primitive the scene walk reaches, in the primitive's own vertex order: as `COLOR_0` (VEC3
/// float, grey or RGB) where the primitive has no `COLOR_0`, else as `_AO` (SCALAR float for
/// grey, VEC3 for RGB); `attribute` names another (`COLOR_n`, or an application-specific name
/// starting with `_`). `values` holds one entry per vertex of the scene loaded from `input`,
/// instances concatenated in walk order (as [`crate::scene::Scene::world_mesh`] orders them).
///
/// A mesh instanced by several nodes has one AO per instance, but a glTF attribute belongs to
/// the mesh: each further node gets its own copy of the mesh (sharing every other accessor), so
/// every instance keeps its own AO. Each primitive gets its own accessor, also where primitives
/// share their vertex accessors.
pub fn add_vertex_occlusion(
    input: &Path,
    output: &Path,
    values: VertexValues,
    attribute: Option<&str>,
    root: &ReferenceRoot,
) -> Result<VertexAoSummary> {
    if let Some(name) = attribute {
        check_attribute_name(name)?;
    }
    let bytes = std::fs::read(input).map_err(|e| Error::io(input, &e))?;
    let loaded = gltf_check::load(
        &bytes,
        input.parent(),
        root,
        gltf_check::Purpose::Scene { uv_set: 0 },
    )
    .map_err(|e| e.with_path(input))?;
    let doc = &loaded.doc;
    // The instances in the reader's order: (node, mesh, primitive, vertex count).
    let mut instances = Vec::new();
    for placed in walk(doc).map_err(|e| e.with_path(input))? {
        if let Some(mesh) = placed.node.mesh() {
            for prim in mesh.primitives().filter(|p| is_triangles(p.mode())) {
                let count = prim
                    .get(&gltf::mesh::Semantic::Positions)
                    .map_or(0, |a| a.count());
                instances.push((placed.node.index(), mesh.index(), prim.index(), count));
            }
        }
    }
    let total: usize = instances.iter().map(|i| i.3).sum();
    let given = match values {
        VertexValues::Grey(v) => v.len(),
        VertexValues::Rgb(v) => v.len(),
    };
    let finite = match values {
        VertexValues::Grey(v) => v.iter().all(|x| x.is_finite()),
        VertexValues::Rgb(v) => v.iter().all(|x| x.is_finite()),
    };
    if given != total || !finite {
        return Err(Error::parameter(format!(
            "{given} values for the {total} vertices of {}'s triangle primitives (or some not finite)",
            input.display()
        )));
    }
    // The validated document, read once, is also the one rewritten.
    let mut rewrite = Rewrite::new(&bytes, doc, &loaded.buffers, input, root)?;
    let mut summary = VertexAoSummary::default();
    // Which output mesh each node draws: the first node of a mesh keeps it, later ones get a
    // copy made before any attribute was added.
    let originals: Vec<serde_json::Value> = rewrite.root["meshes"]
        .as_array()
        .cloned()
        .unwrap_or_default();
    let mut owner: std::collections::HashMap<usize, usize> = std::collections::HashMap::new();
    let mut target: std::collections::HashMap<usize, usize> = std::collections::HashMap::new();
    for &(node, mesh, _, _) in &instances {
        if target.contains_key(&node) {
            continue;
        }
        let out = match owner.get(&mesh) {
            None => {
                owner.insert(mesh, node);
                mesh
            }
            Some(_) => {
                summary.meshes_copied += 1;
                let copy = rewrite.push("meshes", originals[mesh].clone());
                rewrite.root["nodes"][node]["mesh"] = copy.into();
                copy
            }
        };
        target.insert(node, out);
    }
    let mut start = 0;
    for &(node, _, prim, count) in &instances {
        let range = start..start + count;
        start += count;
        let mesh = target[&node];
        let attrs = &rewrite.root["meshes"][mesh]["primitives"][prim]["attributes"];
        let name = match attribute {
            Some(n) => n.to_string(),
            None if attrs.get("COLOR_0").is_none() => "COLOR_0".to_string(),
            None => "_AO".to_string(),
        };
        summary.replaced += attrs.get(&name).is_some() as usize;
        let rgb = name.starts_with("COLOR_") || matches!(values, VertexValues::Rgb(_));
        let data: Vec<f32> = match values {
            VertexValues::Grey(v) if rgb => v[range].iter().flat_map(|&x| [x; 3]).collect(),
            VertexValues::Grey(v) => v[range].to_vec(),
            // Colours are clamped to [0, 1], as glTF's float colours are.
            VertexValues::Rgb(v) => v[range]
                .iter()
                .flat_map(|c| c.clamp(Vec3::ZERO, Vec3::ONE).to_array())
                .collect(),
        };
        let view = rewrite.push_view(&f32_bytes(data.iter().copied()), Some(ARRAY_BUFFER));
        let accessor = rewrite.push(
            "accessors",
            serde_json::json!({"bufferView": view, "componentType": 5126, "count": count,
                "type": if rgb { "VEC3" } else { "SCALAR" }, "name": "aokit occlusion"}),
        );
        rewrite.root["meshes"][mesh]["primitives"][prim]["attributes"][&name] = accessor.into();
        summary.primitives += 1;
        summary.attributes.insert(name);
    }
    rewrite.finish(output)?;
    Ok(summary)
}

/// Decodes texture `t`'s image (embedded by now), writes the AO into its R channel and adds the
/// result as a new image and texture (same sampler); returns the new texture's index.
fn pack_ao_into_orm(
    root: &mut serde_json::Value,
    bin: &mut Vec<u8>,
    views: &mut Vec<serde_json::Value>,
    t: usize,
    ao: &[f32],
    size: u32,
) -> Result<usize> {
    let source = root["textures"][t]["source"]
        .as_u64()
        .ok_or_else(|| Error::format(format!("texture {t} has no image")))?
        as usize;
    let view = root["images"][source]["bufferView"]
        .as_u64()
        .ok_or_else(|| Error::format(format!("image {source} has no data")))?
        as usize;
    let entry = views
        .get(view)
        .ok_or_else(|| Error::format(format!("image {source} names a missing buffer view")))?;
    let off = entry["byteOffset"].as_u64().unwrap_or(0) as usize;
    let len = entry["byteLength"].as_u64().unwrap_or(0) as usize;
    let bytes = off
        .checked_add(len)
        .and_then(|end| bin.get(off..end))
        .ok_or_else(|| Error::format(format!("image {source} lies outside its buffer")))?;
    let mut img = image::load_from_memory(bytes)
        .map_err(|e| Error::format(format!("ORM image {source}: {e}")))?
        .to_rgb8();
    let (w, h) = img.dimensions();
    for (x, y, px) in img.enumerate_pixels_mut() {
        let u = (x as f32 + 0.5) / w as f32;
        let v = (y as f32 + 0.5) / h as f32;
        px.0[0] = super::ply::unit_to_u8(bilinear(ao, size, u, v));
    }
    let mut png = Vec::new();
    img.write_with_encoder(image::codecs::png::PngEncoder::new(&mut png))
        .map_err(|e| Error::format(e.to_string()))?;
    let (off, len) = push_aligned(bin, &png);
    views.push(serde_json::json!({"buffer": 0, "byteOffset": off, "byteLength": len}));
    let images = root["images"].as_array_mut().expect("images exist");
    images.push(serde_json::json!({"bufferView": views.len() - 1, "mimeType": "image/png", "name": "aokit ORM"}));
    let new_image = images.len() - 1;
    let mut tex = serde_json::json!({"source": new_image});
    if let Some(s) = root["textures"][t].get("sampler") {
        tex["sampler"] = s.clone();
    }
    let textures = root["textures"].as_array_mut().expect("textures exist");
    textures.push(tex);
    Ok(textures.len() - 1)
}

/// Bilinear look-up of a `size × size` texel grid at `(u, v)`, clamped at the border.
fn bilinear(values: &[f32], size: u32, u: f32, v: f32) -> f32 {
    let n = size as usize;
    let x = (u * size as f32 - 0.5).clamp(0.0, (n - 1) as f32);
    let y = (v * size as f32 - 0.5).clamp(0.0, (n - 1) as f32);
    let (x0, y0) = (x.floor() as usize, y.floor() as usize);
    let (x1, y1) = ((x0 + 1).min(n - 1), (y0 + 1).min(n - 1));
    let (fx, fy) = (x - x0 as f32, y - y0 as f32);
    let at = |x: usize, y: usize| values[y * n + x];
    (at(x0, y0) * (1.0 - fx) + at(x1, y0) * fx) * (1.0 - fy)
        + (at(x0, y1) * (1.0 - fx) + at(x1, y1) * fx) * fy
}

/// What a glTF file holds beyond its triangles, for `aokit info`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GltfSummary {
    pub nodes: usize,
    pub meshes: usize,
    pub primitives: usize,
    pub materials: usize,
    pub textures: usize,
    /// Texture-coordinate sets: one more than the highest `TEXCOORD_n` of any primitive.
    pub uv_sets: usize,
    pub skins: usize,
    /// Per animation: its name (or `animation N`) and its duration in seconds, from its
    /// samplers' input ranges.
    pub animations: Vec<(String, f32)>,
    pub generator: Option<String>,
}

/// Summarizes the glTF document in `bytes` (validated as the mesh reader validates it).
pub fn gltf_summary(
    bytes: &[u8],
    base: Option<&Path>,
    root: &ReferenceRoot,
) -> Result<GltfSummary> {
    let loaded = std::panic::catch_unwind(|| {
        gltf_check::load(bytes, base, root, gltf_check::Purpose::Scene { uv_set: 0 })
    })
    .unwrap_or_else(|_| Err(Error::format("malformed glTF (the parser gave up)")))?;
    let doc = &loaded.doc;
    let mut s = GltfSummary {
        nodes: doc.nodes().len(),
        meshes: doc.meshes().len(),
        materials: doc.materials().len(),
        textures: doc.textures().len(),
        skins: doc.skins().len(),
        generator: doc.as_json().asset.generator.clone(),
        ..Default::default()
    };
    for mesh in doc.meshes() {
        for prim in mesh.primitives() {
            s.primitives += 1;
            for (semantic, _) in prim.attributes() {
                if let gltf::Semantic::TexCoords(n) = semantic {
                    s.uv_sets = s.uv_sets.max(n as usize + 1);
                }
            }
        }
    }
    for anim in doc.animations() {
        let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
        for channel in anim.channels() {
            let input = channel.sampler().input();
            if let (Some(min), Some(max)) = (input.min(), input.max()) {
                let first = |v: &gltf::json::Value| {
                    v.as_array()
                        .and_then(|a| a.first())
                        .and_then(|x| x.as_f64())
                        .map(|x| x as f32)
                };
                if let (Some(a), Some(b)) = (first(&min), first(&max)) {
                    lo = lo.min(a);
                    hi = hi.max(b);
                }
            }
        }
        let name = anim
            .name()
            .map(str::to_string)
            .unwrap_or_else(|| format!("animation{}", anim.index()));
        s.animations
            .push((name, if hi >= lo { hi - lo } else { 0.0 }));
    }
    Ok(s)
}
