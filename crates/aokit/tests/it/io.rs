//! Mesh I/O: each format read, written and read back; glTF node transforms; bad input.

use aokit::mesh::io::{load, load_bytes, write_gltf, write_ply, Format, ReferenceRoot};
use aokit::mesh::shapes::uv_sphere;
use aokit::ErrorKind;
use glam::Vec3;
use std::path::Path;

fn bunny_path() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/stanford-bunny.obj")
}

#[test]
fn bunny_obj_keeps_every_input_position_in_order() {
    let scene = load(&bunny_path()).unwrap();
    let m = scene.world_mesh();
    assert_eq!(m.vertex_count(), 35947);
    assert_eq!(m.triangles.len(), 69451);
    assert_eq!(scene.stats.unused_vertices, 1113);
    // The first `v` line of the file.
    assert_eq!(m.positions[0], Vec3::new(-0.037830, 0.127940, 0.004475));
}

#[test]
fn ply_round_trip_keeps_positions_faces_and_values() {
    let dir = tempfile::tempdir().unwrap();
    let m = load(&bunny_path()).unwrap().world_mesh();
    let values: Vec<f32> = (0..m.vertex_count())
        .map(|i| (i % 101) as f32 / 100.0)
        .collect();
    let path = dir.path().join("b.ply");
    write_ply(&path, &m, &values).unwrap();
    let back = load(&path).unwrap().world_mesh();
    assert_eq!(back.positions, m.positions);
    assert_eq!(back.triangles, m.triangles);
    // The visibility property and the grey colours, read with the PLY crate directly.
    let mut f = std::fs::File::open(&path).unwrap();
    let ply = ply_rs_bw::parser::Parser::<ply_rs_bw::ply::DefaultElement>::new()
        .read_ply(&mut f)
        .unwrap();
    let verts = &ply.payload["vertex"];
    for i in [0usize, 17, 35946] {
        assert_eq!(verts[i]["visibility"].to_f32_lossy().unwrap(), values[i]);
        // The colours are sRGB-encoded (as Blender decodes 8-bit vertex colours).
        let grey = verts[i]["red"].to_u8_color_lossy().unwrap() as f64 / 255.0;
        let v = values[i] as f64;
        let srgb = if v <= 0.0031308 {
            12.92 * v
        } else {
            1.055 * v.powf(1.0 / 2.4) - 0.055
        };
        assert!((grey - srgb).abs() <= 0.5 / 255.0 + 1e-9, "{v}: {grey}");
    }
}

/// Linear visibility 0.5 is written as sRGB 188, not 128 (which Blender shows as 0.21).
#[test]
fn ply_colours_are_srgb_and_the_floats_linear() {
    let dir = tempfile::tempdir().unwrap();
    let m = uv_sphere(Vec3::ZERO, 1.0, 2, 3);
    let n = m.vertex_count();
    let values: Vec<f32> = (0..n).map(|i| [0.0, 0.001, 0.5, 1.0][i % 4]).collect();
    let path = dir.path().join("c.ply");
    write_ply(&path, &m, &values).unwrap();
    let mut f = std::fs::File::open(&path).unwrap();
    let ply = ply_rs_bw::parser::Parser::<ply_rs_bw::ply::DefaultElement>::new()
        .read_ply(&mut f)
        .unwrap();
    let verts = &ply.payload["vertex"];
    for (i, want) in [0u8, 3, 188, 255].into_iter().enumerate() {
        assert_eq!(verts[i]["red"].to_u8_color_lossy().unwrap(), want);
        assert_eq!(verts[i]["visibility"].to_f32_lossy().unwrap(), values[i]);
    }
}

#[test]
fn ascii_ply_with_quads_and_normals() {
    let src = b"ply\nformat ascii 1.0\nelement vertex 5\nproperty float x\nproperty float y\nproperty float z\nproperty float nx\nproperty float ny\nproperty float nz\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0 0 0 2\n1 0 0 0 0 1\n1 1 0 0 0 1\n0 1 0 0 0 1\n5 5 5 0 1 0\n4 0 1 2 3\n";
    let scene = load_bytes(src, Format::Ply, None).unwrap();
    let m = scene.world_mesh();
    assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3]]);
    assert_eq!(scene.stats.polygons_triangulated, 1);
    assert_eq!(scene.stats.unused_vertices, 1);
    assert_eq!(m.normals[0], Vec3::Z);
    assert!(scene.stats.normals_from_file);
}

/// Triangle strips (Turk's `tristrips` element, as in the Stanford scans): `-1` restarts, every
/// second triangle is flipped to keep the winding, joints with a repeated corner are dropped; the
/// same surface as faces gives the same reference AO.
#[test]
fn ply_tristrips_are_read_as_their_triangles() {
    let header = "ply\nformat ascii 1.0\nelement vertex 6\nproperty float x\nproperty float y\nproperty float z\n";
    let verts = "0 0 0\n1 0 0\n0 1 0\n1 1 0\n0 2 1\n1 2 1\n";
    // Two strips in one list (a restart), then a joint (3 3) turning nothing.
    let strips = format!(
        "{header}element tristrips 1\nproperty list int int vertex_indices\nend_header\n{verts}9 0 1 2 3 -1 2 3 4 5\n"
    );
    let scene = load_bytes(strips.as_bytes(), Format::Ply, None).unwrap();
    let m = scene.world_mesh();
    assert_eq!(
        m.triangles,
        vec![[0, 1, 2], [2, 1, 3], [2, 3, 4], [4, 3, 5]]
    );
    for t in &m.triangles {
        let [a, b, c] = t.map(|i| m.positions[i as usize]);
        assert!(
            (b - a).cross(c - a).z > 0.0,
            "{t:?} keeps the strip's winding"
        );
    }
    let joint = format!(
        "{header}element tristrips 1\nproperty list int int vertex_indices\nend_header\n{verts}7 0 1 2 3 3 4 5\n"
    );
    let j = load_bytes(joint.as_bytes(), Format::Ply, None)
        .unwrap()
        .world_mesh();
    assert!(j
        .triangles
        .iter()
        .all(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2]));

    // The same ribbon as faces, with a wall over it: identical reference AO.
    let faces = format!(
        "{header}element face 4\nproperty list uchar int vertex_indices\nend_header\n{verts}3 0 1 2\n3 2 1 3\n3 2 3 4\n3 4 3 5\n"
    );
    let f = load_bytes(faces.as_bytes(), Format::Ply, None).unwrap();
    let run = |scene: &aokit::scene::Scene| {
        let method = aokit::registry::create(
            "reference",
            &aokit::method::Params::new().with("samples", 64),
        )
        .unwrap();
        let mut method = method.prepare(scene).unwrap();
        method
            .evaluate(
                &aokit::method::Receivers::Vertices,
                &aokit::method::no_progress,
            )
            .unwrap()
            .visibility
    };
    assert_eq!(run(&scene), run(&f));

    let bad = format!(
        "{header}element tristrips 1\nproperty list int int vertex_indices\nend_header\n{verts}4 0 1 -2 3\n"
    );
    let e = load_bytes(bad.as_bytes(), Format::Ply, None).unwrap_err();
    assert!(e.message.contains("tristrips 0 has an index -2"), "{e}");
    let edges = format!(
        "{header}element edge 2\nproperty int vertex1\nproperty int vertex2\nend_header\n{verts}0 1\n1 2\n"
    );
    let e = load_bytes(edges.as_bytes(), Format::Ply, None).unwrap_err();
    assert!(e.message.contains("the file holds: edge (2)"), "{e}");
}

#[test]
fn gltf_and_glb_round_trip_with_colours() {
    let dir = tempfile::tempdir().unwrap();
    let m = uv_sphere(Vec3::new(1.0, 2.0, 3.0), 0.5, 8, 16);
    let values: Vec<f32> = (0..m.vertex_count())
        .map(|i| (i % 7) as f32 / 6.0)
        .collect();
    for name in ["s.glb", "s.gltf"] {
        let path = dir.path().join(name);
        write_gltf(&path, &m, &values).unwrap();
        let back = load(&path).unwrap().world_mesh();
        assert_eq!(back.positions, m.positions, "{name}");
        assert_eq!(back.triangles, m.triangles, "{name}");
        // A second reader: the gltf crate's own importer, reading COLOR_0.
        let (doc, buffers, _) = gltf::import(&path).unwrap();
        let prim = doc.meshes().next().unwrap().primitives().next().unwrap();
        let reader = prim.reader(|b| Some(&buffers[b.index()].0[..]));
        let colours: Vec<[f32; 3]> = reader.read_colors(0).unwrap().into_rgb_f32().collect();
        assert_eq!(colours.len(), values.len());
        assert!(colours
            .iter()
            .zip(&values)
            .all(|(c, &v)| c[0] == v && c[1] == v && c[2] == v));
    }
}

/// A glTF scene with two nodes sharing one mesh: one translated, one a child scaled ×2 under
/// a rotated parent. Positions come out transformed, one instance per node, in walk order.
#[test]
fn gltf_node_transforms_are_applied() {
    use base64::Engine;
    let positions: [f32; 9] = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0];
    let mut bin: Vec<u8> = positions.iter().flat_map(|v| v.to_le_bytes()).collect();
    bin.extend([0u16, 1, 2].iter().flat_map(|v| v.to_le_bytes()));
    bin.extend([0u8, 0]);
    let json = serde_json::json!({
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0, 1]}],
        "nodes": [
            {"mesh": 0, "translation": [10.0, 0.0, 0.0]},
            {"rotation": [0.0, 0.0, std::f64::consts::FRAC_1_SQRT_2, std::f64::consts::FRAC_1_SQRT_2], "children": [2]},
            {"mesh": 0, "scale": [2.0, 2.0, 2.0]}
        ],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3", "min": [0.0, 0.0, 0.0], "max": [1.0, 1.0, 0.0]},
            {"bufferView": 1, "componentType": 5123, "count": 3, "type": "SCALAR"}
        ],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 36}, {"buffer": 0, "byteOffset": 36, "byteLength": 6}],
        "buffers": [{"byteLength": bin.len(), "uri": format!("data:application/octet-stream;base64,{}", base64::engine::general_purpose::STANDARD.encode(&bin))}]
    });
    let scene = load_bytes(json.to_string().as_bytes(), Format::Gltf, None).unwrap();
    assert_eq!(scene.instances().len(), 2);
    let m = scene.world_mesh();
    assert_eq!(m.vertex_count(), 6);
    assert!((m.positions[1] - Vec3::new(11.0, 0.0, 0.0)).length() < 1e-6);
    // Rotated 90° about z, scaled 2: (1,0,0) → (0,2,0).
    assert!(
        (m.positions[4] - Vec3::new(0.0, 2.0, 0.0)).length() < 1e-5,
        "{}",
        m.positions[4]
    );
    assert!((m.normals[3] - Vec3::Z).length() < 1e-5);
}

#[test]
fn bad_input_gives_one_line_errors_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let cases: &[(&str, &[u8], &str)] = &[
        ("bad.obj", b"v 0 0 0\nv 1 zero 0\n", "line 2"),
        ("range.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n", "line 4: a face references vertex 4"),
        ("nan.obj", b"v 0 0 0\nv 1 0 nan\nv 0 1 0\nf 1 2 3\n", "line 2: vertex 2 has a non-finite"),
        ("inf.obj", b"v 0 0 inf\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "non-finite"),
        ("nofaces.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\n", "no faces"),
        ("degenerate.obj", b"v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n", "degenerate"),
        ("empty.obj", b"", "no vertices"),
        ("trunc.ply", b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n\0\0\0\0\0\0", "PLY"),
        ("range.ply", b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n", "vertex 3"),
        // A binary line in a header is shown as printable characters, not echoed raw.
        ("binary.ply", b"ply\nformat ascii 1.0\n\x01\x1b[2J\xff\n", "cannot read '??[2J?'"),
        // Faces read from the wrong place when the counts are wrong: the message says so.
        ("counts.ply", b"ply\nformat binary_little_endian 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n\0\0\0\0\0\0\0\0\0\0\0\0\0\0\x80\x3f\0\0\0\0\0\0\0\0\0\0\0\0\x80\x3f\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0", "element counts do not match"),
        ("tiny.obj", b"v 0 0 0\nv 1e-12 0 0\nv 0 1e-12 0\nf 1 2 3\n", "spans only 1e-12 units"),
        ("garbage.glb", b"glTF\x02\0\0\0\xff\xff", "glTF"),
        ("garbage.gltf", b"{\"asset\": 5}", "glTF"),
        ("mesh.xyz", b"1 2 3", "unknown extension"),
    ];
    for (name, bytes, needle) in cases {
        let path = dir.path().join(name);
        std::fs::write(&path, bytes).unwrap();
        let e = load(&path).unwrap_err();
        let text = e.to_string();
        assert!(
            text.starts_with(&path.display().to_string()),
            "{name}: {text}"
        );
        assert!(text.contains(needle), "{name}: {text}");
        assert!(!text.contains('\n'), "{name}: {text}");
    }
    let e = load(&dir.path().join("missing.obj")).unwrap_err();
    assert_eq!(e.kind, ErrorKind::Io);
    assert!(e.to_string().ends_with("missing.obj: no such file"), "{e}");
}

#[test]
fn failed_writes_leave_nothing_behind() {
    let dir = tempfile::tempdir().unwrap();
    let m = uv_sphere(Vec3::ZERO, 1.0, 4, 8);
    let nan = vec![f32::NAN; m.vertex_count()];
    assert!(write_ply(&dir.path().join("x.ply"), &m, &nan).is_err());
    assert!(write_gltf(&dir.path().join("x.glb"), &m, &nan).is_err());
    assert!(write_ply(
        &dir.path().join("no/such/dir/x.ply"),
        &m,
        &vec![1.0; m.vertex_count()]
    )
    .is_err());
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}

/// A `.gltf` whose buffer lives in a separate `.bin` beside it; and a missing `.bin` is an error
/// naming the `.gltf`.
#[test]
fn gltf_with_an_external_bin() {
    use base64::Engine;
    let dir = tempfile::tempdir().unwrap();
    let m = uv_sphere(Vec3::ZERO, 1.0, 6, 12);
    let embedded = dir.path().join("e.gltf");
    write_gltf(&embedded, &m, &vec![0.5; m.vertex_count()]).unwrap();
    let mut json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&embedded).unwrap()).unwrap();
    let uri = json["buffers"][0]["uri"].as_str().unwrap().to_string();
    let bin = base64::engine::general_purpose::STANDARD
        .decode(uri.split(',').nth(1).unwrap())
        .unwrap();
    std::fs::write(dir.path().join("x.bin"), &bin).unwrap();
    json["buffers"][0]["uri"] = "x.bin".into();
    let external = dir.path().join("x.gltf");
    std::fs::write(&external, serde_json::to_vec(&json).unwrap()).unwrap();
    let back = load(&external).unwrap().world_mesh();
    assert_eq!(back.positions, m.positions);
    std::fs::remove_file(dir.path().join("x.bin")).unwrap();
    let e = load(&external).unwrap_err().to_string();
    assert!(
        e.starts_with(&external.display().to_string()) && e.contains("buffer"),
        "{e}"
    );
}

/// No writer puts a non-finite position or normal into a file (a GLB got `max: [null, ...]`).
#[test]
fn writers_refuse_non_finite_geometry() {
    use aokit::mesh::io::{write_gltf_rgb, write_ply_rgb, write_textured_glb};
    let dir = tempfile::tempdir().unwrap();
    let good = uv_sphere(Vec3::ZERO, 1.0, 4, 8);
    let n = good.vertex_count();
    let mut bad_position = good.clone();
    bad_position.positions[3].y = f32::INFINITY;
    let mut bad_normal = good.clone();
    bad_normal.normals[5].x = f32::NAN;
    for (m, needle) in [
        (&bad_position, "vertex 3: its position (0, inf"),
        (&bad_normal, "vertex 5: its normal (NaN"),
    ] {
        let mut textured = m.clone();
        textured.corner_uvs = Some(vec![[glam::Vec2::ZERO; 3]; m.triangles.len()]);
        let results = [
            write_ply(&dir.path().join("x.ply"), m, &vec![0.5; n]),
            write_ply_rgb(&dir.path().join("x.ply"), m, &vec![Vec3::ONE; n]),
            write_gltf(&dir.path().join("x.glb"), m, &vec![0.5; n]),
            write_gltf(&dir.path().join("x.gltf"), m, &vec![0.5; n]),
            write_gltf_rgb(&dir.path().join("x.glb"), m, &vec![Vec3::ONE; n]),
            write_textured_glb(&dir.path().join("t.glb"), &textured, b"png", false),
        ];
        for (k, r) in results.into_iter().enumerate() {
            let e = r.unwrap_err().to_string();
            assert!(
                e.contains(needle) && e.contains("not finite"),
                "writer {k}: {e}"
            );
        }
    }
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}

/// The `gltf` crate's validation indexes a POSITION accessor it has not checked: a file naming
/// accessor 99 of none panicked inside `Gltf::from_slice` (found by tests/fuzz.rs). Both readers
/// answer with an error.
#[test]
fn an_out_of_range_position_accessor_is_an_error_in_both_readers() {
    let json = br#"{"asset":{"version":"2.0"},"meshes":[{"primitives":[{"attributes":{"POSITION":99}}]}],"nodes":[{"mesh":0}],"scenes":[{"nodes":[0]}],"scene":0}"#;
    let mut j = json.to_vec();
    while !j.len().is_multiple_of(4) {
        j.push(b' ');
    }
    let mut glb = b"glTF".to_vec();
    glb.extend_from_slice(&2u32.to_le_bytes());
    glb.extend_from_slice(&(20 + j.len() as u32).to_le_bytes());
    glb.extend_from_slice(&(j.len() as u32).to_le_bytes());
    glb.extend_from_slice(b"JSON");
    glb.extend_from_slice(&j);
    let e = aokit::mesh::io::load_bytes(&glb, aokit::mesh::io::Format::Glb, None).unwrap_err();
    assert!(!e.message.contains('\n'), "{}", e.message);
    let e = aokit::animated::skin::Character::from_bytes(&glb, None).unwrap_err();
    assert!(
        e.message.contains("malformed") || e.message.contains("accessor"),
        "{}",
        e.message
    );
}

/// glTF node extras `{"aokit": {"occluder": false}}` make a node's meshes, and its descendants'
/// unless they say otherwise, receivers only; malformed or unknown flags are refused by name.
#[test]
fn gltf_node_extras_mark_receivers_only() {
    let tri: Vec<u8> = [0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0]
        .iter()
        .flat_map(|x| x.to_le_bytes())
        .collect();
    let uri = format!(
        "data:application/octet-stream;base64,{}",
        base64::Engine::encode(&base64::engine::general_purpose::STANDARD, &tri)
    );
    let doc = |ground_extras: &str| {
        format!(
            r#"{{"asset": {{"version": "2.0"}}, "scene": 0,
            "scenes": [{{"nodes": [0, 3]}}],
            "nodes": [
              {{"name": "ground", "mesh": 0, "children": [1, 2], "extras": {ground_extras}}},
              {{"name": "decal", "mesh": 0, "translation": [0, 1, 0]}},
              {{"name": "post", "mesh": 0, "translation": [0, 2, 0], "extras": {{"aokit": {{"occluder": true}}}}}},
              {{"name": "statue", "mesh": 0, "translation": [0, 3, 0], "extras": {{"author": "someone"}}}}
            ],
            "meshes": [{{"primitives": [{{"attributes": {{"POSITION": 0}}}}]}}],
            "buffers": [{{"byteLength": 36, "uri": "{uri}"}}],
            "bufferViews": [{{"buffer": 0, "byteLength": 36}}],
            "accessors": [{{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
              "min": [0, 0, 0], "max": [1, 0, 1]}}]}}"#
        )
    };
    let scene = load_bytes(
        doc(r#"{"aokit": {"occluder": false}}"#).as_bytes(),
        Format::Gltf,
        None,
    )
    .unwrap();
    let flags: Vec<(&str, bool)> = scene
        .instances()
        .iter()
        .map(|i| (i.name.as_str(), i.occluder))
        .collect();
    assert_eq!(
        flags,
        [
            ("ground/0", false),
            ("decal/0", false),
            ("post/0", true),
            ("statue/0", true)
        ]
    );
    // receiver: false the same way, independent of occluder.
    let scene = load_bytes(
        doc(r#"{"aokit": {"receiver": false}}"#).as_bytes(),
        Format::Gltf,
        None,
    )
    .unwrap();
    let flags: Vec<(bool, bool)> = scene
        .instances()
        .iter()
        .map(|i| (i.occluder, i.receiver))
        .collect();
    assert_eq!(
        flags,
        [(true, false), (true, false), (true, false), (true, true)]
    );
    for (extras, needle) in [
        (
            r#"{"aokit": {"occluder": "no"}}"#,
            "aokit.occluder must be true or false",
        ),
        (
            r#"{"aokit": {"receiver": 0}}"#,
            "aokit.receiver must be true or false",
        ),
        (
            r#"{"aokit": {"shadow": false}}"#,
            "unknown key 'aokit.shadow'",
        ),
        (r#"{"aokit": 1}"#, "'aokit' must be an object"),
    ] {
        let e = load_bytes(doc(extras).as_bytes(), Format::Gltf, None).unwrap_err();
        assert!(e.message.contains("node 0 extras"), "{e}");
        assert!(e.message.contains(needle), "{e}");
    }
}

/// The header count behind `--max-memory`'s check before a load: a PLY's faces, a GLB's
/// triangles over its nodes; `None` for OBJ and for headers cut short (17 bytes of a GLB used
/// to index past its end), leaving the error to the reader.
#[test]
fn declared_triangles_come_from_headers_alone() {
    use aokit::mesh::io::declared_triangles;
    let dir = tempfile::tempdir().unwrap();
    let m = load(&bunny_path()).unwrap().world_mesh();
    let ply = dir.path().join("b.ply");
    write_ply(&ply, &m, &vec![1.0; m.vertex_count()]).unwrap();
    assert_eq!(declared_triangles(&ply).unwrap(), Some(69451));
    let glb = dir.path().join("b.glb");
    write_gltf(&glb, &m, &vec![1.0; m.vertex_count()]).unwrap();
    assert_eq!(declared_triangles(&glb).unwrap(), Some(69451));
    assert_eq!(declared_triangles(&bunny_path()).unwrap(), None);
    let bytes = std::fs::read(&glb).unwrap();
    for cut in [0, 12, 17, 19, 24] {
        let short = dir.path().join(format!("cut{cut}.glb"));
        std::fs::write(&short, &bytes[..cut]).unwrap();
        assert_eq!(declared_triangles(&short).unwrap(), None, "cut at {cut}");
    }
}

/// A textured two-triangle asset whose JSON uses what real exports carry and the `gltf` crate
/// has no type for: several `KHR_materials_*` extensions, `KHR_texture_transform`, a vendor
/// extension on the root, a node and a material, extras everywhere, integers where floats could
/// be, and no member that has a default (no `alphaMode`, `doubleSided`, sampler wraps).
fn extension_rich_gltf() -> serde_json::Value {
    let floats: Vec<f32> = [
        [0.0f32, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 0.0, 1.0],
        [0.0, 0.0, 1.0],
    ]
    .iter()
    .flatten()
    .copied()
    .chain([0.0f32, 0.0, 1.0, 0.0, 1.0, 1.0, 0.0, 1.0])
    .collect();
    let mut bin: Vec<u8> = floats.iter().flat_map(|x| x.to_le_bytes()).collect();
    bin.extend([0u16, 1, 2, 0, 2, 3].iter().flat_map(|i| i.to_le_bytes()));
    let b64 =
        |bytes: &[u8]| base64::Engine::encode(&base64::engine::general_purpose::STANDARD, bytes);
    let png = aokit::mesh::io::encode_png_gray8(2, 2, &[0.2, 0.4, 0.6, 0.8]).unwrap();
    serde_json::json!({
        "asset": {"version": "2.0", "generator": "a vendor exporter", "copyright": "CC0",
                  "extras": {"pipeline": {"revision": 7}}},
        "extensionsUsed": ["KHR_materials_specular", "KHR_materials_ior", "KHR_materials_clearcoat",
                           "KHR_texture_transform", "VENDOR_sparkle"],
        "extensionsRequired": ["KHR_texture_transform"],
        "extensions": {"VENDOR_sparkle": {"intensity": 3, "tags": ["a", "b"]}},
        "extras": {"scene_id": 42},
        "scene": 0,
        "scenes": [{"name": "main", "nodes": [0], "extras": {"lit": true}}],
        "nodes": [{"name": "floor", "mesh": 0, "translation": [0, 1, 0],
                   "extensions": {"VENDOR_sparkle": {"on": 1}}, "extras": {"lod": 0}}],
        "meshes": [{"name": "quad", "extras": {"source": "scan 12"},
                    "primitives": [{"attributes": {"POSITION": 0, "TEXCOORD_0": 1}, "indices": 2,
                                    "material": 0, "extras": {"part": "top"}}]}],
        "materials": [{
            "name": "painted",
            "pbrMetallicRoughness": {
                "baseColorFactor": [1, 0.5, 0.25, 1],
                "baseColorTexture": {"index": 0, "extensions": {"KHR_texture_transform":
                    {"offset": [0, 0.5], "scale": [2, 2], "rotation": 0}}},
                "metallicFactor": 0
            },
            "extensions": {
                "KHR_materials_specular": {"specularFactor": 0.3, "specularColorFactor": [1, 0.9, 0.8]},
                "KHR_materials_ior": {"ior": 1.45},
                "KHR_materials_clearcoat": {"clearcoatFactor": 1, "clearcoatRoughnessFactor": 0.125},
                "VENDOR_sparkle": {"density": 12}
            },
            "extras": {"shader": "car paint"}
        }],
        "textures": [{"source": 0, "sampler": 0, "extras": {"kind": "albedo"}}],
        "samplers": [{"magFilter": 9728}],
        "images": [{"name": "albedo", "uri": format!("data:image/png;base64,{}", b64(&png))}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3",
             "min": [0, 0, 0], "max": [1, 0, 1], "name": "positions"},
            {"bufferView": 0, "byteOffset": 48, "componentType": 5126, "count": 4, "type": "VEC2"},
            {"bufferView": 1, "componentType": 5123, "count": 6, "type": "SCALAR"}
        ],
        "bufferViews": [{"buffer": 0, "byteLength": 80}, {"buffer": 0, "byteOffset": 80, "byteLength": 12}],
        "buffers": [{"byteLength": bin.len(), "uri": format!("data:application/octet-stream;base64,{}", b64(&bin))}]
    })
}

/// The JSON of a written `.gltf` or `.glb`.
fn written_json(path: &Path) -> serde_json::Value {
    let bytes = std::fs::read(path).unwrap();
    if bytes.starts_with(b"glTF") {
        let n = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
        serde_json::from_slice(&bytes[20..20 + n]).unwrap()
    } else {
        serde_json::from_slice(&bytes).unwrap()
    }
}

/// Asserts that `out` holds every member of `input` verbatim (parsed JSON, so integers stay
/// integers), allowing only what a bake changes: the buffers and views (merged), images by URI
/// (embedded), arrays aokit appends to, the added vertex attribute and the occlusion texture.
fn assert_kept(input: &serde_json::Value, out: &serde_json::Value, what: &str) {
    for (key, value) in input.as_object().unwrap() {
        let got = &out[key];
        match key.as_str() {
            "buffers" | "bufferViews" => {}
            "accessors" | "samplers" | "textures" => {
                let (a, b) = (value.as_array().unwrap(), got.as_array().unwrap());
                assert_eq!(&b[..a.len()], &a[..], "{what}: {key} changed");
            }
            "images" => {
                for (i, image) in value.as_array().unwrap().iter().enumerate() {
                    let mut expected = image.clone();
                    expected.as_object_mut().unwrap().remove("uri");
                    let mut kept = got[i].clone();
                    for embedded in ["bufferView", "mimeType"] {
                        kept.as_object_mut().unwrap().remove(embedded);
                    }
                    assert_eq!(kept, expected, "{what}: image {i} changed");
                }
            }
            "meshes" => {
                let mut kept = got.clone();
                for prim in kept[0]["primitives"].as_array_mut().unwrap() {
                    let attrs = prim["attributes"].as_object_mut().unwrap();
                    attrs.retain(|k, _| !(k == "COLOR_0" || k == "_AO"));
                }
                assert_eq!(&kept, value, "{what}: meshes changed");
            }
            "materials" => {
                let mut kept = got.clone();
                for m in kept.as_array_mut().unwrap() {
                    m.as_object_mut().unwrap().remove("occlusionTexture");
                }
                assert_eq!(&kept, value, "{what}: materials changed");
            }
            _ => assert_eq!(got, value, "{what}: '{key}' changed"),
        }
    }
    // Nothing the input left to its default was written out.
    let material = out["materials"][0].as_object().unwrap();
    for default in ["alphaMode", "doubleSided", "emissiveFactor", "alphaCutoff"] {
        assert!(!material.contains_key(default), "{what}: added {default}");
    }
    let sampler = out["samplers"][0].as_object().unwrap();
    assert!(
        !sampler.contains_key("wrapS") && !sampler.contains_key("wrapT"),
        "{what}: added wraps"
    );
    assert!(
        out.get("animations").is_none() && out.get("skins").is_none(),
        "{what}: added arrays"
    );
}

/// Vertex and texture bakes of a glTF keep every extension, extra and value they do not change
/// (the typed `gltf` model used to write `"extensions": {}` for `KHR_materials_specular` and
/// `KHR_materials_ior` while `extensionsUsed` still listed them).
#[test]
fn gltf_rewrites_keep_extensions_extras_and_values_verbatim() {
    use aokit::mesh::io::{add_occlusion_texture, add_vertex_occlusion, VertexValues};
    let dir = tempfile::tempdir().unwrap();
    let input_json = extension_rich_gltf();
    let input = dir.path().join("asset.gltf");
    std::fs::write(&input, serde_json::to_vec_pretty(&input_json).unwrap()).unwrap();
    let glb = dir.path().join("asset-in.glb");
    std::fs::write(&glb, aokit::mesh::io::glb_bytes(&input_json, &[])).unwrap();
    for (source, out_name) in [(&input, "vertex.gltf"), (&glb, "vertex.glb")] {
        let out = dir.path().join(out_name);
        let summary = add_vertex_occlusion(
            source,
            &out,
            VertexValues::Grey(&[0.5, 0.6, 0.7, 0.8]),
            None,
            &ReferenceRoot::default(),
        )
        .unwrap();
        assert_eq!(summary.primitives, 1);
        let written = written_json(&out);
        assert_kept(&input_json, &written, out_name);
        assert!(written["meshes"][0]["primitives"][0]["attributes"]["COLOR_0"].is_u64());
        // And the result still loads, with the values in place.
        let scene = load(&out).unwrap();
        assert_eq!(scene.world_mesh().positions.len(), 4);
    }
    let out = dir.path().join("texture.glb");
    let ao = vec![0.75f32; 16];
    let summary =
        add_occlusion_texture(&input, &out, &ao, 4, 0, true, &ReferenceRoot::default()).unwrap();
    assert_eq!(summary.materials, 1);
    let written = written_json(&out);
    assert_kept(&input_json, &written, "texture.glb");
    let occlusion = &written["materials"][0]["occlusionTexture"];
    assert!(occlusion["index"].as_u64().unwrap() >= 1, "{occlusion}");
    load(&out).unwrap();
}

/// A triangle's 36 bytes of positions, and a `.gltf` whose buffer and image URIs are given.
fn gltf_referring_to(buffer_uri: &str, image_uri: Option<&str>) -> Vec<u8> {
    let mut j = serde_json::json!({
        "asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
        "buffers": [{"byteLength": 36, "uri": buffer_uri}],
        "bufferViews": [{"buffer": 0, "byteLength": 36}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
                       "min": [0, 0, 0], "max": [1, 1, 0]}]
    });
    if let Some(uri) = image_uri {
        j["images"] = serde_json::json!([{"uri": uri}]);
    }
    serde_json::to_vec(&j).unwrap()
}

fn triangle_bytes() -> Vec<u8> {
    [0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]
        .iter()
        .flat_map(|x| x.to_le_bytes())
        .collect()
}

/// Buffer and image URIs resolve inside the folder above the asset's own (so `../textures/`
/// is read), and nothing outside it is read: traversal, absolute paths, `file:` URIs,
/// percent-encoded `..`, and symbolic links out of the root are refused with a message that
/// names the reference, not the target's size or whether it exists. `Anywhere` reads them.
#[test]
fn references_stay_inside_their_root() {
    use aokit::mesh::io::{load_with, LoadOptions};
    let top = tempfile::tempdir().unwrap();
    // top/outside/secret.bin (outside), top/project/{bin,textures}/ and top/project/gltf/x.gltf.
    let outside = top.path().join("outside");
    let project = top.path().join("project");
    for d in [
        &outside,
        &project.join("bin"),
        &project.join("gltf"),
        &project.join("textures"),
    ] {
        std::fs::create_dir_all(d).unwrap();
    }
    std::fs::write(outside.join("secret.bin"), triangle_bytes()).unwrap();
    std::fs::write(project.join("bin/mesh.bin"), triangle_bytes()).unwrap();
    std::fs::write(project.join("gltf/mesh.bin"), triangle_bytes()).unwrap();
    std::os::unix::fs::symlink(outside.join("secret.bin"), project.join("bin/link.bin")).unwrap();
    std::os::unix::fs::symlink(&outside, project.join("bin/out")).unwrap();
    std::os::unix::fs::symlink(outside.join("none.bin"), project.join("bin/dangling.bin")).unwrap();
    let asset = project.join("gltf/x.gltf");
    let load_as = |uri: &str, root: ReferenceRoot| {
        std::fs::write(&asset, gltf_referring_to(uri, None)).unwrap();
        load_with(
            &asset,
            &LoadOptions {
                root,
                ..Default::default()
            },
        )
    };
    let secret = outside.join("secret.bin");
    let absolute = secret.display().to_string();
    let readable = [
        "mesh.bin".to_string(),
        "./mesh.bin".to_string(),
        "../bin/mesh.bin".to_string(),
        "%2e%2e/bin/mesh.bin".to_string(),
        format!("file://{}", project.join("bin/mesh.bin").display()),
    ];
    for uri in &readable {
        let scene = load_as(uri, ReferenceRoot::default()).unwrap_or_else(|e| panic!("{uri}: {e}"));
        assert_eq!(scene.world_mesh().positions.len(), 3, "{uri}");
    }
    let refused = [
        "../../outside/secret.bin".to_string(),
        "%2e%2e/%2E%2E/outside/secret.bin".to_string(),
        "..%2f..%2foutside%2fsecret.bin".to_string(),
        absolute.clone(),
        format!("file://{absolute}"),
        format!("file:{absolute}"),
        "../bin/link.bin".to_string(),
        "../bin/out/secret.bin".to_string(),
        "../bin/dangling.bin".to_string(),
        "../../outside/none.bin".to_string(),
        "/etc/hostname".to_string(),
        "../../../../../../../../etc/hostname".to_string(),
    ];
    for uri in &refused {
        let e = load_as(uri, ReferenceRoot::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("x.gltf") && e.contains("buffer 0"), "{uri}: {e}");
        assert!(
            e.contains(&format!("'{uri}' is not a file inside")),
            "{uri}: {e}"
        );
        assert!(e.contains("--allow-outside-root"), "{uri}: {e}");
        // Nothing of the target: neither its size nor whether it exists.
        assert!(
            !e.contains("bytes") && !e.contains("no such") && !e.contains("36"),
            "{uri}: {e}"
        );
        assert!(
            !e.contains("secret.bin'") || e.contains(&format!("'{uri}'")),
            "{uri}: {e}"
        );
    }
    // Missing and present targets outside read the same message.
    let message = |uri: &str| {
        load_as(uri, ReferenceRoot::default())
            .unwrap_err()
            .to_string()
    };
    assert_eq!(
        message("../../outside/secret.bin").replace("secret", "X"),
        message("../../outside/none.bin").replace("none", "X")
    );
    // A missing file inside the root is said to be missing.
    let e = load_as("../bin/none.bin", ReferenceRoot::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("no such file"), "{e}");
    // The opt-out reads what the default refuses; a folder root refuses what lies above it.
    for uri in [
        "../../outside/secret.bin",
        absolute.as_str(),
        "../bin/link.bin",
    ] {
        let scene = load_as(uri, ReferenceRoot::Anywhere).unwrap_or_else(|e| panic!("{uri}: {e}"));
        assert_eq!(scene.world_mesh().positions.len(), 3);
    }
    let batch_root = ReferenceRoot::Folder(project.join("gltf"));
    assert!(load_as("mesh.bin", batch_root.clone()).is_ok());
    let e = load_as("../bin/mesh.bin", batch_root)
        .unwrap_err()
        .to_string();
    assert!(e.contains("is not a file inside"), "{e}");
    // Devices are refused as outside by default, and as not regular with the opt-out.
    let e = load_as("/dev/zero", ReferenceRoot::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("is not a file inside"), "{e}");
    let e = load_as("/dev/zero", ReferenceRoot::Anywhere)
        .unwrap_err()
        .to_string();
    assert!(e.contains("is not a regular file"), "{e}");

    // Images of a rewrite and characters follow the same rule.
    let data = format!(
        "data:application/octet-stream;base64,{}",
        base64::Engine::encode(&base64::engine::general_purpose::STANDARD, triangle_bytes())
    );
    std::fs::write(
        &asset,
        gltf_referring_to(&data, Some("../../outside/secret.bin")),
    )
    .unwrap();
    let e = aokit::mesh::io::add_vertex_occlusion(
        &asset,
        &project.join("out.glb"),
        aokit::mesh::io::VertexValues::Grey(&[1.0; 3]),
        None,
        &ReferenceRoot::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("image") && e.contains("is not a file inside"),
        "{e}"
    );
    assert!(!project.join("out.glb").exists());
    std::fs::write(&asset, gltf_referring_to("../../outside/secret.bin", None)).unwrap();
    let e = aokit::animated::skin::Character::load(&asset)
        .unwrap_err()
        .to_string();
    assert!(e.contains("is not a file inside"), "{e}");
}

/// A document that requires an extension is read where the extension changes nothing aokit
/// reads (materials, texture transforms) and refused, naming it, where it may change the
/// geometry (compression, quantization, instancing) or is unknown.
#[test]
fn required_extensions_are_read_or_refused_by_what_they_change() {
    let data = format!(
        "data:application/octet-stream;base64,{}",
        base64::Engine::encode(&base64::engine::general_purpose::STANDARD, triangle_bytes())
    );
    let requiring = |ext: &str| {
        let mut j: serde_json::Value =
            serde_json::from_slice(&gltf_referring_to(&data, None)).unwrap();
        j["extensionsUsed"] = serde_json::json!([ext]);
        j["extensionsRequired"] = serde_json::json!([ext]);
        load_bytes(&serde_json::to_vec(&j).unwrap(), Format::Gltf, None)
    };
    for ext in [
        "KHR_materials_specular",
        "KHR_texture_transform",
        "KHR_materials_volume",
    ] {
        requiring(ext).unwrap_or_else(|e| panic!("{ext}: {e}"));
    }
    for ext in [
        "KHR_draco_mesh_compression",
        "EXT_meshopt_compression",
        "VENDOR_warp",
    ] {
        let e = requiring(ext).unwrap_err().to_string();
        assert!(
            e.contains(&format!("requires the glTF extension {ext}")),
            "{e}"
        );
    }
}
