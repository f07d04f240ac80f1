//! Animated characters on the command line: `aokit train`, `bake --clip/--model`, and the
//! held-out comparison behind `aokit compare CHARACTER --methods reference,linear,clustered`.

use crate::common;
use aokit::animated::skin::Character;
use aokit::animated::{
    cached_pose_set, clip_times, model_entry, pose_features, Encoding, ModelFile, PoseRef, PoseSet,
    MODELS,
};
use aokit::eval::metrics::error_stats;
use aokit::method::Params;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Loads a skinned character, saying once if its weights had to be normalized.
pub fn load_character(path: &Path, quiet: bool) -> anyhow::Result<Character> {
    let c = Character::load(path)?;
    if !quiet && c.normalized_weights > 0 {
        eprintln!(
            "aokit: warning: {}: normalized the skin weights of {} vertices (they did not sum to 1)",
            path.display(),
            c.normalized_weights
        );
    }
    Ok(c)
}

/// The clips named in `list` (comma-separated), or all of them.
fn clips(c: &Character, path: &Path, list: Option<&str>) -> anyhow::Result<Vec<usize>> {
    match list {
        None => Ok((0..c.clips.len()).collect()),
        Some(s) => s
            .split(',')
            .map(str::trim)
            .filter(|s| !s.is_empty())
            .map(|n| Ok(c.clip_index(n).map_err(|e| e.with_path(path))?))
            .collect(),
    }
}

/// `frames` poses over each clip, both ends included (or the midpoints between them).
pub fn poses(c: &Character, clips: &[usize], frames: u32, between: bool) -> Vec<PoseRef> {
    clips
        .iter()
        .flat_map(|&k| {
            clip_times(c, k, frames, between)
                .into_iter()
                .map(move |t| PoseRef {
                    clip: c.clips[k].name.clone(),
                    time: t,
                })
        })
        .collect()
}

#[derive(clap::Args, Debug)]
pub struct TrainArgs {
    /// The model: linear (Kontkanen & Aila) or clustered (Kirk & Arikan).
    pub model: String,
    /// A skinned glTF character (.glb, .gltf).
    pub input: PathBuf,
    /// Clips to train on, comma-separated (default: all).
    #[arg(long)]
    pub clips: Option<String>,
    /// Training poses per clip, spread over it with both ends included.
    #[arg(long, default_value_t = 30)]
    pub frames: u32,
    /// Pose features: matrix (rotation-matrix entries), quaternion or handles (joint positions
    /// and axes); default: the model's own (linear: matrix, clustered: handles).
    #[arg(long)]
    pub features: Option<String>,
    /// Rays per vertex of the training poses' reference AO.
    #[arg(long, default_value_t = 256)]
    pub samples: u32,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Keep the training poses' reference AO in this file and reuse it.
    #[arg(long)]
    pub cache: Option<PathBuf>,
    /// Model parameters, `name=value,...` (see `aokit methods`).
    #[arg(long, default_value = "")]
    pub params: String,
    #[arg(short, long)]
    pub output: PathBuf,
    #[arg(long)]
    pub threads: Option<usize>,
    #[arg(long, short)]
    pub quiet: bool,
}

/// A model's run-time cost for one pose, its features and the model into `out`, in seconds:
/// the mean of 20 repetitions, for a stable figure.
pub fn timed_evaluation(
    c: &Character,
    m: &ModelFile,
    locals: &[aokit::animated::skin::Trs],
    out: &mut [f32],
) -> f64 {
    let reps = 20;
    let t = Instant::now();
    for _ in 0..reps {
        let x = pose_features(c, locals, m.encoding);
        m.model.evaluate_into(&x, out);
    }
    t.elapsed().as_secs_f64() / reps as f64
}

/// A trained model and its timings: (model file, reference seconds, fit seconds).
pub fn train_model(
    c: &Character,
    set: &PoseSet,
    model: &str,
    params: &Params,
    encoding: Encoding,
) -> anyhow::Result<(ModelFile, f64)> {
    let entry = model_entry(model)?;
    let t = Instant::now();
    let m = (entry.train)(set, params)?;
    let fit = t.elapsed().as_secs_f64();
    Ok((
        ModelFile {
            model: m,
            encoding,
            character: aokit::occluder::fingerprint(&c.rest),
            vertices: c.rest.vertex_count(),
            poses: set.poses.clone(),
        },
        fit,
    ))
}

pub fn train(a: TrainArgs) -> anyhow::Result<()> {
    common::setup_threads(a.threads)?;
    let entry = model_entry(&a.model)?;
    let encoding = match &a.features {
        Some(f) => Encoding::parse(f)?,
        None => entry.default_features,
    };
    let params = Params::parse_list(&a.params)?;
    if a.frames == 0 || a.samples == 0 {
        anyhow::bail!("--frames and --samples must be at least 1");
    }
    let mut inputs = vec![a.input.as_path()];
    inputs.extend(a.cache.as_deref());
    aokit::mesh::io::check_output_is_not_input(&a.output, &inputs)?;
    let c = load_character(&a.input, a.quiet)?;
    let clips = clips(&c, &a.input, a.clips.as_deref())?;
    let poses = poses(&c, &clips, a.frames, false);
    let t = Instant::now();
    let set = cached_pose_set(&c, &poses, encoding, a.samples, a.seed, a.cache.as_deref())?;
    let reference_s = t.elapsed().as_secs_f64();
    let (file, fit_s) = train_model(&c, &set, &a.model, &params, encoding)?;
    file.write(&a.output)?;
    let stored = poses.len() * c.rest.vertex_count() * 4;
    let bytes = file.model.bytes();
    println!(
        "{}: {} model of {} poses ({} vertices, {} features) trained in {fit_s:.3} s (reference AO {reference_s:.2} s); {bytes} bytes of coefficients, {:.1}× smaller than the {stored} bytes of the training poses' AO; wrote {}",
        a.input.display(),
        a.model,
        poses.len(),
        c.rest.vertex_count(),
        set.features[0].len(),
        stored as f64 / bytes.max(1) as f64,
        a.output.display()
    );
    Ok(())
}

/// The held-out comparison's settings.
pub struct HeldOut<'a> {
    pub input: &'a Path,
    pub rows: Vec<(String, Params, String)>,
    pub train_clips: Option<&'a str>,
    pub test_clip: Option<&'a str>,
    pub frames: u32,
    pub samples: u32,
    pub reference_samples: u32,
    pub seed: u64,
    /// Features for every model row; `None`: each model's own (a row's `features=` wins).
    pub encoding: Option<Encoding>,
    pub cache: Option<&'a Path>,
    pub quiet: bool,
}

/// Whether a compare row names a pose model.
pub fn is_model(name: &str) -> bool {
    MODELS.iter().any(|m| m.name == name)
}

/// Trains each model row on the training poses and judges it, with a per-frame reference row
/// for scale, on held-out poses: midpoints between training frames, and a clip left out.
pub fn compare(h: HeldOut) -> anyhow::Result<serde_json::Value> {
    let c = load_character(h.input, h.quiet)?;
    let test_clip = h
        .test_clip
        .map(|n| c.clip_index(n).map_err(|e| e.with_path(h.input)))
        .transpose()?;
    let mut train_clips = clips(&c, h.input, h.train_clips)?;
    if h.train_clips.is_none() {
        train_clips.retain(|&k| Some(k) != test_clip);
    }
    if train_clips.is_empty() {
        anyhow::bail!("no clip left to train on");
    }
    let train = poses(&c, &train_clips, h.frames, false);
    let t = Instant::now();
    let set = cached_pose_set(&c, &train, Encoding::Matrix, h.samples, h.seed, h.cache)?;
    let training_reference_s = t.elapsed().as_secs_f64();
    // Held-out poses and their reference.
    let mut groups: Vec<(String, Vec<PoseRef>)> = vec![(
        "between training frames".into(),
        poses(&c, &train_clips, h.frames, true),
    )];
    if let Some(k) = test_clip {
        groups.push((
            format!("clip {} (not trained on)", c.clips[k].name),
            poses(&c, &[k], h.frames, false),
        ));
    }
    let truth: Vec<PoseSet> = groups
        .iter()
        .map(|(_, p)| {
            aokit::animated::pose_set(&c, p, Encoding::Matrix, h.reference_samples, h.seed + 1)
        })
        .collect::<aokit::Result<_>>()?;
    let stored = train.len() * c.rest.vertex_count() * 4;
    let mut rows_json = Vec::new();
    let mut table = format!(
        "Held-out poses of {} ({} vertices): trained on {} poses ({} per clip of {}), reference AO of the training poses at {} rays ({training_reference_s:.2} s), judged against {} rays.\n\n",
        h.input.display(),
        c.rest.vertex_count(),
        train.len(),
        h.frames,
        train_clips.iter().map(|&k| c.clips[k].name.as_str()).collect::<Vec<_>>().join(", "),
        h.samples,
        h.reference_samples
    );
    table.push_str("| method | preset | held-out poses | train s | bytes | ratio to the training AO | per-frame ms | RMSE mean | RMSE worst | max error mean | max error worst |\n|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|\n");
    for (name, params, label) in &h.rows {
        let (mut fit_s, mut bytes) = (0.0, 0usize);
        let model = if is_model(name) {
            let mut params = params.clone();
            let encoding = match params.0.remove("features") {
                Some(f) => Encoding::parse(&f)?,
                None => h.encoding.unwrap_or(model_entry(name)?.default_features),
            };
            let set = aokit::animated::with_features(&c, &set, encoding)?;
            let (file, fit) = train_model(&c, &set, name, &params, encoding)?;
            fit_s = fit;
            bytes = file.model.bytes();
            Some(file)
        } else {
            None
        };
        let samples = params
            .0
            .get("samples")
            .map(|s| s.parse::<u32>())
            .transpose()?
            .unwrap_or(h.samples);
        for ((group, poses), truth) in groups.iter().zip(&truth) {
            let mut stats = Vec::new();
            let mut ms = 0.0;
            let mut out = vec![0.0; c.rest.vertex_count()];
            for (p, want) in poses.iter().zip(&truth.visibility) {
                let k = c.clip_index(&p.clip)?;
                let locals = c.locals_at(k, p.time);
                match &model {
                    Some(m) => ms += timed_evaluation(&c, m, &locals, &mut out) * 1e3,
                    None => {
                        let t = Instant::now();
                        out = aokit::animated::reference_visibility(&c, &locals, samples, h.seed)?;
                        ms += t.elapsed().as_secs_f64() * 1e3;
                    }
                }
                stats.push(error_stats(&out, want, None));
            }
            let n = stats.len() as f64;
            let mean = |f: &dyn Fn(&aokit::eval::metrics::ErrorStats) -> f64| {
                stats.iter().map(f).sum::<f64>() / n
            };
            let worst = |f: &dyn Fn(&aokit::eval::metrics::ErrorStats) -> f64| {
                stats.iter().map(f).fold(0.0, f64::max)
            };
            let row = serde_json::json!({
                "method": name, "preset": label, "held_out": group, "poses": poses.len(),
                "train_s": fit_s, "bytes": bytes,
                "ratio": if bytes > 0 { stored as f64 / bytes as f64 } else { 0.0 },
                "per_frame_ms": ms / n,
                "rmse_mean": mean(&|s| s.rmse), "rmse_worst": worst(&|s| s.rmse),
                "max_mean": mean(&|s| s.max_abs), "max_worst": worst(&|s| s.max_abs),
                "params": model.as_ref().map(|m| m.model.params()),
                "features": model.as_ref().map(|m| m.encoding.name()),
            });
            let label = match &model {
                Some(m) => format!("{label} ({})", m.encoding.name()),
                None => label.clone(),
            };
            table.push_str(&format!(
                "| {name} | {label} | {group} ({}) | {fit_s:.3} | {bytes} | {} | {:.4} | {:.4} | {:.4} | {:.3} | {:.3} |\n",
                poses.len(),
                if bytes > 0 { format!("{:.1}×", stored as f64 / bytes as f64) } else { "—".into() },
                ms / n,
                mean(&|s| s.rmse),
                worst(&|s| s.rmse),
                mean(&|s| s.max_abs),
                worst(&|s| s.max_abs),
            ));
            rows_json.push(row);
        }
    }
    print!("{table}");
    Ok(serde_json::json!({
        "input": h.input.display().to_string(),
        "vertices": c.rest.vertex_count(),
        "training_poses": train.len(),
        "training_reference_s": training_reference_s,
        "stored_training_bytes": stored,
        "reference_samples": h.reference_samples,
        "rows": rows_json,
    }))
}
