//! The object-space methods (AO fields and proximity grids) on scenes of rigid objects: closed
//! forms at receivers under a sphere, eq. 6's bounds when occluders combine, motion, the
//! far-radius cut-off, and precomputed files.

use aokit::cap::cap_occlusion;
use aokit::mesh::shapes::{plane_grid, uv_sphere};
use aokit::method::{no_progress, AoMethod, Params, Receivers};
use aokit::registry;
use aokit::scene::{Instance, Scene};
use glam::{Affine3A, Quat, Vec3};

const METHODS: [&str; 2] = ["fields", "grid"];

fn instance(name: &str, mesh: aokit::mesh::Mesh, transform: Affine3A, occluder: bool) -> Instance {
    Instance {
        name: name.into(),
        mesh: mesh.into(),
        transform,
        occluder,
        receiver: true,
        precomputed: Vec::new(),
    }
}

/// A receiver-only ground of `n`×`n` cells and unit spheres (radius 0.5) placed by
/// `spheres`.
fn ground_and_spheres(spheres: &[Affine3A], ground: Affine3A) -> Scene {
    ground_of(2.0, 24, spheres, ground)
}

/// As [`ground_and_spheres`] with a ground of half-width `half` and `cells`² cells.
fn ground_of(half: f32, cells: u32, spheres: &[Affine3A], ground: Affine3A) -> Scene {
    let mut scene = Scene::default();
    scene.instances_mut().push(instance(
        "ground",
        plane_grid(Vec3::ZERO, half, cells),
        ground,
        false,
    ));
    for (k, &t) in spheres.iter().enumerate() {
        scene.instances_mut().push(instance(
            &format!("ball{k}"),
            uv_sphere(Vec3::ZERO, 0.5, 32, 64),
            t,
            true,
        ));
    }
    scene
}

fn run(method: &str, params: &Params, scene: &Scene) -> Vec<f32> {
    let m = registry::create(method, params).unwrap();
    let mut m = m.prepare(scene).unwrap();
    m.evaluate(&Receivers::Vertices, &no_progress)
        .unwrap()
        .visibility
}

fn ground_vertices(scene: &Scene) -> usize {
    scene.instances()[0].mesh.vertex_count()
}

/// The reference's visibility at every vertex, by the other objects only (what inter-object
/// methods are judged against).
fn others_reference(scene: &Scene, samples: u32) -> Vec<f32> {
    let params = Params::new()
        .with("samples", samples)
        .with("occluders", "others");
    run("reference", &params, scene)
}

/// RMSE of `v` against `reference` over the vertices of the scene's last object (the world
/// mesh lists them last).
fn last_object_rmse(scene: &Scene, v: &[f32], reference: &[f32]) -> f64 {
    let count = scene.instances().last().unwrap().mesh.vertex_count();
    let start = reference.len() - count;
    let sum: f64 = (start..reference.len())
        .map(|i| (v[i] as f64 - reference[i] as f64).powi(2))
        .sum();
    (sum / count as f64).sqrt()
}

/// Ground vertices under a sphere of radius r centred at height h: the sphere subtends
/// sin²α = r²/d² at angle β from the up normal, and the exact occlusion is the cap's.
#[test]
fn sphere_over_a_ground_matches_the_cap_closed_form() {
    let (r, h) = (0.5f64, 0.9f64);
    let scene = ground_and_spheres(
        &[Affine3A::from_translation(Vec3::Y * h as f32)],
        Affine3A::IDENTITY,
    );
    let ground = &scene.instances()[0].mesh;
    // Tolerances on the worst ground vertex within 1.2 of the axis: fields 0.025 (the
    // precomputation's Monte Carlo noise through the radial fits, and the sphere's cap size not
    // being exactly eq. 4's rational); grid 0.035 (the precomputation's noise, trilinear
    // voxels of half a radius, and the rescaling's bias of about ε·2 = 0.01 too bright).
    for (method, params, tol) in [
        ("fields", Params::new(), 0.025),
        ("grid", Params::new(), 0.035),
    ] {
        let v = run(method, &params, &scene);
        let (mut worst, mut count) = (0.0f64, 0);
        for (i, p) in ground.positions.iter().enumerate() {
            let horizontal = (p.x as f64).hypot(p.z as f64);
            if horizontal > 1.2 {
                continue;
            }
            let d = horizontal.hypot(h);
            let exact = 1.0 - cap_occlusion(h / d, r * r / (d * d));
            worst = worst.max((v[i] as f64 - exact).abs());
            count += 1;
        }
        assert!(count > 100);
        assert!(
            worst < tol,
            "{method} {:?}: worst error {worst:.4} against the closed form",
            params
        );
    }
}

/// Eq. 6: two occluders together occlude at least as much as either and at most the sum —
/// and here, side by side, close to what the reference says.
#[test]
fn two_occluders_stay_within_eq6_bounds() {
    let a = Affine3A::from_translation(Vec3::new(-0.45, 0.7, 0.0));
    let b = Affine3A::from_translation(Vec3::new(0.45, 0.7, 0.1));
    let both = ground_and_spheres(&[a, b], Affine3A::IDENTITY);
    let only_a = ground_and_spheres(&[a], Affine3A::IDENTITY);
    let only_b = ground_and_spheres(&[b], Affine3A::IDENTITY);
    let n = ground_vertices(&both);
    let reference = others_reference(&both, 1024);
    for method in METHODS {
        let ab = run(method, &Params::new(), &both);
        let (va, vb) = (
            run(method, &Params::new(), &only_a),
            run(method, &Params::new(), &only_b),
        );
        let mut strictly_between = 0;
        let mut se = 0.0f64;
        for i in 0..n {
            let (oa, ob, oab) = (1.0 - va[i], 1.0 - vb[i], 1.0 - ab[i]);
            assert!(
                oab >= oa.max(ob) - 1e-6 && oab <= oa + ob + 1e-6,
                "{method} vertex {i}: {oab} outside [{}, {}]",
                oa.max(ob),
                oa + ob
            );
            strictly_between += (oa > 0.01 && ob > 0.01) as usize;
            se += ((ab[i] - reference[i]) as f64).powi(2);
        }
        assert!(strictly_between > 50, "{method}: the shadows must overlap");
        let rmse = (se / n as f64).sqrt();
        assert!(
            rmse < 0.03,
            "{method}: RMSE {rmse:.4} against the reference"
        );
    }
}

/// Moving the occluder and receiver together changes nothing; moving the occluder alone moves
/// its shadow with it.
#[test]
fn moving_an_occluder_moves_its_shadow() {
    let ball = Affine3A::from_translation(Vec3::new(0.0, 0.8, 0.0));
    let motion = Affine3A::from_rotation_translation(
        Quat::from_rotation_y(0.7) * Quat::from_rotation_x(0.2),
        Vec3::new(3.0, -1.0, 2.0),
    );
    let here = ground_of(6.0, 48, &[ball], Affine3A::IDENTITY);
    let there = ground_of(6.0, 48, &[motion * ball], motion);
    let shifted = ground_of(
        6.0,
        48,
        &[Affine3A::from_translation(Vec3::new(0.5, 0.8, 0.0))],
        Affine3A::IDENTITY,
    );
    let ground = &here.instances()[0].mesh;
    // The shadow's centre: ground positions weighted by occlusion.
    let centre = |v: &[f32]| {
        let (mut sum, mut w) = (Vec3::ZERO, 0.0);
        for (p, &x) in ground.positions.iter().zip(v) {
            sum += *p * (1.0 - x);
            w += 1.0 - x;
        }
        sum / w
    };
    for method in METHODS {
        let a = run(method, &Params::new(), &here);
        let b = run(method, &Params::new(), &there);
        let worst = a
            .iter()
            .zip(&b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f32::max);
        assert!(
            worst < 2e-3,
            "{method}: same relative placement differs by {worst}"
        );
        assert!(a.iter().take(ground.vertex_count()).any(|&v| v < 0.7));
        let c = run(method, &Params::new(), &shifted);
        let (pa, pc) = (centre(&a), centre(&c));
        // The ground reaches past the shadow, so its centre moves with the ball.
        assert!(
            pa.length() < 0.01 && pc.distance(Vec3::new(0.5, 0.0, 0.0)) < 0.01,
            "{method}: {pa} → {pc}"
        );
    }
}

/// Beyond the far radius (fields) or the grid's extent (grid) an occluder counts for
/// nothing: visibility is exactly 1.
#[test]
fn far_receivers_are_untouched() {
    // The ground is 4 units wide; a ball 30 units up is beyond both methods' reach.
    let scene = ground_and_spheres(
        &[Affine3A::from_translation(Vec3::Y * 30.0)],
        Affine3A::IDENTITY,
    );
    let n = ground_vertices(&scene);
    for method in METHODS {
        let v = run(method, &Params::new(), &scene);
        assert!(v[..n].iter().all(|&x| x == 1.0), "{method}");
    }
    // The reach follows epsilon: R/(2√ε) from the ball (radius 0.5), 3.5 units by default,
    // about half a unit at ε = 0.2.
    let scene = ground_and_spheres(
        &[Affine3A::from_translation(Vec3::Y * 3.0)],
        Affine3A::IDENTITY,
    );
    for method in METHODS {
        let near = run(method, &Params::new(), &scene);
        assert!(
            near[..n].iter().any(|&x| x < 1.0),
            "{method}: default reach"
        );
        let short = run(method, &Params::new().with("epsilon", 0.2), &scene);
        assert!(
            short[..n].iter().all(|&x| x == 1.0),
            "{method}: epsilon 0.2"
        );
    }
}

/// A precomputed file stands in for the precomputation exactly, and a damaged or foreign one is
/// refused with the file's name.
#[test]
fn precomputed_files_round_trip_and_bad_ones_are_refused() {
    let dir = std::env::temp_dir().join(format!("aokit-objects-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let ball = Affine3A::from_translation(Vec3::new(0.2, 0.7, 0.0));
    for (method, bits) in [("fields", 16), ("fields", 8), ("grid", 8), ("grid", 16)] {
        let params = Params::new().with("bits", bits).with("resolution", 16);
        let scene = ground_and_spheres(&[ball], Affine3A::IDENTITY);
        let built = run(method, &params, &scene);
        let m: Box<dyn AoMethod> = registry::create(method, &params).unwrap();
        let file = m
            .occluder_file(&scene.instances()[1].mesh)
            .unwrap()
            .expect("object-space methods write files");
        let path = dir.join(format!("ball-{method}-{bits}.bin"));
        file.write(&path).unwrap();
        let size = std::fs::metadata(&path).unwrap().len() as usize;
        assert!(size > file.payload_bytes() && size < file.payload_bytes() + 1024);
        let mut with_file = scene.clone();
        with_file.instances_mut()[1].precomputed = vec![path.clone()];
        let loaded = run(method, &params, &with_file);
        assert_eq!(
            built, loaded,
            "{method} {bits} bits: loaded data must equal built data"
        );

        // Truncated: refused, naming the file.
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
        let m = registry::create(method, &params).unwrap();
        let e = m.prepare(&with_file).err().unwrap().to_string();
        assert!(
            e.contains(path.to_str().unwrap()) && e.contains("truncated"),
            "{e}"
        );
        // Precomputed for another mesh: refused too.
        file.write(&path).unwrap();
        let mut other = with_file.clone();
        other.instances_mut()[1].mesh = uv_sphere(Vec3::ZERO, 0.5, 16, 32).into();
        let e = m.prepare(&other).err().unwrap().to_string();
        assert!(e.contains("another mesh"), "{e}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The same grid or field reused across frames of a rigid animation gives what building it
/// afresh gives.
#[test]
fn data_kept_across_frames_equals_fresh_data() {
    for method in METHODS {
        let params = Params::new().with("resolution", 16);
        let m = registry::create(method, &params).unwrap();
        let frame = |x: f32| {
            ground_and_spheres(
                &[Affine3A::from_translation(Vec3::new(x, 0.8, 0.0))],
                Affine3A::IDENTITY,
            )
        };
        let mut m = m.prepare(&frame(0.0)).unwrap();
        m.next_frame(&frame(0.6)).unwrap();
        let kept = m
            .evaluate(&Receivers::Vertices, &no_progress)
            .unwrap()
            .visibility;
        assert_eq!(kept, run(method, &params, &frame(0.6)), "{method}");
    }
}

/// A ball beside a crate, both on an occluding ground: with the ground and the crate in closed
/// form (the default `closed_form=convex`) the ball's inter-object AO is exact but for the
/// union's quadrature, for fields and grids alike; through a field or grid for the crate
/// (`closed_form=planes`) a cap or cone rounds the crate's edges off.
#[test]
fn a_crate_in_closed_form_matches_the_reference() {
    let mut scene = Scene::default();
    let crate_mesh =
        aokit::mesh::shapes::box_mesh(Vec3::new(-0.4, 0.0, -0.4), Vec3::new(0.4, 0.8, 0.4), false);
    for (name, mesh, at) in [
        ("ground", plane_grid(Vec3::ZERO, 2.0, 1), Vec3::ZERO),
        ("crate", crate_mesh, Vec3::ZERO),
        (
            "ball",
            uv_sphere(Vec3::ZERO, 0.3, 16, 32),
            Vec3::new(0.72, 0.3, 0.1),
        ),
    ] {
        let t = Affine3A::from_rotation_translation(Quat::from_rotation_y(0.3), at);
        scene.instances_mut().push(instance(name, mesh, t, true));
    }
    let reference = others_reference(&scene, 4096);
    let rmse = |v: &[f32]| last_object_rmse(&scene, v, &reference);
    for method in METHODS {
        let exact = rmse(&run(method, &Params::new(), &scene));
        let planes = rmse(&run(
            method,
            &Params::new().with("closed_form", "planes"),
            &scene,
        ));
        // Measured: 0.0028 for both; through their data, fields 0.030 and grid 0.050.
        eprintln!("{method}: crate in closed form {exact:.5}, through its data {planes:.5}");
        assert!(
            exact < 0.006,
            "{method}: RMSE {exact} with the crate in closed form"
        );
        assert!(
            planes > 2.0 * exact,
            "{method}: RMSE {planes} through its own data"
        );
    }
}

/// More exact occluders than the union traces (`occluder::MAX_PLANES`): a ball beside a crate
/// on a ground, with a dozen small boxes about them. The union keeps those that occlude each
/// receiver most, whatever the file's order: the crate listed after the boxes reads as listed
/// first, and both against the reference as with no boxes to spare.
#[test]
fn the_union_keeps_the_occluders_that_occlude_most() {
    let small = |k: usize| {
        let a = k as f32 * 0.52;
        let c = Vec3::new(0.3 + 1.1 * a.cos(), 0.0, 0.1 + 1.1 * a.sin());
        aokit::mesh::shapes::box_mesh(c - Vec3::new(0.05, 0.0, 0.05), c + Vec3::splat(0.1), false)
    };
    let crate_mesh = || {
        aokit::mesh::shapes::box_mesh(Vec3::new(-0.4, 0.0, -0.4), Vec3::new(0.4, 0.8, 0.4), false)
    };
    let scene_of = |crate_first: bool| {
        let mut scene = Scene::default();
        let mut push = |name: &str, mesh| {
            scene
                .instances_mut()
                .push(instance(name, mesh, Affine3A::IDENTITY, true))
        };
        push("ground", plane_grid(Vec3::ZERO, 2.0, 1));
        if crate_first {
            push("crate", crate_mesh());
        }
        for k in 0..12 {
            push(&format!("box{k}"), small(k));
        }
        if !crate_first {
            push("crate", crate_mesh());
        }
        let ball = uv_sphere(Vec3::new(0.72, 0.3, 0.1), 0.3, 16, 32);
        push("ball", ball);
        scene
    };
    let (first, last) = (scene_of(true), scene_of(false));
    let reference = others_reference(&first, 4096);
    let ball = first.instances().last().unwrap().mesh.vertex_count();
    let start = reference.len() - ball;
    for method in METHODS {
        let (a, b) = (
            run(method, &Params::new(), &first),
            run(method, &Params::new(), &last),
        );
        let differ = (start..a.len())
            .map(|i| (a[i] - b[i]).abs())
            .fold(0.0f32, f32::max);
        let rmse = last_object_rmse(&first, &a, &reference);
        eprintln!("{method}: orders differ by {differ}, RMSE {rmse:.5}");
        assert!(
            differ < 1e-4,
            "{method}: the file's order changes the ball by {differ}"
        );
        assert!(rmse < 0.006, "{method}: RMSE {rmse}");
    }
}

/// A crate taken in closed form needs no precomputed file, but one named for it is still read:
/// a truncated file is refused, naming it, and a sound one changes nothing.
#[test]
fn precomputed_files_of_closed_form_occluders_are_still_checked() {
    let dir = std::env::temp_dir().join(format!("aokit-objects-exact-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let crate_mesh =
        aokit::mesh::shapes::box_mesh(Vec3::new(-0.4, 0.0, -0.4), Vec3::new(0.4, 0.8, 0.4), false);
    let mut scene = Scene::default();
    scene.instances_mut().push(instance(
        "crate",
        crate_mesh.clone(),
        Affine3A::IDENTITY,
        true,
    ));
    scene.instances_mut().push(instance(
        "ball",
        uv_sphere(Vec3::new(0.72, 0.3, 0.1), 0.3, 16, 32),
        Affine3A::IDENTITY,
        true,
    ));
    let params = Params::new().with("resolution", 8);
    let without = run("fields", &params, &scene);
    let m = registry::create("fields", &params).unwrap();
    let file = m.occluder_file(&crate_mesh).unwrap().unwrap();
    let path = dir.join("crate-fields.bin");
    file.write(&path).unwrap();
    scene.instances_mut()[0].precomputed = vec![path.clone()];
    assert_eq!(run("fields", &params, &scene), without);
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
    let e = m.prepare(&scene).err().unwrap().to_string();
    assert!(
        e.contains(path.to_str().unwrap()) && e.contains("truncated"),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
