//! The `aokit` command end to end: every subcommand, the JSON contracts, and bad input.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn aokit(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_aokit"))
        .args(args)
        .output()
        .expect("aokit runs")
}

fn bunny() -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../assets/stanford-bunny.obj")
        .display()
        .to_string()
}

fn p(dir: &tempfile::TempDir, name: &str) -> PathBuf {
    dir.path().join(name)
}

/// A tiny OBJ: a unit box standing on a ground quad, for fast end-to-end runs.
fn small_scene(dir: &tempfile::TempDir) -> String {
    let path = p(dir, "small.obj");
    std::fs::write(&path, crate::box_on_ground_obj(0.0)).unwrap();
    path.display().to_string()
}

/// Runs `args` and checks the refusal: exit code 2 and one error line holding `needle` (a
/// render may print its framing note before it).
fn refused_in_one_line(args: &[&str], needle: &str) {
    let r = aokit(args);
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(2), "{args:?}: {err}");
    let errors = err
        .lines()
        .filter(|l| l.starts_with("aokit: error"))
        .count();
    assert!(err.contains(needle) && errors == 1, "{args:?}: {err}");
}

#[test]
fn bake_writes_ply_and_reports_json() {
    let dir = tempfile::tempdir().unwrap();
    let out = p(&dir, "bunny.ply");
    let r = aokit(&[
        "bake",
        &bunny(),
        "-o",
        out.to_str().unwrap(),
        "--samples",
        "32",
        "--json",
        "--quiet",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let j: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    assert_eq!(j["vertices"], 35947);
    assert_eq!(j["unused_vertices"], 1113);
    assert_eq!(j["rays"], (35947 - 1113) * 32);
    let mean = j["mean_visibility"].as_f64().unwrap();
    assert!(mean > 0.8 && mean < 0.95, "bunny mean visibility {mean}");
    assert!(j["seconds"].as_f64().unwrap() > 0.0 && j["rays_per_s"].as_f64().unwrap() > 0.0);
    // The process's peak: at least the bunny's positions, normals and triangles, and far from
    // gigabytes.
    let peak = j["peak_memory_bytes"].as_u64().unwrap();
    assert!(peak > 35947 * 24 + 69451 * 12 && peak < 1 << 30, "{peak}");
    assert!(r.stderr.is_empty(), "--quiet prints nothing on stderr");
    let back = std::fs::read(&out).unwrap();
    assert!(back.starts_with(b"ply\nformat binary_little_endian 1.0\n"));
}

#[test]
fn bake_to_glb_render_and_compare_a_small_scene() {
    let dir = tempfile::tempdir().unwrap();
    let input = small_scene(&dir);
    let glb = p(&dir, "s.glb");
    let r = aokit(&[
        "bake",
        &input,
        "-o",
        glb.to_str().unwrap(),
        "--samples",
        "64",
        "--max-distance",
        "2",
        "--seed",
        "3",
        "--threads",
        "1",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert!(std::fs::read(&glb).unwrap().starts_with(b"glTF"));
    let stderr = String::from_utf8_lossy(&r.stderr);
    assert!(
        stderr.contains("12 vertices (0 unused") && stderr.contains("wrote"),
        "{stderr}"
    );

    let png = p(&dir, "s.png");
    let r = aokit(&[
        "render",
        &input,
        "-o",
        png.to_str().unwrap(),
        "--width",
        "40",
        "--height",
        "30",
        "--samples",
        "16",
        "--quiet",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let bytes = std::fs::read(&png).unwrap();
    assert!(bytes.starts_with(b"\x89PNG"));
    // IHDR: width 40, height 30, 16-bit greyscale.
    assert_eq!(&bytes[16..26], &[0, 0, 0, 40, 0, 0, 0, 30, 16, 0]);

    let json = p(&dir, "c.json");
    let r = aokit(&[
        "compare",
        &input,
        "--reference-samples",
        "1024",
        "--json",
        json.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let table = String::from_utf8_lossy(&r.stdout);
    assert!(table.contains("| method | preset | parameters | precompute s | evaluate s | memory bytes | RMSE | MAE | max abs error | bias |"), "{table}");
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(j["receivers"], 12, "4 ground and 8 box vertices, all used");
    assert_eq!(j["reference"]["samples"], 1024);
    assert_eq!(j["reference"]["occluders"], "all");
    // The default rows say what they leave out, and how to run it.
    assert!(
        table.contains("Not in the default rows: fields, grid (inter-object methods")
            && table.contains("--methods fields,grid"),
        "{table}"
    );
    assert!(!table.contains("other parts only, what"), "{table}");
    let rows = j["rows"].as_array().unwrap();
    // Every method's comparison presets: the reference at 16, 64, 256 samples, four for
    // discs (one pass, the front-face form, default, real time), three each for hemiraster
    // and the light sphere.
    let methods: Vec<&str> = rows.iter().map(|r| r["method"].as_str().unwrap()).collect();
    assert_eq!(
        methods,
        [
            "reference",
            "reference",
            "reference",
            "discs",
            "discs",
            "discs",
            "discs",
            "hemiraster",
            "hemiraster",
            "hemiraster",
            "lightsphere",
            "lightsphere",
            "lightsphere"
        ]
    );
    // The box's four bottom corners stand on the ground, which blocks the lower half of their
    // hemisphere (the reference's contact convention, `Bvh::contact_clearance`): 0.5. Discs
    // and the light sphere, with the ground a single quad, read them nearly open, so their
    // RMSE over the 12 vertices is about 0.29; every method stays below 0.35 and the 32² and
    // 64² hemiraster masks near the reference.
    assert!(
        rows[3..].iter().all(|r| r["rmse"].as_f64().unwrap() < 0.35),
        "{rows:?}"
    );
    assert!(
        rows.iter()
            .filter(|r| r["method"] == "hemiraster" && r["preset"] != "m16")
            .all(|r| r["rmse"].as_f64().unwrap() < 0.01),
        "{rows:?}"
    );
    let rmse: Vec<f64> = rows.iter().map(|r| r["rmse"].as_f64().unwrap()).collect();
    // More samples, less error: 16 → 256 spp should cut the RMSE by well over half.
    assert!(rmse[2] < rmse[0] * 0.5, "{rmse:?}");
    for key in [
        "method",
        "preset",
        "params",
        "precompute_s",
        "evaluate_s",
        "memory_bytes",
        "rmse",
        "mae",
        "max_abs",
        "bias",
    ] {
        assert!(rows[0].get(key).is_some(), "row field {key}");
    }
}

#[test]
fn demo_writes_ply_glb_and_png() {
    let dir = tempfile::tempdir().unwrap();
    let out = p(&dir, "demo");
    let r = aokit(&[
        "demo",
        "-o",
        out.to_str().unwrap(),
        "--samples",
        "32",
        "--pixel-samples",
        "4",
        "--quiet",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    for f in ["demo.ply", "demo.glb", "demo.png"] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    let text = String::from_utf8_lossy(&r.stdout);
    assert!(
        text.contains("demo.png") && text.contains("Stanford bunny"),
        "{text}"
    );
}

#[test]
fn bad_input_exits_2_with_one_line_and_no_output() {
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, bytes: &[u8]| {
        let path = p(&dir, name);
        std::fs::write(&path, bytes).unwrap();
        path.display().to_string()
    };
    let inputs = [
        (p(&dir, "missing.obj").display().to_string(), "no such file"),
        (write("mesh.stl", b"solid x"), "unknown extension"),
        (write("bad.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 x\nf 1 2 3\n"), "line 3"),
        (write("range.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n"), "vertex 9"),
        (write("nan.obj", b"v 0 0 0\nv 1 nan 0\nv 0 1 0\nf 1 2 3\n"), "non-finite"),
        (write("nofaces.obj", b"v 0 0 0\n"), "no faces"),
        (write("trunc.ply", b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n\0\0"), "PLY"),
        (write("bad.glb", b"glTF\x02\0\0\0"), "glTF"),
    ];
    for (input, needle) in &inputs {
        let out = p(&dir, "out.ply");
        let r = aokit(&["bake", input, "-o", out.to_str().unwrap(), "--quiet"]);
        assert_eq!(r.status.code(), Some(2), "{input}");
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(err.trim_end().lines().count(), 1, "{input}: {err}");
        assert!(
            err.contains(input.as_str()) && err.contains(needle),
            "{input}: {err}"
        );
        assert!(!out.exists(), "{input}: output left behind");
    }
    // A bad output extension and a bad parameter fail before any work.
    let r = aokit(&["bake", &bunny(), "-o", p(&dir, "out.txt").to_str().unwrap()]);
    assert_eq!(r.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&r.stderr).contains("out.txt: unknown output extension"));
    let r = aokit(&[
        "bake",
        &bunny(),
        "-o",
        p(&dir, "o.ply").to_str().unwrap(),
        "--params",
        "bogus=1",
    ]);
    assert_eq!(r.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&r.stderr).contains("unknown parameter 'bogus'"));
    let r = aokit(&[
        "bake",
        &bunny(),
        "-o",
        p(&dir, "o.ply").to_str().unwrap(),
        "--method",
        "magic",
    ]);
    assert_eq!(r.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&r.stderr).contains("unknown method 'magic'"));
    // Nothing but the inputs remains in the folder.
    let names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(
        names
            .iter()
            .all(|n| !n.starts_with("out") && !n.starts_with("o.") && !n.contains(".tmp")),
        "{names:?}"
    );
}

#[test]
fn degenerate_triangles_are_skipped_with_one_warning() {
    let dir = tempfile::tempdir().unwrap();
    let path = p(&dir, "degenerate.obj");
    std::fs::write(
        &path,
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 2 0 0\nf 1 2 3\nf 1 2 4\nf 1 1 3\n",
    )
    .unwrap();
    let out = p(&dir, "d.ply");
    let r = aokit(&[
        "bake",
        path.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--samples",
        "16",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let err = String::from_utf8_lossy(&r.stderr);
    let warnings: Vec<&str> = err.lines().filter(|l| l.contains("warning")).collect();
    assert_eq!(warnings.len(), 1, "{err}");
    assert!(
        warnings[0].contains("skipped 2 degenerate triangle"),
        "{err}"
    );
    assert!(err.contains("4 vertices (1 unused"), "{err}");
}

#[test]
fn ray_files_of_another_version_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let rays = p(&dir, "r.bin");
    std::fs::write(&rays, b"AORAYS02\0\0\0\0\0\0\0\0").unwrap();
    let r = aokit(&[
        "bench",
        "trace",
        &bunny(),
        rays.to_str().unwrap(),
        "--repeat",
        "1",
    ]);
    assert_eq!(r.status.code(), Some(2));
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        err.contains("r.bin: ray file version 02 (this aokit reads 01)"),
        "{err}"
    );
}

/// `--invert` writes eq. 1's occlusion: the complement of the visibility, under its own name.
#[test]
fn invert_writes_occlusion() {
    let dir = tempfile::tempdir().unwrap();
    let input = small_scene(&dir);
    let (vis, occ) = (p(&dir, "v.ply"), p(&dir, "o.ply"));
    for (out, extra) in [(&vis, None), (&occ, Some("--invert"))] {
        let mut args = vec![
            "bake",
            &input,
            "-o",
            out.to_str().unwrap(),
            "--samples",
            "64",
            "--quiet",
        ];
        args.extend(extra);
        assert!(aokit(&args).status.success());
    }
    let read = |path: &Path, name: &str| -> Vec<f32> {
        let bytes = std::fs::read(path).unwrap();
        let end = bytes
            .windows(11)
            .position(|w| w == b"end_header\n")
            .unwrap()
            + 11;
        let header = String::from_utf8_lossy(&bytes[..end]).to_string();
        assert!(
            header.contains(&format!("property float {name}\n")),
            "{header}"
        );
        (0..12)
            .map(|i| {
                f32::from_le_bytes(
                    bytes[end + 31 * i + 24..end + 31 * i + 28]
                        .try_into()
                        .unwrap(),
                )
            })
            .collect()
    };
    let (v, o) = (read(&vis, "visibility"), read(&occ, "occlusion"));
    assert!(
        v.iter().any(|&x| x < 0.99),
        "the box should occlude something"
    );
    for (a, b) in v.iter().zip(&o) {
        assert_eq!(*b, 1.0 - *a);
    }
}

/// `aokit indirect`: bounces only add light, and zero bounces is the direct light alone.
#[test]
fn indirect_light_adds_bounced_radiance() {
    let dir = tempfile::tempdir().unwrap();
    let input = small_scene(&dir);
    let run = |bounces: &str| -> serde_json::Value {
        let out = p(&dir, &format!("i{bounces}.ply"));
        let r = aokit(&[
            "indirect",
            &input,
            "-o",
            out.to_str().unwrap(),
            "--bounces",
            bounces,
            "--json",
            "--quiet",
        ]);
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        assert!(out.exists());
        serde_json::from_slice(&r.stdout).unwrap()
    };
    let (zero, two) = (run("0"), run("2"));
    assert_eq!(zero["mean_total_r"], zero["mean_direct_r"]);
    let (d, t) = (
        two["mean_direct_r"].as_f64().unwrap(),
        two["mean_total_r"].as_f64().unwrap(),
    );
    assert!(t > d + 1e-3, "two bounces should add light: {d} → {t}");
    let r = aokit(&[
        "indirect",
        &input,
        "-o",
        p(&dir, "x.ply").to_str().unwrap(),
        "--albedo",
        "2,0,0",
    ]);
    assert_eq!(r.status.code(), Some(2));
}

/// The disc method through the CLI: bake writes its per-vertex values, render interpolates them.
#[test]
fn discs_bake_and_render() {
    let dir = tempfile::tempdir().unwrap();
    let out = p(&dir, "d.ply");
    let r = aokit(&[
        "bake",
        &bunny(),
        "-o",
        out.to_str().unwrap(),
        "--method",
        "discs",
        "--params",
        "threshold=1",
        "--json",
        "--quiet",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let j: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    assert_eq!(j["method"], "discs");
    assert_eq!(j["params"]["threshold"], "1");
    let mean = j["mean_visibility"].as_f64().unwrap();
    assert!((0.8..0.97).contains(&mean), "discs mean visibility {mean}");
    let png = p(&dir, "d.png");
    let r = aokit(&[
        "render",
        &bunny(),
        "-o",
        png.to_str().unwrap(),
        "--method",
        "discs",
        "--width",
        "64",
        "--height",
        "48",
        "--quiet",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert!(std::fs::read(&png).unwrap().starts_with(b"\x89PNG"));
    // A method that has no pixel or vertex receivers does not exist yet; an unknown one fails.
    let r = aokit(&[
        "render",
        &bunny(),
        "-o",
        png.to_str().unwrap(),
        "--method",
        "nope",
    ]);
    assert_eq!(r.status.code(), Some(2));
}

/// Presets, environment lighting into vertex colours, `method@preset` rows in compare, and
/// texture baking with a non-reference method that takes point receivers.
#[test]
fn presets_environment_and_hemiraster_textures() {
    let dir = tempfile::tempdir().unwrap();
    let scene = small_scene(&dir);
    let out = p(&dir, "h.ply");
    let r = aokit(&[
        "bake",
        &scene,
        "--method",
        "hemiraster",
        "--preset",
        "m16",
        "--json",
        "--quiet",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let j: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    assert_eq!(j["params"]["mask"], "16");
    let r = aokit(&[
        "bake",
        &scene,
        "--method",
        "hemiraster",
        "--preset",
        "m17",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert_eq!(r.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&r.stderr).contains("unknown preset 'm17'"));

    // A white sky: vertex colours are the lit radiance, grey, at most 1.
    let sky = p(&dir, "sky.png");
    image::RgbImage::from_fn(32, 16, |_, y| {
        image::Rgb(if y < 8 { [255; 3] } else { [0; 3] })
    })
    .save(&sky)
    .unwrap();
    for method in ["lightsphere", "hemiraster"] {
        let lit = p(&dir, &format!("{method}.ply"));
        let r = aokit(&[
            "bake",
            &scene,
            "--method",
            method,
            "--environment",
            sky.to_str().unwrap(),
            "-q",
            "-o",
            lit.to_str().unwrap(),
        ]);
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        let text = std::fs::read(&lit).unwrap();
        let header = String::from_utf8_lossy(&text[..400]);
        assert!(header.contains("per-vertex radiance"), "{header}");
    }
    let r = aokit(&[
        "bake",
        &scene,
        "--environment",
        sky.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    assert_eq!(r.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&r.stderr).contains("does not light with an environment"));

    let r = aokit(&[
        "compare",
        &scene,
        "--reference-samples",
        "64",
        "--quiet",
        "--methods",
        "lightsphere@18x256,hemiraster@m16:plane_table=33",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let table = String::from_utf8_lossy(&r.stdout);
    assert!(table.contains("| lightsphere | 18x256 |"), "{table}");
    assert!(
        table.contains("| hemiraster | m16 plane_table=33 |"),
        "{table}"
    );

    let png = p(&dir, "spot.png");
    let spot = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/spot.obj");
    let r = aokit(&[
        "bake",
        spot.to_str().unwrap(),
        "--method",
        "hemiraster",
        "--texture",
        "64",
        "-q",
        "-o",
        png.to_str().unwrap(),
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let img = image::open(&png).unwrap();
    assert_eq!((img.width(), img.height()), (64, 64));
    let r = aokit(&[
        "bake",
        spot.to_str().unwrap(),
        "--method",
        "lightsphere",
        "--texture",
        "64",
        "-o",
        png.to_str().unwrap(),
    ]);
    assert_eq!(r.status.code(), Some(2));
}

/// `compare --view`: per-pixel rows of the image-space methods against the reference, with the
/// reference, row images and heat maps written; `render --method gtao` draws the AO image.
#[test]
fn compare_view_writes_images_and_heat_maps() {
    let dir = tempfile::tempdir().unwrap();
    let scene = small_scene(&dir);
    let images = p(&dir, "img");
    let json = p(&dir, "view.json");
    let r = aokit(&[
        "compare",
        &scene,
        "--view",
        "--width",
        "64",
        "--height",
        "48",
        "--reference-samples",
        "256",
        "--methods",
        "gtao@medium,screen@hf16,screen",
        "--images",
        images.to_str().unwrap(),
        "--json",
        json.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let table = String::from_utf8_lossy(&r.stdout);
    assert!(table.contains("| gtao | medium |"), "{table}");
    for name in [
        "reference.png",
        "gtao-medium.png",
        "gtao-medium.error.png",
        "screen-hf16.error.png",
        "screen-default.png",
    ] {
        let img = image::open(images.join(name)).unwrap();
        assert_eq!(img.width(), 64, "{name}");
    }
    // Heat maps carry their colour bar below the image.
    assert_eq!(
        image::open(images.join("gtao-medium.error.png"))
            .unwrap()
            .height(),
        48 + 12
    );
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(j["view"]["width"], 64);
    let rows = j["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 3);
    assert!(
        rows.iter().all(|r| r["rmse"].as_f64().unwrap() < 0.25),
        "{rows:?}"
    );
    assert!(j["receivers"].as_u64().unwrap() > 300, "{}", j["receivers"]);
    // A vertex method in a view comparison is refused with a one-line error.
    let r = aokit(&["compare", &scene, "--view", "--methods", "discs"]);
    assert_eq!(r.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&r.stderr).contains("does not take pixel receivers"));
    // Baking per vertex with an image-space method says where it belongs.
    let out = p(&dir, "gtao.ply");
    let r = aokit(&[
        "bake",
        &scene,
        "--method",
        "gtao",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert_eq!(r.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&r.stderr).contains("works per pixel"));
    assert!(!out.exists());
    // And an image-space method in a vertex comparison.
    let r = aokit(&["compare", &scene, "--methods", "gtao"]);
    assert_eq!(r.status.code(), Some(2));
    let png = p(&dir, "gtao.png");
    let r = aokit(&[
        "render",
        &scene,
        "--method",
        "gtao",
        "--width",
        "40",
        "--height",
        "30",
        "-q",
        "-o",
        png.to_str().unwrap(),
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
}

/// The shipped scene file: objects posed at a chosen time (the spot cow moves in beside the
/// bunny and the crate slides up to it by t = 2 s, darkening the bunny); a wrong version is a
/// one-line error.
#[test]
fn scene_files_pose_objects_at_a_time() {
    let dir = tempfile::tempdir().unwrap();
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/scenes/contact.json");
    let mean_bunny = |t: &str| {
        let out = p(&dir, &format!("s{t}.ply"));
        let r = aokit(&[
            "bake",
            scene.to_str().unwrap(),
            "--time",
            t,
            "--method",
            "lightsphere",
            "--preset",
            "66x256",
            "--json",
            "-q",
            "-o",
            out.to_str().unwrap(),
        ]);
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        let j: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
        // The ground, the bunny, the cow, the crate and the ball, all in one output.
        assert!(j["vertices"].as_u64().unwrap() > 35947 + 2930 + 289);
        j["mean_visibility"].as_f64().unwrap()
    };
    let (apart, close) = (mean_bunny("0"), mean_bunny("2"));
    assert!(
        close < apart - 0.005,
        "moving objects together must darken: {apart} → {close}"
    );
    let bad = p(&dir, "v2.json");
    std::fs::write(&bad, r#"{"aokit_scene": 2, "objects": [{"shape": "box"}]}"#).unwrap();
    let out = p(&dir, "bad.ply");
    let r = aokit(&["bake", bad.to_str().unwrap(), "-o", out.to_str().unwrap()]);
    assert_eq!(r.status.code(), Some(2));
    let e = String::from_utf8_lossy(&r.stderr);
    assert!(e.contains("v2.json") && e.contains("version 2"), "{e}");
    assert_eq!(e.lines().count(), 1);
    assert!(!out.exists());
}

/// Inter-object methods are compared against occlusion by the other objects only, over frames
/// of the animation, and cannot share a table with self-occluding ones.
#[test]
fn object_methods_compare_over_frames_against_other_objects_only() {
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/scenes/contact.json");
    let r = aokit(&[
        "compare",
        scene.to_str().unwrap(),
        "--frames",
        "3",
        "--reference-samples",
        "256",
        "--methods",
        "reference:samples=32,fields@8,grid@16,grid@16:mode=simple",
        "--quiet",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let table = String::from_utf8_lossy(&r.stdout);
    assert!(
        table.contains("3 frames at t = 0.000, 2.000, 4.000 s"),
        "{table}"
    );
    assert!(table.contains("worst frame RMSE"), "{table}");
    // The header says whose occlusion the reference counts; no note of left-out rows.
    assert!(
        table.contains("The reference counts occlusion by the other parts only"),
        "{table}"
    );
    assert!(!table.contains("Not in the default rows"), "{table}");
    let rmse = |method: &str, preset: &str| -> f64 {
        let line = table
            .lines()
            .find(|l| l.starts_with(&format!("| {method} | {preset} |")))
            .unwrap_or_else(|| panic!("no row {method} {preset} in {table}"));
        line.split('|').nth(7).unwrap().trim().parse().unwrap()
    };
    // Measured 0.009 (fields, 8² cube maps) and 0.05 / 0.09 (16³ grid directional / simple)
    // over five frames at 4096 reference rays; 256 rays add about 0.02 of their own noise.
    assert!(rmse("fields", "8") < 0.035, "{table}");
    assert!(rmse("grid", "16") < 0.08, "{table}");
    assert!(
        rmse("grid", "16") < rmse("grid", "16 mode=simple"),
        "{table}"
    );
    // A reference row in such a table is the other-objects reference too (else its RMSE would
    // be the whole self-occlusion, about 0.3).
    assert!(table.contains("occluders=others"), "{table}");
    assert!(rmse("reference", "samples=32") < 0.06, "{table}");
    let r = aokit(&[
        "compare",
        scene.to_str().unwrap(),
        "--methods",
        "fields,discs",
        "--quiet",
    ]);
    assert_eq!(r.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&r.stderr).contains("separate comparisons"));
    let r = aokit(&["compare", &bunny(), "--frames", "2", "--quiet"]);
    assert_eq!(r.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&r.stderr).contains("needs an animated scene file"));
    // Bake every frame into a numbered sequence.
    let dir = tempfile::tempdir().unwrap();
    let out = p(&dir, "seq.ply");
    let r = aokit(&[
        "bake",
        scene.to_str().unwrap(),
        "--method",
        "grid",
        "--preset",
        "16",
        "--frames",
        "3",
        "--json",
        "-q",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let lines: Vec<serde_json::Value> = String::from_utf8_lossy(&r.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 3);
    for (f, j) in lines.iter().enumerate() {
        assert!(p(&dir, &format!("seq.{f:03}.ply")).exists());
        assert_eq!(j["time"].as_f64().unwrap(), 2.0 * f as f64);
    }
    // Objects closest at t = 2: darkest.
    let mean = |j: &serde_json::Value| j["mean_visibility"].as_f64().unwrap();
    assert!(mean(&lines[1]) < mean(&lines[0]) - 0.01);
    assert!((mean(&lines[0]) - mean(&lines[2])).abs() < 1e-9);
}

/// `aokit precompute` writes an occluder file a scene file can name; bake and render use it;
/// bad files and methods without precomputed data are refused with exit code 2.
#[test]
fn precomputed_occluders_from_the_cli() {
    let dir = tempfile::tempdir().unwrap();
    let assets = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets");
    let file = p(&dir, "bunny.aofield");
    let r = aokit(&[
        "precompute",
        "fields",
        &bunny(),
        "--preset",
        "8",
        "-o",
        file.to_str().unwrap(),
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let size = std::fs::metadata(&file).unwrap().len();
    let said = String::from_utf8_lossy(&r.stdout);
    // 8×8 texels × 6 faces × 7 values × 2 bytes, plus a header.
    assert!(
        said.contains(&format!("{size} bytes")) && said.contains("(5376 bytes of values)"),
        "{said}"
    );
    let scene = p(&dir, "s.json");
    let write_scene = |precomputed: Option<&Path>| {
        let extra = precomputed.map_or(String::new(), |f| {
            format!(r#", "precomputed": "{}""#, f.display())
        });
        std::fs::write(
            &scene,
            format!(
                r#"{{"aokit_scene": 1, "objects": [
                  {{"shape": "plane", "size": 3, "occluder": false}},
                  {{"mesh": "{}", "scale": 6, "translation": [0, -0.2, 0]{extra}}}]}}"#,
                assets.join("stanford-bunny.obj").display()
            ),
        )
        .unwrap();
    };
    let bake = |out: &Path| {
        aokit(&[
            "bake",
            scene.to_str().unwrap(),
            "--method",
            "fields",
            "--preset",
            "8",
            "--json",
            "-q",
            "-o",
            out.to_str().unwrap(),
        ])
    };
    // Without the file the field is precomputed; with it, loaded: the same values either way.
    write_scene(None);
    let built = p(&dir, "built.ply");
    assert!(bake(&built).status.success());
    write_scene(Some(&file));
    let out = p(&dir, "with-file.ply");
    let r = bake(&out);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert_eq!(std::fs::read(&built).unwrap(), std::fs::read(&out).unwrap());
    // Only the ground is shadowed (the bunny's 35,947 vertices have no other occluder).
    let j: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    let mean = j["mean_visibility"].as_f64().unwrap();
    assert!(
        mean < 0.9999 && mean > 0.99,
        "the bunny shadows its ground: {mean}"
    );
    let png = p(&dir, "fields.png");
    let r = aokit(&[
        "render",
        scene.to_str().unwrap(),
        "--method",
        "fields",
        "--preset",
        "8",
        "--width",
        "64",
        "--height",
        "48",
        "-q",
        "-o",
        png.to_str().unwrap(),
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert!(png.exists());
    // A truncated file: one line naming it, exit 2, no output.
    let bytes = std::fs::read(&file).unwrap();
    std::fs::write(&file, &bytes[..bytes.len() - 10]).unwrap();
    let out = p(&dir, "broken.ply");
    let r = bake(&out);
    assert_eq!(r.status.code(), Some(2));
    let e = String::from_utf8_lossy(&r.stderr);
    assert!(e.contains("bunny.aofield") && e.lines().count() == 1, "{e}");
    assert!(!out.exists());
    // A method without precomputed data, and a mesh that is not there.
    let r = aokit(&[
        "precompute",
        "gtao",
        &bunny(),
        "-o",
        p(&dir, "x").to_str().unwrap(),
    ]);
    assert_eq!(r.status.code(), Some(2));
    assert!(!p(&dir, "x").exists());
    let r = aokit(&[
        "precompute",
        "grid",
        "missing.obj",
        "-o",
        p(&dir, "y").to_str().unwrap(),
    ]);
    assert_eq!(r.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&r.stderr).contains("missing.obj"));
}

/// Skinned characters: train both pose models, bake poses with them and with the reference,
/// compare on held-out poses, and refuse what does not fit.
#[test]
fn characters_train_bake_and_compare() {
    let dir = tempfile::tempdir().unwrap();
    let fox = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/animated/Fox.glb");
    let fox = fox.to_str().unwrap();
    let cache = p(&dir, "cache");
    for model in ["linear", "clustered"] {
        let out = p(&dir, &format!("{model}.aomodel"));
        let train = || {
            aokit(&[
                "train",
                model,
                fox,
                "--clips",
                "Survey,Walk",
                "--frames",
                "12",
                "--samples",
                "64",
                "--validation",
                "8",
                "--cache",
                cache.to_str().unwrap(),
                "-o",
                out.to_str().unwrap(),
            ])
        };
        let r = train();
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        let (said, err) = (
            String::from_utf8_lossy(&r.stdout),
            String::from_utf8_lossy(&r.stderr),
        );
        assert!(
            said.contains("of 24 poses (12 per clip of Survey, Walk; 1728 vertices"),
            "{said}"
        );
        assert!(said.contains("held-back RMSE"), "{said}");
        assert!(out.exists() && cache.is_dir());
        // Progress without a terminal: one line per stage (the clustered model's poses are the
        // linear one's, from the cache).
        assert_eq!(
            err.contains("tracing the reference AO of"),
            model == "linear",
            "{err}"
        );
        // Fox's 22 feature joints make 199 matrix features, more than 24 poses: the linear
        // fit is underdetermined and says so (the clustered model fits at most 23 PCA
        // directions). The size is worded by which side is larger: "N bytes of coefficients,
        // R× smaller|larger than the M bytes of the training poses' AO".
        assert_eq!(err.contains("underdetermined"), model == "linear", "{err}");
        let bytes_before = |what: &str| -> f64 {
            let at = said.find(what).unwrap_or_else(|| panic!("{what}: {said}"));
            let digits: String = said[..at]
                .trim_end()
                .chars()
                .rev()
                .take_while(|c| c.is_ascii_digit())
                .collect();
            digits.chars().rev().collect::<String>().parse().unwrap()
        };
        let model_bytes = bytes_before(" bytes of coefficients");
        let ao_bytes = bytes_before(" bytes of the training poses");
        let size = if model_bytes > ao_bytes {
            "larger than"
        } else {
            "smaller than"
        };
        assert!(said.contains(size), "{said}");
        // A second run traces nothing: every pose is in the cache, and the model is the same.
        let first = std::fs::read(&out).unwrap();
        let r = train();
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        let said = String::from_utf8_lossy(&r.stdout);
        assert!(said.contains("reference AO: 0 poses traced"), "{said}");
        assert!(!String::from_utf8_lossy(&r.stderr).contains("tracing the reference"));
        assert_eq!(std::fs::read(&out).unwrap(), first);
    }
    // A model's bake of a sequence, and the reference's of one pose.
    let seq = p(&dir, "run.ply");
    let r = aokit(&[
        "bake",
        fox,
        "--clip",
        "Run",
        "--frames",
        "2",
        "--model",
        p(&dir, "clustered.aomodel").to_str().unwrap(),
        "--json",
        "-q",
        "-o",
        seq.to_str().unwrap(),
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert!(p(&dir, "run.000.ply").exists() && p(&dir, "run.001.ply").exists());
    let j: serde_json::Value =
        serde_json::from_str(String::from_utf8_lossy(&r.stdout).lines().next().unwrap()).unwrap();
    assert_eq!(j["by"], "clustered");
    let v = j["mean_visibility"].as_f64().unwrap();
    assert!(v > 0.6 && v < 1.0, "{v}");
    let r = aokit(&[
        "bake",
        fox,
        "--clip",
        "Walk",
        "--time",
        "0.3",
        "--samples",
        "32",
        "-q",
        "-o",
        p(&dir, "walk.glb").to_str().unwrap(),
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    // The held-out comparison: between training frames and a clip left out.
    let r = aokit(&[
        "compare",
        fox,
        "--methods",
        "reference:samples=32,linear,clustered:clusters=4",
        "--train-clips",
        "Survey,Walk",
        "--test-clip",
        "Run",
        "--frames",
        "12",
        "--training-samples",
        "64",
        "--validation",
        "8",
        "--reference-samples",
        "128",
        "--cache",
        cache.to_str().unwrap(),
        "--json",
        p(&dir, "held.json").to_str().unwrap(),
        "-q",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let table = String::from_utf8_lossy(&r.stdout);
    assert!(
        table.contains("held-out times of the training clips (24)"),
        "{table}"
    );
    assert!(table.contains("clip Run (not trained on) (12)"), "{table}");
    // Training time counts the training and held-back poses' tracing with the fit, and shows
    // the fit beside it.
    assert!(
        table.contains("| train s (tracing + fit) | fit s |"),
        "{table}"
    );
    let j: serde_json::Value =
        serde_json::from_slice(&std::fs::read(p(&dir, "held.json")).unwrap()).unwrap();
    let rows = j["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 6);
    for row in rows {
        let rmse = row["rmse_mean"].as_f64().unwrap();
        assert!(rmse.is_finite() && rmse > 0.0 && rmse < 0.5, "{row}");
        let (train, fit) = (
            row["train_s"].as_f64().unwrap(),
            row["fit_s"].as_f64().unwrap(),
        );
        if row["method"] == "reference" {
            assert_eq!((train, fit), (0.0, 0.0), "{row}");
        } else {
            assert!(fit > 0.0 && train >= fit, "{row}");
        }
    }
    // With 12 poses per clip, on held-out times of the training clips: linear 0.043,
    // clustered (4 clusters of 6 poses) 0.067; on the clip left out 0.22 and 0.19:
    // in-distribution poses must come out better than the unseen clip's.
    let rmse = |m: &str, held: &str| {
        rows.iter()
            .find(|r| r["method"] == m && r["held_out"].as_str().unwrap().starts_with(held))
            .unwrap()["rmse_mean"]
            .as_f64()
            .unwrap()
    };
    assert!(rmse("linear", "held-out") < 0.07 && rmse("clustered", "held-out") < 0.1);
    for m in ["linear", "clustered"] {
        assert!(rmse(m, "held-out") < rmse(m, "clip Run"), "{m}");
    }
    // How far the poses lie from the training set, over the training poses' spacing: held-out
    // times of the trained clips lie between training poses, the clip left out far beyond.
    let distance = |m: &str, held: &str| {
        rows.iter()
            .find(|r| r["method"] == m && r["held_out"].as_str().unwrap().starts_with(held))
            .unwrap()["distance_from_training"]["median"]
            .as_f64()
            .unwrap()
    };
    for m in ["linear", "clustered"] {
        let (near, far) = (distance(m, "held-out"), distance(m, "clip Run"));
        assert!(near < 1.5 && far > 3.0 * near, "{m}: {near} {far}");
    }
    assert!(
        table.contains("| distance from training, median / max |"),
        "{table}"
    );
    assert!(rmse("reference", "held-out") < 0.04);
    // A model of another character, and a clip that is not there.
    let man = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/animated/CesiumMan.glb");
    let r = aokit(&[
        "bake",
        man.to_str().unwrap(),
        "--clip",
        "animation0",
        "--model",
        p(&dir, "linear.aomodel").to_str().unwrap(),
        "-o",
        p(&dir, "x.ply").to_str().unwrap(),
    ]);
    assert_eq!(r.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&r.stderr).contains("trained on another character"));
    assert!(!p(&dir, "x.ply").exists());
    let r = aokit(&[
        "bake",
        fox,
        "--clip",
        "Jump",
        "-o",
        p(&dir, "y.ply").to_str().unwrap(),
    ]);
    assert_eq!(r.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&r.stderr).contains("Survey, Walk, Run"));
    let r = aokit(&[
        "train",
        "linear",
        &bunny(),
        "-o",
        p(&dir, "z").to_str().unwrap(),
    ]);
    assert_eq!(r.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&r.stderr).contains("not a skinned character"));
}

/// An animated scene of built-in shapes, for multi-frame runs.
fn animated_scene(dir: &tempfile::TempDir) -> PathBuf {
    let path = p(dir, "anim.json");
    std::fs::write(
        &path,
        r#"{ "aokit_scene": 1, "duration": 2.0, "objects": [
            { "name": "ground", "shape": "plane", "size": 4.0 },
            { "name": "crate", "shape": "box", "size": 0.5,
              "keys": [ { "time": 0.0, "translation": [0, 0, 0] },
                        { "time": 2.0, "translation": [1, 0, 0] } ] } ] }"#,
    )
    .unwrap();
    path
}

/// Frames are written as one set: a failure at frame 2 (its output path is taken by a folder)
/// used to leave frames 0 and 1 behind.
#[test]
fn multi_frame_bakes_write_all_frames_or_none() {
    let dir = tempfile::tempdir().unwrap();
    let scene = animated_scene(&dir);
    std::fs::create_dir(p(&dir, "out.002.ply")).unwrap();
    let out = p(&dir, "out.ply");
    let r = aokit(&[
        "bake",
        scene.to_str().unwrap(),
        "--frames",
        "3",
        "--samples",
        "8",
        "-o",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert_eq!(r.status.code(), Some(2));
    let e = String::from_utf8_lossy(&r.stderr);
    assert!(e.contains("out.002.ply"), "{e}");
    let left: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n != "anim.json" && n != "out.002.ply")
        .collect();
    assert!(left.is_empty(), "left behind: {left:?}");

    // Without the obstacle, all three frames.
    std::fs::remove_dir(p(&dir, "out.002.ply")).unwrap();
    let r = aokit(&[
        "bake",
        scene.to_str().unwrap(),
        "--frames",
        "3",
        "--samples",
        "8",
        "-o",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    for f in 0..3 {
        assert!(p(&dir, &format!("out.{f:03}.ply")).is_file());
    }
}

/// `-o` naming the input (through any spelling of its path) is refused before anything runs,
/// and the input is left as it was.
#[test]
fn output_equal_to_input_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let input = p(&dir, "mesh.ply");
    let r = aokit(&[
        "bake",
        &small_scene(&dir),
        "--samples",
        "4",
        "-o",
        input.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let before = std::fs::read(&input).unwrap();
    let same = dir.path().join(".").join("mesh.ply");
    for args in [
        vec![
            "bake",
            input.to_str().unwrap(),
            "-o",
            same.to_str().unwrap(),
        ],
        vec![
            "precompute",
            "fields",
            input.to_str().unwrap(),
            "-o",
            same.to_str().unwrap(),
        ],
    ] {
        let r = aokit(&args);
        assert_eq!(r.status.code(), Some(2), "{args:?}");
        let e = String::from_utf8_lossy(&r.stderr);
        assert!(e.contains("refusing to overwrite"), "{e}");
        assert_eq!(e.lines().count(), 1, "{e}");
    }
    let fox = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/animated/Fox.glb");
    let copy = p(&dir, "fox.glb");
    std::fs::copy(&fox, &copy).unwrap();
    let r = aokit(&[
        "train",
        "linear",
        copy.to_str().unwrap(),
        "-o",
        copy.to_str().unwrap(),
    ]);
    assert_eq!(r.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&r.stderr).contains("refusing to overwrite"));
    assert_eq!(std::fs::read(&input).unwrap(), before);
    assert_eq!(std::fs::read(&copy).unwrap(), std::fs::read(&fox).unwrap());
}

/// Devices and FIFOs are refused as inputs instead of being read until memory runs out or
/// forever.
#[test]
fn non_regular_input_files_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let zero = p(&dir, "zero.obj");
    std::os::unix::fs::symlink("/dev/zero", &zero).unwrap();
    let r = aokit(&["bake", zero.to_str().unwrap(), "-o", "never.ply"]);
    assert_eq!(r.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&r.stderr).contains("not a regular file"));
    let fifo = p(&dir, "pipe.obj");
    let made = Command::new("mkfifo").arg(&fifo).status();
    if made.is_ok_and(|s| s.success()) {
        let out = p(&dir, "out.ply");
        let r = aokit(&["bake", fifo.to_str().unwrap(), "-o", out.to_str().unwrap()]);
        assert_eq!(r.status.code(), Some(2));
        let e = String::from_utf8_lossy(&r.stderr);
        assert!(e.contains("not a regular file"), "{e}");
        assert!(!out.exists());
    }
}

/// A termination request removes what is being written and exits with 130.
#[test]
fn sigterm_exits_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let out = p(&dir, "bunny.ply");
    let mut child = Command::new(env!("CARGO_BIN_EXE_aokit"))
        .args([
            "bake",
            &bunny(),
            "--samples",
            "100000",
            "-o",
            out.to_str().unwrap(),
            "--quiet",
        ])
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(700));
    let killed = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(130));
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}

/// A panic, on any thread, reaches the user as one line and exit code 101, never the runtime's
/// three lines and a backtrace hint; temporaries are removed as on any error.
#[test]
fn a_panic_is_one_line() {
    let r = Command::new(env!("CARGO_BIN_EXE_aokit"))
        .arg("methods")
        .env("AOKIT_PANIC_TEST", "1")
        .env("RUST_BACKTRACE", "1")
        .output()
        .unwrap();
    assert_eq!(r.status.code(), Some(101));
    let e = String::from_utf8_lossy(&r.stderr);
    assert_eq!(e.lines().count(), 1, "{e}");
    assert!(
        e.starts_with("aokit: error: internal error (a bug in aokit, please report it): AOKIT_PANIC_TEST is set at "),
        "{e}"
    );
    assert!(r.stdout.is_empty());
}

/// A pipe whose reader has gone (`aokit methods | head -1`) ends aokit quietly with 141, the
/// status of a process that SIGPIPE ended; it used to be reported as an internal error.
#[test]
fn a_closed_pipe_ends_quietly() {
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader); // gone before aokit starts: its first write fails
    let r = Command::new(env!("CARGO_BIN_EXE_aokit"))
        .arg("methods")
        .stdout(writer)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(141), "{err}");
    assert!(err.is_empty(), "{err}");
}

/// Settings come from one declaration per method: `aokit methods` lists each with its unit,
/// valid values and the mode it needs, and a setting given where it has no effect is refused
/// (exit 2, naming the method and the setting, no output) instead of being ignored.
#[test]
fn settings_are_listed_whole_and_settings_without_effect_are_refused() {
    let listed = String::from_utf8(aokit(&["methods"]).stdout).unwrap();
    assert!(
        listed.contains("  samples=256  rays per receiver (cosine-weighted, stratified) [rays; in 1..=16777216]\n"),
        "{listed}"
    );
    assert!(
        listed.contains("[non-negative; only with brute=false]"),
        "{listed}"
    );
    let dir = tempfile::tempdir().unwrap();
    let out = p(&dir, "b.ply");
    let r = aokit(&[
        "bake",
        &bunny(),
        "--method",
        "discs",
        "--params",
        "brute=true,threshold=2",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert_eq!(r.status.code(), Some(2));
    let e = String::from_utf8_lossy(&r.stderr);
    assert_eq!(
        e.trim_end(),
        "aokit: error: parameter 'threshold' of method 'discs' has no effect unless brute=false: leave it out",
    );
    assert!(!out.exists());
    let r = aokit(&[
        "bake",
        &bunny(),
        "--method",
        "hemiraster",
        "--params",
        "mask=48",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert_eq!(r.status.code(), Some(2));
    let e = String::from_utf8_lossy(&r.stderr);
    assert!(e.contains("mask must be 16, 32 or 64, got 48"), "{e}");
}

/// The memory guard refuses, with its estimate, a job over `--max-memory`.
#[test]
fn jobs_over_the_memory_limit_are_refused_up_front() {
    let dir = tempfile::tempdir().unwrap();
    let out = p(&dir, "bunny.ply");
    let r = aokit(&[
        "bake",
        &bunny(),
        "--max-memory",
        "1M",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert_eq!(r.status.code(), Some(2));
    let e = String::from_utf8_lossy(&r.stderr);
    assert!(e.contains("over the memory limit of 1.0 MiB"), "{e}");
    assert!(!out.exists());
    // PLY and glTF files are refused from their headers, before the body is read.
    let glb = p(&dir, "bunny.glb");
    for written in [&out, &glb] {
        let r = aokit(&[
            "bake",
            &bunny(),
            "--samples",
            "1",
            "-o",
            written.to_str().unwrap(),
        ]);
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    }
    for input in [&out, &glb] {
        let again = p(&dir, "again.ply");
        let r = aokit(&[
            "bake",
            input.to_str().unwrap(),
            "--max-memory",
            "1M",
            "-o",
            again.to_str().unwrap(),
        ]);
        assert_eq!(r.status.code(), Some(2));
        let e = String::from_utf8_lossy(&r.stderr);
        assert!(e.contains("declares 69451 triangles"), "{e}");
        assert!(!again.exists());
    }
    // A header that declares more than any machine holds is refused by its count (at the
    // default limit), before the reader looks at the body.
    let liar = p(&dir, "liar.ply");
    std::fs::write(
        &liar,
        "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 4000000000\nproperty list uchar int vertex_indices\nend_header\n",
    )
    .unwrap();
    let r = aokit(&["bake", liar.to_str().unwrap(), "-o", out.to_str().unwrap()]);
    assert_eq!(r.status.code(), Some(2));
    let e = String::from_utf8_lossy(&r.stderr);
    assert!(e.contains("declares 4000000000 triangles"), "{e}");
}

/// `bake --frames` poses one frame at a time: under a memory limit that all the posed frames
/// together exceed (which `compare --frames`, holding them together, refuses with its
/// estimate), the bake writes every frame. It used to pose them all up front (`--frames 2500` of
/// a 1.7 MB scene aborted at 4 GiB).
#[test]
fn multi_frame_bakes_stream_their_frames() {
    let dir = tempfile::tempdir().unwrap();
    let scene = animated_scene(&dir);
    let r = aokit(&[
        "compare",
        scene.to_str().unwrap(),
        "--frames",
        "200",
        "--max-memory",
        "1M",
        "--quiet",
    ]);
    assert_eq!(r.status.code(), Some(2));
    let e = String::from_utf8_lossy(&r.stderr);
    assert!(
        e.contains("200 frames of 13.") && e.contains("KiB each"),
        "{e}"
    );
    let out = p(&dir, "f.ply");
    let r = aokit(&[
        "bake",
        scene.to_str().unwrap(),
        "--frames",
        "200",
        "--samples",
        "1",
        "--max-memory",
        "1M",
        "-o",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert!(p(&dir, "f.199.ply").is_file() && p(&dir, "f.000.ply").is_file());
}

/// Every option reaches the method or is refused with a one-line error naming the method and
/// the option (exit 2), never dropped: `--samples` and `--seed` for a deterministic method,
/// `--max-distance` for one that cannot bound its occluders, `--time` on a static mesh, method
/// options next to `--model`, and inter-object methods on a scene of one object (all 1).
/// An option beats a preset (`--preset final --samples 8` runs 8 rays, not the preset's
/// 1024, which it did silently); an option and `--params` naming one parameter, or a
/// parameter given twice, are refused rather than resolved to one of the two.
#[test]
fn options_override_presets_and_conflicts_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let scene = small_scene(&dir);
    let out = p(&dir, "o.ply");
    let o = out.to_str().unwrap();
    let bake = |extra: &[&str]| {
        let mut v = vec!["bake", &scene, "-q", "-o", o, "--json"];
        v.extend_from_slice(extra);
        aokit(&v)
    };
    // The small scene's 12 vertices all have faces.
    let rays = |extra: &[&str]| {
        let r = bake(extra);
        assert!(
            r.status.success(),
            "{extra:?}: {}",
            String::from_utf8_lossy(&r.stderr)
        );
        let j: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
        j["rays"].as_u64().unwrap()
    };
    assert_eq!(rays(&["--preset", "final"]), 12 * 1024);
    assert_eq!(rays(&["--preset", "final", "--samples", "8"]), 12 * 8);
    assert_eq!(rays(&["--params", "samples=16"]), 12 * 16);
    std::fs::remove_file(&out).unwrap();
    for (extra, needle) in [
        (
            &["--params", "samples=16", "--samples", "32"][..],
            "--samples and the parameter 'samples' both set 'samples'",
        ),
        (
            &["--params", "seed=5", "--seed", "7"][..],
            "--seed and the parameter 'seed'",
        ),
        (
            &["--params", "max_distance=5", "--max-distance", "0.1"][..],
            "--max-distance and the parameter 'max_distance'",
        ),
        (
            &["--params", "samples=16,samples=32"][..],
            "parameter 'samples' is given twice",
        ),
    ] {
        let r = bake(extra);
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(2), "{extra:?}: {err}");
        assert!(
            err.contains(needle) && err.lines().count() == 1,
            "{extra:?}: {err}"
        );
        assert!(!out.exists(), "{extra:?} left an output");
    }
    let r = aokit(&["compare", &scene, "--methods", "discs:passes=1;passes=2"]);
    assert_eq!(r.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&r.stderr).contains("'passes' is given twice"));
}

/// Usage errors are one line with exit code 2 like every other bad input, and values that
/// start with a minus reach aokit's own checks (`--up -y`, the tool's own hint, was refused
/// by the argument parser as an unknown flag).
#[test]
fn usage_errors_are_one_line_and_signed_values_are_read() {
    let dir = tempfile::tempdir().unwrap();
    let scene = small_scene(&dir);
    let out = p(&dir, "o.ply");
    let o = out.to_str().unwrap();
    for (args, needle) in [
        (
            vec!["bake", &scene, "-o", o, "--max-distance", "-1"],
            "max distance must be positive, got -1",
        ),
        (
            vec!["bake", &scene, "-o", o, "--max-distance", "-inf"],
            "got -inf",
        ),
        (
            vec!["bake", &scene, "-o", o, "--samples", "nan"],
            "invalid value 'nan' for '--samples",
        ),
        (
            vec!["bake", &scene, "-o", o, "--no-such-flag"],
            "unexpected argument '--no-such-flag'",
        ),
    ] {
        refused_in_one_line(&args, needle);
        assert!(!out.exists());
    }
    let png = p(&dir, "v.png");
    for up in ["-y", "-z", "x"] {
        let r = aokit(&[
            "render",
            &scene,
            "-o",
            png.to_str().unwrap(),
            "--width",
            "8",
            "--height",
            "8",
            "--up",
            up,
            "--eye",
            "-3,2,-3",
            "-q",
        ]);
        assert!(
            r.status.success(),
            "--up {up}: {}",
            String::from_utf8_lossy(&r.stderr)
        );
    }
    // Help and version still print in full, with success.
    let r = aokit(&["bake", "--help"]);
    assert!(r.status.success() && String::from_utf8_lossy(&r.stdout).lines().count() > 10);
}

/// Outputs that cannot be written are refused before the work, naming the path: a directory
/// (the bake ran, printed "wrote", then failed renaming onto it), one path given for two
/// outputs, a demo folder that is a file; marking every part not to receive names what did.
#[test]
fn unwritable_outputs_and_empty_receiver_sets_are_refused_up_front() {
    let dir = tempfile::tempdir().unwrap();
    let scene = small_scene(&dir);
    let folder = p(&dir, "d.ply");
    std::fs::create_dir(&folder).unwrap();
    let spot = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/spot.obj");
    let spot = spot.to_str().unwrap();
    let (png, glb) = (p(&dir, "s.png"), p(&dir, "s.glb"));
    let (png, glb) = (png.to_str().unwrap(), glb.to_str().unwrap());
    let file = p(&dir, "file");
    std::fs::write(&file, "x").unwrap();
    for (args, needle) in [
        (
            vec![
                "bake",
                &scene,
                "-o",
                folder.to_str().unwrap(),
                "--samples",
                "4",
            ],
            "is a directory",
        ),
        (
            vec![
                "bake",
                spot,
                "--texture",
                "16",
                "-o",
                png,
                "--png",
                png,
                "--samples",
                "4",
            ],
            "given as two outputs",
        ),
        (
            vec![
                "bake",
                spot,
                "--texture",
                "16",
                "-o",
                glb,
                "--png",
                png,
                "--bent-normals",
                png,
            ],
            "given as two outputs",
        ),
        (
            vec!["demo", "-o", file.to_str().unwrap()],
            "exists and is not a folder",
        ),
        (
            vec!["render", &scene, "-o", png, "--fov", "0"],
            "field of view 0 is not in (0, 180)",
        ),
        (
            vec!["render", &scene, "-o", png, "--eye", "1e30,0,0"],
            "must lie within",
        ),
    ] {
        let r = aokit(&args);
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(2), "{args:?}: {err}");
        // One error line (a render may print its framing note before it).
        let errors = err
            .lines()
            .filter(|l| l.starts_with("aokit: error"))
            .count();
        assert!(err.contains(needle) && errors == 1, "{args:?}: {err}");
        assert!(
            !Path::new(png).exists() && !Path::new(glb).exists(),
            "{args:?}"
        );
    }
    assert!(std::fs::read_dir(&folder).unwrap().next().is_none());
    let out = p(&dir, "o.ply");
    let o = out.to_str().unwrap();
    let args = [
        "bake",
        &scene,
        "-o",
        o,
        "--samples",
        "4",
        "--not-receiver",
        "mesh",
    ];
    refused_in_one_line(&args, "--not-receiver (with the file's");
    refused_in_one_line(&args, "nothing would receive AO");
    assert!(!out.exists());
}

/// Refusals name what is wrong: precompute for a method without occluder data (it listed every
/// method), a UV set the file lacks (it said the file had no texture coordinates at all).
#[test]
fn refusals_name_the_method_or_the_uv_set() {
    let dir = tempfile::tempdir().unwrap();
    let fox = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/animated/Fox.glb");
    let (aof, png) = (p(&dir, "x.aof"), p(&dir, "u.png"));
    for (args, needle) in [
        (
            vec![
                "precompute",
                "nosuch",
                fox.to_str().unwrap(),
                "-o",
                aof.to_str().unwrap(),
            ],
            "only fields and grid have precomputed occluder data",
        ),
        (
            vec![
                "bake",
                fox.to_str().unwrap(),
                "--texture",
                "16",
                "--uv-set",
                "1",
                "-o",
                png.to_str().unwrap(),
            ],
            "TEXCOORD_1 (--uv-set 1) is missing",
        ),
    ] {
        refused_in_one_line(&args, needle);
        assert!(!aof.exists() && !png.exists());
    }
}

/// A view that shows no surface is refused: every row scored a perfect 0 on 0 pixels.
#[test]
fn a_view_of_nothing_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let scene = small_scene(&dir);
    let json = p(&dir, "c.json");
    let r = aokit(&[
        "compare",
        &scene,
        "--view",
        "--methods",
        "gtao",
        "--width",
        "8",
        "--height",
        "8",
        "--eye",
        "0,5,0",
        "--target",
        "10,5,0",
        "--json",
        json.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(2), "{err}");
    assert!(err.contains("the view shows no surface"), "{err}");
    assert!(!json.exists());
}

/// `indirect --threshold` goes through the disc method's checks (NaN and negative values
/// changed the result before).
#[test]
fn indirect_checks_its_threshold_as_the_disc_method_does() {
    let dir = tempfile::tempdir().unwrap();
    let scene = small_scene(&dir);
    let out = p(&dir, "i.ply");
    for (t, needle) in [("nan", "is NaN"), ("-1", "must be non-negative")] {
        let arg = format!("--threshold={t}");
        let r = aokit(&["indirect", &scene, "-o", out.to_str().unwrap(), &arg, "-q"]);
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(2), "{t}: {err}");
        assert!(
            err.contains("--threshold") && err.contains(needle),
            "{t}: {err}"
        );
        assert!(!out.exists());
    }
}

#[test]
fn options_a_method_cannot_honour_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let scene = small_scene(&dir);
    let out = p(&dir, "o.ply");
    let o = out.to_str().unwrap();
    let refused = |args: &[&str], needle: &str| {
        let r = aokit(args);
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(!out.exists(), "{args:?} left an output");
    };
    let bake = |extra: &[&str]| {
        let mut v = vec!["bake", &scene, "-q", "-o", o];
        v.extend_from_slice(extra);
        v.into_iter().map(String::from).collect::<Vec<_>>()
    };
    let run = |extra: &[&str], needle: &str| {
        let args = bake(extra);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        refused(&args, needle);
    };
    run(
        &["--method", "hemiraster", "--samples", "64"],
        "--samples: method 'hemiraster' has no 'samples' parameter",
    );
    run(
        &["--method", "lightsphere", "--samples", "64"],
        "--samples: method 'lightsphere'",
    );
    run(
        &["--method", "discs", "--seed", "3"],
        "--seed: method 'discs' has no 'seed' parameter",
    );
    run(
        &["--method", "fields"],
        "method 'fields' computes occlusion between objects",
    );
    run(
        &["--method", "grid"],
        "method 'grid' computes occlusion between objects",
    );
    run(&["--time", "1.5"], "this mesh is static");
    run(
        &[
            "--clip",
            "Walk",
            "--model",
            "m.aomodel",
            "--method",
            "hemiraster",
        ],
        "cannot be used with",
    );
    run(
        &["--clip", "Walk", "--model", "m.aomodel", "--samples", "64"],
        "cannot be used with",
    );
    // Honoured where declared: a bound within the box's size opens its base.
    let mean = |extra: &[&str]| {
        let args = bake(extra);
        let mut args: Vec<&str> = args.iter().map(String::as_str).collect();
        args.push("--json");
        let r = aokit(&args);
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        let j: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
        j["mean_visibility"].as_f64().unwrap()
    };
    // (Discs barely darken this coarse scene at all: 0.998 unbounded.)
    for (method, gain) in [
        ("reference", 0.01),
        ("hemiraster", 0.01),
        ("lightsphere", 0.01),
        ("discs", 0.001),
    ] {
        let unbounded = mean(&["--method", method]);
        let bounded = mean(&["--method", method, "--max-distance", "0.05"]);
        assert!(
            bounded > unbounded + gain,
            "{method}: bounded {bounded} against unbounded {unbounded}"
        );
    }
    // compare: an inter-object row on this one-object scene is refused, bounded or not.
    let r = aokit(&[
        "compare",
        &scene,
        "--max-distance",
        "0.5",
        "--methods",
        "fields@16",
        "--quiet",
    ]);
    assert_eq!(r.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&r.stderr)
            .contains("method 'fields' computes occlusion between objects"),
        "{}",
        String::from_utf8_lossy(&r.stderr)
    );
}

/// `aokit info` on every format: sizes, bounds, up axis, parts, UV tiles, glTF clips and skins;
/// a bad file is one line and exit 2.
#[test]
fn info_describes_every_format() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets");
    let json = |path: &Path| -> serde_json::Value {
        let r = aokit(&["info", path.to_str().unwrap(), "--json"]);
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        serde_json::from_slice(&r.stdout).unwrap()
    };
    let spot = json(&root.join("spot.obj"));
    assert_eq!(spot["vertices"], 2930);
    assert_eq!(spot["uvs"], true);
    assert_eq!(spot["uv_tiles"][0]["udim"], 1001);
    let fox = json(&root.join("animated/Fox.glb"));
    assert_eq!(fox["gltf"]["skins"], 1);
    let clips: Vec<&str> = fox["gltf"]["clips"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["name"].as_str().unwrap())
        .collect();
    assert_eq!(clips, ["Survey", "Walk", "Run"]);
    assert!(fox["gltf"]["clips"][1]["duration"].as_f64().unwrap() > 0.5);
    assert!(fox["up"].as_str().unwrap().starts_with("+y"));
    // An unnamed clip is listed by the name `--clip` takes (it said "animation 0", which
    // `--clip` refused: "clips: animation0").
    let man = root.join("animated/CesiumMan.glb");
    let name = json(&man)["gltf"]["clips"][0]["name"]
        .as_str()
        .unwrap()
        .to_string();
    let out = tempfile::tempdir().unwrap();
    let posed = out.path().join("posed.ply");
    let r = aokit(&[
        "bake",
        man.to_str().unwrap(),
        "--clip",
        &name,
        "--samples",
        "4",
        "-q",
        "-o",
        posed.to_str().unwrap(),
    ]);
    assert!(
        r.status.success(),
        "--clip {name}: {}",
        String::from_utf8_lossy(&r.stderr)
    );
    let scene = json(&root.join("scenes/contact.json"));
    assert_eq!(scene["parts"].as_array().unwrap().len(), 5);
    assert_eq!(scene["occluders"], 4);
    // A pyramid standing on its square base, Z-up: the flat base gives the axis.
    let dir = tempfile::tempdir().unwrap();
    let zup = p(&dir, "zup.obj");
    std::fs::write(
        &zup,
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0.5 0.5 2\n\
         f 1 4 3 2\nf 1 2 5\nf 2 3 5\nf 3 4 5\nf 4 1 5\n",
    )
    .unwrap();
    let z = json(&zup);
    assert!(z["up"].as_str().unwrap().starts_with("+z"), "{}", z["up"]);
    let text = aokit(&["info", root.join("animated/Fox.glb").to_str().unwrap()]);
    let text = String::from_utf8_lossy(&text.stdout);
    assert!(text.contains("clips: Survey ("), "{text}");
    let bad = p(&dir, "bad.obj");
    std::fs::write(&bad, "v 0 0 nan\n").unwrap();
    let r = aokit(&["info", bad.to_str().unwrap()]);
    assert_eq!(r.status.code(), Some(2));
    assert_eq!(String::from_utf8_lossy(&r.stderr).lines().count(), 1);
}

/// `--not-occluder NAME` makes a part a receiver only, by the names `aokit info` lists: under
/// occlusion by the other objects only, the scene gets lighter when the crate stops occluding;
/// a name that matches no part is an error listing the parts.
#[test]
fn not_occluder_marks_parts_receivers_only() {
    let dir = tempfile::tempdir().unwrap();
    let scene = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../assets/scenes/contact.json")
        .display()
        .to_string();
    let out = p(&dir, "o.ply");
    let mean = |extra: &[&str]| {
        let mut args = vec![
            "bake",
            &scene,
            "--samples",
            "16",
            "--params",
            "occluders=others",
            "--time",
            "2",
            "--json",
            "-q",
            "-o",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let r = aokit(&args);
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        let j: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
        j["mean_visibility"].as_f64().unwrap()
    };
    let all = mean(&[]);
    let without_crate = mean(&["--not-occluder", "crate"]);
    let without_more = mean(&["--not-occluder", "crate,bunny"]);
    assert!(without_crate > all, "{without_crate} vs {all}");
    assert!(
        without_more > without_crate,
        "{without_more} vs {without_crate}"
    );
    let r = aokit(&[
        "bake",
        &scene,
        "--not-occluder",
        "nope",
        "-q",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert_eq!(r.status.code(), Some(2));
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        err.contains("no part named 'nope' (parts: ground, bunny"),
        "{err}"
    );
}

/// Up axes: a Z-up OBJ (no convention in the format) is framed with the +z its flat base shows,
/// upright (eye above the target along z, image up +z), with a note saying so; `--up y`
/// overrides it without a note; a scene file's `"up"` is its default; a bad axis is a usage
/// error (exit 2) naming it.
#[test]
fn up_axis_frames_z_up_meshes_upright() {
    let dir = tempfile::tempdir().unwrap();
    let zup = p(&dir, "zup.obj");
    std::fs::write(
        &zup,
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0.5 0.5 2\n\
         f 1 4 3 2\nf 1 2 5\nf 2 3 5\nf 3 4 5\nf 4 1 5\n",
    )
    .unwrap();
    let view = |input: &Path, extra: &[&str]| {
        let json = p(&dir, "view.json");
        let mut args = vec![
            "compare",
            input.to_str().unwrap(),
            "--view",
            "--width",
            "24",
            "--height",
            "16",
            "--methods",
            "gtao@low",
            "--reference-samples",
            "4",
            "--json",
            json.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let r = aokit(&args);
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        let j: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        let v = |k: &str| {
            let a = j["view"][k].as_array().unwrap();
            glam::Vec3::new(
                a[0].as_f64().unwrap() as f32,
                a[1].as_f64().unwrap() as f32,
                a[2].as_f64().unwrap() as f32,
            )
        };
        (
            v("eye") - v("target"),
            v("up"),
            String::from_utf8_lossy(&r.stderr).to_string(),
        )
    };
    let (eye, up, err) = view(&zup, &[]);
    assert_eq!(up, glam::Vec3::Z);
    assert!(
        err.contains("framed with +z up") && err.contains("--up overrides"),
        "{err}"
    );
    assert!(
        eye.z > 0.3 * eye.length(),
        "looking down at it along z: {eye}"
    );
    let (_, up, err) = view(&zup, &["--quiet"]);
    assert_eq!(up, glam::Vec3::Z);
    assert!(!err.contains("note:"), "{err}");
    let (eye, up, err) = view(&zup, &["--up", "y"]);
    assert_eq!(up, glam::Vec3::Y);
    assert!(!err.contains("note:"), "{err}");
    assert!(eye.y > 0.3 * eye.length(), "{eye}");
    // A scene file that says "up": "z" frames that way by itself.
    let scene = p(&dir, "zup.json");
    std::fs::write(
        &scene,
        r#"{"aokit_scene": 1, "up": "z", "objects": [
            {"name": "ground", "shape": "plane", "size": 3},
            {"name": "crate", "shape": "box", "size": 0.5}]}"#,
    )
    .unwrap();
    let (eye, up, _) = view(&scene, &[]);
    assert_eq!(up, glam::Vec3::Z);
    assert!(eye.z > 0.3 * eye.length(), "{eye}");
    let r = aokit(&["render", zup.to_str().unwrap(), "-o", "x.png", "--up", "w"]);
    assert_eq!(r.status.code(), Some(2));
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        err.lines().next().unwrap().contains("is not an axis"),
        "{err}"
    );
}

/// `--not-receiver NAME` (and `"receiver": false`) keeps a part occluding but leaves its own AO
/// out: its vertices are written as exactly 1, every other vertex is what the unmarked bake
/// gives (the part still shadows them), the summary counts them, and compare judges the rest.
#[test]
fn not_receiver_parts_occlude_but_are_written_open() {
    let dir = tempfile::tempdir().unwrap();
    let scene = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../assets/scenes/contact.json")
        .display()
        .to_string();
    let bake = |name: &str, extra: &[&str]| {
        let out = p(&dir, name);
        let mut args = vec!["bake", &scene, "--samples", "16", "--json", "-q", "-o"];
        let out_s = out.to_str().unwrap().to_string();
        args.push(&out_s);
        args.extend_from_slice(extra);
        let r = aokit(&args);
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        let j: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
        (j, crate::writers::read_ply_visibility(&out))
    };
    let (_, all) = bake("all.ply", &[]);
    let (j, marked) = bake("marked.ply", &["--not-receiver", "ground"]);
    let ground = j["not_receiving_vertices"].as_u64().unwrap() as usize;
    assert!(ground > 100, "{ground}");
    // The ground is the scene's first object: its vertices come first.
    assert!(marked[..ground].iter().all(|&v| v == 1.0));
    assert!(
        all[..ground].iter().any(|&v| v < 0.9),
        "the ground had shadows to lose"
    );
    assert_eq!(
        marked[ground..],
        all[ground..],
        "the ground still occludes the rest"
    );
    // compare leaves its vertices out of the judged receivers.
    let receivers = |extra: &[&str]| {
        let json = p(&dir, "c.json");
        let mut args = vec![
            "compare",
            &scene,
            "--methods",
            "discs",
            "--reference-samples",
            "8",
            "--quiet",
            "--json",
            json.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let r = aokit(&args);
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        let j: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        j["receivers"].as_u64().unwrap() as usize
    };
    assert_eq!(
        receivers(&[]) - receivers(&["--not-receiver", "ground"]),
        ground
    );
    // Marking every part leaves nothing to bake.
    let r = aokit(&[
        "bake",
        &scene,
        "--not-receiver",
        "ground,bunny,spot,crate,ball",
        "-q",
        "-o",
        p(&dir, "none.ply").to_str().unwrap(),
    ]);
    assert_eq!(
        r.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&r.stderr)
    );
}

/// A GLB with its JSON's top-level `key` removed (the binary chunk kept as it is).
fn glb_without(glb: &[u8], key: &str) -> Vec<u8> {
    let len = u32::from_le_bytes(glb[12..16].try_into().unwrap()) as usize;
    let mut json: serde_json::Value = serde_json::from_slice(&glb[20..20 + len]).unwrap();
    json.as_object_mut().unwrap().remove(key);
    let mut text = serde_json::to_vec(&json).unwrap();
    while !text.len().is_multiple_of(4) {
        text.push(b' ');
    }
    let rest = &glb[20 + len..];
    let mut out = Vec::new();
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&((12 + 8 + text.len() + rest.len()) as u32).to_le_bytes());
    out.extend_from_slice(&(text.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&text);
    out.extend_from_slice(rest);
    out
}

/// Messages a new user meets on real assets say what is wrong and what to do: a skinned
/// character without clips, a per-vertex bake into a .png, an output in a folder that does not
/// exist; a method that traces no rays says so rather than "0 rays".
#[test]
fn messages_say_what_is_wrong_and_what_to_do() {
    let dir = tempfile::tempdir().unwrap();
    let fox = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/animated/Fox.glb");
    let still = p(&dir, "still.glb");
    std::fs::write(
        &still,
        glb_without(&std::fs::read(fox).unwrap(), "animations"),
    )
    .unwrap();
    let still = still.to_str().unwrap();
    let model = p(&dir, "m.aomodel");
    let ply = p(&dir, "x.ply");
    for args in [
        vec!["train", "linear", still, "-o", model.to_str().unwrap()],
        vec!["compare", still, "--methods", "reference,linear"],
        vec!["bake", still, "--clip", "idle", "-o", ply.to_str().unwrap()],
    ] {
        let r = aokit(&args);
        let e = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(2), "{args:?}: {e}");
        assert!(
            e.contains("still.glb: the character has no animation clips"),
            "{args:?}: {e}"
        );
        assert_eq!(e.lines().count(), 1, "{args:?}: {e}");
    }
    assert!(!model.exists() && !ply.exists());

    let png = p(&dir, "x.png");
    let bunny = bunny();
    let r = aokit(&["bake", &bunny, "-o", png.to_str().unwrap()]);
    let e = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(2), "{e}");
    assert!(
        e.contains("--texture SIZE") && e.contains("aokit render"),
        "{e}"
    );
    for args in [
        vec!["bake", &bunny, "-o", "no_such_folder/x.ply"],
        vec!["bake", "no_such_folder/x.obj", "-o", "x.ply"],
    ] {
        let r = aokit(&args);
        let e = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(2), "{e}");
        assert!(
            e.contains("no such folder 'no_such_folder'"),
            "{args:?}: {e}"
        );
    }

    let spot = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/spot.obj");
    let r = aokit(&[
        "bake",
        spot.to_str().unwrap(),
        "--texture",
        "16",
        "--method",
        "hemiraster",
        "-o",
        png.to_str().unwrap(),
    ]);
    let e = String::from_utf8_lossy(&r.stderr);
    assert!(r.status.success(), "{e}");
    assert!(
        e.contains("no rays traced") && !e.contains("rays each") && !e.contains(" 0 rays"),
        "{e}"
    );
    let r = aokit(&[
        "bake",
        spot.to_str().unwrap(),
        "--texture",
        "16",
        "--samples",
        "16",
        "-o",
        png.to_str().unwrap(),
    ]);
    let e = String::from_utf8_lossy(&r.stderr);
    assert!(
        e.contains("16 rays each") && !e.contains("no rays traced"),
        "{e}"
    );
}
