//! Helpers shared by the test modules.

use aokit::method::{no_progress, AoOutput, Params, PreparedAo, Receivers};
use aokit::registry;
use aokit::scene::Scene;
use glam::Vec3;

/// The reference's visibility and standard error at `points` (position, unit normal).
pub fn reference_at(
    scene: &Scene,
    points: &[(Vec3, Vec3)],
    samples: u32,
    max_distance: f32,
    seed: u64,
) -> Vec<(f64, f64)> {
    let params = Params::new()
        .with("samples", samples)
        .with("max_distance", max_distance)
        .with("seed", seed);
    let m = registry::create("reference", &params).unwrap();
    let mut m = m.prepare(scene).unwrap();
    let positions: Vec<Vec3> = points.iter().map(|p| p.0).collect();
    let normals: Vec<Vec3> = points.iter().map(|p| p.1).collect();
    let out = at_points(&mut *m, &positions, &normals);
    let se = out.std_error.unwrap();
    out.visibility
        .iter()
        .zip(se)
        .map(|(&v, s)| (v as f64, s as f64))
        .collect()
}

/// A prepared method's output at points given by position and normal.
pub fn at_points(m: &mut dyn PreparedAo, positions: &[Vec3], normals: &[Vec3]) -> AoOutput {
    m.evaluate(&Receivers::Points { positions, normals }, &no_progress)
        .unwrap()
}
