//! The corpus classes of assets as users bring them, each with two generated members: one to
//! tune on, one to report on ([`Half`]). Parameters, tolerances and known limits are chosen on
//! the tuning members ([`tuning`]); the conformance matrix judges and BENCHMARKS reports the
//! reporting members ([`reporting`]), which nothing was chosen on. The two are built by
//! different functions from different shapes, so that one cannot stand in for the other.
//!
//! The classes:
//! - `touching-parts`: props of several parts that touch, stack and interpenetrate, boxes
//!   exported with a vertex per face corner (duplicated positions along every seam), turned
//!   and moved by a transform as a glTF node's is, so that contacts hold only to within
//!   rounding;
//! - `deep-cavity`: closed solids with deep narrow cavities and thin walls or fins;
//! - `enclosed-parts`: characters with parts inside them (teeth, a tongue, eyeballs half
//!   sunk into the head);
//! - `open-shells`: single-sided open surfaces — a bowl, a tube, a leaf.

use super::conformance::transformed as moved;
use crate::error::Result;
use crate::mesh::shapes::{box_mesh, plane_grid, quad_grid, uv_sphere};
use crate::mesh::Mesh;
use crate::scene::Scene;
use glam::{Affine3A, Quat, Vec3};

/// Which member of a class.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Half {
    /// Chosen on: parameters, tolerances, known limits.
    Tune,
    /// Judged and reported on; nothing is chosen on it.
    Report,
}

/// One member of a class: its name, what breaks methods on it, its scene.
pub struct Member {
    pub class: &'static str,
    pub breaks: &'static str,
    pub scene: Scene,
}

const TOUCHING: &str = "touching-parts";
const TOUCHING_BREAKS: &str = "a prop of parts that touch, stack and interpenetrate, a vertex per face corner (duplicated seam positions), turned and moved so contacts hold to within rounding";
const CAVITY: &str = "deep-cavity";
const CAVITY_BREAKS: &str =
    "a closed solid with deep narrow cavities and thin walls: depth tests and caps leak";
const ENCLOSED: &str = "enclosed-parts";
const ENCLOSED_BREAKS: &str =
    "a character with teeth, a tongue and eyeballs inside or half inside its head";
const SHELLS: &str = "open-shells";
const SHELLS_BREAKS: &str = "single-sided open surfaces (a bowl, a tube, a leaf): both sides seen";

/// Each class: its name, what breaks methods on it, and how to build its tuning and its
/// reporting member.
type Build = fn() -> Result<Scene>;
const CLASSES: &[(&str, &str, Build, Build)] = &[
    (TOUCHING, TOUCHING_BREAKS, crate_stack, table_set),
    (
        CAVITY,
        CAVITY_BREAKS,
        || Ok(single(cup()?)),
        || Ok(single(fins()?)),
    ),
    (
        ENCLOSED,
        ENCLOSED_BREAKS,
        || Ok(single(creature()?)),
        || Ok(single(head_with_mouth()?)),
    ),
    (
        SHELLS,
        SHELLS_BREAKS,
        || Ok(single(bowl_and_tube()?)),
        || Ok(single(leaf_and_cone()?)),
    ),
];

/// The tuning members, one per class.
pub fn tuning() -> Result<Vec<Member>> {
    members(Half::Tune)
}

/// The reporting members, one per class.
pub fn reporting() -> Result<Vec<Member>> {
    members(Half::Report)
}

/// The members of `half`, one per class.
pub fn members(half: Half) -> Result<Vec<Member>> {
    CLASSES
        .iter()
        .map(|&(class, breaks, tune, report)| {
            let build = match half {
                Half::Tune => tune,
                Half::Report => report,
            };
            Ok(Member {
                class,
                breaks,
                scene: build()?,
            })
        })
        .collect()
}

fn single(mesh: Mesh) -> Scene {
    Scene::from_meshes(vec![mesh])
}

/// The parts as separate objects, each moved by `t`.
fn objects(parts: Vec<Mesh>, t: Affine3A) -> Result<Scene> {
    let parts = parts
        .iter()
        .map(|m| moved(m, t))
        .collect::<Result<Vec<_>>>()?;
    Ok(Scene::from_meshes(parts))
}

/// All parts as one mesh (one object, as a character or a scan is exported).
fn joined(parts: Vec<Mesh>) -> Mesh {
    Scene::from_meshes(parts).world_mesh()
}

/// Tuning member of `touching-parts`: a crate with a lid on it, a step and a side box against
/// its walls, a ball sunk into the lid, a card standing on a ground line, on a gridded ground.
fn crate_stack() -> Result<Scene> {
    let parts = vec![
        plane_grid(Vec3::ZERO, 2.0, 8),
        box_mesh(Vec3::new(-0.5, 0.0, -0.5), Vec3::new(0.5, 1.0, 0.5), false),
        box_mesh(Vec3::new(-0.5, 1.0, -0.5), Vec3::new(0.5, 1.5, 0.5), false),
        box_mesh(Vec3::new(0.5, 0.0, -0.5), Vec3::new(1.0, 0.5, 0.0), false),
        box_mesh(Vec3::new(-1.0, 0.0, 0.0), Vec3::new(-0.5, 0.5, 0.5), false),
        uv_sphere(Vec3::new(0.0, 1.5, 0.0), 0.25, 8, 16),
        quad_grid(
            Vec3::new(1.5, 0.0, -1.0),
            Vec3::new(0.0, 0.0, 2.0),
            Vec3::new(0.0, 1.0, 0.0),
            4,
        ),
    ];
    let t = Affine3A::from_scale_rotation_translation(
        Vec3::splat(3.7),
        Quat::from_euler(glam::EulerRot::XYZ, 0.0, 0.7, 0.0),
        Vec3::new(10.0, 5.0, -3.0),
    );
    objects(parts, t)
}

/// Reporting member of `touching-parts`: a table (top on four legs, on the ground), a bench
/// against one leg, a ball half sunk into the ground, a sign standing on a ground line.
fn table_set() -> Result<Scene> {
    let mut parts = vec![
        plane_grid(Vec3::ZERO, 2.5, 10),
        box_mesh(Vec3::new(-1.0, 0.8, -0.6), Vec3::new(1.0, 0.9, 0.6), false),
    ];
    for (x, z) in [(-0.9, -0.5), (0.8, -0.5), (-0.9, 0.4), (0.8, 0.4)] {
        parts.push(box_mesh(
            Vec3::new(x, 0.0, z),
            Vec3::new(x + 0.1, 0.8, z + 0.1),
            false,
        ));
    }
    parts.push(box_mesh(
        Vec3::new(0.9, 0.0, -0.5),
        Vec3::new(1.5, 0.45, 0.0),
        false,
    ));
    parts.push(uv_sphere(Vec3::new(-1.5, 0.1, 1.2), 0.4, 10, 20));
    parts.push(quad_grid(
        Vec3::new(-2.0, 0.0, -1.5),
        Vec3::new(1.5, 0.0, 0.0),
        Vec3::new(0.0, 1.2, 0.0),
        3,
    ));
    let t = Affine3A::from_scale_rotation_translation(
        Vec3::splat(0.35),
        Quat::from_euler(glam::EulerRot::XYZ, 0.3, -1.1, 0.2),
        Vec3::new(-40.0, 2.0, 17.0),
    );
    objects(parts, t)
}

/// A closed solid of the unit cells `filled` of a grid of `dims` cells of side `cell`: a quad
/// (two triangles) per face between a filled and an empty cell, wound outwards, with its own
/// four vertices (flat normals, as CAD exports have them).
fn voxel_solid(dims: [i32; 3], cell: f32, filled: impl Fn([i32; 3]) -> bool) -> Result<Mesh> {
    let inside = |c: [i32; 3]| (0..3).all(|a| (0..dims[a]).contains(&c[a])) && filled(c);
    let (mut positions, mut triangles) = (Vec::new(), Vec::new());
    for i in 0..dims[0] {
        for j in 0..dims[1] {
            for k in 0..dims[2] {
                let c = [i, j, k];
                if !inside(c) {
                    continue;
                }
                for a in 0..3 {
                    for s in [1, -1] {
                        let mut next = c;
                        next[a] += s;
                        if inside(next) {
                            continue;
                        }
                        let (u, v) = ((a + 1) % 3, (a + 2) % 3);
                        let mut base = c;
                        if s > 0 {
                            base[a] += 1;
                        }
                        let corner = |du: i32, dv: i32| {
                            let mut q = base;
                            q[u] += du;
                            q[v] += dv;
                            Vec3::new(q[0] as f32, q[1] as f32, q[2] as f32) * cell
                        };
                        let mut quad = [corner(0, 0), corner(1, 0), corner(1, 1), corner(0, 1)];
                        if s < 0 {
                            quad.reverse();
                        }
                        let b = positions.len() as u32;
                        positions.extend(quad);
                        triangles.push([b, b + 1, b + 2]);
                        triangles.push([b, b + 2, b + 3]);
                    }
                }
            }
        }
    }
    Ok(Mesh::from_parts(positions, triangles, None, None)?.0)
}

/// Tuning member of `deep-cavity`: a block with a square well two cells wide and five deep.
fn cup() -> Result<Mesh> {
    voxel_solid([6, 7, 6], 0.25, |[i, j, k]| {
        !((2..4).contains(&i) && (2..4).contains(&k) && j >= 2)
    })
}

/// Reporting member of `deep-cavity`: a heat sink — a base with five fins one cell thin,
/// slots one cell wide and six deep between them, and a round-bottomed pocket in the base.
fn fins() -> Result<Mesh> {
    voxel_solid([9, 8, 5], 0.2, |[i, j, k]| {
        let pocket = j == 1 && (3..6).contains(&i) && (1..4).contains(&k);
        j < 2 && !pocket || (j >= 2 && i % 2 == 0)
    })
}

/// Tuning member of `enclosed-parts`: a squashed head with eyeballs half sunk into it, four
/// teeth and a tongue inside.
fn creature() -> Result<Mesh> {
    let head = moved(
        &uv_sphere(Vec3::ZERO, 1.0, 20, 40),
        Affine3A::from_scale(Vec3::new(1.2, 0.9, 1.0)),
    )?;
    let mut parts = vec![head];
    for x in [-0.4f32, 0.4] {
        parts.push(uv_sphere(Vec3::new(x, 0.3, 0.85), 0.2, 8, 16));
    }
    for k in 0..4 {
        let x = -0.3 + 0.2 * k as f32;
        parts.push(box_mesh(
            Vec3::new(x, -0.35, 0.55),
            Vec3::new(x + 0.12, -0.2, 0.7),
            false,
        ));
    }
    parts.push(uv_sphere(Vec3::new(0.0, -0.45, 0.4), 0.25, 8, 16));
    Ok(joined(parts))
}

/// Reporting member of `enclosed-parts`: a round head with a box skull inside it, a jaw of
/// six teeth, and eyeballs that poke out of its surface.
fn head_with_mouth() -> Result<Mesh> {
    let mut parts = vec![uv_sphere(Vec3::ZERO, 1.0, 24, 48)];
    parts.push(box_mesh(
        Vec3::new(-0.5, 0.0, -0.6),
        Vec3::new(0.5, 0.6, 0.2),
        false,
    ));
    for k in 0..6 {
        let x = -0.45 + 0.15 * k as f32;
        parts.push(box_mesh(
            Vec3::new(x, -0.5, 0.6),
            Vec3::new(x + 0.1, -0.38, 0.72),
            false,
        ));
    }
    for x in [-0.35f32, 0.35] {
        parts.push(uv_sphere(Vec3::new(x, 0.25, 0.9), 0.17, 8, 16));
    }
    Ok(joined(parts))
}

/// A surface of revolution about +y, open at both ends: `rings` circles of `segments` points at
/// the radii and heights `profile` gives for t in [0, 1].
fn revolved(profile: impl Fn(f32) -> (f32, f32), rings: u32, segments: u32) -> Result<Mesh> {
    let mut positions = Vec::new();
    for r in 0..=rings {
        let (radius, y) = profile(r as f32 / rings as f32);
        for s in 0..segments {
            let a = s as f32 / segments as f32 * std::f32::consts::TAU;
            positions.push(Vec3::new(radius * a.cos(), y, radius * a.sin()));
        }
    }
    let at = |r: u32, s: u32| r * segments + s % segments;
    let mut triangles = Vec::new();
    for r in 0..rings {
        for s in 0..segments {
            let (a, b, c, d) = (at(r, s), at(r, s + 1), at(r + 1, s + 1), at(r + 1, s));
            triangles.push([a, c, b]);
            triangles.push([a, d, c]);
        }
    }
    Ok(Mesh::from_parts(positions, triangles, None, None)?.0)
}

/// Tuning member of `open-shells`: a hemispherical bowl and an open tube beside it.
fn bowl_and_tube() -> Result<Mesh> {
    let bowl = revolved(
        |t| {
            let a = t * std::f32::consts::FRAC_PI_2;
            (a.sin().max(1e-3), 1.0 - a.cos())
        },
        12,
        32,
    )?;
    let tube = moved(
        &revolved(|t| (0.3, 1.5 * t), 8, 24)?,
        Affine3A::from_translation(Vec3::new(1.6, 0.0, 0.0)),
    )?;
    Ok(joined(vec![bowl, tube]))
}

/// Reporting member of `open-shells`: a curled leaf (one-sided, bent over itself) and an open
/// cone (a lampshade).
fn leaf_and_cone() -> Result<Mesh> {
    let n = 12u32;
    let mut positions = Vec::new();
    for j in 0..=n {
        for i in 0..=n {
            let (u, v) = (i as f32 / n as f32, j as f32 / n as f32);
            let a = v * 2.5;
            positions.push(Vec3::new(
                u * 1.2 - 0.6,
                0.5 * (1.0 - a.cos()),
                0.5 * a.sin(),
            ));
        }
    }
    let at = |i: u32, j: u32| j * (n + 1) + i;
    let mut triangles = Vec::new();
    for j in 0..n {
        for i in 0..n {
            triangles.push([at(i, j), at(i + 1, j + 1), at(i + 1, j)]);
            triangles.push([at(i, j), at(i, j + 1), at(i + 1, j + 1)]);
        }
    }
    let leaf = Mesh::from_parts(positions, triangles, None, None)?.0;
    let cone = moved(
        &revolved(|t| (0.6 - 0.35 * t, 0.9 * t), 8, 28)?,
        Affine3A::from_translation(Vec3::new(1.5, 0.0, 0.3)),
    )?;
    Ok(joined(vec![leaf, cone]))
}

/// A digest of a scene's positions, to tell members apart.
pub fn fingerprint(scene: &Scene) -> u64 {
    let mesh = scene.world_mesh();
    let mut h = crate::binfile::fnv1a(&(mesh.positions.len() as u64).to_le_bytes());
    for p in &mesh.positions {
        for c in p.to_array() {
            h = crate::binfile::fnv1a_extend(h, &c.to_bits().to_le_bytes());
        }
    }
    h
}
