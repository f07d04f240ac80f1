//! Hemispherical rasterization (Kautz et al.): single triangles against Lambert's closed form
//! (above and across the tangent plane), convergence with the mask size, open and enclosed
//! vertices, a sphere over a plane, the SH transfer vector on cases with known answers,
//! environment lighting, agreement with the reference on a real mesh, thread independence.

use aokit::eval::metrics::error_stats;
use aokit::mesh::shapes::{plane_grid, uv_sphere};
use aokit::mesh::Mesh;
use aokit::method::{no_progress, AoOutput, Params, Receivers};
use aokit::registry;
use aokit::scene::Scene;
use aokit::sh;
use glam::Vec3;

fn run(scene: &Scene, method: &str, params: &str) -> AoOutput {
    let m = registry::create(method, &Params::parse_list(params).unwrap()).unwrap();
    let mut m = m.prepare(scene).unwrap();
    m.evaluate(&Receivers::Vertices, &no_progress).unwrap()
}

fn at_point(scene: &Scene, params: &str, p: Vec3, n: Vec3) -> AoOutput {
    let m = registry::create("hemiraster", &Params::parse_list(params).unwrap()).unwrap();
    let mut m = m.prepare(scene).unwrap();
    m.evaluate(
        &Receivers::Points {
            positions: &[p],
            normals: &[n],
        },
        &no_progress,
    )
    .unwrap()
}

fn triangle_scene(t: [Vec3; 3]) -> Scene {
    let (mesh, stats) = Mesh::from_parts(t.to_vec(), vec![[0, 1, 2]], None, None).unwrap();
    Scene::from_mesh(mesh, stats)
}

/// Cosine-weighted occlusion of a polygon seen from the origin with normal +z: Lambert's
/// formula `1/(2π) Σ θ_i (γ_i · z)` over the polygon clipped at z = 0 (the clip is done here,
/// in the closed form — the method does not clip).
fn lambert_occlusion(poly: &[Vec3]) -> f32 {
    let mut clipped = Vec::new();
    for i in 0..poly.len() {
        let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
        if a.z >= 0.0 {
            clipped.push(a);
        }
        if (a.z >= 0.0) != (b.z >= 0.0) {
            let t = a.z / (a.z - b.z);
            clipped.push(a + (b - a) * t);
        }
    }
    let mut sum = 0.0f64;
    for i in 0..clipped.len() {
        let (a, b) = (
            clipped[i].as_dvec3().normalize(),
            clipped[(i + 1) % clipped.len()].as_dvec3().normalize(),
        );
        let theta = a.dot(b).clamp(-1.0, 1.0).acos();
        let g = a.cross(b);
        if g.length() > 0.0 {
            sum += theta * g.normalize().z;
        }
    }
    (sum.abs() / (2.0 * std::f64::consts::PI)) as f32
}

#[test]
fn single_triangles_match_lamberts_formula_and_converge_with_the_mask() {
    let triangles = [
        [
            Vec3::new(-1.0, -1.0, 1.0),
            Vec3::new(1.5, -0.5, 1.2),
            Vec3::new(0.2, 1.5, 0.8),
        ],
        // Across the tangent plane: the method must cover only the part above it.
        [
            Vec3::new(-3.0, 0.3, -1.0),
            Vec3::new(3.0, 0.5, -0.5),
            Vec3::new(0.0, 1.0, 2.0),
        ],
        // Large, close, and off to the side.
        [
            Vec3::new(0.5, -5.0, 0.2),
            Vec3::new(0.6, 5.0, 0.3),
            Vec3::new(6.0, 0.0, 4.0),
        ],
        // Small and far: a few pixels.
        [
            Vec3::new(2.0, 2.0, 3.0),
            Vec3::new(2.4, 2.0, 3.1),
            Vec3::new(2.1, 2.5, 3.0),
        ],
    ];
    let mut mean_error = Vec::new();
    for mask in [16, 32, 64] {
        let mut sum = 0.0;
        for t in triangles {
            let want = lambert_occlusion(&t);
            let got = 1.0
                - at_point(
                    &triangle_scene(t),
                    &format!("mask={mask}"),
                    Vec3::ZERO,
                    Vec3::Z,
                )
                .visibility[0];
            let tolerance = 2.0 / mask as f32; // about a ring of pixels along the outline
            assert!(
                (got - want).abs() < tolerance,
                "mask {mask}: occlusion {got} vs Lambert {want} for {t:?}"
            );
            sum += (got - want).abs();
        }
        mean_error.push(sum / triangles.len() as f32);
    }
    assert!(
        mean_error[2] < mean_error[0],
        "error must fall with the mask size: {mean_error:?}"
    );
    assert!(mean_error[2] < 0.01, "{mean_error:?}");
}

#[test]
fn open_plane_is_open_and_a_closed_room_is_dark() {
    let plane = Scene::from_meshes(vec![plane_grid(Vec3::ZERO, 1.0, 8)]);
    assert!(run(&plane, "hemiraster", "")
        .visibility
        .iter()
        .all(|&x| x == 1.0));
    // Every interior floor vertex of a closed room: shared edges leave no cracks. (Vertices on
    // the walls' lines are not enclosed: the walls' planes pass through them.)
    let inside = Scene::from_meshes(aokit::mesh::shapes::room(Vec3::new(2.0, 1.0, 2.0), 10));
    for params in ["near_radius=inf", "", "near_radius=0.02"] {
        let v = run(&inside, "hemiraster", params).visibility;
        let worst = (1..10)
            .flat_map(|j| (1..10).map(move |i| j * 11 + i))
            .map(|k| v[k])
            .fold(0.0, f32::max);
        assert!(
            worst < 0.01,
            "{params}: a floor vertex sees {worst} of the sky"
        );
    }
}

/// A plane under a sphere of radius r at height h, and the closed-form visibility at the
/// plane's centre, V = 1 − r²/h².
fn sphere_over_a_plane() -> (Scene, f32) {
    let (r, h) = (0.5f32, 1.5f32);
    let scene = Scene::from_meshes(vec![
        plane_grid(Vec3::ZERO, 6.0, 24),
        uv_sphere(Vec3::new(0.0, h, 0.0), r, 48, 96),
    ]);
    (scene, 1.0 - (r * r) / (h * h))
}

/// The centre of a plane under a sphere: the closed form, with the full mesh everywhere and
/// with the far field (the sphere then lies in the simplified part).
#[test]
fn sphere_over_a_plane_matches_the_closed_form() {
    let (scene, want) = sphere_over_a_plane();
    for (params, tolerance) in [
        ("mask=64,near_radius=inf", 0.005),
        ("near_radius=inf", 0.01),
        ("", 0.02),
    ] {
        let got = run(&scene, "hemiraster", params).visibility[12 * 25 + 12];
        assert!(
            (got - want).abs() < tolerance,
            "{params}: {got} vs closed form {want}"
        );
    }
}

/// A point receiver's normal may come in at any length (interpolated normals are shorter than
/// one): under a sphere over a plane, normals of length 0.3 and 7 give the unit normal's answer
/// (the closed form's, as above); a point or normal that is not finite is refused.
#[test]
fn point_normals_of_any_length_read_as_unit_ones() {
    let (scene, want) = sphere_over_a_plane();
    let p = Vec3::new(0.0, 0.0, 0.0);
    let unit = at_point(&scene, "", p, Vec3::Y).visibility[0];
    assert!((unit - want).abs() < 0.02, "{unit} vs closed form {want}");
    for length in [0.3, 7.0] {
        let got = at_point(&scene, "", p, Vec3::Y * length).visibility[0];
        assert_eq!(got, unit, "normal of length {length}");
    }
    let m = registry::create("hemiraster", &Params::parse_list("").unwrap()).unwrap();
    let mut m = m.prepare(&scene).unwrap();
    for (q, n) in [
        (Vec3::NAN, Vec3::Y),
        (p, Vec3::new(0.0, f32::INFINITY, 0.0)),
    ] {
        let points = Receivers::Points {
            positions: &[q],
            normals: &[n],
        };
        assert!(
            m.evaluate(&points, &no_progress).is_err(),
            "{q} {n} accepted"
        );
    }
}

/// The transfer vector of eq. 12 against closed forms: an open receiver has the clamped
/// cosine's coefficients; behind a wall blocking the half-space x < 0, T₀ halves and the band-1
/// x coefficient is `y₁·(2/3)/π` (∫ of z·x over the quarter sphere x, z > 0 is 2/3).
#[test]
fn sh_transfer_has_the_known_answers() {
    let floor = triangle_scene([
        Vec3::new(-1.0, -1.0, -1.0),
        Vec3::new(1.0, -1.0, -1.0),
        Vec3::new(0.0, 1.0, -1.0),
    ]);
    for mode in ["full", "grey"] {
        let out = at_point(&floor, &format!("sh={mode}"), Vec3::ZERO, Vec3::Z);
        let t = out.sh_transfer.unwrap()[0];
        let want = sh::unoccluded_transfer(Vec3::Z);
        for k in 0..sh::COEFFICIENTS {
            assert!(
                (t[k] - want[k]).abs() < 0.005,
                "{mode}: T{k} {} vs {}",
                t[k],
                want[k]
            );
        }
    }
    let big = 100.0;
    let (wall, stats) = Mesh::from_parts(
        vec![
            Vec3::new(-1e-3, -big, -1.0),
            Vec3::new(-1e-3, big, -1.0),
            Vec3::new(-1e-3, big, big),
            Vec3::new(-1e-3, -big, big),
        ],
        vec![[0, 1, 2], [0, 2, 3]],
        None,
        None,
    )
    .unwrap();
    let wall = Scene::from_mesh(wall, stats);
    let out = at_point(&wall, "sh=full", Vec3::ZERO, Vec3::Z);
    assert!(
        (out.visibility[0] - 0.5).abs() < 0.005,
        "{}",
        out.visibility[0]
    );
    let t = out.sh_transfer.unwrap()[0];
    let c0 = 0.282_094_8f32;
    let c1 = 0.488_602_5f32;
    assert!((t[0] - 0.5 * c0).abs() < 0.002, "T0 {}", t[0]);
    let want_x = c1 * (2.0 / 3.0) / std::f32::consts::PI;
    assert!((t[3] - want_x).abs() < 0.003, "T3 {} vs {want_x}", t[3]);
    // The bent normal leans away from the wall: (2/3)/(π/2)... its x is positive, y zero.
    let bent = out.bent_normals.unwrap()[0];
    assert!(bent.x > 0.3 && bent.y.abs() < 0.01, "{bent}");
}

/// Lit by a white sky over a black ground (an equirectangular PNG): an open upward floor
/// gives radiance 1; under a sphere the radiance drops by the occluded part.
#[test]
fn environment_lighting_through_sh() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("sky.png");
    let (w, h) = (64u32, 32u32);
    let img = image::RgbImage::from_fn(w, h, |_, y| {
        if y < h / 2 {
            image::Rgb([255, 255, 255])
        } else {
            image::Rgb([0, 0, 0])
        }
    });
    img.save(&path).unwrap();
    let plane = Scene::from_meshes(vec![plane_grid(Vec3::ZERO, 1.0, 4)]);
    let params = format!("environment={}", path.display());
    let out = run(&plane, "hemiraster", &params);
    let radiance = out.radiance.unwrap();
    assert!(
        radiance
            .iter()
            .all(|c| (c.x - 1.0).abs() < 0.02 && (c.x - c.z).abs() < 1e-5),
        "{:?}",
        radiance[0]
    );
    // A missing map is a one-line error naming the file.
    let e = registry::create(
        "hemiraster",
        &Params::new().with("environment", "/nonexistent/sky.hdr"),
    )
    .err()
    .unwrap();
    assert!(e.to_string().contains("/nonexistent/sky.hdr"), "{e}");
}

#[test]
fn agrees_with_the_reference_on_spot_and_is_deterministic() {
    let scene = aokit::mesh::io::load(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/spot.obj"),
    )
    .unwrap();
    let hr = |threads: usize, params: &'static str| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| run(&scene, "hemiraster", params).visibility)
    };
    let (a, b) = (hr(1, ""), hr(2, ""));
    assert!(
        a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()),
        "results depend on the thread count"
    );
    let reference = run(&scene, "reference", "samples=1024,seed=3").visibility;
    let rmse = error_stats(&a, &reference, None).rmse;
    assert!(rmse < 0.02, "RMSE {rmse} against the reference");
    let full = error_stats(&hr(2, "near_radius=inf"), &reference, None).rmse;
    assert!(full < 0.02, "full mesh: RMSE {full}");
    let coarse = error_stats(&hr(2, "mask=16"), &reference, None).rmse;
    assert!(
        coarse > rmse,
        "16² masks should be worse than 32²: {coarse} vs {rmse}"
    );
}

/// The method's answer does not depend on the scene's scale: the bunny at a millionth of its
/// size used to read 0.999 (its tangent-space products underflowed, every triangle was taken for
/// one through the receiver) instead of 0.906.
#[test]
fn the_bunny_at_a_millionth_of_its_size_is_the_bunny() {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/stanford-bunny.obj");
    let bunny = aokit::mesh::io::load(&path).unwrap().world_mesh();
    let small: Vec<Vec3> = bunny.positions.iter().map(|&p| p * 1e-6).collect();
    let (small, _) = Mesh::from_parts(small, bunny.triangles.clone(), None, None).unwrap();
    let a = run(
        &Scene::from_mesh(bunny, Default::default()),
        "hemiraster",
        "",
    )
    .visibility;
    let b = run(
        &Scene::from_mesh(small, Default::default()),
        "hemiraster",
        "",
    )
    .visibility;
    let mean = |v: &[f32]| v.iter().map(|&x| x as f64).sum::<f64>() / v.len() as f64;
    assert!(
        (mean(&a) - mean(&b)).abs() < 1e-3,
        "{} vs {}",
        mean(&a),
        mean(&b)
    );
    let e = error_stats(&b, &a, None);
    assert!(e.rmse < 0.005, "RMSE {} between scales", e.rmse);
}

/// Far from the origin the far field's subdivision used to loop forever (a 1 × 1 square at
/// x = 1e5 ran for over 15 minutes): it must finish, and the open square see the whole sky.
#[test]
fn a_small_square_far_from_the_origin_finishes() {
    let x = 1e5;
    let positions = vec![
        Vec3::new(x, 0.0, 0.0),
        Vec3::new(x + 1.0, 0.0, 0.0),
        Vec3::new(x + 1.0, 0.0, 1.0),
        Vec3::new(x, 0.0, 1.0),
    ];
    let (m, _) = Mesh::from_parts(positions, vec![[0, 2, 1], [0, 3, 2]], None, None).unwrap();
    let v = run(&Scene::from_mesh(m, Default::default()), "hemiraster", "").visibility;
    assert!(v.iter().all(|&x| x == 1.0), "{v:?}");
}

/// Where parts touch, a receiver lies on another part's surface, and AO there is its limit from
/// the open side (`Bvh::contact_clearance`). Within a reach shorter than the parts, a ground
/// vertex at the foot of a card or of a closed box's wall, and the wall's and the card's
/// vertices on the ground, see half their hemisphere blocked: 0.5, in the reference and in
/// hemiraster, whether the contact is exact or holds only to within rounding (the scene turned
/// and moved, as a glTF node's transform does). Before the convention, the reference read 1 at
/// the card's foot where the contact was exact and 0.5 where it was not, and hemiraster 1 in
/// both.
#[test]
fn touching_parts_read_their_limit_from_the_open_side() {
    use aokit::mesh::shapes::{box_mesh, quad_grid};
    let parts = || {
        vec![
            plane_grid(Vec3::ZERO, 2.0, 8),
            // A one-sided card in the plane x = 0.5 (a grid line of the ground), facing −x.
            quad_grid(
                Vec3::new(0.5, 0.0, -1.5),
                Vec3::new(0.0, 0.0, 3.0),
                Vec3::new(0.0, 1.5, 0.0),
                6,
            ),
            box_mesh(Vec3::new(-1.5, 0.0, -1.0), Vec3::new(-0.5, 1.0, 1.0), false),
        ]
    };
    // (position, normal) of the contact vertices, before any transform.
    let contacts = [
        (Vec3::new(0.5, 0.0, 0.0), Vec3::Y),
        (Vec3::new(0.5, 0.0, 0.0), -Vec3::X),
        (Vec3::new(-0.5, 0.0, 0.0), Vec3::Y),
        (Vec3::new(-0.5, 0.0, 1.0), Vec3::X),
    ];
    let turn = glam::Quat::from_euler(glam::EulerRot::XYZ, 0.7, 0.4, -0.3);
    let shift = Vec3::new(10.0, 5.0, -3.0);
    for turned in [false, true] {
        let place = |p: Vec3| if turned { turn * (3.7 * p) + shift } else { p };
        let meshes: Vec<Mesh> = parts()
            .into_iter()
            .map(|m| {
                let positions = m.positions.iter().map(|&p| place(p)).collect();
                Mesh::from_parts(positions, m.triangles.clone(), None, None)
                    .unwrap()
                    .0
            })
            .collect();
        let scene = Scene::from_meshes(meshes);
        let reach = if turned { 0.25 * 3.7 } else { 0.25 };
        let params = format!("max_distance={reach}");
        let reference = run(&scene, "reference", &format!("{params},samples=4096"));
        let hemiraster = run(&scene, "hemiraster", &params);
        let world = scene.world();
        for (p, n) in contacts {
            let (p, n) = (place(p), if turned { turn * n } else { n });
            let i = (0..world.positions.len())
                .find(|&i| {
                    world.positions[i].distance(p) < 1e-4 * (1.0 + p.length())
                        && world.normals[i].dot(n) > 0.999
                })
                .unwrap_or_else(|| panic!("no vertex at {p} facing {n}"));
            for (name, v) in [
                ("reference", reference.visibility[i]),
                ("hemiraster", hemiraster.visibility[i]),
            ] {
                assert!(
                    (v - 0.5).abs() < 0.03,
                    "turned {turned}: {name} reads {v} at the contact vertex {p} facing {n}"
                );
            }
        }
    }
}
