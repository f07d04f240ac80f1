//! `aokit batch`: many assets baked in one run, from a manifest or a folder.
//!
//! A run has three stages, which the Python package's Ray path calls one by one ([`plan`] on the
//! driver, [`run_asset`] as remote tasks, [`write_summary`] on the driver), so that both write the
//! same files:
//! 1. **Plan** ([`plan`]): the assets, each with its input, its output (relative to the output
//!    folder) and its `aokit bake` options. Every asset's options are parsed as `aokit bake`
//!    parses them before any work starts, so a typo in a manifest fails the run at once.
//! 2. **Bake** ([`run_asset`]): one asset through `aokit bake`'s own code. Its seed, unless its
//!    options set one, derives from the input file's bytes (BLAKE3), so an asset's result does not
//!    depend on its place in the list, on the shard that ran it, or on the other assets. A stamp
//!    under `OUTDIR/.aokit-batch/` records the hash of everything the output depends on (aokit's
//!    version, the input and the files it references, the options, the seed) and of the output
//!    written; an asset whose stamp matches and whose output is intact is reported `current` and
//!    not baked again. A failing asset is reported and the run goes on; its stale output, if
//!    any, is removed so no file disagrees with its input.
//! 3. **Summary** ([`write_summary`]): `OUTDIR/summary.json` (a shard: `summary.shard-I-of-N.json`),
//!    with each asset's input, output, seed, options, status, error and hashes: no times, so two
//!    runs of the same manifest write the same bytes wherever they ran.
//!
//! Decisions, where a user could expect otherwise:
//! - One asset at a time, each using every thread: a 10M-triangle scan and a 1k-triangle prop
//!   both finish as fast as one machine can take them, and memory is one asset's. (The Ray path
//!   runs several at once, one per task.)
//! - Default outputs: `REL/STEM.ao.ply` for OBJ and PLY inputs, `REL/STEM.ao.glb` for glTF (the
//!   input's document kept, AO added per primitive); with a `texture` option, `.png` and `.glb`
//!   respectively. Two assets writing one file are refused before any work.
//! - Options that write more than one file per asset (`frames`, `png`, `bent_normals`, `udim`)
//!   and the run's own (`output`, `json`, `quiet`, `threads`) are refused in a manifest.

use crate::bake::BakeArgs;
use anyhow::{anyhow, bail, Context};
use aokit::mesh::io::ReferenceRoot;
use serde_json::{json, Map, Value};
use std::collections::{BTreeMap, HashMap};
use std::path::{Component, Path, PathBuf};

#[derive(clap::Args, Debug)]
pub struct BatchArgs {
    /// A manifest (`.json` with `"aokit_batch": 1`) or a folder, whose .obj, .ply, .gltf and .glb
    /// files (subfolders included) are baked with the same options.
    pub input: PathBuf,
    /// The output folder; outputs keep the inputs' relative paths.
    #[arg(short, long)]
    pub output: PathBuf,
    /// An `aokit bake` option for every asset, `NAME=VALUE` (e.g. `samples=64`, `texture=1024`,
    /// `invert=true`); over a manifest's defaults, under an asset's own options. Repeatable.
    #[arg(long = "set", value_name = "NAME=VALUE")]
    pub set: Vec<String>,
    /// The run's seed, mixed into every asset's content-derived seed (default: the manifest's
    /// `seed`, else 0).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Run one shard of the assets: `I/N` (I from 0 to N−1), or `N` to read I from
    /// `JOB_COMPLETION_INDEX` (Kubernetes Indexed Jobs) or `SLURM_ARRAY_TASK_ID` (Slurm arrays,
    /// less `SLURM_ARRAY_TASK_MIN`). Asset k belongs to shard k mod N; the shards' outputs
    /// together are the single run's.
    #[arg(long, value_name = "I/N")]
    pub shard: Option<String>,
    /// Bake every asset, even those whose outputs are current.
    #[arg(long)]
    pub force: bool,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// No progress bar or per-asset lines on stderr.
    #[arg(long, short)]
    pub quiet: bool,
    /// Also print the summary on stdout.
    #[arg(long)]
    pub json: bool,
}

/// The manifest versions this aokit reads.
const MANIFEST_VERSION: u64 = 1;

/// Options refused in a batch: the run sets them, or they write more than one file per asset.
const REFUSED: &[(&str, &str)] = &[
    ("input", "an asset's input is its `input`"),
    (
        "output",
        "an asset's output is its `output`, relative to the output folder",
    ),
    ("json", "the run writes summary.json"),
    ("quiet", "the run is quiet with --quiet"),
    ("threads", "the run's threads are `aokit batch --threads`"),
    ("frames", "a batch writes one file per asset"),
    ("png", "a batch writes one file per asset"),
    ("bent_normals", "a batch writes one file per asset"),
    ("udim", "a batch writes one file per asset"),
];

/// One asset of a plan: everything [`run_asset`] needs, with no reference to the plan.
#[derive(Debug, Clone, PartialEq)]
pub struct Asset {
    /// The input as the manifest lists it (or relative to the folder), `/`-separated.
    pub input: String,
    /// The input's path to read.
    pub input_path: PathBuf,
    /// The output, relative to the output folder, `/`-separated.
    pub output: String,
    /// `aokit bake` options by their long names with underscores (`max_distance`).
    pub options: BTreeMap<String, Value>,
    /// Where relative paths among the options (`environment`, `model`) are resolved.
    pub base: PathBuf,
    /// The run's seed, mixed into the asset's own.
    pub run_seed: u64,
}

/// What a run bakes: the assets of its shard, in order.
#[derive(Debug, Clone)]
pub struct Plan {
    pub assets: Vec<Asset>,
    /// `(I, N)` for a shard.
    pub shard: Option<(usize, usize)>,
    /// The number of assets of the whole manifest or folder.
    pub total: usize,
}

/// How an asset ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    Baked,
    /// Its output was current: not baked again.
    Current,
    Failed,
}

impl Status {
    pub fn name(self) -> &'static str {
        match self {
            Status::Baked => "baked",
            Status::Current => "current",
            Status::Failed => "failed",
        }
    }
}

/// One asset's outcome, as the summary lists it.
#[derive(Debug, Clone)]
pub struct AssetResult {
    pub status: Status,
    pub error: Option<String>,
    /// The seed the bake used (None for a method without one).
    pub seed: Option<u64>,
    pub input_blake3: Option<String>,
    pub output_blake3: Option<String>,
}

fn key_name(k: &str) -> String {
    k.trim_start_matches('-').replace('-', "_")
}

/// `NAME=VALUE` of `--set`: a value that parses as JSON (a number, `true`) is taken as such,
/// else as a string.
fn parse_set(s: &str) -> anyhow::Result<(String, Value)> {
    let (k, v) = s
        .split_once('=')
        .ok_or_else(|| anyhow!("--set '{s}': expected NAME=VALUE"))?;
    let value = serde_json::from_str::<Value>(v).unwrap_or_else(|_| Value::String(v.into()));
    Ok((key_name(k), value))
}

fn options_of(v: Option<&Value>, what: &str) -> anyhow::Result<BTreeMap<String, Value>> {
    match v {
        None | Some(Value::Null) => Ok(BTreeMap::new()),
        Some(Value::Object(m)) => Ok(m.iter().map(|(k, v)| (key_name(k), v.clone())).collect()),
        Some(_) => bail!("{what} must be an object of `aokit bake` options"),
    }
}

/// The shard of `--shard`, reading the index from the environment where only N is given.
pub fn parse_shard(s: &str) -> anyhow::Result<(usize, usize)> {
    let bad = || anyhow!("--shard '{s}': expected I/N (0 ≤ I < N) or N");
    let (i, n) = match s.split_once('/') {
        Some((i, n)) => (
            i.trim().parse::<usize>().map_err(|_| bad())?,
            n.trim().parse::<usize>().map_err(|_| bad())?,
        ),
        None => {
            let n = s.trim().parse::<usize>().map_err(|_| bad())?;
            (shard_index_from_env()?, n)
        }
    };
    if n == 0 || i >= n {
        bail!("--shard {i}/{n}: the index must be below the count (0 ≤ I < N)");
    }
    Ok((i, n))
}

fn shard_index_from_env() -> anyhow::Result<usize> {
    let read = |name: &str| -> anyhow::Result<Option<usize>> {
        match std::env::var(name) {
            Ok(v) => v
                .trim()
                .parse::<usize>()
                .map(Some)
                .map_err(|_| anyhow!("{name}='{v}' is not a shard index")),
            Err(_) => Ok(None),
        }
    };
    if let Some(i) = read("JOB_COMPLETION_INDEX")? {
        return Ok(i);
    }
    if let Some(i) = read("SLURM_ARRAY_TASK_ID")? {
        let min = read("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
        return i
            .checked_sub(min)
            .ok_or_else(|| anyhow!("SLURM_ARRAY_TASK_ID {i} is below SLURM_ARRAY_TASK_MIN {min}"));
    }
    bail!("--shard N needs the index from JOB_COMPLETION_INDEX or SLURM_ARRAY_TASK_ID (neither is set): give --shard I/N")
}

/// The assets of a manifest or folder, every asset's options checked as `aokit bake` would.
pub fn plan(
    input: &Path,
    output: &Path,
    sets: &[String],
    seed: Option<u64>,
    shard: Option<(usize, usize)>,
) -> anyhow::Result<Plan> {
    let sets: BTreeMap<String, Value> = sets
        .iter()
        .map(|s| parse_set(s))
        .collect::<anyhow::Result<_>>()?;
    let meta = std::fs::metadata(input)
        .map_err(|e| anyhow::Error::new(aokit::error::Error::io(input, &e)))?;
    let mut assets = if meta.is_dir() {
        folder_assets(input, output, &sets, seed.unwrap_or(0))?
    } else {
        manifest_assets(input, &sets, seed)?
    };
    check_outputs(&assets, input)?;
    for (k, a) in assets.iter().enumerate() {
        // The bake's own parser, on a dummy output folder: every error a manifest can hold
        // (an unknown option, a bad value, a missing required one) shows here, before work.
        let what = || format!("{}: asset {k} ({})", input.display(), a.input);
        let args = a.bake_args(Path::new("."), None).with_context(what)?;
        // The method's name and its parameters, as the bake will check them (no file read).
        let extra = aokit::method::Params::parse_list(&args.params).with_context(what)?;
        args.ao
            .params_for(&args.method, &extra)
            .with_context(what)?;
    }
    let total = assets.len();
    if let Some((i, n)) = shard {
        assets = assets
            .into_iter()
            .enumerate()
            .filter(|(k, _)| k % n == i)
            .map(|(_, a)| a)
            .collect();
    }
    Ok(Plan {
        assets,
        shard,
        total,
    })
}

fn manifest_assets(
    path: &Path,
    sets: &BTreeMap<String, Value>,
    seed: Option<u64>,
) -> anyhow::Result<Vec<Asset>> {
    let shown = path.display();
    let text = std::fs::read(path).map_err(|e| aokit::error::Error::io(path, &e))?;
    let root: Value = serde_json::from_slice(&text)
        .map_err(|e| anyhow!("{shown}: not a JSON batch manifest: {e}"))?;
    let version = root.get("aokit_batch").and_then(Value::as_u64);
    match version {
        Some(MANIFEST_VERSION) => {}
        Some(v) => bail!("{shown}: batch manifest version {v} is not supported (this aokit reads version {MANIFEST_VERSION})"),
        None => bail!("{shown}: not a batch manifest (it needs \"aokit_batch\": {MANIFEST_VERSION}); a folder of meshes can be given instead"),
    }
    let base = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
        .to_path_buf();
    let mut defaults = options_of(root.get("defaults"), &format!("{shown}: \"defaults\""))?;
    defaults.extend(sets.clone());
    let run_seed = match (seed, root.get("seed")) {
        (Some(s), _) => s,
        (None, None) => 0,
        (None, Some(v)) => v
            .as_u64()
            .ok_or_else(|| anyhow!("{shown}: \"seed\" must be a non-negative integer"))?,
    };
    let list = root
        .get("assets")
        .and_then(Value::as_array)
        .ok_or_else(|| anyhow!("{shown}: \"assets\" must be a list of inputs"))?;
    if list.is_empty() {
        bail!("{shown}: \"assets\" is empty");
    }
    let mut assets = Vec::with_capacity(list.len());
    for (k, entry) in list.iter().enumerate() {
        let what = format!("{shown}: asset {k}");
        let (input, output, own) = match entry {
            Value::String(s) => (s.clone(), None, BTreeMap::new()),
            Value::Object(m) => {
                let input = m
                    .get("input")
                    .and_then(Value::as_str)
                    .ok_or_else(|| anyhow!("{what}: needs \"input\", a path"))?
                    .to_string();
                let output = match m.get("output") {
                    None | Some(Value::Null) => None,
                    Some(Value::String(s)) => Some(s.clone()),
                    Some(_) => bail!("{what}: \"output\" must be a path"),
                };
                if let Some(k) = m
                    .keys()
                    .find(|k| !["input", "output", "options"].contains(&k.as_str()))
                {
                    bail!("{what}: unknown field \"{k}\" (an asset has input, output and options)");
                }
                (
                    input,
                    output,
                    options_of(m.get("options"), &format!("{what}: \"options\""))?,
                )
            }
            _ => bail!("{what}: expected a path or an object with \"input\""),
        };
        let mut options = defaults.clone();
        options.extend(own);
        let input_path = base.join(&input);
        let output = match output {
            Some(o) => relative_output(&o).map_err(|e| anyhow!("{what}: {e}"))?,
            None => default_output(&input_path, &output_folder_of(&input), &options),
        };
        assets.push(Asset {
            input,
            input_path,
            output,
            options,
            base: base.clone(),
            run_seed,
        });
    }
    Ok(assets)
}

fn folder_assets(
    dir: &Path,
    output: &Path,
    sets: &BTreeMap<String, Value>,
    run_seed: u64,
) -> anyhow::Result<Vec<Asset>> {
    let mut files = Vec::new();
    let skip = std::fs::canonicalize(output).ok();
    walk(dir, dir, skip.as_deref(), &mut files, 0)?;
    files.sort();
    if files.is_empty() {
        bail!(
            "{}: no .obj, .ply, .gltf or .glb file in this folder or below",
            dir.display()
        );
    }
    Ok(files
        .into_iter()
        .map(|rel| {
            let input_path = dir.join(&rel);
            let input = display_rel(&rel);
            Asset {
                output: default_output(&input_path, &input, sets),
                input,
                input_path,
                options: sets.clone(),
                base: dir.to_path_buf(),
                run_seed,
            }
        })
        .collect())
}

/// The mesh files under `dir`, relative to `root`; hidden entries, the output folder and
/// symbolic links to folders (which could loop) are skipped.
fn walk(
    root: &Path,
    dir: &Path,
    skip: Option<&Path>,
    out: &mut Vec<PathBuf>,
    depth: usize,
) -> anyhow::Result<()> {
    if depth > 64 {
        bail!("{}: folders nested over 64 deep", dir.display());
    }
    let entries =
        std::fs::read_dir(dir).map_err(|e| anyhow::Error::new(aokit::error::Error::io(dir, &e)))?;
    for e in entries {
        let e = e.map_err(|e| anyhow::Error::new(aokit::error::Error::io(dir, &e)))?;
        let path = e.path();
        if e.file_name().to_string_lossy().starts_with('.') {
            continue;
        }
        let ty = e
            .file_type()
            .map_err(|err| anyhow::Error::new(aokit::error::Error::io(&path, &err)))?;
        if ty.is_dir() {
            if skip.is_some() && std::fs::canonicalize(&path).ok().as_deref() == skip {
                continue;
            }
            walk(root, &path, skip, out, depth + 1)?;
        } else if (ty.is_file() || (ty.is_symlink() && path.is_file()))
            && matches!(
                aokit::mesh::io::Format::from_path(&path),
                Ok(aokit::mesh::io::Format::Obj
                    | aokit::mesh::io::Format::Ply
                    | aokit::mesh::io::Format::Gltf
                    | aokit::mesh::io::Format::Glb)
            )
        {
            out.push(path.strip_prefix(root).unwrap_or(&path).to_path_buf());
        }
    }
    Ok(())
}

/// A relative path with `/` separators, as summaries show it on every system.
fn display_rel(p: &Path) -> String {
    p.components()
        .filter_map(|c| match c {
            Component::Normal(s) => Some(s.to_string_lossy().into_owned()),
            _ => None,
        })
        .collect::<Vec<_>>()
        .join("/")
}

/// Where an input's default output goes, relative to the output folder: the input's own
/// relative path, or only its file name where the input is absolute or climbs out of the
/// manifest's folder (`../scans/a.ply`), which have no place inside the output folder.
fn output_folder_of(input: &str) -> String {
    let p = Path::new(input);
    if p.components()
        .all(|c| matches!(c, Component::Normal(_) | Component::CurDir))
    {
        display_rel(p)
    } else {
        p.file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default()
    }
}

/// An output named in a manifest: relative, inside the output folder.
fn relative_output(s: &str) -> anyhow::Result<String> {
    let p = Path::new(s);
    if p.components()
        .any(|c| !matches!(c, Component::Normal(_) | Component::CurDir))
        || s.is_empty()
    {
        bail!("\"output\" '{s}' must be a relative path inside the output folder (no '..', not absolute)");
    }
    Ok(display_rel(p))
}

/// `REL/STEM.ao.EXT`, EXT by the input's format and whether a texture is baked.
fn default_output(input: &Path, rel: &str, options: &BTreeMap<String, Value>) -> String {
    let gltf = matches!(
        aokit::mesh::io::Format::from_path(input),
        Ok(aokit::mesh::io::Format::Gltf | aokit::mesh::io::Format::Glb)
    );
    let texture = options.get("texture").is_some_and(|v| !v.is_null());
    let ext = match (gltf, texture) {
        (true, _) => "glb",
        (false, true) => "png",
        (false, false) => "ply",
    };
    let rel = Path::new(rel);
    let stem = rel
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    display_rel(&rel.with_file_name(format!("{stem}.ao.{ext}")))
}

/// Two assets writing one file (names compared without case, as some file systems do) fail
/// the run before any work.
fn check_outputs(assets: &[Asset], input: &Path) -> anyhow::Result<()> {
    let mut seen: HashMap<String, &Asset> = HashMap::new();
    for a in assets {
        if let Some(other) = seen.insert(a.output.to_lowercase(), a) {
            bail!(
                "{}: assets '{}' and '{}' would both write '{}': give one an \"output\"",
                input.display(),
                other.input,
                a.input,
                a.output
            );
        }
    }
    Ok(())
}

impl Asset {
    fn method(&self) -> String {
        self.options
            .get("method")
            .and_then(Value::as_str)
            .unwrap_or("reference")
            .to_string()
    }

    /// The `aokit bake` command line of this asset (after `aokit bake`).
    fn argv(&self, outdir: &Path, seed: Option<u64>) -> anyhow::Result<Vec<String>> {
        let mut argv = vec![
            "aokit".to_string(),
            "bake".into(),
            self.input_path.display().to_string(),
            "-o".into(),
            outdir.join(&self.output).display().to_string(),
            "--quiet".into(),
        ];
        for (k, v) in &self.options {
            if let Some((_, why)) = REFUSED.iter().find(|(r, _)| r == k) {
                bail!("option '{k}' is not for a batch: {why}");
            }
            let flag = format!("--{}", k.replace('_', "-"));
            let text = match v {
                Value::Bool(true) => {
                    argv.push(flag);
                    continue;
                }
                Value::Bool(false) | Value::Null => continue,
                Value::String(s) => s.clone(),
                Value::Number(n) => n.to_string(),
                Value::Array(items) => items
                    .iter()
                    .map(|i| match i {
                        Value::String(s) => s.clone(),
                        other => other.to_string(),
                    })
                    .collect::<Vec<_>>()
                    .join(","),
                Value::Object(_) => bail!("option '{k}' must be a value, not an object"),
            };
            let text = match k.as_str() {
                "environment" | "model" => self.base.join(text).display().to_string(),
                _ => text,
            };
            argv.push(format!("{flag}={text}"));
        }
        if let (Some(s), false) = (seed, self.options.contains_key("seed")) {
            argv.push(format!("--seed={s}"));
        }
        Ok(argv)
    }

    /// The asset's options parsed by `aokit bake`'s own parser.
    fn bake_args(&self, outdir: &Path, seed: Option<u64>) -> anyhow::Result<BakeArgs> {
        let argv = self.argv(outdir, seed)?;
        match crate::Cli::try_parse_args(&argv) {
            Ok(crate::Cli {
                allow_outside_root: true,
                ..
            }) => bail!(
                "allow_outside_root is an option of the whole batch (aokit batch --allow-outside-root), not of one asset"
            ),
            Ok(crate::Cli {
                command: crate::Command::Bake(b),
                ..
            }) => Ok(b),
            Ok(_) => unreachable!("the command line starts with `bake`"),
            Err(e) => bail!("{}", crate::clap_message(&e)),
        }
    }

    /// The seed of this asset: its options' `seed`, else one derived from the input's bytes
    /// and the run's seed (None where the method has no seed).
    fn seed(&self, input_hash: &blake3::Hash) -> Option<u64> {
        if let Some(s) = self.options.get("seed").and_then(Value::as_u64) {
            return Some(s);
        }
        let declares = aokit::registry::info(&self.method())
            .map(|m| m.declares("seed"))
            .unwrap_or(false);
        declares.then(|| {
            let mut h = blake3::Hasher::new();
            h.update(b"aokit batch seed");
            h.update(&self.run_seed.to_le_bytes());
            h.update(input_hash.as_bytes());
            let b = h.finalize();
            // 53 bits: the seed stays exact as a JSON number in every reader (JavaScript,
            // Python's json, jq all read integers as doubles or at least as exactly).
            u64::from_le_bytes(b.as_bytes()[..8].try_into().unwrap()) >> 11
        })
    }

    /// The asset as JSON, for a remote task ([`Asset::from_json`]).
    pub fn to_json(&self) -> Value {
        json!({
            "input": self.input,
            "input_path": self.input_path.display().to_string(),
            "output": self.output,
            "options": self.options,
            "base": self.base.display().to_string(),
            "run_seed": self.run_seed,
        })
    }

    pub fn from_json(v: &Value) -> anyhow::Result<Asset> {
        let s = |k: &str| {
            v.get(k)
                .and_then(Value::as_str)
                .map(str::to_string)
                .ok_or_else(|| anyhow!("batch asset: \"{k}\" missing"))
        };
        Ok(Asset {
            input: s("input")?,
            input_path: s("input_path")?.into(),
            output: s("output")?,
            options: options_of(v.get("options"), "batch asset: \"options\"")?,
            base: s("base")?.into(),
            run_seed: v
                .get("run_seed")
                .and_then(Value::as_u64)
                .ok_or_else(|| anyhow!("batch asset: \"run_seed\" missing"))?,
        })
    }
}

impl Plan {
    /// The plan as JSON, for a driver that hands its assets to remote tasks.
    pub fn to_json(&self) -> Value {
        json!({
            "assets": self.assets.iter().map(Asset::to_json).collect::<Vec<_>>(),
            "shard": self.shard.map(|(i, n)| [i, n]),
            "total": self.total,
        })
    }

    pub fn from_json(v: &Value) -> anyhow::Result<Plan> {
        let assets = v
            .get("assets")
            .and_then(Value::as_array)
            .ok_or_else(|| anyhow!("batch plan: \"assets\" missing"))?
            .iter()
            .map(Asset::from_json)
            .collect::<anyhow::Result<_>>()?;
        let shard = match v.get("shard").and_then(Value::as_array) {
            Some(a) if a.len() == 2 => Some((
                a[0].as_u64().unwrap_or(0) as usize,
                a[1].as_u64().unwrap_or(1) as usize,
            )),
            _ => None,
        };
        Ok(Plan {
            assets,
            shard,
            total: v.get("total").and_then(Value::as_u64).unwrap_or(0) as usize,
        })
    }
}

impl AssetResult {
    pub fn to_json(&self) -> Value {
        json!({
            "status": self.status.name(),
            "error": self.error,
            "seed": self.seed,
            "input_blake3": self.input_blake3,
            "output_blake3": self.output_blake3,
        })
    }

    pub fn from_json(v: &Value) -> anyhow::Result<AssetResult> {
        let text = |k: &str| v.get(k).and_then(Value::as_str).map(str::to_string);
        let status = match text("status").as_deref() {
            Some("baked") => Status::Baked,
            Some("current") => Status::Current,
            Some("failed") => Status::Failed,
            other => bail!("batch result: unknown status {other:?}"),
        };
        Ok(AssetResult {
            status,
            error: text("error"),
            seed: v.get("seed").and_then(Value::as_u64),
            input_blake3: text("input_blake3"),
            output_blake3: text("output_blake3"),
        })
    }
}

/// The BLAKE3 of a file and of the files it references (a .gltf's buffers and images, a scene
/// file's meshes), so that an edit to any of them makes the output stale.
fn input_hash(path: &Path, root: &ReferenceRoot) -> anyhow::Result<blake3::Hash> {
    let mut h = blake3::Hasher::new();
    hash_with_references(path, root, &mut h, 0)?;
    Ok(h.finalize())
}

fn hash_with_references(
    path: &Path,
    reference_root: &ReferenceRoot,
    h: &mut blake3::Hasher,
    depth: usize,
) -> anyhow::Result<()> {
    let io = |e: std::io::Error| anyhow::Error::new(aokit::error::Error::io(path, &e));
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let json = matches!(ext.as_deref(), Some("gltf") | Some("json"));
    if !json {
        // Meshes are streamed: a scan of gigabytes is hashed without being held in memory.
        let mut file = std::fs::File::open(path).map_err(io)?;
        h.update(&file.metadata().map_err(io)?.len().to_le_bytes());
        h.update_reader(&mut file).map_err(io)?;
        return Ok(());
    }
    let bytes = std::fs::read(path).map_err(io)?;
    h.update(&(bytes.len() as u64).to_le_bytes());
    h.update(&bytes);
    if depth > 4 {
        return Ok(());
    }
    let Ok(doc) = serde_json::from_slice::<Value>(&bytes) else {
        return Ok(()); // the bake reports the malformed file
    };
    let listed = |list: &str, key: &str| -> Vec<String> {
        doc.get(list)
            .and_then(Value::as_array)
            .map(|a| {
                a.iter()
                    .filter_map(|e| e.get(key).and_then(Value::as_str))
                    .map(str::to_string)
                    .collect()
            })
            .unwrap_or_default()
    };
    let dir = path.parent().unwrap_or(Path::new("."));
    let root = reference_root;
    // A glTF's buffers and images as its loader resolves their URIs (data URIs are in the
    // bytes already hashed), only those inside `root` (the others are the bake's error to
    // report, and are never read); a scene file's meshes as plain paths.
    let gltf_files = [listed("buffers", "uri"), listed("images", "uri")]
        .concat()
        .into_iter()
        .filter(|u| !u.starts_with("data:"))
        .map(|u| {
            let p = aokit::mesh::io::gltf_uri_file(&u, dir, root);
            (u, p)
        });
    let scene_files = listed("objects", "mesh").into_iter().map(|m| {
        let p = Some(dir.join(&m));
        (m, p)
    });
    for (named, p) in gltf_files.chain(scene_files) {
        // A missing reference is the bake's error to report; the hash notes the absence.
        if let Some(p) = p.filter(|p| p.is_file()) {
            hash_with_references(&p, root, h, depth + 1)?;
        } else {
            h.update(b"missing:");
            h.update(named.as_bytes());
        }
    }
    Ok(())
}

fn file_hash(path: &Path) -> Option<blake3::Hash> {
    std::fs::read(path).ok().map(|b| blake3::hash(&b))
}

fn stamp_path(outdir: &Path, output: &str) -> PathBuf {
    outdir.join(".aokit-batch").join(format!("{output}.json"))
}

/// Bakes one asset into `outdir` (or finds its output current), never failing the caller: an
/// asset's error, even a panic, is its result.
pub fn run_asset(asset: &Asset, outdir: &Path, force: bool) -> AssetResult {
    let mut result = AssetResult {
        status: Status::Failed,
        error: None,
        seed: None,
        input_blake3: None,
        output_blake3: None,
    };
    let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        bake_asset(asset, outdir, force, &mut result)
    }));
    let error = match outcome {
        Ok(Ok(status)) => {
            result.status = status;
            return result;
        }
        Ok(Err(e)) => format!("{e:#}"),
        Err(_) => format!(
            "internal error (a bug in aokit, please report it): {}",
            crate::last_panic()
        ),
    };
    // The summary names files as the manifest does, wherever the run was started: the same
    // bytes from the CLI and from remote tasks that see the inputs under other paths.
    let mut error = error.replace(&asset.input_path.display().to_string(), &asset.input);
    if asset.base != Path::new(".") {
        error = error.replace(&format!("{}/", asset.base.display()), "");
    }
    // No output may disagree with its input: a stale one from an earlier run goes.
    let _ = std::fs::remove_file(outdir.join(&asset.output));
    let _ = std::fs::remove_file(stamp_path(outdir, &asset.output));
    result.error = Some(error);
    result.output_blake3 = None;
    result
}

fn bake_asset(
    asset: &Asset,
    outdir: &Path,
    force: bool,
    result: &mut AssetResult,
) -> anyhow::Result<Status> {
    // A batch's assets refer only to files inside its input folder (the manifest's or the
    // folder given), unless --allow-outside-root.
    let root = if crate::common::outside_root_allowed() {
        aokit::mesh::io::ReferenceRoot::Anywhere
    } else {
        aokit::mesh::io::ReferenceRoot::Folder(asset.base.clone())
    };
    crate::common::set_reference_root(root.clone());
    let hash = input_hash(&asset.input_path, &root)?;
    result.input_blake3 = Some(hash.to_hex().to_string());
    let seed = asset.seed(&hash);
    result.seed = seed;
    let args = asset.bake_args(outdir, seed)?;
    let key = {
        let mut h = blake3::Hasher::new();
        h.update(env!("CARGO_PKG_VERSION").as_bytes());
        h.update(hash.as_bytes());
        h.update(
            json!({"output": asset.output, "options": asset.options, "seed": seed})
                .to_string()
                .as_bytes(),
        );
        h.finalize().to_hex().to_string()
    };
    let output = outdir.join(&asset.output);
    let stamp = stamp_path(outdir, &asset.output);
    if !force {
        let recorded = std::fs::read(&stamp)
            .ok()
            .and_then(|b| serde_json::from_slice::<Value>(&b).ok());
        if let Some(r) = recorded {
            let out_hash = r.get("output_blake3").and_then(Value::as_str);
            if r.get("key").and_then(Value::as_str) == Some(key.as_str())
                && out_hash.is_some()
                && file_hash(&output)
                    .map(|h| h.to_hex().to_string())
                    .as_deref()
                    == out_hash
            {
                result.output_blake3 = out_hash.map(str::to_string);
                return Ok(Status::Current);
            }
        }
    }
    for dir in [output.parent(), stamp.parent()].into_iter().flatten() {
        std::fs::create_dir_all(dir)
            .map_err(|e| anyhow::Error::new(aokit::error::Error::io(dir, &e)))?;
    }
    // Any stamp goes first: a bake that dies half-way leaves no stamp claiming the old output.
    let _ = std::fs::remove_file(&stamp);
    crate::common::set_load_budget(args.ao.max_memory);
    crate::bake::run(args)?;
    let out_hash = file_hash(&output)
        .ok_or_else(|| anyhow!("{}: the bake wrote no file", output.display()))?
        .to_hex()
        .to_string();
    aokit::mesh::io::write_atomic(&stamp, |w| {
        w.write_all(
            json!({"key": key, "output_blake3": out_hash})
                .to_string()
                .as_bytes(),
        )
    })?;
    result.output_blake3 = Some(out_hash);
    Ok(Status::Baked)
}

/// The summary of a run, as written to `summary.json`.
pub fn summary(plan: &Plan, results: &[AssetResult]) -> Value {
    let assets: Vec<Value> = plan
        .assets
        .iter()
        .zip(results)
        .map(|(a, r)| {
            json!({
                "input": a.input,
                "output": a.output,
                "options": a.options,
                "seed": r.seed,
                "status": r.status.name(),
                "error": r.error,
                "input_blake3": r.input_blake3,
                "output_blake3": r.output_blake3,
            })
        })
        .collect();
    let count = |s: Status| results.iter().filter(|r| r.status == s).count();
    let mut m = Map::new();
    m.insert("aokit_batch_summary".into(), 1.into());
    m.insert("aokit_version".into(), env!("CARGO_PKG_VERSION").into());
    m.insert(
        "shard".into(),
        match plan.shard {
            Some((i, n)) => json!({"index": i, "count": n}),
            None => Value::Null,
        },
    );
    m.insert("assets_in_run".into(), plan.total.into());
    m.insert("baked".into(), count(Status::Baked).into());
    m.insert("current".into(), count(Status::Current).into());
    m.insert("failed".into(), count(Status::Failed).into());
    m.insert("assets".into(), assets.into());
    Value::Object(m)
}

/// The summary's file name: `summary.json`, or `summary.shard-I-of-N.json`.
pub fn summary_name(shard: Option<(usize, usize)>) -> String {
    match shard {
        Some((i, n)) => format!("summary.shard-{i}-of-{n}.json"),
        None => "summary.json".into(),
    }
}

/// Writes the summary into `outdir`; returns its path.
pub fn write_summary(
    plan: &Plan,
    results: &[AssetResult],
    outdir: &Path,
) -> anyhow::Result<PathBuf> {
    let path = outdir.join(summary_name(plan.shard));
    let text = serde_json::to_string_pretty(&summary(plan, results))? + "\n";
    aokit::mesh::io::write_atomic(&path, |w| w.write_all(text.as_bytes()))?;
    Ok(path)
}

pub fn run(a: BatchArgs) -> anyhow::Result<()> {
    crate::common::setup_threads(a.threads)?;
    let shard = a.shard.as_deref().map(parse_shard).transpose()?;
    let plan = plan(&a.input, &a.output, &a.set, a.seed, shard)?;
    std::fs::create_dir_all(&a.output).map_err(|e| aokit::error::Error::io(&a.output, &e))?;
    let pb = crate::common::progress_bar(plan.assets.len() as u64, "assets", a.quiet);
    let mut results = Vec::with_capacity(plan.assets.len());
    for asset in &plan.assets {
        pb.set_message(asset.input.clone());
        let t = std::time::Instant::now();
        let r = run_asset(asset, &a.output, a.force);
        if !a.quiet {
            let line = match (&r.status, &r.error) {
                (Status::Failed, Some(e)) => format!("{}: failed: {e}", asset.input),
                (s, _) => format!(
                    "{}: {} → {} ({:.2} s)",
                    asset.input,
                    s.name(),
                    asset.output,
                    t.elapsed().as_secs_f64()
                ),
            };
            pb.suspend(|| eprintln!("{line}"));
        }
        pb.inc(1);
        results.push(r);
    }
    pb.finish_and_clear();
    let path = write_summary(&plan, &results, &a.output)?;
    if a.json {
        println!("{}", summary(&plan, &results));
    }
    let failed = results
        .iter()
        .filter(|r| r.status == Status::Failed)
        .count();
    if !a.quiet {
        let count = |s: Status| results.iter().filter(|r| r.status == s).count();
        eprintln!(
            "{} asset(s): {} baked, {} current, {failed} failed; wrote {}",
            results.len(),
            count(Status::Baked),
            count(Status::Current),
            path.display()
        );
    }
    if failed > 0 {
        bail!(
            "{failed} of {} asset(s) failed (their errors are in {})",
            results.len(),
            path.display()
        );
    }
    Ok(())
}
