//! Error metrics between a method's values and the reference's on the same receivers.

/// Errors of `values` against `reference` (both visibility), over the receivers in `mask`.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ErrorStats {
    /// Root mean square error; 0 is perfect.
    pub rmse: f64,
    /// Mean absolute error; 0 is perfect.
    pub mae: f64,
    /// Largest absolute error; 0 is perfect, 1 is the worst possible.
    pub max_abs: f64,
    /// Mean signed error (value − reference): positive means too bright (too open).
    pub bias: f64,
    /// Receivers compared.
    pub count: usize,
}

/// Compares `values` with `reference` where `mask` is true (all receivers when `None`).
pub fn error_stats(values: &[f32], reference: &[f32], mask: Option<&[bool]>) -> ErrorStats {
    assert_eq!(
        values.len(),
        reference.len(),
        "value and reference counts differ"
    );
    let (mut se, mut ae, mut max, mut bias, mut n) = (0.0f64, 0.0f64, 0.0f64, 0.0f64, 0usize);
    for i in 0..values.len() {
        if mask.is_some_and(|m| !m[i]) {
            continue;
        }
        let d = values[i] as f64 - reference[i] as f64;
        se += d * d;
        ae += d.abs();
        max = max.max(d.abs());
        bias += d;
        n += 1;
    }
    if n == 0 {
        return ErrorStats::default();
    }
    let nf = n as f64;
    ErrorStats {
        rmse: (se / nf).sqrt(),
        mae: ae / nf,
        max_abs: max,
        bias: bias / nf,
        count: n,
    }
}

/// The statistics of several sets of receivers (frames) taken together, as if compared in one.
/// One frame of [`captured_fraction`]'s input, per receiver.
#[derive(Debug, Clone, Copy)]
pub struct SignalFrame<'a> {
    pub values: &'a [f32],
    pub truth: &'a [f32],
    pub baseline: &'a [f32],
    pub mask: &'a [bool],
}

/// How much of an occlusion *signal* a method reproduces: the signal is what separates the
/// `truth` from a `baseline` that lacks the effect (1 everywhere for occlusion itself; each
/// object alone for inter-object occlusion; the rest pose's AO for a deformation). Over the
/// receivers where the signal exceeds `threshold` (and `mask` allows), summed over frames:
/// `1 − ‖values − truth‖ / ‖baseline − truth‖` — 1 reproduces it exactly, 0 is no better than
/// the baseline, negative is worse. `None` where no receiver carries the signal.
pub fn captured_fraction(frames: &[SignalFrame], threshold: f32) -> Option<(f64, usize)> {
    let (mut err, mut sig, mut n) = (0.0f64, 0.0f64, 0usize);
    for &SignalFrame {
        values,
        truth,
        baseline,
        mask,
    } in frames
    {
        assert!(
            values.len() == truth.len()
                && baseline.len() == truth.len()
                && mask.len() == truth.len()
        );
        for i in 0..truth.len() {
            let d = baseline[i] - truth[i];
            if mask[i] && d.abs() > threshold {
                err += ((values[i] - truth[i]) as f64).powi(2);
                sig += (d as f64).powi(2);
                n += 1;
            }
        }
    }
    (n > 0).then(|| (1.0 - (err / sig).sqrt(), n))
}

pub fn pool(parts: &[ErrorStats]) -> ErrorStats {
    let n: usize = parts.iter().map(|s| s.count).sum();
    if n == 0 {
        return ErrorStats::default();
    }
    let nf = n as f64;
    let sum =
        |f: &dyn Fn(&ErrorStats) -> f64| parts.iter().map(|s| f(s) * s.count as f64).sum::<f64>();
    ErrorStats {
        rmse: (sum(&|s| s.rmse * s.rmse) / nf).sqrt(),
        mae: sum(&|s| s.mae) / nf,
        max_abs: parts.iter().map(|s| s.max_abs).fold(0.0, f64::max),
        bias: sum(&|s| s.bias) / nf,
        count: n,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pooling_equals_one_comparison_of_everything() {
        let (a, ra) = ([1.0f32, 0.5, 0.25], [0.5f32, 0.5, 0.0]);
        let (b, rb) = ([0.0f32, 0.9], [0.3f32, 0.1]);
        let all: Vec<f32> = a.iter().chain(&b).copied().collect();
        let rall: Vec<f32> = ra.iter().chain(&rb).copied().collect();
        let whole = error_stats(&all, &rall, None);
        let pooled = pool(&[error_stats(&a, &ra, None), error_stats(&b, &rb, None)]);
        assert_eq!(pooled.count, 5);
        for (x, y) in [
            (pooled.rmse, whole.rmse),
            (pooled.mae, whole.mae),
            (pooled.max_abs, whole.max_abs),
            (pooled.bias, whole.bias),
        ] {
            assert!((x - y).abs() < 1e-7, "{x} vs {y}");
        }
    }

    #[test]
    fn metrics_of_a_known_difference() {
        let s = error_stats(
            &[1.0, 0.5, 0.0, 0.2],
            &[0.5, 0.5, 0.5, 0.9],
            Some(&[true, true, true, false]),
        );
        assert_eq!(s.count, 3);
        assert!((s.rmse - (0.5f64 / 3.0).sqrt()).abs() < 1e-12);
        assert!((s.mae - 1.0 / 3.0).abs() < 1e-12);
        assert_eq!(s.max_abs, 0.5);
        assert!(s.bias.abs() < 1e-12);
    }

    #[test]
    fn captured_fraction_measures_the_signal() {
        let truth = [0.5f32, 0.5, 1.0, 0.8];
        let base = [1.0f32, 1.0, 1.0, 1.0];
        let mask = [true, true, true, false];
        let f = |v: &[f32]| {
            let frame = SignalFrame {
                values: v,
                truth: &truth,
                baseline: &base,
                mask: &mask,
            };
            captured_fraction(&[frame], 0.05)
        };
        // Only the first two receivers carry the signal (the third has none, the fourth is masked).
        assert_eq!(f(&truth), Some((1.0, 2)));
        assert_eq!(f(&base), Some((0.0, 2)));
        let (half, n) = f(&[0.75, 0.75, 0.0, 0.0]).unwrap();
        assert!((half - 0.5).abs() < 1e-12 && n == 2, "{half}");
        let (worse, _) = f(&[0.0, 0.0, 1.0, 1.0]).unwrap();
        assert!(worse.abs() < 1e-12, "error as large as the signal: {worse}");
        let none = SignalFrame {
            values: &base,
            truth: &base,
            baseline: &base,
            mask: &mask,
        };
        assert_eq!(captured_fraction(&[none], 0.05), None);
    }
}
