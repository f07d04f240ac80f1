//! Choosing a pose model's training set and settings by its error on poses held back.
//!
//! Neither paper says how many poses to train on: Kontkanen & Aila fit "a few hundred"
//! frames of the animations they show, Kirk & Arikan sweep cluster counts by hand. Too few
//! poses and a model learns the noise of its training set; the settings that suit one
//! character (24 pose clusters, a ridge of 1e-3) over- or under-fit another. So training
//! grows the set and chooses the settings on poses it does not train on:
//!
//! - **Held-back poses**: `validation` poses spread over the training clips, at least two per
//!   clip, at times `(i + 0.618) / n` of a clip of n, never on a training grid (whose times
//!   are `i / 2^k`). Their reference is the mean of two independent halves (`samples / 2` rays
//!   each, seeds 2 and 3 above the training seed), which costs what one reference would and
//!   measures that reference's own noise: the mean squared difference of the halves is four
//!   times the mean's variance, whatever the sampler's stratification ([`Selected::floor`]).
//! - **Training sets**: per clip, 9, 17, 33, 65, … poses (2^k + 1 with both ends, so each set
//!   holds the one before and its reference is traced once), while the total stays within
//!   `budget`; or exactly `frames` per clip when set.
//! - **Settings**: per training set, a coordinate search over the model's
//!   [`super::ModelEntry::search`] axes (linear: `ridge`; clustered: `clusters`, then
//!   `components`, `min_spread` and `ridge`), from the defaults, each value tried with the
//!   others at their best so far; a setting the caller fixed is not searched. What a model's
//!   training can keep across one set's search it keeps ([`super::ModelEntry::train_reusing`]).
//! - **Error**: the mean over held-back poses of each pose's RMSE against its reference (as
//!   `aokit compare` reports), the model guarded as it runs ([`super::Guard`]).
//! - **Growth** stops when a set's best model removes less than a tenth of the squared error
//!   left above the reference's own noise, when the error rises, or at the budget.
//! - **Leave one clip out**: with two clips or more, each setting is also trained once per
//!   clip on the other clips' training poses and judged on that clip's held-back poses; the
//!   mean over clips is the leave-one-clip-out error, what the model says of a motion it never
//!   saw (held-back poses lie between training poses: alone they chose large sets that fit the
//!   trained motions and nothing else). The model kept is, of every set and setting tried whose
//!   held-back error is within [`HELD_BACK_SLACK`] of the least, the one of least
//!   leave-one-clip-out error (with one clip, that of least held-back error). Choosing by the
//!   mean of the two errors instead doubled the error on the trained clips' own poses for a
//!   fifth less on a clip left out (BENCHMARKS, "Pose models on a clip left out"); a model is mostly asked about the motions it was trained on, and the guard
//!   ([`super::Guard`]) bounds what it says of others.
//!
//! Everything is seeded: the same inputs give the same model on any thread count.

use super::{model_entry, ModelEntry, ModelFile, PoseRef, PoseSet, ReferenceStore};
use crate::animated::skin::Character;
use crate::animated::{clip_times, Encoding};
use crate::error::{Error, Result};
use crate::method::Params;

/// What to search.
#[derive(Debug, Clone)]
pub struct Search {
    /// Clips to train on (indices into the character's clips).
    pub clips: Vec<usize>,
    /// Training poses per clip; `None`: grow the set (9, 17, 33, … per clip).
    pub frames: Option<u32>,
    /// The most training poses a grown set may have.
    pub budget: usize,
    /// Held-back poses over all clips (at least two per clip).
    pub validation: u32,
    /// Settings the caller fixed (not searched).
    pub fixed: Params,
    pub encoding: Encoding,
}

/// One model tried.
#[derive(Debug, Clone)]
pub struct Trial {
    pub frames: u32,
    pub poses: usize,
    pub params: Params,
    /// Mean per-pose RMSE on the held-back poses.
    pub rmse: f64,
    /// With two clips or more, the mean over clips of the held-back RMSE of a model trained
    /// without that clip (see the module doc).
    pub left_out: Option<f64>,
    /// Seconds the fit took (tracing excluded).
    pub fit_s: f64,
}

/// The chosen model.
pub struct Selected {
    pub file: ModelFile,
    pub frames: u32,
    /// The settings it was trained with (the caller's and the chosen ones).
    pub params: Params,
    /// Its mean per-pose RMSE on the held-back poses.
    pub rmse: f64,
    /// Its leave-one-clip-out error, with two clips or more (see the module doc).
    pub left_out: Option<f64>,
    /// Seconds its fit took.
    pub fit_s: f64,
    /// The RMS noise of the held-back poses' reference, measured (see the module doc).
    pub floor: f64,
    pub validation_poses: usize,
    pub trials: Vec<Trial>,
    /// Why the training set stopped growing.
    pub stopped: &'static str,
}

/// Where the search is, for progress output.
pub trait SearchProgress {
    /// A stage starts that must trace `poses` poses' reference AO.
    fn stage(&self, label: &str, poses: usize);
    /// One pose was traced.
    fn traced(&self);
    /// A training set's search ended: its best model, of `tried` models.
    fn searched(&self, best: &Trial, tried: usize);
}

/// No progress output.
pub struct Silent;

impl SearchProgress for Silent {
    fn stage(&self, _: &str, _: usize) {}
    fn traced(&self) {}
    fn searched(&self, _: &Trial, _: usize) {}
}

/// Per clip, `n` times at `(i + offset) / n` of the clip: held-back or held-out poses off
/// every training grid.
pub fn offset_poses(c: &Character, clips: &[usize], n: u32, offset: f32) -> Vec<PoseRef> {
    clips
        .iter()
        .flat_map(|&k| {
            let d = c.clips[k].duration();
            (0..n).map(move |i| PoseRef {
                clip: c.clips[k].name.clone(),
                time: d * (i as f32 + offset) / n as f32,
            })
        })
        .collect()
}

/// Held-back poses' offset: the golden section, off any `i / 2^k`.
pub const VALIDATION_OFFSET: f32 = 0.618034;

/// The held-back poses: `validation` spread over `clips`, at least two per clip.
pub fn held_back_poses(c: &Character, clips: &[usize], validation: u32) -> Vec<PoseRef> {
    let per_clip = validation.div_ceil(clips.len().max(1) as u32).max(2);
    offset_poses(c, clips, per_clip, VALIDATION_OFFSET)
}

/// `frames` poses over each clip, both ends included.
pub fn grid_poses(c: &Character, clips: &[usize], frames: u32) -> Vec<PoseRef> {
    clip_poses(c, clips, frames, false)
}

/// `frames` poses over each clip, both ends included, or the midpoints between them.
pub fn clip_poses(c: &Character, clips: &[usize], frames: u32, between: bool) -> Vec<PoseRef> {
    clips
        .iter()
        .flat_map(|&k| {
            clip_times(c, k, frames, between)
                .into_iter()
                .map(move |time| PoseRef {
                    clip: c.clips[k].name.clone(),
                    time,
                })
        })
        .collect()
}

/// The training sets to try: frames per clip.
fn schedule(search: &Search) -> Result<Vec<u32>> {
    let clips = search.clips.len().max(1);
    if let Some(f) = search.frames {
        return Ok(vec![f]);
    }
    let sizes: Vec<u32> = (3..16)
        .map(|k| (1u32 << k) + 1)
        .take_while(|&f| f as usize * clips <= search.budget)
        .collect();
    if sizes.is_empty() {
        return Err(Error::parameter(format!(
            "a budget of {} poses is under the smallest training set (9 per clip, {} in all)",
            search.budget,
            9 * clips
        )));
    }
    Ok(sizes)
}

/// Mean per-pose RMSE of `model`, guarded as it will run ([`super::Guard`]), on `set`.
fn held_back_rmse(model: &dyn super::PoseModel, guard: &super::Guard, set: &PoseSet) -> f64 {
    let mut out = vec![0.0f32; model.vertices()];
    let mut scratch = Vec::new();
    let total: f64 = set
        .features
        .iter()
        .zip(&set.visibility)
        .map(|(x, want)| {
            guard.evaluate_into(model, x, &mut out, &mut scratch);
            let se: f64 = out
                .iter()
                .zip(want)
                .map(|(a, b)| (*a as f64 - *b as f64).powi(2))
                .sum();
            (se / want.len().max(1) as f64).sqrt()
        })
        .sum();
    total / set.features.len().max(1) as f64
}

/// How far above the least held-back error a trial may be and still be kept for a lower
/// leave-one-clip-out error (see the module doc).
pub const HELD_BACK_SLACK: f64 = 0.1;

/// The poses of `set` of clip `clip` (`keep`), or of every other clip.
fn of_clip(set: &PoseSet, clip: &str, keep: bool) -> PoseSet {
    let mut out = PoseSet {
        poses: Vec::new(),
        features: Vec::new(),
        visibility: Vec::new(),
    };
    for ((p, f), v) in set.poses.iter().zip(&set.features).zip(&set.visibility) {
        if (p.clip == clip) == keep {
            out.poses.push(p.clone());
            out.features.push(f.clone());
            out.visibility.push(v.clone());
        }
    }
    out
}

/// The leave-one-clip-out error of `params` (see the module doc): `None` with fewer than two
/// clips; infinite where a fold cannot be trained with them (too few poses for its clusters).
fn left_out_rmse(
    entry: &ModelEntry,
    folds: &[(PoseSet, super::Guard, PoseSet)],
    params: &Params,
) -> Option<f64> {
    if folds.is_empty() {
        return None;
    }
    let mut total = 0.0;
    for (train, guard, valid) in folds {
        match (entry.train)(train, params) {
            Ok(m) => total += held_back_rmse(m.as_ref(), guard, valid),
            Err(_) => return Some(f64::INFINITY),
        }
    }
    Some(total / folds.len() as f64)
}

/// The mean of two independent estimates of the same poses, and the RMS noise of that mean:
/// `E[(a − b)²] = 4 Var(mean)` for independent, equally noisy halves.
pub fn merge_halves(a: PoseSet, b: &PoseSet) -> (PoseSet, f64) {
    let (mut sum, mut n) = (0.0f64, 0usize);
    let mut out = a;
    for (va, vb) in out.visibility.iter_mut().zip(&b.visibility) {
        for (x, y) in va.iter_mut().zip(vb) {
            sum += ((*x - *y) as f64).powi(2);
            n += 1;
            *x = 0.5 * (*x + *y);
        }
    }
    (out, (sum / (4.0 * n.max(1) as f64)).sqrt())
}

/// Trains `model` on growing training sets and searched settings (see the module doc).
pub fn select(
    c: &Character,
    model: &str,
    search: &Search,
    training: &mut ReferenceStore,
    held_back: &mut [ReferenceStore; 2],
    progress: &dyn SearchProgress,
) -> Result<Selected> {
    let entry: &ModelEntry = model_entry(model)?;
    if search.validation == 0 {
        return Err(Error::parameter("held-back poses must be at least 1"));
    }
    let sizes = schedule(search)?;
    let valid_poses = held_back_poses(c, &search.clips, search.validation);
    let [half_a, half_b] = held_back;
    progress.stage(
        "held-back poses",
        half_a.missing(&valid_poses) + half_b.missing(&valid_poses),
    );
    let a = half_a.pose_set(&valid_poses, search.encoding, &|| progress.traced())?;
    half_a.save()?;
    let b = half_b.pose_set(&valid_poses, search.encoding, &|| progress.traced())?;
    half_b.save()?;
    let (valid, floor) = merge_halves(a, &b);
    let mut trials = Vec::new();
    type Best = (
        f64,
        Option<f64>,
        f64,
        u32,
        Params,
        Box<dyn super::PoseModel>,
        Vec<PoseRef>,
    );
    let mut best: Option<Best> = None;
    let mut stopped = "the budget of training poses";
    let mut last_excess = f64::INFINITY;
    for (step, &frames) in sizes.iter().enumerate() {
        let poses = grid_poses(c, &search.clips, frames);
        progress.stage(
            &format!("training poses ({frames} per clip)"),
            training.missing(&poses),
        );
        let set = training.pose_set(&poses, search.encoding, &|| progress.traced())?;
        training.save()?;
        let guard = super::Guard::new(set.features.clone());
        // Leave one clip out: per clip, the other clips' training poses and its held-back ones.
        let folds: Vec<(PoseSet, super::Guard, PoseSet)> = if search.clips.len() >= 2 {
            search
                .clips
                .iter()
                .map(|&k| {
                    let name = &c.clips[k].name;
                    let train = of_clip(&set, name, false);
                    let guard = super::Guard::new(train.features.clone());
                    (train, guard, of_clip(&valid, name, true))
                })
                .filter(|(t, _, v)| !t.poses.is_empty() && !v.poses.is_empty())
                .collect()
        } else {
            Vec::new()
        };
        // Coordinate search from the defaults (and the caller's settings).
        let mut current = search.fixed.clone();
        let mut step_best: Option<(Trial, Box<dyn super::PoseModel>)> = None;
        let axes: Vec<_> = entry
            .search
            .iter()
            .filter(|(name, _)| search.fixed.given(name).is_none())
            .collect();
        let mut tried_here: Vec<(Params, f64)> = Vec::new();
        let mut scratch: super::TrainingScratch = None;
        let mut try_params = |p: &Params,
                              step_best: &mut Option<(Trial, Box<dyn super::PoseModel>)>|
         -> Result<f64> {
            if let Some((_, e)) = tried_here.iter().find(|(q, _)| q == p) {
                return Ok(*e);
            }
            let t = std::time::Instant::now();
            let m = (entry.train_reusing)(&set, p, &mut scratch)?;
            let fit_s = t.elapsed().as_secs_f64();
            let rmse = held_back_rmse(m.as_ref(), &guard, &valid);
            let left_out = left_out_rmse(entry, &folds, p);
            let trial = Trial {
                frames,
                poses: poses.len(),
                params: p.clone(),
                rmse,
                left_out,
                fit_s,
            };
            tried_here.push((p.clone(), rmse));
            if step_best.as_ref().is_none_or(|(b, _)| rmse < b.rmse) {
                *step_best = Some((trial.clone(), m));
            }
            trials.push(trial);
            Ok(rmse)
        };
        try_params(&current, &mut step_best)?;
        for (name, values) in &axes {
            let mut axis_best: Option<(f64, &str)> = None;
            for &v in values.iter() {
                if !(entry.admits)(name, v, poses.len()) {
                    continue;
                }
                let mut p = current.clone();
                p.set(name, v);
                let e = try_params(&p, &mut step_best)?;
                if axis_best.is_none_or(|(b, _)| e < b) {
                    axis_best = Some((e, v));
                }
            }
            if let Some((_, v)) = axis_best {
                current.set(name, v);
            }
        }
        let (best_trial, m) = step_best.expect("one model was tried");
        progress.searched(&best_trial, tried_here.len());
        let Trial {
            rmse,
            left_out,
            fit_s,
            params,
            ..
        } = best_trial;
        let excess = (rmse * rmse - floor * floor).max(0.0);
        let improved = best.as_ref().is_none_or(|b| rmse < b.0);
        if improved {
            best = Some((rmse, left_out, fit_s, frames, params, m, poses));
        }
        if search.frames.is_none() && step + 1 < sizes.len() {
            if !improved {
                stopped = if folds.is_empty() {
                    "the held-back error rose"
                } else {
                    "the held-back and left-out-clip error rose"
                };
                break;
            }
            if excess > 0.9 * last_excess {
                stopped = if folds.is_empty() {
                    "the held-back error stopped improving"
                } else {
                    "the held-back and left-out-clip error stopped improving"
                };
                break;
            }
        }
        last_excess = excess;
        if search.frames.is_some() {
            stopped = "a fixed training set";
        }
    }
    let (mut rmse, mut left_out, mut fit_s, mut frames, mut params, mut model, mut poses) =
        best.expect("one training set was tried");
    // Of the trials within the slack of the least held-back error, the one of least
    // leave-one-clip-out error (see the module doc), trained again on its set (whose reference
    // the store holds: nothing is traced).
    let least = trials.iter().map(|t| t.rmse).fold(f64::INFINITY, f64::min);
    let general = trials
        .iter()
        .filter(|t| t.left_out.is_some() && t.rmse <= least * (1.0 + HELD_BACK_SLACK))
        .min_by(|a, b| {
            a.left_out
                .partial_cmp(&b.left_out)
                .unwrap_or(std::cmp::Ordering::Equal)
                .then(a.rmse.total_cmp(&b.rmse))
        });
    if let Some(t) = general.filter(|t| !(t.frames == frames && t.params == params)) {
        let chosen = grid_poses(c, &search.clips, t.frames);
        let set = training.pose_set(&chosen, search.encoding, &|| progress.traced())?;
        let start = std::time::Instant::now();
        model = (entry.train)(&set, &t.params)?;
        fit_s = start.elapsed().as_secs_f64();
        (rmse, left_out, frames, params, poses) =
            (t.rmse, t.left_out, t.frames, t.params.clone(), chosen);
    }
    Ok(Selected {
        file: ModelFile {
            model,
            encoding: search.encoding,
            character: crate::occluder::fingerprint(&c.rest),
            vertices: c.rest.vertex_count(),
            poses,
        },
        frames,
        params,
        rmse,
        left_out,
        fit_s,
        floor,
        validation_poses: valid_poses.len(),
        trials,
        stopped,
    })
}
