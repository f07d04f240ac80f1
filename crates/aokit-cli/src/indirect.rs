//! `aokit indirect`: per-vertex radiance with bounces of diffuse indirect light from the disc
//! hierarchy (Bunnell, report §3.1.4), lit by one directional light with ray-traced shadows.

use crate::common;
use aokit::methods::discs::{DiscSettings, DiscSolver};
use aokit::raytrace::Bvh;
use glam::Vec3;
use std::path::PathBuf;
use std::time::Instant;

#[derive(clap::Args, Debug)]
pub struct IndirectArgs {
    /// Input mesh (.obj, .ply, .gltf, .glb).
    pub input: PathBuf,
    /// Output PLY: float r g b radiance and clamped uchar colours, linear.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Diffuse albedo, linear RGB in [0, 1].
    #[arg(long, value_parser = common::parse_vec3, default_value = "0.8,0.8,0.8", allow_hyphen_values = true)]
    pub albedo: Vec3,
    /// Direction towards the light (normalized here).
    #[arg(long, value_parser = common::parse_vec3, default_value = "0.3,1,0.2", allow_hyphen_values = true)]
    pub light: Vec3,
    /// Bounces of indirect light (0 = direct light only).
    #[arg(long, default_value_t = 2)]
    pub bounces: u32,
    /// The disc hierarchy's opening threshold (see `aokit methods`).
    #[arg(long, default_value_t = 4.0, allow_negative_numbers = true)]
    pub threshold: f32,
    #[arg(long)]
    pub json: bool,
    #[arg(long)]
    pub threads: Option<usize>,
    #[arg(long, short)]
    pub quiet: bool,
}

pub fn run(a: IndirectArgs) -> anyhow::Result<()> {
    common::setup_threads(a.threads)?;
    match a.output.extension().and_then(|e| e.to_str()) {
        Some(e) if e.eq_ignore_ascii_case("ply") => {}
        _ => anyhow::bail!(
            "{}: unknown output extension (expected .ply)",
            a.output.display()
        ),
    }
    if !(a.albedo.min_element() >= 0.0 && a.albedo.max_element() <= 1.0) {
        anyhow::bail!("--albedo components must be in [0, 1]");
    }
    let light = a
        .light
        .try_normalize()
        .ok_or_else(|| anyhow::anyhow!("--light must not be zero"))?;
    if a.bounces > 16 {
        anyhow::bail!("--bounces must be at most 16");
    }
    // Through the disc method's own parameter checks, so that --threshold is refused where
    // `discs:threshold=` would be (NaN, negative).
    let settings =
        DiscSettings::from_params(&aokit::method::Params::new().with("threshold", a.threshold))
            .map_err(|e| anyhow::anyhow!("--threshold: {}", e.message))?;
    let (scene, _) = common::load(&a.input, a.quiet)?;
    let mesh = scene.world_mesh();
    let t = Instant::now();
    let bvh = Bvh::new(&mesh.positions, &mesh.triangles);
    // Direct light: albedo · max(0, n·l), zero where the light is blocked.
    let direct: Vec<Vec3> = mesh
        .positions
        .iter()
        .zip(&mesh.normals)
        .map(|(&p, &n)| {
            let c = n.dot(light);
            if n == Vec3::ZERO
                || c <= 0.0
                || bvh.occluded(bvh.offset_origin(p, n), light, 0.0, f32::INFINITY)
            {
                Vec3::ZERO
            } else {
                a.albedo * c
            }
        })
        .collect();
    let direct_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let solver = DiscSolver::new(&mesh.positions, &mesh.triangles, settings);
    let albedo = vec![a.albedo; mesh.vertex_count()];
    let radiance = solver.indirect(&albedo, &direct, a.bounces);
    let indirect_s = t.elapsed().as_secs_f64();
    aokit::mesh::io::write_ply_rgb(&a.output, &mesh, &radiance)?;
    let used = mesh.used_vertices();
    let mean = |v: &[Vec3]| {
        v.iter()
            .zip(&used)
            .filter(|(_, &u)| u)
            .map(|(c, _)| c.x as f64)
            .sum::<f64>()
            / used.iter().filter(|&&u| u).count().max(1) as f64
    };
    if a.json {
        println!(
            "{}",
            serde_json::json!({
                "vertices": mesh.vertex_count(),
                "bounces": a.bounces,
                "direct_seconds": direct_s,
                "indirect_seconds": indirect_s,
                "mean_direct_r": mean(&direct),
                "mean_total_r": mean(&radiance),
            })
        );
    }
    if !a.quiet {
        eprintln!(
            "{}: {} vertices, {} bounce(s) in {:.3} s; mean red radiance {:.4} direct, {:.4} with indirect; wrote {}",
            a.input.display(),
            mesh.vertex_count(),
            a.bounces,
            indirect_s,
            mean(&direct),
            mean(&radiance),
            a.output.display()
        );
    }
    Ok(())
}
