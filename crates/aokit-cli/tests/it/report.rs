//! `aokit report` end to end on its smoke suite (every stage at tiny sizes), and its refusals.

use serde_json::Value;
use std::process::{Command, Output};

fn aokit(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_aokit"))
        .args(args)
        .output()
        .expect("aokit runs")
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("a number: {v}"))
}

#[test]
#[ignore = "slow suite (about 4 minutes on 2 cores): `cargo test --workspace --release -- --ignored` runs it, and .ci/run does"]
fn smoke_suite_writes_a_complete_report_whose_numbers_come_from_results_json() {
    let dir = tempfile::tempdir().unwrap();
    // AOKIT_KEEP_REPORT=DIR writes the report into DIR/report and keeps it: .ci/run opens that
    // page in Chromium instead of running the report a second time.
    let kept = std::env::var_os("AOKIT_KEEP_REPORT").map(std::path::PathBuf::from);
    let root = kept.clone().unwrap_or_else(|| dir.path().to_path_buf());
    let out = root.join("report");
    if kept.is_some() {
        let _ = std::fs::remove_dir_all(&out);
        std::fs::create_dir_all(&root).unwrap();
    }
    let o = aokit(&[
        "report",
        "--suite",
        "smoke",
        "-o",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        !root.join("report.partial").exists(),
        "the partial folder is gone"
    );
    let results: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    assert_eq!(results["aokit_report"], 1);
    assert_eq!(results["suite"]["name"], "smoke");

    // Table 1: every registered method and pose model, each column measured or marked n/a.
    let table1 = results["table1"].as_array().unwrap();
    let listed = String::from_utf8(aokit(&["methods"]).stdout).unwrap();
    let names: Vec<&str> = table1
        .iter()
        .map(|r| r["method"].as_str().unwrap())
        .collect();
    for line in listed.lines().filter(|l| !l.starts_with(' ')) {
        let name = line.split_whitespace().next().unwrap();
        assert!(names.contains(&name), "Table 1 lacks {name}");
    }
    for r in table1 {
        for col in ["p", "i", "s", "d"] {
            let sym = r[col]["symbol"].as_str().unwrap();
            assert!(
                ["+", "-", "≪", "n/a"].contains(&sym),
                "{} {col}: {sym}",
                r["method"]
            );
        }
    }
    let row = |m: &str| table1.iter().find(|r| r["method"] == m).unwrap();
    // What must hold whatever the sizes: the reference reproduces every effect; the object-space
    // methods have no self-occlusion (the meshes alone are open to them) and need precomputation;
    // the pose models are one character, with no other object.
    for col in ["i", "s", "d"] {
        assert_eq!(row("reference")[col]["symbol"], "+", "reference {col}");
    }
    for m in ["fields", "grid"] {
        assert_eq!(row(m)["s"]["symbol"], "-");
        assert!(
            f(&row(m)["s"]["captured"]).abs() < 1e-9,
            "open: exactly the baseline"
        );
        assert_eq!(row(m)["p"]["symbol"], "+");
        assert_eq!(row(m)["i"]["symbol"], "+", "{m} on the other objects");
    }
    assert_eq!(row("linear")["i"]["symbol"], "n/a");
    assert_eq!(
        row("lightsphere")["complexity"][0]["variable"],
        "directions"
    );
    assert_eq!(row("gtao")["complexity"][0]["variable"], "pixels");

    // The files the page shows exist; every table has its section and its numbers there.
    let html = std::fs::read_to_string(out.join("index.html")).unwrap();
    let md = std::fs::read_to_string(out.join("table1.md")).unwrap();
    assert!(!html.contains("<script"));
    let tables = results["tables"].as_array().unwrap();
    assert!(tables.len() >= 8, "{} tables", tables.len());
    for t in tables {
        let id = t["id"].as_str().unwrap();
        let start = html
            .find(&format!("<section id=\"{id}\">"))
            .unwrap_or_else(|| panic!("{id}"));
        let section = &html[start..start + html[start..].find("</section>").unwrap()];
        for r in t["rows"].as_array().unwrap() {
            assert!(
                section.contains(&format!("<td>{:.4}</td>", f(&r["rmse"]))),
                "{id} {}",
                r["method"]
            );
            assert!(f(&r["rmse"]).is_finite() && f(&r["rmse"]) >= 0.0);
            for key in ["ao", "error"] {
                if let Some(img) = r["images"][key].as_str() {
                    assert!(out.join(img).is_file(), "{img}");
                    assert!(section.contains(&format!("src=\"{img}\"")), "{img}");
                }
            }
        }
        let reference = t["images"]["reference"].as_str().unwrap();
        assert!(out.join(reference).is_file());
        assert!(out.join(t["plot"].as_str().unwrap()).is_file());
        // Pictures are the size the suite says.
        let img = image::open(out.join(reference)).unwrap();
        assert_eq!(img.width(), f(&t["images"]["width"]) as u32);
    }
    for p in results["sweep_plots"].as_array().unwrap() {
        let svg = std::fs::read_to_string(out.join(p["file"].as_str().unwrap())).unwrap();
        assert!(svg.starts_with("<svg"));
    }
    // Table 1's captured fractions, as printed, are results.json's.
    for r in table1 {
        let line = md
            .lines()
            .find(|l| l.starts_with(&format!("| {} |", r["method"].as_str().unwrap())))
            .unwrap();
        for col in ["i", "s", "d"] {
            if let Some(c) = r[col]["captured"].as_f64() {
                assert!(
                    line.contains(&format!("({c:.2})")),
                    "{line} lacks {col} {c:.2}"
                );
            }
        }
    }
    // The printed table is table1.md.
    assert_eq!(String::from_utf8(o.stdout).unwrap(), md);

    // Run again on one thread into the same folder, named with a trailing separator: the
    // earlier report is replaced (the partial folder built beside it, not inside), and every
    // error and captured fraction is the same as on two threads.
    let slashed = format!("{}/", out.display());
    let o = aokit(&[
        "report",
        "--suite",
        "smoke",
        "-o",
        &slashed,
        "--quiet",
        "--threads",
        "1",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.join("results.json").is_file() && !out.join(".partial").exists());
    assert!(!root.join("report.partial").exists());
    let again: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    assert_eq!(again["machine"]["threads"], 1);
    for (a, b) in tables.iter().zip(again["tables"].as_array().unwrap()) {
        assert_eq!(
            a["reference"]["mean_std_error"],
            b["reference"]["mean_std_error"]
        );
        for (ra, rb) in a["rows"]
            .as_array()
            .unwrap()
            .iter()
            .zip(b["rows"].as_array().unwrap())
        {
            for key in ["rmse", "mae", "max_abs", "bias", "captured"] {
                assert_eq!(ra[key], rb[key], "{} {} {key}", a["id"], ra["method"]);
            }
        }
    }
}

#[test]
fn refusals_are_one_line_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let o = aokit(&[
        "report",
        "--suite",
        "huge",
        "-o",
        dir.path().join("r").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("unknown suite 'huge'") && err.lines().count() == 1,
        "{err}"
    );
    assert!(!dir.path().join("r").exists());

    // A folder of someone's files is not overwritten.
    let mine = dir.path().join("mine");
    std::fs::create_dir(&mine).unwrap();
    std::fs::write(mine.join("notes.txt"), "keep").unwrap();
    let o = aokit(&["report", "--suite", "smoke", "-o", mine.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("not an aokit report") && err.lines().count() == 1,
        "{err}"
    );
    assert_eq!(
        std::fs::read_to_string(mine.join("notes.txt")).unwrap(),
        "keep"
    );

    // The current folder is no report folder to replace.
    let o = aokit(&["report", "--suite", "smoke", "-o", "."]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("name a folder"));

    // Redrawing needs a report's results.json.
    let fake = dir.path().join("fake");
    std::fs::create_dir(&fake).unwrap();
    std::fs::write(fake.join("results.json"), r#"{"aokit_report": 7}"#).unwrap();
    let o = aokit(&["report", "--redraw", "-o", fake.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("version 7") && err.lines().count() == 1,
        "{err}"
    );
    assert!(!fake.join("index.html").exists());

    // A README without the markers is refused before anything runs.
    let readme = dir.path().join("README.md");
    std::fs::write(&readme, "# no table here\n").unwrap();
    let o = aokit(&[
        "report",
        "--suite",
        "smoke",
        "-o",
        dir.path().join("r2").to_str().unwrap(),
        "--readme",
        readme.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("table1:begin"));
    assert!(!dir.path().join("r2").exists() && !dir.path().join("r2.partial").exists());
}
