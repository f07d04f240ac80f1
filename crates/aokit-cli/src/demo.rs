//! `aokit demo`: the embedded default scene — the Stanford bunny (shipped in `assets/`, see
//! `assets/ATTRIBUTION.md`) standing on a ground plane — baked per vertex and rendered.

use crate::common::{self, AoOptions};
use aokit::mesh::io::{load_bytes, Format};
use aokit::mesh::shapes::plane_grid;
use aokit::method::Params;
use aokit::scene::{Instance, Scene};
use glam::{Affine3A, Vec3};
use std::path::PathBuf;
use std::time::Instant;

pub const BUNNY_OBJ: &[u8] = aokit::assets::BUNNY_OBJ;

#[derive(clap::Args, Debug)]
pub struct DemoArgs {
    /// Output folder (created if missing).
    #[arg(short, long, default_value = "aokit-demo")]
    pub output: PathBuf,
    /// Rays per pixel of the rendered image.
    #[arg(long, default_value_t = 64)]
    pub pixel_samples: u32,
    #[command(flatten)]
    pub ao: AoOptions,
}

/// The bunny with a ground plane under its lowest point, 3× its footprint, finely divided so
/// that per-vertex output shows the contact shadow.
pub fn demo_scene() -> anyhow::Result<Scene> {
    let mut scene = load_bytes(BUNNY_OBJ, Format::Obj, None)?;
    scene.instances_mut()[0].name = "stanford-bunny".into();
    let (lo, hi) = scene.world_mesh().bounds();
    let centre = Vec3::new((lo.x + hi.x) * 0.5, lo.y, (lo.z + hi.z) * 0.5);
    let half = (hi.x - lo.x).max(hi.z - lo.z) * 1.5;
    scene.instances_mut().push(Instance {
        name: "ground".into(),
        mesh: plane_grid(centre, half, 96).into(),
        transform: Affine3A::IDENTITY,
        occluder: true,
        receiver: true,
        precomputed: Vec::new(),
    });
    Ok(scene)
}

pub fn run(a: DemoArgs) -> anyhow::Result<()> {
    a.ao.setup_threads()?;
    if !a.ao.marks().is_empty() {
        anyhow::bail!(
            "--not-occluder, --not-receiver: the demo scene is fixed (bake a file of your own)"
        );
    }
    let start = Instant::now();
    if a.output.exists() && !a.output.is_dir() {
        anyhow::bail!(
            "{}: exists and is not a folder (the demo writes a folder of files)",
            a.output.display()
        );
    }
    std::fs::create_dir_all(&a.output)
        .map_err(|e| anyhow::anyhow!("{}: {e}", a.output.display()))?;
    let scene = demo_scene()?;
    common::check_memory(
        std::path::Path::new("demo scene"),
        scene.triangle_count(),
        a.ao.memory_budget(),
    )?;
    let ply = a.output.join("demo.ply");
    let glb = a.output.join("demo.glb");
    let png = a.output.join("demo.png");
    let method =
        aokit::registry::create("reference", &a.ao.params_for("reference", &Params::new())?)?;
    let (s, out, mesh) = crate::bake::compute(
        &scene,
        &mut aokit::method::FrameSequence::new(method.as_ref()),
        a.ao.quiet,
    )?;
    let values = out.visibility;
    crate::bake::write_output(&ply, &mesh, &values, &a.ao)?;
    crate::bake::write_output(&glb, &mesh, &values, &a.ao)?;
    let (w, h) = (800, 600);
    let (lo, hi) = scene.instances()[0].mesh.bounds();
    let camera = aokit::raster::Camera::framing(lo, hi, w as f32 / h as f32, 40.0);
    let mut pixel = a.ao.clone();
    pixel.samples = Some(a.pixel_samples);
    let (_, secs) = crate::render::render_scene(
        &scene,
        &camera,
        w,
        h,
        "reference",
        &pixel.params_for("reference", &Params::new())?,
        &png,
        &a.ao,
    )?;
    println!(
        "aokit demo: Stanford bunny on a ground plane, {} vertices, {} triangles\n  per-vertex AO ({} rays/vertex, {:.2} s, {}): {}\n  same as glTF (COLOR_0): {}\n  rendered {}x{} at {} rays/pixel ({:.2} s): {}\n  total {:.1} s",
        s.vertices,
        s.triangles,
        a.ao
            .samples
            .unwrap_or(aokit::methods::reference::DEFAULT_SAMPLES),
        s.seconds,
        common::mrays(s.rays as f64 / s.seconds.max(1e-9)),
        ply.display(),
        glb.display(),
        w,
        h,
        a.pixel_samples,
        secs,
        png.display(),
        start.elapsed().as_secs_f64()
    );
    Ok(())
}
