//! Runs methods on the same receivers as a high-sample reference and tabulates their errors.
//!
//! The reference uses seed `seed + 1`, so rows that are themselves reference estimates (at
//! lower sample counts, seed `seed`) are independent of it. Metrics cover the receivers that
//! carry a value: vertices used by a face, or pixels that hit the scene.

use crate::error::Result;
use crate::eval::metrics::{error_stats, ErrorStats};
use crate::method::{Params, Progress, ReceiverKind, Receivers};
use crate::raster::Camera;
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

/// Parses one row as written on the command line, `method[@preset][:name=value;...]`.
pub fn parse_row(item: &str, max_distance: f32, seed: u64) -> Result<RowSpec> {
    let (head, rest) = item.split_once(':').unwrap_or((item, ""));
    let (name, preset) = match head.split_once('@') {
        Some((n, p)) => (n, Some(p)),
        None => (head, None),
    };
    let extra = Params::parse_list(&rest.replace(';', ","))?;
    row(name, preset, &extra, max_distance, seed)
}

/// The rows `compare` runs by default on receivers of `kind`: the presets marked `compare` of
/// every registered method that takes such receivers (the reference at 16, 64 and 256 samples
/// first), so each new method brings its own.
pub fn default_rows(kind: ReceiverKind, max_distance: f32, seed: u64) -> Vec<RowSpec> {
    registry::methods()
        .iter()
        // Inter-object methods need a reference of other objects only: asked for by name.
        .filter(|info| info.receivers.contains(&kind) && !info.inter_object)
        .flat_map(|info| {
            info.presets.iter().filter(|p| p.compare).map(|p| {
                row(info.name, Some(p.name), &Params::new(), max_distance, seed)
                    .expect("registered presets are valid")
            })
        })
        .collect()
}

/// Per-pixel results of a view comparison, for images and heat maps.
#[derive(Debug, Clone)]
pub struct PixelResults {
    pub width: u32,
    pub height: u32,
    /// Pixels that see the scene in the reference and in every row.
    pub covered: Vec<bool>,
    pub reference: Vec<f32>,
    /// One image per row, in row order.
    pub rows: Vec<Vec<f32>>,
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
    let mask = scene.world_mesh().used_vertices();
    let (report, _) = compare_on(
        scene,
        input,
        rows,
        &Receivers::Vertices,
        Some(mask),
        reference_samples,
        max_distance,
        seed,
        progress,
    )?;
    Ok(report)
}

/// Compares each row with a reference of `reference_samples` on the pixels of a camera view,
/// judged where the reference and every row see the scene.
#[allow(clippy::too_many_arguments)]
pub fn compare_pixels(
    scene: &Scene,
    input: &str,
    rows: &[RowSpec],
    camera: &Camera,
    width: u32,
    height: u32,
    reference_samples: u32,
    max_distance: f32,
    seed: u64,
    progress: Progress,
) -> Result<(CompareReport, PixelResults)> {
    let receivers = Receivers::Pixels {
        camera,
        width,
        height,
    };
    compare_on(
        scene,
        input,
        rows,
        &receivers,
        None,
        reference_samples,
        max_distance,
        seed,
        progress,
    )
    .map(|(report, images)| (report, images.expect("pixel comparisons keep their images")))
}

#[allow(clippy::too_many_arguments)]
fn compare_on(
    scene: &Scene,
    input: &str,
    rows: &[RowSpec],
    receivers: &Receivers,
    mask: Option<Vec<bool>>,
    reference_samples: u32,
    max_distance: f32,
    seed: u64,
    progress: Progress,
) -> Result<(CompareReport, Option<PixelResults>)> {
    // Inter-object methods are judged against occlusion by the other objects only; mixing them
    // with self-occluding methods in one table would judge one kind against the wrong truth.
    let mut inter = Vec::with_capacity(rows.len());
    for r in rows {
        let info = registry::info(&r.method)?;
        if !info.receivers.contains(&receivers.kind()) {
            return Err(crate::Error::parameter(format!(
                "method '{}' does not take {} receivers",
                r.method,
                match receivers.kind() {
                    ReceiverKind::Vertices => "vertex (use a view for image-space methods)",
                    ReceiverKind::Points => "point",
                    ReceiverKind::Pixels => "pixel",
                }
            )));
        }
        inter.push(info.inter_object);
    }
    let others = inter.iter().any(|&b| b);
    if others && inter.iter().any(|&b| !b) {
        return Err(crate::Error::parameter(
            "inter-object methods (grid) and methods with self-occlusion need separate comparisons",
        ));
    }
    let ref_params = Params::new()
        .with("samples", reference_samples)
        .with("max_distance", max_distance)
        .with("seed", seed.wrapping_add(1))
        .with("occluders", if others { "others" } else { "all" });
    let t0 = Instant::now();
    let mut reference = registry::create("reference", &ref_params)?;
    reference.prepare(scene)?;
    let truth = reference.evaluate(receivers, progress)?;
    let reference_seconds = t0.elapsed().as_secs_f64();

    let mut outputs = Vec::new();
    let mut out = Vec::new();
    for row in rows {
        let mut m = registry::create(&row.method, &row.params)?;
        let t = Instant::now();
        m.prepare(scene)?;
        let precompute_s = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let values = m.evaluate(receivers, progress)?;
        let evaluate_s = t.elapsed().as_secs_f64();
        out.push(CompareRow {
            method: row.method.clone(),
            preset: row.preset.clone(),
            params: m.params(),
            precompute_s,
            evaluate_s,
            memory_bytes: m.memory_bytes(),
            errors: ErrorStats::default(),
        });
        outputs.push(values);
    }
    // Pixels count where the reference and every row see the scene.
    let mask = mask.unwrap_or_else(|| {
        let mut m = truth
            .covered
            .clone()
            .unwrap_or_else(|| vec![true; truth.visibility.len()]);
        for o in &outputs {
            if let Some(c) = &o.covered {
                for (a, &b) in m.iter_mut().zip(c) {
                    *a &= b;
                }
            }
        }
        m
    });
    for (row, values) in out.iter_mut().zip(&outputs) {
        row.errors = error_stats(&values.visibility, &truth.visibility, Some(&mask));
    }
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
    let images = match *receivers {
        Receivers::Pixels { width, height, .. } => Some(PixelResults {
            width,
            height,
            covered: mask,
            reference: truth.visibility,
            rows: outputs.into_iter().map(|o| o.visibility).collect(),
        }),
        _ => None,
    };
    Ok((
        CompareReport {
            input: input.to_string(),
            receivers: used,
            reference_samples,
            reference_mean_std_error: mean_se,
            reference_seconds,
            rows: out,
        },
        images,
    ))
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
