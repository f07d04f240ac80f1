//! The pose models' run time allocates nothing: `evaluate_into` writes the caller's buffer,
//! counted with a global allocator.

use aokit::animated::{model_entry, PoseRef, PoseSet};
use aokit::method::Params;
mod counting;

#[global_allocator]
static GLOBAL: counting::Counting = counting::Counting;

#[test]
fn evaluation_allocates_nothing() {
    // A synthetic training set: 40 poses of 10 features, 500 vertices whose visibility depends
    // smoothly on the features.
    let (poses, features, vertices) = (40, 10, 500);
    let feature = |p: usize, f: usize| ((p * 7 + f * 3) as f32 * 0.37).sin();
    let set = PoseSet {
        poses: (0..poses)
            .map(|p| PoseRef {
                clip: "c".into(),
                time: p as f32,
            })
            .collect(),
        features: (0..poses)
            .map(|p| {
                // The constant feature last, as `pose_features` gives it.
                let mut x: Vec<f32> = (0..features).map(|f| feature(p, f)).collect();
                x.push(1.0);
                x
            })
            .collect(),
        visibility: (0..poses)
            .map(|p| {
                (0..vertices)
                    .map(|v| 0.5 + 0.3 * feature(p, v % features) * ((v as f32) * 0.01).cos())
                    .collect()
            })
            .collect(),
    };
    for (name, params) in [
        ("linear", Params::new()),
        ("clustered", Params::new().with("clusters", 4)),
    ] {
        let model = (model_entry(name).unwrap().train)(&set, &params).unwrap();
        let mut out = vec![0.0f32; vertices];
        let x = set.features[3].clone();
        model.evaluate_into(&x, &mut out);
        let before = counting::allocations();
        for _ in 0..10 {
            model.evaluate_into(&x, &mut out);
        }
        let during = counting::allocations() - before;
        assert_eq!(during, 0, "{name}: {during} allocations in 10 evaluations");
        // And it reproduces a training pose closely.
        let rmse = (out
            .iter()
            .zip(&set.visibility[3])
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f32>()
            / vertices as f32)
            .sqrt();
        assert!(rmse < 0.05, "{name}: {rmse}");
    }
}
