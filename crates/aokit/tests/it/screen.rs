//! Image-space methods (GTAO; Shanmugam & Arikan): a flat plane is open, a floor beside a wall
//! has the closed-form visibility, ground pixels around a sphere resting on a plane follow the
//! cap closed form (with and without depth peeling), results do not depend on the thread count.

use aokit::cap::sphere_occlusion;
use aokit::mesh::shapes::{plane_grid, quad_grid, uv_sphere};
use aokit::method::{no_progress, AoOutput, Params, Receivers};
use aokit::raster::gbuffer::View;
use aokit::raster::Camera;
use aokit::registry;
use aokit::scene::Scene;
use glam::{Vec2, Vec3};

fn pixels(scene: &Scene, method: &str, params: &str, camera: &Camera, w: u32, h: u32) -> AoOutput {
    let m = registry::create(method, &Params::parse_list(params).unwrap()).unwrap();
    let mut m = m.prepare(scene).unwrap();
    m.evaluate(
        &Receivers::Pixels {
            camera,
            width: w,
            height: h,
        },
        &no_progress,
    )
    .unwrap()
}

/// The pixel whose centre sees world point `p` (nearest pixel centre).
fn pixel_of(camera: &Camera, w: u32, h: u32, p: Vec3) -> usize {
    let view = View::new(camera, w, h);
    let q: Vec2 = view.to_pixel(view.to_view(p));
    q.y.floor() as usize * w as usize + q.x.floor() as usize
}

const SCREEN_METHODS: [&str; 2] = ["gtao", "screen"];

#[test]
fn a_flat_plane_is_open() {
    let scene = Scene::from_meshes(vec![plane_grid(Vec3::ZERO, 2.0, 8)]);
    let camera = Camera {
        eye: Vec3::new(0.0, 1.5, 2.0),
        target: Vec3::ZERO,
        up: Vec3::Y,
        fov_y_deg: 50.0,
    };
    for method in SCREEN_METHODS {
        let out = pixels(&scene, method, "max_distance=0.5", &camera, 64, 48);
        let covered = out.covered.as_ref().unwrap();
        assert!(covered.iter().filter(|&&c| c).count() > 1000);
        let worst = out
            .visibility
            .iter()
            .zip(covered)
            .filter(|(_, &c)| c)
            .map(|(&v, _)| v)
            .fold(1.0, f32::min);
        assert!(worst > 0.99, "{method}: a flat plane pixel at {worst}");
    }
}

/// A floor point at distance d from a tall wall, occluders counted within R: the blocked
/// directions are those with ω_x < −d/R, whose cosine-weighted measure is the disc segment
/// beyond a = d/R over π (Nusselt): V = 1 − (acos a − a·√(1 − a²))/π.
#[test]
fn floor_beside_a_wall_matches_the_closed_form() {
    let wall = quad_grid(
        Vec3::new(0.0, 0.0, 3.0),
        Vec3::new(0.0, 0.0, -6.0),
        Vec3::new(0.0, 4.0, 0.0),
        16,
    );
    let floor = quad_grid(
        Vec3::new(0.0, 0.0, -3.0),
        Vec3::new(0.0, 0.0, 6.0),
        Vec3::new(4.0, 0.0, 0.0),
        32,
    );
    let scene = Scene::from_meshes(vec![floor, wall]);
    let camera = Camera {
        eye: Vec3::new(2.5, 2.0, 0.4),
        target: Vec3::new(0.2, 0.2, 0.0),
        up: Vec3::Y,
        fov_y_deg: 60.0,
    };
    let (w, h) = (160, 120);
    let r = 1.0f32;
    let reference = pixels(
        &scene,
        "reference",
        &format!("samples=4096,max_distance={r}"),
        &camera,
        w,
        h,
    );
    let gtao = pixels(
        &scene,
        "gtao",
        &format!("max_distance={r},slices=16,steps=32,falloff=0.02,denoise=0"),
        &camera,
        w,
        h,
    );
    for d in [0.15f32, 0.3, 0.5] {
        let i = pixel_of(&camera, w, h, Vec3::new(d, 0.0, 0.0));
        let a = (d / r) as f64;
        let want = (1.0 - (a.acos() - a * (1.0 - a * a).sqrt()) / std::f64::consts::PI) as f32;
        let rv = reference.visibility[i];
        let se = reference.std_error.as_ref().unwrap()[i];
        assert!(
            (rv - want).abs() < 4.0 * se + 0.01,
            "reference at d={d}: {rv} vs {want}"
        );
        let g = gtao.visibility[i];
        assert!(
            (g - want).abs() < 0.03,
            "gtao at d={d}: {g} vs closed form {want}"
        );
    }
}

/// Ground pixels around a sphere resting on a plane: the cap closed form of ERRATA.md, and the
/// reference, against each method at its high preset.
#[test]
fn ground_around_a_resting_sphere() {
    let r = 0.5f32;
    let scene = Scene::from_meshes(vec![
        plane_grid(Vec3::ZERO, 4.0, 32),
        uv_sphere(Vec3::new(0.0, r, 0.0), r, 32, 64),
    ]);
    let camera = Camera {
        eye: Vec3::new(0.0, 2.2, 2.6),
        target: Vec3::new(0.0, 0.2, 0.0),
        up: Vec3::Y,
        fov_y_deg: 50.0,
    };
    let (w, h) = (160, 120);
    // Occluders within 4 m: the whole sphere counts from every ground point tested.
    let params = "max_distance=4";
    // The high-frequency part alone sees only the sphere's visible half, yet from these ground
    // points the pixel spheres of that half already cover nearly the whole sphere's cap (the
    // exhaustive gather errs by 0.04). The underside, from the proxy spheres or a second peeled
    // layer, then occludes directions the front already blocks, and the multiplicative
    // combination counts them twice: the ground comes out darker (measured −0.06 to −0.16 at
    // these points). On the shipped scenes the two help (BENCHMARKS.md); here they are bounded.
    // 256 samples keep the sampled gather's noise at these single pixels below 0.03.
    let mut signed = Vec::new();
    for (method, preset, tolerance) in [
        ("gtao", "slices=8,steps=16,denoise=0,falloff=0.05", 0.06f32),
        ("screen", "samples=0,spheres=0,denoise=0,layers=1", 0.06),
        ("screen", "samples=256,spheres=0,denoise=0,layers=1", 0.06),
        ("screen", "samples=256,denoise=0,layers=1", 0.2),
        ("screen", "samples=256,spheres=0,denoise=0,layers=2", 0.12),
        ("screen", "samples=256,denoise=0,layers=2", 0.12),
    ] {
        let out = pixels(&scene, method, &format!("{params},{preset}"), &camera, w, h);
        let (mut worst, mut sum) = (0.0f32, 0.0f32);
        for (x, z) in [
            (0.7f32, 0.2f32),
            (-0.6, 0.5),
            (0.9, 0.6),
            (0.0, 0.8),
            (1.2, 0.1),
        ] {
            let p = Vec3::new(x, 0.0, z);
            let c = Vec3::new(0.0, r, 0.0) - p;
            let d = c.length();
            let want = 1.0 - sphere_occlusion(r as f64, d as f64, (c.y / d) as f64) as f32;
            let got = out.visibility[pixel_of(&camera, w, h, p)];
            worst = worst.max((got - want).abs());
            sum += got - want;
        }
        assert!(
            worst < tolerance,
            "{method} {preset}: worst ground error {worst}"
        );
        signed.push(sum / 5.0);
    }
    // The double counting described above: darker than the high-frequency part alone.
    for k in 3..6 {
        assert!(
            signed[k] < signed[2] - 0.02,
            "mean signed errors {signed:?}"
        );
    }
}

/// A sphere resting on a small plane, and a camera looking at both.
fn small_sphere_view() -> (Scene, Camera) {
    let scene = Scene::from_meshes(vec![
        plane_grid(Vec3::ZERO, 2.0, 8),
        uv_sphere(Vec3::new(0.0, 0.4, 0.0), 0.4, 16, 32),
    ]);
    let camera = Camera {
        eye: Vec3::new(0.5, 1.2, 2.0),
        target: Vec3::ZERO,
        up: Vec3::Y,
        fov_y_deg: 50.0,
    };
    (scene, camera)
}

#[test]
fn pixels_do_not_depend_on_the_thread_count() {
    let (scene, camera) = small_sphere_view();
    for method in SCREEN_METHODS {
        let run = |t: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(t)
                .build()
                .unwrap()
                .install(|| pixels(&scene, method, "", &camera, 80, 60).visibility)
        };
        let (a, b) = (run(1), run(2));
        assert!(
            a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()),
            "{method}"
        );
    }
}

/// Gathering every pixel within r_far and sampling it (near block exact, log-radius samples
/// beyond) estimate the same high-frequency sum, for both ways of combining pixel spheres.
#[test]
fn sampled_and_exhaustive_gathers_agree() {
    let (scene, camera) = small_sphere_view();
    for combine in ["sum", "multiply"] {
        let run = |samples: u32| {
            let params = format!(
                "max_distance=0.5,spheres=0,denoise=0,hf_combine={combine},samples={samples}"
            );
            pixels(&scene, "screen", &params, &camera, 80, 60)
        };
        let (all, sampled) = (run(0), run(2048));
        let covered = all.covered.as_ref().unwrap();
        let (mut diff, mut n, mut occluded) = (0.0, 0, 0);
        for ((a, b), _) in all
            .visibility
            .iter()
            .zip(&sampled.visibility)
            .zip(covered)
            .filter(|(_, &c)| c)
        {
            diff += (a - b).abs();
            n += 1;
            occluded += (*a < 0.9) as usize;
        }
        assert!(
            occluded > 50,
            "{combine}: the sphere must occlude the ground"
        );
        assert!(
            diff / (n as f32) < 0.01,
            "{combine}: mean difference {}",
            diff / n as f32
        );
    }
}

/// G-buffers handed over already rendered give the pixels the methods' own rendering gives, and
/// too few peeled layers are refused with the method's name.
#[test]
fn rendered_g_buffers_give_the_same_pixels() {
    let scene = Scene::from_meshes(vec![
        plane_grid(Vec3::ZERO, 4.0, 16),
        uv_sphere(Vec3::new(0.0, 0.5, 0.0), 0.5, 16, 32),
    ]);
    let camera = Camera {
        eye: Vec3::new(0.0, 2.2, 2.6),
        target: Vec3::new(0.0, 0.2, 0.0),
        up: Vec3::Y,
        fov_y_deg: 50.0,
    };
    let (w, h) = (90, 60);
    let mesh = scene.world_mesh();
    let layers = aokit::raster::GBuffer::render_layers(&mesh, &camera, w, h, 2);
    for (method, params) in [
        ("gtao", "max_distance=1"),
        ("screen", "max_distance=1,layers=2"),
        ("reference", "samples=16"),
    ] {
        let m = registry::create(method, &Params::parse_list(params).unwrap()).unwrap();
        let mut m = m.prepare(&scene).unwrap();
        let own = pixels(&scene, method, params, &camera, w, h);
        let given = m
            .evaluate(&Receivers::Rendered(&layers), &no_progress)
            .unwrap();
        assert_eq!(own.visibility, given.visibility, "{method}");
        assert_eq!(own.covered, given.covered, "{method}");
    }
    let m = registry::create("screen", &Params::parse_list("layers=2").unwrap()).unwrap();
    let mut m = m.prepare(&scene).unwrap();
    let err = m
        .evaluate(&Receivers::Rendered(&layers[..1]), &no_progress)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("screen") && err.contains("2 rendered layers"),
        "{err}"
    );
}
