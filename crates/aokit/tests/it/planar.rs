//! Planar occluders in closed form (Lambert's formula, `aokit::planar`) against the ray-traced
//! reference: rectangles, a disc and an L-shape, seen from above, beside and below, with the
//! receiver's hemisphere cutting through them, unbounded and clipped to `max_distance`; each
//! within four standard errors.

use aokit::mesh::shapes::quad_grid;
use aokit::mesh::Mesh;
use aokit::planar::PlanarOccluder;
use aokit::scene::Scene;
use glam::Vec3;

/// The reference's occlusion (1 − visibility) and standard error at points, by `mesh` alone.
fn reference(mesh: &Mesh, points: &[(Vec3, Vec3)], max_distance: f32) -> Vec<(f64, f64)> {
    let scene = Scene::from_mesh(mesh.clone(), Default::default());
    let unit: Vec<(Vec3, Vec3)> = points.iter().map(|&(p, n)| (p, n.normalize())).collect();
    crate::support::reference_at(&scene, &unit, 65536, max_distance, 5)
        .into_iter()
        .map(|(v, se)| (1.0 - v, se))
        .collect()
}

fn disc(centre: Vec3, r: f32, segments: u32) -> Mesh {
    let mut positions = vec![centre];
    for i in 0..segments {
        let a = i as f32 / segments as f32 * std::f32::consts::TAU;
        positions.push(centre + Vec3::new(r * a.cos(), 0.0, r * a.sin()));
    }
    let triangles = (0..segments)
        .map(|i| [0, 1 + (i + 1) % segments, 1 + i])
        .collect();
    Mesh::from_parts(positions, triangles, None, None)
        .unwrap()
        .0
}

fn l_shape() -> Mesh {
    // In y = 0.5: the square [0, 2]² without its [1, 2]² corner, wound either way.
    let p = |x: f32, z: f32| Vec3::new(x, 0.5, z);
    let positions = vec![
        p(0.0, 0.0),
        p(2.0, 0.0),
        p(2.0, 1.0),
        p(1.0, 1.0),
        p(1.0, 2.0),
        p(0.0, 2.0),
    ];
    let triangles = vec![[0, 2, 1], [0, 3, 2], [0, 5, 3], [3, 5, 4]];
    Mesh::from_parts(positions, triangles, None, None)
        .unwrap()
        .0
}

#[test]
fn lamberts_formula_matches_ray_tracing() {
    let rect = quad_grid(
        Vec3::new(-1.0, 1.0, -0.5),
        Vec3::new(2.0, 0.0, 0.0),
        Vec3::new(0.0, 0.0, 1.0),
        3,
    );
    let shapes = [
        ("rectangle", rect),
        ("disc", disc(Vec3::new(0.3, -0.4, 0.0), 1.2, 48)),
        ("L", l_shape()),
    ];
    // Above (looking at it), below (the other side), beside (its plane crossing the horizon),
    // tilted, and far off to the side.
    let points = [
        (Vec3::new(0.1, -0.5, 0.1), Vec3::Y),
        (Vec3::new(0.2, 2.0, -0.3), -Vec3::Y),
        (Vec3::new(2.5, 0.8, 0.2), Vec3::new(-1.0, 0.2, 0.0)),
        (Vec3::new(0.5, 0.0, 0.9), Vec3::new(0.3, 1.0, -0.5)),
        (Vec3::new(-3.0, 0.1, 0.0), Vec3::X),
        (Vec3::new(0.6, -0.2, 0.6), Vec3::new(1.0, 1.0, 1.0)),
    ];
    let mut failures = Vec::new();
    // The bounds cut the shapes' far parts off (the disc within the bound is a polygon of
    // planar::DISC_SIDES sides: its rim's error must stay within the reference's noise).
    let mut bounded = 0;
    for max_distance in [f32::INFINITY, 1.3, 0.8] {
        for (name, mesh) in &shapes {
            let plane = PlanarOccluder::detect(mesh).expect("planar");
            let truth = reference(mesh, &points, max_distance);
            let open = PlanarOccluder::detect(mesh).unwrap();
            for ((p, n), (want, se)) in points.iter().zip(&truth) {
                let got = plane.occlusion(*p, n.normalize(), max_distance) as f64;
                let unbounded = open.occlusion(*p, n.normalize(), f32::INFINITY) as f64;
                bounded +=
                    (max_distance.is_finite() && got > 0.01 && got < unbounded - 0.01) as usize;
                let what = format!("{name} at {p} facing {n}, max_distance {max_distance}");
                eprintln!("{what}: {got:.5} against {want:.5} ± {se:.5}");
                if (got - want).abs() > 4.0 * se + 1e-6 {
                    failures.push(format!("{what}: {got:.5} against {want:.5} ± {se:.5}"));
                }
            }
        }
    }
    // The bound must cut through some of them, not only open or leave them.
    assert!(bounded >= 5, "{bounded} receivers partly cut off");
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    // Some of those must be occluded at all, or the test proves nothing.
    let some = points
        .iter()
        .filter(|(p, n)| {
            PlanarOccluder::detect(&shapes[0].1).unwrap().occlusion(
                *p,
                n.normalize(),
                f32::INFINITY,
            ) > 0.05
        })
        .count();
    assert!(some >= 3, "{some}");
}

#[test]
fn only_flat_objects_are_planar() {
    let flat = quad_grid(Vec3::ZERO, Vec3::X, Vec3::Z, 4);
    assert!(PlanarOccluder::detect(&flat).is_some());
    let bent = aokit::mesh::shapes::box_mesh(Vec3::ZERO, Vec3::ONE, false);
    assert!(PlanarOccluder::detect(&bent).is_none());
    // A plane with one vertex lifted by a thousandth of its size is not flat.
    let mut positions = flat.positions.clone();
    positions[7].y += 1e-3;
    let lifted = Mesh::from_parts(positions, flat.triangles.clone(), None, None)
        .unwrap()
        .0;
    assert!(PlanarOccluder::detect(&lifted).is_none());
    // In its own plane a receiver sees it edge-on.
    let plane = PlanarOccluder::detect(&flat).unwrap();
    assert_eq!(
        plane.occlusion(Vec3::new(2.0, 0.0, 0.5), Vec3::Y, f32::INFINITY),
        0.0
    );
}

/// The rays the combination with other occluders traces against a plane
/// (`PlaneRays::blocks`) meet it where the BVH's rays meet its triangles: rays from both sides,
/// towards the notch of the L, past the disc's rim, and with a bound; only rays that pass
/// within a hair of an edge may differ (there f32 and f64 round differently).
#[test]
fn plane_rays_meet_the_triangles_the_bvh_meets() {
    use aokit::raytrace::Bvh;
    use aokit::sampling::{uniform_sphere, Rng};
    use glam::DVec3;
    let shapes = [
        quad_grid(
            Vec3::new(-1.0, 1.0, -0.5),
            Vec3::new(2.0, 0.0, 0.0),
            Vec3::new(0.0, 0.0, 1.0),
            3,
        ),
        disc(Vec3::new(0.3, -0.4, 0.0), 1.2, 48),
        l_shape(),
    ];
    let origins = [
        Vec3::new(1.6, 1.3, 1.6),
        Vec3::new(0.4, -0.3, 0.5),
        Vec3::new(-0.2, 2.0, 0.1),
        Vec3::new(3.0, 0.2, -1.0),
    ];
    let (mut hits, mut misses, mut differ) = (0, 0, 0);
    for mesh in &shapes {
        let plane = PlanarOccluder::detect(mesh).unwrap();
        let bvh = Bvh::new(&mesh.positions, &mesh.triangles);
        let mut rng = Rng::new(3, 0);
        for &o in &origins {
            for reach in [f32::INFINITY, 1.5] {
                for _ in 0..2000 {
                    let d = uniform_sphere([rng.next_f32(), rng.next_f32()]);
                    let frame = [DVec3::X, DVec3::Y, DVec3::Z];
                    let ours = plane
                        .rays(o.as_dvec3(), frame, 1.0, reach as f64)
                        .is_some_and(|r| r.blocks(d.as_dvec3()));
                    let bvhs = bvh.occluded(o, d, 0.0, reach);
                    (hits, misses) = (hits + ours as usize, misses + !ours as usize);
                    differ += (ours != bvhs) as usize;
                }
            }
        }
    }
    assert!(hits > 2000 && misses > 2000, "{hits} hits, {misses} misses");
    assert!(differ <= 3, "{differ} of {} rays differ", hits + misses);
}

/// A disc fanned into 20,000 slivers about its centre: each sliver's bounds cross a large part
/// of the plane, and listing every cell of its bounds took 13 KB per triangle (270 MB here). The covered-cell grid coarsens instead, and still answers as the BVH does.
#[test]
fn a_fan_of_slivers_keeps_the_coverage_grid_small() {
    use aokit::raytrace::Bvh;
    use glam::DVec3;
    let fan = disc(Vec3::ZERO, 1.0, 20_000);
    let plane = PlanarOccluder::detect(&fan).unwrap();
    let per_triangle = plane.memory_bytes() / fan.triangles.len();
    assert!(per_triangle < 300, "{per_triangle} bytes per triangle");
    let bvh = Bvh::new(&fan.positions, &fan.triangles);
    let origin = Vec3::new(0.2, 0.7, -0.1);
    let mut differ = 0;
    for i in 0..400 {
        let a = i as f32 * 2.399_963;
        let d = Vec3::new(a.cos() * 0.9, -0.6, a.sin() * 0.9).normalize();
        let ours = plane
            .rays(
                origin.as_dvec3(),
                [DVec3::X, DVec3::Y, DVec3::Z],
                1.0,
                f64::INFINITY,
            )
            .is_some_and(|r| r.blocks(d.as_dvec3()));
        differ += (ours != bvh.occluded(origin, d, 0.0, f32::INFINITY)) as usize;
    }
    assert!(differ <= 2, "{differ} of 400 rays differ");
}

/// The square [0, 3]² in y = 0 without the hole [1, 2]², cut into `n` × `n` quads per unit
/// (kept where they miss the hole), with the vertices right of x = 1.5 given twice (a seam, as
/// UV islands leave in exported meshes: the triangles share corners by position only).
fn holed_square(n: u32) -> Mesh {
    let side = 3 * n;
    let at = |i: u32, j: u32| Vec3::new(i as f32 / n as f32, 0.0, j as f32 / n as f32);
    let mut positions = Vec::new();
    for j in 0..=side {
        for i in 0..=side {
            positions.push(at(i, j));
        }
    }
    let seam = positions.len() as u32;
    positions.extend_from_within(..);
    let idx = |i: u32, j: u32, right: bool| j * (side + 1) + i + if right { seam } else { 0 };
    let mut triangles = Vec::new();
    for j in 0..side {
        for i in 0..side {
            let in_hole = (n..2 * n).contains(&i) && (n..2 * n).contains(&j);
            if in_hole {
                continue;
            }
            let right = 2 * i >= side;
            let q = |a: u32, b: u32| idx(a, b, right);
            triangles.push([q(i, j), q(i + 1, j), q(i + 1, j + 1)]);
            triangles.push([q(i, j), q(i + 1, j + 1), q(i, j + 1)]);
        }
    }
    Mesh::from_parts(positions, triangles, None, None)
        .unwrap()
        .0
}

/// A finely cut plane occludes as its outline: the square with a hole cut into 6,400 triangles,
/// split along a seam, gives the same occlusion as the same shape in 16 triangles, from above,
/// below, beside and bounded, while holding a few triangles rather than thousands; and both
/// match ray tracing. Given twice, as a double-sided export writes it, it occludes once.
#[test]
fn a_finely_cut_plane_occludes_as_its_outline() {
    let fine = holed_square(20);
    assert_eq!(fine.triangles.len(), 7_200 - 800);
    let coarse = holed_square(1);
    assert_eq!(coarse.triangles.len(), 16, "at most the size kept as it is");
    let (fine_plane, coarse_plane) = (
        PlanarOccluder::detect(&fine).unwrap(),
        PlanarOccluder::detect(&coarse).unwrap(),
    );
    assert!(
        fine_plane.memory_bytes() < 8_000,
        "{} bytes: the triangles were kept",
        fine_plane.memory_bytes()
    );
    let points = [
        (Vec3::new(1.5, 0.4, 1.5), Vec3::new(0.1, -1.0, 0.2)),
        (Vec3::new(0.5, 0.3, 2.5), Vec3::NEG_Y),
        (Vec3::new(1.3, -0.2, 1.8), Vec3::Y),
        (Vec3::new(3.4, 0.2, 1.0), Vec3::new(-1.0, -0.1, 0.3)),
        (Vec3::new(-0.5, 1.0, -0.5), Vec3::new(1.0, -1.0, 1.0)),
    ];
    for max_distance in [f32::INFINITY, 0.9] {
        let truth = reference(&coarse, &points, max_distance);
        for ((p, n), (want, se)) in points.iter().zip(&truth) {
            let n = n.normalize();
            let (a, b) = (
                fine_plane.occlusion(*p, n, max_distance),
                coarse_plane.occlusion(*p, n, max_distance),
            );
            assert!((a - b).abs() < 1e-6, "{p} {n} {max_distance}: {a} and {b}");
            assert!(
                (a as f64 - want).abs() <= 4.0 * se + 1e-6,
                "{p}: {a} against {want} ± {se}"
            );
        }
    }
    // Some receiver sees it at all, or the comparison proves little.
    assert!(coarse_plane.occlusion(points[0].0, points[0].1.normalize(), f32::INFINITY) > 0.2);
    // The grid given twice, the copy wound the other way (a double-sided export): each
    // triangle counts once, as for the reference's rays.
    let mut twice = fine.triangles.clone();
    twice.extend(fine.triangles.iter().map(|&[a, b, c]| [a, c, b]));
    let doubled = Mesh::from_parts(fine.positions.clone(), twice, None, None)
        .unwrap()
        .0;
    let doubled_plane = PlanarOccluder::detect(&doubled).unwrap();
    for (p, n) in points {
        let n = n.normalize();
        let (one, two) = (
            fine_plane.occlusion(p, n, f32::INFINITY),
            doubled_plane.occlusion(p, n, f32::INFINITY),
        );
        assert!((two - one).abs() < 1e-6, "{p}: {one} once, {two} twice");
    }
}

/// A plane whose triangles meet at T-junctions (a unit square in two triangles beside one cut
/// into 4 × 4 quads: the first's edge has no vertex where the others' edges end) does not tile
/// by shared edges, so it keeps its triangles, and occludes as the same rectangle in two.
#[test]
fn a_plane_with_t_junctions_keeps_its_triangles() {
    let mut positions = vec![
        Vec3::new(0.0, 0.0, 0.0),
        Vec3::new(1.0, 0.0, 0.0),
        Vec3::new(1.0, 0.0, 1.0),
        Vec3::new(0.0, 0.0, 1.0),
    ];
    let mut triangles = vec![[0, 1, 2], [0, 2, 3]];
    let right = quad_grid(Vec3::new(1.0, 0.0, 0.0), Vec3::X, Vec3::Z, 4);
    let base = positions.len() as u32;
    positions.extend(&right.positions);
    triangles.extend(right.triangles.iter().map(|t| t.map(|i| i + base)));
    let cut = Mesh::from_parts(positions, triangles, None, None)
        .unwrap()
        .0;
    let whole = quad_grid(Vec3::ZERO, Vec3::X * 2.0, Vec3::Z, 1);
    let (cut_plane, whole_plane) = (
        PlanarOccluder::detect(&cut).unwrap(),
        PlanarOccluder::detect(&whole).unwrap(),
    );
    assert!(
        cut_plane.memory_bytes() > 34 * 72,
        "the triangles were replaced"
    );
    for (p, n) in [
        (Vec3::new(0.9, 0.5, 0.4), Vec3::NEG_Y),
        (Vec3::new(1.2, -0.3, 0.7), Vec3::Y),
        (Vec3::new(2.5, 0.2, 0.5), Vec3::new(-1.0, -0.2, 0.0)),
    ] {
        let n = n.normalize();
        let (a, b) = (
            cut_plane.occlusion(p, n, f32::INFINITY),
            whole_plane.occlusion(p, n, f32::INFINITY),
        );
        assert!((a - b).abs() < 1e-6, "{p}: {a} cut, {b} whole");
        assert!(b > 0.05, "{p} sees too little of it: {b}");
    }
}
