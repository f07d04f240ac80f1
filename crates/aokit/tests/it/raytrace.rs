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
                let m = registry::create(
                    "reference",
                    &Params::new().with("samples", 16).with("seed", 5),
                )
                .unwrap();
                let mut m = m.prepare(&scene).unwrap();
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

/// Bundles (packets of eight rays sharing an origin; of sixteen on AVX-512 for bundles of more
/// than eight) answer exactly as single rays do, for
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
    let m = registry::create(
        "reference",
        &Params::new().with("samples", 256).with("seed", 7),
    )
    .unwrap();
    let mut m = m.prepare(&scene).unwrap();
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

/// An icosahedron subdivided `levels` times (20·4^levels faces, outward winding), corners on the
/// sphere of `radius` about `centre`; corners are shared by index.
fn icosphere(levels: u32, centre: Vec3, radius: f32) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let g = (1.0 + 5f32.sqrt()) / 2.0;
    let mut unit: Vec<Vec3> = [
        [-1.0, g, 0.0],
        [1.0, g, 0.0],
        [-1.0, -g, 0.0],
        [1.0, -g, 0.0],
        [0.0, -1.0, g],
        [0.0, 1.0, g],
        [0.0, -1.0, -g],
        [0.0, 1.0, -g],
        [g, 0.0, -1.0],
        [g, 0.0, 1.0],
        [-g, 0.0, -1.0],
        [-g, 0.0, 1.0],
    ]
    .map(|p| Vec3::from(p).normalize())
    .to_vec();
    let mut faces: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..levels {
        let mut mid = std::collections::HashMap::new();
        let mut midpoint = |a: u32, b: u32, unit: &mut Vec<Vec3>| {
            *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
                unit.push((unit[a as usize] + unit[b as usize]).normalize());
                unit.len() as u32 - 1
            })
        };
        faces = faces
            .iter()
            .flat_map(|&[a, b, c]| {
                let ab = midpoint(a, b, &mut unit);
                let bc = midpoint(b, c, &mut unit);
                let ca = midpoint(c, a, &mut unit);
                [[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]
            })
            .collect();
    }
    (unit.iter().map(|&p| centre + p * radius).collect(), faces)
}

/// Leaks through a closed mesh: rays aimed exactly at its shared edges and vertices (and at
/// points 1e-7..1e-5 of an edge or a vertex away), per entry point (closest hit, any hit,
/// bundles); `by_target`: leaks of the three summed, for targets on an edge, near one,
/// at a vertex (or near one).
#[derive(Default, Debug)]
struct Leaks {
    rays: [u64; 3],
    leaks: [u64; 3],
    by_target: [u64; 3],
    /// Rays whose direction does not cross every face around its target the same way (the
    /// crossing is then not guaranteed): not counted. A few near the corners of the cow.
    skipped: u64,
}

/// Every target `p_k` lies on the mesh, with the unit normals of the faces around it. Where `o`
/// lies on the same side of all of them, the segment from `o` to a little past `p_k` crosses the
/// surface (exactly at `p_k` unless something lies before it): a watertight test must report a
/// hit at `t ≤ 1 + 1e-3` for `d = p_k − o`. (Where it does not, a line through a vertex can pass
/// the surface by, tangent to it.)
fn shoot(bvh: &Bvh, o: Vec3, targets: &[(Vec3, &[glam::DVec3])], kind: usize, leaks: &mut Leaks) {
    const T_MAX: f32 = 1.0 + 1e-3;
    let dirs: Vec<Vec3> = targets.iter().map(|&(p, _)| p - o).collect();
    let counted: Vec<bool> = dirs
        .iter()
        .zip(targets)
        .map(|(d, (_, normals))| {
            let s: Vec<f64> = normals.iter().map(|n| n.dot(d.as_dvec3())).collect();
            s.iter().all(|&x| x > 0.0) || s.iter().all(|&x| x < 0.0)
        })
        .collect();
    let mut bundle = vec![false; dirs.len()];
    bvh.occluded_bundle(o, &dirs, 0.0, T_MAX, &mut bundle);
    for ((&d, &count), &b) in dirs.iter().zip(&counted).zip(&bundle) {
        if !count {
            leaks.skipped += 1;
            continue;
        }
        let closest = bvh
            .closest_hit(o, d, 0.0, f32::INFINITY)
            .is_some_and(|h| h.t <= T_MAX);
        for (k, hit) in [closest, bvh.occluded(o, d, 0.0, T_MAX), b]
            .into_iter()
            .enumerate()
        {
            leaks.rays[k] += 1;
            leaks.leaks[k] += !hit as u64;
            leaks.by_target[kind] += !hit as u64;
        }
    }
}

/// Shoots at every shared edge and every vertex of a closed, consistently wound mesh, from
/// both sides (and from `deep` points, when given: points inside a convex mesh).
fn shoot_edges_and_vertices(
    positions: &[Vec3],
    triangles: &[[u32; 3]],
    deep: Option<&dyn Fn(&mut Rng) -> Vec3>,
    seed: u64,
) -> Leaks {
    use glam::DVec3;
    use std::collections::HashMap;
    let bvh = Bvh::new(positions, triangles);
    // Weld by position: a closed mesh may still split corners (seams of its texture).
    let mut weld = HashMap::new();
    let id: Vec<u32> = positions
        .iter()
        .map(|p| {
            let n = weld.len() as u32;
            *weld.entry(p.to_array().map(f32::to_bits)).or_insert(n)
        })
        .collect();
    let face_normal = |t: &[u32; 3]| {
        let [a, b, c] = t.map(|k| positions[k as usize].as_dvec3());
        (b - a).cross(c - a).normalize()
    };
    // Each undirected edge: its corners (in the first face's order) and the opposite corner of
    // each of its two faces.
    let mut edges: HashMap<(u32, u32), Vec<(usize, u32)>> = HashMap::new();
    let mut around: Vec<Vec<usize>> = vec![Vec::new(); weld.len()];
    for (f, t) in triangles.iter().enumerate() {
        for j in 0..3 {
            let (a, b, c) = (t[j], t[(j + 1) % 3], t[(j + 2) % 3]);
            let key = (
                id[a as usize].min(id[b as usize]),
                id[a as usize].max(id[b as usize]),
            );
            edges.entry(key).or_default().push((f, c));
            around[id[a as usize] as usize].push(f);
        }
    }
    let fans: Vec<Vec<DVec3>> = around
        .iter()
        .map(|faces| faces.iter().map(|&f| face_normal(&triangles[f])).collect())
        .collect();
    let mut rng = Rng::new(seed, 7);
    let mut leaks = Leaks::default();
    let mut edge_list: Vec<_> = edges.into_iter().collect();
    edge_list.sort_unstable_by_key(|e| e.0);
    for (_, faces) in &edge_list {
        assert_eq!(faces.len(), 2, "the mesh must be closed");
        let (f1, c1) = faces[0];
        let (f2, c2) = faces[1];
        let t = triangles[f1];
        let j = t.iter().position(|&k| k == c1).unwrap();
        let (ia, ib) = (t[(j + 1) % 3] as usize, t[(j + 2) % 3] as usize);
        let (a, b) = (positions[ia], positions[ib]);
        let (c1, c2) = (positions[c1 as usize], positions[c2 as usize]);
        let lerp = |s: f32| a + (b - a) * s;
        let mut r = |lo: f32, hi: f32| lo + (hi - lo) * rng.next_f32();
        // (target, its fraction along the edge)
        let on_edge: Vec<(Vec3, f32)> = (0..4)
            .map(|_| r(0.0, 1.0))
            .chain([1e-7, 1e-5, 1.0 - 1e-7, 1.0 - 1e-5])
            .map(|s| (lerp(s), s))
            .collect();
        let mut near_edge = Vec::new();
        for delta in [1e-7f32, 1e-6, 1e-5, r(1e-7, 1e-5)] {
            for c in [c1, c2] {
                let s = r(0.0, 1.0);
                let p = lerp(s);
                near_edge.push((p + (c - p) * delta, s));
            }
        }
        let normals = [face_normal(&triangles[f1]), face_normal(&triangles[f2])];
        let n = (normals[0] + normals[1]).normalize().as_vec3();
        let along = (b - a).normalize();
        let h = 0.5 * (b - a).length();
        let mut origins = vec![
            (a + b) * 0.5 - (n + along * r(-1.0, 1.0)) * h,
            (a + b) * 0.5 + (n + along * r(-1.0, 1.0)) * h,
        ];
        if let Some(deep) = deep {
            origins.push(deep(&mut rng));
        }
        // A target within rounding of a corner may lie on any face around it.
        let on = |(p, s): (Vec3, f32)| -> (Vec3, &[DVec3]) {
            if s < 1e-3 {
                (p, &fans[id[ia] as usize])
            } else if s > 1.0 - 1e-3 {
                (p, &fans[id[ib] as usize])
            } else {
                (p, &normals)
            }
        };
        let on_edge: Vec<_> = on_edge.into_iter().map(on).collect();
        let near_edge: Vec<_> = near_edge.into_iter().map(on).collect();
        for o in origins {
            shoot(&bvh, o, &on_edge, 0, &mut leaks);
            shoot(&bvh, o, &near_edge, 1, &mut leaks);
        }
    }
    for (v, faces) in around.iter().enumerate() {
        let Some(&f) = faces.first() else { continue };
        let t = triangles[f];
        let j = t.iter().position(|&k| id[k as usize] == v as u32).unwrap();
        let (p, q1, q2) = (
            positions[t[j] as usize],
            positions[t[(j + 1) % 3] as usize],
            positions[t[(j + 2) % 3] as usize],
        );
        let centroid = (p + q1 + q2) / 3.0;
        let targets = [
            p,
            p + (q1 - p) * 1e-7,
            p + (q1 - p) * 1e-6,
            p + (q1 - p) * 1e-5,
            p + (q2 - p) * 1e-7,
            p + (q2 - p) * 1e-6,
            p + (q2 - p) * 1e-5,
            p + (centroid - p) * 1e-7,
        ];
        let normals = &fans[v];
        let n = normals.iter().sum::<DVec3>().normalize().as_vec3();
        let h = 0.5 * (q1 - p).length().min((q2 - p).length());
        let tangent = (q1 - p).normalize() * (rng.next_f32() - 0.5) * 0.2;
        let mut origins = vec![p - (n + tangent) * h, p + (n - tangent) * h];
        if let Some(deep) = deep {
            origins.push(deep(&mut rng));
        }
        let targets = targets.map(|p| (p, &normals[..]));
        for o in origins {
            shoot(&bvh, o, &targets, 2, &mut leaks);
        }
    }
    leaks
}

/// The watertight test (Woop, Benthin & Wald 2013): rays aimed exactly at the shared edges and
/// vertices of closed meshes, or 1e-7..1e-5 of them away, never slip through, on any of the three
/// entry points. Möller–Trumbore evaluated each shared edge from a different corner in each of
/// its two triangles and let some of these rays through both (black pixels on the bunny's ear).
#[test]
fn rays_at_shared_edges_and_vertices_of_closed_meshes_never_leak() {
    let (centre, radius) = (Vec3::new(1.7, -0.4, 2.2), 0.3);
    let (positions, triangles) = icosphere(5, centre, radius);
    let deep = move |rng: &mut Rng| {
        centre + uniform_sphere([rng.next_f32(), rng.next_f32()]) * (0.5 * radius * rng.next_f32())
    };
    let sphere = shoot_edges_and_vertices(&positions, &triangles, Some(&deep), 1);
    let spot = load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/spot.obj"))
        .unwrap()
        .world_mesh();
    let spot = shoot_edges_and_vertices(&spot.positions, &spot.triangles, None, 2);
    eprintln!("icosphere: {sphere:?}\nspot: {spot:?}");
    for (name, l) in [("icosphere", &sphere), ("spot", &spot)] {
        assert!(
            l.skipped * 100 < l.rays[0],
            "{name}: {} rays skipped",
            l.skipped
        );
        assert_eq!(
            l.leaks, [0; 3],
            "{name}: leaks (closest, any, bundle) of {:?}",
            l.rays
        );
    }
    let total: u64 = sphere.rays.iter().chain(&spot.rays).sum();
    assert!(total >= 2_000_000, "only {total} rays");
}

/// `(t, u, v)` of the ray through triangle `tri` in f64, edges included.
fn hit_f64(positions: &[Vec3], tri: [u32; 3], o: Vec3, d: Vec3) -> Option<(f64, f64, f64)> {
    let [a, b, c] = tri.map(|k| positions[k as usize].as_dvec3());
    let (o, d) = (o.as_dvec3(), d.as_dvec3());
    let (e1, e2) = (b - a, c - a);
    let p = d.cross(e2);
    let det = e1.dot(p);
    if det == 0.0 {
        return None;
    }
    let s = o - a;
    let u = s.dot(p) / det;
    let q = s.cross(e1);
    let v = d.dot(q) / det;
    let t = e2.dot(q) / det;
    (u >= 0.0 && v >= 0.0 && u + v <= 1.0 && t > 0.0).then_some((t, u, v))
}

/// A closest hit's distance and barycentrics agree with an f64 computation, within the rounding
/// of the corners in ray space (a few ulp of their distance from the origin, stretched by
/// `1/cos` of the ray's angle to the face), and its triangle is the nearest one or a neighbour
/// across an edge the ray passes within that rounding of.
#[test]
fn closest_hit_distance_and_barycentrics_match_f64() {
    use glam::DVec3;
    let (positions, triangles) = icosphere(4, Vec3::ZERO, 1.0);
    let spot = load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/spot.obj"))
        .unwrap()
        .world_mesh();
    for (name, positions, triangles) in [
        ("icosphere", &positions, &triangles),
        ("spot", &spot.positions, &spot.triangles),
    ] {
        let bvh = Bvh::new(positions, triangles);
        let mut rng = Rng::new(12, 3);
        let (mut checked, mut neighbours) = (0, 0);
        while checked < 3000 {
            let f = (rng.next_u64() % triangles.len() as u64) as usize;
            let [a, b, c] = triangles[f].map(|k| positions[k as usize]);
            let (mut s, mut r) = (rng.next_f32(), rng.next_f32());
            if s + r > 1.0 {
                (s, r) = (1.0 - s, 1.0 - r);
            }
            let p = a + (b - a) * s + (c - a) * r;
            let o = p + uniform_sphere([rng.next_f32(), rng.next_f32()]) * 0.3;
            let d = (p - o) * (0.5 + rng.next_f32());
            let mut want: Option<(f64, usize, f64, f64)> = None;
            for (k, &t) in triangles.iter().enumerate() {
                if let Some((tt, u, v)) = hit_f64(positions, t, o, d) {
                    if want.is_none_or(|w| tt < w.0) {
                        want = Some((tt, k, u, v));
                    }
                }
            }
            let Some((t, k, u, v)) = want else { continue };
            let corners = triangles[k].map(|i| positions[i as usize].as_dvec3());
            let [ca, cb, cc] = corners;
            let normal = (cb - ca).cross(cc - ca);
            let cos = normal.normalize().dot(d.as_dvec3().normalize()).abs();
            if cos < 1e-3 {
                continue; // too grazing for the bounds below to say much
            }
            let reach = corners
                .iter()
                .map(|&x| (x - o.as_dvec3()).abs().max_element())
                .fold(0.0, f64::max);
            let longest = [cb - ca, cc - cb, ca - cc]
                .iter()
                .map(|e| e.length())
                .fold(0.0, f64::max);
            let altitude = normal.length() / longest;
            let eps = f32::EPSILON as f64;
            let tol_t = 16.0 * eps * reach / (d.as_dvec3().length() * cos) + 4.0 * eps * t;
            let tol_uv = 16.0 * eps * reach / (altitude * cos) + 1e-6;
            let got = bvh
                .closest_hit(o, d, 0.0, f32::INFINITY)
                .unwrap_or_else(|| panic!("{name}: no hit, f64 hits {k} at {t}"));
            assert!(
                (got.t as f64 - t).abs() <= tol_t,
                "{name}: t {} vs {t} (tolerance {tol_t})",
                got.t
            );
            let (gu, gv) = if got.triangle as usize == k {
                (u, v)
            } else {
                assert!(
                    [u, v, 1.0 - u - v].iter().any(|&x| x <= tol_uv),
                    "{name}: triangle {} instead of {k}, not at an edge",
                    got.triangle
                );
                neighbours += 1;
                // Barycentrics of the crossing with the reported triangle's plane.
                let [a, b, c] =
                    triangles[got.triangle as usize].map(|i| positions[i as usize].as_dvec3());
                let (od, dd) = (o.as_dvec3(), d.as_dvec3());
                let n = (b - a).cross(c - a);
                let x = od + dd * ((a - od).dot(n) / dd.dot(n));
                let area = |p: DVec3, q: DVec3| (q - p).cross(x - p).dot(n) / n.dot(n);
                (area(c, a), area(a, b))
            };
            assert!(
                (got.u as f64 - gu).abs() <= tol_uv && (got.v as f64 - gv).abs() <= tol_uv,
                "{name}: (u, v) = ({}, {}) vs ({gu}, {gv}) (tolerance {tol_uv})",
                got.u,
                got.v
            );
            checked += 1;
        }
        assert!(neighbours < 30, "{name}: {neighbours} neighbours reported");
    }
}

/// A wall 0.5 away, 2 high and 20,000 wide, of two triangles: Woop et al.'s own distance
/// (`Σ e_i·z_i / det` in ray space) cancels between terms of the size of the far corners and
/// came out negative for 0.8% of these rays, so the test takes the distance from the plane.
/// Every ray that hits in f64 must hit, at the same distance, on every entry point.
#[test]
fn huge_triangles_near_the_origin_are_hit_where_f64_hits_them() {
    let (d, h, w) = (0.5f32, 2.0f32, 1.0e4f32);
    let positions = vec![
        Vec3::new(d, 0.0, -w),
        Vec3::new(d, 0.0, w),
        Vec3::new(d, h, w),
        Vec3::new(d, h, -w),
    ];
    let triangles = vec![[0u32, 1, 2], [0, 2, 3]];
    let bvh = Bvh::new(&positions, &triangles);
    let o = Vec3::new(0.0, 1e-6, 0.3);
    let mut rng = Rng::new(1, 1);
    let dirs: Vec<Vec3> = (0..40_000)
        .map(|_| {
            let d = uniform_sphere([rng.next_f32(), rng.next_f32()]);
            Vec3::new(d.x, d.y.abs(), d.z)
        })
        .collect();
    let mut bundle = vec![false; dirs.len()];
    bvh.occluded_bundle(o, &dirs, 0.0, f32::INFINITY, &mut bundle);
    let mut hits = 0;
    for (&dir, &b) in dirs.iter().zip(&bundle) {
        let want = triangles
            .iter()
            .filter_map(|&t| hit_f64(&positions, t, o, dir))
            .map(|h| h.0)
            .reduce(f64::min);
        let got = bvh.closest_hit(o, dir, 0.0, f32::INFINITY);
        assert_eq!(
            want.is_some(),
            got.is_some(),
            "direction {dir}: {want:?} {got:?}"
        );
        assert_eq!(want.is_some(), bvh.occluded(o, dir, 0.0, f32::INFINITY));
        assert_eq!(want.is_some(), b, "bundle, direction {dir}");
        if let (Some(w), Some(g)) = (want, got) {
            hits += 1;
            assert!((g.t as f64 - w).abs() <= 1e-3 * w, "t {} vs {w}", g.t);
        }
    }
    assert!(hits > 10_000, "{hits} hits");
}

/// The reference traces its receivers in a spatial order of its own (`spatial_order`), not in
/// the order given, and each receiver's estimate is still the one of its index alone: at every
/// bunny vertex, given as points, the visibility, error and bent normal equal a lone
/// `estimate` with that index's stream, bit for bit.
#[test]
fn reference_estimates_do_not_depend_on_the_tracing_order() {
    use aokit::methods::reference::{PreparedReference, ReferenceSettings, Scratch};
    let m = bunny();
    let positions = m.positions.clone();
    let normals: Vec<Vec3> = m.normals.iter().map(|n| n.normalize_or_zero()).collect();
    let scene = aokit::scene::Scene::from_mesh(m, Default::default());
    let settings = ReferenceSettings {
        samples: 64,
        seed: 3,
        ..Default::default()
    };
    let mut prepared = PreparedReference::new(settings, &scene);
    let out = crate::support::at_points(&mut prepared, &positions, &normals);
    let order = aokit::raytrace::spatial_order(&positions);
    let mut sorted = order.clone();
    sorted.sort_unstable();
    assert!(sorted.iter().enumerate().all(|(i, &k)| k as usize == i));
    assert!(
        order
            .iter()
            .enumerate()
            .filter(|&(i, &k)| k as usize != i)
            .count()
            > positions.len() / 2,
        "the bunny's vertex order is already spatial: the test would not reorder anything"
    );
    let (std_error, bent) = (out.std_error.unwrap(), out.bent_normals.unwrap());
    let mut scratch = Scratch::default();
    for i in 0..positions.len() {
        if normals[i] == Vec3::ZERO {
            continue;
        }
        // The points' normals are normalized once more on the way in, as given points' are.
        let n = normals[i].normalize_or_zero();
        let e = prepared.estimate(positions[i], n, i as u64, &mut scratch);
        assert_eq!(
            (out.visibility[i], std_error[i], bent[i]),
            (e.visibility, e.std_error, e.bent_normal),
            "vertex {i}"
        );
    }
}
