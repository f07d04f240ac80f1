//! The conformance matrix: every registered method, on every receiver kind it declares, on a
//! corpus of asset classes, judged against the reference on the same receivers.
//!
//! Each class is named by what breaks AO methods (see [`corpus`]); each cell is one method's
//! default parameters on one class and one receiver kind. The cell's error is the RMSE against a
//! high-sample reference with the reference's own noise removed, `sqrt(max(0, rmse² − e²))`,
//! where `e` is the truth's own RMS error, measured as the RMSE between two truths of
//! independent seeds over √2 — so that the verdict does not depend on how many rays the truth
//! used. It passes when that error is within the tolerance the method
//! declares for the receiver kind ([`crate::method::Conformance`]); a method that declares none
//! fails. A cell over its tolerance but within a known limit the method lists (the class, the
//! kind and the error measured when the limit was recorded, with a margin of a quarter) is a
//! known limit; anything else fails. Methods join through the registry, so a new method cannot
//! ship unjudged.
//!
//! Receivers: the scene's vertices; points on the surface — the texels of the class's UV layout
//! where it has one (wrapped into [0, 1]² as `bake --texture` does; 48² quick, 128² full), else
//! triangle centroids with interpolated normals standing for texels; the pixels of a camera framing the scene. Inter-object methods
//! (fields, grids) are judged against the reference of other objects only, on classes of
//! several objects; image-space methods against the reference cut at their default radius (a
//! tenth of the scene's diagonal).

use crate::error::Result;
use crate::eval::classes::Half;
use crate::eval::compare::reference_truth;
use crate::eval::metrics::error_stats;
use crate::mesh::shapes::{box_mesh, plane_grid, uv_sphere};
use crate::mesh::{Mesh, MeshStats};
use crate::method::{no_progress, MethodInfo, Params, Progress, ReceiverKind, Receivers};
use crate::methods::reference::OccluderSet;
use crate::raster::Camera;
use crate::registry;
use crate::scene::Scene;
use glam::{Affine3A, Quat, Vec3};
use std::time::Instant;

/// One asset class of the corpus: a scene and what it tests.
pub struct AssetClass {
    pub name: String,
    /// What about it breaks methods.
    pub breaks: String,
    pub scene: Scene,
}

/// How big the corpus and its reference are: `Quick` for tests and CI, `Full` for benchmarks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Size {
    Quick,
    Full,
}

impl Size {
    fn reference_samples(self) -> u32 {
        match self {
            Size::Quick => 1024,
            Size::Full => 4096,
        }
    }

    /// Texture side for classes judged on texels.
    fn texture(self) -> u32 {
        match self {
            Size::Quick => 48,
            Size::Full => 128,
        }
    }

    fn image(self) -> (u32, u32) {
        match self {
            Size::Quick => (96, 72),
            Size::Full => (320, 240),
        }
    }
}

use crate::assets::{BUNNY_OBJ, SPOT_OBJ, TEAPOT_OBJ};

fn obj(bytes: &[u8]) -> Result<Mesh> {
    let scene = crate::mesh::io::load_bytes(bytes, crate::mesh::io::Format::Obj, None)?;
    Ok(scene.world_mesh())
}

pub(crate) fn transformed(mesh: &Mesh, t: Affine3A) -> Result<Mesh> {
    let positions = mesh
        .positions
        .iter()
        .map(|&p| t.transform_point3(p))
        .collect();
    Ok(Mesh::from_parts(positions, mesh.triangles.clone(), None, None)?.0)
}

/// Triangles with one vertex each per face, so every face keeps its own flat normal: sharp
/// creases, as CAD exports have them.
fn faceted(positions: &[Vec3], triangles: &[[u32; 3]]) -> Result<Mesh> {
    let mut p = Vec::with_capacity(triangles.len() * 3);
    let mut t = Vec::with_capacity(triangles.len());
    for tri in triangles {
        let base = p.len() as u32;
        p.extend(tri.map(|i| positions[i as usize]));
        t.push([base, base + 1, base + 2]);
    }
    Ok(Mesh::from_parts(p, t, None, None)?.0)
}

/// An L-shaped bracket extruded along z, faceted: a concave 90° crease along its inside corner,
/// long thin triangles on its faces (aspect ratio up to 15) and caps split into slivers.
fn bracket() -> Result<Mesh> {
    let profile = [
        (0.0f32, 0.0f32),
        (2.0, 0.0),
        (2.0, 0.2),
        (0.2, 0.2),
        (0.2, 1.5),
        (0.0, 1.5),
    ];
    let depth = 3.0;
    let n = profile.len() as u32;
    let mut positions = Vec::new();
    for &(x, y) in &profile {
        positions.push(Vec3::new(x, y, 0.0));
    }
    for &(x, y) in &profile {
        positions.push(Vec3::new(x, y, depth));
    }
    let mut triangles = Vec::new();
    // The profile runs counter-clockwise seen from +z: each side quad faces outwards.
    for i in 0..n {
        let j = (i + 1) % n;
        triangles.push([i, j, j + n]);
        triangles.push([i, j + n, i + n]);
    }
    // Caps: the L as two rectangles, fanned from their corners into slivers.
    for [a, b, c, d] in [[0u32, 1, 2, 3], [0, 3, 4, 5]] {
        triangles.push([a + n, b + n, c + n]);
        triangles.push([a + n, c + n, d + n]);
        triangles.push([a, c, b]);
        triangles.push([a, d, c]);
    }
    faceted(&positions, &triangles)
}

/// A torus of `major × minor` quads (each split into two triangles), as quad-dominant modelling
/// meshes are: regular rings, a self-occluding inner side.
fn torus(big: f32, small: f32, major: u32, minor: u32) -> Result<Mesh> {
    let mut positions = Vec::new();
    for i in 0..major {
        let u = i as f32 / major as f32 * std::f32::consts::TAU;
        for j in 0..minor {
            let v = j as f32 / minor as f32 * std::f32::consts::TAU;
            let r = big + small * v.cos();
            positions.push(Vec3::new(r * u.cos(), small * v.sin(), r * u.sin()));
        }
    }
    let idx = |i: u32, j: u32| (i % major) * minor + (j % minor);
    let mut triangles = Vec::new();
    for i in 0..major {
        for j in 0..minor {
            let (a, b, c, d) = (idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1));
            triangles.push([a, c, b]);
            triangles.push([a, d, c]);
        }
    }
    Ok(Mesh::from_parts(positions, triangles, None, None)?.0)
}

/// A GLB of a torus in two primitives with a material each and two UV sets: `TEXCOORD_0`
/// collapsed to a point (no area: a loader or baker that reads set 0 finds nothing to bake),
/// `TEXCOORD_1` the real layout, each half in its own side of the texture.
fn two_material_glb() -> Vec<u8> {
    let (major, minor, big, small) = (32u32, 16u32, 1.0f32, 0.35f32);
    let mut bin: Vec<u8> = Vec::new();
    let (mut views, mut accessors, mut primitives) = (Vec::new(), Vec::new(), Vec::new());
    let mut push = |bytes: Vec<u8>, accessor: serde_json::Value| -> usize {
        views.push(
            serde_json::json!({"buffer": 0, "byteOffset": bin.len(), "byteLength": bytes.len()}),
        );
        bin.extend(bytes);
        let mut a = accessor;
        a["bufferView"] = (views.len() - 1).into();
        accessors.push(a);
        accessors.len() - 1
    };
    let f32s = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
    for half in 0..2u32 {
        let cols = major / 2 + 1;
        let (mut pos, mut uv0, mut uv1, mut idx) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
        for i in 0..cols {
            let s = i as f32 / (cols - 1) as f32;
            let u = (half as f32 + s) * std::f32::consts::PI;
            for j in 0..=minor {
                let t = j as f32 / minor as f32;
                let v = t * std::f32::consts::TAU;
                let r = big + small * v.cos();
                let p = Vec3::new(r * u.cos(), small * v.sin(), r * u.sin());
                (lo, hi) = (lo.min(p), hi.max(p));
                pos.extend(p.to_array());
                uv0.extend([0.25f32, 0.25]);
                uv1.extend([0.02 + 0.5 * half as f32 + 0.46 * s, 0.02 + 0.96 * t]);
            }
        }
        for i in 0..cols - 1 {
            for j in 0..minor {
                let at = |a: u32, b: u32| a * (minor + 1) + b;
                let (a, b, c, d) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
                idx.extend([a, c, b, a, d, c]);
            }
        }
        let count = pos.len() / 3;
        let position = push(
            f32s(&pos),
            serde_json::json!({"componentType": 5126, "count": count, "type": "VEC3",
                "min": lo.to_array(), "max": hi.to_array()}),
        );
        let set0 = push(
            f32s(&uv0),
            serde_json::json!({"componentType": 5126, "count": count, "type": "VEC2"}),
        );
        let set1 = push(
            f32s(&uv1),
            serde_json::json!({"componentType": 5126, "count": count, "type": "VEC2"}),
        );
        let indices = push(
            idx.iter().flat_map(|x| x.to_le_bytes()).collect(),
            serde_json::json!({"componentType": 5125, "count": idx.len(), "type": "SCALAR"}),
        );
        primitives.push(serde_json::json!({
            "attributes": {"POSITION": position, "TEXCOORD_0": set0, "TEXCOORD_1": set1},
            "indices": indices, "material": half,
        }));
    }
    let json = serde_json::json!({
        "asset": {"version": "2.0"},
        "buffers": [{"byteLength": bin.len()}],
        "bufferViews": views, "accessors": accessors,
        "materials": [{"name": "front"}, {"name": "back"}],
        "meshes": [{"primitives": primitives}],
        "nodes": [{"mesh": 0}], "scenes": [{"nodes": [0]}], "scene": 0,
    });
    crate::mesh::io::glb_bytes(&json, &bin)
}

/// The corpus the matrix judges: the classes below, built by code from generators and the
/// three shipped meshes (the bunny, spot and the teapot), each of one member, then the
/// reporting members of the classes of [`crate::eval::classes`] (whose tuning members are
/// [`tuning_corpus`]). Classes whose meshes carry a UV layout are judged on texels (see [`run`]).
pub fn corpus() -> Result<Vec<AssetClass>> {
    let mut classes = single_member_classes()?;
    classes.extend(members(Half::Report)?);
    Ok(classes)
}

/// The tuning members of [`crate::eval::classes`], as classes of the matrix: what parameters,
/// tolerances and known limits are chosen on (`aokit bench conformance --tuning`).
pub fn tuning_corpus() -> Result<Vec<AssetClass>> {
    members(Half::Tune)
}

fn members(half: Half) -> Result<Vec<AssetClass>> {
    Ok(crate::eval::classes::members(half)?
        .into_iter()
        .map(|m| AssetClass {
            name: m.class.into(),
            breaks: m.breaks.into(),
            scene: m.scene,
        })
        .collect())
}

fn single_member_classes() -> Result<Vec<AssetClass>> {
    let spot = obj(SPOT_OBJ)?;
    let teapot = obj(TEAPOT_OBJ)?;
    // A range scan, simplified for the matrix's run time: irregular triangles, holes in its
    // base, Y-up as scanned.
    let bunny = obj(BUNNY_OBJ)?.simplified(8000)?;
    let tiled = {
        // Spot's UV layout moved to UDIM tile 1003 (two tiles to the right), as layouts are
        // that keep one tile per material or per part.
        let mut m = spot.clone();
        if let Some(uvs) = m.corner_uvs.as_mut() {
            for uv in uvs.iter_mut().flatten() {
                uv.x += 2.0;
            }
        }
        m
    };
    let two_materials = crate::mesh::io::load_bytes_with(
        &two_material_glb(),
        crate::mesh::io::Format::Glb,
        None,
        &crate::mesh::io::LoadOptions {
            uv_set: 1,
            ..Default::default()
        },
    )?;
    let one = |name: &str, breaks: &str, mesh: Mesh| AssetClass {
        name: name.into(),
        breaks: breaks.into(),
        scene: Scene::from_mesh(mesh, MeshStats::default()),
    };
    let head = {
        // A closed head with eyes and a mouth bag inside it, as characters ship them.
        let mut parts = vec![uv_sphere(Vec3::ZERO, 1.0, 24, 48)];
        parts.push(uv_sphere(Vec3::new(-0.35, 0.2, 0.7), 0.15, 8, 16));
        parts.push(uv_sphere(Vec3::new(0.35, 0.2, 0.7), 0.15, 8, 16));
        parts.push(box_mesh(
            Vec3::new(-0.3, -0.5, 0.3),
            Vec3::new(0.3, -0.3, 0.8),
            false,
        ));
        Scene::from_meshes(parts).world_mesh()
    };
    let ground = Scene::from_meshes(vec![
        plane_grid(Vec3::ZERO, 3.0, 12),
        uv_sphere(Vec3::new(-1.2, 0.5, 0.0), 0.5, 12, 24),
        box_mesh(Vec3::new(0.4, 0.0, -0.4), Vec3::new(1.2, 0.8, 0.4), false),
        transformed(
            &torus(0.5, 0.18, 24, 12)?,
            Affine3A::from_translation(Vec3::new(0.0, 0.18, 1.3)),
        )?,
    ]);
    Ok(vec![
        one(
            "z-up",
            "Z-up scan (the Stanford bunny turned from Y-up): methods or defaults that assume +Y is up, scan triangulation and holes",
            transformed(
                &bunny,
                Affine3A::from_quat(Quat::from_rotation_x(std::f32::consts::FRAC_PI_2)),
            )?,
        ),
        one(
            "cad-part",
            "CAD part: sharp creases (flat normals per face), a concave 90° crease, long thin triangles",
            bracket()?,
        ),
        one(
            "hidden-interior",
            "character-like head with eyes and a mouth bag inside it: receivers enclosed by other surfaces",
            head,
        ),
        one(
            "quad-dominant",
            "quad-modelled torus: regular quads split in two, a self-occluding inner ring",
            torus(1.0, 0.35, 32, 16)?,
        ),
        one(
            "open-shell",
            "the teapot: open boundaries, single-sided thin shells, intersecting parts",
            teapot,
        ),
        AssetClass {
            name: "rigid-objects".into(),
            breaks: "several closed objects near each other, no ground: what inter-object methods are for".into(),
            scene: Scene::from_meshes(vec![
                uv_sphere(Vec3::new(-0.7, 0.0, 0.0), 0.5, 12, 24),
                box_mesh(Vec3::new(0.0, -0.4, -0.4), Vec3::new(0.8, 0.4, 0.4), false),
                transformed(
                    &torus(0.45, 0.15, 24, 12)?,
                    Affine3A::from_translation(Vec3::new(0.0, 0.75, 0.0)),
                )?,
            ]),
        },
        AssetClass {
            name: "ground-plane".into(),
            breaks: "objects standing on a ground plane: contact, a receiver as large as the scene, several objects".into(),
            scene: ground,
        },
        one(
            "tiled-uvs",
            "spot with its UV layout in UDIM tile 1003 (u in [2, 3]): texels of a layout outside [0, 1], wrapped",
            tiled,
        ),
        AssetClass {
            name: "multi-material".into(),
            breaks: "a glTF torus in two primitives with a material each, baked on its second UV set (the first has no area)".into(),
            scene: two_materials,
        },
        one(
            "far-from-origin",
            "spot moved 2000 of its sizes from the origin: offsets and epsilons that scale with position",
            transformed(
                &spot,
                Affine3A::from_translation(Vec3::new(2000.0, 500.0, -1000.0)),
            )?,
        ),
    ])
}

/// What a cell found.
#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    Pass,
    /// Over the tolerance, within a known limit the method lists (its reason).
    KnownLimit(&'static str),
    Fail,
    /// The method declares no tolerance for this receiver kind.
    Undeclared,
}

/// One cell of the matrix.
#[derive(Debug, Clone)]
pub struct Cell {
    pub method: &'static str,
    pub class: String,
    pub receivers: ReceiverKind,
    /// Receivers judged.
    pub count: usize,
    /// RMSE against the reference with the reference's own noise removed.
    pub rmse: f64,
    /// The raw RMSE and the truth's own RMS error it includes.
    pub raw_rmse: f64,
    pub reference_se: f64,
    pub max_abs: f64,
    pub tolerance: Option<f32>,
    pub verdict: Verdict,
    pub seconds: f64,
}

/// The receivers of one kind on a class's scene.
struct Judged {
    kind: ReceiverKind,
    positions: Vec<Vec3>,
    normals: Vec<Vec3>,
    camera: Option<Camera>,
    size: (u32, u32),
}

impl Judged {
    fn receivers(&self) -> Receivers<'_> {
        match self.kind {
            ReceiverKind::Vertices => Receivers::Vertices,
            ReceiverKind::Points => Receivers::Points {
                positions: &self.positions,
                normals: &self.normals,
            },
            ReceiverKind::Pixels => Receivers::Pixels {
                camera: self.camera.as_ref().expect("pixels have a camera"),
                width: self.size.0,
                height: self.size.1,
            },
        }
    }
}

/// Surface points standing for texels: the centroid of every `stride`-th triangle, lifted by
/// nothing, with the corners' normals averaged.
fn surface_points(mesh: &Mesh, stride: usize) -> (Vec<Vec3>, Vec<Vec3>) {
    mesh.triangles
        .iter()
        .step_by(stride.max(1))
        .map(|t| {
            let p = t.iter().map(|&i| mesh.positions[i as usize]).sum::<Vec3>() / 3.0;
            let n = t
                .iter()
                .map(|&i| mesh.normals[i as usize])
                .sum::<Vec3>()
                .normalize_or_zero();
            (p, n)
        })
        .unzip()
}

/// The tolerance `info` declares for receivers of `kind`.
pub fn tolerance(info: &MethodInfo, kind: ReceiverKind) -> Option<f32> {
    let c = &info.conformance;
    match kind {
        ReceiverKind::Vertices => c.vertices,
        ReceiverKind::Points => c.points,
        ReceiverKind::Pixels => c.pixels,
    }
}

/// Judges one measured error against a method's declaration.
pub fn verdict(info: &MethodInfo, class: &str, kind: ReceiverKind, rmse: f64) -> Verdict {
    let Some(tol) = tolerance(info, kind) else {
        return Verdict::Undeclared;
    };
    if rmse <= tol as f64 {
        return Verdict::Pass;
    }
    match info
        .conformance
        .limits
        .iter()
        .find(|l| l.class == class && l.receivers == kind)
    {
        Some(l) if rmse <= 1.25 * l.rmse as f64 + 0.005 => Verdict::KnownLimit(l.why),
        _ => Verdict::Fail,
    }
}

/// Runs the matrix: every method of `methods` (all registered ones when empty) on every class,
/// on every receiver kind it declares. `progress` is called once per cell.
pub fn run(
    classes: &[AssetClass],
    methods: &[&str],
    size: Size,
    seed: u64,
    progress: &(dyn Fn(&Cell) + Sync),
) -> Result<Vec<Cell>> {
    let infos: Vec<&'static MethodInfo> = registry::methods()
        .into_iter()
        .filter(|m| methods.is_empty() || methods.contains(&m.name))
        .collect();
    let mut cells = Vec::new();
    for class in classes {
        let scene = &class.scene;
        let mesh = scene.world_mesh();
        let (lo, hi) = mesh.bounds();
        let (w, h) = size.image();
        let kinds = [
            ReceiverKind::Vertices,
            ReceiverKind::Points,
            ReceiverKind::Pixels,
        ];
        // One copy of the scene per class, for the truths' frame list, not one per kind.
        let frames = vec![(0.0f32, scene.clone())];
        let several = scene.instances().len() > 1;
        for kind in kinds {
            let (positions, normals) = match kind {
                // A UV layout: its texels, as a texture bake places them.
                ReceiverKind::Points if mesh.corner_uvs.is_some() => {
                    let layout = crate::texture::TexelLayout::new(&mesh, size.texture(), 1)?;
                    (layout.positions, layout.normals)
                }
                ReceiverKind::Points => surface_points(&mesh, (mesh.triangles.len() / 2000).max(1)),
                _ => (Vec::new(), Vec::new()),
            };
            let judged = Judged {
                kind,
                positions,
                normals,
                camera: (kind == ReceiverKind::Pixels)
                    .then(|| Camera::framing(lo, hi, w as f32 / h as f32, 40.0)),
                size: (w, h),
            };
            let receivers = judged.receivers();
            // Truths, computed when a method needs them: all occluders unbounded, others only,
            // and (pixels) cut at the image-space methods' default radius.
            let mut truths: Vec<((OccluderSet, u32), (crate::method::AoOutput, f64))> = Vec::new();
            for info in &infos {
                if !info.receivers.contains(&kind) {
                    continue;
                }
                if info.inter_object && (!several || kind == ReceiverKind::Points) {
                    continue; // refused: one object, or points that belong to no object
                }
                let image_space = kind == ReceiverKind::Pixels
                    && !info.inter_object
                    && info.name != "reference"
                    && info.declares("max_distance");
                let max_distance = if image_space {
                    crate::raster::gbuffer::screen_radius_default(f32::INFINITY, &mesh)
                } else {
                    f32::INFINITY
                };
                let occluders = if info.inter_object {
                    OccluderSet::Others
                } else {
                    OccluderSet::All
                };
                let key = (occluders, max_distance.to_bits());
                if !truths.iter().any(|(k, _)| *k == key) {
                    let truth = |s: u64| -> Result<crate::method::AoOutput> {
                        let (t, _) = reference_truth(
                            &frames,
                            &receivers,
                            size.reference_samples(),
                            max_distance,
                            s,
                            occluders,
                            &no_progress,
                        )?;
                        Ok(t.into_iter().next().expect("one frame"))
                    };
                    // Two independent truths: their difference measures the truth's own error
                    // (stratified sampling makes it smaller than the i.i.d. standard error
                    // the reference reports, which would over-correct).
                    let (a, b) = (truth(seed.wrapping_add(1))?, truth(seed.wrapping_add(2))?);
                    let noise = error_stats(&a.visibility, &b.visibility, a.covered.as_deref())
                        .rmse
                        / std::f64::consts::SQRT_2;
                    truths.push((key, (a, noise)));
                }
                let (truth, noise) = &truths.iter().find(|(k, _)| *k == key).expect("added").1;
                let mut params = Params::new();
                if info.declares("max_distance") {
                    params = params.with("max_distance", max_distance);
                }
                if info.declares("seed") {
                    params = params.with("seed", seed);
                }
                let t0 = Instant::now();
                let method = registry::create(info.name, &params)?;
                let mut method = method.prepare(scene)?;
                let out = method.evaluate(&receivers, &no_progress as Progress)?;
                let seconds = t0.elapsed().as_secs_f64();
                let mask: Vec<bool> = match kind {
                    ReceiverKind::Vertices => {
                        mesh.normals.iter().map(|n| *n != Vec3::ZERO).collect()
                    }
                    ReceiverKind::Points => {
                        judged.normals.iter().map(|n| *n != Vec3::ZERO).collect()
                    }
                    ReceiverKind::Pixels => {
                        let a = truth.covered.as_deref().unwrap_or(&[]);
                        let b = out.covered.as_deref().unwrap_or(a);
                        a.iter().zip(b).map(|(x, y)| *x && *y).collect()
                    }
                };
                let stats = error_stats(&out.visibility, &truth.visibility, Some(&mask));
                let se2 = noise * noise;
                let rmse = (stats.rmse * stats.rmse - se2).max(0.0).sqrt();
                let cell = Cell {
                    method: info.name,
                    class: class.name.clone(),
                    receivers: kind,
                    count: stats.count,
                    rmse,
                    raw_rmse: stats.rmse,
                    reference_se: se2.sqrt(),
                    max_abs: stats.max_abs,
                    tolerance: tolerance(info, kind),
                    verdict: verdict(info, &class.name, kind, rmse),
                    seconds,
                };
                progress(&cell);
                cells.push(cell);
            }
        }
    }
    Ok(cells)
}

/// The kind's name as the matrix prints it.
pub fn kind_name(kind: ReceiverKind) -> &'static str {
    match kind {
        ReceiverKind::Vertices => "vertices",
        ReceiverKind::Points => "points",
        ReceiverKind::Pixels => "pixels",
    }
}

/// The matrix as a Markdown table, one row per cell.
pub fn to_markdown(cells: &[Cell]) -> String {
    let mut s = String::from(
        "| method | class | receivers | n | RMSE | tolerance | verdict | max abs | s |\n|---|---|---|---:|---:|---:|---|---:|---:|\n",
    );
    for c in cells {
        let verdict = match &c.verdict {
            Verdict::Pass => "pass".to_string(),
            Verdict::KnownLimit(why) => format!("known limit: {why}"),
            Verdict::Fail => "FAIL".to_string(),
            Verdict::Undeclared => "FAIL (no tolerance declared)".to_string(),
        };
        s += &format!(
            "| {} | {} | {} | {} | {:.4} | {} | {} | {:.3} | {:.2} |\n",
            c.method,
            c.class,
            kind_name(c.receivers),
            c.count,
            c.rmse,
            c.tolerance.map_or("—".into(), |t| format!("{t}")),
            verdict,
            c.max_abs,
            c.seconds
        );
    }
    s
}

/// The matrix as JSON.
pub fn to_json(cells: &[Cell]) -> serde_json::Value {
    serde_json::Value::Array(
        cells
            .iter()
            .map(|c| {
                serde_json::json!({
                    "method": c.method, "class": c.class, "receivers": kind_name(c.receivers),
                    "count": c.count, "rmse": c.rmse, "raw_rmse": c.raw_rmse,
                    "reference_se": c.reference_se, "max_abs": c.max_abs,
                    "tolerance": c.tolerance, "seconds": c.seconds,
                    "verdict": match &c.verdict {
                        Verdict::Pass => "pass",
                        Verdict::KnownLimit(_) => "known limit",
                        Verdict::Fail => "fail",
                        Verdict::Undeclared => "undeclared",
                    },
                    "limit": match &c.verdict { Verdict::KnownLimit(w) => Some(*w), _ => None },
                })
            })
            .collect(),
    )
}
