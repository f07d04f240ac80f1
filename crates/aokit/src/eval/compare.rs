//! Runs methods on the same receivers as a high-sample reference and tabulates their errors.
//!
//! The reference uses seed `seed + 1`, so rows that are themselves reference estimates (at
//! lower sample counts, seed `seed`) are independent of it. Metrics cover the receivers that
//! carry a value: vertices used by a face, or pixels that hit the scene.

use crate::error::Result;
use crate::eval::metrics::{error_stats, ErrorStats};
use crate::method::{Params, Progress, Receivers};
use crate::registry;
use crate::scene::Scene;
use serde_json::json;
use std::collections::BTreeMap;
use std::time::Instant;

/// One row to run: a registered method with parameters, and a short label for its preset.
#[derive(Debug, Clone)]
pub struct RowSpec {
    pub method: String,
    pub preset: String,
    pub params: Params,
}

/// One row's measurements.
#[derive(Debug, Clone)]
pub struct CompareRow {
    pub method: String,
    pub preset: String,
    pub params: BTreeMap<String, String>,
    pub precompute_s: f64,
    pub evaluate_s: f64,
    pub memory_bytes: usize,
    pub errors: ErrorStats,
}

/// The whole comparison.
#[derive(Debug, Clone)]
pub struct CompareReport {
    pub input: String,
    pub receivers: usize,
    pub reference_samples: u32,
    pub reference_mean_std_error: f64,
    pub reference_seconds: f64,
    pub rows: Vec<CompareRow>,
}

/// A row for `method`: its preset's parameters (if any), then `extra`, with `max_distance`
/// and `seed` given to methods that declare them.
pub fn row(
    method: &str,
    preset: Option<&str>,
    extra: &Params,
    max_distance: f32,
    seed: u64,
) -> Result<RowSpec> {
    let info = registry::info(method)?;
    let declares = |n: &str| info.params.iter().any(|p| p.name == n);
    let mut params = Params::new();
    if declares("max_distance") {
        params = params.with("max_distance", max_distance);
    }
    if declares("seed") {
        params = params.with("seed", seed);
    }
    if let Some(name) = preset {
        params.0.extend(info.preset(name)?.0);
    }
    params.0.extend(extra.0.clone());
    let label = match (preset, extra.0.is_empty()) {
        (Some(p), true) => p.to_string(),
        (None, true) => "default".to_string(),
        (p, false) => {
            let kv: Vec<String> = extra.0.iter().map(|(k, v)| format!("{k}={v}")).collect();
            format!(
                "{}{}",
                p.map_or(String::new(), |p| format!("{p} ")),
                kv.join(";")
            )
        }
    };
    Ok(RowSpec {
        method: method.to_string(),
        preset: label,
        params,
    })
}

/// The rows `compare` runs by default: every registered method's presets marked `compare`
/// (the reference at 16, 64 and 256 samples first), so each new method brings its own.
pub fn default_rows(max_distance: f32, seed: u64) -> Vec<RowSpec> {
    registry::methods()
        .iter()
        .flat_map(|info| {
            info.presets.iter().filter(|p| p.compare).map(|p| {
                row(info.name, Some(p.name), &Params::new(), max_distance, seed)
                    .expect("registered presets are valid")
            })
        })
        .collect()
}

/// Compares each row with a reference of `reference_samples` on the scene's vertices.
pub fn compare_vertices(
    scene: &Scene,
    input: &str,
    rows: &[RowSpec],
    reference_samples: u32,
    max_distance: f32,
    seed: u64,
    progress: Progress,
) -> Result<CompareReport> {
    let ref_params = Params::new()
        .with("samples", reference_samples)
        .with("max_distance", max_distance)
        .with("seed", seed.wrapping_add(1));
    let t0 = Instant::now();
    let mut reference = registry::create("reference", &ref_params)?;
    reference.prepare(scene)?;
    let truth = reference.evaluate(&Receivers::Vertices, progress)?;
    let reference_seconds = t0.elapsed().as_secs_f64();
    let mask = scene.world_mesh().used_vertices();
    let used = mask.iter().filter(|&&u| u).count();
    let se = truth
        .std_error
        .as_ref()
        .expect("the reference reports its standard error");
    let mean_se = se
        .iter()
        .zip(&mask)
        .filter(|(_, &m)| m)
        .map(|(&s, _)| s as f64)
        .sum::<f64>()
        / used.max(1) as f64;

    let mut out = Vec::new();
    for row in rows {
        let mut m = registry::create(&row.method, &row.params)?;
        let t = Instant::now();
        m.prepare(scene)?;
        let precompute_s = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let values = m.evaluate(&Receivers::Vertices, progress)?;
        let evaluate_s = t.elapsed().as_secs_f64();
        out.push(CompareRow {
            method: row.method.clone(),
            preset: row.preset.clone(),
            params: m.params(),
            precompute_s,
            evaluate_s,
            memory_bytes: m.memory_bytes(),
            errors: error_stats(&values.visibility, &truth.visibility, Some(&mask)),
        });
    }
    Ok(CompareReport {
        input: input.to_string(),
        receivers: used,
        reference_samples,
        reference_mean_std_error: mean_se,
        reference_seconds,
        rows: out,
    })
}

impl CompareReport {
    /// The stable JSON contract (fields are added, never renamed).
    pub fn to_json(&self) -> serde_json::Value {
        json!({
            "input": self.input,
            "receivers": self.receivers,
            "reference": {
                "samples": self.reference_samples,
                "mean_std_error": self.reference_mean_std_error,
                "seconds": self.reference_seconds,
            },
            "rows": self.rows.iter().map(|r| json!({
                "method": r.method,
                "preset": r.preset,
                "params": r.params,
                "precompute_s": r.precompute_s,
                "evaluate_s": r.evaluate_s,
                "memory_bytes": r.memory_bytes,
                "rmse": r.errors.rmse,
                "mae": r.errors.mae,
                "max_abs": r.errors.max_abs,
                "bias": r.errors.bias,
            })).collect::<Vec<_>>(),
        })
    }

    /// A Markdown table, one row per method run.
    pub fn to_markdown(&self) -> String {
        let mut s = format!(
            "Compared on {} receivers of {} against the reference at {} samples (mean standard error {:.5}).\n\n",
            self.receivers, self.input, self.reference_samples, self.reference_mean_std_error
        );
        s.push_str("| method | preset | parameters | precompute s | evaluate s | memory bytes | RMSE | MAE | max abs error | bias |\n");
        s.push_str("|---|---|---|---:|---:|---:|---:|---:|---:|---:|\n");
        for r in &self.rows {
            let params: Vec<String> = r.params.iter().map(|(k, v)| format!("{k}={v}")).collect();
            s.push_str(&format!(
                "| {} | {} | {} | {:.3} | {:.3} | {} | {:.5} | {:.5} | {:.4} | {:+.5} |\n",
                r.method,
                r.preset,
                params.join(" "),
                r.precompute_s,
                r.evaluate_s,
                r.memory_bytes,
                r.errors.rmse,
                r.errors.mae,
                r.errors.max_abs,
                r.errors.bias
            ));
        }
        s
    }
}
