//! `aokit bench discs` and `discs-scaling`: the disc method's time per frame on a deforming
//! mesh, and against element count.

use crate::common;
use aokit::methods::discs::{DiscSettings, DiscSolver};
use glam::Vec3;
use std::path::PathBuf;
use std::time::Instant;

#[derive(clap::Args, Debug)]
pub struct DiscsArgs {
    pub input: PathBuf,
    #[arg(long, default_value_t = 30)]
    pub frames: u32,
    #[arg(long, default_value_t = 4.0)]
    pub threshold: f32,
    #[arg(long, default_value_t = 2)]
    pub passes: u32,
    #[arg(long)]
    pub threads: Option<usize>,
}

/// Per-frame time of the disc method on a mesh deforming every frame (update + solve).
pub fn discs(a: DiscsArgs) -> anyhow::Result<()> {
    let DiscsArgs {
        input,
        frames,
        threshold,
        passes,
        threads,
    } = a;
    common::setup_threads(threads)?;
    let (scene, _) = common::load(&input, true)?;
    let mesh = scene.world_mesh();
    let settings = DiscSettings {
        threshold,
        passes,
        ..DiscSettings::default()
    };
    let t = Instant::now();
    let mut solver = DiscSolver::new(&mesh.positions, &mesh.triangles, settings);
    let build = t.elapsed().as_secs_f64();
    // A procedural deformation: a twist about the vertical axis through the centre,
    // swinging back and forth over the frames (a deforming mesh, not a rigid one).
    let (lo, hi) = mesh.bounds();
    let centre = (lo + hi) * 0.5;
    let height = (hi.y - lo.y).max(f32::MIN_POSITIVE);
    let mut moved = mesh.positions.clone();
    let mut times = Vec::with_capacity(frames as usize);
    for f in 0..frames.max(1) {
        let amplitude = 0.6 * (f as f32 * 0.7).sin();
        for (m, &p) in moved.iter_mut().zip(&mesh.positions) {
            let a = amplitude * (p.y - lo.y) / height;
            let d = p - centre;
            *m = centre
                + Vec3::new(
                    d.x * a.cos() - d.z * a.sin(),
                    d.y,
                    d.x * a.sin() + d.z * a.cos(),
                );
        }
        let t = Instant::now();
        solver.update(&moved);
        solver.solve();
        times.push(t.elapsed().as_secs_f64());
    }
    times.sort_by(f64::total_cmp);
    println!(
        "{}",
        serde_json::json!({
            "input": input.display().to_string(),
            "elements": solver.vertex_count(),
            "threads": rayon::current_num_threads(),
            "threshold": threshold,
            "passes": passes,
            "build_seconds": build,
            "frames": times.len(),
            "frame_ms_median": times[times.len() / 2] * 1e3,
            "frame_ms_best": times[0] * 1e3,
            "frame_ms_worst": times[times.len() - 1] * 1e3,
        })
    );
    Ok(())
}

#[derive(clap::Args, Debug)]
pub struct DiscsScalingArgs {
    #[arg(long, default_value = "1000,3000,10000,30000,100000")]
    pub sizes: String,
    /// Largest element count to run brute force on.
    #[arg(long, default_value_t = 31000)]
    pub brute_max: usize,
    #[arg(long)]
    pub threads: Option<usize>,
}

/// Time of the disc method against element count (bumpy spheres), hierarchy and brute force.
pub fn discs_scaling(a: DiscsScalingArgs) -> anyhow::Result<()> {
    let DiscsScalingArgs {
        sizes,
        brute_max,
        threads,
    } = a;
    common::setup_threads(threads)?;
    let mut rows = Vec::new();
    for n in sizes
        .split(',')
        .map(|s| s.trim().parse::<usize>())
        .collect::<Result<Vec<_>, _>>()?
    {
        let mesh = bumpy_sphere(n);
        let time = |brute: bool| {
            let settings = DiscSettings {
                brute,
                ..DiscSettings::default()
            };
            let mut solver = DiscSolver::new(&mesh.positions, &mesh.triangles, settings);
            let t = Instant::now();
            solver.solve();
            t.elapsed().as_secs_f64()
        };
        let hier = time(false);
        let brute = (mesh.vertex_count() <= brute_max).then(|| time(true));
        rows.push(serde_json::json!({"elements": mesh.vertex_count(), "hierarchy_s": hier, "brute_s": brute}));
        eprintln!(
            "{} elements: hierarchy {:.4} s, brute {:?}",
            mesh.vertex_count(),
            hier,
            brute
        );
    }
    let fit = |key: &str, min: usize| -> Option<f64> {
        let pts: Vec<(f64, f64)> = rows
            .iter()
            .filter(|r| r["elements"].as_u64().unwrap() as usize >= min)
            .filter_map(|r| {
                r[key]
                    .as_f64()
                    .map(|t| ((r["elements"].as_u64().unwrap() as f64).ln(), t.ln()))
            })
            .collect();
        (pts.len() >= 2).then(|| slope(&pts))
    };
    println!(
        "{}",
        serde_json::json!({
            "threads": rayon::current_num_threads(),
            "passes": 2,
            "rows": rows,
            "exponent_hierarchy_from_10k": fit("hierarchy_s", 10_000),
            "exponent_brute": fit("brute_s", 0),
        })
    );
    Ok(())
}

/// A sphere with bumps (so elements shadow each other) of about `n` vertices.
fn bumpy_sphere(n: usize) -> aokit::mesh::Mesh {
    let stacks = ((n as f64 / 2.0).sqrt().round() as u32).max(4);
    let mut m = aokit::mesh::shapes::uv_sphere(Vec3::ZERO, 1.0, stacks, 2 * stacks);
    for p in &mut m.positions {
        let bump = 1.0 + 0.15 * (7.0 * p.x).sin() * (7.0 * p.y).sin() * (7.0 * p.z).sin();
        *p *= bump;
    }
    let (m, _) = aokit::mesh::Mesh::from_parts(m.positions, m.triangles, None, None)
        .expect("a valid sphere");
    m
}

/// Least-squares slope of `y` on `x`.
fn slope(pts: &[(f64, f64)]) -> f64 {
    let n = pts.len() as f64;
    let (mx, my) = (
        pts.iter().map(|p| p.0).sum::<f64>() / n,
        pts.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
    sxy / sxx
}
