//! `aokit compare`: methods against a high-sample reference on the same vertices.

use crate::common;
use aokit::eval::compare::{compare_pixels, compare_vertices, default_rows, parse_row, RowSpec};
use aokit::eval::images::{write_grey, write_heat_map};
use aokit::method::ReceiverKind;
use aokit::raster::gbuffer::screen_radius_default;
use std::path::PathBuf;

/// The judging reference's rays unless told otherwise.
pub const DEFAULT_REFERENCE_SAMPLES: u32 = 4096;

#[derive(clap::Args, Debug)]
pub struct CompareArgs {
    /// Input mesh (.obj, .ply, .gltf, .glb).
    pub input: PathBuf,
    /// Rows to run: `method[@preset][:name=value;name=value]`, comma-separated (presets: `aokit
    /// methods`). Default: every method's comparison presets.
    #[arg(long)]
    pub methods: Option<String>,
    /// Samples of the reference the rows are judged against. Default 4096; for a character of
    /// more than 8,192 vertices, fewer (a power of two, at least 1024) so that the held-out
    /// poses' reference stays near 32M rays each (its measured noise is in the table's header).
    #[arg(long)]
    pub reference_samples: Option<u32>,
    /// Ignore occluders farther than this, in every row and in the reference.
    #[arg(long, allow_hyphen_values = true)]
    pub max_distance: Option<f32>,
    /// Parts that receive but do not occlude other objects (as `bake --not-occluder`).
    #[arg(long, value_delimiter = ',')]
    pub not_occluder: Vec<String>,
    /// Parts that occlude but are left out of the comparison (as `bake --not-receiver`).
    #[arg(long, value_delimiter = ',')]
    pub not_receiver: Vec<String>,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// For a scene file (.json): the time, in seconds, at which to pose its objects.
    #[arg(
        long,
        default_value_t = 0.0,
        conflicts_with = "frames",
        allow_negative_numbers = true
    )]
    pub time: f32,
    /// For an animated scene file: compare over N frames spread evenly over its animation (both
    /// ends included); the errors pool every frame, and the worst frame is shown. For a skinned
    /// character: N training poses per clip for every model (default: chosen per model on
    /// held-back poses, as `aokit train` does).
    #[arg(long)]
    pub frames: Option<u32>,
    /// Also write the table as JSON to this file.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Refuse jobs estimated to need more memory than this (bytes, or with K, M, G, T);
    /// default: three quarters of physical memory.
    #[arg(long, value_parser = common::parse_memory)]
    pub max_memory: Option<u64>,
    /// Compare per pixel of a camera view instead of per vertex (image-space methods; default
    /// rows: every pixel method's presets). Without --max-distance, a tenth of the scene's
    /// diagonal, for the reference and every row.
    #[arg(long)]
    pub view: bool,
    #[command(flatten)]
    pub camera: crate::render::ViewArgs,
    #[arg(long, default_value_t = 320)]
    pub width: u32,
    #[arg(long, default_value_t = 240)]
    pub height: u32,
    /// With --view: write the reference and each row as PNG, and each row's error heat map
    /// (|error| from 0, black, to 0.25, pale yellow; colour bar below), into this folder.
    #[arg(long)]
    pub images: Option<PathBuf>,
    /// Skinned character with pose models (`--methods reference,linear,clustered`): clips to
    /// train on (default: all but --test-clip).
    #[arg(long)]
    pub train_clips: Option<String>,
    /// Skinned character: a clip left out of training, judged as held-out poses.
    #[arg(long)]
    pub test_clip: Option<String>,
    /// Skinned character: rays per vertex of the training poses' reference.
    #[arg(long, default_value_t = 256)]
    pub training_samples: u32,
    /// Skinned character: pose features for every model row, matrix, quaternion or handles
    /// (default: each model's own; a row's `features=` wins).
    #[arg(long)]
    pub features: Option<String>,
    /// Skinned character: the most training poses a model's grown training set may have
    /// (without --frames, as `aokit train --budget`).
    #[arg(long, default_value_t = 1024)]
    pub budget: usize,
    /// Skinned character: poses held back from training to choose each model's training set
    /// and settings (as `aokit train --validation`).
    #[arg(long, default_value_t = 32)]
    pub validation: u32,
    /// Skinned character: held-out poses the models are judged on, spread over the training
    /// clips (at least one per clip; the --test-clip gets as many as a clip, at least 8).
    #[arg(long, default_value_t = 24)]
    pub held_out: u32,
    #[command(flatten)]
    pub cache: crate::animated::CacheArgs,
    #[arg(long)]
    pub threads: Option<usize>,
    #[arg(long, short)]
    pub quiet: bool,
    /// Do not print the table on stdout (with --json, the file holds it).
    #[arg(long, requires = "json")]
    pub no_table: bool,
}

/// `compare CHARACTER --methods reference,linear,clustered`: pose models on held-out poses.
fn run_pose_models(a: &CompareArgs, methods: &str) -> anyhow::Result<()> {
    let mut rows = Vec::new();
    for item in methods.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        let (name, rest) = item.split_once(':').unwrap_or((item, ""));
        if !crate::animated::is_model(name) && name != "reference" {
            anyhow::bail!(
                "'{name}': a character comparison takes the reference and the pose models (linear, clustered)"
            );
        }
        let params = aokit::method::Params::parse_list(&rest.replace(';', ","))?;
        let label = if rest.is_empty() {
            "default".to_string()
        } else {
            rest.to_string()
        };
        rows.push((name.to_string(), params, label));
    }
    let json = crate::animated::compare(crate::animated::HeldOut {
        input: &a.input,
        rows,
        train_clips: a.train_clips.as_deref(),
        test_clip: a.test_clip.as_deref(),
        frames: a.frames,
        budget: a.budget,
        validation: a.validation,
        held_out: a.held_out,
        samples: a.training_samples,
        reference_samples: a.reference_samples,
        seed: a.seed,
        encoding: a
            .features
            .as_deref()
            .map(aokit::animated::Encoding::parse)
            .transpose()?,
        cache: a.cache.folder(a.quiet)?,
        quiet: a.quiet,
        table: !a.no_table,
    })?;
    if let Some(path) = &a.json {
        let text = serde_json::to_string_pretty(&json)?;
        aokit::mesh::io::write_atomic(path, |w| w.write_all(text.as_bytes()))?;
    }
    Ok(())
}

/// Parses `reference:samples=16;seed=3,lightsphere@258x512,hemiraster` into rows.
fn parse_rows(s: &str, max_distance: f32, seed: u64) -> anyhow::Result<Vec<RowSpec>> {
    let mut rows = Vec::new();
    for item in s.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        rows.push(parse_row(item, max_distance, seed)?);
    }
    if rows.is_empty() {
        anyhow::bail!("--methods lists no method");
    }
    Ok(rows)
}

/// The default rows leave out the inter-object methods: their truth is another reference.
fn left_out_note() -> String {
    let names: Vec<&str> = aokit::registry::methods()
        .iter()
        .filter(|m| m.inter_object && m.receivers.contains(&ReceiverKind::Vertices))
        .map(|m| m.name)
        .collect();
    format!(
        "\nNot in the default rows: {} (inter-object methods, judged against occlusion by the other parts only): compare them with --methods {}.",
        names.join(", "),
        names.join(",")
    )
}

fn rows_for(
    a: &CompareArgs,
    kind: ReceiverKind,
    max_distance: f32,
) -> anyhow::Result<Vec<RowSpec>> {
    Ok(match &a.methods {
        Some(s) => parse_rows(s, max_distance, a.seed)?,
        None => default_rows(kind, max_distance, a.seed),
    })
}

/// `compare --view`: per pixel, with images and heat maps.
fn run_view(
    a: &CompareArgs,
    frames: &[(f32, aokit::scene::Scene)],
    rows: &[RowSpec],
    max_distance: f32,
) -> anyhow::Result<()> {
    let camera = a.camera.camera(&frames[0].1, a.width, a.height, a.quiet)?;
    let pixels = a.width as u64 * a.height as u64 * frames.len() as u64;
    let pb = common::progress_bar(pixels * (rows.len() as u64 + 1), "comparing", a.quiet);
    let (report, images) = compare_pixels(
        frames,
        &a.input.display().to_string(),
        rows,
        &camera,
        a.width,
        a.height,
        a.reference_samples.unwrap_or(DEFAULT_REFERENCE_SAMPLES),
        max_distance,
        a.seed,
        &|n| pb.inc(n),
    )?;
    pb.finish_and_clear();
    if !a.no_table {
        println!(
        "View {}×{} from {} towards {}, max distance {max_distance}; receivers are the pixels that see the scene.",
        a.width, a.height, camera.eye, camera.target
    );
        print!("{}", report.to_markdown());
    }
    if let Some(root) = &a.images {
        for (f, images) in images.iter().enumerate() {
            // One folder per frame when there are several.
            let dir = if frames.len() > 1 {
                root.join(format!("frame{f:03}"))
            } else {
                root.clone()
            };
            write_view_images(&dir, &report, images)?;
        }
        if !a.quiet {
            eprintln!("wrote images to {}", root.display());
        }
    }
    if let Some(path) = &a.json {
        let mut j = report.to_json();
        j["view"] = serde_json::json!({
            "width": a.width, "height": a.height, "max_distance": max_distance,
            "eye": camera.eye.to_array(), "target": camera.target.to_array(),
            "up": camera.up.to_array(), "fov_y_deg": camera.fov_y_deg,
        });
        let text = serde_json::to_string_pretty(&j)?;
        aokit::mesh::io::write_atomic(path, |w| w.write_all(text.as_bytes()))?;
    }
    Ok(())
}

/// The reference and each row as PNG, and each row's error heat map, into `dir`.
fn write_view_images(
    dir: &std::path::Path,
    report: &aokit::eval::compare::CompareReport,
    images: &aokit::eval::compare::PixelResults,
) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| aokit::Error::io(dir, &e))?;
    let (w, h) = (images.width, images.height);
    write_grey(&dir.join("reference.png"), w, h, &images.reference)?;
    for (row, values) in report.rows.iter().zip(&images.rows) {
        let name = common::file_stem(&format!("{}-{}", row.method, row.preset));
        write_grey(&dir.join(format!("{name}.png")), w, h, values)?;
        write_heat_map(
            &dir.join(format!("{name}.error.png")),
            w,
            h,
            values,
            &images.reference,
            &images.covered,
            aokit::eval::images::HEAT_RANGE,
        )?;
    }
    Ok(())
}

pub fn run(a: CompareArgs) -> anyhow::Result<()> {
    common::setup_threads(a.threads)?;
    if let Some(d) = a.max_distance {
        if d.is_nan() || d <= 0.0 {
            anyhow::bail!("--max-distance must be positive");
        }
    }
    if a.reference_samples == Some(0) {
        anyhow::bail!("--reference-samples must be at least 1");
    }
    if a.images.is_some() && !a.view {
        anyhow::bail!("--images needs --view");
    }
    if a.view {
        crate::render::check_size(a.width, a.height)?;
    }
    if let Some(m) = &a.methods {
        let names = m
            .split(',')
            .map(|r| r.split([':', '@']).next().unwrap_or("").trim());
        if names.clone().any(crate::animated::is_model) {
            return run_pose_models(&a, m);
        }
    }
    let kind = if a.view {
        ReceiverKind::Pixels
    } else {
        ReceiverKind::Vertices
    };
    // Fail on unknown methods or parameters before loading and the expensive reference.
    let check = |rows: &[RowSpec]| -> anyhow::Result<()> {
        for r in rows {
            aokit::registry::create(&r.method, &r.params)?;
        }
        Ok(())
    };
    check(&rows_for(&a, kind, f32::INFINITY)?)?;
    let budget = a.max_memory.unwrap_or_else(common::default_memory_budget);
    let marks = common::Marks {
        not_occluder: a.not_occluder.clone(),
        not_receiver: a.not_receiver.clone(),
    };
    let frames = common::load_frames(&a.input, a.quiet, a.time, a.frames, budget, &marks)?;
    common::check_memory(&a.input, frames[0].1.triangle_count(), budget)?;
    let max_distance = match (a.max_distance, a.view) {
        (Some(d), _) => d,
        (None, true) => screen_radius_default(f32::INFINITY, &frames[0].1.world_mesh()),
        (None, false) => f32::INFINITY,
    };
    let rows = rows_for(&a, kind, max_distance)?;
    for r in &rows {
        aokit::occluder::check_inter_object(&frames[0].1, aokit::registry::info(&r.method)?)
            .map_err(|e| e.with_path(&a.input))?;
    }
    if a.view {
        return run_view(&a, &frames, &rows, max_distance);
    }
    let pb = common::progress_bar(
        frames[0].1.vertex_count() as u64 * frames.len() as u64 * (rows.len() as u64 + 1),
        "comparing",
        a.quiet,
    );
    let report = compare_vertices(
        &frames,
        &a.input.display().to_string(),
        &rows,
        a.reference_samples.unwrap_or(DEFAULT_REFERENCE_SAMPLES),
        max_distance,
        a.seed,
        &|n| pb.inc(n),
    )?;
    pb.finish_and_clear();
    if !a.no_table {
        print!("{}", report.to_markdown());
        if a.methods.is_none() {
            println!("{}", left_out_note());
        }
    }
    if let Some(path) = &a.json {
        let text = serde_json::to_string_pretty(&report.to_json())?;
        aokit::mesh::io::write_atomic(path, |w| w.write_all(text.as_bytes()))?;
    }
    Ok(())
}
