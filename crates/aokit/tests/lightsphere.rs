//! The light sphere (Sattler et al.): open and enclosed vertices, a sphere over a plane against
//! its closed form, agreement with the reference on a real mesh, determinism across threads.

use aokit::eval::metrics::error_stats;
use aokit::mesh::shapes::{plane_grid, uv_sphere};
use aokit::method::{no_progress, Params, Receivers};
use aokit::registry;
use aokit::scene::Scene;
use glam::Vec3;

fn run(scene: &Scene, method: &str, params: &str) -> Vec<f32> {
    let mut m = registry::create(method, &Params::parse_list(params).unwrap()).unwrap();
    m.prepare(scene).unwrap();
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
