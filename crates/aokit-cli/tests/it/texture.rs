//! `aokit bake --texture`: texels near a contact darker, far ones open; seam dilation; the
//! round trip from texels to surface points; the GLB read back by a second reader; glTF inputs
//! keep their materials.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn aokit(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_aokit"))
        .args(args)
        .output()
        .expect("aokit runs")
}

fn asset(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../assets")
        .join(name)
        .display()
        .to_string()
}

/// A 4 × 4 plane (UVs: x, z → u ∈ [0, 0.75], v ∈ [0, 0.75]) with a unit box on it whose faces
/// all map to the island [0.85, 0.95]² of the texture.
fn plane_and_box(dir: &Path) -> PathBuf {
    let mut s = String::new();
    for (x, z) in [(-2.0, -2.0), (2.0, -2.0), (2.0, 2.0), (-2.0, 2.0)] {
        s += &format!("v {x} 0 {z}\n");
    }
    // OBJ's v is flipped on reading: vt v = 1 − (glTF v).
    for (u, v) in [(0.0, 0.0), (0.75, 0.0), (0.75, 0.75), (0.0, 0.75)] {
        s += &format!("vt {u} {}\n", 1.0 - v);
    }
    s += "f 1/1 3/3 2/2\nf 1/1 4/4 3/3\n";
    for k in 0..8 {
        let c = |bit: i32, lo: f32, hi: f32| if k & bit != 0 { hi } else { lo };
        s += &format!(
            "v {} {} {}\n",
            c(1, -0.5, 0.5),
            c(2, 0.0, 1.0),
            c(4, -0.5, 0.5)
        );
    }
    for (u, v) in [(0.85, 0.85), (0.95, 0.85), (0.95, 0.95), (0.85, 0.95)] {
        s += &format!("vt {u} {}\n", 1.0 - v);
    }
    // Vertex k has x from bit 1, y from bit 2, z from bit 4: the four walls and the top.
    for q in [
        [0, 4, 6, 2],
        [1, 3, 7, 5],
        [0, 2, 3, 1],
        [4, 5, 7, 6],
        [2, 6, 7, 3],
    ] {
        let q = q.map(|i| i + 5);
        s += &format!(
            "f {}/5 {}/6 {}/7\nf {}/5 {}/7 {}/8\n",
            q[0], q[1], q[2], q[0], q[2], q[3]
        );
    }
    let path = dir.join("plane_box.obj");
    std::fs::write(&path, s).unwrap();
    path
}

fn read_png16(path: &Path) -> (u32, Vec<f32>) {
    let img = image::open(path).unwrap().into_luma16();
    (
        img.width(),
        img.pixels().map(|p| p.0[0] as f32 / 65535.0).collect(),
    )
}

#[test]
fn contact_is_darker_far_texels_open_and_the_margin_is_filled() {
    let dir = tempfile::tempdir().unwrap();
    let input = plane_and_box(dir.path());
    let run = |margin: &str, out: &Path| {
        let r = aokit(&[
            "bake",
            input.to_str().unwrap(),
            "--texture",
            "128",
            "--samples",
            "256",
            "--max-distance",
            "0.6",
            "--margin",
            margin,
            "-o",
            out.to_str().unwrap(),
            "--quiet",
        ]);
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        read_png16(out)
    };
    let (size, v) = run("4", &dir.path().join("m4.png"));
    assert_eq!(size, 128);
    let at = |u: f32, w: f32| v[((w * 128.0) as usize) * 128 + (u * 128.0) as usize];
    // Plane texel (u, v) ↔ point (4u/0.75 − 2, 0, 4v/0.75 − 2). Just outside the box's side at
    // x = 0.55: u = (0.55 + 2)·0.75/4.
    let near = at((0.55 + 2.0) * 0.75 / 4.0, 2.0 * 0.75 / 4.0);
    assert!(near < 0.75, "contact texel {near}");
    // Farther than max_distance from the box: exactly open.
    let far = at(0.05, 0.05);
    assert_eq!(far, 1.0);
    // The box island's dilated ring: 2 texels outside [0.85, 0.95]² it holds the island's values
    // with margin 4, and the background (1) without a margin.
    let ring = |v: &[f32]| v[(0.90 * 128.0) as usize * 128 + (0.95 * 128.0) as usize + 2];
    assert!(ring(&v) < 0.99, "margin texel {}", ring(&v));
    let (_, v0) = run("0", &dir.path().join("m0.png"));
    assert_eq!(ring(&v0), 1.0);
}

#[test]
fn glb_from_obj_is_read_back_with_its_occlusion_texture() {
    let dir = tempfile::tempdir().unwrap();
    let glb = dir.path().join("spot.glb");
    let png = dir.path().join("spot.png");
    let r = aokit(&[
        "bake",
        &asset("spot.obj"),
        "--texture",
        "64",
        "--samples",
        "16",
        "-o",
        glb.to_str().unwrap(),
        "--png",
        png.to_str().unwrap(),
        "--json",
        "--quiet",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let j: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    assert!(j["covered_texels"].as_u64().unwrap() > 1000);
    // A second reader: the gltf crate's importer, images decoded.
    let (doc, buffers, images) = gltf::import(&glb).unwrap();
    let mat = doc.materials().next().unwrap();
    let occ = mat.occlusion_texture().expect("occlusionTexture is set");
    assert_eq!(occ.tex_coord(), 0);
    let img = &images[occ.texture().source().index()];
    assert_eq!((img.width, img.height), (64, 64));
    // Its grey levels are the 16-bit PNG's, to 8 bits.
    let (_, v16) = read_png16(&png);
    let grey: Vec<u8> = match img.format {
        gltf::image::Format::R8 => img.pixels.clone(),
        f => panic!("unexpected image format {f:?}"),
    };
    assert!(grey
        .iter()
        .zip(&v16)
        .all(|(&g, &v)| (g as f32 - v * 255.0).abs() <= 1.0));
    // The mesh came through with UVs and as many triangles as spot has.
    let prim = doc.meshes().next().unwrap().primitives().next().unwrap();
    let reader = prim.reader(|b| Some(&buffers[b.index()].0[..]));
    assert_eq!(reader.read_indices().unwrap().into_u32().count(), 5856 * 3);
    assert!(reader.read_tex_coords(0).is_some());
}

#[test]
fn gltf_input_keeps_its_materials_and_textures() {
    let dir = tempfile::tempdir().unwrap();
    // A textured glTF of our own making: spot baked once, then given a base-colour texture.
    let first = dir.path().join("first.glb");
    assert!(aokit(&[
        "bake",
        &asset("spot.obj"),
        "--texture",
        "32",
        "--samples",
        "4",
        "-o",
        first.to_str().unwrap(),
        "--quiet"
    ])
    .status
    .success());
    let (doc, buffers, _) = gltf::import(&first).unwrap();
    let mut json = serde_json::to_value(doc.into_json()).unwrap();
    json["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"] =
        serde_json::json!({"index": 0});
    json["materials"][0]["pbrMetallicRoughness"]["baseColorFactor"] =
        serde_json::json!([0.5, 0.25, 1.0, 1.0]);
    json["materials"][0]
        .as_object_mut()
        .unwrap()
        .remove("occlusionTexture");
    use base64::Engine;
    json["buffers"][0]["uri"] = format!(
        "data:application/octet-stream;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(&buffers[0].0)
    )
    .into();
    let gltf_path = dir.path().join("in.gltf");
    std::fs::write(&gltf_path, serde_json::to_vec(&json).unwrap()).unwrap();

    let out = dir.path().join("out.glb");
    let r = aokit(&[
        "bake",
        gltf_path.to_str().unwrap(),
        "--texture",
        "32",
        "--samples",
        "16",
        "-o",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let (doc, _, images) = gltf::import(&out).unwrap();
    let mat = doc.materials().next().unwrap();
    assert_eq!(
        mat.pbr_metallic_roughness().base_color_factor(),
        [0.5, 0.25, 1.0, 1.0]
    );
    let base = mat
        .pbr_metallic_roughness()
        .base_color_texture()
        .expect("base colour texture kept");
    let occ = mat.occlusion_texture().expect("occlusionTexture added");
    assert_ne!(
        base.texture().source().index(),
        occ.texture().source().index()
    );
    assert_eq!(images.len(), 2);
    assert!(images.iter().all(|i| i.width == 32 && i.height == 32));
}

#[test]
fn inputs_without_uvs_are_refused_with_a_hint() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("b.png");
    let r = aokit(&[
        "bake",
        &asset("stanford-bunny.obj"),
        "--texture",
        "64",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert_eq!(r.status.code(), Some(2));
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        err.contains("stanford-bunny.obj: has no texture coordinates")
            && err.contains("per vertex"),
        "{err}"
    );
    assert!(!out.exists());
    // Texture options without --texture, and a per-vertex format for a texture.
    let r = aokit(&[
        "bake",
        &asset("spot.obj"),
        "-o",
        dir.path().join("s.ply").to_str().unwrap(),
        "--png",
        "x.png",
    ]);
    assert_eq!(r.status.code(), Some(2));
    let r = aokit(&[
        "bake",
        &asset("spot.obj"),
        "--texture",
        "64",
        "-o",
        dir.path().join("s.ply").to_str().unwrap(),
    ]);
    assert_eq!(r.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&r.stderr).contains("a texture bake writes .png or .glb"));
}

#[test]
fn bent_normals_point_away_from_the_floor_near_a_wall() {
    let dir = tempfile::tempdir().unwrap();
    let input = plane_and_box(dir.path());
    let bent = dir.path().join("bent.png");
    let r = aokit(&[
        "bake",
        input.to_str().unwrap(),
        "--texture",
        "64",
        "--samples",
        "256",
        "-o",
        dir.path().join("ao.png").to_str().unwrap(),
        "--bent-normals",
        bent.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let img = image::open(&bent).unwrap().into_rgb8();
    // The plane texel just outside the box's +x side: the bent normal leans to +x, up (+y).
    let (u, v) = ((0.6 + 2.0) * 0.75 / 4.0, 2.0 * 0.75 / 4.0);
    let p = img.get_pixel((u * 64.0) as u32, (v * 64.0) as u32).0;
    let d = p.map(|c| c as f32 / 255.0 * 2.0 - 1.0);
    assert!(d[0] > 0.15 && d[1] > 0.6, "bent normal {d:?}");
}

/// `--orm` writes the AO into the R channel of the material's metallic-roughness image (G and B
/// kept), and points both slots at it.
#[test]
fn orm_packing_keeps_roughness_and_metalness() {
    let dir = tempfile::tempdir().unwrap();
    let first = dir.path().join("first.glb");
    assert!(aokit(&[
        "bake",
        &asset("spot.obj"),
        "--texture",
        "16",
        "--samples",
        "4",
        "-o",
        first.to_str().unwrap(),
        "--quiet"
    ])
    .status
    .success());
    let (doc, buffers, _) = gltf::import(&first).unwrap();
    let mut json = serde_json::to_value(doc.into_json()).unwrap();
    // An ORM image of 48 × 48: R = 255 (no AO yet), G = roughness 128, B = metalness 64.
    let orm = image::RgbImage::from_pixel(48, 48, image::Rgb([255, 128, 64]));
    let mut png = Vec::new();
    orm.write_with_encoder(image::codecs::png::PngEncoder::new(&mut png))
        .unwrap();
    use base64::Engine;
    let b64 = |b: &[u8]| base64::engine::general_purpose::STANDARD.encode(b);
    json["images"]
        .as_array_mut()
        .unwrap()
        .push(serde_json::json!({"uri": format!("data:image/png;base64,{}", b64(&png))}));
    json["textures"]
        .as_array_mut()
        .unwrap()
        .push(serde_json::json!({"source": 1}));
    json["materials"][0]["pbrMetallicRoughness"]["metallicRoughnessTexture"] =
        serde_json::json!({"index": 1});
    json["buffers"][0]["uri"] = format!(
        "data:application/octet-stream;base64,{}",
        b64(&buffers[0].0)
    )
    .into();
    let input = dir.path().join("orm.gltf");
    std::fs::write(&input, serde_json::to_vec(&json).unwrap()).unwrap();

    let out = dir.path().join("packed.glb");
    let r = aokit(&[
        "bake",
        input.to_str().unwrap(),
        "--texture",
        "32",
        "--samples",
        "32",
        "--orm",
        "-o",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let (doc, _, images) = gltf::import(&out).unwrap();
    let mat = doc.materials().next().unwrap();
    let mr = mat
        .pbr_metallic_roughness()
        .metallic_roughness_texture()
        .unwrap();
    let occ = mat.occlusion_texture().unwrap();
    assert_eq!(
        mr.texture().index(),
        occ.texture().index(),
        "one ORM texture for both slots"
    );
    let img = &images[occ.texture().source().index()];
    assert_eq!(
        (img.width, img.height, img.format),
        (48, 48, gltf::image::Format::R8G8B8)
    );
    let px: Vec<&[u8]> = img.pixels.chunks_exact(3).collect();
    assert!(
        px.iter().all(|p| p[1] == 128 && p[2] == 64),
        "G and B are kept"
    );
    let reds: std::collections::BTreeSet<u8> = px.iter().map(|p| p[0]).collect();
    assert!(
        reds.len() > 4 && reds.iter().any(|&r| r < 200),
        "R holds the AO: {reds:?}"
    );
    // --orm needs a glTF input.
    let r = aokit(&[
        "bake",
        &asset("spot.obj"),
        "--texture",
        "16",
        "--orm",
        "-o",
        dir.path().join("x.glb").to_str().unwrap(),
    ]);
    assert_eq!(r.status.code(), Some(2));
}

/// `aokit bake INPUT ARGS -o OUT --quiet` (with `--denoise` if asked), which must succeed; the
/// PNG's values.
fn texture_bake(input: &str, out: &Path, args: &[&str], denoise: bool) -> Vec<f32> {
    let mut all = vec!["bake", input];
    all.extend_from_slice(args);
    all.extend_from_slice(&["-o", out.to_str().unwrap(), "--quiet"]);
    if denoise {
        all.push("--denoise");
    }
    let r = aokit(&all);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    read_png16(out).1
}

/// `--denoise` brings a 16-ray bake closer to a 1024-ray one.
#[test]
fn denoise_lowers_the_error_of_a_noisy_bake() {
    let dir = tempfile::tempdir().unwrap();
    let spot = asset("spot.obj");
    let bake = |samples: &str, denoise: bool, name: &str| {
        texture_bake(
            &spot,
            &dir.path().join(name),
            &["--texture", "128", "--samples", samples, "--margin", "0"],
            denoise,
        )
    };
    let truth = bake("1024", false, "truth.png");
    let noisy = bake("16", false, "noisy.png");
    let clean = bake("16", true, "clean.png");
    let rmse = |v: &[f32]| aokit::eval::metrics::error_stats(v, &truth, None).rmse;
    let (before, after) = (rmse(&noisy), rmse(&clean));
    assert!(
        after < 0.7 * before,
        "denoise: RMSE {before:.4} → {after:.4}"
    );
}

/// spot.obj rewritten with its UVs on a 2⁻¹⁶ grid (so that a whole-tile shift is exact in f32)
/// and, per face, `uv(face's centroid u)`: `Some((du, dv))` shifts that face's UVs by whole
/// tiles (v upwards, as the OBJ stores it), `None` collapses them to one point (no UV area).
fn spot_with_uvs(dir: &Path, name: &str, uv: impl Fn(f64) -> Option<(f64, f64)>) -> PathBuf {
    let text = std::fs::read_to_string(asset("spot.obj")).unwrap();
    let q = |s: &str| (s.parse::<f64>().unwrap() * 65536.0).round() / 65536.0;
    let vts: Vec<(f64, f64)> = text
        .lines()
        .filter_map(|l| l.strip_prefix("vt "))
        .map(|l| {
            let mut it = l.split_whitespace();
            (q(it.next().unwrap()), q(it.next().unwrap()))
        })
        .collect();
    let mut out = String::new();
    let mut extra = Vec::new();
    let mut faces = String::new();
    for line in text.lines() {
        if line.starts_with("vt ") {
            continue;
        }
        let Some(f) = line.strip_prefix("f ") else {
            out += line;
            out += "\n";
            continue;
        };
        let corners: Vec<(&str, usize)> = f
            .split_whitespace()
            .map(|c| {
                let mut p = c.split('/');
                (
                    p.next().unwrap(),
                    p.next().unwrap().parse::<usize>().unwrap(),
                )
            })
            .collect();
        let cu = corners.iter().map(|c| vts[c.1 - 1].0).sum::<f64>() / corners.len() as f64;
        faces += "f";
        let shift = uv(cu);
        for &(v, t) in &corners {
            let (u, w) = vts[t - 1];
            let (u, w) = match shift {
                Some((du, dv)) => (u + du, w + dv),
                None => (0.25, 0.25),
            };
            extra.push((u, w));
            faces += &format!(" {v}/{}", extra.len());
        }
        faces += "\n";
    }
    for (u, w) in extra {
        out += &format!("vt {u} {w}\n");
    }
    out += &faces;
    let path = dir.join(name);
    std::fs::write(&path, out).unwrap();
    path
}

fn bake_png(input: &Path, out: &Path, extra: &[&str]) -> Output {
    let mut args = vec![
        "bake",
        input.to_str().unwrap(),
        "--texture",
        "128",
        "--samples",
        "16",
        "-o",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    aokit(&args)
}

/// Issue 16: UVs outside [0, 1] baked to an all-white texture ("0 texels covered") with exit 0.
/// Now each triangle is wrapped into one tile: a layout moved by whole tiles bakes identically,
/// with a warning naming the tiles, and a GLB's sampler repeats.
#[test]
fn uvs_moved_by_whole_tiles_bake_as_in_the_unit_square() {
    let dir = tempfile::tempdir().unwrap();
    let home = spot_with_uvs(dir.path(), "home.obj", |_| Some((0.0, 0.0)));
    let moved = spot_with_uvs(dir.path(), "moved.obj", |_| Some((1.0, 2.0)));
    let (a, b) = (dir.path().join("home.png"), dir.path().join("moved.png"));
    let r = bake_png(&home, &a, &["--json"]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(!err.contains("warning"), "{err}");
    let j: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    assert_eq!(j["wrapped"], false);
    let r = bake_png(&moved, &b, &["--json"]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        err.contains("moved.obj: UVs lie in tiles u 1, v 2 (UDIM 1022); wrapped into one tile")
            && err.contains("--udim"),
        "{err}"
    );
    assert_eq!(err.matches("warning").count(), 1, "{err}");
    let k: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    assert_eq!(k["wrapped"], true);
    assert_eq!(k["uv_tiles"][0]["udim"], 1022);
    assert_eq!(k["uv_tiles"].as_array().unwrap().len(), 1);
    assert!(j["covered_texels"].as_u64().unwrap() > 5000);
    assert_eq!(j["covered_texels"], k["covered_texels"]);
    assert_eq!(j["mean_visibility"], k["mean_visibility"]);
    let ((_, va), (_, vb)) = (read_png16(&a), read_png16(&b));
    assert!(va.iter().any(|&v| v < 0.9));
    assert_eq!(va, vb, "the moved layout's bake differs");

    // The issue's own reproduction (awk, 6 decimals, no grid): f32 rounding moves a few
    // points by ~1e-5 texel, nothing more.
    let text = std::fs::read_to_string(asset("spot.obj")).unwrap();
    let awk: String = text
        .lines()
        .map(|l| match l.strip_prefix("vt ") {
            Some(t) => {
                let c: Vec<f64> = t.split_whitespace().map(|x| x.parse().unwrap()).collect();
                format!("vt {:.6} {:.6}\n", c[0] + 1.0, c[1] + 2.0)
            }
            None => format!("{l}\n"),
        })
        .collect();
    let tiled = dir.path().join("spot-tiled.obj");
    std::fs::write(&tiled, awk).unwrap();
    let (c, d) = (dir.path().join("spot.png"), dir.path().join("tiled.png"));
    assert!(bake_png(Path::new(&asset("spot.obj")), &c, &["--quiet"])
        .status
        .success());
    assert!(bake_png(&tiled, &d, &["--quiet"]).status.success());
    let ((_, vc), (_, vd)) = (read_png16(&c), read_png16(&d));
    let differ = vc
        .iter()
        .zip(&vd)
        .filter(|(x, y)| (*x - *y).abs() > 1.5 / 65535.0)
        .count();
    assert!(differ < vc.len() / 100, "{differ} texels differ");

    // GLB: the sampler repeats for the wrapped layout (glTF's default), clamps otherwise.
    for (input, wrap) in [
        (&home, gltf::texture::WrappingMode::ClampToEdge),
        (&moved, gltf::texture::WrappingMode::Repeat),
    ] {
        let glb = dir.path().join("x.glb");
        let r = bake_png(input, &glb, &["--quiet"]);
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        let (doc, _, _) = gltf::import(&glb).unwrap();
        let occ = doc.materials().next().unwrap().occlusion_texture().unwrap();
        let s = occ.texture().sampler();
        assert_eq!((s.wrap_s(), s.wrap_t()), (wrap, wrap));
    }
}

/// `--udim`: one texture per tile holding triangles, named OUT.<UDIM>.png, each the bake of
/// that tile's triangles alone (receivers numbered from 0 per tile, so bit-identical).
#[test]
fn udim_writes_one_texture_per_tile_each_as_its_triangles_alone() {
    let dir = tempfile::tempdir().unwrap();
    // Faces right of u = 0.5 move to tile 1002.
    let split = spot_with_uvs(dir.path(), "split.obj", |u| {
        Some((if u >= 0.5 { 1.0 } else { 0.0 }, 0.0))
    });
    let left = spot_with_uvs(dir.path(), "left.obj", |u| (u < 0.5).then_some((0.0, 0.0)));
    let right = spot_with_uvs(dir.path(), "right.obj", |u| {
        (u >= 0.5).then_some((0.0, 0.0))
    });
    let out_dir = dir.path().join("out");
    std::fs::create_dir(&out_dir).unwrap();
    let r = bake_png(&split, &out_dir.join("ao.png"), &["--udim", "--json"]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(!err.contains("warning"), "{err}");
    assert!(
        err.contains("tile 1001:") && err.contains("tile 1002:"),
        "{err}"
    );
    let mut names: Vec<String> = std::fs::read_dir(&out_dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names, ["ao.1001.png", "ao.1002.png"]);
    let j: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    let tiles = j["tiles"].as_array().unwrap();
    assert_eq!(tiles.len(), 2);
    assert_eq!(
        (tiles[0]["udim"].as_u64(), tiles[1]["udim"].as_u64()),
        (Some(1001), Some(1002))
    );
    for (tile, reference) in [("1001", &left), ("1002", &right)] {
        let want = dir.path().join(format!("ref{tile}.png"));
        let r = bake_png(reference, &want, &["--quiet"]);
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        let (_, got) = read_png16(&out_dir.join(format!("ao.{tile}.png")));
        let (_, want) = read_png16(&want);
        assert!(
            got.iter().filter(|&&v| v < 0.9).count() > 1000,
            "tile {tile}"
        );
        assert_eq!(
            got, want,
            "tile {tile} differs from its triangles' own bake"
        );
    }
    // Without --udim the two halves wrap back into one tile, where they fit side by side.
    let r = bake_png(&split, &dir.path().join("one.png"), &["--json"]);
    assert!(r.status.success());
    assert!(String::from_utf8_lossy(&r.stderr).contains("(UDIM 1001, 1002)"));
}

/// UVs without area anywhere: a one-line error naming the file, exit 2, nothing written
/// (not an all-white texture with "mean visibility -0.0000").
#[test]
fn all_degenerate_uvs_are_an_error_not_a_blank_texture() {
    let dir = tempfile::tempdir().unwrap();
    let flat = spot_with_uvs(dir.path(), "flat.obj", |_| None);
    for out in ["flat.png", "flat.glb"] {
        let out = dir.path().join(out);
        let r = bake_png(&flat, &out, &[]);
        assert_eq!(r.status.code(), Some(2));
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(
            err.contains("flat.obj: no texel to bake: all 5856 triangles have degenerate"),
            "{err}"
        );
        assert_eq!(err.trim().lines().count(), 1, "{err}");
        assert!(!out.exists());
    }
}

/// `--udim` needs PNG output (glTF has no UDIM tiles), UDIM-numbered tiles, and --texture.
#[test]
fn udim_refuses_glb_output_and_tiles_without_a_number() {
    let dir = tempfile::tempdir().unwrap();
    let glb = dir.path().join("x.glb");
    let r = bake_png(Path::new(&asset("spot.obj")), &glb, &["--udim"]);
    assert_eq!(r.status.code(), Some(2));
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        err.contains("--udim") && err.contains("glTF has no UDIM"),
        "{err}"
    );
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(!glb.exists());
    // A tile left of u = 0 has no UDIM number.
    let neg = spot_with_uvs(dir.path(), "neg.obj", |u| {
        Some((if u >= 0.5 { -2.0 } else { 0.0 }, 0.0))
    });
    let png = dir.path().join("n.png");
    let r = bake_png(&neg, &png, &["--udim"]);
    assert_eq!(r.status.code(), Some(2));
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        err.contains("neg.obj: ") && err.contains("tile u -2, v 0"),
        "{err}"
    );
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        1,
        "nothing written"
    );
    let r = aokit(&[
        "bake",
        &asset("spot.obj"),
        "-o",
        dir.path().join("s.ply").to_str().unwrap(),
        "--udim",
    ]);
    assert_eq!(r.status.code(), Some(2));
}

/// A unit box standing on a 4 × 4 ground, as exported props are: the ground and each of the
/// box's five faces its own UV island (with its own vertices, so positions repeat along the
/// box's edges), the islands apart in the atlas. The box's walls meet the ground at island
/// borders, where the AO is darkest and changes fastest.
fn box_on_ground_islands(dir: &Path) -> PathBuf {
    let mut s = String::new();
    let (mut v, mut vt) = (0, 0);
    let mut face = |s: &mut String, corners: [[f32; 3]; 4], uv0: (f32, f32), size: f32| {
        for c in corners {
            *s += &format!("v {} {} {}\n", c[0], c[1], c[2]);
        }
        for (du, dv) in [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)] {
            // OBJ's v is flipped on reading.
            *s += &format!("vt {} {}\n", uv0.0 + du * size, 1.0 - (uv0.1 + dv * size));
        }
        let (a, t) = (v + 1, vt + 1);
        *s += &format!(
            "f {}/{} {}/{} {}/{}\nf {}/{} {}/{} {}/{}\n",
            a,
            t,
            a + 1,
            t + 1,
            a + 2,
            t + 2,
            a,
            t,
            a + 2,
            t + 2,
            a + 3,
            t + 3
        );
        v += 4;
        vt += 4;
    };
    // Counter-clockwise seen from outside (normals out of the box, up from the ground).
    face(
        &mut s,
        [
            [-2.0, 0.0, 2.0],
            [2.0, 0.0, 2.0],
            [2.0, 0.0, -2.0],
            [-2.0, 0.0, -2.0],
        ],
        (0.02, 0.02),
        0.46,
    );
    let (lo, hi) = (-0.5f32, 0.5f32);
    let faces = [
        [[lo, 0.0, hi], [hi, 0.0, hi], [hi, 1.0, hi], [lo, 1.0, hi]],
        [[hi, 0.0, lo], [lo, 0.0, lo], [lo, 1.0, lo], [hi, 1.0, lo]],
        [[hi, 0.0, hi], [hi, 0.0, lo], [hi, 1.0, lo], [hi, 1.0, hi]],
        [[lo, 0.0, lo], [lo, 0.0, hi], [lo, 1.0, hi], [lo, 1.0, lo]],
        [[lo, 1.0, hi], [hi, 1.0, hi], [hi, 1.0, lo], [lo, 1.0, lo]],
    ];
    let cells = [
        (0.52, 0.02),
        (0.76, 0.02),
        (0.52, 0.26),
        (0.76, 0.26),
        (0.02, 0.52),
    ];
    for (corners, cell) in faces.into_iter().zip(cells) {
        face(&mut s, corners, cell, 0.21);
    }
    let path = dir.join("box_islands.obj");
    std::fs::write(&path, s).unwrap();
    path
}

/// Denoising must not harm what lies at UV island borders: the border texels (covered, with an
/// uncovered neighbour) and the margin grown from them. Each is compared with a 2048-ray bake,
/// with and without `--denoise` at 16 rays; the denoised bake must be closer on the interior,
/// the border and the margin alike (the filter used to average border texels from one side
/// only, so dilation spread a biased border across the margin).
#[test]
fn denoising_does_not_harm_seams_or_the_margin() {
    let dir = tempfile::tempdir().unwrap();
    let obj = box_on_ground_islands(dir.path());
    let size = 96u32;
    let bake = |samples: &str, denoise: bool, name: &str| {
        let s = size.to_string();
        let args = [
            "--texture",
            &s,
            "--samples",
            samples,
            "--margin",
            "3",
            "--max-distance",
            "1.5",
        ];
        texture_bake(
            obj.to_str().unwrap(),
            &dir.path().join(name),
            &args,
            denoise,
        )
    };
    let truth = bake("2048", false, "truth.png");
    let noisy = bake("16", false, "noisy.png");
    let clean = bake("16", true, "clean.png");
    // Which texels the triangles cover, as the bake lays them out.
    let mesh = aokit::mesh::io::load(&obj).unwrap().world_mesh();
    let layout = aokit::texture::TexelLayout::new(&mesh, size, 1).unwrap();
    let (_, covered) = layout.resolve(&vec![1.0f32; layout.samples.len()]);
    let n = size as usize;
    let near = |k: usize, want: bool| {
        let (x, y) = ((k % n) as i64, (k / n) as i64);
        (-1..=1)
            .flat_map(|dy| (-1..=1).map(move |dx| (dx, dy)))
            .any(|(dx, dy)| {
                let (a, b) = (x + dx, y + dy);
                a >= 0
                    && b >= 0
                    && a < n as i64
                    && b < n as i64
                    && covered[(b * n as i64 + a) as usize] == want
            })
    };
    let mut filled = covered.clone();
    let mut ring = vec![0.0f32; n * n];
    aokit::texture::dilate(&mut ring, &mut filled, size, 3);
    let class = |k: usize| match (covered[k], filled[k]) {
        (true, _) if near(k, false) => Some(1), // border
        (true, _) => Some(0),                   // interior
        (false, true) => Some(2),               // margin
        _ => None,
    };
    let rmse = |v: &[f32], c: usize| {
        let (mut sum, mut count) = (0.0f64, 0usize);
        for k in (0..n * n).filter(|&k| class(k) == Some(c)) {
            sum += ((v[k] - truth[k]) as f64).powi(2);
            count += 1;
        }
        assert!(count > 50, "class {c}: {count} texels");
        (sum / count as f64).sqrt()
    };
    let classes = [
        (0, "interior", 0.7),
        (1, "border", 0.85),
        (2, "margin", 0.85),
    ];
    let errors: Vec<(f64, f64)> = classes
        .iter()
        .map(|&(c, _, _)| (rmse(&noisy, c), rmse(&clean, c)))
        .collect();
    for (&(_, what, most), &(before, after)) in classes.iter().zip(&errors) {
        eprintln!("{what}: RMSE {before:.4} -> {after:.4}");
        assert!(
            after < most * before,
            "{what}: RMSE {before:.4} → {after:.4} with --denoise ({errors:?})"
        );
    }
}
