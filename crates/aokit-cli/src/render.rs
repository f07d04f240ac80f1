//! `aokit render`: per-pixel reference AO of a camera view, as a 16-bit greyscale PNG.

use crate::common::{self, AoOptions};
use aokit::method::{AoOutput, Params, ReceiverKind, Receivers};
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
    /// Method to run (see `aokit methods`); per-vertex methods are interpolated across faces.
    #[arg(long, default_value = "reference")]
    pub method: String,
    /// Extra method parameters, `name=value,...`.
    #[arg(long, default_value = "")]
    pub params: String,
    #[command(flatten)]
    pub view: ViewArgs,
    #[command(flatten)]
    pub ao: AoOptions,
}

/// A camera from the command line; without `--eye`/`--target`, the scene is framed.
#[derive(clap::Args, Debug, Clone)]
pub struct ViewArgs {
    #[arg(long, value_parser = common::parse_vec3, allow_hyphen_values = true)]
    pub eye: Option<glam::Vec3>,
    #[arg(long, value_parser = common::parse_vec3, allow_hyphen_values = true)]
    pub target: Option<glam::Vec3>,
    /// The scene's up: an axis (x, y, z, optionally signed: -z) or a vector x,y,z. Default: the
    /// file's (glTF +y; a scene file's "up"), else +y.
    #[arg(long, value_parser = common::parse_up, allow_hyphen_values = true)]
    pub up: Option<glam::Vec3>,
    /// Vertical field of view in degrees.
    #[arg(long, default_value_t = 40.0, allow_negative_numbers = true)]
    pub fov: f32,
}

impl ViewArgs {
    /// The camera: framed about the scene with its up axis unless `--eye`/`--target` say
    /// otherwise; `quiet` silences the note on meshes framed upright along another axis.
    pub fn camera(
        &self,
        scene: &Scene,
        width: u32,
        height: u32,
        quiet: bool,
    ) -> anyhow::Result<Camera> {
        let mesh = scene.world_mesh();
        let (lo, hi) = mesh.bounds();
        let up = match (self.up, scene.up) {
            (Some(u), _) | (None, Some(u)) => u,
            (None, None) => {
                // OBJ and PLY carry no up axis: the one a flat base shows where `info` is
                // confident of it (a scan standing on +z), said so; else +y.
                match crate::info::guess_up(&mesh) {
                    Some(axis) if axis != "+y" => {
                        if !quiet {
                            eprintln!(
                                "note: the mesh carries no up axis; framed with {axis} up, the side its flat base faces away from (`aokit info`); --up overrides"
                            );
                        }
                        common::parse_up(&axis).map_err(|e| anyhow::anyhow!("{e}"))?
                    }
                    _ => glam::Vec3::Y,
                }
            }
        };
        if up.length_squared() == 0.0 {
            anyhow::bail!("--up must not be the zero vector");
        }
        let framed = Camera::framing_up(lo, hi, width as f32 / height as f32, self.fov, up);
        let cam = Camera {
            eye: self.eye.unwrap_or(framed.eye),
            target: self.target.unwrap_or(framed.target),
            up: up.normalize(),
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
    if a.ao.environment.is_some() {
        anyhow::bail!("--environment writes vertex colours with `aokit bake`; render draws AO");
    }
    let params =
        a.ao.params_for(&a.method, &Params::parse_list(&a.params)?)?;
    registry::create(&a.method, &params)?;
    let (mut scene, _) = common::load_at(&a.input, a.ao.quiet, a.ao.time)?;
    common::mark_parts(&mut scene, &a.ao.marks()).map_err(|e| e.with_path(&a.input))?;
    common::check_memory(&a.input, scene.triangle_count(), a.ao.memory_budget())?;
    aokit::occluder::check_inter_object(&scene, registry::info(&a.method)?)
        .map_err(|e| e.with_path(&a.input))?;
    let camera = a.view.camera(&scene, a.width, a.height, a.ao.quiet)?;
    let (rays, secs) = render_scene(
        &scene, &camera, a.width, a.height, &a.method, &params, &a.output, &a.ao,
    )?;
    if !a.ao.quiet {
        eprintln!(
            "{}: {}x{} pixels, {}; wrote {}",
            a.input.display(),
            a.width,
            a.height,
            common::work(rays, secs, 2),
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

pub fn check_size(w: u32, h: u32) -> anyhow::Result<()> {
    if w == 0 || h == 0 || w > 16384 || h > 16384 {
        anyhow::bail!("image size {w}x{h} is not within 1..=16384 per side");
    }
    Ok(())
}

/// Renders the view with `method`: per pixel where the method has pixel receivers, else its
/// per-vertex values interpolated at each pixel's first hit (background 1). Writes the PNG;
/// returns (rays, seconds of the method's work).
#[allow(clippy::too_many_arguments)]
pub fn render_scene(
    scene: &Scene,
    camera: &Camera,
    width: u32,
    height: u32,
    method_name: &str,
    params: &Params,
    output: &Path,
    ao: &AoOptions,
) -> anyhow::Result<(u64, f64)> {
    let (out, secs) = render_values(scene, camera, width, height, method_name, params, ao.quiet)?;
    let q = ao.quantity();
    let values: Vec<f32> = out
        .visibility
        .iter()
        .map(|&v| q.from_visibility(v))
        .collect();
    aokit::mesh::io::write_png_gray16(output, width, height, &values)?;
    Ok((out.rays, secs))
}

/// The visibility of every pixel of the view (row by row from the top), as [`render_scene`]
/// writes it, and the seconds of the method's work.
pub fn render_values(
    scene: &Scene,
    camera: &Camera,
    width: u32,
    height: u32,
    method_name: &str,
    params: &Params,
    quiet: bool,
) -> anyhow::Result<(AoOutput, f64)> {
    let method = registry::create(method_name, params)?;
    let kinds = method.info().receivers;
    let mut method = method.prepare(scene)?;
    let pb = common::progress_bar(width as u64 * height as u64, "rendering", quiet);
    let t = Instant::now();
    let out = if kinds.contains(&ReceiverKind::Pixels) {
        method.evaluate(
            &Receivers::Pixels {
                camera,
                width,
                height,
            },
            &|n| pb.inc(n),
        )?
    } else if kinds.contains(&ReceiverKind::Vertices) {
        let per_vertex = method.evaluate(&Receivers::Vertices, &aokit::method::no_progress)?;
        interpolate_vertices(scene, camera, width, height, &per_vertex.visibility)
    } else {
        anyhow::bail!("method {method_name} has neither pixel nor vertex receivers");
    };
    let secs = t.elapsed().as_secs_f64();
    pb.finish_and_clear();
    Ok((out, secs))
}

/// Per-vertex values seen through the camera: the pixel-centre ray's first hit, values
/// interpolated with its barycentric coordinates.
fn interpolate_vertices(
    scene: &Scene,
    camera: &Camera,
    width: u32,
    height: u32,
    values: &[f32],
) -> AoOutput {
    use rayon::prelude::*;
    let mesh = scene.world_mesh();
    let bvh = aokit::raytrace::Bvh::new(&mesh.positions, &mesh.triangles);
    let view = aokit::raster::gbuffer::View::new(camera, width, height);
    let count = width as usize * height as usize;
    let (visibility, covered): (Vec<f32>, Vec<bool>) = (0..count)
        .into_par_iter()
        .map(|i| {
            let (o, d) = view.ray((i % width as usize) as u32, (i / width as usize) as u32);
            match bvh.closest_hit(o, d, 0.0, f32::INFINITY) {
                Some(h) => {
                    let [a, b, c] = mesh.triangles[h.triangle as usize].map(|k| values[k as usize]);
                    ((1.0 - h.u - h.v) * a + h.u * b + h.v * c, true)
                }
                None => (1.0, false),
            }
        })
        .unzip();
    AoOutput {
        visibility,
        covered: Some(covered),
        rays: count as u64,
        ..AoOutput::default()
    }
}
