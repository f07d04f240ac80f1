//! Convex polyhedra in closed form (`aokit::convex`: Lambert's formula over the faces that face
//! the receiver, or over every face from inside) against the ray-traced reference: a box, a
//! turned slab, a hexagonal prism and a tetrahedron, seen from beside, above, below, level with
//! a face, at an edge, from inside and from the surface, unbounded and clipped to
//! `max_distance`; each within four standard errors. And which meshes are taken as convex.

use aokit::convex::ConvexOccluder;
use aokit::mesh::shapes::{box_mesh, uv_sphere};
use aokit::mesh::Mesh;
use aokit::scene::Scene;
use glam::{Quat, Vec3};

fn mesh(positions: Vec<Vec3>, triangles: Vec<[u32; 3]>) -> Mesh {
    Mesh::from_parts(positions, triangles, None, None)
        .unwrap()
        .0
}

/// A prism over the regular hexagon of radius `r` about the y axis, from y = 0 to `h`, on
/// shared corners, its caps fanned from one corner.
fn hexagonal_prism(r: f32, h: f32) -> Mesh {
    let ring = |y: f32| {
        (0..6).map(move |k| {
            let a = k as f32 * std::f32::consts::TAU / 6.0;
            Vec3::new(r * a.cos(), y, r * a.sin())
        })
    };
    let positions: Vec<Vec3> = ring(0.0).chain(ring(h)).collect();
    let mut triangles = Vec::new();
    for k in 0..6u32 {
        let j = (k + 1) % 6;
        triangles.push([k, j, 6 + j]);
        triangles.push([k, 6 + j, 6 + k]);
    }
    for k in 1..5u32 {
        triangles.push([0, k + 1, k]);
        triangles.push([6, 6 + k, 6 + k + 1]);
    }
    mesh(positions, triangles)
}

fn tetrahedron() -> Mesh {
    let positions = vec![
        Vec3::new(0.0, 0.0, 0.0),
        Vec3::new(1.0, 0.0, 0.1),
        Vec3::new(0.3, 0.0, 0.9),
        Vec3::new(0.4, 0.8, 0.3),
    ];
    // Wound any which way: orientation comes from the centroid.
    mesh(positions, vec![[0, 1, 2], [0, 1, 3], [1, 2, 3], [2, 0, 3]])
}

fn turned(m: &Mesh, q: Quat, t: Vec3) -> Mesh {
    mesh(
        m.positions.iter().map(|&p| q * p + t).collect(),
        m.triangles.clone(),
    )
}

/// The reference's occlusion (1 − visibility) and standard error at points, by `m` alone.
fn reference(m: &Mesh, points: &[(Vec3, Vec3)], max_distance: f32) -> Vec<(f64, f64)> {
    let scene = Scene::from_mesh(m.clone(), Default::default());
    crate::support::reference_at(&scene, points, 65536, max_distance, 3)
        .into_iter()
        .map(|(v, se)| (1.0 - v, se))
        .collect()
}

#[test]
fn convex_occluders_match_ray_tracing() {
    let unit_box = box_mesh(Vec3::new(-0.5, 0.0, -0.4), Vec3::new(0.5, 0.6, 0.4), false);
    let slab = turned(
        &box_mesh(
            Vec3::new(-1.0, -0.05, -0.6),
            Vec3::new(1.0, 0.05, 0.6),
            false,
        ),
        Quat::from_euler(glam::EulerRot::XYZ, 0.4, 0.3, -0.2),
        Vec3::new(0.0, 0.3, 0.0),
    );
    let shapes = [
        ("box", unit_box),
        ("slab", slab),
        ("prism", hexagonal_prism(0.5, 0.7)),
        ("tetrahedron", tetrahedron()),
        // Facing in, on shared corners: most points lie inside it.
        (
            "room",
            box_mesh(Vec3::new(-1.0, -0.6, -0.8), Vec3::new(1.0, 1.3, 0.9), true),
        ),
    ];
    // Beside a face, over the top, below, level with the top face, at an edge, far off, inside,
    // and a hair below the bottom (an object touching it), each with a normal that cuts
    // through it.
    let points = [
        (Vec3::new(0.9, 0.3, 0.1), Vec3::new(-1.0, 0.2, 0.0)),
        (Vec3::new(0.1, 1.2, -0.1), Vec3::new(0.2, -1.0, 0.1)),
        (Vec3::new(0.2, -0.5, 0.2), Vec3::new(0.0, 1.0, 0.3)),
        (Vec3::new(-0.1, 0.6, 0.7), Vec3::new(0.0, 0.3, -1.0)),
        (Vec3::new(0.62, 0.65, 0.55), Vec3::new(-1.0, -0.4, -1.0)),
        (Vec3::new(-2.5, 0.4, 1.5), Vec3::new(1.0, 0.0, -0.5)),
        (Vec3::new(0.1, 0.25, 0.05), Vec3::new(0.3, 1.0, -0.2)),
        (Vec3::new(0.05, -0.001, 0.1), Vec3::new(0.5, 1.0, 0.1)),
    ];
    let points: Vec<(Vec3, Vec3)> = points.iter().map(|&(p, n)| (p, n.normalize())).collect();
    let mut failures = Vec::new();
    let (mut bounded, mut inside, mut occluded) = (0, 0, 0);
    for max_distance in [f32::INFINITY, 0.6] {
        for (name, m) in &shapes {
            let convex = ConvexOccluder::detect(m).unwrap_or_else(|| panic!("{name}: convex"));
            let truth = reference(m, &points, max_distance);
            for ((p, n), (want, se)) in points.iter().zip(&truth) {
                let got = convex.occlusion(*p, *n, max_distance) as f64;
                let unbounded = convex.occlusion(*p, *n, f32::INFINITY) as f64;
                bounded +=
                    (max_distance.is_finite() && got > 0.01 && got < unbounded - 0.01) as usize;
                inside += (*want > 0.4) as usize;
                occluded += (*want > 0.05) as usize;
                let what = format!("{name} at {p} facing {n}, max_distance {max_distance}");
                if (got - want).abs() > 4.0 * se + 1e-6 {
                    failures.push(format!("{what}: {got:.5} against {want:.5} ± {se:.5}"));
                }
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    // The cases must be there: bounds that cut through, receivers deep inside, occlusion at all.
    assert!(bounded >= 5, "{bounded} receivers partly cut off");
    assert!(inside >= 4, "{inside} receivers mostly covered");
    assert!(occluded >= 20, "{occluded} receivers occluded");
}

/// Boxes, prisms and coarse balls are convex; open, dented, L-shaped, flat and finely
/// tessellated meshes keep their field or grid; a box given with both windings (a double-sided
/// export) counts once; a closed room seen from inside covers every direction.
#[test]
fn only_closed_convex_polyhedra_of_few_triangles_are_taken() {
    let b = box_mesh(Vec3::ZERO, Vec3::ONE, false);
    assert_eq!(ConvexOccluder::detect(&b).map(|c| c.face_count()), Some(6));
    assert_eq!(
        ConvexOccluder::detect(&hexagonal_prism(1.0, 0.5)).map(|c| c.face_count()),
        Some(8)
    );
    assert!(ConvexOccluder::detect(&uv_sphere(Vec3::ZERO, 1.0, 4, 8)).is_some());
    // Too many triangles for a closed form per receiver: the cap describes a ball exactly.
    assert!(ConvexOccluder::detect(&uv_sphere(Vec3::ZERO, 1.0, 24, 48)).is_none());
    // Open: one face left out.
    let open = mesh(b.positions.clone(), b.triangles[2..].to_vec());
    assert!(ConvexOccluder::detect(&open).is_none());
    // Flat.
    let flat = mesh(b.positions.clone(), b.triangles[..2].to_vec());
    assert!(ConvexOccluder::detect(&flat).is_none());
    // A pyramid whose base is fanned about its centre: convex while the centre lies in the
    // base (the four triangles one face), dented once it is pushed in.
    let mut positions = vec![
        Vec3::new(0.0, 0.0, 0.0),
        Vec3::new(1.0, 0.0, 0.0),
        Vec3::new(1.0, 0.0, 1.0),
        Vec3::new(0.0, 0.0, 1.0),
        Vec3::new(0.5, 0.6, 0.5),
        Vec3::new(0.5, 0.0, 0.5),
    ];
    let pyramid = vec![
        [0, 1, 4],
        [1, 2, 4],
        [2, 3, 4],
        [3, 0, 4],
        [5, 1, 0],
        [5, 2, 1],
        [5, 3, 2],
        [5, 0, 3],
    ];
    assert_eq!(
        ConvexOccluder::detect(&mesh(positions.clone(), pyramid.clone())).map(|c| c.face_count()),
        Some(5)
    );
    positions[5].y = 0.1;
    assert!(ConvexOccluder::detect(&mesh(positions.clone(), pyramid.clone())).is_none());
    // …and stays dented with a stray unused vertex far off (the tolerance is the used corners'
    // size).
    positions.push(Vec3::new(1e5, 0.0, 0.0));
    assert!(ConvexOccluder::detect(&mesh(positions, pyramid)).is_none());
    // A box with a closed flat piece inside its top face (four coplanar points, all four
    // triangles on them): every edge twice and every corner behind every face, but the top
    // covered three times. V − E + F = 4, and the top's triangles outweigh its polygon.
    let covered_twice = {
        let mut positions = b.positions.clone();
        let n = positions.len() as u32;
        positions.extend([
            Vec3::new(0.2, 1.0, 0.2),
            Vec3::new(0.8, 1.0, 0.2),
            Vec3::new(0.5, 1.0, 0.8),
            Vec3::new(0.5, 1.0, 0.5),
        ]);
        let mut triangles = b.triangles.clone();
        triangles.extend([[0, 1, 2], [0, 1, 3], [1, 2, 3], [2, 0, 3]].map(|t| t.map(|i| i + n)));
        mesh(positions, triangles)
    };
    assert!(ConvexOccluder::detect(&covered_twice).is_none());
    // A box turned and moved far off, its corners rounded to f32 there, is still a box.
    let q = Quat::from_euler(glam::EulerRot::XYZ, 0.7, -0.4, 1.1);
    for offset in [100.0, 1e3, 1e4] {
        let far = turned(
            &box_mesh(Vec3::ZERO, Vec3::new(1.0, 0.6, 0.4), false),
            q,
            Vec3::new(offset, -0.5 * offset, 0.3 * offset),
        );
        assert_eq!(
            ConvexOccluder::detect(&far).map(|c| c.face_count()),
            Some(6),
            "offset {offset}"
        );
    }
    // L-shaped: the L of the plane tests, extruded, is closed but not convex.
    let l = {
        let outline = [
            (0.0, 0.0),
            (2.0, 0.0),
            (2.0, 1.0),
            (1.0, 1.0),
            (1.0, 2.0),
            (0.0, 2.0),
        ];
        let positions: Vec<Vec3> = [0.0, 1.0]
            .iter()
            .flat_map(|&y| outline.iter().map(move |&(x, z)| Vec3::new(x, y, z)))
            .collect();
        let mut triangles = vec![];
        for [a, b, c] in [[0, 2, 1], [0, 3, 2], [0, 5, 3], [3, 5, 4]] {
            triangles.push([a, b, c]);
            triangles.push([a + 6, c + 6, b + 6]);
        }
        for k in 0..6u32 {
            let j = (k + 1) % 6;
            triangles.push([k, j, j + 6]);
            triangles.push([k, j + 6, k + 6]);
        }
        mesh(positions, triangles)
    };
    assert!(ConvexOccluder::detect(&l).is_none());
    // Both windings: the same six faces, the same occlusion.
    let double = {
        let mut triangles = b.triangles.clone();
        triangles.extend(b.triangles.iter().map(|&[x, y, z]| [x, z, y]));
        mesh(b.positions.clone(), triangles)
    };
    let (once, twice) = (
        ConvexOccluder::detect(&b).unwrap(),
        ConvexOccluder::detect(&double).unwrap(),
    );
    assert_eq!(twice.face_count(), 6);
    let (p, n) = (
        Vec3::new(1.5, 0.5, 0.3),
        Vec3::new(-1.0, 0.1, 0.0).normalize(),
    );
    assert_eq!(
        once.occlusion(p, n, f32::INFINITY),
        twice.occlusion(p, n, f32::INFINITY)
    );
    assert!(once.occlusion(p, n, f32::INFINITY) > 0.3);
    // A room (the box facing in) around a receiver: every direction meets a wall…
    let room = box_mesh(Vec3::splat(-2.0), Vec3::splat(2.0), true);
    let room = ConvexOccluder::detect(&room).expect("a closed room is convex");
    let inside = room.occlusion(Vec3::new(0.3, -1.0, 0.5), Vec3::Y, f32::INFINITY);
    assert!((inside - 1.0).abs() < 1e-5, "{inside}");
    // …within reach only where the walls are (the floor is 1 below).
    assert_eq!(
        room.occlusion(Vec3::new(0.3, -1.0, 0.5), -Vec3::Y, 0.9),
        0.0
    );
}

/// The rays the combination with other occluders traces against a convex occluder
/// (`ConvexRays::blocks`) meet it where the BVH's rays meet its triangles, from outside and
/// from inside, in a turned frame, with and without a bound; a cap of directions it is told
/// cannot meet the polyhedron holds no direction that does; and the cone said to hold it
/// holds every direction that meets it.
#[test]
fn convex_rays_meet_the_triangles_the_bvh_meets() {
    use aokit::raytrace::Bvh;
    use aokit::sampling::{uniform_sphere, Rng};
    use glam::DMat3;
    let shapes = [
        box_mesh(Vec3::new(-0.5, 0.0, -0.4), Vec3::new(0.5, 0.6, 0.4), false),
        hexagonal_prism(0.5, 0.7),
        tetrahedron(),
        box_mesh(Vec3::splat(-1.0), Vec3::splat(1.2), true),
    ];
    let origins = [
        Vec3::new(1.6, 1.3, 1.6),
        Vec3::new(0.1, 0.3, 0.05),
        Vec3::new(-0.2, 2.0, 0.1),
        Vec3::new(0.9, 0.2, -0.1),
    ];
    let turn = DMat3::from_quat(glam::DQuat::from_euler(glam::EulerRot::XYZ, 0.3, -1.1, 0.6));
    let frame = [turn.x_axis, turn.y_axis, turn.z_axis];
    let (mut hits, mut misses, mut differ, mut culled, mut cones) = (0, 0, 0, 0, 0);
    for mesh in &shapes {
        let convex = ConvexOccluder::detect(mesh).unwrap();
        let bvh = Bvh::new(&mesh.positions, &mesh.triangles);
        let mut rng = Rng::new(5, 0);
        for &o in &origins {
            for reach in [f32::INFINITY, 0.7] {
                let rays = convex.rays(o.as_dvec3(), frame, 1.0, reach as f64);
                for _ in 0..1000 {
                    // Within the hemisphere about the frame's first axis, as `rays` was asked.
                    let mut w = uniform_sphere([rng.next_f32(), rng.next_f32()]).as_dvec3();
                    w.x = w.x.abs();
                    let ours = rays.as_ref().is_some_and(|r| r.blocks(w));
                    let d = (turn * w).as_vec3();
                    let bvhs = bvh.occluded(o, d, 0.0, reach);
                    (hits, misses) = (hits + ours as usize, misses + !ours as usize);
                    differ += (ours != bvhs) as usize;
                }
                // The cone said to hold it holds every direction that meets it.
                if let Some((axis, sin_half)) = convex.cone(o.as_dvec3()) {
                    cones += 1;
                    let cos_half = (1.0 - sin_half * sin_half).sqrt();
                    for _ in 0..1000 {
                        let d = uniform_sphere([rng.next_f32(), rng.next_f32()]);
                        if bvh.occluded(o, d, 0.0, f32::INFINITY) {
                            let c = axis.dot(d.as_dvec3());
                            assert!(
                                c >= cos_half - 1e-6,
                                "a direction outside the cone meets it"
                            );
                        }
                    }
                }
                // Narrow caps about random axes.
                for _ in 0..40 {
                    let axis = uniform_sphere([rng.next_f32(), rng.next_f32()]).as_dvec3();
                    let (t1, t2) = axis.any_orthonormal_pair();
                    let sin_half = 0.3;
                    if convex
                        .rays(o.as_dvec3(), [axis, t1, t2], sin_half, reach as f64)
                        .is_some()
                    {
                        continue;
                    }
                    culled += 1;
                    for _ in 0..50 {
                        let (u, a) = (
                            rng.next_f32() as f64,
                            rng.next_f32() as f64 * std::f64::consts::TAU,
                        );
                        let cos_t = 1.0 - (1.0 - (1.0 - sin_half * sin_half).sqrt()) * u;
                        let sin_t = (1.0 - cos_t * cos_t).sqrt();
                        let d = axis * cos_t + (t1 * a.cos() + t2 * a.sin()) * sin_t;
                        assert!(
                            !bvh.occluded(o, d.as_vec3(), 0.0, reach),
                            "a culled cap meets it"
                        );
                    }
                }
            }
        }
    }
    assert!(hits > 5000 && misses > 5000, "{hits} hits, {misses} misses");
    assert!(culled > 50, "{culled} caps culled");
    assert!(cones >= 8, "{cones} cones");
    assert!(differ <= 5, "{differ} of {} rays differ", hits + misses);
}
