//! `aokit bench screen`: per-frame time of the image-space methods on a view.

use crate::common;
use std::path::PathBuf;
use std::time::Instant;

#[derive(clap::Args, Debug)]
pub struct ScreenArgs {
    pub input: PathBuf,
    /// Rows `method@preset[:name=value;...]`, comma-separated.
    #[arg(
        long,
        default_value = "gtao@low,gtao@medium,gtao@high,screen@hf16,screen@hf32,screen"
    )]
    pub methods: String,
    #[arg(long, default_value_t = 1280)]
    pub width: u32,
    #[arg(long, default_value_t = 720)]
    pub height: u32,
    #[arg(long, default_value_t = 7)]
    pub repeat: u32,
    /// For a scene file (.json): the time at which to pose its objects.
    #[arg(long, default_value_t = 0.0)]
    pub time: f32,
    #[command(flatten)]
    pub camera: crate::render::ViewArgs,
    #[arg(long)]
    pub threads: Option<usize>,
}

/// Per-frame time of image-space methods on a view: the G-buffer alone, then each row as a
/// whole frame (`ms`, its own G-buffer included) and as its pass alone on G-buffers rendered
/// beforehand (`pass_ms`, what a renderer's frame adds); prints JSON lines.
pub fn run(a: ScreenArgs) -> anyhow::Result<()> {
    let ScreenArgs {
        input,
        methods,
        width,
        height,
        repeat,
        time,
        camera,
        threads,
    } = a;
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
        let method = aokit::registry::create(&row.method, &row.params)?;
        let t = Instant::now();
        let mut m = method.prepare(&scene)?;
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
            serde_json::json!({"row": item, "params": method.params(), "ms": ms,
                    "pass_ms": pass_ms, "prepare_ms": prepare_ms,
                    "memory_bytes": m.memory_bytes()})
        );
    }
    Ok(())
}
