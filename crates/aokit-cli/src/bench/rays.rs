//! `aokit bench rays` and `trace`: the ray file shared with a peer, and aokit's any-hit
//! queries on it.
//!
//! Ray file: the 8 bytes `AORAYS01`, a little-endian `u64` count, then per ray eight `f32`:
//! origin xyz, direction xyz, t_min, t_max (t_max may be +inf).

use crate::common;
use aokit::raytrace::Bvh;
use aokit::sampling::{cosine_hemisphere, orthonormal_basis, stratified_2d, Rng};
use glam::Vec3;
use rayon::prelude::*;
use std::path::PathBuf;
use std::time::Instant;

const MAGIC: &[u8; 8] = b"AORAYS01";

#[derive(clap::Args, Debug)]
pub struct RaysArgs {
    pub input: PathBuf,
    #[arg(short, long)]
    pub output: PathBuf,
    #[arg(long, default_value_t = 64)]
    pub per_vertex: u32,
    /// t_max as a fraction of the bounding-box diagonal; unbounded when absent.
    #[arg(long)]
    pub tmax_fraction: Option<f32>,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

/// Write the AO rays of a mesh: `per-vertex` cosine rays from every used vertex.
pub fn rays(a: RaysArgs) -> anyhow::Result<()> {
    let RaysArgs {
        input,
        output,
        per_vertex,
        tmax_fraction,
        seed,
    } = a;
    let (scene, _) = common::load(&input, true)?;
    let mesh = scene.world_mesh();
    let bvh = Bvh::new(&mesh.positions, &mesh.triangles);
    let (lo, hi) = mesh.bounds();
    let tmax = tmax_fraction.map_or(f32::INFINITY, |f| f * (hi - lo).length());
    let mut rays: Vec<f32> = Vec::new();
    let mut pts = Vec::new();
    for (i, (&p, &n)) in mesh.positions.iter().zip(&mesh.normals).enumerate() {
        if n == Vec3::ZERO {
            continue;
        }
        let o = bvh.offset_origin(p, n);
        stratified_2d(&mut Rng::new(seed, i as u64), per_vertex as usize, &mut pts);
        let (t, b) = orthonormal_basis(n);
        for &u in &pts {
            let l = cosine_hemisphere(u);
            let d = t * l.x + b * l.y + n * l.z;
            rays.extend_from_slice(&[o.x, o.y, o.z, d.x, d.y, d.z, 0.0, tmax]);
        }
    }
    let count = rays.len() / 8;
    aokit::mesh::io::write_atomic(&output, |w| {
        w.write_all(MAGIC)?;
        w.write_all(&(count as u64).to_le_bytes())?;
        for v in &rays {
            w.write_all(&v.to_le_bytes())?;
        }
        Ok(())
    })?;
    println!(
        "{}",
        serde_json::json!({"rays": count, "output": output.display().to_string(), "t_max": if tmax.is_finite() { serde_json::json!(tmax) } else { serde_json::json!("inf") }})
    );
    Ok(())
}

#[derive(clap::Args, Debug)]
pub struct TraceArgs {
    pub input: PathBuf,
    pub rays: PathBuf,
    #[arg(long, default_value_t = 5)]
    pub repeat: u32,
    #[arg(long)]
    pub threads: Option<usize>,
    /// Trace each run of consecutive rays with one origin as a bundle (packets of eight; of
    /// sixteen on AVX-512 for runs of more than eight), as the reference does, instead of one
    /// ray at a time.
    #[arg(long)]
    pub bundle: bool,
}

/// Build the BVH and answer every ray of a ray file with an any-hit query; prints JSON.
pub fn trace(a: TraceArgs) -> anyhow::Result<()> {
    let TraceArgs {
        input,
        rays,
        repeat,
        threads,
        bundle,
    } = a;
    common::setup_threads(threads)?;
    let (scene, _) = common::load(&input, true)?;
    let mesh = scene.world_mesh();
    let bytes = std::fs::read(&rays).map_err(|e| anyhow::anyhow!("{}: {e}", rays.display()))?;
    if bytes.len() >= 8 && bytes.starts_with(b"AORAYS") && &bytes[..8] != MAGIC {
        anyhow::bail!(
            "{}: ray file version {} (this aokit reads {})",
            rays.display(),
            String::from_utf8_lossy(&bytes[6..8]),
            String::from_utf8_lossy(&MAGIC[6..8])
        );
    }
    if bytes.len() < 16 || &bytes[..8] != MAGIC {
        anyhow::bail!(
            "{}: not an aokit ray file (expected AORAYS01)",
            rays.display()
        );
    }
    let count = u64::from_le_bytes(bytes[8..16].try_into().unwrap()) as usize;
    if bytes.len() != 16 + count * 32 {
        anyhow::bail!(
            "{}: truncated ray file ({} rays announced)",
            rays.display(),
            count
        );
    }
    let data: Vec<f32> = bytes[16..]
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
        .collect();
    let mut builds = Vec::new();
    let mut bvh = None;
    for _ in 0..5 {
        let t = Instant::now();
        bvh = Some(Bvh::new(&mesh.positions, &mesh.triangles));
        builds.push(t.elapsed().as_secs_f64());
    }
    let bvh = bvh.unwrap();
    builds.sort_by(f64::total_cmp);
    // Bundles: runs of consecutive rays with the same origin and range.
    let mut bundles: Vec<(usize, usize)> = Vec::new();
    let mut start = 0;
    for k in 1..=count {
        let same = k < count
            && data[8 * k..8 * k + 3] == data[8 * start..8 * start + 3]
            && data[8 * k + 6..8 * k + 8] == data[8 * start + 6..8 * start + 8];
        if !same {
            bundles.push((start, k));
            start = k;
        }
    }
    let dirs: Vec<Vec3> = data
        .chunks_exact(8)
        .map(|r| Vec3::new(r[3], r[4], r[5]))
        .collect();
    let mut times = Vec::new();
    let mut hits = 0usize;
    for _ in 0..repeat.max(1) {
        let t = Instant::now();
        hits = if bundle {
            bundles
                .par_iter()
                .with_min_len(64)
                .map_init(Vec::new, |flags: &mut Vec<bool>, &(a, b)| {
                    let r = &data[8 * a..8 * a + 8];
                    flags.clear();
                    flags.resize(b - a, false);
                    bvh.occluded_bundle(
                        Vec3::new(r[0], r[1], r[2]),
                        &dirs[a..b],
                        r[6],
                        r[7],
                        flags,
                    );
                    flags.iter().filter(|&&f| f).count()
                })
                .sum()
        } else {
            data.par_chunks(8 * 4096)
                .map(|chunk| {
                    chunk
                        .chunks_exact(8)
                        .filter(|r| {
                            bvh.occluded(
                                Vec3::new(r[0], r[1], r[2]),
                                Vec3::new(r[3], r[4], r[5]),
                                r[6],
                                r[7],
                            )
                        })
                        .count()
                })
                .sum()
        };
        times.push(t.elapsed().as_secs_f64());
    }
    let rates: Vec<f64> = times.iter().map(|t| count as f64 / t).collect();
    times.sort_by(f64::total_cmp);
    println!(
        "{}",
        serde_json::json!({
            "rays": count,
            "rays_per_s": rates,
            "bundles": if bundle { bundles.len() } else { 0 },
            "occluded": hits,
            "threads": rayon::current_num_threads(),
            "build_seconds_median": builds[builds.len() / 2],
            "trace_seconds_best": times[0],
            "trace_seconds_median": times[times.len() / 2],
            "rays_per_s_best": count as f64 / times[0],
            "rays_per_s_median": count as f64 / times[times.len() / 2],
        })
    );
    Ok(())
}
