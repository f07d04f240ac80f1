//! `aokit precompute`: one rigid occluder's precomputed data (an AO field or a proximity grid)
//! into a versioned file that scene files name under `precomputed`.

use crate::common;
use aokit::method::Params;
use std::path::PathBuf;
use std::time::Instant;

#[derive(clap::Args, Debug)]
pub struct PrecomputeArgs {
    /// The method whose data to precompute: fields or grid.
    pub method: String,
    /// The occluder's mesh (.obj, .ply, .gltf, .glb), in its own frame: a scene file places it.
    pub input: PathBuf,
    /// The file to write.
    #[arg(long, short)]
    pub output: PathBuf,
    /// A named parameter set of the method (see `aokit methods`); `--params` override it.
    #[arg(long)]
    pub preset: Option<String>,
    /// Build parameters, `name=value,...` (resolution, bits, ...).
    #[arg(long, default_value = "")]
    pub params: String,
    #[arg(long)]
    pub threads: Option<usize>,
    #[arg(long, short)]
    pub quiet: bool,
}

pub fn run(a: PrecomputeArgs) -> anyhow::Result<()> {
    common::setup_threads(a.threads)?;
    aokit::mesh::io::check_output_is_not_input(&a.output, &[&a.input])?;
    // Only fields and grid precompute: an unknown name is told so, not given every method.
    if !matches!(a.method.as_str(), "fields" | "grid") {
        anyhow::bail!(
            "cannot precompute for '{}': only fields and grid have precomputed occluder data",
            a.method
        );
    }
    let info = aokit::registry::info(&a.method)?;
    let mut params = Params::new();
    if let Some(name) = &a.preset {
        params.extend(&info.preset(name)?);
    }
    params.extend(&Params::parse_list(&a.params)?);
    let method = aokit::registry::create(&a.method, &params)?;
    let (scene, _) = common::load(&a.input, a.quiet)?;
    let mesh = scene.world_mesh();
    if mesh.triangles.is_empty() {
        anyhow::bail!("{}: no triangles to precompute", a.input.display());
    }
    let t = Instant::now();
    let file = method.occluder_file(&mesh)?.ok_or_else(|| {
        anyhow::anyhow!(
            "method '{}' has no precomputed occluder data (fields and grid do)",
            a.method
        )
    })?;
    let seconds = t.elapsed().as_secs_f64();
    file.write(&a.output)?;
    let bytes = std::fs::metadata(&a.output)
        .map_err(|e| aokit::Error::io(&a.output, &e))?
        .len();
    let params: Vec<String> = file
        .params
        .iter()
        .map(|(k, v)| format!("{k}={v}"))
        .collect();
    println!(
        "{}: {} {} precomputed in {seconds:.3} s; wrote {}: {bytes} bytes ({} bytes of values)",
        a.input.display(),
        a.method,
        params.join(" "),
        a.output.display(),
        file.payload_bytes()
    );
    Ok(())
}
