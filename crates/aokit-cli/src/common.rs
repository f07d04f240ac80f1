//! Pieces every subcommand shares: threads, progress bars, loading, method parameters.

use aokit::method::Params;
use aokit::scene::Scene;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::path::Path;
use std::time::Instant;

/// Options shared by the subcommands that compute AO.
#[derive(clap::Args, Clone, Debug)]
pub struct AoOptions {
    /// Rays per receiver.
    #[arg(long, default_value_t = aokit::methods::reference::DEFAULT_SAMPLES)]
    pub samples: u32,
    /// Ignore occluders farther than this (scene units); unbounded by default (eq. 1).
    #[arg(long, value_parser = parse_distance)]
    pub max_distance: Option<f32>,
    /// Random seed; results depend only on it, never on the thread count.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// No progress bar or summary on stderr.
    #[arg(long, short)]
    pub quiet: bool,
    /// Write occlusion (eq. 1 itself, 1 = blocked) instead of visibility (1 = open).
    #[arg(long)]
    pub invert: bool,
    /// For a scene file (.json): the time, in seconds, at which to pose its objects.
    #[arg(long, default_value_t = 0.0)]
    pub time: f32,
    /// A named parameter set of the method (see `aokit methods`); `--params` override it.
    #[arg(long)]
    pub preset: Option<String>,
    /// Light the vertices with this equirectangular map (PNG, JPEG or HDR; +Y up) and write
    /// the radiance of a white Lambertian surface as vertex colours (methods with an
    /// `environment` parameter: lightsphere, hemiraster).
    #[arg(long)]
    pub environment: Option<std::path::PathBuf>,
}

fn parse_distance(s: &str) -> Result<f32, String> {
    let v: f32 = s.parse().map_err(|_| format!("'{s}' is not a number"))?;
    if v > 0.0 {
        Ok(v)
    } else {
        Err(format!("max distance must be positive, got {s}"))
    }
}

impl AoOptions {
    /// The parameters these options give a method (only those it declares).
    pub fn params_for(&self, method: &str, extra: &Params) -> anyhow::Result<Params> {
        let info = aokit::registry::methods()
            .into_iter()
            .find(|m| m.name == method)
            .ok_or_else(|| {
                aokit::registry::create(method, &Params::new())
                    .err()
                    .unwrap()
            })?;
        let declares = |n: &str| info.params.iter().any(|p| p.name == n);
        let mut p = Params::new();
        if declares("samples") {
            p = p.with("samples", self.samples);
        }
        if declares("max_distance") {
            p = p.with(
                "max_distance",
                self.max_distance
                    .map_or("inf".to_string(), |d| d.to_string()),
            );
        }
        if declares("seed") {
            p = p.with("seed", self.seed);
        }
        if let Some(name) = &self.preset {
            p.0.extend(info.preset(name)?.0);
        }
        if let Some(env) = &self.environment {
            if !declares("environment") {
                anyhow::bail!("--environment: method '{method}' does not light with an environment (lightsphere and hemiraster do)");
            }
            p = p.with("environment", env.display());
        }
        for (k, v) in &extra.0 {
            p.0.insert(k.clone(), v.clone());
        }
        Ok(p)
    }

    /// What the output files hold.
    pub fn quantity(&self) -> aokit::mesh::io::Quantity {
        if self.invert {
            aokit::mesh::io::Quantity::Occlusion
        } else {
            aokit::mesh::io::Quantity::Visibility
        }
    }

    pub fn setup_threads(&self) -> anyhow::Result<()> {
        setup_threads(self.threads)
    }
}

pub fn setup_threads(threads: Option<usize>) -> anyhow::Result<()> {
    if let Some(t) = threads {
        if t == 0 {
            anyhow::bail!("--threads must be at least 1");
        }
        rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build_global()?;
    }
    Ok(())
}

/// A progress bar on stderr, hidden when stderr is not a terminal or with `--quiet`.
pub fn progress_bar(len: u64, label: &str, quiet: bool) -> ProgressBar {
    if quiet || !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::with_draw_target(Some(len), ProgressDrawTarget::stderr());
    pb.set_style(
        ProgressStyle::with_template("{msg:>10} [{bar:40}] {pos}/{len} {per_sec} eta {eta}")
            .expect("valid template")
            .progress_chars("=> "),
    );
    pb.set_message(label.to_string());
    pb
}

/// Loads a scene (a scene file posed at time 0), timing it, and warns once about what was
/// dropped.
pub fn load(path: &Path, quiet: bool) -> anyhow::Result<(Scene, f64)> {
    load_at(path, quiet, 0.0)
}

/// [`load`], posing a scene file's objects at `time` seconds.
pub fn load_at(path: &Path, quiet: bool, time: f32) -> anyhow::Result<(Scene, f64)> {
    if !time.is_finite() {
        anyhow::bail!("--time must be a finite number of seconds");
    }
    let t = Instant::now();
    let options = aokit::mesh::io::LoadOptions { uv_set: 0, time };
    let scene = aokit::mesh::io::load_with(path, &options)?;
    if !quiet && scene.stats.degenerate_triangles > 0 {
        eprintln!(
            "aokit: warning: {}: skipped {} degenerate triangle(s)",
            path.display(),
            scene.stats.degenerate_triangles
        );
    }
    Ok((scene, t.elapsed().as_secs_f64()))
}

/// The frames to run on: `frames` times spread evenly over a scene file's animation (both ends
/// included), or the one scene at `time`.
pub fn load_frames(
    path: &Path,
    quiet: bool,
    time: f32,
    frames: Option<u32>,
) -> anyhow::Result<Vec<(f32, Scene)>> {
    let Some(n) = frames else {
        return Ok(vec![(time, load_at(path, quiet, time)?.0)]);
    };
    if n == 0 {
        anyhow::bail!("--frames must be at least 1");
    }
    if aokit::mesh::io::Format::from_path(path)? != aokit::mesh::io::Format::Scene {
        anyhow::bail!(
            "{}: --frames needs an animated scene file (.json)",
            path.display()
        );
    }
    let file = aokit::mesh::io::scene_file::load_scene_file(path)?;
    Ok(file
        .frame_times(n)
        .into_iter()
        .map(|t| (t, file.at(t)))
        .collect())
}

/// Parses `x,y,z`.
pub fn parse_vec3(s: &str) -> Result<glam::Vec3, String> {
    let v: Vec<f32> = s
        .split(',')
        .map(|c| {
            c.trim()
                .parse::<f32>()
                .map_err(|_| format!("'{s}' is not x,y,z"))
        })
        .collect::<Result<_, _>>()?;
    match v.as_slice() {
        [x, y, z] if v.iter().all(|c| c.is_finite()) => Ok(glam::Vec3::new(*x, *y, *z)),
        _ => Err(format!("'{s}' is not x,y,z with three finite numbers")),
    }
}

pub fn mrays(r: f64) -> String {
    format!("{:.1} M rays/s", r / 1e6)
}

/// A file name from a row label: letters, digits, `-`, `_` and `.` kept, the rest `_`.
pub fn file_stem(label: &str) -> String {
    label
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "-_.".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect()
}
