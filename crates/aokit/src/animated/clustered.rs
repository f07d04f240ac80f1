//! Kirk & Arikan's clustered pose → AO model.
//!
//! This work is based on: A. G. Kirk & O. Arikan, "Real-Time Ambient Occlusion for Dynamic
//! Character Skins", ACM SIGGRAPH Symposium on Interactive 3D Graphics and Games (I3D) 2007 (the
//! report's §5.2).
//!
//! Training, from the poses' features x_p (eq. 17's, as the linear model's) and reference
//! visibility a_p:
//! - **Vertex clusters** (§5.2.2's greedy hierarchical scheme): all vertices start in one
//!   cluster; the cluster with the largest spread is split by making its vertex farthest from
//!   the centre a new cluster's seed and assigning each of its vertices to the nearer centre
//!   (two refinement passes), until there are `vertex_clusters`. Vertices are compared by their
//!   AO over the training poses, so a cluster holds vertices whose occlusion changes alike.
//!   Per vertex cluster, the SVD of its vertices' mean-removed AO signals keeps `basis` signals;
//!   each vertex stores its mean and `basis` weights. This is the compression: a vertex's AO in
//!   any pose is its mean plus a few shared signals, which also drops much of the training
//!   AO's ray noise. Stored: means at 16 bits, weights at 8 bits (one scale per vertex cluster
//!   and signal), cluster centres, PCA axes and maps at 16 bits over each array's range; the
//!   model evaluates the rounded values, as a loaded file does.
//! - **The global map**: a PCA of every training pose about their mean, keeping `components`
//!   directions (at most the poses − 1, and those above `min_spread` of the first's spread),
//!   and a linear map from the pose's coordinates and a constant to each vertex cluster's
//!   signals, by the ridge pseudo-inverse of [`super::linear::ridge_pinv`] (`ridge`).
//! - **Pose clusters** (§5.2.2, with `clusters` ≥ 2): k-means (k-means++ seeding from `seed`,
//!   Lloyd iterations) over the feature vectors; per cluster a PCA of its poses about their
//!   centre (`local_components`) and a linear map of what the global map leaves of the
//!   signals on its poses (`local_ridge`).
//!
//! Run time (§5.2.3): the global map, plus each pose cluster's correction weighted by a
//! normalized Gaussian of the pose's distance to the cluster centre (bandwidth: twice the
//! cluster's RMS radius) — the zeroth-order moving-least-squares (Shepard) blend, so AO
//! changes smoothly where an animation crosses from one cluster to the next; clusters weighing
//! under 1e-4 are skipped. Then per vertex its mean plus `basis` multiply-adds, clamped to
//! [0, 1]. Fixed-size scratch on the stack: no allocation per frame.
//!
//! Deviations, each measured on the three characters the defaults were chosen on
//! (RobotExpressive, CesiumMan, Fox; BENCHMARKS, "Clustered pose model"), and reported on two
//! others:
//! - The paper fits each pose cluster's map on its own poses. Here the clusters only correct
//!   one global map: fitted alone, 2 and 8 clusters of about 230 and 60 poses extrapolated
//!   between clusters (RobotExpressive, 462 training poses: held-back RMSE 0.096 and 0.168
//!   against 0.0236 for the global map alone); as corrections, 8 clusters gave 0.0253. The
//!   selection ([`super::select`]) tries 1, 4 and 16 clusters and keeps what the held-back
//!   poses favour: the global map alone on RobotExpressive and Fox, 16 clusters on CesiumMan
//!   and BCN_Epileptic, 4 on Testwuson.
//! - PCA coordinates are not whitened (see `fit_cluster`), features are joint rotation matrices
//!   rather than the paper's handles (`--features handles` gives those), and the vertex side is
//!   larger than the paper's (256 clusters of 16 signals, against 32 of 6 before): on
//!   RobotExpressive the pose side's old settings gave 0.0587 and each change removed part of
//!   the gap to the linear model (0.0241), the three together put it below it (0.0236).

use super::linear::{ridge_pinv, shape};
use super::{PoseModel, PoseSet, TrainingScratch};
use crate::binfile::{put_bytes, put_count, put_f32s, put_quantized, put_str, ByteReader};
use crate::error::{Error, Result};
use crate::method::{ParamSpec, Params};
use crate::sampling::Rng;
use nalgebra::DMatrix;
use std::collections::BTreeMap;

crate::settings! {
    /// Settings of the clustered pose model.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct ClusteredSettings for "clustered" {
        clusters: u64 = "1", "pose clusters (k-means) whose maps add to the global map's; 1: the global map alone",
            valid "positive" if |v| *v > 0;
        components: u64 = "512", "PCA directions of the global map (at most 512; fewer when the poses or features are fewer)",
            valid "in 1..=512" if |v| (1..=MAX_COMPONENTS as u64).contains(v);
        vertex_clusters: u64 = "256", "vertex clusters (greedy hierarchical)",
            valid "positive" if |v| *v > 0;
        basis: u64 = "16", "AO signals per vertex cluster (at most 16)",
            valid "in 1..=16" if |v| (1..=MAX_BASIS as u64).contains(v);
        min_spread: f32 = "0", "keep PCA directions whose spread is above this share of the first's",
            valid "in [0, 1)" if |v| (0.0..1.0).contains(v);
        ridge: f32 = "1e-3", "ridge term of the global map, relative to the largest singular value of its coordinates",
            valid "in [0, 1)" if |v| (0.0..1.0).contains(v);
        // Not marked `applies … clusters above 1`: training searches `clusters` from 1, so a
        // value given for the pose clusters' maps must be accepted while it tries one cluster.
        local_components: u64 = "4", "PCA directions of each pose cluster's map (at most 512; used with clusters above 1)",
            valid "in 1..=512" if |v| (1..=MAX_COMPONENTS as u64).contains(v);
        local_ridge: f32 = "0.1", "ridge term of the pose clusters' maps, relative as ridge's (used with clusters above 1)",
            valid "in [0, 1)" if |v| (0.0..1.0).contains(v);
        seed: u64 = "0", "seed of the k-means seeding";
    }
}

pub const PARAMS: &[ParamSpec] = ClusteredSettings::PARAMS;

const MAX_COMPONENTS: usize = 512;
const MAX_BASIS: usize = 16;
const MAX_SIGNALS: usize = 4096;
/// Pose clusters `evaluate_into` blends (its weights are fixed-size scratch on the stack).
const MAX_CLUSTERS: usize = 4096;

/// One pose cluster: its centre, PCA basis, bandwidth and maps.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseCluster {
    pub centre: Vec<f32>,
    /// `components` rows of `features` numbers.
    pub axes: Vec<f32>,
    pub components: usize,
    pub bandwidth: f32,
    /// The map from the pose's coordinates and a constant to every signal: components + 1 rows,
    /// each vertex_clusters × basis signals (row-major), so that evaluation adds one scaled
    /// contiguous row per coordinate.
    pub maps: Vec<f32>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct ClusteredModel {
    pub features: usize,
    pub vertices: usize,
    pub basis: usize,
    pub vertex_clusters: usize,
    pub settings: BTreeMap<String, String>,
    /// The global map, over every training pose (its bandwidth unused).
    pub base: PoseCluster,
    /// With `clusters` ≥ 2, the pose clusters' maps of what `base` leaves; else none.
    pub clusters: Vec<PoseCluster>,
    /// Per vertex: its cluster, mean, and `basis` weights (as stored: 16-bit means, 8-bit
    /// weights scaled per vertex cluster and signal by `scales`).
    pub vertex_cluster: Vec<u32>,
    pub mean: Vec<f32>,
    pub weights: Vec<f32>,
    pub scales: Vec<f32>,
}

fn dist2(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

/// k-means with k-means++ seeding: labels and centres.
fn kmeans(points: &[Vec<f32>], k: usize, seed: u64) -> (Vec<usize>, Vec<Vec<f32>>) {
    let mut rng = Rng::new(seed, 0x6b6d);
    let mut centres = vec![points[(rng.next_u64() % points.len() as u64) as usize].clone()];
    while centres.len() < k {
        let d: Vec<f32> = points
            .iter()
            .map(|p| {
                centres
                    .iter()
                    .map(|c| dist2(p, c))
                    .fold(f32::INFINITY, f32::min)
            })
            .collect();
        let total: f32 = d.iter().sum();
        if total <= 0.0 {
            break;
        }
        let mut r = rng.next_f32() * total;
        let mut pick = points.len() - 1;
        for (i, &x) in d.iter().enumerate() {
            if r < x {
                pick = i;
                break;
            }
            r -= x;
        }
        centres.push(points[pick].clone());
    }
    let mut labels = vec![0; points.len()];
    for _ in 0..50 {
        let mut changed = false;
        for (i, p) in points.iter().enumerate() {
            let best = (0..centres.len())
                .min_by(|&a, &b| dist2(p, &centres[a]).total_cmp(&dist2(p, &centres[b])))
                .expect("a centre");
            changed |= best != labels[i];
            labels[i] = best;
        }
        for (c, centre) in centres.iter_mut().enumerate() {
            let members: Vec<&Vec<f32>> = points
                .iter()
                .zip(&labels)
                .filter(|(_, &l)| l == c)
                .map(|(p, _)| p)
                .collect();
            if members.is_empty() {
                continue;
            }
            for (f, x) in centre.iter_mut().enumerate() {
                *x = members.iter().map(|m| m[f]).sum::<f32>() / members.len() as f32;
            }
        }
        if !changed {
            break;
        }
    }
    // Drop clusters left empty.
    let used: Vec<usize> = (0..centres.len()).filter(|c| labels.contains(c)).collect();
    let labels = labels
        .iter()
        .map(|l| used.iter().position(|u| u == l).expect("used"))
        .collect();
    (
        labels,
        used.into_iter().map(|c| centres[c].clone()).collect(),
    )
}

/// One PCA of the poses `rows` about `centre` and its ridge map to `targets` (per vertex
/// cluster, every pose's signals, poses × basis): the cluster (bandwidth 1; the caller sets
/// it) and, with `want_fit`, the map's values at `rows` per vertex cluster.
///
/// Directions that carry at least `min_spread` of the first one's spread, at most `components`
/// and one fewer than the poses (so the fit stays overdetermined). The coordinates are left in
/// feature units, not whitened, so that the ridge (relative to the largest singular value, as
/// the linear model's) shrinks the faint directions most: whitened to unit variance, a faint
/// direction weighed as much as the first, and with every direction kept the held-back error
/// on RobotExpressive rose from 0.026 to 0.52 (BENCHMARKS, "Clustered pose model").
fn fit_cluster(
    set: &PoseSet,
    rows: &[usize],
    centre: &[f32],
    (components, min_spread, ridge): (usize, f64, f64),
    targets: &[DMatrix<f64>],
    want_fit: bool,
) -> (PoseCluster, Vec<DMatrix<f64>>) {
    let features = centre.len();
    let n = rows.len();
    let x = DMatrix::from_fn(n, features, |r, f| {
        (set.features[rows[r]][f] - centre[f]) as f64
    });
    let mut d = components.min(n.saturating_sub(1)).min(features);
    let mut axes = Vec::new();
    let mut z = DMatrix::<f64>::from_element(n, 1, 1.0);
    if d > 0 {
        let svd = x.clone().svd(false, true);
        let vt = svd.v_t.expect("computed");
        let sv = &svd.singular_values;
        let first = sv.iter().copied().fold(0.0, f64::max);
        d = (0..d.min(vt.nrows()))
            .take_while(|&a| sv[a] > min_spread * first && sv[a] > 1e-9)
            .count();
        let top = vt.rows(0, d);
        axes = (0..d)
            .flat_map(|a| (0..features).map(move |f| (a, f)))
            .map(|(a, f)| top[(a, f)] as f32)
            .collect();
        z = DMatrix::from_element(n, d + 1, 1.0);
        z.view_mut((0, 0), (n, d))
            .copy_from(&(&x * top.transpose()));
    }
    let zinv = ridge_pinv(&z, ridge);
    let basis = targets.first().map_or(0, |t| t.ncols());
    let mut fitted = Vec::new();
    let per_cluster: Vec<DMatrix<f64>> = targets
        .iter()
        .map(|t| {
            let target = DMatrix::from_fn(n, basis, |r, b| t[(rows[r], b)]);
            let map = &zinv * target;
            if want_fit {
                fitted.push(&z * &map);
            }
            map
        })
        .collect();
    let mut maps = Vec::with_capacity(targets.len() * (d + 1) * basis);
    for row in 0..=d {
        for map in &per_cluster {
            maps.extend((0..basis).map(|b| map[(row, b)] as f32));
        }
    }
    let cluster = PoseCluster {
        centre: centre.to_vec(),
        axes,
        components: d,
        bandwidth: 1.0,
        maps,
    };
    (cluster, fitted)
}

/// The greedy hierarchical vertex clustering on the columns of `signals` (poses × vertices).
///
/// Each cluster's centre and spread are kept and only the two clusters a split changes are
/// recomputed (recomputing every cluster per split made training quadratic in the cluster
/// count); distances are taken column by column without temporaries.
fn vertex_clusters(signals: &DMatrix<f64>, target: usize) -> Vec<usize> {
    let (p, v) = (signals.nrows(), signals.ncols());
    let column = |i: usize| signals.column(i);
    let d2 = |i: usize, m: &[f64]| -> f64 {
        column(i)
            .iter()
            .zip(m)
            .map(|(a, b)| (a - b) * (a - b))
            .sum()
    };
    let mut members: Vec<Vec<usize>> = vec![(0..v).collect()];
    let centre_of = |ids: &[usize]| -> Vec<f64> {
        let mut m = vec![0.0f64; p];
        for &i in ids {
            for (x, a) in m.iter_mut().zip(column(i).iter()) {
                *x += a;
            }
        }
        let n = ids.len().max(1) as f64;
        m.iter_mut().for_each(|x| *x /= n);
        m
    };
    let spread_of = |ids: &[usize], m: &[f64]| -> f64 { ids.iter().map(|&i| d2(i, m)).sum() };
    let mut centres = vec![centre_of(&members[0])];
    let mut spreads = vec![spread_of(&members[0], &centres[0])];
    while members.len() < target.min(v) {
        // The cluster with the largest spread (the first of equals, as before).
        let mut worst = (0, -1.0f64);
        for (c, ids) in members.iter().enumerate() {
            if spreads[c] > worst.1 && ids.len() > 1 {
                worst = (c, spreads[c]);
            }
        }
        if worst.1 <= 0.0 {
            break;
        }
        let c = worst.0;
        let ids = std::mem::take(&mut members[c]);
        let mut m_old = centres[c].clone();
        let far = *ids
            .iter()
            .max_by(|&&a, &&b| d2(a, &m_old).total_cmp(&d2(b, &m_old)))
            .expect("members");
        let mut m_new: Vec<f64> = column(far).iter().copied().collect();
        let (mut keep, mut split) = (Vec::new(), Vec::new());
        for _ in 0..2 {
            keep.clear();
            split.clear();
            for &i in &ids {
                if d2(i, &m_new) < d2(i, &m_old) {
                    split.push(i);
                } else {
                    keep.push(i);
                }
            }
            if split.is_empty() {
                keep.retain(|&i| i != far);
                split.push(far);
            }
            m_old = centre_of(&keep);
            m_new = centre_of(&split);
        }
        spreads[c] = spread_of(&keep, &m_old);
        centres[c] = m_old;
        members[c] = keep;
        spreads.push(spread_of(&split, &m_new));
        centres.push(m_new);
        members.push(split);
    }
    // Labels follow from the members: cluster c holds members[c].
    let mut label = vec![0usize; v];
    for (c, ids) in members.iter().enumerate() {
        for &i in ids {
            label[i] = c;
        }
    }
    label
}

/// The vertex side of a clustered model: vertex clusters, per vertex its mean and basis
/// weights, per vertex cluster its AO signals over the training poses. It depends only on the
/// training set, `vertex_clusters` and `basis`, so a settings search over the pose side reuses it.
struct VertexPart {
    requested: (usize, usize),
    vc: Vec<usize>,
    m: usize,
    mean: Vec<f32>,
    weights: Vec<f32>,
    /// Per vertex cluster: poses × basis.
    signals: Vec<DMatrix<f64>>,
}

impl VertexPart {
    fn build(set: &PoseSet, m: usize, basis: usize) -> VertexPart {
        let (poses, vertices) = (set.visibility.len(), set.visibility[0].len());
        let requested = (m, basis);
        let a = DMatrix::from_fn(poses, vertices, |r, c| set.visibility[r][c] as f64);

        // Vertex clusters and their AO signals.
        let vc = vertex_clusters(&a, m);
        let m = vc.iter().max().map_or(1, |x| x + 1);
        let mut mean = vec![0f32; vertices];
        let mut weights = vec![0f32; vertices * basis];
        // Per vertex cluster (independent, so in parallel; the same result on any thread
        // count): its members' means, the SVD of their mean-removed AO, and its top signals.
        use rayon::prelude::*;
        // (members, their means, poses × basis signals, basis × members weights)
        type Part = (Vec<usize>, Vec<f64>, DMatrix<f64>, DMatrix<f64>);
        let parts: Vec<Part> = (0..m)
            .into_par_iter()
            .map(|c| {
                let members: Vec<usize> = (0..vertices).filter(|&i| vc[i] == c).collect();
                let mut centred = DMatrix::<f64>::zeros(poses, members.len());
                let mut mus = Vec::with_capacity(members.len());
                for (col, &v) in members.iter().enumerate() {
                    let mu = a.column(v).mean();
                    mus.push(mu);
                    for r in 0..poses {
                        centred[(r, col)] = a[(r, v)] - mu;
                    }
                }
                let svd = centred.svd(true, true);
                let (u, vt) = (svd.u.expect("computed"), svd.v_t.expect("computed"));
                let keep = basis.min(svd.singular_values.len());
                let mut s = DMatrix::<f64>::zeros(poses, basis);
                for b in 0..keep {
                    let sigma = svd.singular_values[b];
                    for r in 0..poses {
                        s[(r, b)] = u[(r, b)] * sigma;
                    }
                }
                (members, mus, s, vt.rows(0, keep).into_owned())
            })
            .collect();
        let mut signals: Vec<DMatrix<f64>> = Vec::with_capacity(m); // poses × basis per cluster
        for (members, mus, s, vt) in parts {
            for (col, &v) in members.iter().enumerate() {
                mean[v] = mus[col] as f32;
                for b in 0..vt.nrows() {
                    weights[v * basis + b] = vt[(b, col)] as f32;
                }
            }
            signals.push(s);
        }

        VertexPart {
            requested,
            vc,
            m,
            mean,
            weights,
            signals,
        }
    }
}

impl ClusteredModel {
    pub fn train(set: &PoseSet, p: &Params) -> Result<ClusteredModel> {
        Self::train_reusing(set, p, &mut None)
    }

    /// [`Self::train`], keeping the vertex side (clusters, signals) in `scratch` for the next
    /// call on the same training set: `scratch` must not move to another set.
    pub fn train_reusing(
        set: &PoseSet,
        p: &Params,
        scratch: &mut TrainingScratch,
    ) -> Result<ClusteredModel> {
        let s = ClusteredSettings::from_params(p)?;
        let (poses, features, vertices) = shape(set)?;
        let k = s.clusters.clamp(1, poses as u64) as usize;
        let components = s.components as usize;
        let m = s.vertex_clusters as usize;
        let basis = s.basis as usize;
        let ridge = s.ridge as f64;
        let local_ridge = s.local_ridge as f64;
        let local_components = s.local_components as usize;
        if m * basis > MAX_SIGNALS {
            return Err(Error::parameter(
                "vertex_clusters × basis must be at most 4096",
            ));
        }
        let seed = s.seed;
        let min_spread = s.min_spread as f64;
        let fresh = |s: &TrainingScratch| {
            s.as_ref()
                .and_then(|b| b.downcast_ref::<VertexPart>())
                .is_some_and(|v| v.requested == (m, basis))
        };
        if !fresh(scratch) {
            *scratch = Some(Box::new(VertexPart::build(set, m, basis)));
        }
        let part = scratch
            .as_ref()
            .and_then(|b| b.downcast_ref::<VertexPart>())
            .expect("built above");
        let (vc, m, signals) = (&part.vc, part.m, &part.signals);
        let (mean, weights) = (part.mean.clone(), part.weights.clone());

        // The global part: one PCA over every training pose and its map to the signals.
        let everything: Vec<usize> = (0..poses).collect();
        let global_centre: Vec<f32> = (0..features)
            .map(|f| set.features.iter().map(|x| x[f] as f64).sum::<f64>() / poses as f64)
            .map(|x| x as f32)
            .collect();
        let (base, fitted) = fit_cluster(
            set,
            &everything,
            &global_centre,
            (components, min_spread, ridge),
            signals,
            k > 1,
        );
        // Pose clusters (k ≥ 2), each mapping to what the global map leaves of the signals on
        // its own poses.
        let mut clusters = Vec::new();
        if k > 1 {
            let residual: Vec<DMatrix<f64>> =
                signals.iter().zip(&fitted).map(|(s, f)| s - f).collect();
            let (labels, centres) = kmeans(&set.features, k, seed);
            for (c, centre) in centres.iter().enumerate() {
                let rows: Vec<usize> = (0..poses).filter(|&i| labels[i] == c).collect();
                let (mut cluster, _) = fit_cluster(
                    set,
                    &rows,
                    centre,
                    (local_components, min_spread, local_ridge),
                    &residual,
                    false,
                );
                let rms = (rows
                    .iter()
                    .map(|&r| dist2(&set.features[r], centre) as f64)
                    .sum::<f64>()
                    / rows.len() as f64)
                    .sqrt() as f32;
                cluster.bandwidth = (2.0 * rms).max(1e-3);
                clusters.push(cluster);
            }
        }
        // Every setting as written (the model file records the user's text, e.g. `1e-2`).
        let settings = PARAMS
            .iter()
            .map(|spec| {
                let value = p.given(spec.name).unwrap_or(spec.default);
                (spec.name.to_string(), value.to_string())
            })
            .collect();
        let mut model = ClusteredModel {
            features,
            vertices,
            basis,
            vertex_clusters: m,
            settings,
            base,
            clusters,
            vertex_cluster: vc.iter().map(|&c| c as u32).collect(),
            mean,
            weights,
            scales: Vec::new(),
        };
        model.quantize();
        Ok(model)
    }

    /// Rounds the per-vertex data to what the file stores: means to 16 bits over [0, 1],
    /// weights to 8 bits signed with one scale per vertex cluster and signal.
    fn quantize(&mut self) {
        // Per pose cluster, centre, axes and maps as 16-bit fixed point over each one's range.
        for c in std::iter::once(&mut self.base).chain(&mut self.clusters) {
            for v in [&mut c.centre, &mut c.axes, &mut c.maps] {
                crate::binfile::quantize_in_place(v, 16);
            }
        }
        let b = self.basis;
        self.scales = vec![0.0; self.vertex_clusters * b];
        for v in 0..self.vertices {
            let c = self.vertex_cluster[v] as usize;
            for k in 0..b {
                let s = &mut self.scales[c * b + k];
                *s = s.max(self.weights[v * b + k].abs());
            }
        }
        for v in 0..self.vertices {
            self.mean[v] = (self.mean[v].clamp(0.0, 1.0) * 65535.0).round() / 65535.0;
            let c = self.vertex_cluster[v] as usize;
            for k in 0..b {
                let s = self.scales[c * b + k];
                let w = &mut self.weights[v * b + k];
                *w = if s > 0.0 {
                    (*w / s * 127.0).round() / 127.0 * s
                } else {
                    0.0
                };
            }
        }
    }

    /// Reads a model written by `write_body`. Every stated dimension is checked against the
    /// bytes (the lists' lengths) and the others, and against the fixed-size scratch of
    /// `evaluate_into`: a forged file must be refused here, not index out of bounds at run time.
    pub fn read_body(r: &mut ByteReader) -> Result<ClusteredModel> {
        let shape = |what: String| Error::format(format!("clustered model: {what}"));
        // Products of stated sizes, saturating: an overflow is a length no list can have.
        let mul = |a: usize, b: usize| a.saturating_mul(b);
        let features = r.count()?;
        let vertices = r.count()?;
        let basis = r.count()?;
        let m = r.count()?;
        if features == 0 || vertices == 0 {
            return Err(shape(format!(
                "{features} features and {vertices} vertices"
            )));
        }
        if !(1..=MAX_BASIS).contains(&basis) || m == 0 || mul(m, basis) > MAX_SIGNALS {
            return Err(shape(format!(
                "{m} vertex clusters × {basis} signals (basis 1..={MAX_BASIS}, at most {MAX_SIGNALS} signals)"
            )));
        }
        // Each setting is two strings of at least their length (4 bytes).
        let n_settings = r.count_of(8, "settings")?;
        let mut settings = BTreeMap::new();
        for _ in 0..n_settings {
            let k = r.string()?;
            settings.insert(k, r.string()?);
        }
        // A pose cluster (the global map first, as "pose cluster 0"): its component count, centre,
        // axes, bandwidth and maps, each checked against the stated sizes.
        let read_cluster = |r: &mut ByteReader, k: usize| -> Result<PoseCluster> {
            let components = r.count()?;
            let centre = r.quantized(16)?;
            let axes = r.quantized(16)?;
            let bandwidth = r.f32s()?;
            let maps = r.quantized(16)?;
            if components > MAX_COMPONENTS
                || centre.len() != features
                || axes.len() != mul(components, features)
                || maps.len() != mul(mul(m, components + 1), basis)
            {
                return Err(shape(format!(
                    "pose cluster {k} of the wrong shape ({components} components, {} centre, {} axis and {} map values)",
                    centre.len(),
                    axes.len(),
                    maps.len()
                )));
            }
            // The blend divides by the bandwidth squared; the writer keeps it at least 1e-3.
            let bandwidth = match bandwidth.as_slice() {
                [b] if *b > 0.0 => *b,
                _ => {
                    return Err(shape(format!(
                        "pose cluster {k}: bandwidth is not one positive value"
                    )))
                }
            };
            Ok(PoseCluster {
                centre,
                axes,
                components,
                bandwidth,
                maps,
            })
        };
        let base = read_cluster(r, 0)?;
        // Each further cluster at least: its component count, three quantized lists' headers
        // and the bandwidth list (4 + 3 · 12 + 8 bytes).
        let n_clusters = r.count_of(48, "pose clusters")?;
        if n_clusters > MAX_CLUSTERS || n_clusters == 1 {
            return Err(shape(format!(
                "{n_clusters} pose clusters besides the global map (none, or 2..={MAX_CLUSTERS})"
            )));
        }
        let clusters = (1..=n_clusters)
            .map(|k| read_cluster(r, k))
            .collect::<Result<Vec<_>>>()?;
        let scales = r.f32s()?;
        let index = r.byte_run()?;
        let means = r.byte_run()?;
        let quantized = r.byte_run()?;
        if scales.len() != m * basis
            || index.len() != mul(2, vertices)
            || means.len() != mul(2, vertices)
            || quantized.len() != mul(vertices, basis)
        {
            return Err(shape(format!(
                "{} scales, {} index, {} mean and {} weight bytes for {vertices} vertices, {m} vertex clusters and {basis} signals",
                scales.len(),
                index.len(),
                means.len(),
                quantized.len()
            )));
        }
        // Scales are largest absolute weights, never negative.
        if scales.iter().any(|&s| s < 0.0) {
            return Err(shape("a negative weight scale".into()));
        }
        let vertex_cluster: Vec<u32> = index
            .chunks_exact(2)
            .map(|c| u16::from_le_bytes([c[0], c[1]]) as u32)
            .collect();
        if let Some(v) = vertex_cluster.iter().position(|&c| c as usize >= m) {
            return Err(shape(format!(
                "vertex {v} in vertex cluster {} of {m}",
                vertex_cluster[v]
            )));
        }
        let mean: Vec<f32> = means
            .chunks_exact(2)
            .map(|c| u16::from_le_bytes([c[0], c[1]]) as f32 / 65535.0)
            .collect();
        let weights: Vec<f32> = (0..vertices * basis)
            .map(|i| {
                // In range: checked above.
                let c = vertex_cluster[i / basis] as usize;
                quantized[i] as i8 as f32 / 127.0 * scales[c * basis + i % basis]
            })
            .collect();
        Ok(ClusteredModel {
            features,
            vertices,
            basis,
            vertex_clusters: m,
            settings,
            base,
            clusters,
            vertex_cluster,
            mean,
            weights,
            scales,
        })
    }

    /// Adds `weight` times pose cluster `c`'s map of `x` to the signals `s`.
    fn accumulate(&self, c: &PoseCluster, x: &[f32], weight: f32, s: &mut [f32]) {
        let b = self.basis;
        let d = c.components;
        let mut z = [0f32; MAX_COMPONENTS + 1];
        for (a, za) in z.iter_mut().enumerate().take(d) {
            let axis = &c.axes[a * self.features..(a + 1) * self.features];
            *za = axis
                .iter()
                .zip(x)
                .zip(&c.centre)
                .map(|((ax, xi), ci)| ax * (xi - ci))
                .sum();
        }
        z[d] = 1.0;
        let signals = self.vertex_clusters * b;
        for (row, &zr) in z[..=d].iter().enumerate() {
            let scale = weight * zr;
            let map = &c.maps[row * signals..(row + 1) * signals];
            for (o, &mv) in s[..signals].iter_mut().zip(map) {
                *o += scale * mv;
            }
        }
    }

    /// The normalized blending weights of the pose clusters for `x`.
    fn blend(&self, x: &[f32], w: &mut [f32]) {
        let mut total = 0.0;
        let mut nearest = (0, f32::INFINITY);
        for (k, c) in self.clusters.iter().enumerate() {
            let d2 = dist2(x, &c.centre);
            if d2 < nearest.1 {
                nearest = (k, d2);
            }
            w[k] = (-d2 / (c.bandwidth * c.bandwidth)).exp();
            total += w[k];
        }
        if total < 1e-12 {
            w[..self.clusters.len()].fill(0.0);
            w[nearest.0] = 1.0;
            return;
        }
        for x in &mut w[..self.clusters.len()] {
            *x /= total;
        }
    }
}

/// A pose cluster as the model file stores it (read back by `read_body`).
fn write_cluster(out: &mut Vec<u8>, c: &PoseCluster) {
    put_count(out, c.components);
    put_quantized(out, &c.centre, 16);
    put_quantized(out, &c.axes, 16);
    put_f32s(out, &[c.bandwidth]);
    put_quantized(out, &c.maps, 16);
}

impl PoseModel for ClusteredModel {
    fn name(&self) -> &'static str {
        "clustered"
    }

    fn vertices(&self) -> usize {
        self.vertices
    }

    fn features(&self) -> usize {
        self.features
    }

    fn evaluate_into(&self, x: &[f32], out: &mut [f32]) {
        let (m, b) = (self.vertex_clusters, self.basis);
        let mut s = [0f32; MAX_SIGNALS];
        let s = &mut s[..m * b];
        self.accumulate(&self.base, x, 1.0, s);
        let mut w = [0f32; MAX_CLUSTERS];
        let k = self.clusters.len().min(w.len());
        if k > 0 {
            self.blend(x, &mut w[..k]);
        }
        for (c, &wk) in self.clusters.iter().zip(&w[..k]) {
            if wk >= 1e-4 {
                self.accumulate(c, x, wk, s);
            }
        }
        for (v, o) in out.iter_mut().enumerate().take(self.vertices) {
            let c = self.vertex_cluster[v] as usize;
            let sig = &s[c * b..(c + 1) * b];
            let wv = &self.weights[v * b..(v + 1) * b];
            let a = self.mean[v] + sig.iter().zip(wv).map(|(x, y)| x * y).sum::<f32>();
            *o = a.clamp(0.0, 1.0);
        }
    }

    fn bytes(&self) -> usize {
        // As stored: per pose cluster 16-bit centre, axes and maps (each with an f32 range) and
        // an f32 bandwidth; f32 scales; per vertex a u16 cluster index, a u16 mean and one
        // signed byte per signal.
        let per_cluster: usize = std::iter::once(&self.base)
            .chain(&self.clusters)
            .map(|c| 2 * (c.centre.len() + c.axes.len() + c.maps.len()) + 3 * 8 + 4)
            .sum();
        per_cluster + 4 * self.scales.len() + self.vertices * (4 + self.basis)
    }

    fn params(&self) -> BTreeMap<String, String> {
        self.settings.clone()
    }

    fn write_body(&self, out: &mut Vec<u8>) {
        put_count(out, self.features);
        put_count(out, self.vertices);
        put_count(out, self.basis);
        put_count(out, self.vertex_clusters);
        put_count(out, self.settings.len());
        for (k, v) in &self.settings {
            put_str(out, k);
            put_str(out, v);
        }
        write_cluster(out, &self.base);
        put_count(out, self.clusters.len());
        for c in &self.clusters {
            write_cluster(out, c);
        }
        put_f32s(out, &self.scales);
        let index: Vec<u8> = self
            .vertex_cluster
            .iter()
            .flat_map(|&c| (c as u16).to_le_bytes())
            .collect();
        put_bytes(out, &index);
        let means: Vec<u8> = self
            .mean
            .iter()
            .flat_map(|&m| ((m.clamp(0.0, 1.0) * 65535.0).round() as u16).to_le_bytes())
            .collect();
        put_bytes(out, &means);
        let b = self.basis;
        let quantized: Vec<u8> = (0..self.vertices * b)
            .map(|i| {
                let s = self.scales[self.vertex_cluster[i / b] as usize * b + i % b];
                let q = if s > 0.0 {
                    (self.weights[i] / s * 127.0).round()
                } else {
                    0.0
                };
                q.clamp(-127.0, 127.0) as i8 as u8
            })
            .collect();
        put_bytes(out, &quantized);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::animated::PoseRef;
    use crate::binfile;

    const V: usize = 20;

    fn model() -> ClusteredModel {
        let poses = 8;
        let set = PoseSet {
            poses: (0..poses)
                .map(|i| PoseRef {
                    clip: "c".into(),
                    time: i as f32,
                })
                .collect(),
            features: (0..poses)
                .map(|i| vec![(i as f32 * 0.7).sin(), (i as f32 * 0.3).cos(), 1.0])
                .collect(),
            visibility: (0..poses)
                .map(|i| {
                    (0..V)
                        .map(|v| 0.5 + 0.4 * ((i * v) as f32 * 0.1).sin())
                        .collect()
                })
                .collect(),
        };
        let p = Params::new()
            .with("clusters", 2)
            .with("vertex_clusters", 3)
            .with("basis", 2);
        ClusteredModel::train(&set, &p).unwrap()
    }

    fn body(m: &ClusteredModel) -> Vec<u8> {
        let mut b = Vec::new();
        m.write_body(&mut b);
        b
    }

    /// Reads `body` as a file's body would be read (checksum recomputed: a forged file).
    fn read(body: &[u8]) -> Result<ClusteredModel> {
        let mut b = binfile::begin(b"TESTFILE", 1);
        b.extend_from_slice(body);
        let b = binfile::seal(b);
        let mut r = binfile::open(&b, b"TESTFILE", "test", 1).unwrap();
        let m = ClusteredModel::read_body(&mut r)?;
        r.finish("the model")?;
        Ok(m)
    }

    fn set_u32(b: &mut [u8], at: usize, v: u32) {
        b[at..at + 4].copy_from_slice(&v.to_le_bytes());
    }

    #[test]
    fn forged_clustered_models_are_refused() {
        let good = model();
        assert_eq!(read(&body(&good)).unwrap(), good);
        let msg = |b: &[u8]| read(b).unwrap_err().message;
        let settings: usize = 4 + good
            .settings
            .iter()
            .map(|(k, v)| 8 + k.len() + v.len())
            .sum::<usize>();
        let base_at = 16 + settings;
        let clusters_at = base_at + {
            let mut b = Vec::new();
            write_cluster(&mut b, &good.base);
            b.len()
        };
        // Header dimensions that disagree with the data or the run-time scratch.
        let mut b = body(&good);
        set_u32(&mut b, 0, 4);
        assert!(
            msg(&b).contains("pose cluster 0 of the wrong shape"),
            "{}",
            msg(&b)
        );
        let mut b = body(&good);
        set_u32(&mut b, 4, V as u32 + 1);
        assert!(
            msg(&b).contains(&format!("for {} vertices", V + 1)),
            "{}",
            msg(&b)
        );
        let mut b = body(&good);
        set_u32(&mut b, 8, 17);
        assert!(msg(&b).contains("× 17 signals"), "{}", msg(&b));
        let mut b = body(&good);
        set_u32(&mut b, 12, 5000);
        assert!(msg(&b).contains("5000 vertex clusters"), "{}", msg(&b));
        let mut b = body(&good);
        set_u32(&mut b, 16, u32::MAX);
        assert!(msg(&b).contains("4294967295 settings"), "{}", msg(&b));
        let mut b = body(&good);
        set_u32(&mut b, base_at, 600);
        assert!(
            msg(&b).contains("pose cluster 0 of the wrong shape (600 components"),
            "{}",
            msg(&b)
        );
        let mut b = body(&good);
        set_u32(&mut b, clusters_at, u32::MAX);
        assert!(msg(&b).contains("4294967295 pose clusters"), "{}", msg(&b));
        // The global map alone is a model; a single correction cluster is not written.
        let mut none = good.clone();
        none.clusters.clear();
        assert_eq!(read(&body(&none)).unwrap(), none);
        let mut one = good.clone();
        one.clusters.truncate(1);
        assert!(msg(&body(&one)).contains("1 pose clusters besides the global map"));
        // A bandwidth of zero would divide by zero in the blend.
        let mut m = good.clone();
        m.clusters[1].bandwidth = 0.0;
        assert!(msg(&body(&m)).contains("pose cluster 2: bandwidth"));
        // A vertex in a cluster that does not exist.
        let mut b = body(&good);
        let index_at = b.len() - (4 + V * good.basis) - (4 + 2 * V) - 2 * V;
        b[index_at..index_at + 2].copy_from_slice(&3u16.to_le_bytes());
        assert!(
            msg(&b).contains("vertex 0 in vertex cluster 3 of 3"),
            "{}",
            msg(&b)
        );
        // A negative weight scale.
        let mut m = good.clone();
        m.scales[0] = -1.0;
        assert!(msg(&body(&m)).contains("negative weight scale"));
    }
}
