//! BVH queries: validation, agreement with brute force, near hits at any scale, determinism.

use aokit::mesh::io::load;
use aokit::method::{no_progress, Params, Receivers};
use aokit::raytrace::Bvh;
use aokit::registry;
use aokit::sampling::{uniform_sphere, Rng};
use glam::Vec3;
use std::path::Path;

fn bunny() -> aokit::mesh::Mesh {
    load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/stanford-bunny.obj"))
        .unwrap()
        .world_mesh()
}

fn brute_force(positions: &[Vec3], tris: &[[u32; 3]], o: Vec3, d: Vec3) -> Option<(f32, u32)> {
    let mut best: Option<(f32, u32)> = None;
    for (i, t) in tris.iter().enumerate() {
        let [a, b, c] = t.map(|k| positions[k as usize].as_dvec3());
        let (o, d) = (o.as_dvec3(), d.as_dvec3());
        let (e1, e2) = (b - a, c - a);
        let p = d.cross(e2);
        let det = e1.dot(p);
        if det == 0.0 {
            continue;
        }
        let s = o - a;
        let u = s.dot(p) / det;
        let q = s.cross(e1);
        let v = d.dot(q) / det;
        let tt = e2.dot(q) / det;
        if u >= 0.0
            && v >= 0.0
            && u + v <= 1.0
            && tt > 0.0
            && best.is_none_or(|b| (tt as f32) < b.0)
        {
            best = Some((tt as f32, i as u32));
        }
    }
    best
}

#[test]
fn bvh_of_the_bunny_is_valid_and_agrees_with_brute_force() {
    let m = bunny();
    let bvh = Bvh::new(&m.positions, &m.triangles);
    bvh.validate();
    assert_eq!(bvh.triangle_count(), m.triangles.len());
    let (lo, hi) = m.bounds();
    let centre = (lo + hi) * 0.5;
    let mut rng = Rng::new(1, 0);
    let (mut hits, mut mismatches) = (0, 0);
    for _ in 0..400 {
        let o = centre + uniform_sphere([rng.next_f32(), rng.next_f32()]) * (hi - lo).length();
        let target = lo + (hi - lo) * Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32());
        let d = (target - o).normalize();
        let want = brute_force(&m.positions, &m.triangles, o, d);
        let got = bvh.closest_hit(o, d, 0.0, f32::INFINITY);
        assert_eq!(
            want.is_some(),
            got.is_some(),
            "hit/miss disagree for ray {o} {d}"
        );
        assert_eq!(want.is_some(), bvh.occluded(o, d, 0.0, f32::INFINITY));
        if let (Some(w), Some(g)) = (want, got) {
            hits += 1;
            assert!((w.0 - g.t).abs() <= 1e-5 * w.0, "t {} vs {}", w.0, g.t);
            if w.1 != g.triangle {
                mismatches += 1; // a ray through a shared edge may report either triangle
            }
            // t_max just short of the hit: no occlusion; just past it: occluded.
            assert!(!bvh.occluded(o, d, 0.0, w.0 * 0.999));
            assert!(bvh.occluded(o, d, 0.0, w.0 * 1.001));
            assert!(
                !bvh.occluded(o, d, w.0 * 1.001, w.0 * 1.002)
                    || brute_force_between(&m, o, d, w.0 * 1.001, w.0 * 1.002)
            );
        }
    }
    assert!(hits > 200, "too few hits ({hits}) to mean anything");
    assert!(
        mismatches <= 2,
        "{mismatches} rays reported a different triangle"
    );
}

fn brute_force_between(m: &aokit::mesh::Mesh, o: Vec3, d: Vec3, t0: f32, t1: f32) -> bool {
    // Re-cast from t0 and see if the next surface lies before t1.
    brute_force(&m.positions, &m.triangles, o + d * t0, d).is_some_and(|(t, _)| t < t1 - t0)
}

#[test]
fn bvh_validates_with_nothing_one_and_many_triangles() {
    let empty = Bvh::new(&[], &[]);
    empty.validate();
    assert!(!empty.occluded(Vec3::ZERO, Vec3::X, 0.0, f32::INFINITY));
    let p = [Vec3::ZERO, Vec3::X, Vec3::Y];
    let one = Bvh::new(&p, &[[0, 1, 2]]);
    one.validate();
    let hit = one
        .closest_hit(Vec3::new(0.25, 0.25, 1.0), -Vec3::Z, 0.0, f32::INFINITY)
        .unwrap();
    assert!((hit.t - 1.0).abs() < 1e-6 && hit.triangle == 0);
    // Many triangles at one point and many coplanar ones.
    let mut rng = Rng::new(4, 4);
    let positions: Vec<Vec3> = (0..3000)
        .map(|_| Vec3::new(rng.next_f32(), rng.next_f32(), 0.0))
        .collect();
    let tris: Vec<[u32; 3]> = (0..1000).map(|i| [3 * i, 3 * i + 1, 3 * i + 2]).collect();
    Bvh::new(&positions, &tris).validate();
}

/// Hits closer than 1e-4 (obvhs's fixed traversal epsilon) must be found, on a tiny mesh and
/// on a huge one far from the origin.
#[test]
fn near_hits_on_tiny_and_huge_meshes() {
    for (scale, offset) in [
        (1e-6f32, Vec3::ZERO),
        (1.0, Vec3::ZERO),
        (1e5, Vec3::new(1e6, 2e6, -1e6)),
    ] {
        // Two parallel unit squares (scaled) a hundredth of their size apart.
        let sq = |z: f32| {
            [
                Vec3::new(0.0, 0.0, z),
                Vec3::new(1.0, 0.0, z),
                Vec3::new(1.0, 1.0, z),
                Vec3::new(0.0, 1.0, z),
            ]
        };
        let positions: Vec<Vec3> = sq(0.0)
            .into_iter()
            .chain(sq(0.01))
            .map(|p| p * scale + offset)
            .collect();
        let tris = vec![[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]];
        let bvh = Bvh::new(&positions, &tris);
        bvh.validate();
        let p = Vec3::new(0.5, 0.5, 0.0) * scale + offset;
        let o = bvh.offset_origin(p, Vec3::Z);
        assert!(
            o != p,
            "the origin must move off the surface (scale {scale})"
        );
        let hit = bvh
            .closest_hit(o, Vec3::Z, 0.0, f32::INFINITY)
            .expect("the upper square is hit");
        assert!(
            hit.triangle >= 2,
            "the ray hit its own surface at scale {scale}"
        );
        let want = 0.01 * scale - bvh.offset_distance(p);
        assert!(
            (hit.t - want).abs() < 1e-3 * want,
            "t = {} (want {want}) at scale {scale}",
            hit.t
        );
        assert!(bvh.occluded(o, Vec3::Z, 0.0, 0.02 * scale));
        assert!(!bvh.occluded(o, Vec3::Z, 0.0, 0.009 * scale));
        // Leaving along the surface's normal from below does not hit the surface itself.
        let below = bvh.offset_origin(p, -Vec3::Z);
        assert!(
            !bvh.occluded(below, -Vec3::Z, 0.0, f32::INFINITY),
            "self-hit at scale {scale}"
        );
    }
}

/// Concave creases on the bunny: with a fixed 1e-4 start distance, rays that leave a vertex and
/// hit a neighbouring face within 1e-4 would be lost; here every such ray agrees with brute force.
#[test]
fn short_rays_from_bunny_vertices_agree_with_brute_force() {
    let m = bunny();
    let bvh = Bvh::new(&m.positions, &m.triangles);
    let mut rng = Rng::new(9, 9);
    let mut near = 0;
    for i in (0..m.positions.len()).step_by(97) {
        let n = m.normals[i];
        if n == Vec3::ZERO {
            continue;
        }
        let o = bvh.offset_origin(m.positions[i], n);
        for _ in 0..8 {
            let mut d = uniform_sphere([rng.next_f32(), rng.next_f32()]);
            if d.dot(n) < 0.0 {
                d = -d;
            }
            let want = brute_force(&m.positions, &m.triangles, o, d);
            let got = bvh.closest_hit(o, d, 0.0, f32::INFINITY).map(|h| h.t);
            assert_eq!(
                want.map(|w| w.0).is_some(),
                got.is_some(),
                "vertex {i} direction {d}"
            );
            if let (Some(w), Some(g)) = (want, got) {
                // f32 coordinates near 0.1 carry about 1e-8 of rounding: allow a few ulps.
                assert!(
                    (w.0 - g).abs() <= 1e-4 * w.0 + 1e-7,
                    "vertex {i}: t {} vs {g}",
                    w.0
                );
                if w.0 < 1e-4 {
                    near += 1;
                }
            }
        }
    }
    assert!(near > 0, "the sample should contain hits closer than 1e-4");
}

#[test]
fn results_are_bit_identical_for_one_and_two_threads() {
    let scene =
        load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/stanford-bunny.obj"))
            .unwrap();
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| {
                let mut m = registry::create(
                    "reference",
                    &Params::new().with("samples", 16).with("seed", 5),
                )
                .unwrap();
                m.prepare(&scene).unwrap();
                m.evaluate(&Receivers::Vertices, &no_progress).unwrap()
            })
    };
    let (a, b) = (run(1), run(2));
    assert_eq!(a.visibility.len(), 35947);
    assert!(a
        .visibility
        .iter()
        .zip(&b.visibility)
        .all(|(x, y)| x.to_bits() == y.to_bits()));
    assert!(a
        .bent_normals
        .unwrap()
        .iter()
        .zip(b.bent_normals.unwrap().iter())
        .all(|(x, y)| x.to_array().map(f32::to_bits) == y.to_array().map(f32::to_bits)));
    let unused = a
        .visibility
        .iter()
        .zip(scene.world_mesh().used_vertices())
        .filter(|(_, u)| !u)
        .map(|(v, _)| *v)
        .collect::<Vec<_>>();
    assert_eq!(unused.len(), 1113);
    assert!(unused.iter().all(|&v| v == 1.0));
    assert!(a
        .visibility
        .iter()
        .all(|v| v.is_finite() && (0.0..=1.0).contains(v)));
}

/// Bundles (packets of eight rays sharing an origin) answer exactly as single rays do, for
/// bundle sizes that fill, and do not fill, the last packet; unbounded and bounded.
#[test]
fn bundles_answer_as_single_rays() {
    let m = bunny();
    let bvh = Bvh::new(&m.positions, &m.triangles);
    let (lo, hi) = m.bounds();
    let mut rng = Rng::new(2, 2);
    let (mut total, mut blocked) = (0, 0);
    for (i, size) in (0..m.positions.len())
        .step_by(37)
        .zip([64usize, 13, 8, 1, 30].into_iter().cycle())
    {
        let n = m.normals[i];
        if n == Vec3::ZERO {
            continue;
        }
        let o = bvh.offset_origin(m.positions[i], n);
        let dirs: Vec<Vec3> = (0..size)
            .map(|_| {
                let d = uniform_sphere([rng.next_f32(), rng.next_f32()]);
                if d.dot(n) < 0.0 {
                    -d
                } else {
                    d
                }
            })
            .collect();
        for t_max in [f32::INFINITY, 0.05 * (hi - lo).length()] {
            let mut got = vec![false; size];
            bvh.occluded_bundle(o, &dirs, 0.0, t_max, &mut got);
            for (d, g) in dirs.iter().zip(&got) {
                assert_eq!(
                    *g,
                    bvh.occluded(o, *d, 0.0, t_max),
                    "vertex {i} direction {d} t_max {t_max}"
                );
                total += 1;
                blocked += *g as usize;
            }
        }
    }
    assert!(
        blocked > total / 20 && blocked < total,
        "{blocked} of {total} blocked: the sample should mix hits and misses"
    );
}

/// Reference visibility of every vertex of `mesh` at 256 samples, seed 7.
fn reference_at_vertices(mesh: aokit::mesh::Mesh) -> Vec<f32> {
    let scene = aokit::scene::Scene::from_mesh(mesh, Default::default());
    let mut m = registry::create(
        "reference",
        &Params::new().with("samples", 256).with("seed", 7),
    )
    .unwrap();
    m.prepare(&scene).unwrap();
    m.evaluate(&Receivers::Vertices, &no_progress)
        .unwrap()
        .visibility
}

fn rmse(a: &[f32], b: &[f32]) -> f64 {
    let sum: f64 = a.iter().zip(b).map(|(x, y)| ((x - y) as f64).powi(2)).sum();
    (sum / a.len() as f64).sqrt()
}

/// Ray origins are offset by the errors of the point and of the triangles it lies on, not by the
/// scene's extent: one stray triangle at x = 1e8 used to raise every offset (RMSE 0.141 against
/// the bunny alone) and a translation 400 bunny sizes away used to drift (0.0098).
#[test]
fn reference_ignores_a_stray_far_triangle_and_a_translation() {
    let m = bunny();
    let n = m.vertex_count();
    let alone = reference_at_vertices(m.clone());

    let mut positions = m.positions.clone();
    let base = positions.len() as u32;
    positions.extend([
        Vec3::new(1e8, 0.0, 0.0),
        Vec3::new(1e8 + 100.0, 0.0, 0.0),
        Vec3::new(1e8, 100.0, 0.0),
    ]);
    let mut triangles = m.triangles.clone();
    triangles.push([base, base + 1, base + 2]);
    let (stray, _) = aokit::mesh::Mesh::from_parts(positions, triangles, None, None).unwrap();
    let with_stray = reference_at_vertices(stray);
    let e = rmse(&alone, &with_stray[..n]);
    assert!(e <= 0.005, "stray triangle at 1e8: RMSE {e}");

    let (lo, hi) = m.bounds();
    let size = (hi - lo).max_element();
    let shift = Vec3::new(400.0 * size, 0.0, 0.0);
    let moved_positions: Vec<Vec3> = m.positions.iter().map(|&p| p + shift).collect();
    let (moved, _) =
        aokit::mesh::Mesh::from_parts(moved_positions, m.triangles.clone(), None, None).unwrap();
    let far = reference_at_vertices(moved);
    let e = rmse(&alone, &far);
    assert!(e <= 0.005, "bunny moved by {shift}: RMSE {e}");
}

/// Coincident triangles used to make the PLOC build quadratic (16,000 copies: 3.5 s); 100,000
/// copies must build like 100,000 distinct triangles. Timing is left to the benchmark: this
/// checks the duplicates are built once and answer queries as one.
#[test]
fn coincident_triangles_are_built_once() {
    let positions = vec![Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::new(0.0, 0.0, 1.0)];
    let mut tris = vec![[0u32, 1, 2]; 100_000];
    tris.push([2, 1, 0]); // the same corners wound the other way
    tris.push([0, 1, 3]);
    let bvh = Bvh::new(&positions, &tris);
    bvh.validate();
    assert_eq!(bvh.triangle_count(), 2);
    let hit = bvh
        .closest_hit(Vec3::new(0.2, 0.2, 1.0), -Vec3::Z, 0.0, f32::INFINITY)
        .unwrap();
    assert_eq!(hit.triangle, 0, "the lowest-numbered copy answers");
    let hit = bvh
        .closest_hit(Vec3::new(0.2, -1.0, 0.2), Vec3::Y, 0.0, f32::INFINITY)
        .unwrap();
    assert_eq!(hit.triangle, 100_001);
}
