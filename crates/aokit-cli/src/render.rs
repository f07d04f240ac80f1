//! `aokit render`: per-pixel reference AO of a camera view, as a 16-bit greyscale PNG.

use crate::common::{self, AoOptions};
use aokit::method::{Params, Receivers};
use aokit::raster::Camera;
use aokit::registry;
use aokit::scene::Scene;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(clap::Args, Debug)]
pub struct RenderArgs {
    /// Input mesh (.obj, .ply, .gltf, .glb).
    pub input: PathBuf,
    /// Output PNG.
    #[arg(short, long)]
    pub output: PathBuf,
    #[arg(long, default_value_t = 640)]
    pub width: u32,
    #[arg(long, default_value_t = 480)]
    pub height: u32,
    #[command(flatten)]
    pub view: ViewArgs,
    #[command(flatten)]
    pub ao: AoOptions,
}

/// A camera from the command line; without `--eye`/`--target`, the scene is framed.
#[derive(clap::Args, Debug, Clone)]
pub struct ViewArgs {
    #[arg(long, value_parser = common::parse_vec3)]
    pub eye: Option<glam::Vec3>,
    #[arg(long, value_parser = common::parse_vec3)]
    pub target: Option<glam::Vec3>,
    #[arg(long, value_parser = common::parse_vec3, default_value = "0,1,0")]
    pub up: glam::Vec3,
    /// Vertical field of view in degrees.
    #[arg(long, default_value_t = 40.0)]
    pub fov: f32,
}

impl ViewArgs {
    pub fn camera(&self, scene: &Scene, width: u32, height: u32) -> anyhow::Result<Camera> {
        let (lo, hi) = scene.world_mesh().bounds();
        let framed = Camera::framing(lo, hi, width as f32 / height as f32, self.fov);
        let cam = Camera {
            eye: self.eye.unwrap_or(framed.eye),
            target: self.target.unwrap_or(framed.target),
            up: if self.eye.is_some() || self.target.is_some() {
                self.up
            } else {
                framed.up
            },
            fov_y_deg: self.fov,
        };
        cam.validate().map_err(|e| anyhow::anyhow!("camera: {e}"))?;
        Ok(cam)
    }
}

pub fn run(a: RenderArgs) -> anyhow::Result<()> {
    a.ao.setup_threads()?;
    check_png(&a.output)?;
    check_size(a.width, a.height)?;
    let params = a.ao.params_for("reference", &Params::new())?;
    let (scene, _) = common::load(&a.input, a.ao.quiet)?;
    let camera = a.view.camera(&scene, a.width, a.height)?;
    let (rays, secs) = render_scene(
        &scene, &camera, a.width, a.height, &params, &a.output, &a.ao,
    )?;
    if !a.ao.quiet {
        eprintln!(
            "{}: {}x{} pixels, {} rays in {:.2} s ({}); wrote {}",
            a.input.display(),
            a.width,
            a.height,
            rays,
            secs,
            common::mrays(rays as f64 / secs.max(1e-9)),
            a.output.display()
        );
    }
    Ok(())
}

pub fn check_png(path: &Path) -> anyhow::Result<()> {
    match path.extension().and_then(|e| e.to_str()) {
        Some(e) if e.eq_ignore_ascii_case("png") => Ok(()),
        _ => anyhow::bail!(
            "{}: unknown output extension (expected .png)",
            path.display()
        ),
    }
}

fn check_size(w: u32, h: u32) -> anyhow::Result<()> {
    if w == 0 || h == 0 || w > 16384 || h > 16384 {
        anyhow::bail!("image size {w}x{h} is not within 1..=16384 per side");
    }
    Ok(())
}

/// Renders and writes the PNG; returns (rays, seconds of ray work).
pub fn render_scene(
    scene: &Scene,
    camera: &Camera,
    width: u32,
    height: u32,
    params: &Params,
    output: &Path,
    ao: &AoOptions,
) -> anyhow::Result<(u64, f64)> {
    let quiet = ao.quiet;
    let mut method = registry::create("reference", params)?;
    method.prepare(scene)?;
    let pb = common::progress_bar(width as u64 * height as u64, "rendering", quiet);
    let t = Instant::now();
    let out = method.evaluate(
        &Receivers::Pixels {
            camera,
            width,
            height,
        },
        &|n| pb.inc(n),
    )?;
    let secs = t.elapsed().as_secs_f64();
    pb.finish_and_clear();
    let q = ao.quantity();
    let values: Vec<f32> = out
        .visibility
        .iter()
        .map(|&v| q.from_visibility(v))
        .collect();
    aokit::mesh::io::write_png_gray16(output, width, height, &values)?;
    Ok((out.rays, secs))
}
