//! Kontkanen & Aila's linear pose → AO model.
//!
//! This work is based on: J. Kontkanen & T. Aila, "Ambient Occlusion for Animated
//! Characters", Eurographics Symposium on Rendering 2006 (the report's §5.1).
//!
//! Training: with J the training poses' features (one row per pose, the constant 1 last, eq.
//! 17) and A their reference visibility (one row per pose, one column per vertex), eq. 19's
//! `T = J⁺A`. J is rank-deficient whenever features outnumber poses or joints move together,
//! so J⁺ is the ridge-regularized pseudo-inverse from nalgebra's SVD,
//! `V diag(σ / (σ² + (ρ σ_max)²)) Uᵀ` with ρ = `ridge` (ERRATA §5). Run time: per vertex
//! `a_v = jᵀ t_v` clamped to [0, 1], computed as a sum of feature-scaled rows of T into the
//! caller's buffer (no allocation).
//!
//! Deviation: the model predicts visibility (aokit's convention) rather than occlusion; the two
//! differ by the constant column, so the fit is the same.

use super::{PoseModel, PoseSet};
use crate::binfile::{put_count, put_f32s, ByteReader};
use crate::error::{Error, Result};
use crate::method::{ParamSpec, Params};
use nalgebra::DMatrix;
use std::collections::BTreeMap;

crate::settings! {
    /// Settings of the linear pose model.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct LinearSettings for "linear" {
        ridge: f32 = "1e-3", "ridge term relative to the largest singular value of J",
            valid "in [0, 1)" if |v| (0.0..1.0).contains(v);
    }
}

pub const PARAMS: &[ParamSpec] = LinearSettings::PARAMS;

/// `T`, stored feature-major: row f holds every vertex's coefficient of feature f.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearModel {
    pub features: usize,
    pub vertices: usize,
    pub ridge: f32,
    pub t: Vec<f32>,
}

/// The ridge pseudo-inverse of `j` (rows × cols) as a cols × rows matrix.
pub fn ridge_pinv(j: &DMatrix<f64>, ridge: f64) -> DMatrix<f64> {
    let svd = j.clone().svd(true, true);
    let (u, vt) = (svd.u.expect("computed"), svd.v_t.expect("computed"));
    let smax = svd.singular_values.max();
    let lambda2 = (ridge * smax).powi(2);
    let inv: Vec<f64> = svd
        .singular_values
        .iter()
        .map(|&s| if s > 0.0 { s / (s * s + lambda2) } else { 0.0 })
        .collect();
    let mut vs = vt.transpose();
    for (c, &w) in inv.iter().enumerate() {
        vs.column_mut(c).scale_mut(w);
    }
    vs * u.transpose()
}

impl LinearModel {
    pub fn train(set: &PoseSet, p: &Params) -> Result<LinearModel> {
        let ridge = LinearSettings::from_params(p)?.ridge;
        let (poses, features, vertices) = shape(set)?;
        let j = DMatrix::from_fn(poses, features, |r, c| set.features[r][c] as f64);
        let a = DMatrix::from_fn(poses, vertices, |r, c| set.visibility[r][c] as f64);
        let t = ridge_pinv(&j, ridge as f64) * a;
        Ok(LinearModel {
            features,
            vertices,
            ridge,
            t: (0..features)
                .flat_map(|f| (0..vertices).map(move |v| (f, v)))
                .map(|(f, v)| t[(f, v)] as f32)
                .collect(),
        })
    }

    /// Reads a model written by `write_body`. Every stated dimension is checked against the
    /// bytes (the lists' lengths) and the others: a forged file must be refused here, not
    /// index out of bounds at run time.
    pub fn read_body(r: &mut ByteReader) -> Result<LinearModel> {
        let features = r.count()?;
        let vertices = r.count()?;
        let ridge = r.f32s()?;
        let t = r.f32s()?;
        // Features include the constant 1, so there is always at least one.
        if features == 0 || vertices == 0 {
            return Err(Error::format(format!(
                "linear model of {features} features and {vertices} vertices"
            )));
        }
        let ridge = match ridge.as_slice() {
            [x] if (0.0..1.0).contains(x) => *x,
            _ => {
                return Err(Error::format(
                    "linear model: ridge is not one value in [0, 1)",
                ))
            }
        };
        if features.checked_mul(vertices) != Some(t.len()) {
            return Err(Error::format(format!(
                "linear model of the wrong shape: {} coefficients for {features} features × {vertices} vertices",
                t.len()
            )));
        }
        Ok(LinearModel {
            features,
            vertices,
            ridge,
            t,
        })
    }
}

/// (poses, features, vertices) of a training set, checked to be consistent.
pub fn shape(set: &PoseSet) -> Result<(usize, usize, usize)> {
    let poses = set.features.len();
    if poses == 0 || set.visibility.len() != poses {
        return Err(Error::parameter("training needs at least one pose"));
    }
    let (f, v) = (set.features[0].len(), set.visibility[0].len());
    if set.features.iter().any(|x| x.len() != f) || set.visibility.iter().any(|x| x.len() != v) {
        return Err(Error::parameter("training poses differ in shape"));
    }
    Ok((poses, f, v))
}

impl PoseModel for LinearModel {
    fn name(&self) -> &'static str {
        "linear"
    }

    fn vertices(&self) -> usize {
        self.vertices
    }

    fn features(&self) -> usize {
        self.features
    }

    fn evaluate_into(&self, features: &[f32], out: &mut [f32]) {
        // Loading checks the model against the character; a shorter buffer still only gets
        // its own vertices rather than a panic.
        let n = self.vertices.min(out.len());
        out[..n].fill(0.0);
        for (row, &jf) in self.t.chunks_exact(self.vertices.max(1)).zip(features) {
            if jf == 0.0 {
                continue;
            }
            for (o, &t) in out[..n].iter_mut().zip(row) {
                *o += jf * t;
            }
        }
        for o in &mut out[..n] {
            *o = o.clamp(0.0, 1.0);
        }
    }

    fn bytes(&self) -> usize {
        self.t.len() * 4
    }

    fn params(&self) -> BTreeMap<String, String> {
        BTreeMap::from([
            ("ridge".into(), self.ridge.to_string()),
            ("features".into(), self.features.to_string()),
        ])
    }

    fn write_body(&self, out: &mut Vec<u8>) {
        put_count(out, self.features);
        put_count(out, self.vertices);
        put_f32s(out, &[self.ridge]);
        put_f32s(out, &self.t);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ridge_pseudo_inverse_solves_full_rank_systems_and_damps_null_spaces() {
        let j = DMatrix::from_row_slice(3, 2, &[1.0, 0.0, 0.0, 2.0, 1.0, 1.0]);
        let p = ridge_pinv(&j, 0.0);
        let id = &p * &j;
        assert!((id - DMatrix::<f64>::identity(2, 2)).abs().max() < 1e-12);
        // Two identical columns: the minimum-norm solution splits the weight evenly.
        let j = DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 2.0, 2.0]);
        let x = ridge_pinv(&j, 0.0) * DMatrix::from_row_slice(2, 1, &[1.0, 2.0]);
        assert!((x[(0, 0)] - 0.5).abs() < 1e-12 && (x[(1, 0)] - 0.5).abs() < 1e-12);
    }
}
