//! The `aokit` command as a library: every subcommand, for the binary and for bindings (the
//! Python package runs bakes, comparisons and batches through these same functions, so its
//! values are the command's).
//!
//! Errors print one line naming the file and the problem and exit with code 2.

pub mod animated;
pub mod bake;
pub mod batch;
pub mod bench;
pub mod common;
pub mod compare;
pub mod conformance;
pub mod demo;
pub mod indirect;
pub mod info;
pub mod precompute;
pub mod render;
pub mod report;
pub mod texture;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "aokit",
    version,
    about = "Ambient occlusion for triangle meshes (visibility: 1 = open, 0 = blocked)"
)]
pub(crate) struct Cli {
    #[command(subcommand)]
    command: Command,
    /// Read files an input refers to (glTF buffers and images, a scene file's meshes) wherever
    /// they are. Without it they must lie inside the folder above the input's own (a batch: its
    /// input folder); an untrusted asset cannot read /etc/hostname.
    #[arg(long, global = true)]
    allow_outside_root: bool,
}

#[derive(Subcommand)]
pub(crate) enum Command {
    /// Compute per-vertex AO into a PLY or glTF file, or (with --texture) an AO texture into a
    /// PNG or a GLB's occlusionTexture.
    Bake(bake::BakeArgs),
    /// Bake many assets: a manifest's or a folder's, each with its options, into one folder with
    /// a summary.json; outputs that are current are skipped, a failing asset does not stop the
    /// rest, and --shard splits the run across machines.
    Batch(batch::BatchArgs),
    /// Render per-pixel AO of a camera view to a greyscale PNG.
    Render(render::RenderArgs),
    /// Bake and render the embedded default scene (a scanned bunny on a ground plane).
    Demo(demo::DemoArgs),
    /// Compare methods with a high-sample reference on the same vertices.
    Compare(compare::CompareArgs),
    /// Per-vertex radiance with bounces of indirect light from the disc hierarchy (Bunnell).
    Indirect(indirect::IndirectArgs),
    /// Train a pose → AO model (linear or clustered) on a skinned glTF character.
    Train(animated::TrainArgs),
    /// Precompute one rigid occluder's AO field or proximity grid into a file.
    Precompute(precompute::PrecomputeArgs),
    /// Run every method on a fixed suite against the reference: Table 1 measured, pictures,
    /// plots, results.json and an HTML page.
    Report(report::ReportArgs),
    /// What a mesh, scene or character file holds: sizes, bounds, up axis, parts, UV tiles,
    /// and for glTF materials, UV sets, skins and clips.
    Info(info::InfoArgs),
    /// List the registered methods and their parameters.
    Methods,
    /// Benchmarks for ray queries (see BENCHMARKS.md).
    #[command(subcommand)]
    Bench(bench::BenchCommand),
}

fn run() -> anyhow::Result<()> {
    // Help and version as clap prints them; a usage error as one line, the first of clap's
    // (its problem; the usage and tips follow in `--help`), with exit code 2 like every
    // other bad input.
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e)
            if !e.use_stderr()
                || e.kind() == clap::error::ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand =>
        {
            e.exit()
        }
        Err(e) => anyhow::bail!("{} (see --help)", clap_message(&e)),
    };
    dispatch(cli)
}

/// Runs one command line (its first item is the program's name) in this process, as the
/// binary would, but with clap's messages as errors (their first line) instead of an exit:
/// what bindings call. Output files, stdout and stderr are the command's.
pub fn run_args(argv: &[String]) -> anyhow::Result<()> {
    dispatch(Cli::try_parse_args(argv).map_err(|e| anyhow::anyhow!("{}", clap_message(&e)))?)
}

/// The first line of a clap error, which holds the problem (the rest is usage and tips).
pub(crate) fn clap_message(e: &clap::Error) -> String {
    let text = e.to_string();
    text.lines()
        .next()
        .unwrap_or("")
        .trim_start_matches("error: ")
        .to_string()
}

fn dispatch(cli: Cli) -> anyhow::Result<()> {
    // A deliberate panic on a worker thread, where the methods run: aokit has no known panic
    // left, and the test of the panic hook's one line needs one.
    if std::env::var_os("AOKIT_PANIC_TEST").is_some() {
        rayon::scope(|s| s.spawn(|_| panic!("AOKIT_PANIC_TEST is set")));
    }
    if cli.allow_outside_root {
        common::set_reference_root(aokit::mesh::io::ReferenceRoot::Anywhere);
    }
    common::set_load_budget(match &cli.command {
        Command::Bake(a) => a.ao.max_memory,
        Command::Render(a) => a.ao.max_memory,
        Command::Demo(a) => a.ao.max_memory,
        Command::Compare(a) => a.max_memory,
        _ => None,
    });
    match cli.command {
        Command::Bake(a) => bake::run(a),
        Command::Batch(a) => batch::run(a),
        Command::Render(a) => render::run(a),
        Command::Demo(a) => demo::run(a),
        Command::Compare(a) => compare::run(a),
        Command::Indirect(a) => indirect::run(a),
        Command::Precompute(a) => precompute::run(a),
        Command::Train(a) => animated::train(a),
        Command::Report(a) => report::run(a),
        Command::Info(a) => info::run(a),
        Command::Methods => {
            for m in aokit::registry::methods() {
                println!("{} — {}\n  {}", m.name, m.title, m.paper);
                for p in m.params {
                    println!("  {}={}  {}{}", p.name, p.default, p.help, p.qualifiers());
                }
                let presets: Vec<String> = m
                    .presets
                    .iter()
                    .map(|p| {
                        let star = if p.compare { "*" } else { "" };
                        format!("{}{star} ({})", p.name, p.params)
                    })
                    .collect();
                println!(
                    "  presets (* = compared by default): {}",
                    presets.join(", ")
                );
                let c = &m.conformance;
                let tolerances: Vec<String> = [
                    ("vertices", c.vertices),
                    ("points", c.points),
                    ("pixels", c.pixels),
                ]
                .iter()
                .filter_map(|(k, t)| t.map(|t| format!("{k} {t}")))
                .collect();
                println!(
                    "  accuracy (RMSE against the reference on the conformance corpus, `aokit bench conformance`): {}",
                    tolerances.join(", ")
                );
                for l in c.limits {
                    println!(
                        "  known limit: {} ({}, RMSE {}): {}",
                        l.class,
                        aokit::eval::conformance::kind_name(l.receivers),
                        l.rmse,
                        l.why
                    );
                }
            }
            for m in aokit::animated::MODELS {
                println!("{} (pose model, `aokit train`) — {}", m.name, m.help);
                for p in m.params {
                    println!("  {}={}  {}{}", p.name, p.default, p.help, p.qualifiers());
                }
            }
            Ok(())
        }
        Command::Bench(c) => bench::run(c),
    }
}

impl Cli {
    /// Parses a command line (its first item is the program's name).
    pub(crate) fn try_parse_args(argv: &[String]) -> Result<Cli, clap::Error> {
        Cli::try_parse_from(argv)
    }
}

/// The message of the last panic caught, for a report that goes on (a batch's asset).
pub(crate) fn last_panic() -> String {
    PANIC
        .lock()
        .ok()
        .and_then(|p| p.clone())
        .unwrap_or_else(|| "unknown panic".into())
}

/// The message of the last panic, kept by the panic hook for `main` to print as one line.
static PANIC: std::sync::Mutex<Option<String>> = std::sync::Mutex::new(None);

/// The command line's entry point: runs the command of `std::env::args`, prints errors as one
/// line, and returns the exit status (2 for an error, 101 for a bug, 141 for a closed pipe).
pub fn main() -> ExitCode {
    // A panic is a bug, but the user still gets one line, not the runtime's three; the readers
    // catch parsers' panics themselves and turn them into format errors, silently.
    std::panic::set_hook(Box::new(|info| {
        let what = info
            .payload()
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| info.payload().downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "unknown panic".into());
        let at = info
            .location()
            .map(|l| format!(" at {}:{}", l.file(), l.line()))
            .unwrap_or_default();
        if let Ok(mut p) = PANIC.lock() {
            *p = Some(format!("{what}{at}"));
        }
    }));
    // Ctrl-C or a termination request: remove the temporary files being written, so an
    // interrupted bake leaves neither a partial output nor a `.NAME.tmpPID` behind.
    let _ = ctrlc::set_handler(|| {
        aokit::mesh::io::remove_temporaries();
        std::process::exit(130);
    });
    match std::panic::catch_unwind(run) {
        Ok(Ok(())) => ExitCode::SUCCESS,
        Ok(Err(e)) => {
            eprintln!("aokit: error: {e:#}");
            ExitCode::from(2)
        }
        Err(_) => {
            aokit::mesh::io::remove_temporaries();
            let what = PANIC
                .lock()
                .ok()
                .and_then(|p| p.clone())
                .unwrap_or_else(|| "unknown panic".into());
            // `println!` panics when the reader of a pipe has gone (`aokit methods | head`):
            // not a bug, and nothing more to say. Quiet, with the status of a process that
            // SIGPIPE ended (128 + 13), as C tools in a pipeline give.
            if what.starts_with("failed printing to stdout") && what.contains("Broken pipe") {
                return ExitCode::from(141);
            }
            eprintln!("aokit: error: internal error (a bug in aokit, please report it): {what}");
            ExitCode::from(101)
        }
    }
}
