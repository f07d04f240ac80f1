//! `aokit compare`: methods against a high-sample reference on the same vertices.

use crate::common;
use aokit::eval::compare::{compare_vertices, default_rows, row, RowSpec};
use aokit::method::Params;
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct CompareArgs {
    /// Input mesh (.obj, .ply, .gltf, .glb).
    pub input: PathBuf,
    /// Rows to run: `method[@preset][:name=value;name=value]`, comma-separated (presets: `aokit
    /// methods`). Default: every method's comparison presets.
    #[arg(long)]
    pub methods: Option<String>,
    /// Samples of the reference the rows are judged against.
    #[arg(long, default_value_t = 4096)]
    pub reference_samples: u32,
    /// Ignore occluders farther than this, in every row and in the reference.
    #[arg(long)]
    pub max_distance: Option<f32>,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Also write the table as JSON to this file.
    #[arg(long)]
    pub json: Option<PathBuf>,
    #[arg(long)]
    pub threads: Option<usize>,
    #[arg(long, short)]
    pub quiet: bool,
}

/// Parses `reference:samples=16;seed=3,lightsphere@258x512,hemiraster` into rows.
fn parse_rows(s: &str, max_distance: f32, seed: u64) -> anyhow::Result<Vec<RowSpec>> {
    let mut rows = Vec::new();
    for item in s.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        let (head, rest) = item.split_once(':').unwrap_or((item, ""));
        let (name, preset) = match head.split_once('@') {
            Some((n, p)) => (n, Some(p)),
            None => (head, None),
        };
        let extra = Params::parse_list(&rest.replace(';', ","))?;
        rows.push(row(name, preset, &extra, max_distance, seed)?);
    }
    if rows.is_empty() {
        anyhow::bail!("--methods lists no method");
    }
    Ok(rows)
}

pub fn run(a: CompareArgs) -> anyhow::Result<()> {
    common::setup_threads(a.threads)?;
    if let Some(d) = a.max_distance {
        if d.is_nan() || d <= 0.0 {
            anyhow::bail!("--max-distance must be positive");
        }
    }
    if a.reference_samples == 0 {
        anyhow::bail!("--reference-samples must be at least 1");
    }
    let max_distance = a.max_distance.unwrap_or(f32::INFINITY);
    let rows = match &a.methods {
        Some(s) => parse_rows(s, max_distance, a.seed)?,
        None => default_rows(max_distance, a.seed),
    };
    // Fail on unknown methods or parameters before the expensive reference runs.
    for r in &rows {
        aokit::registry::create(&r.method, &r.params)?;
    }
    let (scene, _) = common::load(&a.input, a.quiet)?;
    let pb = common::progress_bar(
        scene.vertex_count() as u64 * (rows.len() as u64 + 1),
        "comparing",
        a.quiet,
    );
    let report = compare_vertices(
        &scene,
        &a.input.display().to_string(),
        &rows,
        a.reference_samples,
        max_distance,
        a.seed,
        &|n| pb.inc(n),
    )?;
    pb.finish_and_clear();
    print!("{}", report.to_markdown());
    if let Some(path) = &a.json {
        let text = serde_json::to_string_pretty(&report.to_json())?;
        aokit::mesh::io::write_atomic(path, |w| w.write_all(text.as_bytes()))?;
    }
    Ok(())
}
