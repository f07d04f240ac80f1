//! `aokit bench build`: the BVH build time of a mesh and of a degenerate input.

use crate::common;
use aokit::raytrace::Bvh;
use std::path::PathBuf;
use std::time::Instant;

#[derive(clap::Args, Debug)]
pub struct BuildArgs {
    pub input: PathBuf,
    #[arg(long, default_value_t = 100_000)]
    pub duplicates: usize,
    #[arg(long, default_value_t = 5)]
    pub repeat: u32,
    #[arg(long)]
    pub threads: Option<usize>,
}

/// Time the BVH build of a mesh and of `duplicates` coincident copies of its first
/// triangle (the degenerate input that used to make the build quadratic); prints JSON.
pub fn run(a: BuildArgs) -> anyhow::Result<()> {
    let BuildArgs {
        input,
        duplicates,
        repeat,
        threads,
    } = a;
    common::setup_threads(threads)?;
    let (scene, _) = common::load(&input, true)?;
    let mesh = scene.world_mesh();
    let copies = vec![mesh.triangles[0]; duplicates];
    for (what, tris) in [("mesh", &mesh.triangles), ("duplicates", &copies)] {
        let ms: Vec<f64> = (0..repeat.max(1))
            .map(|_| {
                let t = Instant::now();
                std::hint::black_box(Bvh::new(&mesh.positions, tris));
                t.elapsed().as_secs_f64() * 1e3
            })
            .collect();
        println!(
            "{}",
            serde_json::json!({"row": what, "input": input.display().to_string(),
                    "triangles": tris.len(), "build_ms": ms,
                    "threads": rayon::current_num_threads()})
        );
    }
    Ok(())
}
