//! Runs methods on the same receivers as a high-sample reference and tabulates their errors.
//!
//! The reference uses seed `seed + 1`, so rows that are themselves reference estimates (at
//! lower sample counts, seed `seed`) are independent of it. Metrics cover the receivers that
//! carry a value: vertices used by a face, or pixels that hit the scene.

use crate::error::{Error, Result};
use crate::eval::metrics::{error_stats, pool, ErrorStats};
use crate::method::{AoMethod, AoOutput, FrameSequence, Params, Progress, ReceiverKind, Receivers};
use crate::methods::reference::OccluderSet;
use crate::raster::Camera;
use crate::registry;
use crate::scene::{Scene, SharedUse};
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
    /// Over every frame together.
    pub errors: ErrorStats,
    /// Per frame, in the report's frame order.
    pub frame_errors: Vec<ErrorStats>,
}

/// The whole comparison.
#[derive(Debug, Clone)]
pub struct CompareReport {
    pub input: String,
    pub receivers: usize,
    pub reference_samples: u32,
    pub reference_mean_std_error: f64,
    pub reference_seconds: f64,
    /// What the reference counts as occluders: every triangle, or (for inter-object methods,
    /// fields and grids) the other parts only.
    pub reference_occluders: OccluderSet,
    /// The animation times compared (one entry, 0, for a still scene).
    pub frame_times: Vec<f32>,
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
    let declares = |n: &str| info.declares(n);
    let mut params = Params::new();
    if declares("max_distance") {
        params = params.with("max_distance", max_distance);
    } else if max_distance.is_finite() {
        // Its rows would be judged against a reference cut at the distance while computing
        // unbounded AO.
        return Err(Error::parameter(format!(
            "method '{method}' has no 'max_distance' parameter, so it cannot be compared at max distance {max_distance}"
        )));
    }
    if declares("seed") {
        params = params.with("seed", seed);
    }
    if let Some(name) = preset {
        params.extend(&info.preset(name)?);
    }
    params.extend(extra);
    let label = match (preset, extra.is_empty()) {
        (Some(p), true) => p.to_string(),
        (None, true) => "default".to_string(),
        (p, false) => {
            let kv: Vec<String> = extra.iter().map(|(k, v)| format!("{k}={v}")).collect();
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

/// Compares each row with a reference of `reference_samples` on the scene's vertices, over
/// one or more frames (`(time, scene posed at that time)`; one method object per row sees
/// every frame in turn, so precomputation that survives a rigid motion is done once).
pub fn compare_vertices(
    frames: &[(f32, Scene)],
    input: &str,
    rows: &[RowSpec],
    reference_samples: u32,
    max_distance: f32,
    seed: u64,
    progress: Progress,
) -> Result<CompareReport> {
    let (report, _) = compare_on(
        frames,
        input,
        rows,
        &Receivers::Vertices,
        reference_samples,
        max_distance,
        seed,
        progress,
    )?;
    Ok(report)
}

/// Compares each row with a reference of `reference_samples` on the pixels of a camera view,
/// judged where the reference and every row see the scene; one [`PixelResults`] per frame.
#[allow(clippy::too_many_arguments)]
pub fn compare_pixels(
    frames: &[(f32, Scene)],
    input: &str,
    rows: &[RowSpec],
    camera: &Camera,
    width: u32,
    height: u32,
    reference_samples: u32,
    max_distance: f32,
    seed: u64,
    progress: Progress,
) -> Result<(CompareReport, Vec<PixelResults>)> {
    let receivers = Receivers::Pixels {
        camera,
        width,
        height,
    };
    compare_on(
        frames,
        input,
        rows,
        &receivers,
        reference_samples,
        max_distance,
        seed,
        progress,
    )
}

/// One row run over every frame: its outputs and what they cost.
#[derive(Debug, Clone)]
pub struct RowRun {
    pub params: BTreeMap<String, String>,
    /// The first frame's preparation.
    pub precompute_s: f64,
    /// Per frame, the mean over frames: evaluation, and from the second frame on the
    /// re-preparation too (moving the objects, rebuilding what a motion invalidates).
    pub evaluate_s: f64,
    pub memory_bytes: usize,
    /// One output per frame.
    pub outputs: Vec<AoOutput>,
}

/// Runs one method object over every frame in turn (so precomputation that survives a rigid
/// motion is done once), timing its preparation and evaluation.
pub fn run_method(
    method: &dyn AoMethod,
    frames: &[(f32, Scene)],
    receivers: &Receivers,
    progress: Progress,
) -> Result<RowRun> {
    let mut run = RowRun {
        params: method.params(),
        precompute_s: 0.0,
        evaluate_s: 0.0,
        memory_bytes: 0,
        outputs: Vec::with_capacity(frames.len()),
    };
    let mut sequence = FrameSequence::new(method);
    for (f, (_, scene)) in frames.iter().enumerate() {
        let built = scene.shared_built();
        let t = Instant::now();
        let p = sequence.frame(scene)?;
        // The scene's shared structures built before (by the judging reference) count as this
        // method's preparation too, as if it ran alone.
        let used = p.shared_use();
        let shared = SharedUse {
            world: used.world && built.world,
            bvh: used.bvh && built.bvh,
        };
        let prepare_s = t.elapsed().as_secs_f64() + scene.shared_seconds(shared);
        let t = Instant::now();
        let values = p.evaluate(receivers, progress)?;
        let evaluate_s = t.elapsed().as_secs_f64();
        if f == 0 {
            run.precompute_s = prepare_s;
            run.evaluate_s += evaluate_s;
        } else {
            run.evaluate_s += prepare_s + evaluate_s;
        }
        run.memory_bytes = run.memory_bytes.max(p.memory_bytes());
        run.outputs.push(values);
    }
    run.evaluate_s /= frames.len().max(1) as f64;
    Ok(run)
}

impl RowRun {
    /// Each frame's errors against `truth` on the receivers its mask judges.
    pub fn frame_errors(&self, truth: &[AoOutput], masks: &[Vec<bool>]) -> Vec<ErrorStats> {
        masks
            .iter()
            .enumerate()
            .map(|(f, mask)| {
                error_stats(
                    &self.outputs[f].visibility,
                    &truth[f].visibility,
                    Some(mask),
                )
            })
            .collect()
    }
}

/// [`run_method`] for a row spec, built through the registry.
pub fn run_row(
    row: &RowSpec,
    frames: &[(f32, Scene)],
    receivers: &Receivers,
    progress: Progress,
) -> Result<RowRun> {
    let m = registry::create(&row.method, &row.params)?;
    run_method(m.as_ref(), frames, receivers, progress)
}

/// The reference on every frame, with `occluders` counted, at exactly `seed`; and its seconds.
#[allow(clippy::too_many_arguments)]
pub fn reference_truth(
    frames: &[(f32, Scene)],
    receivers: &Receivers,
    samples: u32,
    max_distance: f32,
    seed: u64,
    occluders: OccluderSet,
    progress: Progress,
) -> Result<(Vec<AoOutput>, f64)> {
    let params = Params::new()
        .with("samples", samples)
        .with("max_distance", max_distance)
        .with("seed", seed)
        .with("occluders", occluders.name());
    let t0 = Instant::now();
    let mut truth = Vec::with_capacity(frames.len());
    for (_, scene) in frames {
        // A fresh object per frame: the reference has no precomputation to keep.
        let reference = registry::create("reference", &params)?;
        let mut reference = reference.prepare(scene)?;
        truth.push(reference.evaluate(receivers, progress)?);
    }
    Ok((truth, t0.elapsed().as_secs_f64()))
}

/// The receivers a frame is judged on: vertices a face uses on instances that receive, or pixels
/// where the reference and every output see the scene.
pub fn judged_mask<'a>(
    scene: &Scene,
    truth: &AoOutput,
    outputs: impl IntoIterator<Item = &'a AoOutput>,
) -> Vec<bool> {
    match &truth.covered {
        Some(covered) => {
            let mut m = covered.clone();
            for o in outputs {
                if let Some(c) = &o.covered {
                    for (a, &b) in m.iter_mut().zip(c) {
                        *a &= b;
                    }
                }
            }
            m
        }
        // The world mesh's vertices are the instances' in order: no need to transform them.
        None => scene
            .instances()
            .iter()
            .flat_map(|inst| inst.mesh.used_vertices())
            .zip(scene.receiving_vertices())
            .map(|(used, receives)| used && receives)
            .collect(),
    }
}

/// The mean of the reference's standard error and the root of its mean square over the judged
/// receivers of every frame.
pub fn std_error_summary(truth: &[AoOutput], masks: &[Vec<bool>]) -> (f64, f64) {
    let (mut sum, mut sq, mut n) = (0.0f64, 0.0f64, 0usize);
    for (t, mask) in truth.iter().zip(masks) {
        let se = t
            .std_error
            .as_ref()
            .expect("the reference reports its standard error");
        for (&s, _) in se.iter().zip(mask).filter(|(_, &m)| m) {
            sum += s as f64;
            sq += s as f64 * s as f64;
            n += 1;
        }
    }
    let n = n.max(1) as f64;
    (sum / n, (sq / n).sqrt())
}

#[allow(clippy::too_many_arguments)]
fn compare_on(
    frames: &[(f32, Scene)],
    input: &str,
    rows: &[RowSpec],
    receivers: &Receivers,
    reference_samples: u32,
    max_distance: f32,
    seed: u64,
    progress: Progress,
) -> Result<(CompareReport, Vec<PixelResults>)> {
    if frames.is_empty() {
        return Err(crate::Error::parameter(
            "a comparison needs at least one frame",
        ));
    }
    // Inter-object methods are judged against occlusion by the other objects only; mixing them
    // with self-occluding methods in one table would judge one kind against the wrong truth.
    let mut inter = Vec::with_capacity(rows.len());
    for r in rows {
        let info = registry::info(&r.method)?;
        if !info.receivers.contains(&receivers.kind()) {
            return Err(crate::Error::parameter(format!(
                "method '{}' does not take {}",
                r.method,
                match receivers.kind() {
                    ReceiverKind::Vertices =>
                        "vertex receivers: it works on a view's pixels (compare with --view)",
                    ReceiverKind::Points => "point receivers",
                    ReceiverKind::Pixels => "pixel receivers (compare without --view)",
                }
            )));
        }
        // Reference rows (lower sample counts, for scale) take the kind of the table.
        inter.push((r.method != "reference").then_some(info.inter_object));
    }
    let others = inter.contains(&Some(true));
    if others && inter.contains(&Some(false)) {
        return Err(crate::Error::parameter(
            "inter-object methods (fields, grid) and methods with self-occlusion need separate comparisons",
        ));
    }
    let occluders = if others {
        OccluderSet::Others
    } else {
        OccluderSet::All
    };
    // Fail on a bad row before the expensive reference.
    let methods = rows
        .iter()
        .map(|r| {
            let mut params = r.params.clone();
            if others && r.method == "reference" && params.given("occluders").is_none() {
                params.set("occluders", "others");
            }
            registry::create(&r.method, &params)
        })
        .collect::<Result<Vec<_>>>()?;
    let (truth, reference_seconds) = reference_truth(
        frames,
        receivers,
        reference_samples,
        max_distance,
        seed.wrapping_add(1),
        occluders,
        progress,
    )?;
    // A view that shows no surface has nothing to judge: every row would score a perfect 0.
    if truth
        .iter()
        .all(|t| t.covered.as_ref().is_some_and(|c| !c.contains(&true)))
    {
        return Err(Error::parameter(
            "the view shows no surface (no pixel to compare on): aim --eye and --target at the scene",
        ));
    }
    let runs = methods
        .iter()
        .map(|m| run_method(m.as_ref(), frames, receivers, progress))
        .collect::<Result<Vec<_>>>()?;
    let masks: Vec<Vec<bool>> = frames
        .iter()
        .enumerate()
        .map(|(f, (_, scene))| judged_mask(scene, &truth[f], runs.iter().map(|r| &r.outputs[f])))
        .collect();
    let out: Vec<CompareRow> = rows
        .iter()
        .zip(&runs)
        .map(|(row, run)| {
            let frame_errors = run.frame_errors(&truth, &masks);
            CompareRow {
                method: row.method.clone(),
                preset: row.preset.clone(),
                params: run.params.clone(),
                precompute_s: run.precompute_s,
                evaluate_s: run.evaluate_s,
                memory_bytes: run.memory_bytes,
                errors: pool(&frame_errors),
                frame_errors,
            }
        })
        .collect();
    let (mean_se, _) = std_error_summary(&truth, &masks);
    let images = match *receivers {
        Receivers::Pixels { width, height, .. } => truth
            .into_iter()
            .zip(masks.iter().cloned())
            .enumerate()
            .map(|(f, (t, covered))| PixelResults {
                width,
                height,
                covered,
                reference: t.visibility,
                rows: runs
                    .iter()
                    .map(|r| r.outputs[f].visibility.clone())
                    .collect(),
            })
            .collect(),
        _ => Vec::new(),
    };
    Ok((
        CompareReport {
            input: input.to_string(),
            receivers: masks[0].iter().filter(|&&m| m).count(),
            reference_samples,
            reference_mean_std_error: mean_se,
            reference_seconds,
            reference_occluders: occluders,
            frame_times: frames.iter().map(|(t, _)| *t).collect(),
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
                "occluders": self.reference_occluders.name(),
            },
            "frame_times": self.frame_times,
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
                "frames": r.frame_errors.iter().zip(&self.frame_times).map(|(e, t)| json!({
                    "time": t, "rmse": e.rmse, "mae": e.mae, "max_abs": e.max_abs, "bias": e.bias,
                })).collect::<Vec<_>>(),
            })).collect::<Vec<_>>(),
        })
    }

    /// A Markdown table, one row per method run.
    pub fn to_markdown(&self) -> String {
        let several = self.frame_times.len() > 1;
        let mut s = format!(
            "Compared on {} receivers of {} against the reference at {} samples (mean standard error {:.5}).\n",
            self.receivers, self.input, self.reference_samples, self.reference_mean_std_error
        );
        if self.reference_occluders == OccluderSet::Others {
            s.push_str("The reference counts occlusion by the other parts only, what inter-object methods (fields, grid) compute: a part's own shadow is not in it.\n");
        }
        if several {
            let times: Vec<String> = self.frame_times.iter().map(|t| format!("{t:.3}")).collect();
            s.push_str(&format!(
                "{} frames at t = {} s; errors over all frames together, evaluate s per frame (from the second frame on including re-preparing), worst frame by RMSE.\n",
                self.frame_times.len(),
                times.join(", ")
            ));
        }
        s.push('\n');
        s.push_str("| method | preset | parameters | precompute s | evaluate s | memory bytes | RMSE | MAE | max abs error | bias |");
        s.push_str(if several {
            " worst frame RMSE |\n"
        } else {
            "\n"
        });
        s.push_str("|---|---|---|---:|---:|---:|---:|---:|---:|---:|");
        s.push_str(if several { "---:|\n" } else { "\n" });
        for r in &self.rows {
            let params: Vec<String> = r.params.iter().map(|(k, v)| format!("{k}={v}")).collect();
            s.push_str(&format!(
                "| {} | {} | {} | {:.3} | {:.3} | {} | {:.5} | {:.5} | {:.4} | {:+.5} |",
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
            if several {
                let (k, worst) = r
                    .frame_errors
                    .iter()
                    .enumerate()
                    .map(|(k, e)| (k, e.rmse))
                    .fold((0, f64::NEG_INFINITY), |a, b| if b.1 > a.1 { b } else { a });
                s.push_str(&format!(" {worst:.5} (t = {:.3}) |", self.frame_times[k]));
            }
            s.push('\n');
        }
        s
    }
}
