//! `aokit batch`: outputs equal to `aokit bake` with the recorded seed, content-derived seeds,
//! skipping what is current, failures that do not stop the run, manifests and shards.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn aokit(args: &[&str]) -> Output {
    aokit_env(args, &[])
}

fn aokit_env(args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_aokit"));
    c.args(args)
        .env_remove("JOB_COMPLETION_INDEX")
        .env_remove("SLURM_ARRAY_TASK_ID")
        .env_remove("SLURM_ARRAY_TASK_MIN");
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().expect("aokit runs")
}

fn asset(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../assets")
        .join(name)
}

/// A folder of three boxes (one in a subfolder), the spot as PLY-bound OBJ and CesiumMan.
fn library(dir: &Path) -> PathBuf {
    let lib = dir.join("lib");
    std::fs::create_dir_all(lib.join("props")).unwrap();
    std::fs::write(lib.join("a.obj"), crate::box_on_ground_obj(0.0)).unwrap();
    std::fs::write(lib.join("b.obj"), crate::box_on_ground_obj(0.25)).unwrap();
    std::fs::write(lib.join("props/c.obj"), crate::box_on_ground_obj(0.5)).unwrap();
    std::fs::copy(asset("animated/CesiumMan.glb"), lib.join("man.glb")).unwrap();
    // Not meshes: skipped.
    std::fs::write(lib.join("notes.txt"), "not a mesh").unwrap();
    std::fs::write(lib.join(".hidden.obj"), "garbage").unwrap();
    lib
}

fn read_json(p: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display())))
        .unwrap()
}

fn by_input<'a>(summary: &'a Value, input: &str) -> &'a Value {
    summary["assets"]
        .as_array()
        .unwrap()
        .iter()
        .find(|a| a["input"] == input)
        .unwrap_or_else(|| panic!("{input} not in {summary}"))
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn a_folder_bakes_like_bake_with_the_recorded_seed_and_skips_what_is_current() {
    let dir = tempfile::tempdir().unwrap();
    let lib = library(dir.path());
    let out = dir.path().join("out");
    let r = aokit(&[
        "batch",
        s(&lib),
        "-o",
        s(&out),
        "--set",
        "samples=16",
        "--quiet",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let summary = read_json(&out.join("summary.json"));
    let inputs: Vec<&str> = summary["assets"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| a["input"].as_str().unwrap())
        .collect();
    assert_eq!(inputs, ["a.obj", "b.obj", "man.glb", "props/c.obj"]);
    assert_eq!(summary["baked"], 4);
    // Each output is what `aokit bake` writes with the seed the summary records, byte for byte.
    for (input, output) in [("props/c.obj", "props/c.ao.ply"), ("man.glb", "man.ao.glb")] {
        let a = by_input(&summary, input);
        assert_eq!(a["output"], output);
        let seed = a["seed"].as_u64().unwrap();
        let alone = dir.path().join(Path::new(output).file_name().unwrap());
        let r = aokit(&[
            "bake",
            s(&lib.join(input)),
            "-o",
            s(&alone),
            "--samples",
            "16",
            "--seed",
            &seed.to_string(),
            "--quiet",
        ]);
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        assert_eq!(
            std::fs::read(&alone).unwrap(),
            std::fs::read(out.join(output)).unwrap(),
            "{input}"
        );
    }
    // Seeds come from the content: files that differ get different seeds.
    let seeds: std::collections::BTreeSet<u64> = summary["assets"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| a["seed"].as_u64().unwrap())
        .collect();
    assert_eq!(seeds.len(), 4);

    // A second run bakes nothing and writes the same outputs; an edited input, a damaged
    // output and --force bake again.
    let before = std::fs::read(out.join("a.ao.ply")).unwrap();
    let r = aokit(&[
        "batch",
        s(&lib),
        "-o",
        s(&out),
        "--set",
        "samples=16",
        "--quiet",
    ]);
    assert!(r.status.success());
    let again = read_json(&out.join("summary.json"));
    assert_eq!(
        (again["baked"].as_u64(), again["current"].as_u64()),
        (Some(0), Some(4))
    );
    std::fs::write(lib.join("b.obj"), crate::box_on_ground_obj(0.3)).unwrap();
    std::fs::write(out.join("a.ao.ply"), b"damaged").unwrap();
    let r = aokit(&[
        "batch",
        s(&lib),
        "-o",
        s(&out),
        "--set",
        "samples=16",
        "--quiet",
    ]);
    assert!(r.status.success());
    let third = read_json(&out.join("summary.json"));
    assert_eq!(by_input(&third, "a.obj")["status"], "baked");
    assert_eq!(by_input(&third, "b.obj")["status"], "baked");
    assert_ne!(
        by_input(&third, "b.obj")["seed"],
        by_input(&summary, "b.obj")["seed"]
    );
    assert_eq!(by_input(&third, "man.glb")["status"], "current");
    assert_eq!(std::fs::read(out.join("a.ao.ply")).unwrap(), before);
    // Other options make other outputs: not current.
    let r = aokit(&[
        "batch",
        s(&lib),
        "-o",
        s(&out),
        "--set",
        "samples=8",
        "--quiet",
    ]);
    assert!(r.status.success());
    assert_eq!(read_json(&out.join("summary.json"))["baked"], 4);
    let r = aokit(&[
        "batch",
        s(&lib),
        "-o",
        s(&out),
        "--set",
        "samples=8",
        "--force",
        "--quiet",
    ]);
    assert!(r.status.success());
    assert_eq!(read_json(&out.join("summary.json"))["baked"], 4);
}

#[test]
fn a_failing_asset_is_reported_and_the_rest_are_baked() {
    let dir = tempfile::tempdir().unwrap();
    let lib = library(dir.path());
    let out = dir.path().join("out");
    let r = aokit(&[
        "batch",
        s(&lib),
        "-o",
        s(&out),
        "--set",
        "samples=4",
        "--quiet",
    ]);
    assert!(r.status.success());
    // b.obj breaks: its stale output goes, the others are current, the run exits 2.
    std::fs::write(lib.join("b.obj"), "v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
    let r = aokit(&[
        "batch",
        s(&lib),
        "-o",
        s(&out),
        "--set",
        "samples=4",
        "--quiet",
    ]);
    assert_eq!(r.status.code(), Some(2));
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("1 of 4 asset(s) failed"), "{err}");
    let summary = read_json(&out.join("summary.json"));
    let b = by_input(&summary, "b.obj");
    assert_eq!(b["status"], "failed");
    let e = b["error"].as_str().unwrap();
    assert!(e.starts_with("b.obj: ") && e.contains("non-finite"), "{e}");
    assert!(b["output_blake3"].is_null());
    assert!(!out.join("b.ao.ply").exists(), "a stale output is removed");
    assert_eq!(
        (summary["current"].as_u64(), summary["failed"].as_u64()),
        (Some(3), Some(1))
    );
}

#[test]
fn manifests_give_per_asset_options_and_their_mistakes_fail_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    let lib = library(dir.path());
    let out = dir.path().join("out");
    let manifest = lib.join("batch.json");
    std::fs::create_dir_all(dir.path().join("elsewhere")).unwrap();
    std::fs::write(
        dir.path().join("elsewhere/d.obj"),
        crate::box_on_ground_obj(0.75),
    )
    .unwrap();
    let write = |v: Value| std::fs::write(&manifest, v.to_string()).unwrap();
    write(serde_json::json!({
        "aokit_batch": 1,
        "seed": 7,
        "defaults": {"invert": true},
        "assets": [
            {"input": "a.obj", "options": {"samples": 8}},
            {"input": "man.glb", "output": "textured/man.glb", "options": {"texture": 32, "samples": 4, "invert": false}},
            {"input": "props/c.obj", "options": {"method": "discs"}},
            {"input": "a.obj", "output": "a-fixed-seed.ply", "options": {"seed": 3}},
            "../elsewhere/d.obj",
        ]
    }));
    let r = aokit(&["batch", s(&manifest), "-o", s(&out), "--quiet"]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let summary = read_json(&out.join("summary.json"));
    let list = summary["assets"].as_array().unwrap();
    assert_eq!(list.len(), 5);
    // An input outside the manifest's folder writes under its file name alone.
    assert_eq!(list[4]["output"], "d.ao.ply");
    assert!(out.join("d.ao.ply").exists());
    assert_eq!(list[1]["output"], "textured/man.glb");
    assert_eq!(
        list[1]["options"],
        serde_json::json!({"texture": 32, "samples": 4, "invert": false})
    );
    assert!(out.join("textured/man.glb").exists());
    // The defaults' --invert reached the PLY: occlusion, not visibility.
    let ply = std::fs::read(out.join("a.ao.ply")).unwrap();
    assert!(String::from_utf8_lossy(&ply[..400]).contains("occlusion"));
    // discs has no seed; an explicit seed is kept.
    assert!(list[2]["seed"].is_null());
    assert_eq!(list[3]["seed"], 3);
    // The run's seed moves the derived seeds.
    let r = aokit(&[
        "batch",
        s(&manifest),
        "-o",
        s(&out),
        "--seed",
        "8",
        "--quiet",
    ]);
    assert!(r.status.success());
    let other = read_json(&out.join("summary.json"));
    assert_ne!(other["assets"][0]["seed"], list[0]["seed"]);
    assert_eq!(other["assets"][3]["seed"], 3);

    // Each mistake: exit 2, one line naming the manifest, and nothing baked.
    let cases = [
        (
            serde_json::json!({"aokit_batch": 2, "assets": ["a.obj"]}),
            "version 2 is not supported",
        ),
        (
            serde_json::json!({"assets": ["a.obj"]}),
            "not a batch manifest",
        ),
        (
            serde_json::json!({"aokit_batch": 1, "assets": [{"input": "a.obj", "options": {"sampels": 8}}]}),
            "unexpected argument '--sampels'",
        ),
        (
            serde_json::json!({"aokit_batch": 1, "assets": [{"input": "a.obj", "options": {"frames": 3}}]}),
            "one file per asset",
        ),
        (
            serde_json::json!({"aokit_batch": 1, "assets": ["a.obj", "a.obj"]}),
            "would both write 'a.ao.ply'",
        ),
        (
            serde_json::json!({"aokit_batch": 1, "assets": [{"input": "a.obj", "output": "../x.ply"}]}),
            "inside the output folder",
        ),
        (
            serde_json::json!({"aokit_batch": 1, "assets": [{"input": "a.obj", "colour": 1}]}),
            "unknown field \"colour\"",
        ),
    ];
    for (m, want) in cases {
        let fresh = dir.path().join("fresh");
        write(m);
        let r = aokit(&["batch", s(&manifest), "-o", s(&fresh), "--quiet"]);
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(2), "{want}: {err}");
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(
            err.contains("batch.json") && err.contains(want),
            "{want}: {err}"
        );
        assert!(!fresh.exists(), "{want}: nothing written");
    }
}

#[test]
fn order_does_not_change_results_and_shards_together_are_the_single_run() {
    let dir = tempfile::tempdir().unwrap();
    let lib = library(dir.path());
    let names = ["a.obj", "b.obj", "props/c.obj", "man.glb"];
    let manifest = |list: &[&str], name: &str| {
        let p = lib.join(name);
        std::fs::write(
            &p,
            serde_json::json!({"aokit_batch": 1, "defaults": {"samples": 8}, "assets": list})
                .to_string(),
        )
        .unwrap();
        p
    };
    let forward = manifest(&names, "forward.json");
    let mut reversed = names;
    reversed.reverse();
    let backward = manifest(&reversed, "backward.json");
    let one = dir.path().join("one");
    let back = dir.path().join("back");
    assert!(aokit(&["batch", s(&forward), "-o", s(&one), "-q"])
        .status
        .success());
    assert!(aokit(&["batch", s(&backward), "-o", s(&back), "-q"])
        .status
        .success());
    let outputs = ["a.ao.ply", "b.ao.ply", "props/c.ao.ply", "man.ao.glb"];
    for o in outputs {
        assert_eq!(
            std::fs::read(one.join(o)).unwrap(),
            std::fs::read(back.join(o)).unwrap(),
            "{o}"
        );
    }
    // Two shards, the second taking its index from a Kubernetes Indexed Job's variable, and a
    // third set of two from Slurm's (1-based array).
    let sharded = dir.path().join("sharded");
    assert!(aokit(&[
        "batch",
        s(&forward),
        "-o",
        s(&sharded),
        "--shard",
        "0/2",
        "-q"
    ])
    .status
    .success());
    let r = aokit_env(
        &[
            "batch",
            s(&forward),
            "-o",
            s(&sharded),
            "--shard",
            "2",
            "-q",
        ],
        &[("JOB_COMPLETION_INDEX", "1")],
    );
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let first = read_json(&sharded.join("summary.shard-0-of-2.json"));
    let second = read_json(&sharded.join("summary.shard-1-of-2.json"));
    let listed = |v: &Value| -> Vec<String> {
        v["assets"]
            .as_array()
            .unwrap()
            .iter()
            .map(|a| a["input"].as_str().unwrap().to_string())
            .collect()
    };
    assert_eq!(listed(&first), ["a.obj", "props/c.obj"]);
    assert_eq!(listed(&second), ["b.obj", "man.glb"]);
    let single = read_json(&one.join("summary.json"));
    for o in outputs {
        assert_eq!(
            std::fs::read(one.join(o)).unwrap(),
            std::fs::read(sharded.join(o)).unwrap(),
            "{o}"
        );
    }
    for a in single["assets"].as_array().unwrap() {
        let sh = [&first, &second]
            .into_iter()
            .flat_map(|v| v["assets"].as_array().unwrap())
            .find(|b| b["input"] == a["input"])
            .unwrap();
        assert_eq!(a, sh);
    }
    let slurm = dir.path().join("slurm");
    for id in ["1", "2"] {
        let r = aokit_env(
            &["batch", s(&forward), "-o", s(&slurm), "--shard", "2", "-q"],
            &[("SLURM_ARRAY_TASK_ID", id), ("SLURM_ARRAY_TASK_MIN", "1")],
        );
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    }
    assert!(slurm.join("summary.shard-1-of-2.json").exists());
    for o in outputs {
        assert_eq!(
            std::fs::read(one.join(o)).unwrap(),
            std::fs::read(slurm.join(o)).unwrap(),
            "{o}"
        );
    }
    for (shard, want) in [
        ("2/2", "below the count"),
        ("x", "expected I/N"),
        ("2", "neither is set"),
    ] {
        let r = aokit(&[
            "batch",
            s(&forward),
            "-o",
            s(&dir.path().join("none")),
            "--shard",
            shard,
        ]);
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(2));
        assert!(err.contains(want), "{shard}: {err}");
    }
}

#[test]
fn a_folder_without_meshes_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("readme.txt"), "x").unwrap();
    let r = aokit(&["batch", s(dir.path()), "-o", s(&dir.path().join("out"))]);
    assert_eq!(r.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&r.stderr).contains("no .obj, .ply, .gltf or .glb file"));
}

#[test]
fn an_edited_buffer_of_a_gltf_makes_its_output_stale() {
    use base64::Engine;
    let dir = tempfile::tempdir().unwrap();
    let lib = dir.path().join("lib");
    std::fs::create_dir_all(&lib).unwrap();
    let obj = dir.path().join("box.obj");
    std::fs::write(&obj, crate::box_on_ground_obj(0.0)).unwrap();
    // A .gltf whose buffer lies in a file beside it, under a percent-encoded URI.
    let gltf = lib.join("x.gltf");
    assert!(
        aokit(&["bake", s(&obj), "-o", s(&gltf), "--samples", "1", "-q"])
            .status
            .success()
    );
    let mut doc = read_json(&gltf);
    let uri = doc["buffers"][0]["uri"].as_str().unwrap().to_string();
    let data = uri.split_once("base64,").unwrap().1;
    let bin = base64::engine::general_purpose::STANDARD
        .decode(data)
        .unwrap();
    std::fs::write(lib.join("x buffer.bin"), &bin).unwrap();
    doc["buffers"][0]["uri"] = "x%20buffer.bin".into();
    std::fs::write(&gltf, doc.to_string()).unwrap();
    let out = dir.path().join("out");
    let run = || {
        let r = aokit(&["batch", s(&lib), "-o", s(&out), "--set", "samples=4", "-q"]);
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        read_json(&out.join("summary.json"))
    };
    assert_eq!(run()["baked"], 1);
    assert_eq!(run()["current"], 1);
    // The same document, its buffer file one byte longer (still valid): stale, baked again.
    let mut longer = bin.clone();
    longer.push(0);
    std::fs::write(lib.join("x buffer.bin"), &longer).unwrap();
    let third = run();
    assert_eq!(third["baked"], 1, "{third}");
    assert_eq!(third["assets"][0]["output"], "x.ao.glb");
}

/// A one-triangle `.gltf` whose buffer is the file `uri` names (written with the triangle's
/// bytes at `bin`).
fn gltf_with_buffer(gltf: &Path, uri: &str, bin: &Path) {
    let bytes: Vec<u8> = [0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]
        .iter()
        .flat_map(|x| x.to_le_bytes())
        .collect();
    std::fs::create_dir_all(bin.parent().unwrap()).unwrap();
    std::fs::write(bin, bytes).unwrap();
    let json = serde_json::json!({
        "asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}], "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
        "buffers": [{"byteLength": 36, "uri": uri}],
        "bufferViews": [{"buffer": 0, "byteLength": 36}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
                       "min": [0, 0, 0], "max": [1, 1, 0]}]
    });
    std::fs::create_dir_all(gltf.parent().unwrap()).unwrap();
    std::fs::write(gltf, serde_json::to_vec(&json).unwrap()).unwrap();
}

/// A batch's assets read only inside its input folder; a single bake inside the folder above
/// the input's own; `--allow-outside-root` lifts both, and an asset's options cannot.
#[test]
fn references_outside_the_root_are_refused_unless_allowed() {
    let dir = tempfile::tempdir().unwrap();
    let lib = dir.path().join("lib");
    // Inside the batch: lib/inside.gltf → lib/bin/a.bin. Outside it: lib/outside.gltf →
    // ../shared.bin (dir/shared.bin).
    gltf_with_buffer(
        &lib.join("inside.gltf"),
        "bin/a.bin",
        &lib.join("bin/a.bin"),
    );
    gltf_with_buffer(
        &lib.join("outside.gltf"),
        "../shared.bin",
        &dir.path().join("shared.bin"),
    );
    let out = dir.path().join("out");
    let batch = |extra: &[&str]| {
        let mut args = vec![
            "batch",
            s(&lib),
            "-o",
            s(&out),
            "--quiet",
            "--set",
            "samples=4",
        ];
        args.extend_from_slice(extra);
        aokit(&args)
    };
    let r = batch(&[]);
    assert_eq!(
        r.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&r.stderr)
    );
    let summary = read_json(&out.join("summary.json"));
    assert_eq!(by_input(&summary, "inside.gltf")["status"], "baked");
    let failed = by_input(&summary, "outside.gltf");
    assert_eq!(failed["status"], "failed");
    let e = failed["error"].as_str().unwrap();
    assert!(
        e.contains("'../shared.bin' is not a file inside") && !e.contains("36"),
        "{e}"
    );
    assert!(!out.join("outside.gltf").exists() && !out.join("outside.ply").exists());
    // An asset's own options cannot lift the batch's root.
    let manifest = dir.path().join("lib/batch.json");
    std::fs::write(
        &manifest,
        r#"{"aokit_batch": 1, "assets": [{"input": "outside.gltf", "options": {"samples": 4, "allow_outside_root": true}}]}"#,
    )
    .unwrap();
    let out2 = dir.path().join("out2");
    let r = aokit(&["batch", s(&manifest), "-o", s(&out2), "--quiet"]);
    // Refused when the plan is checked, before any work, like every other bad option.
    assert_eq!(r.status.code(), Some(2));
    let e = String::from_utf8_lossy(&r.stderr);
    assert!(
        e.contains("asset 0 (outside.gltf)") && e.contains("an option of the whole batch"),
        "{e}"
    );
    assert!(!out2.join("summary.json").exists() && !out2.join("outside.ply").exists());
    // The whole batch may.
    let r = batch(&["--allow-outside-root"]);
    assert_eq!(
        r.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&r.stderr)
    );
    assert_eq!(
        by_input(&read_json(&out.join("summary.json")), "outside.gltf")["status"],
        "baked"
    );

    // A single bake: the folder above the input's own is inside, two levels up is not.
    let one = dir.path().join("one.ply");
    let r = aokit(&[
        "bake",
        s(&lib.join("outside.gltf")),
        "-o",
        s(&one),
        "--samples",
        "4",
        "--quiet",
    ]);
    assert_eq!(
        r.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&r.stderr)
    );
    let deep = lib.join("deep/x.gltf");
    gltf_with_buffer(&deep, "../../shared.bin", &dir.path().join("shared.bin"));
    let two = dir.path().join("two.ply");
    for extra in [&[][..], &["--max-distance", "1"][..]] {
        let mut args = vec!["bake", s(&deep), "-o", s(&two), "--samples", "4"];
        args.extend(extra);
        let r = aokit(&args);
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(2), "{err}");
        assert!(
            err.contains("'../../shared.bin' is not a file inside") && err.lines().count() == 1,
            "{err}"
        );
        assert!(!two.exists());
    }
    let r = aokit(&[
        "bake",
        s(&deep),
        "-o",
        s(&two),
        "--samples",
        "4",
        "--quiet",
        "--allow-outside-root",
    ]);
    assert_eq!(
        r.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&r.stderr)
    );
    assert!(two.exists());
}
