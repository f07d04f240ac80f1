//! Surface elements (Bunnell): the shadow term's closed form, passes, the hierarchy against
//! brute force, inside a closed sphere, degenerate input, and moving vertices.

use aokit::eval::metrics::error_stats;
use aokit::mesh::io::load;
use aokit::mesh::shapes::uv_sphere;
use aokit::method::{no_progress, Params, Receivers};
use aokit::methods::discs::{shadow, DiscSettings, DiscSolver, ShadowForm};
use aokit::registry;
use aokit::scene::Scene;
use glam::Vec3;
use std::path::Path;

fn asset(name: &str) -> Scene {
    load(
        &Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../assets")
            .join(name),
    )
    .unwrap()
}

fn run(scene: &Scene, params: &str) -> Vec<f32> {
    let m = registry::create("discs", &Params::parse_list(params).unwrap()).unwrap();
    let mut m = m.prepare(scene).unwrap();
    let out = m.evaluate(&Receivers::Vertices, &no_progress).unwrap();
    assert!(out
        .visibility
        .iter()
        .all(|v| v.is_finite() && (0.0..=1.0).contains(v)));
    out.visibility
}

/// An emitter disc of radius R on the receiver's axis at distance r, seen from its back face:
/// the shadow is the disc's solid angle over 2π, 1 − r/√(r² + R²).
#[test]
fn on_axis_disc_shadow_is_its_solid_angle() {
    for (r, big_r) in [(1.0f32, 0.5f32), (2.0, 2.0), (0.3, 1.0)] {
        let area = std::f32::consts::PI * big_r * big_r;
        let (s, v) = shadow(
            ShadowForm::Bunnell,
            Vec3::ZERO,
            Vec3::Z,
            Vec3::new(0.0, 0.0, r),
            Vec3::Z,
            area,
        );
        let want = 1.0 - r / (r * r + big_r * big_r).sqrt();
        assert!((s - want).abs() < 1e-6, "r={r} R={big_r}: {s} vs {want}");
        assert_eq!(v, Vec3::Z);
        // Facing the receiver (front face toward it) it casts nothing in Bunnell's form …
        assert_eq!(
            shadow(
                ShadowForm::Bunnell,
                Vec3::ZERO,
                Vec3::Z,
                Vec3::new(0.0, 0.0, r),
                -Vec3::Z,
                area
            )
            .0,
            0.0
        );
        // … and the disc form factor A/(πr² + A) in the front-face form.
        let (f, _) = shadow(
            ShadowForm::FrontFace,
            Vec3::ZERO,
            Vec3::Z,
            Vec3::new(0.0, 0.0, r),
            -Vec3::Z,
            area,
        );
        assert!((f - area / (std::f32::consts::PI * r * r + area)).abs() < 1e-6);
    }
    // Behind the receiver's horizon: nothing; degenerate emitters: nothing, never NaN.
    assert_eq!(
        shadow(
            ShadowForm::Bunnell,
            Vec3::ZERO,
            Vec3::Z,
            Vec3::new(0.0, 0.0, -1.0),
            Vec3::Z,
            1.0
        )
        .0,
        0.0
    );
    assert_eq!(
        shadow(
            ShadowForm::Bunnell,
            Vec3::ZERO,
            Vec3::Z,
            Vec3::ZERO,
            Vec3::Z,
            1.0
        )
        .0,
        0.0
    );
    assert_eq!(
        shadow(
            ShadowForm::Bunnell,
            Vec3::ZERO,
            Vec3::Z,
            Vec3::Z,
            Vec3::Z,
            0.0
        )
        .0,
        0.0
    );
}

/// A closed sphere seen from inside (normals inward) is fully occluded: the front-face form
/// sums to about 1; Bunnell's back-face form casts nothing there, the documented limitation.
#[test]
fn inside_a_closed_sphere() {
    let mut m = uv_sphere(Vec3::ZERO, 1.0, 48, 96);
    for t in &mut m.triangles {
        t.swap(1, 2); // turn the faces, and so the area-weighted element normals, inwards
    }
    let scene = Scene::from_mesh(m.clone(), Default::default());
    let used = m.used_vertices();
    let front = run(&scene, "form=frontface,passes=1,combine=last");
    let mean_front = front
        .iter()
        .zip(&used)
        .filter(|(_, &u)| u)
        .map(|(&v, _)| v)
        .sum::<f32>()
        / used.iter().filter(|&&u| u).count() as f32;
    assert!(
        mean_front < 0.08,
        "front-face inside a sphere: mean visibility {mean_front}"
    );
    let back = run(&scene, "form=bunnell,passes=1,combine=last");
    let mean_back = back
        .iter()
        .zip(&used)
        .filter(|(_, &u)| u)
        .map(|(&v, _)| v)
        .sum::<f32>()
        / used.iter().filter(|&&u| u).count() as f32;
    assert!(
        mean_back > 0.9,
        "back-face form inside a sphere: mean visibility {mean_back}"
    );
}

/// Pass 2 weights each emitter by its own pass-1 accessibility, so it is never darker than
/// pass 1, and brighter wherever shadowing emitters are themselves shadowed.
#[test]
fn pass_two_corrects_double_shadowing() {
    let scene = asset("spot.obj");
    let p1 = run(&scene, "passes=1,combine=last");
    let p2 = run(&scene, "passes=2,combine=last");
    assert!(p1.iter().zip(&p2).all(|(a, b)| b >= a));
    let brighter = p1.iter().zip(&p2).filter(|(a, b)| **b > **a + 1e-3).count();
    assert!(
        brighter > p1.len() / 4,
        "only {brighter} of {} vertices got brighter",
        p1.len()
    );
    // Three passes over-darken again relative to two (odd passes are too dark).
    let p3 = run(&scene, "passes=3,combine=last");
    assert!(p3.iter().zip(&p2).all(|(c, b)| c <= &(b + 1e-6)));
}

/// The hierarchy agrees with brute force within 0.035 RMSE at the default threshold (measured
/// 0.030 on spot, whose 2,930 elements make parents coarse relative to the mesh), and more
/// closely as the threshold grows.
#[test]
fn hierarchy_agrees_with_brute_force() {
    let scene = asset("spot.obj");
    let brute = run(&scene, "brute=true,passes=2,combine=last");
    let rmse = |v: &[f32]| error_stats(v, &brute, None).rmse;
    let e2 = rmse(&run(&scene, "threshold=2,passes=2,combine=last"));
    let e16 = rmse(&run(&scene, "threshold=16,passes=2,combine=last"));
    let e1 = rmse(&run(&scene, "threshold=1,passes=2,combine=last"));
    assert!(e2 < 0.035, "threshold 2: RMSE {e2} against brute force");
    assert!(
        e16 < e2 && e2 < e1,
        "errors should fall with the threshold: {e1} {e2} {e16}"
    );
}

/// Degenerate input: zero-area faces, coincident vertices, unused vertices — finite output.
#[test]
fn degenerate_elements_give_no_nan() {
    let p = vec![
        Vec3::ZERO,
        Vec3::X,
        Vec3::Y,
        Vec3::X,
        Vec3::splat(5.0),
        Vec3::new(0.0, 0.0, 1.0),
    ];
    // Face 2 repeats a position under another index (zero area); vertex 4 is unused.
    let tris = vec![[0, 1, 2], [0, 2, 5], [1, 3, 2]];
    let mut solver = DiscSolver::new(&p, &tris, DiscSettings::default());
    solver.solve();
    assert!(solver.visibility().iter().all(|v| v.is_finite()));
    assert_eq!(solver.visibility()[4], 1.0);
    assert!(solver.bent_normals().iter().all(|b| b.is_finite()));
}

/// Moving vertices: a rigid motion leaves the result unchanged; a deformation refits the tree
/// and agrees with a solver built from scratch on the deformed mesh.
#[test]
fn updates_follow_moving_vertices() {
    let mesh = asset("spot.obj").world_mesh();
    let settings = DiscSettings {
        passes: 2,
        ..DiscSettings::default()
    };
    let mut solver = DiscSolver::new(&mesh.positions, &mesh.triangles, settings);
    solver.solve();
    let rest = solver.visibility().to_vec();
    let moved: Vec<Vec3> = mesh
        .positions
        .iter()
        .map(|&p| p + Vec3::new(3.0, -1.0, 2.0))
        .collect();
    solver.update(&moved);
    solver.solve();
    assert!(rest
        .iter()
        .zip(solver.visibility())
        .all(|(a, b)| (a - b).abs() < 1e-4));
    // A twist about the y axis, growing with height.
    let twisted: Vec<Vec3> = mesh
        .positions
        .iter()
        .map(|&p| {
            let a = 1.5 * p.y;
            Vec3::new(
                p.x * a.cos() - p.z * a.sin(),
                p.y,
                p.x * a.sin() + p.z * a.cos(),
            )
        })
        .collect();
    solver.update(&twisted);
    solver.solve();
    let mut fresh = DiscSolver::new(&twisted, &mesh.triangles, settings);
    fresh.solve();
    let rmse = error_stats(solver.visibility(), fresh.visibility(), None).rmse;
    // A twist of up to ~2 radians stretches the rest-pose clusters: stated tolerance 0.04
    // (measured 0.028).
    assert!(rmse < 0.04, "refitted vs rebuilt: RMSE {rmse}");
    let changed = rest
        .iter()
        .zip(solver.visibility())
        .filter(|(a, b)| (**a - **b).abs() > 0.01)
        .count();
    assert!(
        changed > 100,
        "the twist should change the AO of many vertices ({changed})"
    );
}

/// Inside a closed sphere every point sees the whole sphere (the form factors sum to 1), so
/// with uniform radiance 1 and albedo ρ each bounce adds ρ^k: 1 + ρ, then 1 + ρ + ρ².
#[test]
fn indirect_light_inside_a_sphere_has_the_closed_form() {
    let mut m = uv_sphere(Vec3::ZERO, 1.0, 32, 64);
    for t in &mut m.triangles {
        t.swap(1, 2);
    }
    let solver = DiscSolver::new(&m.positions, &m.triangles, DiscSettings::default());
    let n = m.vertex_count();
    let used = m.used_vertices();
    let rho = 0.5f32;
    for (bounces, want) in [(1u32, 1.0 + rho), (2, 1.0 + rho + rho * rho)] {
        let out = solver.indirect(&vec![Vec3::splat(rho); n], &vec![Vec3::ONE; n], bounces);
        let vals: Vec<f32> = out
            .iter()
            .zip(&used)
            .filter(|(_, &u)| u)
            .map(|(l, _)| l.x)
            .collect();
        let mean = vals.iter().sum::<f32>() / vals.len() as f32;
        eprintln!("sphere, {bounces} bounce(s): mean {mean:.4}, closed form {want:.4}");
        assert!(
            (mean - want).abs() < 0.05 * want,
            "{bounces} bounce(s): mean {mean}, closed form {want}"
        );
        assert!(
            vals.iter().all(|&v| (v - want).abs() < 0.15 * want),
            "{bounces} bounce(s): spread too wide"
        );
    }
}

/// One bounce in a closed box room lit only on its ceiling, against a Monte Carlo estimate
/// with aokit's ray queries: at floor vertices, ρ · E[L₀ at the first hit] over cosine rays.
#[test]
fn one_bounce_agrees_with_monte_carlo_in_a_room() {
    use aokit::raytrace::Bvh;
    use aokit::sampling::{cosine_hemisphere, orthonormal_basis, stratified_2d, Rng};
    // Faces point inwards: floor up, ceiling down, walls towards the centre.
    let faces = aokit::mesh::shapes::room(Vec3::new(2.0, 1.5, 2.0), 12);
    let mut mesh = aokit::mesh::Mesh::default();
    let mut face_of_vertex = Vec::new();
    let mut face_of_triangle = Vec::new();
    for (f, m) in faces.iter().enumerate() {
        mesh.append(m);
        face_of_vertex.extend(std::iter::repeat_n(f, m.vertex_count()));
        face_of_triangle.extend(std::iter::repeat_n(f, m.triangles.len()));
    }
    let n = mesh.vertex_count();
    let rho = 0.8f32;
    let direct: Vec<Vec3> = face_of_vertex
        .iter()
        .map(|&f| if f == 1 { Vec3::ONE } else { Vec3::ZERO })
        .collect();
    let solver = DiscSolver::new(&mesh.positions, &mesh.triangles, DiscSettings::default());
    let discs = solver.indirect(&vec![Vec3::splat(rho); n], &direct, 1);

    let bvh = Bvh::new(&mesh.positions, &mesh.triangles);
    let mut pts = Vec::new();
    let (mut se, mut count, mut mean) = (0.0f32, 0, 0.0f32);
    for v in (0..n).filter(|&v| face_of_vertex[v] == 0) {
        let p = mesh.positions[v];
        // Interior floor vertices: the disc elements at the room's edges are half-discs.
        if p.x < 0.3 || p.x > 1.7 || p.z < 0.3 || p.z > 1.7 {
            continue;
        }
        let nrm = Vec3::Y;
        let o = bvh.offset_origin(p, nrm);
        stratified_2d(&mut Rng::new(1, v as u64), 4096, &mut pts);
        let (t, b) = orthonormal_basis(nrm);
        let lit = pts
            .iter()
            .filter(|&&u| {
                let l = cosine_hemisphere(u);
                let d = t * l.x + b * l.y + nrm * l.z;
                bvh.closest_hit(o, d, 0.0, f32::INFINITY)
                    .is_some_and(|h| face_of_triangle[h.triangle as usize] == 1)
            })
            .count();
        let mc = rho * lit as f32 / pts.len() as f32;
        let got = discs[v].x - direct[v].x;
        se += (got - mc).powi(2);
        mean += mc;
        count += 1;
    }
    let rmse = (se / count as f32).sqrt();
    let mean = mean / count as f32;
    eprintln!("room, one bounce at {count} floor vertices: RMSE {rmse:.4} against Monte Carlo, mean {mean:.4}");
    assert!(count > 50);
    assert!(
        rmse < 0.1 * mean,
        "one bounce on the floor: RMSE {rmse} against Monte Carlo (mean {mean})"
    );
}
