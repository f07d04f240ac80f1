//! Animated characters on the command line: `aokit train`, `bake --clip/--model`, and the
//! held-out comparison behind `aokit compare CHARACTER --methods reference,linear,clustered`.

use crate::common;
use aokit::animated::select::{
    held_back_poses, merge_halves, offset_poses, select, Search, SearchProgress, Selected, Trial,
};
use aokit::animated::skin::{Character, Trs};
use aokit::animated::{
    model_entry, pose_features, Encoding, Guard, ModelFile, PoseRef, ReferenceStore, MODELS,
};
use aokit::eval::metrics::error_stats;
use aokit::method::Params;
use std::cell::RefCell;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Loads a skinned character, saying once if its weights had to be normalized.
pub fn load_character(path: &Path, quiet: bool) -> anyhow::Result<Character> {
    let c = Character::load_within(path, &crate::common::reference_root())?;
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
    if c.clips.is_empty() {
        anyhow::bail!(
            "{}: the character has no animation clips (pose models learn from its clips' poses)",
            path.display()
        );
    }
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

#[derive(clap::Args, Debug)]
pub struct TrainArgs {
    /// The model: linear (Kontkanen & Aila) or clustered (Kirk & Arikan).
    pub model: String,
    /// A skinned glTF character (.glb, .gltf).
    pub input: PathBuf,
    /// Clips to train on, comma-separated (default: all).
    #[arg(long)]
    pub clips: Option<String>,
    /// Training poses per clip, spread over it with both ends included; default: grown (9,
    /// 17, 33, … per clip) until the held-back error stops improving or --budget is reached.
    #[arg(long)]
    pub frames: Option<u32>,
    /// The most training poses a grown training set may have, over all clips.
    #[arg(long, default_value_t = 1024)]
    pub budget: usize,
    /// Poses held back from training to choose the training set and settings, spread over
    /// the clips (at least two per clip).
    #[arg(long, default_value_t = 32)]
    pub validation: u32,
    /// Pose features: matrix (rotation-matrix entries), quaternion or handles (joint positions
    /// and axes); default: matrix for both models (the clustered paper used handles).
    #[arg(long)]
    pub features: Option<String>,
    /// Rays per vertex of the training and held-back poses' reference AO.
    #[arg(long, default_value_t = 256)]
    pub samples: u32,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    #[command(flatten)]
    pub cache: CacheArgs,
    /// Model parameters, `name=value,...` (see `aokit methods`); one set here is not searched.
    #[arg(long, default_value = "")]
    pub params: String,
    #[arg(short, long)]
    pub output: PathBuf,
    #[arg(long)]
    pub threads: Option<usize>,
    #[arg(long, short)]
    pub quiet: bool,
}

/// Where per-pose reference AO is kept between runs.
#[derive(clap::Args, Debug, Clone)]
pub struct CacheArgs {
    /// Folder that keeps per-pose reference AO between runs (one file per character, sample
    /// count and seed); default: $AOKIT_CACHE_DIR, else $XDG_CACHE_HOME/aokit, else
    /// ~/.cache/aokit.
    #[arg(long)]
    pub cache: Option<PathBuf>,
    /// Trace every pose's reference AO again and keep none of it.
    #[arg(long, conflicts_with = "cache")]
    pub no_cache: bool,
}

impl CacheArgs {
    /// The cache folder, made if missing. A default folder that cannot be made is said once
    /// and skipped (the job still runs); a folder named with `--cache` must work.
    pub fn folder(&self, quiet: bool) -> anyhow::Result<Option<PathBuf>> {
        if self.no_cache {
            return Ok(None);
        }
        let env = |k: &str| {
            std::env::var_os(k)
                .filter(|v| !v.is_empty())
                .map(PathBuf::from)
        };
        let (dir, explicit) = match &self.cache {
            Some(d) => (d.clone(), true),
            None => match env("AOKIT_CACHE_DIR")
                .or_else(|| env("XDG_CACHE_HOME").map(|d| d.join("aokit")))
                .or_else(|| env("HOME").map(|d| d.join(".cache").join("aokit")))
            {
                Some(d) => (d, false),
                None => return Ok(None),
            },
        };
        let made = std::fs::create_dir_all(&dir).map(|_| dir.is_dir());
        match made {
            Ok(true) => Ok(Some(dir)),
            _ if explicit => anyhow::bail!(
                "{}: cannot use this folder for the reference cache (--cache)",
                dir.display()
            ),
            _ => {
                if !quiet {
                    eprintln!(
                        "aokit: warning: {}: cannot make the reference cache folder; not caching",
                        dir.display()
                    );
                }
                Ok(None)
            }
        }
    }
}

/// The reference store of `c` at `samples` and `seed`, backed by its file in `folder`.
pub fn store<'c>(
    c: &'c Character,
    folder: Option<&Path>,
    samples: u32,
    seed: u64,
) -> anyhow::Result<ReferenceStore<'c>> {
    let print = aokit::occluder::fingerprint(&c.rest);
    let file = folder.map(|d| d.join(format!("{print:016x}-{samples}-{seed}.aoref")));
    Ok(ReferenceStore::open(c, samples, seed, file.as_deref())?)
}

/// Two independent half references of `samples` rays in all, at `seeds`: their mean is the
/// reference, their difference its noise (see `aokit::animated::select`).
pub fn half_stores<'c>(
    c: &'c Character,
    folder: Option<&Path>,
    samples: u32,
    seeds: [u64; 2],
) -> anyhow::Result<[ReferenceStore<'c>; 2]> {
    let half = (samples / 2).max(1);
    Ok([
        store(c, folder, half, seeds[0])?,
        store(c, folder, half, seeds[1])?,
    ])
}

/// The held-back poses' half references (seeds 2 and 3 above the training seed).
pub fn held_back_stores<'c>(
    c: &'c Character,
    folder: Option<&Path>,
    samples: u32,
    seed: u64,
) -> anyhow::Result<[ReferenceStore<'c>; 2]> {
    half_stores(c, folder, samples, [seed + 2, seed + 3])
}

/// Progress of reference tracing and of the model search: a bar with an ETA per stage on a
/// terminal, one line per stage otherwise, nothing with `--quiet`.
pub struct Stages {
    quiet: bool,
    terminal: bool,
    bar: RefCell<Option<indicatif::ProgressBar>>,
    /// Print each training set's best settings (`train` does; `compare` has its table).
    trials: bool,
}

impl Stages {
    pub fn new(quiet: bool, trials: bool) -> Stages {
        Stages {
            quiet,
            terminal: std::io::stderr().is_terminal(),
            bar: RefCell::new(None),
            trials,
        }
    }

    pub fn finish(&self) {
        if let Some(b) = self.bar.borrow_mut().take() {
            b.finish_and_clear();
        }
    }
}

impl SearchProgress for Stages {
    fn stage(&self, label: &str, poses: usize) {
        self.finish();
        if self.quiet || poses == 0 {
            return;
        }
        if self.terminal {
            *self.bar.borrow_mut() = Some(common::progress_bar(poses as u64, label, false));
        } else {
            eprintln!("aokit: {label}: tracing the reference AO of {poses} poses");
        }
    }

    fn traced(&self) {
        if let Some(b) = self.bar.borrow().as_ref() {
            b.inc(1);
        }
    }

    fn searched(&self, t: &Trial, tried: usize) {
        if self.quiet || !self.trials {
            return;
        }
        let line = format!(
            "aokit:   {} poses ({} per clip): best of {tried} settings {}, held-back RMSE {:.4}{}",
            t.poses,
            t.frames,
            settings(&t.params),
            t.rmse,
            t.left_out
                .map(|l| format!(", leaving each clip out {l:.4}"))
                .unwrap_or_default()
        );
        match self.bar.borrow().as_ref() {
            Some(b) => b.println(line),
            None => eprintln!("{line}"),
        }
    }
}

/// `name=value` pairs, or "defaults".
pub fn settings(p: &Params) -> String {
    if p.is_empty() {
        return "defaults".into();
    }
    p.iter()
        .map(|(k, v)| format!("{k}={v}"))
        .collect::<Vec<_>>()
        .join(" ")
}

/// "4.1× smaller than" or "2.3× larger than": `bytes` against `stored`.
pub fn size_ratio(bytes: usize, stored: usize) -> String {
    if bytes <= stored {
        format!("{:.1}× smaller than", stored as f64 / bytes.max(1) as f64)
    } else {
        format!("{:.1}× larger than", bytes as f64 / stored.max(1) as f64)
    }
}

/// Warns (unless `quiet`) when the chosen model fits every feature as it is and has more
/// features than training poses.
pub fn warn_if_underdetermined(input: &Path, model: &str, chosen: &Selected, quiet: bool) {
    let every = model_entry(model).is_ok_and(|m| m.fits_every_feature);
    let (features, poses) = (chosen.file.model.features(), chosen.file.poses.len());
    if !quiet && every && features > poses {
        eprintln!(
            "aokit: warning: {}: the {model} model fits {features} pose features to {poses} \
             training poses, so it is underdetermined (the ridge term keeps it bounded); its \
             held-back error says how well it generalizes (more poses: --frames or --budget)",
            input.display()
        );
    }
}

/// A model's run-time cost for one pose, its features and the model (guarded against
/// extrapolation, [`Guard`]) into `out`, in seconds: the mean of 20 repetitions, for a stable
/// figure.
pub fn timed_evaluation(
    c: &Character,
    m: &ModelFile,
    guard: &Guard,
    locals: &[Trs],
    out: &mut [f32],
) -> f64 {
    let reps = 20;
    let mut scratch = Vec::new();
    let t = Instant::now();
    for _ in 0..reps {
        let x = pose_features(c, locals, m.encoding);
        guard.evaluate_into(m.model.as_ref(), &x, out, &mut scratch);
    }
    t.elapsed().as_secs_f64() / reps as f64
}

pub fn train(a: TrainArgs) -> anyhow::Result<()> {
    common::setup_threads(a.threads)?;
    let entry = model_entry(&a.model)?;
    let encoding = match &a.features {
        Some(f) => Encoding::parse(f)?,
        None => entry.default_features,
    };
    let params = Params::parse_list(&a.params)?;
    params.check_names(&a.model, entry.params)?;
    if a.frames == Some(0) || a.samples == 0 {
        anyhow::bail!("--frames and --samples must be at least 1");
    }
    aokit::mesh::io::check_output_is_not_input(&a.output, &[a.input.as_path()])?;
    let folder = a.cache.folder(a.quiet)?;
    let c = load_character(&a.input, a.quiet)?;
    let clips = clips(&c, &a.input, a.clips.as_deref())?;
    let search = Search {
        clips: clips.clone(),
        frames: a.frames,
        budget: a.budget,
        validation: a.validation,
        fixed: params,
        encoding,
    };
    let mut training = store(&c, folder.as_deref(), a.samples, a.seed)?;
    let mut held_back = held_back_stores(&c, folder.as_deref(), a.samples, a.seed)?;
    let stages = Stages::new(a.quiet, true);
    let t = Instant::now();
    let chosen = select(
        &c,
        &a.model,
        &search,
        &mut training,
        &mut held_back,
        &stages,
    )?;
    stages.finish();
    let total_s = t.elapsed().as_secs_f64();
    chosen.file.write(&a.output)?;
    let poses = chosen.file.poses.len();
    let features = chosen.file.model.features();
    warn_if_underdetermined(&a.input, &a.model, &chosen, a.quiet);
    let stored = poses * c.rest.vertex_count() * 4;
    let bytes = chosen.file.model.bytes();
    println!(
        "{}: {} model of {poses} poses ({} per clip of {}; {} vertices, {features} features), \
         settings {} — held-back RMSE {:.4} over {} poses (their reference's own noise, measured: {:.4}){}; \
         {bytes} bytes of coefficients, {} the {stored} bytes of the training poses' AO; \
         {} models tried in {total_s:.1} s, the training set stopped growing at {}; \
         reference AO: {} poses traced, {} from the cache; wrote {}",
        a.input.display(),
        a.model,
        chosen.frames,
        clips
            .iter()
            .map(|&k| c.clips[k].name.as_str())
            .collect::<Vec<_>>()
            .join(", "),
        c.rest.vertex_count(),
        settings(&chosen.params),
        chosen.rmse,
        chosen.validation_poses,
        chosen.floor,
        chosen
            .left_out
            .map(|l| format!(", leaving each clip out {l:.4}"))
            .unwrap_or_default(),
        size_ratio(bytes, stored),
        chosen.trials.len(),
        chosen.stopped,
        training.computed + held_back.iter().map(|s| s.computed).sum::<usize>(),
        training.reused + held_back.iter().map(|s| s.reused).sum::<usize>(),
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
    /// Training poses per clip; `None`: chosen by held-back error, as `train` does.
    pub frames: Option<u32>,
    pub budget: usize,
    pub validation: u32,
    /// Held-out poses over the training clips (at least one per clip).
    pub held_out: u32,
    pub samples: u32,
    /// `None`: [`judging_rays`] of the character.
    pub reference_samples: Option<u32>,
    pub seed: u64,
    /// Features for every model row; `None`: each model's own (a row's `features=` wins).
    pub encoding: Option<Encoding>,
    pub cache: Option<PathBuf>,
    pub quiet: bool,
    /// Print the table on stdout.
    pub table: bool,
}

/// The judging reference's default rays for a character of `vertices`: 4096, or for more than
/// 8,192 vertices the power of two that keeps a pose near 32M rays, at least 1024. A 34,702-
/// vertex character at 4096 rays had not finished this reference after 320 s (sharing the
/// machine with a build); at 1024 its own noise (measured from two halves and printed) was 0.0024
/// RMS there, a quarter of the pose models' errors on it.
pub fn judging_rays(vertices: usize) -> u32 {
    const PER_POSE: usize = 4096 * 8192;
    let mut rays = crate::compare::DEFAULT_REFERENCE_SAMPLES;
    while rays > 1024 && vertices.saturating_mul(rays as usize) > PER_POSE {
        rays /= 2;
    }
    rays
}

/// Held-out poses' offset within their share of a clip: 2 − φ, off every training grid and
/// off the held-back poses' 0.618.
const HELD_OUT_OFFSET: f32 = 0.381966;

/// Whether a compare row names a pose model.
pub fn is_model(name: &str) -> bool {
    MODELS.iter().any(|m| m.name == name)
}

/// Trains each model row as `train` does (training set and settings chosen on held-back
/// poses) and judges it, with a per-frame reference row for scale, on held-out poses: times of
/// the training clips that neither training nor the held-back set used, and a clip left out.
pub fn compare(h: HeldOut) -> anyhow::Result<serde_json::Value> {
    let c = load_character(h.input, h.quiet)?;
    let rays = h
        .reference_samples
        .unwrap_or_else(|| judging_rays(c.rest.vertex_count()));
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
    if h.held_out == 0 || h.frames == Some(0) {
        anyhow::bail!("--held-out and --frames must be at least 1");
    }
    let folder = h.cache.as_deref();
    let per_clip = h.held_out.div_ceil(train_clips.len() as u32);
    let mut groups: Vec<(String, Vec<PoseRef>)> = vec![(
        "held-out times of the training clips".into(),
        offset_poses(&c, &train_clips, per_clip, HELD_OUT_OFFSET),
    )];
    if let Some(k) = test_clip {
        groups.push((
            format!("clip {} (not trained on)", c.clips[k].name),
            offset_poses(&c, &[k], per_clip.max(8), HELD_OUT_OFFSET),
        ));
    }
    let stages = Stages::new(h.quiet, false);
    let (truth_stores, truth, truth_floor) =
        judging_reference(&c, folder, &h, rays, &groups, &stages)?;
    let mut training = store(&c, folder, h.samples, h.seed)?;
    let mut held_back = held_back_stores(&c, folder, h.samples, h.seed)?;
    let mut rows_json = Vec::new();
    let mut table = String::new();
    table.push_str("| method | preset | held-out poses | training poses | chosen settings | held-back RMSE | train s (tracing + fit) | fit s | bytes | size against the training AO | per-frame ms | RMSE mean | RMSE worst | max error mean | max error worst | distance from training, median / max |\n|---|---|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n");
    for (name, params, label) in &h.rows {
        let model = if is_model(name) {
            let mut params = params.clone();
            let encoding = match params.take("features") {
                Some(f) => Encoding::parse(&f)?,
                None => h.encoding.unwrap_or(model_entry(name)?.default_features),
            };
            params.check_names(name, model_entry(name)?.params)?;
            let search = Search {
                clips: train_clips.clone(),
                frames: h.frames,
                budget: h.budget,
                validation: h.validation,
                fixed: params,
                encoding,
            };
            // Training is tracing the training and held-back poses' reference (unless a cache
            // holds it) and fitting: the column counts both, as a user waits for both.
            let t = std::time::Instant::now();
            let chosen = select(&c, name, &search, &mut training, &mut held_back, &stages)?;
            let train_s = t.elapsed().as_secs_f64();
            stages.finish();
            warn_if_underdetermined(h.input, name, &chosen, h.quiet);
            Some((chosen, train_s))
        } else {
            None
        };
        let (model, train_s) = match model {
            Some((m, s)) => (Some(m), s),
            None => (None, 0.0),
        };
        let samples = params
            .given("samples")
            .map(|s| s.parse::<u32>())
            .transpose()?
            .unwrap_or(h.samples);
        let (poses, bytes) = model
            .as_ref()
            .map_or((0, 0), |m| (m.file.poses.len(), m.file.model.bytes()));
        let stored = poses * c.rest.vertex_count() * 4;
        // How far each held-out pose lies from the training poses, in the model's features
        // (beyond about 1, the model extrapolates, and its guard blends).
        let guard = model
            .as_ref()
            .map(|m| Guard::of_file(&c, &m.file))
            .transpose()?;
        for ((group, held), truth) in groups.iter().zip(&truth) {
            let distances = match (&model, &guard) {
                (Some(m), Some(g)) => {
                    Some(g.distances(&aokit::animated::poses_features(&c, held, m.file.encoding)?))
                }
                _ => None,
            };
            let (near, far) = distances
                .as_ref()
                .map_or((0.0, 0.0), |d| d.median_and_max());
            let (stats, ms) = held_out_errors(
                &c,
                model.as_ref().map(|m| &m.file).zip(guard.as_ref()),
                held,
                truth,
                samples,
                h.seed,
                &stages,
                group,
            )?;
            let n = stats.len() as f64;
            let mean = |f: &dyn Fn(&aokit::eval::metrics::ErrorStats) -> f64| {
                stats.iter().map(f).sum::<f64>() / n
            };
            let worst = |f: &dyn Fn(&aokit::eval::metrics::ErrorStats) -> f64| {
                stats.iter().map(f).fold(0.0, f64::max)
            };
            let row = serde_json::json!({
                "method": name, "preset": label, "held_out": group, "poses": held.len(),
                "training_poses": poses,
                "frames_per_clip": model.as_ref().map(|m| m.frames),
                "chosen": model.as_ref().map(|m| m.params.to_map()),
                "held_back_rmse": model.as_ref().map(|m| m.rmse),
                "left_out_clip_rmse": model.as_ref().and_then(|m| m.left_out),
                "held_back_floor": model.as_ref().map(|m| m.floor),
                "stopped": model.as_ref().map(|m| m.stopped),
                "train_s": train_s, "fit_s": model.as_ref().map_or(0.0, |m| m.fit_s),
                "bytes": bytes,
                "ratio": if bytes > 0 { stored as f64 / bytes as f64 } else { 0.0 },
                "per_frame_ms": ms / n,
                "rmse_mean": mean(&|s| s.rmse), "rmse_worst": worst(&|s| s.rmse),
                "max_mean": mean(&|s| s.max_abs), "max_worst": worst(&|s| s.max_abs),
                "params": model.as_ref().map(|m| m.file.model.params()),
                "features": model.as_ref().map(|m| m.file.encoding.name()),
                "distance_from_training": distances.as_ref().map(|d| serde_json::json!({
                    "median": near, "max": far, "spacing": d.spacing,
                })),
            });
            let (label, chosen, back, fit, ratio) = match &model {
                Some(m) => (
                    format!("{label} ({})", m.file.encoding.name()),
                    format!("{} per clip, {}", m.frames, settings(&m.params)),
                    match m.left_out {
                        Some(l) => format!("{:.4} (clip left out {l:.4})", m.rmse),
                        None => format!("{:.4}", m.rmse),
                    },
                    format!("{train_s:.3} | {:.3}", m.fit_s),
                    size_ratio(bytes, stored).replace(" than", ""),
                ),
                None => (
                    label.clone(),
                    "—".into(),
                    "—".into(),
                    "— | —".into(),
                    "—".into(),
                ),
            };
            table.push_str(&format!(
                "| {name} | {label} | {group} ({}) | {poses} | {chosen} | {back} | {fit} | {bytes} | {ratio} | {:.4} | {:.4} | {:.4} | {:.3} | {:.3} | {} |\n",
                held.len(),
                ms / n,
                mean(&|s| s.rmse),
                worst(&|s| s.rmse),
                mean(&|s| s.max_abs),
                worst(&|s| s.max_abs),
                if distances.is_some() {
                    format!("{near:.2} / {far:.2}")
                } else {
                    "—".into()
                },
            ));
            rows_json.push(row);
        }
    }
    let stores = [
        &training,
        &held_back[0],
        &held_back[1],
        &truth_stores[0],
        &truth_stores[1],
    ];
    let traced: usize = stores.iter().map(|s| s.computed).sum();
    let reused: usize = stores.iter().map(|s| s.reused).sum();
    let head = format!(
        "Held-out poses of {} ({} vertices), training clips {}: each model trained as `aokit train` does (training set {}, settings chosen on {} held-back poses), reference AO of training poses at {} rays; judged against {} rays (two independent halves; that reference's own noise, measured: RMS {:.4}). Reference AO: {traced} poses traced, {reused} from the cache.\n\n",
        h.input.display(),
        c.rest.vertex_count(),
        train_clips.iter().map(|&k| c.clips[k].name.as_str()).collect::<Vec<_>>().join(", "),
        match h.frames {
            Some(f) => format!("{f} poses per clip"),
            None => format!("grown to at most {} poses", h.budget),
        },
        held_back_poses(&c, &train_clips, h.validation).len(),
        h.samples,
        rays,
        truth_floor,
    );
    if h.table {
        print!("{head}{table}");
    }
    Ok(serde_json::json!({
        "input": h.input.display().to_string(),
        "vertices": c.rest.vertex_count(),
        "reference_samples": rays,
        "reference_floor": truth_floor,
        "traced_poses": traced,
        "cached_poses": reused,
        "rows": rows_json,
    }))
}

/// The judging reference of the held-out `groups`, as two independent halves so that its own
/// noise is measured: the stores (for their counts), the reference per group, and its RMS noise.
#[allow(clippy::type_complexity)]
fn judging_reference<'c>(
    c: &'c Character,
    folder: Option<&Path>,
    h: &HeldOut,
    rays: u32,
    groups: &[(String, Vec<PoseRef>)],
    stages: &Stages,
) -> anyhow::Result<([ReferenceStore<'c>; 2], Vec<aokit::animated::PoseSet>, f64)> {
    let mut truth_stores = half_stores(c, folder, rays, [h.seed + 1, h.seed + 4])?;
    let (mut truth, mut noise2, mut values) = (Vec::new(), 0.0f64, 0usize);
    for (label, p) in groups {
        let missing: usize = truth_stores.iter().map(|s| s.missing(p)).sum();
        stages.stage(&format!("{label} at {rays} rays"), missing);
        let [a, b] = &mut truth_stores;
        let sa = a.pose_set(p, Encoding::Matrix, &|| stages.traced())?;
        a.save()?;
        let sb = b.pose_set(p, Encoding::Matrix, &|| stages.traced())?;
        b.save()?;
        let (set, noise) = merge_halves(sa, &sb);
        let n = p.len() * c.rest.vertex_count();
        noise2 += noise * noise * n as f64;
        values += n;
        truth.push(set);
    }
    stages.finish();
    let truth_floor = (noise2 / values.max(1) as f64).sqrt();
    Ok((truth_stores, truth, truth_floor))
}

/// One row's errors on the held-out poses `held` against `truth`, from its trained model or
/// (none) the reference at `samples` rays, and its milliseconds over all poses.
#[allow(clippy::too_many_arguments)]
fn held_out_errors(
    c: &Character,
    model: Option<(&ModelFile, &Guard)>,
    held: &[PoseRef],
    truth: &aokit::animated::PoseSet,
    samples: u32,
    seed: u64,
    stages: &Stages,
    group: &str,
) -> anyhow::Result<(Vec<aokit::eval::metrics::ErrorStats>, f64)> {
    let mut stats = Vec::new();
    let mut ms = 0.0;
    let mut out = vec![0.0; c.rest.vertex_count()];
    if model.is_none() {
        stages.stage(&format!("reference row, {group}"), held.len());
    }
    for (p, want) in held.iter().zip(&truth.visibility) {
        let k = c.clip_index(&p.clip)?;
        let locals = c.locals_at(k, p.time);
        match model {
            Some((file, guard)) => ms += timed_evaluation(c, file, guard, &locals, &mut out) * 1e3,
            None => {
                let t = Instant::now();
                out = aokit::animated::reference_visibility(c, &locals, samples, seed)?;
                ms += t.elapsed().as_secs_f64() * 1e3;
                stages.traced();
            }
        }
        stats.push(error_stats(&out, want, None));
    }
    stages.finish();
    Ok((stats, ms))
}

#[cfg(test)]
mod tests {
    use super::judging_rays;

    /// 4096 rays up to 8,192 vertices, then halved per doubling of the vertices, never under 1024.
    #[test]
    fn judging_rays_keep_a_pose_near_32m_rays() {
        assert_eq!(judging_rays(3_014), 4096);
        assert_eq!(judging_rays(8_192), 4096);
        assert_eq!(judging_rays(8_193), 2048);
        assert_eq!(judging_rays(16_384), 2048);
        assert_eq!(judging_rays(34_702), 1024);
        assert_eq!(judging_rays(usize::MAX), 1024);
    }
}
