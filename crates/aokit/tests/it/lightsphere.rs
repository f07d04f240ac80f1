//! The light sphere (Sattler et al.): open and enclosed vertices, a sphere over a plane against
//! its closed form, agreement with the reference on a real mesh, determinism across threads,
//! progressive refinement, environment lighting.

use aokit::eval::metrics::error_stats;
use aokit::mesh::shapes::{plane_grid, uv_sphere};
use aokit::method::{no_progress, Params, Receivers};
use aokit::registry;
use aokit::scene::Scene;
use glam::Vec3;

fn run(scene: &Scene, method: &str, params: &str) -> Vec<f32> {
    let m = registry::create(method, &Params::parse_list(params).unwrap()).unwrap();
    let mut m = m.prepare(scene).unwrap();
    m.evaluate(&Receivers::Vertices, &no_progress)
        .unwrap()
        .visibility
}

#[test]
fn open_plane_is_open_and_a_closed_room_is_dark() {
    let plane = Scene::from_meshes(vec![plane_grid(Vec3::ZERO, 1.0, 8)]);
    let v = run(&plane, "lightsphere", "");
    assert!(
        v.iter().all(|&x| x > 0.98),
        "open plane: min {}",
        v.iter().cloned().fold(1.0, f32::min)
    );
    // A closed room: every interior floor vertex sees only walls. (Corners are avoided: a
    // room's corner lies on its silhouette for many directions, where a depth map has no
    // surface to test against.)
    let walls = aokit::mesh::shapes::room(Vec3::new(2.0, 1.0, 2.0), 10);
    let inside = Scene::from_meshes(walls);
    let v = run(&inside, "lightsphere", "");
    let floor = &v[..11 * 11];
    let interior: Vec<f32> = (1..10)
        .flat_map(|j| (1..10).map(move |i| (i, j)))
        .map(|(i, j)| floor[j * 11 + i])
        .collect();
    assert!(
        interior.iter().all(|&x| x < 0.02),
        "inside a room: {interior:?}"
    );
}

/// The centre of a plane under a sphere of radius r at height h: V = 1 − r²/h².
#[test]
fn sphere_over_a_plane_matches_the_closed_form() {
    let (r, h) = (0.5f32, 1.5f32);
    let scene = Scene::from_meshes(vec![
        plane_grid(Vec3::ZERO, 6.0, 24),
        uv_sphere(Vec3::new(0.0, h, 0.0), r, 48, 96),
    ]);
    let v = run(&scene, "lightsphere", "level=4,resolution=1024");
    // The plane's centre vertex: grid 25 × 25, index 12·25 + 12.
    let got = v[12 * 25 + 12];
    let want = 1.0 - (r * r) / (h * h);
    assert!((got - want).abs() < 0.01, "{got} vs closed form {want}");
}

#[test]
fn agrees_with_the_reference_on_spot_and_is_deterministic() {
    let scene = aokit::mesh::io::load(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/spot.obj"),
    )
    .unwrap();
    let ls = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| run(&scene, "lightsphere", ""))
    };
    let (a, b) = (ls(1), ls(2));
    assert!(
        a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()),
        "results depend on the thread count"
    );
    let reference = run(&scene, "reference", "samples=1024,seed=3");
    let rmse = error_stats(&a, &reference, None).rmse;
    assert!(rmse < 0.02, "RMSE {rmse} against the reference");
    let coarse = run(&scene, "lightsphere", "level=1");
    let rmse1 = error_stats(&coarse, &reference, None).rmse;
    assert!(
        rmse1 > rmse,
        "18 directions should be worse than 258: {rmse1} vs {rmse}"
    );
}

fn spot() -> Scene {
    aokit::mesh::io::load(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/spot.obj"),
    )
    .unwrap()
}

/// Refining 18 → 66 → 258 directions on a resting mesh renders 258 depth maps, not 342, and
/// ends bit-identical to a direct 258-direction evaluation; after a move it starts over.
#[test]
fn progressive_refinement_reuses_directions() {
    use aokit::methods::lightsphere::Progressive;
    let scene = spot();
    let mesh = scene.world_mesh();
    let mut p = Progressive::new(512, 1.5);
    let coarse = p.evaluate(&mesh, 1);
    assert_eq!(p.rendered, 18);
    p.evaluate(&mesh, 2);
    let fine = p.evaluate(&mesh, 3);
    assert_eq!(p.rendered, 258);
    assert_eq!(p.directions_done(), 258);
    let direct = run(&scene, "lightsphere", "level=3,resolution=512");
    assert!(fine
        .iter()
        .zip(&direct)
        .all(|(a, b)| a.to_bits() == b.to_bits()));
    assert_ne!(coarse, fine);
    // Asking for a coarser level again renders nothing.
    let again = p.evaluate(&mesh, 1);
    assert_eq!(p.rendered, 258);
    assert_eq!(again, coarse);
    p.moved();
    p.evaluate(&mesh, 1);
    assert_eq!(p.rendered, 258 + 18);
}

/// Lit by a white sky over a black ground: an open floor gets radiance 1, a vertex facing
/// down 0; a constant map gives its colour times the visibility (within the quadrature error
/// of the direction weights, which the clamped visibility hides at open vertices).
#[test]
fn environment_lighting() {
    let dir = tempfile::tempdir().unwrap();
    let sky = dir.path().join("sky.png");
    image::RgbImage::from_fn(128, 64, |_, y| {
        if y < 32 {
            image::Rgb([255, 255, 255])
        } else {
            image::Rgb([0, 0, 0])
        }
    })
    .save(&sky)
    .unwrap();
    let flat = dir.path().join("flat.png");
    image::RgbImage::from_pixel(16, 8, image::Rgb([255, 128, 0]))
        .save(&flat)
        .unwrap();
    let lit = |scene: &Scene, map: &std::path::Path| {
        let m = registry::create(
            "lightsphere",
            &Params::new().with("environment", map.display()),
        )
        .unwrap();
        let mut m = m.prepare(scene).unwrap();
        m.evaluate(&Receivers::Vertices, &no_progress).unwrap()
    };
    let plane = Scene::from_meshes(vec![plane_grid(Vec3::ZERO, 1.0, 4)]);
    let up = lit(&plane, &sky).radiance.unwrap();
    assert!(up.iter().all(|c| (c.x - 1.0).abs() < 0.02), "{:?}", up[0]);
    // The same plane turned upside down faces the black ground.
    let mut down = plane_grid(Vec3::ZERO, 1.0, 4);
    for t in &mut down.triangles {
        t.swap(1, 2);
    }
    down.normals.iter_mut().for_each(|n| *n = -*n);
    let down = lit(&Scene::from_meshes(vec![down]), &sky).radiance.unwrap();
    assert!(down.iter().all(|c| c.x < 0.02), "{:?}", down[0]);
    let scene = spot();
    let out = lit(&scene, &flat);
    let orange = Vec3::new(1.0, 0.2158605, 0.0); // sRGB (255, 128, 0) in linear
    for (c, v) in out.radiance.unwrap().iter().zip(&out.visibility) {
        assert!((*c - orange * *v).abs().max_element() < 0.01, "{c} vs {v}");
    }
}
