//! `aokit report`: every registered method (and pose model) on a fixed suite against the
//! reference — the report's Table 1 measured, with pictures, plots and every number in
//! results.json.
//!
//! The folder is built beside its destination (`DIR.partial`) and moved into place only when
//! complete, so a failed run leaves no half-written report; an existing folder is replaced only
//! if it holds an earlier aokit report. The suite's meshes, scene and characters are embedded
//! in the binary, so the report runs anywhere.

mod measure;
mod page;
mod pictures;
mod plots;
mod suite;
mod sweeps;
mod table1;

use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(clap::Args, Debug)]
pub struct ReportArgs {
    /// Which suite: quick (a few minutes on 2 cores), default (every compared preset, both
    /// characters, larger sizes), or smoke (tiny sizes, to test the pipeline).
    #[arg(long, default_value = "default")]
    pub suite: String,
    /// The folder to write (index.html, results.json, table1.md, images/, plots/).
    #[arg(short, long)]
    pub output: PathBuf,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Also put Table 1 into this Markdown file, between the lines `<!-- table1:begin -->` and
    /// `<!-- table1:end -->` (the README's table).
    #[arg(long)]
    pub readme: Option<PathBuf>,
    /// Redraw the page, table1.md and the plots of the report in -o DIR from its results.json,
    /// measuring nothing (its pictures stay as they are).
    #[arg(long)]
    pub redraw: bool,
    #[arg(long)]
    pub threads: Option<usize>,
    #[arg(long, short)]
    pub quiet: bool,
}

/// The suite's files, as shipped in `assets/`.
const ASSETS: &[(&str, &[u8])] = &[
    ("stanford-bunny.obj", crate::demo::BUNNY_OBJ),
    ("spot.obj", aokit::assets::SPOT_OBJ),
    ("teapot.obj", aokit::assets::TEAPOT_OBJ),
    (
        "scenes/contact.json",
        include_bytes!("../../../../assets/scenes/contact.json"),
    ),
    (
        "animated/CesiumMan.glb",
        include_bytes!("../../../../assets/animated/CesiumMan.glb"),
    ),
    (
        "animated/Fox.glb",
        include_bytes!("../../../../assets/animated/Fox.glb"),
    ),
];

pub const TABLE_BEGIN: &str = "<!-- table1:begin -->";
pub const TABLE_END: &str = "<!-- table1:end -->";

fn io(path: &Path) -> impl Fn(std::io::Error) -> aokit::Error + '_ {
    move |e| aokit::Error::io(path, &e)
}

/// Whether `dir` may be written: absent, empty, or an earlier report.
fn check_destination(dir: &Path) -> anyhow::Result<()> {
    if !dir.exists() {
        return Ok(());
    }
    if !dir.is_dir() {
        anyhow::bail!("{}: exists and is not a folder", dir.display());
    }
    let empty = std::fs::read_dir(dir).map_err(io(dir))?.next().is_none();
    let results = dir.join("results.json");
    let is_report = std::fs::read_to_string(&results)
        .ok()
        .and_then(|t| serde_json::from_str::<Value>(&t).ok())
        .is_some_and(|v| v.get("aokit_report").is_some());
    if !empty && !is_report {
        anyhow::bail!(
            "{}: not empty and not an aokit report (no results.json of one); choose a new folder",
            dir.display()
        );
    }
    Ok(())
}

/// What the report says about the machine.
fn machine() -> Value {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    json!({
        "cpu": cpu,
        "cores": cores,
        "threads": rayon::current_num_threads(),
        "os": std::env::consts::OS,
        "arch": std::env::consts::ARCH,
        "summary": format!("{cpu}, {cores} cores"),
    })
}

/// The current UTC time as `YYYY-MM-DD HH:MM UTC`.
fn now_utc() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs()) as i64;
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    let (y, m, d) = civil_from_days(days);
    format!(
        "{y:04}-{m:02}-{d:02} {:02}:{:02} UTC",
        rem / 3600,
        rem % 3600 / 60
    )
}

/// Days since 1970-01-01 → (year, month, day) in the proleptic Gregorian calendar.
fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    (yoe + era * 400 + i64::from(m <= 2), m, d)
}

/// Replaces what lies between the Table 1 markers of `text` with `table`.
pub fn splice(text: &str, table: &str) -> Option<String> {
    let start = text.find(TABLE_BEGIN)? + TABLE_BEGIN.len();
    let end = start + text[start..].find(TABLE_END)?;
    Some(format!("{}\n{}{}", &text[..start], table, &text[end..]))
}

/// Writes every output file of `results` into `dir`: plots, results.json, table1.md, index.html.
fn write_outputs(dir: &Path, results: &mut Value) -> anyhow::Result<()> {
    let plots = dir.join("plots");
    std::fs::create_dir_all(&plots).map_err(io(&plots))?;
    for t in results["tables"].as_array_mut().into_iter().flatten() {
        let id = t["id"].as_str().unwrap_or("table").to_string();
        let file = format!("plots/{}.svg", crate::common::file_stem(&id));
        let svg = plots::error_against_time(t)?;
        std::fs::write(dir.join(&file), svg).map_err(io(&dir.join(&file)))?;
        t["plot"] = json!(file);
    }
    let sweeps: Vec<Value> = results["sweeps"].as_array().cloned().unwrap_or_default();
    let mut variables: Vec<String> = sweeps
        .iter()
        .filter_map(|s| s["variable"].as_str().map(str::to_string))
        .collect();
    variables.sort();
    variables.dedup();
    let mut sweep_plots = Vec::new();
    for v in &variables {
        let of: Vec<&Value> = sweeps
            .iter()
            .filter(|s| s["variable"] == v.as_str())
            .collect();
        let file = format!("plots/sweep-{}.svg", crate::common::file_stem(v));
        std::fs::write(dir.join(&file), plots::sweep(v, &of)?).map_err(io(&dir.join(&file)))?;
        sweep_plots.push(json!({"variable": v, "file": file}));
    }
    results["sweep_plots"] = json!(sweep_plots);
    let text = serde_json::to_string_pretty(results)?;
    let path = dir.join("results.json");
    std::fs::write(&path, text).map_err(io(&path))?;
    let path = dir.join("table1.md");
    std::fs::write(&path, table1::markdown(results)).map_err(io(&path))?;
    let path = dir.join("index.html");
    std::fs::write(&path, page::render(results)).map_err(io(&path))?;
    Ok(())
}

fn measure_all(
    suite: &'static suite::Suite,
    a: &ReportArgs,
    work: &Path,
    assets: &Path,
) -> anyhow::Result<Value> {
    let t0 = Instant::now();
    let ctx = measure::Ctx {
        suite,
        out: work,
        assets,
        seed: a.seed,
        quiet: a.quiet,
    };
    let mut tables = measure::self_occlusion(&ctx)?;
    tables.extend(measure::rigid_scene(&ctx)?);
    let mut characters = Vec::new();
    for case in suite.characters {
        let (t, info) = measure::character(&ctx, case)?;
        tables.extend(t);
        characters.push(info);
    }
    let sweeps = sweeps::sweeps(&ctx)?;
    let table1 = table1::derive(&tables, &sweeps);
    let command = format!(
        "aokit report --suite {}{} -o {}",
        suite.name,
        if a.seed != 0 {
            format!(" --seed {}", a.seed)
        } else {
            String::new()
        },
        a.output.display()
    );
    Ok(json!({
        "aokit_report": 1,
        "version": env!("CARGO_PKG_VERSION"),
        "command": command,
        "suite": suite.to_json(),
        "machine": machine(),
        "date": now_utc(),
        "seconds": t0.elapsed().as_secs_f64(),
        "signal_threshold": measure::SIGNAL_THRESHOLD,
        "heat_map_range": measure::HEAT_RANGE,
        "tables": tables,
        "characters": characters,
        "sweeps": sweeps,
        "table1": table1,
    }))
}

/// `--redraw`: the outputs drawn again from an existing report's results.json.
fn redraw(output: &Path, quiet: bool, readme: Option<(PathBuf, String)>) -> anyhow::Result<()> {
    let path = output.join("results.json");
    let text = std::fs::read_to_string(&path).map_err(io(&path))?;
    let mut results: Value = serde_json::from_str(&text)
        .map_err(|e| anyhow::anyhow!("{}: not JSON ({e})", path.display()))?;
    match results.get("aokit_report").and_then(Value::as_u64) {
        Some(1) => {}
        Some(v) => anyhow::bail!(
            "{}: an aokit report of version {v}; this aokit draws version 1",
            path.display()
        ),
        None => anyhow::bail!("{}: not an aokit report's results", path.display()),
    }
    write_outputs(output, &mut results)?;
    finish(&results, readme, quiet, output)
}

/// Table 1 into the README (when asked) and on stdout.
fn finish(
    results: &Value,
    readme: Option<(PathBuf, String)>,
    quiet: bool,
    dir: &Path,
) -> anyhow::Result<()> {
    let table = table1::markdown(results);
    if let Some((path, text)) = readme {
        let spliced = splice(&text, &table).expect("checked before");
        aokit::mesh::io::write_atomic(&path, |w| w.write_all(spliced.as_bytes()))?;
    }
    print!("{table}");
    if !quiet {
        eprintln!("aokit report: wrote {}", dir.join("index.html").display());
    }
    Ok(())
}

pub fn run(a: ReportArgs) -> anyhow::Result<()> {
    crate::common::setup_threads(a.threads)?;
    // Without trailing separators, so that DIR.partial lies beside DIR, not inside it.
    let output: PathBuf = a.output.components().collect();
    if output.file_name().is_none() {
        anyhow::bail!("{}: name a folder for the report", a.output.display());
    }
    let suite = suite::suite(&a.suite)?;
    check_destination(&output)?;
    let readme = match &a.readme {
        Some(path) => {
            let text = std::fs::read_to_string(path).map_err(io(path))?;
            if splice(&text, "").is_none() {
                anyhow::bail!(
                    "{}: has no lines {TABLE_BEGIN} … {TABLE_END} to put Table 1 between",
                    path.display()
                );
            }
            Some((path.clone(), text))
        }
        None => None,
    };
    if a.redraw {
        return redraw(&output, a.quiet, readme);
    }
    let mut partial = output.clone().into_os_string();
    partial.push(".partial");
    let work = PathBuf::from(partial);
    if work.exists() {
        std::fs::remove_dir_all(&work).map_err(io(&work))?;
    }
    std::fs::create_dir_all(&work).map_err(io(&work))?;
    let result = (|| -> anyhow::Result<Value> {
        let assets = work.join(".assets");
        for (name, bytes) in ASSETS {
            let path = assets.join(name);
            std::fs::create_dir_all(path.parent().expect("a file in a folder"))
                .map_err(io(&path))?;
            std::fs::write(&path, bytes).map_err(io(&path))?;
        }
        let mut results = measure_all(suite, &a, &work, &assets)?;
        std::fs::remove_dir_all(&assets).map_err(io(&assets))?;
        write_outputs(&work, &mut results)?;
        Ok(results)
    })();
    let results = match result {
        Ok(r) => r,
        Err(e) => {
            let _ = std::fs::remove_dir_all(&work);
            return Err(e);
        }
    };
    if output.exists() {
        std::fs::remove_dir_all(&output).map_err(io(&output))?;
    }
    std::fs::rename(&work, &output).map_err(io(&output))?;
    finish(&results, readme, a.quiet, &output)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dates() {
        assert_eq!(civil_from_days(0), (1970, 1, 1));
        assert_eq!(civil_from_days(20_799), (2026, 12, 12));
        assert_eq!(civil_from_days(11_016), (2000, 2, 29));
    }

    #[test]
    fn splices_between_the_markers() {
        let text = format!("a\n{TABLE_BEGIN}\nold\n{TABLE_END}\nb\n");
        let out = splice(&text, "| new |\n").unwrap();
        assert_eq!(out, format!("a\n{TABLE_BEGIN}\n| new |\n{TABLE_END}\nb\n"));
        assert_eq!(splice(&out, "| new |\n").unwrap(), out, "idempotent");
        assert!(splice("no markers", "x").is_none());
    }

    #[test]
    fn refuses_a_folder_that_is_not_a_report() {
        let dir = tempfile::tempdir().unwrap();
        assert!(check_destination(&dir.path().join("new")).is_ok());
        assert!(check_destination(dir.path()).is_ok(), "empty");
        std::fs::write(dir.path().join("notes.txt"), "mine").unwrap();
        let e = check_destination(dir.path()).unwrap_err().to_string();
        assert!(e.contains("not an aokit report"), "{e}");
        std::fs::write(dir.path().join("results.json"), r#"{"aokit_report": 1}"#).unwrap();
        assert!(
            check_destination(dir.path()).is_ok(),
            "an earlier report is replaced"
        );
    }

    /// The README's Table 1 is the committed run's: docs/report/table1.md, drawn from
    /// docs/report/results.json by this code, and every picture it shows is there.
    #[test]
    fn readme_table_is_the_committed_run() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let read = |p: &str| std::fs::read_to_string(root.join(p)).unwrap();
        let results: Value = serde_json::from_str(&read("docs/report/results.json")).unwrap();
        assert_eq!(results["aokit_report"], 1);
        let md = table1::markdown(&results);
        assert_eq!(
            read("docs/report/table1.md"),
            md,
            "table1.md is results.json's"
        );
        let readme = read("README.md");
        assert_eq!(
            splice(&readme, &md).unwrap(),
            readme,
            "README's Table 1 is docs/report/table1.md"
        );
        for part in readme.split("](docs/report/").skip(1) {
            let file = &part[..part.find(')').unwrap()];
            assert!(
                root.join("docs/report").join(file).is_file(),
                "README shows docs/report/{file}"
            );
        }
    }
}
