//! `aokit bench conformance`: the conformance matrix ([`aokit::eval::conformance`]) on the
//! built-in corpus and, with `--corpus DIR`, on every mesh or scene file in a folder.

use crate::common;
use aokit::eval::conformance::{self, AssetClass, Size, Verdict};
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct ConformanceArgs {
    /// Also judge every .obj, .ply, .gltf, .glb and scene .json file in this folder, each as
    /// its own class named by its file name.
    #[arg(long)]
    pub corpus: Option<PathBuf>,
    /// Only these methods (comma-separated registry names); default: every registered method.
    #[arg(long)]
    pub methods: Option<String>,
    /// The full corpus: a 4096-ray reference and 320 × 240 views (default: the quick one CI
    /// runs, 1024 rays and 96 × 72).
    #[arg(long)]
    pub full: bool,
    /// Leave out the built-in classes (with --corpus: judge only the folder's files).
    #[arg(long)]
    pub no_builtin: bool,
    /// The tuning members of the classes that have two (touching-parts, deep-cavity,
    /// enclosed-parts, open-shells) instead of the corpus the matrix judges: what parameters,
    /// tolerances and known limits are chosen on.
    #[arg(long, conflicts_with = "no_builtin")]
    pub tuning: bool,
    /// Write the cells as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    #[arg(long)]
    pub threads: Option<usize>,
    #[arg(long, short)]
    pub quiet: bool,
}

pub fn run(a: ConformanceArgs) -> anyhow::Result<()> {
    common::setup_threads(a.threads)?;
    let methods: Vec<String> = a
        .methods
        .as_deref()
        .map(|m| m.split(',').map(|s| s.trim().to_string()).collect())
        .unwrap_or_default();
    for m in &methods {
        aokit::registry::info(m)?;
    }
    let mut classes = if a.no_builtin {
        Vec::new()
    } else if a.tuning {
        conformance::tuning_corpus()?
    } else {
        conformance::corpus()?
    };
    if let Some(dir) = &a.corpus {
        let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
            .map_err(|e| aokit::Error::io(dir, &e))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.is_file() && aokit::mesh::io::Format::from_path(p).is_ok())
            .collect();
        files.sort();
        if files.is_empty() {
            anyhow::bail!("{}: no mesh or scene files in this folder", dir.display());
        }
        for path in files {
            let (scene, _) = common::load_at(&path, a.quiet, 0.0)?;
            classes.push(AssetClass {
                name: path
                    .file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_default(),
                breaks: format!("from {}", dir.display()),
                scene,
            });
        }
    }
    if classes.is_empty() {
        anyhow::bail!("--no-builtin needs --corpus DIR");
    }
    let size = if a.full { Size::Full } else { Size::Quick };
    let names: Vec<&str> = methods.iter().map(String::as_str).collect();
    let quiet = a.quiet;
    let cells = conformance::run(&classes, &names, size, a.seed, &|c| {
        if !quiet {
            eprintln!(
                "{} on {} ({}): RMSE {:.4} in {:.2} s",
                c.method,
                c.class,
                conformance::kind_name(c.receivers),
                c.rmse,
                c.seconds
            );
        }
    })?;
    println!("Classes:");
    for c in &classes {
        println!("- `{}`: {}", c.name, c.breaks);
    }
    println!();
    print!("{}", conformance::to_markdown(&cells));
    if let Some(path) = &a.json {
        let text = serde_json::to_string_pretty(&conformance::to_json(&cells))?;
        aokit::mesh::io::write_atomic(path, |w| w.write_all(text.as_bytes()))?;
    }
    let failed = cells
        .iter()
        .filter(|c| matches!(c.verdict, Verdict::Fail | Verdict::Undeclared))
        .count();
    if failed > 0 {
        anyhow::bail!(
            "{failed} of {} cells fail their method's tolerance",
            cells.len()
        );
    }
    Ok(())
}
