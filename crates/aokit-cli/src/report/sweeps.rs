//! Measured complexity: each method's time against the problem size its [`Scaling`] names,
//! with the exponent of a least-squares line through (ln size, ln seconds).
//!
//! What is timed, per point (the fastest of the suite's repeats):
//! - vertices and directions: a whole frame from scratch (`prepare` + `evaluate` on a fresh
//!   method), as for a deforming mesh — the cost Table 1's vertex methods pay every frame; the
//!   mesh is the bunny simplified to each size;
//! - occluders and receivers: `evaluate` after a first `prepare` (the per-frame cost of rigid
//!   occluders whose data is precomputed); small spheres over a ground grid, so occluder
//!   vertices (45 each) stay few beside the ground's receivers (the finest ground of the
//!   receiver sweep); the method's representative preset at
//!   its coarsest compared resolution, since resolution changes precomputation, not evaluation;
//! - pixels: `evaluate` (G-buffer included) of the rigid-object scene's view after `prepare`.

use super::measure::{as_published, framing, representative, Ctx};
use aokit::mesh::shapes::{plane_grid, uv_sphere};
use aokit::method::{no_progress, AoMethod, MethodInfo, Params, Receivers, Scaling};
use aokit::registry;
use aokit::scene::{Instance, Scene};
use glam::{Affine3A, Vec3};
use serde_json::{json, Value};
use std::time::Instant;

/// The slope of the least-squares line through (ln x, ln y): the exponent k of y ∝ x^k.
pub fn fitted_exponent(points: &[(f64, f64)]) -> Option<f64> {
    let pts: Vec<(f64, f64)> = points
        .iter()
        .filter(|(x, y)| *x > 0.0 && *y > 0.0)
        .map(|(x, y)| (x.ln(), y.ln()))
        .collect();
    if pts.len() < 2 {
        return None;
    }
    let n = pts.len() as f64;
    let (mx, my) = (
        pts.iter().map(|p| p.0).sum::<f64>() / n,
        pts.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    (sxx > 0.0).then(|| sxy / sxx)
}

fn create(info: &MethodInfo, extra: &Params) -> anyhow::Result<Box<dyn AoMethod>> {
    let mut params = info.preset(representative(info))?;
    params.extend(&as_published(info));
    params.extend(extra);
    Ok(registry::create(info.name, &params)?)
}

/// The fastest of `repeats` runs of `f`, in seconds.
fn fastest(repeats: usize, mut f: impl FnMut() -> anyhow::Result<()>) -> anyhow::Result<f64> {
    let mut best = f64::INFINITY;
    for _ in 0..repeats.max(1) {
        let t = Instant::now();
        f()?;
        best = best.min(t.elapsed().as_secs_f64());
    }
    Ok(best)
}

fn sweep_json(
    info: &MethodInfo,
    variable: &str,
    timed: &str,
    extra: &Params,
    points: &[(f64, f64)],
) -> Value {
    json!({
        "method": info.name,
        "preset": representative(info),
        "extra_params": extra.to_map(),
        "variable": variable,
        "timed": timed,
        "claimed": info.complexity,
        "points": points.iter().map(|(x, y)| json!({"size": x, "seconds": y})).collect::<Vec<_>>(),
        "exponent": fitted_exponent(points),
    })
}

/// A ground grid of `n × n` quads (receivers only) under `k` small spheres (occluders).
fn spheres_over_ground(k: usize, n: u32) -> Scene {
    let mut scene = Scene::from_mesh(plane_grid(Vec3::ZERO, 2.0, n), Default::default());
    scene.instances_mut()[0].occluder = false;
    let side = (k as f32).sqrt().ceil() as usize;
    for j in 0..k {
        let (a, b) = ((j % side) as f32, (j / side) as f32);
        let offset = Vec3::new(
            -1.5 + 3.0 * (a + 0.5) / side as f32,
            0.3,
            -1.5 + 3.0 * (b + 0.5) / side as f32,
        );
        scene.instances_mut().push(Instance {
            name: format!("sphere{j}"),
            mesh: uv_sphere(Vec3::ZERO, 0.25, 4, 8).into(),
            transform: Affine3A::from_translation(offset),
            occluder: true,
            receiver: true,
            precomputed: Vec::new(),
        });
    }
    scene
}

/// The extra parameters an object-space sweep uses: the coarsest compared resolution.
fn coarsest(info: &MethodInfo) -> Params {
    let coarse = info
        .presets
        .iter()
        .filter(|p| p.compare)
        .filter_map(|p| {
            Params::parse_list(p.params)
                .ok()?
                .given("resolution")
                .and_then(|r| r.parse::<u32>().ok())
        })
        .min();
    match coarse {
        Some(r) => Params::new().with("resolution", r),
        None => Params::new(),
    }
}

pub fn sweeps(ctx: &Ctx) -> anyhow::Result<Vec<Value>> {
    let s = ctx.suite;
    let bunny = aokit::mesh::io::load(&ctx.assets.join("stanford-bunny.obj"))?;
    let full = bunny.world_mesh();
    let mut out = Vec::new();
    let scene_file =
        aokit::mesh::io::scene_file::load_scene_file(&ctx.assets.join("scenes/contact.json"))?;
    let view_scene = scene_file.at(scene_file.duration * 0.5);
    for info in registry::methods() {
        ctx.stage(&format!("complexity: {}", info.name));
        match info.scaling {
            Scaling::Vertices => {
                let mut points = Vec::new();
                for &n in s.vertex_sweep {
                    let mesh = full.simplified(n)?;
                    let nv = mesh.vertex_count() as f64;
                    let scene = Scene::from_mesh(mesh, Default::default());
                    let t = fastest(s.sweep_repeats, || {
                        let m = create(info, &Params::new())?;
                        let mut m = m.prepare(&scene)?;
                        m.evaluate(&Receivers::Vertices, &no_progress)?;
                        Ok(())
                    })?;
                    points.push((nv, t));
                }
                out.push(sweep_json(
                    info,
                    "vertices",
                    "prepare + evaluate",
                    &Params::new(),
                    &points,
                ));
            }
            Scaling::Directions { param, counts } => {
                let scene = Scene::from_mesh(
                    full.simplified(s.direction_sweep_vertices)?,
                    Default::default(),
                );
                let mut points = Vec::new();
                for &(value, directions) in counts {
                    let t = fastest(s.sweep_repeats, || {
                        let m = create(info, &Params::new().with(param, value))?;
                        let mut m = m.prepare(&scene)?;
                        m.evaluate(&Receivers::Vertices, &no_progress)?;
                        Ok(())
                    })?;
                    points.push((directions as f64, t));
                }
                out.push(sweep_json(
                    info,
                    "directions",
                    "prepare + evaluate",
                    &Params::new(),
                    &points,
                ));
            }
            Scaling::ObjectsAndReceivers => {
                let extra = coarsest(info);
                let per_frame = |scene: &Scene| -> anyhow::Result<f64> {
                    let m = create(info, &extra)?;
                    let mut m = m.prepare(scene)?;
                    fastest(s.sweep_repeats, || {
                        m.evaluate(&Receivers::Vertices, &no_progress)?;
                        Ok(())
                    })
                };
                // The finest ground, so the spheres' own 45 vertices each stay few beside it.
                let ground = *s.receiver_sweep.last().expect("a receiver sweep");
                let mut points = Vec::new();
                for &k in s.occluder_sweep {
                    points.push((k as f64, per_frame(&spheres_over_ground(k, ground))?));
                }
                out.push(sweep_json(info, "occluders", "evaluate", &extra, &points));
                let k = s.occluder_sweep[s.occluder_sweep.len() / 2];
                let mut points = Vec::new();
                for &n in s.receiver_sweep {
                    let scene = spheres_over_ground(k, n);
                    points.push((scene.vertex_count() as f64, per_frame(&scene)?));
                }
                out.push(sweep_json(info, "receivers", "evaluate", &extra, &points));
            }
            Scaling::Pixels => {
                let m = create(info, &Params::new())?;
                let mut m = m.prepare(&view_scene)?;
                let mut points = Vec::new();
                for &(w, h) in s.pixel_sweep {
                    let camera = framing(&view_scene, w, h);
                    let receivers = Receivers::Pixels {
                        camera: &camera,
                        width: w,
                        height: h,
                    };
                    let t = fastest(s.sweep_repeats, || {
                        m.evaluate(&receivers, &no_progress)?;
                        Ok(())
                    })?;
                    points.push((w as f64 * h as f64, t));
                }
                out.push(sweep_json(
                    info,
                    "pixels",
                    "evaluate",
                    &Params::new(),
                    &points,
                ));
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exponent_of_a_power_law() {
        let pts: Vec<(f64, f64)> = [1.0, 2.0, 4.0, 8.0]
            .iter()
            .map(|&x: &f64| (x, 3.0 * x.powf(1.5)))
            .collect();
        assert!((fitted_exponent(&pts).unwrap() - 1.5).abs() < 1e-9);
        assert_eq!(fitted_exponent(&pts[..1]), None);
        assert_eq!(fitted_exponent(&[(2.0, 1.0), (2.0, 3.0)]), None);
    }

    #[test]
    fn spheres_stand_apart_over_the_ground() {
        let s = spheres_over_ground(4, 8);
        assert_eq!(s.instances().len(), 5);
        assert!(!s.instances()[0].occluder);
        let centres: Vec<Vec3> = s.instances()[1..]
            .iter()
            .map(|i| i.transform.transform_point3(Vec3::ZERO))
            .collect();
        for (a, ca) in centres.iter().enumerate() {
            for cb in &centres[a + 1..] {
                assert!(
                    ca.distance(*cb) > 0.5,
                    "spheres of radius 0.25 do not touch"
                );
            }
        }
    }
}
