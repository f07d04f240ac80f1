//! `aokit bench`: benchmarks of the methods and the ray queries, one file per subcommand
//! (the ray file shared with a peer is described in `rays.rs`; see `bench/`).

mod build;
mod discs;
mod rays;
mod screen;

#[derive(clap::Subcommand, Debug)]
pub enum BenchCommand {
    /// The conformance matrix: every method on every receiver kind it declares, on a corpus of
    /// asset classes, against the reference; an error (exit 2) when a cell fails.
    Conformance(crate::conformance::ConformanceArgs),
    /// Per-frame time of the disc method on a mesh deforming every frame (update + solve).
    Discs(discs::DiscsArgs),
    /// Time of the disc method against element count (bumpy spheres), hierarchy and brute force.
    DiscsScaling(discs::DiscsScalingArgs),
    /// Per-frame time of image-space methods on a view: the G-buffer alone, then each row as a
    /// whole frame (`ms`, its own G-buffer included) and as its pass alone on G-buffers rendered
    /// beforehand (`pass_ms`, what a renderer's frame adds); prints JSON lines.
    Screen(screen::ScreenArgs),
    /// Write the AO rays of a mesh: `per-vertex` cosine rays from every used vertex.
    Rays(rays::RaysArgs),
    /// Time the BVH build of a mesh and of `duplicates` coincident copies of its first
    /// triangle (the degenerate input that used to make the build quadratic); prints JSON.
    Build(build::BuildArgs),
    /// Build the BVH and answer every ray of a ray file with an any-hit query; prints JSON.
    Trace(rays::TraceArgs),
}

pub fn run(c: BenchCommand) -> anyhow::Result<()> {
    match c {
        BenchCommand::Conformance(a) => crate::conformance::run(a),
        BenchCommand::Discs(a) => discs::discs(a),
        BenchCommand::DiscsScaling(a) => discs::discs_scaling(a),
        BenchCommand::Screen(a) => screen::run(a),
        BenchCommand::Rays(a) => rays::rays(a),
        BenchCommand::Build(a) => build::run(a),
        BenchCommand::Trace(a) => rays::trace(a),
    }
}
