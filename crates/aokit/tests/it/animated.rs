//! Animated characters: skinning against a hand-computed pose, the shipped glTF characters, the
//! learned models on a two-bone tube whose bend occludes its inside, and model files.

use aokit::animated::skin::{Character, Trs};
use aokit::animated::{
    model_entry, pose_features, reference_visibility, Encoding, ModelFile, PoseRef, PoseSet,
};
use aokit::mesh::Mesh;
use aokit::method::Params;
use glam::{Mat4, Quat, Vec3};
use std::path::Path;

const R: f32 = 0.15;

/// A closed tube of radius R along x from 0 to 2 (capped), skinned to two joints: the first at
/// the origin, the second at x = 1, blending over 0.9 < x < 1.1.
fn tube() -> Character {
    let (rings, segs) = (41u32, 16u32);
    let mut positions = Vec::new();
    for i in 0..rings {
        let x = 2.0 * i as f32 / (rings - 1) as f32;
        for s in 0..segs {
            let a = std::f32::consts::TAU * s as f32 / segs as f32;
            positions.push(Vec3::new(x, R * a.cos(), R * a.sin()));
        }
    }
    let mut triangles = Vec::new();
    for i in 0..rings - 1 {
        for s in 0..segs {
            let (a, b) = (i * segs + s, i * segs + (s + 1) % segs);
            let (c, d) = (a + segs, b + segs);
            triangles.push([a, b, c]);
            triangles.push([b, d, c]);
        }
    }
    // Caps: a centre vertex at each end.
    let (c0, c1) = (positions.len() as u32, positions.len() as u32 + 1);
    positions.push(Vec3::ZERO);
    positions.push(Vec3::new(2.0, 0.0, 0.0));
    let last = (rings - 1) * segs;
    for s in 0..segs {
        triangles.push([c0, (s + 1) % segs, s]);
        triangles.push([c1, last + s, last + (s + 1) % segs]);
    }
    let (rest, _) = Mesh::from_parts(positions, triangles, None, None).unwrap();
    let weights: Vec<[f32; 4]> = rest
        .positions
        .iter()
        .map(|p| {
            let w1 = ((p.x - 0.9) / 0.2).clamp(0.0, 1.0);
            [1.0 - w1, w1, 0.0, 0.0]
        })
        .collect();
    let identity = Trs {
        translation: Vec3::ZERO,
        rotation: Quat::IDENTITY,
        scale: Vec3::ONE,
    };
    Character::from_parts(
        rest.clone(),
        vec![[0, 1, 0, 0]; rest.vertex_count()],
        weights,
        vec![None, Some(0)],
        vec![
            identity,
            Trs {
                translation: Vec3::X,
                ..identity
            },
        ],
        vec![0, 1],
        vec![Mat4::IDENTITY, Mat4::from_translation(Vec3::NEG_X)],
        Vec::new(),
    )
    .unwrap()
}

/// The tube bent by `deg` degrees towards +y at its joint.
fn bent(c: &Character, deg: f32) -> Vec<Trs> {
    let mut l = c.rest_locals.clone();
    l[1].rotation = Quat::from_rotation_z(deg.to_radians());
    l
}

#[test]
fn skinning_matches_a_hand_computed_pose() {
    let c = tube();
    let theta = 50f32.to_radians();
    let posed = c.pose(&bent(&c, 50.0));
    for (i, p) in c.rest.positions.iter().enumerate() {
        let want = if p.x <= 0.9 {
            *p
        } else if p.x >= 1.1 {
            // (1, 0, 0) + R(θ)·(p − (1, 0, 0)).
            Vec3::X + Quat::from_rotation_z(theta) * (*p - Vec3::X)
        } else {
            continue;
        };
        assert!(posed.positions[i].distance(want) < 1e-5, "vertex {i}");
        assert!((posed.normals[i].length() - 1.0).abs() < 1e-4);
    }
    // A vertex at (1.5, R, 0): (1 + 0.5 cos θ − R sin θ, 0.5 sin θ + R cos θ, 0).
    let i = c
        .rest
        .positions
        .iter()
        .position(|p| (p.x - 1.5).abs() < 1e-4 && (p.y - R).abs() < 1e-5)
        .unwrap();
    let want = Vec3::new(
        1.0 + 0.5 * theta.cos() - R * theta.sin(),
        0.5 * theta.sin() + R * theta.cos(),
        0.0,
    );
    assert!(posed.positions[i].distance(want) < 1e-5);
    // Halfway through the blend, the vertex is the average of both joints' placements.
    let j = c
        .rest
        .positions
        .iter()
        .position(|p| (p.x - 1.0).abs() < 1e-4 && (p.y - R).abs() < 1e-5)
        .unwrap();
    let p = c.rest.positions[j];
    let avg = (p + (Vec3::X + Quat::from_rotation_z(theta) * (p - Vec3::X))) * 0.5;
    assert!(posed.positions[j].distance(avg) < 1e-5);
}

fn tube_set(c: &Character, angles: &[f32]) -> PoseSet {
    let mut set = PoseSet {
        poses: Vec::new(),
        features: Vec::new(),
        visibility: Vec::new(),
    };
    for &a in angles {
        let l = bent(c, a);
        set.poses.push(PoseRef {
            clip: "bend".into(),
            time: a,
        });
        set.features.push(pose_features(c, &l, Encoding::Matrix));
        set.visibility
            .push(reference_visibility(c, &l, 512, 3).unwrap());
    }
    set
}

/// AO inside the bend rises with the angle; both models reproduce unseen angles.
#[test]
fn models_reproduce_a_bending_tube_at_unseen_angles() {
    let c = tube();
    let train: Vec<f32> = (0..=12).map(|k| k as f32 * 10.0).collect();
    let test = [15.0f32, 45.0, 75.0, 105.0];
    let train_set = tube_set(&c, &train);
    let test_set = tube_set(&c, &test);
    // Vertices on the inside of the bend near the joint (+y side, 0.7 < x < 1.3).
    let inside: Vec<usize> = c
        .rest
        .positions
        .iter()
        .enumerate()
        .filter(|(_, p)| p.y > 0.1 && (0.7..1.3).contains(&p.x))
        .map(|(i, _)| i)
        .collect();
    let mean_inside = |v: &[f32]| inside.iter().map(|&i| v[i]).sum::<f32>() / inside.len() as f32;
    let open: Vec<f32> = train_set
        .visibility
        .iter()
        .map(|v| mean_inside(v))
        .collect();
    assert!(
        open[0] > open[6] + 0.05 && open[6] > open[12] + 0.05,
        "the inside darkens with the bend: {open:?}"
    );
    // Tolerances (RMSE over all vertices at each unseen angle): the inside's visibility falls
    // from 0.95 to 0.36 between 45° and 105°, steeper than the linear model's a + b cos θ +
    // c sin θ can follow (measured worst 0.058, at 75°); clustering the poses fits it better
    // (worst 0.047).
    for (name, params, tol) in [
        ("linear", Params::new(), 0.08),
        (
            "clustered",
            Params::new().with("clusters", 2).with("vertex_clusters", 8),
            0.06,
        ),
    ] {
        let model = (model_entry(name).unwrap().train)(&train_set, &params).unwrap();
        let mut out = vec![0.0; c.rest.vertex_count()];
        let mut predicted = Vec::new();
        for (k, (x, truth)) in test_set
            .features
            .iter()
            .zip(&test_set.visibility)
            .enumerate()
        {
            model.evaluate_into(x, &mut out);
            let rmse = (out
                .iter()
                .zip(truth)
                .map(|(a, b)| ((a - b) as f64).powi(2))
                .sum::<f64>()
                / out.len() as f64)
                .sqrt();
            let (got, want) = (mean_inside(&out), mean_inside(truth));
            assert!(
                rmse < tol && (got - want).abs() < 0.05,
                "{name} at {}°: RMSE {rmse:.4} (tolerance {tol}), inside {got:.4} vs {want:.4}",
                test[k]
            );
            predicted.push(got);
        }
        assert!(
            predicted.windows(2).all(|w| w[1] < w[0]),
            "{name}: the inside must darken with the angle: {predicted:?}"
        );
    }
}

#[test]
fn model_files_round_trip_and_bad_ones_are_refused() {
    let c = tube();
    let set = tube_set(&c, &[0.0, 30.0, 60.0, 90.0, 120.0]);
    let dir = std::env::temp_dir().join(format!("aokit-animated-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for name in ["linear", "clustered"] {
        let params = Params::new().with("clusters", 2).with("vertex_clusters", 4);
        let params = if name == "linear" {
            Params::new()
        } else {
            params
        };
        let model = (model_entry(name).unwrap().train)(&set, &params).unwrap();
        let file = ModelFile {
            model,
            encoding: Encoding::Matrix,
            character: aokit::occluder::fingerprint(&c.rest),
            vertices: c.rest.vertex_count(),
            poses: set.poses.clone(),
        };
        let path = dir.join(format!("{name}.aomodel"));
        file.write(&path).unwrap();
        let back = ModelFile::read(&path, Some(&c)).unwrap();
        assert_eq!(back.model.name(), name);
        assert_eq!(back.poses, set.poses);
        let (mut a, mut b) = (vec![0.0; 700], vec![0.0; 700]);
        let x = pose_features(&c, &bent(&c, 45.0), Encoding::Matrix);
        file.model.evaluate_into(&x, &mut a);
        back.model.evaluate_into(&x, &mut b);
        assert_eq!(a, b, "{name}: the loaded model must evaluate identically");
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() - 3]).unwrap();
        let e = ModelFile::read(&path, Some(&c)).unwrap_err().to_string();
        assert!(
            e.contains(&format!("{name}.aomodel")) && e.contains("checksum"),
            "{e}"
        );
        let mut v2 = bytes.clone();
        v2[8] = 9;
        std::fs::write(&path, &v2).unwrap();
        let e = ModelFile::read(&path, None).unwrap_err().to_string();
        assert!(e.contains("version 9"), "{e}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

fn asset(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../assets/animated")
        .join(name)
}

#[test]
fn shipped_characters_load_and_pose() {
    let man = Character::load(&asset("CesiumMan.glb")).unwrap();
    assert_eq!(man.rest.vertex_count(), 3273);
    assert_eq!(man.joints.len(), 19);
    assert_eq!(man.clips.len(), 1);
    assert_eq!(man.normalized_weights, 0);
    let a = man.pose(&man.locals_at(0, 0.5));
    let b = man.pose(&man.locals_at(0, 1.0));
    let moved = a
        .positions
        .iter()
        .zip(&b.positions)
        .filter(|(p, q)| p.distance(**q) > 0.01)
        .count();
    assert!(moved > 500, "walking moves the legs: {moved} vertices");
    let (lo, hi) = a.bounds();
    let size = hi - lo;
    assert!(
        size.max_element() > 1.0 && size.max_element() < 2.5,
        "{size}"
    );
    assert!(a.normals.iter().all(|n| (n.length() - 1.0).abs() < 1e-3));

    let fox = Character::load(&asset("Fox.glb")).unwrap();
    let names: Vec<&str> = fox.clips.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, ["Survey", "Walk", "Run"]);
    for (clip, d) in [(0, 3.417f32), (1, 0.708), (2, 1.158)] {
        assert!((fox.clips[clip].duration() - d).abs() < 0.01);
    }
    assert!(fox
        .clip_index("Jump")
        .unwrap_err()
        .message
        .contains("Survey, Walk, Run"));
    // The features: 9 per non-root joint and the constant.
    let f = pose_features(&fox, &fox.locals_at(2, 0.3), Encoding::Matrix);
    assert_eq!((f.len() - 1) % 9, 0);
    assert_eq!(*f.last().unwrap(), 1.0);
    let q = pose_features(&fox, &fox.locals_at(2, 0.3), Encoding::Quaternion);
    assert_eq!((q.len() - 1) / 4, (f.len() - 1) / 9);
    // Rest pose: every relative rotation is the identity.
    let rest = pose_features(&fox, &fox.rest_locals, Encoding::Matrix);
    for k in 0..(rest.len() - 1) / 9 {
        let m = &rest[9 * k..9 * k + 9];
        assert!((m[0] - 1.0).abs() < 1e-5 && (m[4] - 1.0).abs() < 1e-5 && m[1].abs() < 1e-5);
    }
    // A file that is not a character.
    let e = Character::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/spot.obj"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("spot.obj"), "{e}");
}

/// Weights that do not sum to 1 are normalized and counted (the CLI says so once).
#[test]
fn unnormalized_weights_are_normalized_and_counted() {
    let c = tube();
    let mut weights = c.vertex_weights.clone();
    weights[0] = [0.5, 0.25, 0.0, 0.0];
    weights[1] = [2.0, 2.0, 0.0, 0.0];
    let fixed = Character::from_parts(
        c.rest.clone(),
        c.vertex_joints.clone(),
        weights,
        c.parents.clone(),
        c.rest_locals.clone(),
        c.joints.clone(),
        c.inverse_bind.clone(),
        Vec::new(),
    )
    .unwrap();
    assert_eq!(fixed.normalized_weights, 2);
    assert_eq!(fixed.vertex_weights[0], [2.0 / 3.0, 1.0 / 3.0, 0.0, 0.0]);
    assert_eq!(fixed.vertex_weights[1], [0.5, 0.5, 0.0, 0.0]);
    assert_eq!(c.normalized_weights, 0);
    // Zero or negative weights are refused.
    let mut bad = c.vertex_weights.clone();
    bad[0] = [0.0; 4];
    let e = Character::from_parts(
        c.rest.clone(),
        c.vertex_joints.clone(),
        bad,
        c.parents.clone(),
        c.rest_locals.clone(),
        c.joints.clone(),
        c.inverse_bind.clone(),
        Vec::new(),
    )
    .unwrap_err();
    assert!(e.message.contains("summing to 0"), "{}", e.message);
}

/// A GLB of two joints (J0 at the origin, J1 at x = 1 with a clip turning it 90° about z by
/// t = 1), two skinned triangles under two skins over the same joints, a rigid triangle hung
/// under J1, and a rigid triangle on a node outside the scene.
fn rigid_parts_glb() -> Vec<u8> {
    let mut bin: Vec<u8> = Vec::new();
    let mut views = Vec::new();
    let mut accessors = Vec::new();
    let mut push = |bytes: &[u8], count: usize, kind: &str, component: u32, minmax: bool| {
        while !bin.len().is_multiple_of(4) {
            bin.push(0);
        }
        views.push(
            serde_json::json!({"buffer": 0, "byteOffset": bin.len(), "byteLength": bytes.len()}),
        );
        bin.extend_from_slice(bytes);
        let mut a = serde_json::json!({"bufferView": views.len() - 1, "count": count,
            "type": kind, "componentType": component});
        if minmax {
            let f: Vec<f32> = bytes
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
                .collect();
            let lo: Vec<f32> = (0..3)
                .map(|k| {
                    f.iter()
                        .skip(k)
                        .step_by(3)
                        .copied()
                        .fold(f32::MAX, f32::min)
                })
                .collect();
            let hi: Vec<f32> = (0..3)
                .map(|k| {
                    f.iter()
                        .skip(k)
                        .step_by(3)
                        .copied()
                        .fold(f32::MIN, f32::max)
                })
                .collect();
            a["min"] = serde_json::json!(lo);
            a["max"] = serde_json::json!(hi);
        }
        accessors.push(a);
        accessors.len() - 1
    };
    let f32s = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
    // Skinned triangle A (on J0 and J1), skinned triangle B (second skin, on J1 only).
    let tri_a = push(
        &f32s(&[0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 0.5, 0.0]),
        3,
        "VEC3",
        5126,
        true,
    );
    let tri_b = push(
        &f32s(&[1.0, 0.0, 1.0, 2.0, 0.0, 1.0, 1.0, 0.5, 1.0]),
        3,
        "VEC3",
        5126,
        true,
    );
    let joints_a = push(
        &[0u8, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0],
        3,
        "VEC4",
        5121,
        false,
    );
    let joints_b = push(
        &[1u8, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0],
        3,
        "VEC4",
        5121,
        false,
    );
    let weights = push(
        &f32s(&[1.0, 0.0, 0.0, 0.0].repeat(3)),
        3,
        "VEC4",
        5126,
        false,
    );
    // The rigid triangle in J1's frame: one unit beyond it along x.
    let rigid = push(
        &f32s(&[1.0, 0.0, 0.0, 1.5, 0.0, 0.0, 1.0, 0.5, 0.0]),
        3,
        "VEC3",
        5126,
        true,
    );
    // J1's inverse bind: translate by −1 along x.
    let ibm: Vec<f32> = vec![
        1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, // J0
        1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0, 0.0, 1.0, // J1
    ];
    let ibms = push(&f32s(&ibm), 2, "MAT4", 5126, false);
    let times = push(&f32s(&[0.0, 1.0]), 2, "SCALAR", 5126, false);
    let h = std::f32::consts::FRAC_1_SQRT_2;
    let turns = push(
        &f32s(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, h, h]),
        2,
        "VEC4",
        5126,
        false,
    );
    accessors[times]["min"] = serde_json::json!([0.0]);
    accessors[times]["max"] = serde_json::json!([1.0]);
    let prim = |pos: usize, j: Option<usize>| match j {
        Some(j) => {
            serde_json::json!({"attributes": {"POSITION": pos, "JOINTS_0": j, "WEIGHTS_0": weights}})
        }
        None => serde_json::json!({"attributes": {"POSITION": pos}}),
    };
    let json = serde_json::json!({
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0, 3, 4]}],
        "nodes": [
            {"name": "J0", "children": [1]},
            {"name": "J1", "translation": [1.0, 0.0, 0.0], "children": [2]},
            {"name": "part", "mesh": 2},
            {"name": "skinned A", "mesh": 0, "skin": 0},
            {"name": "skinned B", "mesh": 1, "skin": 1},
            {"name": "not in the scene", "mesh": 2},
        ],
        "meshes": [
            {"primitives": [prim(tri_a, Some(joints_a))]},
            {"primitives": [prim(tri_b, Some(joints_b))]},
            {"primitives": [prim(rigid, None)]},
        ],
        "skins": [
            {"joints": [0, 1], "inverseBindMatrices": ibms},
            {"joints": [0, 1], "inverseBindMatrices": ibms},
        ],
        "animations": [{"name": "bend", "samplers": [{"input": times, "output": turns}],
            "channels": [{"sampler": 0, "target": {"node": 1, "path": "rotation"}}]}],
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{"byteLength": bin.len()}],
    });
    aokit::mesh::io::glb_bytes(&json, &bin)
}

/// Rigid meshes hung under joints move with them, skins over the same joints share their
/// features, and a mesh node outside the scene is not part of the character.
#[test]
fn rigid_parts_and_several_skins_are_posed() {
    let c = Character::from_bytes(&rigid_parts_glb(), None).unwrap();
    assert_eq!(
        c.rest.vertex_count(),
        9,
        "two skinned triangles and one rigid part"
    );
    // Node order: the rigid part (node 2) first, then skinned A and B. Its rest positions are
    // in the world: J1 (x = 1) plus its local offsets.
    let rest: Vec<Vec3> = c.rest.positions[0..3].to_vec();
    assert!(
        rest[0].distance(Vec3::new(2.0, 0.0, 0.0)) < 1e-6,
        "{rest:?}"
    );
    assert!(
        rest[1].distance(Vec3::new(2.5, 0.0, 0.0)) < 1e-6,
        "{rest:?}"
    );
    // Posed at t = 1: J1 turned 90° about z carries the rigid part and skinned B.
    let posed = c.pose(&c.locals_at(0, 1.0));
    let turned = |p: Vec3| Vec3::new(1.0 - p.y, p.x - 1.0, p.z);
    for (k, want) in [
        (0, turned(Vec3::new(2.0, 0.0, 0.0))),
        (1, turned(Vec3::new(2.5, 0.0, 0.0))),
        (2, turned(Vec3::new(2.0, 0.5, 0.0))),
        (6, turned(Vec3::new(1.0, 0.0, 1.0))),
        (3, Vec3::ZERO),
    ] {
        assert!(
            posed.positions[k].distance(want) < 1e-5,
            "vertex {k}: {} against {want}",
            posed.positions[k]
        );
    }
    // Two skins over the same joints: J1's rotation is one feature block (9 numbers), not two;
    // J0 holds every weighted bone below it and is no feature. The rigid part's bone is not
    // animated itself and is no feature either.
    let f = pose_features(&c, &c.locals_at(0, 1.0), Encoding::Matrix);
    assert_eq!(f.len(), 9 + 1, "{f:?}");
}

/// The tube with a clip bending its joint from 0° to 120° over one second.
fn bending_tube() -> Character {
    use aokit::animated::skin::{Channel, Clip, Interpolation, Path3};
    let c = tube();
    let q = |deg: f32| glam::Vec4::from(Quat::from_rotation_z(deg.to_radians()));
    let clip = Clip {
        name: "bend".into(),
        start: 0.0,
        end: 1.0,
        channels: vec![Channel {
            node: 1,
            path: Path3::Rotation,
            interpolation: Interpolation::Linear,
            times: vec![0.0, 0.5, 1.0],
            values: vec![q(0.0), q(60.0), q(120.0)],
        }],
    };
    Character::from_parts(
        c.rest.clone(),
        c.vertex_joints.clone(),
        c.vertex_weights.clone(),
        c.parents.clone(),
        c.rest_locals.clone(),
        c.joints.clone(),
        c.inverse_bind.clone(),
        vec![clip],
    )
    .unwrap()
}

/// Training grows its set and picks its settings on held-back poses: the kept model is the
/// best of those tried, a setting the caller fixed is not searched, and the same inputs give
/// the same model.
#[test]
fn training_is_chosen_on_held_back_poses() {
    use aokit::animated::select::{grid_poses, offset_poses, select, Search, Silent};
    use aokit::animated::ReferenceStore;
    let c = bending_tube();
    let search = Search {
        clips: vec![0],
        frames: None,
        budget: 200,
        validation: 8,
        fixed: Params::new(),
        encoding: Encoding::Matrix,
    };
    let run = |search: &Search| {
        let mut training = ReferenceStore::open(&c, 64, 0, None).unwrap();
        let mut held = [
            ReferenceStore::open(&c, 32, 2, None).unwrap(),
            ReferenceStore::open(&c, 32, 3, None).unwrap(),
        ];
        select(&c, "linear", search, &mut training, &mut held, &Silent).unwrap()
    };
    let s = run(&search);
    let best = s
        .trials
        .iter()
        .map(|t| t.rmse)
        .fold(f64::INFINITY, f64::min);
    assert_eq!(s.rmse, best, "the kept model is the best tried");
    let sizes: Vec<u32> = s.trials.iter().map(|t| t.frames).collect();
    assert_eq!(sizes[0], 9, "{sizes:?}");
    assert!(
        sizes.iter().all(|f| [9, 17, 33, 65, 129].contains(f)),
        "{sizes:?}"
    );
    assert!(s.trials.iter().any(|t| t.params.given("ridge").is_some()));
    // The bend is smooth: a few dozen poses already predict unseen ones well.
    // The linear fit of a bend levels off near 0.031 (64-ray training poses); growth must stop
    // there, before the budget's 129 poses.
    assert!(s.rmse < 0.04, "{}", s.rmse);
    assert_eq!(s.stopped, "the held-back error stopped improving");
    assert!(!sizes.contains(&129), "{sizes:?}");
    assert!(s.floor > 0.0 && s.floor < s.rmse, "{} {}", s.floor, s.rmse);
    assert_eq!(s.file.poses.len(), s.frames as usize);
    // Deterministic.
    let again = run(&search);
    assert_eq!(again.rmse, s.rmse);
    assert_eq!(again.file.to_bytes(), s.file.to_bytes());
    // A fixed setting is not searched, and a fixed training set is not grown.
    let fixed = Search {
        frames: Some(17),
        fixed: Params::new().with("ridge", "1e-2"),
        ..search.clone()
    };
    let f = run(&fixed);
    assert_eq!(f.trials.len(), 1);
    assert_eq!(f.trials[0].params.given("ridge").unwrap(), "1e-2");
    assert_eq!((f.frames, f.file.poses.len()), (17, 17));
    // Held-back poses are never training poses, at any size tried.
    let held = offset_poses(&c, &[0], 8, 0.618034);
    for frames in [9, 17, 33, 65, 129, 257] {
        for p in grid_poses(&c, &[0], frames) {
            assert!(
                held.iter().all(|h| h.time != p.time),
                "{frames}: {}",
                p.time
            );
        }
    }
    // A budget under the smallest set is refused.
    let mut training = ReferenceStore::open(&c, 8, 0, None).unwrap();
    let mut held = [
        ReferenceStore::open(&c, 4, 2, None).unwrap(),
        ReferenceStore::open(&c, 4, 3, None).unwrap(),
    ];
    let small = Search {
        budget: 5,
        ..search.clone()
    };
    let e = select(&c, "linear", &small, &mut training, &mut held, &Silent)
        .err()
        .unwrap();
    assert!(e.message.contains("budget of 5"), "{}", e.message);
}

/// The held-back reference's noise is measured from its two independent halves.
#[test]
fn the_reference_noise_is_measured_from_two_halves() {
    use aokit::animated::select::merge_halves;
    let set = |v: Vec<f32>| PoseSet {
        poses: Vec::new(),
        features: Vec::new(),
        visibility: vec![v],
    };
    // Halves 0.5 ± e: the mean is 0.5, and its noise is e.
    let (m, floor) = merge_halves(set(vec![0.52, 0.47, 0.53]), &set(vec![0.48, 0.53, 0.47]));
    assert!(m.visibility[0].iter().all(|x| (x - 0.5).abs() < 1e-6));
    let want = ((0.02f64.powi(2) + 0.03f64.powi(2) + 0.03f64.powi(2)) / 3.0).sqrt();
    assert!((floor - want).abs() < 1e-6, "{floor} {want}");
}

/// Training that reuses what the searched settings do not change gives the same model as
/// training from nothing, also when a setting that the kept part depends on changes.
#[test]
fn reused_training_gives_the_same_model() {
    let c = tube();
    let angles: Vec<f32> = (0..24).map(|i| i as f32 * 5.0).collect();
    let set = tube_set(&c, &angles);
    let entry = model_entry("clustered").unwrap();
    let mut scratch = None;
    for p in [
        "clusters=1",
        "clusters=4,ridge=1e-1",
        "clusters=2,basis=3",
        "clusters=2,basis=3,components=4,min_spread=0.01",
        "clusters=4",
    ] {
        let params = Params::parse_list(p).unwrap();
        let fresh = (entry.train)(&set, &params).unwrap();
        let reused = (entry.train_reusing)(&set, &params, &mut scratch).unwrap();
        let bytes = |m: &dyn aokit::animated::PoseModel| {
            let mut b = Vec::new();
            m.write_body(&mut b);
            b
        };
        assert_eq!(bytes(fresh.as_ref()), bytes(reused.as_ref()), "{p}");
    }
}

/// A pose set of features `[x, y, 1]` and per-vertex visibility `ao(vertex, x, y)`.
fn synthetic_set(
    xy: &[(f32, f32)],
    vertices: usize,
    ao: impl Fn(usize, f32, f32) -> f32,
) -> PoseSet {
    PoseSet {
        poses: (0..xy.len())
            .map(|i| PoseRef {
                clip: "synthetic".into(),
                time: i as f32,
            })
            .collect(),
        features: xy.iter().map(|&(x, y)| vec![x, y, 1.0]).collect(),
        visibility: xy
            .iter()
            .map(|&(x, y)| (0..vertices).map(|v| ao(v, x, y)).collect())
            .collect(),
    }
}

fn rmse_at(model: &dyn aokit::animated::PoseModel, set: &PoseSet) -> f64 {
    let mut out = vec![0.0; model.vertices()];
    let mut worst = 0.0f64;
    for (x, truth) in set.features.iter().zip(&set.visibility) {
        model.evaluate_into(x, &mut out);
        let se: f64 = out
            .iter()
            .zip(truth)
            .map(|(a, b)| ((a - b) as f64).powi(2))
            .sum();
        worst = worst.max((se / out.len() as f64).sqrt());
    }
    worst
}

/// AO that bends with the pose (|x|) is beyond one linear map; pose clusters' corrections on
/// either side of the bend follow it.
#[test]
fn pose_clusters_correct_what_the_global_map_cannot_follow() {
    let ao = |v: usize, x: f32, _: f32| 0.5 + 0.04 * (v + 1) as f32 * x.abs();
    let train: Vec<(f32, f32)> = (0..=40).map(|i| (i as f32 / 20.0 - 1.0, 0.0)).collect();
    let held: Vec<(f32, f32)> = [-0.85, -0.55, 0.45, 0.75].map(|x| (x, 0.0)).to_vec();
    let (train, held) = (synthetic_set(&train, 12, ao), synthetic_set(&held, 12, ao));
    let entry = model_entry("clustered").unwrap();
    let fit = |p: &str| {
        let m = (entry.train)(&train, &Params::parse_list(p).unwrap()).unwrap();
        rmse_at(m.as_ref(), &held)
    };
    let global = fit("clusters=1,vertex_clusters=1,basis=2");
    let corrected = fit("clusters=2,vertex_clusters=1,basis=2");
    assert!(global > 0.05, "one linear map cannot follow |x|: {global}");
    assert!(
        corrected < 0.3 * global,
        "two pose clusters: {corrected} against the global map's {global}"
    );
}

/// A pose direction that barely varies over the training poses (here y, a thousandth of x's
/// spread) is fitted to the training AO's noise; at a pose where it varies more, the ridge
/// keeps that fit from being amplified (0.0018 here; whitened coordinates gave 0.26).
#[test]
fn faint_pose_directions_are_shrunk_not_amplified() {
    let noise = |v: usize, i: usize| {
        let h = (v as u64 * 7919 + i as u64 * 104729).wrapping_mul(0x9e37_79b9_7f4a_7c15);
        ((h >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 0.04
    };
    let xy: Vec<(f32, f32)> = (0..=40)
        .map(|i| (i as f32 / 20.0 - 1.0, 1e-4 * (noise(99, i) / 0.02)))
        .collect();
    // The training AO: linear in x, plus noise uncorrelated with y.
    let mut train = synthetic_set(&xy, 16, |v, x, _| 0.5 + 0.02 * v as f32 * x);
    for (i, vis) in train.visibility.iter_mut().enumerate() {
        for (v, a) in vis.iter_mut().enumerate() {
            *a += noise(v, i);
        }
    }
    let held: Vec<(f32, f32)> = [(-0.7, 3e-3), (0.2, -3e-3), (0.6, 3e-3)].to_vec();
    let held = synthetic_set(&held, 16, |v, x, _| 0.5 + 0.02 * v as f32 * x);
    let entry = model_entry("clustered").unwrap();
    let m = (entry.train)(&train, &Params::parse_list("vertex_clusters=2").unwrap()).unwrap();
    let e = rmse_at(m.as_ref(), &held);
    assert!(e < 0.02, "held-out RMSE {e}");
}

/// With two clips or more, every setting is also judged leaving each clip out (trained on the
/// others, judged on its held-back poses): of the models within a tenth of the least held-back
/// error the search keeps the one of least left-out error, and the left-out clip reads worse
/// than poses between the training poses.
#[test]
fn several_clips_are_also_judged_leaving_each_out() {
    use aokit::animated::select::{select, Search, Silent};
    use aokit::animated::ReferenceStore;
    let c = Character::load(&asset("Fox.glb")).unwrap();
    let search = Search {
        clips: vec![0, 1],
        frames: Some(9),
        budget: 1024,
        validation: 8,
        fixed: Params::new(),
        encoding: Encoding::Matrix,
    };
    let mut training = ReferenceStore::open(&c, 16, 0, None).unwrap();
    let mut held = [
        ReferenceStore::open(&c, 16, 2, None).unwrap(),
        ReferenceStore::open(&c, 16, 3, None).unwrap(),
    ];
    let s = select(&c, "linear", &search, &mut training, &mut held, &Silent).unwrap();
    assert!(
        s.trials.len() >= 4,
        "the ridge searched: {}",
        s.trials.len()
    );
    for t in &s.trials {
        let l = t.left_out.expect("two clips: a left-out error");
        assert!(l.is_finite() && l > t.rmse, "{t:?}");
    }
    let least = s
        .trials
        .iter()
        .map(|t| t.rmse)
        .fold(f64::INFINITY, f64::min);
    let band: Vec<_> = s.trials.iter().filter(|t| t.rmse <= least * 1.1).collect();
    let general = band
        .iter()
        .map(|t| t.left_out.unwrap())
        .fold(f64::INFINITY, f64::min);
    let kept = s.trials.iter().find(|t| t.params == s.params).unwrap();
    assert!(kept.rmse <= least * 1.1, "{} {least}", kept.rmse);
    assert_eq!(kept.left_out, Some(general), "the most general of the band");
    assert_eq!((s.rmse, s.left_out), (kept.rmse, kept.left_out));
    // One clip: no left-out error, the score is the held-back error.
    let one = Search {
        clips: vec![0],
        ..search
    };
    let s = select(&c, "linear", &one, &mut training, &mut held, &Silent).unwrap();
    assert!(s.left_out.is_none());
    assert!(s.trials.iter().all(|t| t.left_out.is_none()));
}
