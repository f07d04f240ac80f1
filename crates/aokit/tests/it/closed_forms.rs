//! The reference against scenes with closed-form visibility: each estimate must lie within four
//! of its own standard errors of the exact value.

use aokit::cap::{cap_occlusion, sphere_occlusion};
use aokit::mesh::shapes::{box_mesh, plane_grid, uv_sphere, well};
use aokit::mesh::Mesh;
use aokit::method::{no_progress, Params, Receivers};
use aokit::registry;
use aokit::scene::Scene;
use glam::Vec3;

/// Reference visibility and standard error at points (seed 11).
fn reference_at(
    scene: &Scene,
    points: &[(Vec3, Vec3)],
    samples: u32,
    max_distance: f32,
) -> Vec<(f64, f64)> {
    crate::support::reference_at(scene, points, samples, max_distance, 11)
}

fn assert_within_4se(got: (f64, f64), want: f64, what: &str) {
    let (v, se) = got;
    assert!(
        se > 0.0 || v == want,
        "{what}: zero standard error but {v} != {want}"
    );
    assert!(
        (v - want).abs() <= 4.0 * se,
        "{what}: estimate {v:.5} ± {se:.5}, exact {want:.5}"
    );
}

const SAMPLES: u32 = 256 * 256;

/// A point on a large plane under a sphere wholly above its horizon: V = 1 − (r²/d²)(h/d).
#[test]
fn sphere_above_a_plane() {
    for (r, centre) in [
        (1.0f32, Vec3::new(0.0, 3.0, 0.0)),
        (0.5, Vec3::new(1.0, 2.0, 0.5)),
        (2.0, Vec3::new(-3.0, 2.5, 4.0)),
    ] {
        let scene = Scene::from_meshes(vec![
            plane_grid(Vec3::ZERO, 50.0, 8),
            uv_sphere(centre, r, 192, 384),
        ]);
        let (d, h) = (centre.length() as f64, centre.y as f64);
        let want = 1.0 - (r as f64 / d).powi(2) * (h / d);
        let got = reference_at(&scene, &[(Vec3::ZERO, Vec3::Y)], SAMPLES, f32::INFINITY)[0];
        assert_within_4se(got, want, &format!("sphere r={r} at {centre}"));
    }
}

/// Caps across the horizon, against the exact (clipped) closed form.
#[test]
fn sphere_caps_in_general_position() {
    for (alpha, beta) in [
        (30.0f64, 60.0f64),
        (30.0, 90.0),
        (60.0, 45.0),
        (20.0, 100.0),
        (45.0, 120.0),
    ] {
        let (a, b) = (alpha.to_radians(), beta.to_radians());
        let d = 2.0;
        let r = d * a.sin();
        let centre = Vec3::new((d * b.sin()) as f32, (d * b.cos()) as f32, 0.0);
        let scene = Scene::from_meshes(vec![uv_sphere(centre, r as f32, 192, 384)]);
        let want = 1.0 - cap_occlusion(b.cos(), a.sin().powi(2));
        let got = reference_at(&scene, &[(Vec3::ZERO, Vec3::Y)], SAMPLES, f32::INFINITY)[0];
        assert_within_4se(got, want, &format!("cap α={alpha} β={beta}"));
    }
}

/// The bottom centre of a closed cylindrical well of radius R and depth h: V = R²/(R² + h²).
/// Checked at three scales, from a 10 µm well near the origin to a 10 km one far from it, so
/// that the ray-origin offset and near hits scale with the mesh.
#[test]
fn cylindrical_well_at_any_scale() {
    for (scale, offset) in [
        (1.0f32, Vec3::ZERO),
        (1e-5, Vec3::ZERO),
        (1e4, Vec3::new(3e5, -2e5, 1e5)),
    ] {
        for (radius, depth) in [(1.0f32, 1.0f32), (0.5, 2.0)] {
            let mut m = well(radius, depth, 768);
            for p in &mut m.positions {
                *p = *p * scale + offset;
            }
            let scene = Scene::from_meshes(vec![m]);
            let want = (radius * radius) as f64 / (radius * radius + depth * depth) as f64;
            let got = reference_at(&scene, &[(offset, Vec3::Y)], SAMPLES, f32::INFINITY)[0];
            assert_within_4se(
                got,
                want,
                &format!("well R={radius} h={depth} scale={scale}"),
            );
        }
    }
}

/// A point on the floor at distance d from an (effectively) infinitely wide wall of height H:
/// V = (1 + d/√(d² + H²))/2.
#[test]
fn wall_of_finite_height() {
    for (d, h) in [(1.0f32, 1.0f32), (0.5, 2.0), (2.0, 0.5)] {
        let w = 1.0e4f32;
        let wall = Mesh::from_parts(
            vec![
                Vec3::new(d, 0.0, -w),
                Vec3::new(d, 0.0, w),
                Vec3::new(d, h, w),
                Vec3::new(d, h, -w),
            ],
            vec![[0, 1, 2], [0, 2, 3]],
            None,
            None,
        )
        .unwrap()
        .0;
        let scene = Scene::from_meshes(vec![plane_grid(Vec3::ZERO, 20.0, 4), wall]);
        let (d, h) = (d as f64, h as f64);
        let want = (1.0 + d / (d * d + h * h).sqrt()) / 2.0;
        let got = reference_at(
            &scene,
            &[(Vec3::new(0.0, 0.0, 0.3), Vec3::Y)],
            SAMPLES,
            f32::INFINITY,
        )[0];
        assert_within_4se(got, want, &format!("wall d={d} H={h}"));
    }
}

/// Inside a closed box nothing is visible; on an open plane everything is.
#[test]
fn closed_box_and_open_plane() {
    let scene = Scene::from_meshes(vec![box_mesh(Vec3::splat(-1.0), Vec3::splat(1.0), true)]);
    let inside = [
        (Vec3::ZERO, Vec3::Y),
        (
            Vec3::new(0.9, -0.9, 0.5),
            Vec3::new(-1.0, 2.0, 0.3).normalize(),
        ),
        (Vec3::new(0.0, -1.0, 0.0), Vec3::Y),
    ];
    for (v, se) in reference_at(&scene, &inside, 4096, f32::INFINITY) {
        assert_eq!((v, se), (0.0, 0.0));
    }
    let scene = Scene::from_meshes(vec![plane_grid(Vec3::ZERO, 1.0, 3)]);
    let on = [
        (Vec3::ZERO, Vec3::Y),
        (Vec3::new(1.0, 0.0, 1.0), Vec3::Y),
        (Vec3::new(0.2, 0.0, -0.7), Vec3::Y),
    ];
    for (v, se) in reference_at(&scene, &on, 4096, f32::INFINITY) {
        assert_eq!((v, se), (1.0, 0.0));
    }
}

/// An occluder just beyond `max_distance` changes nothing; just inside it, it does, by the
/// amount the closed form predicts for the part of the sphere within range.
#[test]
fn max_distance_cuts_occluders_off() {
    let (r, c) = (1.0f32, Vec3::new(0.0, 3.0, 0.0));
    let scene = Scene::from_meshes(vec![uv_sphere(c, r, 192, 384)]);
    let nearest = c.length() - r; // 2.0
    let p = [(Vec3::ZERO, Vec3::Y)];
    let beyond = reference_at(&scene, &p, 16384, nearest * 0.999)[0];
    assert_eq!(
        beyond,
        (1.0, 0.0),
        "an occluder beyond max_distance must not count"
    );
    let inside = reference_at(&scene, &p, 16384, nearest * 1.05)[0];
    assert!(inside.0 < 1.0, "an occluder within max_distance must count");
    // Beyond the sphere's far side the whole sphere counts again.
    let whole = reference_at(&scene, &p, SAMPLES, 10.0)[0];
    assert_within_4se(
        whole,
        1.0 - sphere_occlusion(1.0, 3.0, 1.0),
        "sphere with max_distance past it",
    );
    // Between: rays that reach the sphere's near surface within range. For a ray at angle θ
    // from the axis, the near hit is at t(θ) = d·cos θ − sqrt(r² − d² sin² θ); with range R
    // the blocked set is cos θ ≥ (d² + R² − r²)/(2dR), a cap, cosine-weighted: 1 − cos²θ₀.
    let range = 2.5f64;
    let d = 3.0f64;
    let cos0 = (d * d + range * range - 1.0) / (2.0 * d * range);
    let want = 1.0 - (1.0 - cos0 * cos0);
    let part = reference_at(&scene, &p, SAMPLES, range as f32)[0];
    assert_within_4se(part, want, "sphere partly within max_distance");
}

/// `occluders=others`: a well's own walls no longer darken its floor, while a sphere (another
/// object) over a plane still occludes the plane with the closed form 1 − r²/h²; pixels follow
/// the object their primary ray hits.
#[test]
fn reference_with_other_objects_only() {
    use aokit::mesh::shapes::{plane_grid, uv_sphere, well};
    use aokit::method::{no_progress, Params, Receivers};
    let run = |scene: &Scene, occluders: &str| {
        let m = aokit::registry::create(
            "reference",
            &Params::new()
                .with("samples", 1024)
                .with("occluders", occluders)
                .with("seed", 5),
        )
        .unwrap();
        let mut m = m.prepare(scene).unwrap();
        m.evaluate(&Receivers::Vertices, &no_progress).unwrap()
    };
    let w = well(1.0, 2.0, 32);
    let far = plane_grid(Vec3::new(0.0, -50.0, 0.0), 1.0, 2);
    let scene = Scene::from_meshes(vec![w.clone(), far]);
    let all = run(&scene, "all").visibility;
    let others = run(&scene, "others").visibility;
    let bottom = (0..w.vertex_count())
        .min_by(|&a, &b| {
            w.positions[a].y.total_cmp(&w.positions[b].y).then(
                w.positions[a]
                    .length_squared()
                    .total_cmp(&w.positions[b].length_squared()),
            )
        })
        .unwrap();
    assert!(
        all[bottom] < 0.5,
        "the well's floor is shaded by its walls: {}",
        all[bottom]
    );
    assert_eq!(
        others[bottom], 1.0,
        "no other object is above the well's floor"
    );

    let (r, h) = (0.5f32, 1.5f32);
    let scene = Scene::from_meshes(vec![
        plane_grid(Vec3::ZERO, 6.0, 24),
        uv_sphere(Vec3::new(0.0, h, 0.0), r, 48, 96),
    ]);
    let out = run(&scene, "others");
    let (v, se) = (
        out.visibility[12 * 25 + 12],
        out.std_error.unwrap()[12 * 25 + 12],
    );
    let want = 1.0 - r * r / (h * h);
    assert!((v - want).abs() < 4.0 * se + 0.01, "{v} vs {want}");
    // `own` is the converse: the plane alone is open, the sphere alone is a convex body (open).
    let own = run(&scene, "own").visibility;
    assert_eq!(own[12 * 25 + 12], 1.0, "the plane alone sees the whole sky");
    assert!(
        own.iter().all(|&v| v > 0.999),
        "two convex objects alone occlude nothing"
    );
    let w_scene = Scene::from_meshes(vec![
        w.clone(),
        uv_sphere(Vec3::new(0.0, 1.5, 0.0), 0.4, 24, 48),
    ]);
    let own_well = run(&w_scene, "own").visibility;
    let all_well = run(&w_scene, "all").visibility;
    assert!(
        own_well[bottom] < 0.5 && own_well[bottom] > all_well[bottom] + 0.02,
        "the well's own walls shade its floor, the ball above it only with all: own {} all {}",
        own_well[bottom],
        all_well[bottom]
    );
    let e = aokit::registry::create("reference", &Params::new().with("occluders", "self"))
        .err()
        .unwrap();
    assert!(
        e.message.contains("not one of all, others, own"),
        "{}",
        e.message
    );
}

/// Every per-vertex method that claims self-occlusion, on the two scenes whose answer is exact
/// at any scale: the vertices of an open plane see the whole sky (1) and the vertices of a
/// closed box seen from inside see nothing (0). Sizes 1e-6 to 1e6 and offsets up to 1e6 (as
/// far as float32 resolves the shape there); a fixed bias or epsilon anywhere shows up as a
/// scale at which one of them fails.
#[test]
fn open_plane_and_closed_box_at_every_scale() {
    let methods: Vec<&str> = registry::methods()
        .into_iter()
        .filter(|m| !m.inter_object && m.receivers.contains(&aokit::method::ReceiverKind::Vertices))
        .map(|m| m.name)
        .collect();
    assert!(methods.len() >= 4, "{methods:?}");
    let mut failures = Vec::new();
    for (size, offset) in [
        (1e-6f32, 0.0f32),
        (1.0, 0.0),
        (1e6, 0.0),
        (1.0, 1e3),
        (1e-3, 1.0),
        (1e2, 1e6),
    ] {
        let shift = Vec3::new(offset, -offset, 0.5 * offset);
        let place = |m: Mesh| -> Mesh {
            let positions = m.positions.iter().map(|&p| p * size + shift).collect();
            Mesh::from_parts(positions, m.triangles.clone(), None, None)
                .unwrap()
                .0
        };
        let plane = place(plane_grid(Vec3::ZERO, 1.0, 8));
        let inside = place(box_mesh(Vec3::splat(-1.0), Vec3::splat(1.0), true));
        for name in &methods {
            for (scene, want) in [(&plane, 1.0f32), (&inside, 0.0)] {
                let params = Params::new();
                let m = registry::create(name, &params).unwrap();
                let scene = Scene::from_mesh(scene.clone(), Default::default());
                let mut m = m.prepare(&scene).unwrap();
                let v = m
                    .evaluate(&Receivers::Vertices, &no_progress)
                    .unwrap()
                    .visibility;
                let worst = v.iter().map(|x| (x - want).abs()).fold(0.0f32, f32::max);
                let tolerance = match (*name, want == 0.0) {
                    // Known limit: the listing's form factor is cast by emitters' back faces (it
                    // assumes the outside of closed meshes), so the inside of a box, whose faces
                    // all turn towards the receiver, reads 1; discs are not for interiors.
                    ("discs", true) => 1.0,
                    // At a corner of the eight-vertex box the planes of many edges pass through
                    // the zenith (the opposite corner lies exactly there); quantized, they need not
                    // meet in one point and leave one or two of the 812 disc pixels between them
                    // (0.0012 to 0.0025, measured). A finer table (`plane_table=129`) or mask
                    // (`mask=64`) closes them.
                    ("hemiraster", true) => 0.003,
                    _ => 0.0,
                };
                if worst > tolerance {
                    failures.push(format!(
                        "{name} size {size} offset {offset}: want {want}, worst error {worst}"
                    ));
                }
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// The image-space methods on an open plane seen from above, per pixel, at sizes 1e-6 to 1e6:
/// the whole sky. (Inside a closed box a screen-space method sees only what the view shows
/// within its radius: not a case they claim.)
#[test]
fn image_space_methods_on_an_open_plane_at_every_scale() {
    let methods: Vec<&str> = registry::methods()
        .into_iter()
        .filter(|m| m.receivers == [aokit::method::ReceiverKind::Pixels])
        .map(|m| m.name)
        .collect();
    assert!(methods.len() >= 2, "{methods:?}");
    let mut failures = Vec::new();
    for (size, offset) in [(1e-6f32, 0.0f32), (1.0, 0.0), (1e6, 0.0), (1.0, 1e3)] {
        let shift = Vec3::new(offset, -offset, 0.5 * offset);
        let positions = plane_grid(Vec3::ZERO, 1.0, 8)
            .positions
            .iter()
            .map(|&p| p * size + shift)
            .collect();
        let plane = Mesh::from_parts(
            positions,
            plane_grid(Vec3::ZERO, 1.0, 8).triangles,
            None,
            None,
        )
        .unwrap()
        .0;
        let camera = aokit::raster::Camera {
            eye: shift + Vec3::new(0.0, 2.0, 0.5) * size,
            target: shift,
            up: Vec3::Y,
            fov_y_deg: 50.0,
        };
        let scene = Scene::from_mesh(plane, Default::default());
        for name in &methods {
            let params = Params::new().with("max_distance", 0.2 * size);
            let m = registry::create(name, &params).unwrap();
            let mut m = m.prepare(&scene).unwrap();
            let out = m
                .evaluate(
                    &Receivers::Pixels {
                        camera: &camera,
                        width: 64,
                        height: 48,
                    },
                    &no_progress,
                )
                .unwrap();
            let worst = out
                .visibility
                .iter()
                .map(|x| (x - 1.0).abs())
                .fold(0.0f32, f32::max);
            // Float rounding only, the same at every scale: GTAO's polynomial arc cosine
            // (XeGTAO's) errs by 4.5e-6 at a horizon on the tangent plane; S&A's reconstructed
            // positions at offset 1e3 by a few ulp (2.4e-7), measured.
            if worst > 1e-5 {
                failures.push(format!(
                    "{name} size {size} offset {offset}: worst error {worst}"
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// `max_distance` on every per-vertex method that declares it, on a floor under a square
/// ceiling at height 1: with the bound below the ceiling the floor sees the whole sky exactly
/// as the reference does (1), unbounded it does not, and between (the ceiling's corners beyond
/// the bound) each method follows the reference cut at the same distance. Every method declares
/// `max_distance` (one that did not would be refused by the CLI and `compare`): the inter-object
/// fields and grid see the ceiling as a planar occluder here, clipped to the bound.
#[test]
fn every_method_honours_max_distance() {
    let floor = plane_grid(Vec3::ZERO, 1.0, 16);
    // Facing up (the floor sees its back, as discs' form factor of closed meshes wants).
    let ceiling = plane_grid(Vec3::new(0.0, 1.0, 0.0), 0.5, 8);
    let scene = Scene::from_meshes(vec![floor.clone(), ceiling]);
    // Floor vertices well under the ceiling (its nearest point is 1 away, its corners √1.5).
    let under: Vec<usize> = (0..floor.vertex_count())
        .filter(|&i| floor.positions[i].x.abs().max(floor.positions[i].z.abs()) <= 0.25)
        .collect();
    let mean = |v: &[f32]| under.iter().map(|&i| v[i] as f64).sum::<f64>() / under.len() as f64;
    let run = |name: &str, d: &str| {
        let params = Params::parse_list(&format!("max_distance={d}")).unwrap();
        let m = registry::create(name, &params).unwrap();
        let mut m = m.prepare(&scene).unwrap();
        m.evaluate(&Receivers::Vertices, &no_progress)
            .unwrap()
            .visibility
    };
    let reference = |d: &str| {
        let params = Params::parse_list(&format!("max_distance={d},samples=4096")).unwrap();
        let m = registry::create("reference", &params).unwrap();
        let mut m = m.prepare(&scene).unwrap();
        mean(
            &m.evaluate(&Receivers::Vertices, &no_progress)
                .unwrap()
                .visibility,
        )
    };
    let (open, partial, full) = (reference("0.9"), reference("1.15"), reference("inf"));
    assert_eq!(open, 1.0);
    assert!(partial > full + 0.02 && partial < 0.99, "{partial} {full}");
    let mut failures = Vec::new();
    let mut refused = Vec::new();
    for info in registry::methods() {
        if !info
            .receivers
            .contains(&aokit::method::ReceiverKind::Vertices)
        {
            continue;
        }
        if !info.declares("max_distance") {
            refused.push(info.name);
            continue;
        }
        // Tolerances against the reference's mean under the ceiling, per method: what each
        // method's approximation allows on this scene unbounded (discs' two passes read 0.88
        // against 0.78 here); below the ceiling's distance the cut must be exact.
        let tolerance = match info.name {
            "reference" => 0.005,
            "hemiraster" => 0.01,
            "lightsphere" => 0.02,
            // The ceiling is planar: both occlude by Lambert's formula clipped to the bound.
            "fields" | "grid" => 0.005,
            _ => 0.12,
        };
        for (d, want) in [("0.9", open), ("1.15", partial), ("inf", full)] {
            let got = mean(&run(info.name, d));
            let tolerance = if want == 1.0 { 1e-6 } else { tolerance };
            if (got - want).abs() > tolerance {
                failures.push(format!(
                    "{} max_distance={d}: {got:.4} against the reference's {want:.4}",
                    info.name
                ));
            }
            eprintln!("{} max_distance={d}: {got:.4} against {want:.4}", info.name);
        }
    }
    refused.sort();
    assert!(
        refused.is_empty(),
        "methods without max_distance: {refused:?}"
    );
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// Fields and grids bounded by `max_distance` on a curved occluder: a sphere over a floor,
/// whose bounded occlusion at a floor point is still a cap (the part of the sphere within D is
/// bounded by its meeting with the ball of radius D, `cos θ_D = (ρ² + D² − a²)/(2ρD)`, or by the
/// tangent cone once D passes the tangent length), clipped by the floor's horizon: exact per vertex.
#[test]
fn object_methods_honour_max_distance_on_a_sphere() {
    let (a, h) = (0.3f32, 0.5f32);
    let floor = plane_grid(Vec3::ZERO, 1.0, 24);
    let sphere = uv_sphere(Vec3::new(0.0, h, 0.0), a, 48, 96);
    let scene = Scene::from_meshes(vec![floor.clone(), sphere]);
    let exact = |p: Vec3, d: f64| -> f64 {
        let to = Vec3::new(0.0, h, 0.0) - p;
        let rho = to.length() as f64;
        let a = a as f64;
        if rho - a >= d {
            return 1.0;
        }
        let tangent = (1.0 - a * a / (rho * rho)).sqrt();
        let rim = (rho * rho + d * d - a * a) / (2.0 * rho * d);
        // Beyond the tangent length the ball holds the whole visible cap.
        let cos_alpha = if d * d >= rho * rho - a * a {
            tangent
        } else {
            rim
        };
        1.0 - cap_occlusion(to.y as f64 / rho, 1.0 - cos_alpha * cos_alpha)
    };
    // Floor vertices near the sphere's foot, where the bound matters.
    let near: Vec<usize> = (0..floor.vertex_count())
        .filter(|&i| floor.positions[i].length() <= 0.6)
        .collect();
    let mut failures = Vec::new();
    for name in ["fields", "grid"] {
        for (d, tolerance) in [
            (0.15f32, 0.0),
            (0.3, 0.02),
            (0.5, 0.02),
            (f32::INFINITY, 0.02),
        ] {
            let params = Params::new().with("max_distance", d);
            let m = registry::create(name, &params).unwrap();
            let mut m = m.prepare(&scene).unwrap();
            let got = m
                .evaluate(&Receivers::Vertices, &no_progress)
                .unwrap()
                .visibility;
            let rmse = (near
                .iter()
                .map(|&i| (got[i] as f64 - exact(floor.positions[i], d as f64)).powi(2))
                .sum::<f64>()
                / near.len() as f64)
                .sqrt();
            eprintln!("{name} max_distance={d}: RMSE {rmse:.4} against the closed form");
            if rmse > tolerance {
                failures.push(format!(
                    "{name} max_distance={d}: RMSE {rmse:.4} > {tolerance}"
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
