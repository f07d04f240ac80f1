//! The writers in the conformance matrix: every registered method's output, through every file
//! it can be written to (PLY, glTF vertex colours, texture PNG and GLB, rendered PNG), read back
//! and judged against the reference written the same way, within the method's declared
//! tolerance (`MethodInfo::conformance`) plus the truth's own noise and the format's rounding.

use aokit::method::ReceiverKind;
use std::path::{Path, PathBuf};
use std::process::Command;

fn aokit(args: &[&str]) {
    let r = Command::new(env!("CARGO_BIN_EXE_aokit"))
        .args(args)
        .output()
        .expect("aokit runs");
    assert!(
        r.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&r.stderr)
    );
}

fn spot() -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../assets/spot.obj")
        .display()
        .to_string()
}

/// The `visibility` property of a PLY aokit wrote (binary: x y z nx ny nz visibility, then
/// red green blue as bytes).
pub(crate) fn read_ply_visibility(path: &Path) -> Vec<f32> {
    let bytes = std::fs::read(path).unwrap();
    let end = bytes
        .windows(11)
        .position(|w| w == b"end_header\n")
        .unwrap()
        + 11;
    let header = String::from_utf8_lossy(&bytes[..end]);
    assert!(header.contains("property float visibility"), "{header}");
    let n: usize = header
        .lines()
        .find_map(|l| l.strip_prefix("element vertex "))
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    (0..n)
        .map(|i| {
            let o = end + i * 31 + 24;
            f32::from_le_bytes(bytes[o..o + 4].try_into().unwrap())
        })
        .collect()
}

/// COLOR_0's red channel of every vertex of a glTF file, in file order.
fn read_gltf_colours(path: &Path) -> Vec<f32> {
    let (doc, buffers, _) = gltf::import(path).unwrap();
    let mut out = Vec::new();
    for mesh in doc.meshes() {
        for prim in mesh.primitives() {
            let reader = prim.reader(|b| Some(&buffers[b.index()]));
            out.extend(reader.read_colors(0).unwrap().into_rgb_f32().map(|c| c[0]));
        }
    }
    out
}

/// A grey PNG, 0..1 per pixel.
fn read_png(path: &Path) -> Vec<f32> {
    let img = image::open(path).unwrap().into_luma16();
    img.pixels().map(|p| p.0[0] as f32 / 65535.0).collect()
}

/// The occlusionTexture image of a GLB aokit wrote, 0..1 per texel (R channel).
fn read_glb_occlusion(path: &Path) -> Vec<f32> {
    let (doc, _, images) = gltf::import(path).unwrap();
    let material = doc.materials().next().unwrap();
    let tex = material.occlusion_texture().unwrap().texture();
    let img = &images[tex.source().index()];
    let channels = img.pixels.len() / (img.width * img.height) as usize;
    img.pixels
        .chunks(channels)
        .map(|c| c[0] as f32 / 255.0)
        .collect()
}

fn rmse(a: &[f32], b: &[f32], mask: impl Fn(usize) -> bool) -> f64 {
    assert_eq!(a.len(), b.len(), "as many values as the reference's");
    let (mut s, mut n) = (0.0f64, 0usize);
    for i in (0..a.len()).filter(|&i| mask(i)) {
        s += ((a[i] - b[i]) as f64).powi(2);
        n += 1;
    }
    (s / n.max(1) as f64).sqrt()
}

/// Allowance for the truth's own noise (1024 stratified rays: about 0.005 RMS on spot) on top
/// of each method's tolerance.
const TRUTH_NOISE: f64 = 0.01;

#[test]
fn every_writer_carries_values_the_reference_judges_right() {
    let dir = tempfile::tempdir().unwrap();
    let out = |name: &str| -> PathBuf { dir.path().join(name) };
    let s = |p: &PathBuf| p.to_str().unwrap().to_string();
    let spot = spot();
    let mut failures = Vec::new();

    // Vertices: PLY floats and glTF COLOR_0 (linear floats), against the reference's.
    let truth = out("truth.ply");
    aokit(&[
        "bake",
        &spot,
        "-q",
        "--samples",
        "1024",
        "--seed",
        "1",
        "-o",
        &s(&truth),
    ]);
    let truth_v = read_ply_visibility(&truth);
    // Textures: 16-bit PNG and the GLB's 8-bit occlusionTexture.
    let truth_t = out("truth-tex.png");
    aokit(&[
        "bake",
        &spot,
        "-q",
        "--texture",
        "96",
        "--samples",
        "1024",
        "--seed",
        "1",
        "-o",
        &s(&truth_t),
    ]);
    let truth_tex = read_png(&truth_t);
    // Pixels: the reference rendered unbounded, and cut at the image-space methods' radius
    // (a tenth of the diagonal).
    let mesh = aokit::mesh::io::load(Path::new(&spot))
        .unwrap()
        .world_mesh();
    let (lo, hi) = mesh.bounds();
    let radius = format!("{}", (hi - lo).length() * 0.1);
    let render = |method: &str, extra: &[&str], name: &str| -> Vec<f32> {
        let path = out(name);
        let mut args = vec![
            "render", &spot, "-q", "--width", "96", "--height", "72", "--method", method, "-o",
        ];
        let p = s(&path);
        args.push(&p);
        args.extend_from_slice(extra);
        aokit(&args);
        read_png(&path)
    };
    let truth_px = render(
        "reference",
        &["--samples", "1024", "--seed", "1"],
        "truth-px.png",
    );
    let truth_px_cut = render(
        "reference",
        &[
            "--samples",
            "1024",
            "--seed",
            "1",
            "--max-distance",
            &radius,
        ],
        "truth-px-cut.png",
    );

    for info in aokit::registry::methods() {
        if info.inter_object {
            continue; // spot is one object: refused (tests/it/cli.rs)
        }
        let c = &info.conformance;
        let name = info.name;
        if info.receivers.contains(&ReceiverKind::Vertices) {
            let tol = c.vertices.unwrap() as f64 + TRUTH_NOISE;
            let ply = out(&format!("{name}.ply"));
            let glb = out(&format!("{name}.glb"));
            aokit(&["bake", &spot, "-q", "--method", name, "-o", &s(&ply)]);
            aokit(&["bake", &spot, "-q", "--method", name, "-o", &s(&glb)]);
            let v = read_ply_visibility(&ply);
            let e = rmse(&v, &truth_v, |_| true);
            eprintln!("{name} PLY: RMSE {e:.4} (tolerance {tol:.4})");
            if e > tol {
                failures.push(format!("{name} PLY: RMSE {e:.4} > {tol:.4}"));
            }
            let g = read_gltf_colours(&glb);
            let worst = g
                .iter()
                .zip(&v)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0f32, f32::max);
            if g.len() != v.len() || worst > 1e-6 {
                failures.push(format!(
                    "{name} glTF COLOR_0 differs from its PLY by {worst} ({} vs {} values)",
                    g.len(),
                    v.len()
                ));
            }
            // Rendered (methods without pixel receivers): per-vertex values interpolated
            // across faces, against per-pixel rays; the interpolation itself costs up to 0.03.
        }
        if info.receivers.contains(&ReceiverKind::Vertices)
            && !info.receivers.contains(&ReceiverKind::Pixels)
        {
            let tol = c.vertices.unwrap() as f64 + TRUTH_NOISE;
            let px = render(name, &[], &format!("{name}-px.png"));
            let e = rmse(&px, &truth_px, |i| truth_px[i] < 1.0 || px[i] < 1.0);
            eprintln!("{name} render (interpolated): RMSE {e:.4}");
            if e > tol + 0.03 {
                failures.push(format!("{name} render: RMSE {e:.4} > {:.4}", tol + 0.03));
            }
        }
        if info.receivers.contains(&ReceiverKind::Points) {
            let tol = c.points.unwrap() as f64 + TRUTH_NOISE;
            let png = out(&format!("{name}-tex.png"));
            let glb = out(&format!("{name}-tex.glb"));
            aokit(&[
                "bake",
                &spot,
                "-q",
                "--texture",
                "96",
                "--method",
                name,
                "-o",
                &s(&png),
            ]);
            aokit(&[
                "bake",
                &spot,
                "-q",
                "--texture",
                "96",
                "--method",
                name,
                "-o",
                &s(&glb),
            ]);
            let t = read_png(&png);
            let e = rmse(&t, &truth_tex, |i| truth_tex[i] < 1.0 || t[i] < 1.0);
            eprintln!("{name} texture: RMSE {e:.4} (tolerance {tol:.4}), GLB vs PNG checked");
            if e > tol {
                failures.push(format!("{name} texture PNG: RMSE {e:.4} > {tol:.4}"));
            }
            let g = read_glb_occlusion(&glb);
            let worst = g
                .iter()
                .zip(&t)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0f32, f32::max);
            if g.len() != t.len() || worst > 0.5 / 255.0 + 1e-4 {
                failures.push(format!(
                    "{name} GLB occlusionTexture differs from its PNG by {worst}"
                ));
            }
        }
        if info.receivers.contains(&ReceiverKind::Pixels) && name != "reference" {
            let tol = c.pixels.unwrap() as f64 + TRUTH_NOISE;
            let px = render(
                name,
                &["--max-distance", &radius],
                &format!("{name}-px.png"),
            );
            let e = rmse(&px, &truth_px_cut, |i| truth_px_cut[i] < 1.0 || px[i] < 1.0);
            eprintln!("{name} render: RMSE {e:.4} (tolerance {tol:.4})");
            if e > tol {
                failures.push(format!("{name} render: RMSE {e:.4} > {tol:.4}"));
            }
        }
        if name == "reference" {
            let px = render(name, &[], "reference-px.png");
            let tol = c.pixels.unwrap() as f64 + TRUTH_NOISE;
            let e = rmse(&px, &truth_px, |i| truth_px[i] < 1.0 || px[i] < 1.0);
            if e > tol {
                failures.push(format!("reference render: RMSE {e:.4} > {tol:.4}"));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// A multi-material glTF with two UV sets (spot split into two primitives with their own
/// materials; TEXCOORD_1 a second, smaller layout): `--uv-set 1` bakes into the second layout
/// for every method with point receivers, judged against the reference's bake of the same set,
/// and the GLB written from it gives both materials the occlusion texture on set 1.
#[test]
fn multi_material_gltf_with_two_uv_sets() {
    let dir = tempfile::tempdir().unwrap();
    let spot = aokit::mesh::io::load(Path::new(&spot()))
        .unwrap()
        .world_mesh();
    let uvs = spot.corner_uvs.as_ref().unwrap();
    // Unindexed corners: positions, normals, the two UV sets.
    let (mut pos, mut nrm, mut uv0, mut uv1) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for (t, tri) in spot.triangles.iter().enumerate() {
        for (k, &i) in tri.iter().enumerate() {
            pos.extend(spot.positions[i as usize].to_array());
            nrm.extend(spot.normals[i as usize].to_array());
            let uv = uvs[t][k];
            uv0.extend([uv.x, uv.y]);
            uv1.extend([0.5 * uv.x + 0.25, 0.5 * uv.y + 0.25]);
        }
    }
    let n = spot.triangles.len() * 3;
    let half = (spot.triangles.len() / 2) * 3;
    let mut bin: Vec<u8> = Vec::new();
    let mut views = Vec::new();
    for data in [&pos, &nrm, &uv0, &uv1] {
        views.push(
            serde_json::json!({"buffer": 0, "byteOffset": bin.len(), "byteLength": data.len() * 4}),
        );
        for x in data.iter() {
            bin.extend(x.to_le_bytes());
        }
    }
    let (lo, hi) = spot.bounds();
    let mut accessors = Vec::new();
    for (first, count) in [(0, half), (half, n - half)] {
        let acc = |view: usize, comps: usize, ty: &str, minmax: bool| {
            let mut a = serde_json::json!({
                "bufferView": view, "byteOffset": first * comps * 4, "componentType": 5126,
                "count": count, "type": ty,
            });
            if minmax {
                a["min"] = serde_json::json!(lo.to_array());
                a["max"] = serde_json::json!(hi.to_array());
            }
            a
        };
        accessors.push(acc(0, 3, "VEC3", true));
        accessors.push(acc(1, 3, "VEC3", false));
        accessors.push(acc(2, 2, "VEC2", false));
        accessors.push(acc(3, 2, "VEC2", false));
    }
    let prim = |k: usize, material: usize| {
        serde_json::json!({"attributes": {"POSITION": 4 * k, "NORMAL": 4 * k + 1,
            "TEXCOORD_0": 4 * k + 2, "TEXCOORD_1": 4 * k + 3}, "material": material})
    };
    let doc = serde_json::json!({
        "asset": {"version": "2.0"},
        "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0, "name": "spot"}],
        "meshes": [{"primitives": [prim(0, 0), prim(1, 1)]}],
        "materials": [{"name": "hide"}, {"name": "horns"}],
        "buffers": [{"byteLength": bin.len()}], "bufferViews": views, "accessors": accessors,
    });
    let glb = aokit::mesh::io::glb_bytes(&doc, &bin);
    let input = dir.path().join("two-sets.glb");
    std::fs::write(&input, &glb).unwrap();
    let input = input.to_str().unwrap().to_string();

    let bake = |method: &str, extra: &[&str], out: &str| -> PathBuf {
        let path = dir.path().join(out);
        let p = path.to_str().unwrap().to_string();
        let mut args = vec![
            "bake",
            &input,
            "-q",
            "--texture",
            "96",
            "--uv-set",
            "1",
            "--method",
            method,
            "-o",
            &p,
        ];
        args.extend_from_slice(extra);
        aokit(&args);
        path
    };
    let truth = read_png(&bake(
        "reference",
        &["--samples", "1024", "--seed", "1"],
        "truth.png",
    ));
    // The second layout lies in [0.25, 0.75]²: texels outside it stay open.
    let covered = truth.iter().filter(|&&v| v < 1.0).count();
    assert!(covered > 500, "{covered} texels");
    let mut failures = Vec::new();
    for info in aokit::registry::methods() {
        if !info.receivers.contains(&ReceiverKind::Points) {
            continue;
        }
        let tol = info.conformance.points.unwrap() as f64 + TRUTH_NOISE;
        let t = read_png(&bake(info.name, &[], &format!("{}.png", info.name)));
        let e = rmse(&t, &truth, |i| truth[i] < 1.0 || t[i] < 1.0);
        eprintln!(
            "{} texture on UV set 1 of a two-material glTF: RMSE {e:.4}",
            info.name
        );
        if e > tol {
            failures.push(format!("{}: RMSE {e:.4} > {tol:.4}", info.name));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    let out = bake("hemiraster", &[], "out.glb");
    let (doc, _, _) = gltf::import(&out).unwrap();
    assert_eq!(doc.materials().len(), 2);
    for m in doc.materials() {
        let occ = m.occlusion_texture().expect("every material gets the bake");
        assert_eq!(occ.tex_coord(), 1, "{:?}", m.name());
    }
}

/// Per-primitive values of the attribute `name` of a glTF aokit kept, walked as aokit's reader
/// walks the default scene (depth first, children in order): first channel for colours.
fn read_kept_attribute(path: &Path, pick: impl Fn(&gltf::Primitive) -> String) -> Vec<f32> {
    let (doc, buffers, _) = gltf::import(path).unwrap();
    let scene = doc.default_scene().or_else(|| doc.scenes().next()).unwrap();
    let mut stack: Vec<gltf::Node> = scene
        .nodes()
        .collect::<Vec<_>>()
        .into_iter()
        .rev()
        .collect();
    let mut out = Vec::new();
    while let Some(node) = stack.pop() {
        if let Some(mesh) = node.mesh() {
            for prim in mesh.primitives() {
                let name = pick(&prim);
                let semantic = match name.strip_prefix("COLOR_") {
                    Some(set) => gltf::Semantic::Colors(set.parse().unwrap()),
                    None => gltf::Semantic::Extras(name[1..].to_string()),
                };
                let accessor = prim
                    .get(&semantic)
                    .unwrap_or_else(|| panic!("primitive without {name}"));
                let positions = prim.get(&gltf::Semantic::Positions).unwrap();
                assert_eq!(
                    accessor.count(),
                    positions.count(),
                    "{name}: one value per vertex"
                );
                let view = accessor.view().unwrap();
                let data = &buffers[view.buffer().index()]
                    [view.offset() + accessor.offset()..view.offset() + view.length()];
                let width = accessor.dimensions().multiplicity();
                out.extend(
                    data.chunks_exact(4 * width)
                        .take(accessor.count())
                        .map(|c| f32::from_le_bytes(c[..4].try_into().unwrap())),
                );
            }
        }
        stack.extend(node.children().collect::<Vec<_>>().into_iter().rev());
    }
    out
}

/// The JSON of a glTF file (GLB or text).
fn gltf_json(path: &Path) -> serde_json::Value {
    let g = gltf::Gltf::open(path).unwrap();
    serde_json::to_value(g.document.into_json()).unwrap()
}

/// A skinned, animated, textured character baked per vertex into glTF keeps its document —
/// nodes, skins, animations, materials, textures — and gains, per primitive, exactly the values
/// the same bake writes to PLY in the reference's vertex order.
#[test]
fn a_gltf_character_keeps_its_document_with_the_ao_per_primitive() {
    let dir = tempfile::tempdir().unwrap();
    let input = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/animated/CesiumMan.glb");
    let input = input.to_str().unwrap();
    let kept = dir.path().join("kept.glb");
    let flat = dir.path().join("flat.ply");
    let common = ["--samples", "32", "--seed", "4", "-q"];
    let with = |out: &Path| {
        let mut v: Vec<String> = ["bake", input, "-o", out.to_str().unwrap()]
            .map(String::from)
            .to_vec();
        v.extend(common.map(String::from));
        v
    };
    let aokit = |args: &[String]| aokit(&args.iter().map(String::as_str).collect::<Vec<_>>());
    aokit(&with(&kept));
    aokit(&with(&flat));
    let want = read_ply_visibility(&flat);
    let got = read_kept_attribute(&kept, |_| "COLOR_0".into());
    assert_eq!(
        got, want,
        "the kept document's COLOR_0 is the bake's visibility"
    );
    let (a, b) = (gltf_json(Path::new(input)), gltf_json(&kept));
    for key in [
        "nodes",
        "skins",
        "animations",
        "materials",
        "textures",
        "images",
        "samplers",
    ] {
        let len = |v: &serde_json::Value| v[key].as_array().map_or(0, Vec::len);
        assert_eq!(len(&a), len(&b), "{key}");
    }
    assert_eq!(a["skins"], b["skins"]);
    assert_eq!(a["animations"], b["animations"]);
    assert_eq!(a["nodes"], b["nodes"]);
    assert!(a["skins"].as_array().is_some_and(|s| !s.is_empty()));
    // The images, now in the buffer, are the same bytes.
    let (_, _, ia) = gltf::import(input).unwrap();
    let (_, _, ib) = gltf::import(&kept).unwrap();
    assert_eq!(ia.len(), ib.len());
    assert!(ia.iter().zip(&ib).all(|(x, y)| x.pixels == y.pixels));
    // --flatten writes the old single static mesh; --attribute picks the name.
    let flattened = dir.path().join("flattened.glb");
    let mut args = with(&flattened);
    args.push("--flatten".into());
    aokit(&args);
    assert_eq!(
        gltf_json(&flattened)["skins"]
            .as_array()
            .map_or(0, Vec::len),
        0
    );
    let named = dir.path().join("named.gltf");
    let mut args = with(&named);
    args.extend(["--attribute".into(), "_OCCLUSION".into()]);
    aokit(&args);
    assert_eq!(read_kept_attribute(&named, |_| "_OCCLUSION".into()), want);
}

/// Instancing, shared accessors and an existing COLOR_0: a mesh drawn by two nodes gets a copy
/// per further node (each instance its own AO), two primitives sharing one POSITION accessor
/// get an accessor each, and a primitive that has COLOR_0 gets `_AO`.
#[test]
fn instanced_and_shared_primitives_keep_their_own_ao() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("scene.glb");
    std::fs::write(&input, instanced_glb()).unwrap();
    let input = input.to_str().unwrap();
    let kept = dir.path().join("kept.glb");
    let flat = dir.path().join("flat.ply");
    for out in [&kept, &flat] {
        aokit(&[
            "bake",
            input,
            "-o",
            out.to_str().unwrap(),
            "--samples",
            "64",
            "-q",
        ]);
    }
    let want = read_ply_visibility(&flat);
    let pick = |p: &gltf::Primitive| {
        if p.get(&gltf::Semantic::Extras("AO".into())).is_some() {
            "_AO".to_string()
        } else {
            "COLOR_0".to_string()
        }
    };
    let got = read_kept_attribute(&kept, pick);
    assert_eq!(got, want);
    let j = gltf_json(&kept);
    // The crate drawn twice: two meshes now, each with _AO beside its own COLOR_0.
    assert_eq!(j["meshes"].as_array().unwrap().len(), 3);
    assert_ne!(j["nodes"][0]["mesh"], j["nodes"][1]["mesh"]);
    for node in [0, 1] {
        let m = j["nodes"][node]["mesh"].as_u64().unwrap() as usize;
        let attrs = &j["meshes"][m]["primitives"][0]["attributes"];
        assert_eq!(attrs["COLOR_0"], 2, "the crate's own colours are kept");
        assert!(attrs["_AO"].is_u64());
    }
    // The two instances differ: the one nearer the wall is darker.
    let crate_vertices = 24;
    let mean = |r: std::ops::Range<usize>| got[r].iter().sum::<f32>() / crate_vertices as f32;
    assert!(
        mean(0..24) + 0.01 < mean(24..48),
        "{} {}",
        mean(0..24),
        mean(24..48)
    );
    // The ground's two primitives shared POSITION; now each has its own COLOR_0.
    let ground = &j["meshes"][1]["primitives"];
    assert_eq!(
        ground[0]["attributes"]["POSITION"],
        ground[1]["attributes"]["POSITION"]
    );
    assert_ne!(
        ground[0]["attributes"]["COLOR_0"],
        ground[1]["attributes"]["COLOR_0"]
    );
}

/// A GLB of a crate (a faceted box, 24 vertices, with its own COLOR_0) drawn by two nodes, one
/// beside a wall, and a ground mesh of two primitives (the wall and the floor) sharing one
/// POSITION accessor.
fn instanced_glb() -> Vec<u8> {
    let mut bin: Vec<u8> = Vec::new();
    let mut views = Vec::new();
    let mut accessors = Vec::new();
    let mut add = |bytes: Vec<u8>, acc: serde_json::Value| {
        while !bin.len().is_multiple_of(4) {
            bin.push(0);
        }
        views.push(
            serde_json::json!({"buffer": 0, "byteOffset": bin.len(), "byteLength": bytes.len()}),
        );
        bin.extend(bytes);
        let mut a = acc;
        a["bufferView"] = (views.len() - 1).into();
        accessors.push(a);
        accessors.len() - 1
    };
    let f = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
    let u = |v: &[u32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
    // The crate: [−0.5, 0.5]³, four vertices per face, outward.
    let mut pos = Vec::new();
    let mut idx = Vec::new();
    for axis in 0..3 {
        for sign in [-1.0f32, 1.0] {
            let base = (pos.len() / 3) as u32;
            let (a, b) = ((axis + 1) % 3, (axis + 2) % 3);
            for (s, t) in [(-1.0f32, -1.0f32), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                let mut p = [0.0f32; 3];
                p[axis] = 0.5 * sign;
                p[a] = 0.5 * s;
                p[b] = 0.5 * t;
                pos.extend(p);
            }
            if sign > 0.0 {
                idx.extend([base, base + 1, base + 2, base, base + 2, base + 3]);
            } else {
                idx.extend([base, base + 2, base + 1, base, base + 3, base + 2]);
            }
        }
    }
    let crate_pos = add(
        f(&pos),
        serde_json::json!({"componentType": 5126, "count": 24, "type": "VEC3", "min": [-0.5, -0.5, -0.5], "max": [0.5, 0.5, 0.5]}),
    );
    let crate_idx = add(
        u(&idx),
        serde_json::json!({"componentType": 5125, "count": 36, "type": "SCALAR"}),
    );
    let colours = add(
        f(&[1.0; 96]),
        serde_json::json!({"componentType": 5126, "count": 24, "type": "VEC4"}),
    );
    assert_eq!(colours, 2, "the crate's COLOR_0 is accessor 2");
    // The ground: a floor at y = −0.5 and a wall at x = −1.2, sharing their positions.
    let g = [
        -4.0f32, -0.5, -4.0, 4.0, -0.5, -4.0, 4.0, -0.5, 4.0, -4.0, -0.5, 4.0, // floor
        -1.2, -0.5, -4.0, -1.2, -0.5, 4.0, -1.2, 3.0, 4.0, -1.2, 3.0, -4.0, // wall
    ];
    let ground_pos = add(
        f(&g),
        serde_json::json!({"componentType": 5126, "count": 8, "type": "VEC3", "min": [-4.0, -0.5, -4.0], "max": [4.0, 3.0, 4.0]}),
    );
    let floor = add(
        u(&[0, 2, 1, 0, 3, 2]),
        serde_json::json!({"componentType": 5125, "count": 6, "type": "SCALAR"}),
    );
    let wall = add(
        u(&[4, 5, 6, 4, 6, 7]),
        serde_json::json!({"componentType": 5125, "count": 6, "type": "SCALAR"}),
    );
    let json = serde_json::json!({
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0, 1, 2]}],
        "nodes": [
            {"mesh": 0, "translation": [-0.6, 0.0, 0.0], "name": "crate by the wall"},
            {"mesh": 0, "translation": [2.0, 0.0, 0.0], "name": "crate in the open"},
            {"mesh": 1, "name": "ground"}
        ],
        "meshes": [
            {"primitives": [{"attributes": {"POSITION": crate_pos, "COLOR_0": colours}, "indices": crate_idx}]},
            {"primitives": [
                {"attributes": {"POSITION": ground_pos}, "indices": floor},
                {"attributes": {"POSITION": ground_pos}, "indices": wall}
            ]}
        ],
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{"byteLength": bin.len()}],
    });
    aokit::mesh::io::glb_bytes(&json, &bin)
}

/// `--attribute` is refused, exit 2 and nothing written, where it names no glTF attribute aokit
/// may write or where no document is kept.
#[test]
fn attribute_names_and_places_are_checked() {
    let dir = tempfile::tempdir().unwrap();
    let input = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/animated/Fox.glb");
    let input = input.to_str().unwrap();
    for (out, extra, needle) in [
        ("a.glb", vec!["--attribute", "AO"], "neither COLOR_n nor"),
        (
            "b.glb",
            vec!["--attribute", "COLOR_x"],
            "neither COLOR_n nor",
        ),
        (
            "c.ply",
            vec!["--attribute", "_AO"],
            "--attribute names the attribute",
        ),
        (
            "d.glb",
            vec!["--attribute", "_AO", "--flatten"],
            "--attribute names the attribute",
        ),
        (
            "e.ply",
            vec!["--flatten"],
            "--flatten applies to a glTF output",
        ),
    ] {
        let path = dir.path().join(out);
        let mut args = vec![
            "bake",
            input,
            "-o",
            path.to_str().unwrap(),
            "--samples",
            "4",
            "-q",
        ];
        args.extend(extra);
        let r = Command::new(env!("CARGO_BIN_EXE_aokit"))
            .args(&args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains(needle) && err.lines().count() == 1,
            "{args:?}: {err}"
        );
        assert!(!path.exists());
    }
}
