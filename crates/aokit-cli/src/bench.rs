//! `aokit bench`: ray-query benchmarks on a ray file shared with a peer (see `bench/`).
//!
//! Ray file: the 8 bytes `AORAYS01`, a little-endian `u64` count, then per ray eight `f32`:
//! origin xyz, direction xyz, t_min, t_max (t_max may be +inf).

use crate::common;
use aokit::methods::discs::{DiscSettings, DiscSolver};
use aokit::raytrace::Bvh;
use aokit::sampling::{cosine_hemisphere, orthonormal_basis, stratified_2d, Rng};
use glam::Vec3;
use rayon::prelude::*;
use std::path::PathBuf;
use std::time::Instant;

const MAGIC: &[u8; 8] = b"AORAYS01";

#[derive(clap::Subcommand, Debug)]
pub enum BenchCommand {
    /// The conformance matrix: every method on every receiver kind it declares, on a corpus of
    /// asset classes, against the reference; an error (exit 2) when a cell fails.
    Conformance(crate::conformance::ConformanceArgs),
    /// Per-frame time of the disc method on a mesh deforming every frame (update + solve).
    Discs {
        input: PathBuf,
        #[arg(long, default_value_t = 30)]
        frames: u32,
        #[arg(long, default_value_t = 4.0)]
        threshold: f32,
        #[arg(long, default_value_t = 2)]
        passes: u32,
        #[arg(long)]
        threads: Option<usize>,
    },
    /// Time of the disc method against element count (bumpy spheres), hierarchy and brute force.
    DiscsScaling {
        #[arg(long, default_value = "1000,3000,10000,30000,100000")]
        sizes: String,
        /// Largest element count to run brute force on.
        #[arg(long, default_value_t = 31000)]
        brute_max: usize,
        #[arg(long)]
        threads: Option<usize>,
    },
    /// Per-frame time of image-space methods on a view: the G-buffer alone, then each row as a
    /// whole frame (`ms`, its own G-buffer included) and as its pass alone on G-buffers rendered
    /// beforehand (`pass_ms`, what a renderer's frame adds); prints JSON lines.
    Screen {
        input: PathBuf,
        /// Rows `method@preset[:name=value;...]`, comma-separated.
        #[arg(
            long,
            default_value = "gtao@low,gtao@medium,gtao@high,screen@hf16,screen@hf32,screen"
        )]
        methods: String,
        #[arg(long, default_value_t = 1280)]
        width: u32,
        #[arg(long, default_value_t = 720)]
        height: u32,
        #[arg(long, default_value_t = 7)]
        repeat: u32,
        /// For a scene file (.json): the time at which to pose its objects.
        #[arg(long, default_value_t = 0.0)]
        time: f32,
        #[command(flatten)]
        camera: crate::render::ViewArgs,
        #[arg(long)]
        threads: Option<usize>,
    },
    /// Write the AO rays of a mesh: `per-vertex` cosine rays from every used vertex.
    Rays {
        input: PathBuf,
        #[arg(short, long)]
        output: PathBuf,
        #[arg(long, default_value_t = 64)]
        per_vertex: u32,
        /// t_max as a fraction of the bounding-box diagonal; unbounded when absent.
        #[arg(long)]
        tmax_fraction: Option<f32>,
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
    /// Time the BVH build of a mesh and of `duplicates` coincident copies of its first
    /// triangle (the degenerate input that used to make the build quadratic); prints JSON.
    Build {
        input: PathBuf,
        #[arg(long, default_value_t = 100_000)]
        duplicates: usize,
        #[arg(long, default_value_t = 5)]
        repeat: u32,
        #[arg(long)]
        threads: Option<usize>,
    },
    /// Build the BVH and answer every ray of a ray file with an any-hit query; prints JSON.
    Trace {
        input: PathBuf,
        rays: PathBuf,
        #[arg(long, default_value_t = 5)]
        repeat: u32,
        #[arg(long)]
        threads: Option<usize>,
        /// Trace each run of consecutive rays with one origin as a bundle (packets of eight),
        /// as the reference does, instead of one ray at a time.
        #[arg(long)]
        bundle: bool,
    },
}

pub fn run(c: BenchCommand) -> anyhow::Result<()> {
    match c {
        BenchCommand::Conformance(a) => crate::conformance::run(a),
        BenchCommand::Build {
            input,
            duplicates,
            repeat,
            threads,
        } => {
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
        BenchCommand::Screen {
            input,
            methods,
            width,
            height,
            repeat,
            time,
            camera,
            threads,
        } => {
            common::setup_threads(threads)?;
            crate::render::check_size(width, height)?;
            let (scene, _) = common::load_at(&input, true, time)?;
            let cam = camera.camera(&scene, width, height, true)?;
            let mesh = scene.world_mesh();
            let times = |f: &mut dyn FnMut()| -> Vec<f64> {
                (0..repeat.max(1))
                    .map(|_| {
                        let t = Instant::now();
                        f();
                        t.elapsed().as_secs_f64() * 1e3
                    })
                    .collect()
            };
            let g = times(&mut || {
                std::hint::black_box(aokit::raster::GBuffer::render(&mesh, &cam, width, height));
            });
            // The G-buffers (up to the four layers a peeling method may ask for) a renderer
            // would hand over, for the passes timed alone.
            let rendered = aokit::raster::GBuffer::render_layers(&mesh, &cam, width, height, 4);
            // How much of the frame sees the scene: the per-pixel passes cost in proportion.
            let covered = (0..rendered[0].len())
                .filter(|&i| rendered[0].covered(i))
                .count();
            println!(
                "{}",
                serde_json::json!({"row": "gbuffer", "width": width, "height": height,
                    "triangles": mesh.triangles.len(), "covered_pixels": covered, "ms": g,
                    "threads": rayon::current_num_threads()})
            );
            let radius = aokit::raster::gbuffer::screen_radius_default(f32::INFINITY, &mesh);
            for item in methods.split(',').map(str::trim).filter(|s| !s.is_empty()) {
                let row = aokit::eval::compare::parse_row(item, radius, 0)?;
                let mut m = aokit::registry::create(&row.method, &row.params)?;
                let t = Instant::now();
                m.prepare(&scene)?;
                let prepare_ms = t.elapsed().as_secs_f64() * 1e3;
                let receivers = aokit::method::Receivers::Pixels {
                    camera: &cam,
                    width,
                    height,
                };
                let mut err = None;
                let mut timed = |receivers: &aokit::method::Receivers| {
                    times(&mut || {
                        if let Err(e) = m.evaluate(receivers, &aokit::method::no_progress) {
                            err = Some(e);
                        }
                    })
                };
                // The whole frame (its own G-buffer included), then the pass alone.
                let ms = timed(&receivers);
                let pass_ms = timed(&aokit::method::Receivers::Rendered(&rendered));
                if let Some(e) = err {
                    return Err(e.into());
                }
                println!(
                    "{}",
                    serde_json::json!({"row": item, "params": m.params(), "ms": ms,
                        "pass_ms": pass_ms, "prepare_ms": prepare_ms,
                        "memory_bytes": m.memory_bytes()})
                );
            }
            Ok(())
        }
        BenchCommand::Discs {
            input,
            frames,
            threshold,
            passes,
            threads,
        } => {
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
        BenchCommand::DiscsScaling {
            sizes,
            brute_max,
            threads,
        } => {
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
        BenchCommand::Rays {
            input,
            output,
            per_vertex,
            tmax_fraction,
            seed,
        } => {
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
        BenchCommand::Trace {
            input,
            rays,
            repeat,
            threads,
            bundle,
        } => {
            common::setup_threads(threads)?;
            let (scene, _) = common::load(&input, true)?;
            let mesh = scene.world_mesh();
            let bytes =
                std::fs::read(&rays).map_err(|e| anyhow::anyhow!("{}: {e}", rays.display()))?;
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
    }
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
