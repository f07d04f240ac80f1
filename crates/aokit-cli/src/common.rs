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
    /// Rays per receiver (methods with a `samples` parameter; default 256).
    #[arg(long)]
    pub samples: Option<u32>,
    /// Ignore occluders farther than this (scene units); unbounded by default (eq. 1).
    #[arg(long, value_parser = parse_distance, allow_hyphen_values = true)]
    pub max_distance: Option<f32>,
    /// Random seed (methods with a `seed` parameter; default 0); results depend only on it,
    /// never on the thread count.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// No progress bar or summary on stderr.
    #[arg(long, short)]
    pub quiet: bool,
    /// Write occlusion (eq. 1 itself, 1 = blocked) instead of visibility (1 = open).
    #[arg(long)]
    pub invert: bool,
    /// For a scene file (.json) or with --clip: the time, in seconds, at which to pose its
    /// objects (refused for a static mesh).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub time: f32,
    /// A named parameter set of the method (see `aokit methods`); `--params` override it.
    #[arg(long)]
    pub preset: Option<String>,
    /// Light the vertices with this equirectangular map (PNG, JPEG or HDR; +Y up) and write
    /// the radiance of a white Lambertian surface as vertex colours (methods with an
    /// `environment` parameter: lightsphere, hemiraster).
    #[arg(long)]
    pub environment: Option<std::path::PathBuf>,
    /// Refuse jobs estimated to need more memory than this (bytes, or with K, M, G, T);
    /// default: three quarters of physical memory.
    #[arg(long, value_parser = parse_memory)]
    pub max_memory: Option<u64>,
    /// Parts that receive but do not occlude other objects (a ground under inter-object
    /// methods), by name as `aokit info` lists them (a glTF part `node/0` also by `node`).
    #[arg(long, value_delimiter = ',')]
    pub not_occluder: Vec<String>,
    /// Parts that occlude but whose own AO is not wanted (written as visibility 1, left out of
    /// comparisons), by name as for --not-occluder.
    #[arg(long, value_delimiter = ',')]
    pub not_receiver: Vec<String>,
}

/// Parts marked on the command line: receivers only, occluders only.
#[derive(Debug, Clone, Default)]
pub struct Marks {
    pub not_occluder: Vec<String>,
    pub not_receiver: Vec<String>,
}

impl Marks {
    pub fn is_empty(&self) -> bool {
        self.not_occluder.is_empty() && self.not_receiver.is_empty()
    }
}

impl AoOptions {
    /// The parts this command line marks.
    pub fn marks(&self) -> Marks {
        Marks {
            not_occluder: self.not_occluder.clone(),
            not_receiver: self.not_receiver.clone(),
        }
    }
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
        let declares = |n: &str| info.declares(n);
        // An option the method cannot honour is refused, never dropped: a silently unbounded
        // or unseeded result would be taken for what was asked.
        let refuse = |flag: &str, param: &str| {
            anyhow::anyhow!(
                "{flag}: method '{method}' has no '{param}' parameter, so it cannot honour it (see `aokit methods`)"
            )
        };
        // The preset first, the options over it: `--preset final --samples 32` asks for the
        // preset with 32 rays. An option and `--params` both naming one parameter is refused:
        // neither is the default, so which one was meant cannot be told.
        let mut p = match &self.preset {
            Some(name) => info.preset(name)?,
            None => Params::new(),
        };
        for (flag, param, given) in [
            ("--samples", "samples", self.samples.is_some()),
            (
                "--max-distance",
                "max_distance",
                self.max_distance.is_some(),
            ),
            ("--seed", "seed", self.seed.is_some()),
            ("--environment", "environment", self.environment.is_some()),
        ] {
            if given && extra.given(param).is_some() {
                anyhow::bail!("{flag} and the parameter '{param}' both set '{param}' for method '{method}': give one");
            }
        }
        match (self.samples, declares("samples")) {
            (Some(n), true) => p = p.with("samples", n),
            (Some(_), false) => return Err(refuse("--samples", "samples")),
            (None, _) => {}
        }
        match (self.max_distance, declares("max_distance")) {
            (Some(d), true) => p = p.with("max_distance", d),
            (None, true) if p.given("max_distance").is_none() => p = p.with("max_distance", "inf"),
            (None, _) => {}
            (Some(_), false) => return Err(refuse("--max-distance", "max_distance")),
        }
        match (self.seed, declares("seed")) {
            (Some(s), true) => p = p.with("seed", s),
            (Some(_), false) => return Err(refuse("--seed", "seed")),
            (None, _) => {}
        }
        if let Some(env) = &self.environment {
            if !declares("environment") {
                anyhow::bail!("--environment: method '{method}' does not light with an environment (lightsphere and hemiraster do)");
            }
            p = p.with("environment", env.display());
        }
        p.extend(extra);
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

    /// The memory limit in bytes (`--max-memory`, else [`default_memory_budget`]).
    pub fn memory_budget(&self) -> u64 {
        self.max_memory.unwrap_or_else(default_memory_budget)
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
    // Refused before reading where the header says enough (PLY, glTF): the reader's own
    // arrays are part of the estimate.
    if let Some(triangles) = aokit::mesh::io::declared_triangles(path)? {
        check_memory_as(path, triangles, load_budget(), "declares")?;
    }
    let options = aokit::mesh::io::LoadOptions {
        uv_set: 0,
        time,
        root: reference_root(),
    };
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

/// `OUT.ext` → `OUT.TAG.ext`: the output's stem, `tag` (a frame or UDIM number), its extension.
pub fn numbered_path(output: &Path, tag: &str) -> std::path::PathBuf {
    let stem = output
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let ext = output
        .extension()
        .map(|e| e.to_string_lossy().into_owned())
        .unwrap_or_default();
    output.with_file_name(format!("{stem}.{tag}.{ext}"))
}

/// Marks the parts the command line names (instance names, or a glTF part's node name before
/// its `/`) as receivers only or occluders only; a name that matches no part is an error listing
/// the parts, and so is marking every part an occluder only.
pub fn mark_parts(scene: &mut Scene, marks: &Marks) -> aokit::Result<()> {
    let lists: [(&[String], &str); 2] = [
        (&marks.not_occluder, "--not-occluder"),
        (&marks.not_receiver, "--not-receiver"),
    ];
    for (which, (names, flag)) in lists.into_iter().enumerate() {
        mark(scene, names, flag, which == 0)?;
    }
    if scene.instances().iter().all(|i| !i.receiver) {
        let why = if marks.not_receiver.is_empty() {
            "every part is marked \"receiver\": false in the file"
        } else {
            "--not-receiver (with the file's \"receiver\": false marks) leaves no part"
        };
        return Err(aokit::Error::parameter(format!(
            "{why}: nothing would receive AO"
        )));
    }
    Ok(())
}

/// Marks the parts `names` as receivers only (`occluder`) or occluders only.
fn mark(scene: &mut Scene, names: &[String], flag: &str, occluder: bool) -> aokit::Result<()> {
    for name in names {
        let mut found = false;
        for inst in scene.instances_mut().iter_mut() {
            let node = inst.name.split('/').next().unwrap_or("");
            if inst.name == *name || node == name {
                if occluder {
                    inst.occluder = false;
                } else {
                    inst.receiver = false;
                }
                found = true;
            }
        }
        if !found {
            let parts: Vec<&str> = scene
                .instances()
                .iter()
                .take(12)
                .map(|i| i.name.as_str())
                .collect();
            return Err(aokit::Error::parameter(format!(
                "{flag}: no part named '{name}' (parts: {}{})",
                parts.join(", "),
                if scene.instances().len() > 12 {
                    ", …"
                } else {
                    ""
                }
            )));
        }
    }
    Ok(())
}

/// The frames of a job: one scene, or an animated scene file posed frame by frame on demand,
/// so that `--frames 2500` holds one posed scene at a time rather than all of them.
pub enum Frames {
    One(f32, Scene),
    /// The scene file, the frame times, and the parts the command line marks.
    Animated(aokit::mesh::io::scene_file::SceneFile, Vec<f32>, Marks),
}

impl Frames {
    pub fn len(&self) -> usize {
        match self {
            Frames::One(..) => 1,
            Frames::Animated(_, times, _) => times.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Frame `k`: its time and its scene.
    pub fn get(&self, k: usize) -> (f32, std::borrow::Cow<'_, Scene>) {
        match self {
            Frames::One(t, scene) => (*t, std::borrow::Cow::Borrowed(scene)),
            Frames::Animated(file, times, marks) => {
                let mut scene = file.at(times[k]);
                mark_parts(&mut scene, marks).expect("names checked on the first frame");
                (times[k], std::borrow::Cow::Owned(scene))
            }
        }
    }
}

/// The frames to run on: `frames` times spread evenly over a scene file's animation (both ends
/// included), or the one scene at `time`.
pub fn frames(
    path: &Path,
    quiet: bool,
    time: f32,
    frames: Option<u32>,
    marks: &Marks,
) -> anyhow::Result<Frames> {
    let Some(n) = frames else {
        let mut scene = load_at(path, quiet, time)?.0;
        mark_parts(&mut scene, marks).map_err(|e| e.with_path(path))?;
        return Ok(Frames::One(time, scene));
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
    let file = aokit::mesh::io::scene_file::load_scene_file_within(path, &reference_root())?;
    let times = file.frame_times(n);
    // The objects are the same in every frame: names are checked once, here.
    mark_parts(&mut file.at(times[0]), marks).map_err(|e| e.with_path(path))?;
    Ok(Frames::Animated(file, times, marks.clone()))
}

/// Every frame posed at once, for the commands that compare frames together (their errors are
/// over all frames). Refused up front when the posed scenes alone would exceed `budget` bytes.
pub fn load_frames(
    path: &Path,
    quiet: bool,
    time: f32,
    frames: Option<u32>,
    budget: u64,
    marks: &Marks,
) -> anyhow::Result<Vec<(f32, Scene)>> {
    let source = self::frames(path, quiet, time, frames, marks)?;
    let (t0, first) = source.get(0);
    let first = first.into_owned();
    // Every frame holds the same meshes, posed.
    let per_frame = scene_bytes(&first);
    let total = per_frame.saturating_mul(source.len() as u64);
    if total > budget {
        anyhow::bail!(
            "{}: {} frames of {} each need about {}, over the memory limit of {} (--max-memory)",
            path.display(),
            source.len(),
            human_bytes(per_frame),
            human_bytes(total),
            human_bytes(budget)
        );
    }
    let mut all = Vec::with_capacity(source.len());
    all.push((t0, first));
    all.extend((1..source.len()).map(|k| {
        let (t, s) = source.get(k);
        (t, s.into_owned())
    }));
    Ok(all)
}

/// Bytes a scene's meshes hold: positions, normals, triangles and corner UVs.
pub fn scene_bytes(scene: &Scene) -> u64 {
    scene
        .instances()
        .iter()
        .map(|i| {
            let m = &i.mesh;
            (m.positions.len() * 24
                + m.triangles.len() * 12
                + m.corner_uvs.as_ref().map_or(0, |u| u.len() * 24)) as u64
        })
        .sum()
}

pub fn human_bytes(b: u64) -> String {
    const GIB: f64 = (1u64 << 30) as f64;
    const MIB: f64 = (1u64 << 20) as f64;
    const KIB: f64 = 1024.0;
    match b as f64 {
        x if x >= GIB => format!("{:.1} GiB", x / GIB),
        x if x >= MIB => format!("{:.1} MiB", x / MIB),
        x if x >= KIB => format!("{:.1} KiB", x / KIB),
        x => format!("{x} bytes"),
    }
}

/// Parses a memory size: bytes, or with a K, M, G or T suffix (powers of 1024, an optional
/// `iB` or `B` after it).
pub fn parse_memory(s: &str) -> Result<u64, String> {
    let t = s.trim();
    let t = t
        .strip_suffix("iB")
        .or_else(|| t.strip_suffix('B'))
        .unwrap_or(t);
    let (digits, shift) = match t.chars().last().map(|c| c.to_ascii_uppercase()) {
        Some('K') => (&t[..t.len() - 1], 10),
        Some('M') => (&t[..t.len() - 1], 20),
        Some('G') => (&t[..t.len() - 1], 30),
        Some('T') => (&t[..t.len() - 1], 40),
        _ => (t, 0),
    };
    let v: f64 = digits
        .trim()
        .parse()
        .map_err(|_| format!("'{s}' is not a memory size (e.g. 8G, 512M)"))?;
    if !(v.is_finite() && v > 0.0) {
        return Err(format!("'{s}' is not a positive memory size"));
    }
    Ok((v * (1u64 << shift) as f64) as u64)
}

/// The default memory limit: three quarters of the machine's physical memory (Linux's
/// `/proc/meminfo`; 16 GiB where it cannot be read).
pub fn default_memory_budget() -> u64 {
    let total = std::fs::read_to_string("/proc/meminfo").ok().and_then(|m| {
        m.lines()
            .find(|l| l.starts_with("MemTotal:"))
            .and_then(|l| l.split_whitespace().nth(1))
            .and_then(|kb| kb.parse::<u64>().ok())
            .map(|kb| kb * 1024)
    });
    total.unwrap_or(16 << 30) / 4 * 3
}

/// The process's peak resident memory so far (Linux's `VmHWM`), for `--json`; `None` where it
/// cannot be read.
pub fn peak_memory_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// Bytes a job on a mesh of `triangles` triangles needs at most, for the memory guard: the
/// mesh with its world copy, the BVH (nodes and triangles), per-vertex outputs and a method's
/// own data, measured at about 330 bytes per triangle for a reference bake (BENCHMARKS); 400
/// leaves a margin.
pub const BYTES_PER_TRIANGLE: u64 = 400;

/// Refuses a job whose estimate exceeds the memory limit, before it allocates.
pub fn check_memory(path: &Path, triangles: usize, budget: u64) -> anyhow::Result<()> {
    check_memory_as(path, triangles, budget, "has")
}

/// [`check_memory`], saying how the count is known (`has`, or `declares` from a header).
fn check_memory_as(path: &Path, triangles: usize, budget: u64, how: &str) -> anyhow::Result<()> {
    let need = (triangles as u64).saturating_mul(BYTES_PER_TRIANGLE);
    if need > budget {
        anyhow::bail!(
            "{}: {how} {triangles} triangles, which need about {} (at {BYTES_PER_TRIANGLE} bytes each), over the memory limit of {} (--max-memory)",
            path.display(),
            human_bytes(need),
            human_bytes(budget)
        );
    }
    Ok(())
}

/// Where the files an input refers to may be, for the running command: the default root
/// (the folder above the input's own), a batch's input folder, or anywhere with
/// `--allow-outside-root` (see `aokit::mesh::io::ReferenceRoot`). `None`: the default.
static REFERENCE_ROOT: std::sync::Mutex<Option<aokit::mesh::io::ReferenceRoot>> =
    std::sync::Mutex::new(None);

/// Sets where the running command's inputs may refer to; called before any file is loaded.
pub fn set_reference_root(root: aokit::mesh::io::ReferenceRoot) {
    *REFERENCE_ROOT.lock().unwrap_or_else(|e| e.into_inner()) = Some(root);
}

/// Where the running command's inputs may refer to.
pub fn reference_root() -> aokit::mesh::io::ReferenceRoot {
    REFERENCE_ROOT
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .clone()
        .unwrap_or_default()
}

/// Whether `--allow-outside-root` was given.
pub fn outside_root_allowed() -> bool {
    reference_root() == aokit::mesh::io::ReferenceRoot::Anywhere
}

/// The memory limit of the running command, for the check before a file is read (0: not set,
/// the default budget applies). Atomic rather than set once: a batch sets it per asset.
static LOAD_BUDGET: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

/// Sets the running command's memory limit (`--max-memory`, else [`default_memory_budget`]);
/// called before any file is loaded.
pub fn set_load_budget(max_memory: Option<u64>) {
    LOAD_BUDGET.store(
        max_memory.unwrap_or_else(default_memory_budget),
        std::sync::atomic::Ordering::Relaxed,
    );
}

fn load_budget() -> u64 {
    match LOAD_BUDGET.load(std::sync::atomic::Ordering::Relaxed) {
        0 => default_memory_budget(),
        b => b,
    }
}

/// Parses `x,y,z`.
/// An up direction: an axis name (`x`, `-z`, …) or a vector `x,y,z`.
pub fn parse_up(s: &str) -> Result<glam::Vec3, String> {
    if s.contains(',') {
        return parse_vec3(s);
    }
    aokit::mesh::io::scene_file::parse_up(s).map_err(|e| e.message)
}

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

/// A summary's work: "N rays in S s (R M rays/s)", or for a method that traces no rays (it
/// rasterizes, or reads precomputed data) "in S s, no rays traced".
pub fn work(rays: u64, seconds: f64, decimals: usize) -> String {
    if rays == 0 {
        return format!("in {seconds:.decimals$} s, no rays traced");
    }
    format!(
        "{rays} rays in {seconds:.decimals$} s ({})",
        mrays(rays as f64 / seconds.max(1e-9))
    )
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
