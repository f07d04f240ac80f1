//! `aokit bake`: per-vertex AO into PLY or glTF.

use crate::common::{self, AoOptions};
use aokit::mesh::io::{write_gltf, write_ply_as, Quantity};
use aokit::method::{FrameSequence, Params, Receivers};
use aokit::registry;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(clap::Args, Debug)]
pub struct BakeArgs {
    /// Input mesh (.obj, .ply, .gltf, .glb).
    pub input: PathBuf,
    /// Output: .ply (float visibility, linear, + grey vertex colours, sRGB) or .glb/.gltf
    /// (COLOR_0, linear). From a glTF input, the glTF output keeps the input's whole document
    /// (nodes, materials, skins, animations) with the AO added per primitive.
    #[arg(short, long)]
    pub output: PathBuf,
    /// glTF from glTF: the vertex attribute that receives the AO (COLOR_n, or a name starting
    /// with `_`). Default: COLOR_0 where a primitive has none, else _AO.
    #[arg(long, value_name = "NAME")]
    pub attribute: Option<String>,
    /// glTF from glTF: write one static mesh in world space instead of keeping the input's
    /// document (with --clip, the posed mesh is always written that way).
    #[arg(long)]
    pub flatten: bool,
    /// Method to run (see `aokit methods`).
    #[arg(long, default_value = "reference")]
    pub method: String,
    /// Extra method parameters, `name=value,...`.
    #[arg(long, default_value = "")]
    pub params: String,
    /// Print one JSON line with the figures on stdout (one per frame with --frames).
    #[arg(long)]
    pub json: bool,
    /// For an animated scene file: bake N frames spread evenly over its animation (both ends
    /// included) into OUT.000.ply, OUT.001.ply, … (the output's stem, the frame number, its
    /// extension); one method object sees every frame, so rigid occluders are precomputed once.
    #[arg(long)]
    pub frames: Option<u32>,
    /// The input is a skinned glTF character: bake its pose in this clip at --time (seconds from
    /// the clip's start), or --frames N poses over the clip, as the posed mesh with its AO.
    #[arg(long)]
    pub clip: Option<String>,
    /// With --clip: the visibility from this trained pose model (`aokit train`) instead of
    /// running --method on the posed mesh (the options of a method are then refused).
    #[arg(long, requires = "clip", conflicts_with_all = ["method", "params", "preset", "samples", "seed", "max_distance", "environment"])]
    pub model: Option<PathBuf>,
    #[command(flatten)]
    pub texture: crate::texture::TextureArgs,
    #[command(flatten)]
    pub ao: AoOptions,
}

/// The output writers by extension, checked before any work is done.
#[derive(Clone, Copy)]
enum OutputKind {
    Ply,
    Gltf,
}

fn output_kind(path: &Path) -> anyhow::Result<OutputKind> {
    match path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .as_deref()
    {
        Some("ply") => Ok(OutputKind::Ply),
        Some("glb") | Some("gltf") => Ok(OutputKind::Gltf),
        Some("png") => anyhow::bail!(
            "{}: a per-vertex bake writes .ply, .glb or .gltf; for an AO texture in the mesh's UVs add --texture SIZE, for a picture of the mesh use `aokit render`",
            path.display()
        ),
        _ => anyhow::bail!(
            "{}: unknown output extension (expected .ply, .glb or .gltf)",
            path.display()
        ),
    }
}

pub fn run(a: BakeArgs) -> anyhow::Result<()> {
    aokit::mesh::io::check_output_is_not_input(&a.output, &[&a.input])?;
    if a.texture.texture.is_some() {
        return crate::texture::run(&crate::texture::TextureJob {
            input: &a.input,
            output: &a.output,
            method: &a.method,
            params: &a.params,
            json: a.json,
            texture: &a.texture,
            ao: &a.ao,
        });
    }
    a.texture.reject_without_texture()?;
    a.ao.setup_threads()?;
    let kind = output_kind(&a.output)?;
    let keep = keeps_document(&a, kind)?;
    if a.clip.is_some() {
        return bake_character(&a, kind);
    }
    let params =
        a.ao.params_for(&a.method, &Params::parse_list(&a.params)?)?;
    let method = registry::create(&a.method, &params)?;
    if !method
        .info()
        .receivers
        .contains(&aokit::method::ReceiverKind::Vertices)
    {
        anyhow::bail!(
            "method '{}' works per pixel (image space): use `aokit render` or `aokit compare --view`",
            a.method
        );
    }
    if a.frames.is_some() && a.ao.time != 0.0 {
        anyhow::bail!("--frames and --time exclude each other");
    }
    let t = Instant::now();
    let frames = common::frames(&a.input, a.ao.quiet, a.ao.time, a.frames, &a.ao.marks())?;
    let load_s = t.elapsed().as_secs_f64();
    common::check_memory(
        &a.input,
        frames.get(0).1.triangle_count(),
        a.ao.memory_budget(),
    )?;
    aokit::occluder::check_inter_object(&frames.get(0).1, method.info())
        .map_err(|e| e.with_path(&a.input))?;
    // Frames are posed one at a time and written as one set: all of them, or none.
    let mut outputs = aokit::mesh::io::OutputSet::new();
    let mut sequence = FrameSequence::new(method.as_ref());
    for f in 0..frames.len() {
        let (time, scene) = frames.get(f);
        let output = match a.frames {
            Some(_) => frame_path(&a.output, f),
            None => a.output.clone(),
        };
        let summary = outputs.stage(|| {
            bake_scene(
                &scene,
                &mut sequence,
                &Written {
                    output: &output,
                    kind,
                    quantity: a.ao.quantity(),
                    keep: keep.as_ref(),
                },
                a.ao.quiet,
            )
        })?;
        if a.json {
            let mut j = summary.to_json();
            j["input"] = a.input.display().to_string().into();
            j["load_seconds"] = load_s.into();
            j["peak_memory_bytes"] = common::peak_memory_bytes().into();
            if a.frames.is_some() {
                j["time"] = time.into();
                j["output"] = output.display().to_string().into();
            }
            println!("{j}");
        }
        report(&a, &summary, &output);
    }
    outputs.commit()?;
    Ok(())
}

/// `bake CHARACTER --clip NAME [--model MODEL]`: posed meshes with their visibility.
fn bake_character(a: &BakeArgs, kind: OutputKind) -> anyhow::Result<()> {
    let path = &a.input;
    let c = crate::animated::load_character(path, a.ao.quiet)?;
    let clip = c
        .clip_index(a.clip.as_deref().expect("checked by the caller"))
        .map_err(|e| e.with_path(path))?;
    let model = a
        .model
        .as_deref()
        .map(|m| aokit::animated::ModelFile::read(m, Some(&c)))
        .transpose()?;
    let guard = model
        .as_ref()
        .map(|m| aokit::animated::Guard::of_file(&c, m))
        .transpose()?;
    let mut scratch = Vec::new();
    let method = match model {
        Some(_) => None,
        None => {
            let params =
                a.ao.params_for(&a.method, &Params::parse_list(&a.params)?)?;
            Some(registry::create(&a.method, &params)?)
        }
    };
    if !a.ao.time.is_finite() {
        anyhow::bail!("--time must be a finite number of seconds");
    }
    let times = match a.frames {
        Some(0) => anyhow::bail!("--frames must be at least 1"),
        Some(n) => aokit::animated::clip_times(&c, clip, n, false),
        None => vec![a.ao.time],
    };
    common::check_memory(path, c.rest.triangles.len(), a.ao.memory_budget())?;
    let mut outputs = aokit::mesh::io::OutputSet::new();
    let mut sequence = method.as_deref().map(FrameSequence::new);
    for (f, &t) in times.iter().enumerate() {
        let output = match a.frames {
            Some(_) => frame_path(&a.output, f),
            None => a.output.clone(),
        };
        let locals = c.locals_at(clip, t);
        let mesh = c.pose(&locals);
        let timer = Instant::now();
        let (visibility, name) = match (&model, sequence.as_mut()) {
            (Some(m), _) => {
                let x = aokit::animated::pose_features(&c, &locals, m.encoding);
                let mut out = vec![0.0; mesh.vertex_count()];
                let guard = guard.as_ref().expect("made with the model");
                guard.evaluate_into(m.model.as_ref(), &x, &mut out, &mut scratch);
                (out, m.model.name().to_string())
            }
            (None, Some(sequence)) => {
                let scene = aokit::scene::Scene::from_mesh(mesh.clone(), Default::default());
                let (_, out, _) = compute(&scene, sequence, a.ao.quiet)?;
                (out.visibility, sequence.method().info().name.to_string())
            }
            (None, None) => unreachable!("a model or a method"),
        };
        let seconds = timer.elapsed().as_secs_f64();
        outputs.stage(|| write_values(&output, kind, &mesh, &visibility, a.ao.quantity()))?;
        let mean = visibility.iter().map(|&v| v as f64).sum::<f64>() / visibility.len() as f64;
        if a.json {
            println!(
                "{}",
                serde_json::json!({
                    "input": path.display().to_string(), "clip": c.clips[clip].name,
                    "time": t, "output": output.display().to_string(), "by": name,
                    "vertices": mesh.vertex_count(), "seconds": seconds, "mean_visibility": mean,
                })
            );
        }
        if !a.ao.quiet {
            eprintln!(
                "{}: clip {} at {t:.3} s, {} vertices by {name} in {seconds:.4} s; mean visibility {mean:.4}; wrote {}",
                path.display(),
                c.clips[clip].name,
                mesh.vertex_count(),
                output.display()
            );
        }
    }
    outputs.commit()?;
    Ok(())
}

/// `OUT.ply` → `OUT.007.ply` for frame 7.
fn frame_path(output: &Path, frame: usize) -> PathBuf {
    common::numbered_path(output, &format!("{frame:03}"))
}

fn report(a: &BakeArgs, summary: &BakeSummary, output: &Path) {
    if !a.ao.quiet {
        eprintln!(
            "{}: {} vertices ({} unused{}, given visibility 1), {} triangles; {}; mean visibility {:.4}; wrote {}",
            a.input.display(),
            summary.vertices,
            summary.unused,
            if summary.not_receiving > 0 {
                format!(", {} of occluders only", summary.not_receiving)
            } else {
                String::new()
            },
            summary.triangles,
            common::work(summary.rays, summary.seconds, 3),
            summary.mean_visibility,
            output.display()
        );
        if let Some(d) = &summary.document {
            let names: Vec<&str> = d.attributes.iter().map(String::as_str).collect();
            eprintln!(
                "kept the input's glTF document: {} primitive(s) given {}{}{}",
                d.primitives,
                names.join(", "),
                if d.meshes_copied > 0 {
                    format!(
                        "; {} mesh(es) copied for nodes that instance them again",
                        d.meshes_copied
                    )
                } else {
                    String::new()
                },
                if d.replaced > 0 {
                    format!("; {} existing attribute(s) replaced", d.replaced)
                } else {
                    String::new()
                }
            );
        }
    }
}

pub struct BakeSummary {
    pub vertices: usize,
    pub unused: usize,
    /// Vertices of parts marked occluders only (given visibility 1).
    pub not_receiving: usize,
    pub triangles: usize,
    pub rays: u64,
    pub prepare_seconds: f64,
    pub seconds: f64,
    pub mean_visibility: f64,
    pub method: String,
    pub params: std::collections::BTreeMap<String, String>,
    /// For a glTF output that kept its glTF input's document: what was added to it.
    pub document: Option<aokit::mesh::io::VertexAoSummary>,
}

impl BakeSummary {
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({
            "method": self.method,
            "params": self.params,
            "vertices": self.vertices,
            "unused_vertices": self.unused,
            "not_receiving_vertices": self.not_receiving,
            "triangles": self.triangles,
            "rays": self.rays,
            "prepare_seconds": self.prepare_seconds,
            "seconds": self.seconds,
            "rays_per_s": self.rays as f64 / self.seconds.max(1e-9),
            "mean_visibility": self.mean_visibility,
            "gltf_document": self.document.as_ref().map(|d| serde_json::json!({
                "primitives": d.primitives, "attributes": d.attributes,
                "meshes_copied": d.meshes_copied, "replaced": d.replaced,
            })),
        })
    }
}

/// Writes per-vertex visibility to `output` (by extension) as the options ask.
pub fn write_output(
    output: &Path,
    mesh: &aokit::mesh::Mesh,
    visibility: &[f32],
    ao: &AoOptions,
) -> anyhow::Result<()> {
    write_values(
        output,
        output_kind(output)?,
        mesh,
        visibility,
        ao.quantity(),
    )
}

/// Runs `method` on the scene's vertices: the summary, its output and the world-space mesh.
///
/// `frames` carries the method from one frame of an animation to the next (a new
/// [`FrameSequence`] for a still scene).
pub fn compute(
    scene: &aokit::scene::Scene,
    frames: &mut FrameSequence,
    quiet: bool,
) -> anyhow::Result<(BakeSummary, aokit::method::AoOutput, aokit::mesh::Mesh)> {
    let t = Instant::now();
    let info = frames.method().info();
    let params = frames.method().params();
    let method = frames.frame(scene)?;
    let prepare_seconds = t.elapsed().as_secs_f64();
    let mesh = scene.world_mesh();
    let pb = common::progress_bar(mesh.vertex_count() as u64, "baking", quiet);
    let t = Instant::now();
    let mut out = method.evaluate(&Receivers::Vertices, &|n| pb.inc(n))?;
    let seconds = t.elapsed().as_secs_f64();
    pb.finish_and_clear();
    // Occluders only (receiver: false): visibility 1, as for vertices no face uses.
    let receiving = scene.receiving_vertices();
    for (i, _) in receiving.iter().enumerate().filter(|(_, &r)| !r) {
        out.visibility[i] = 1.0;
        if let Some(rgb) = out.radiance.as_mut() {
            rgb[i] = glam::Vec3::ONE;
        }
    }
    let faced = mesh.used_vertices();
    let unused = faced.iter().filter(|&&u| !u).count();
    let used: Vec<bool> = faced
        .iter()
        .zip(&receiving)
        .map(|(&u, &r)| u && r)
        .collect();
    let n_used = used.iter().filter(|&&u| u).count();
    let mean = out
        .visibility
        .iter()
        .zip(&used)
        .filter(|(_, &u)| u)
        .map(|(&v, _)| v as f64)
        .sum::<f64>()
        / n_used.max(1) as f64;
    let summary = BakeSummary {
        vertices: mesh.vertex_count(),
        unused,
        not_receiving: receiving.iter().filter(|&&r| !r).count(),
        triangles: mesh.triangles.len(),
        rays: out.rays,
        prepare_seconds,
        seconds,
        mean_visibility: mean,
        method: info.name.to_string(),
        params,
        document: None,
    };
    Ok((summary, out, mesh))
}

/// A glTF input whose document a glTF output keeps, and the attribute asked for.
struct KeptDocument {
    input: PathBuf,
    attribute: Option<String>,
}

/// Whether the bake keeps the input's glTF document (glTF in, glTF out, no --flatten, no --clip:
/// a posed character is written as the posed mesh, whose vertices the document's skin would
/// pose again); refuses --attribute where it would not be used.
fn keeps_document(a: &BakeArgs, kind: OutputKind) -> anyhow::Result<Option<KeptDocument>> {
    let gltf_in = matches!(
        aokit::mesh::io::Format::from_path(&a.input),
        Ok(aokit::mesh::io::Format::Gltf | aokit::mesh::io::Format::Glb)
    );
    let keep = gltf_in && matches!(kind, OutputKind::Gltf) && !a.flatten && a.clip.is_none();
    // Refused where it changes nothing, as --attribute is: a flag that is silently moot reads
    // as honoured.
    if a.flatten && !(gltf_in && matches!(kind, OutputKind::Gltf)) {
        anyhow::bail!(
            "--flatten applies to a glTF output of a glTF input (other outputs are always one mesh in world space)"
        );
    }
    if a.attribute.is_some() && !keep {
        anyhow::bail!(
            "--attribute names the attribute of a glTF output that keeps a glTF input's document (glTF in, glTF out, without --flatten or --clip)"
        );
    }
    if let Some(name) = &a.attribute {
        aokit::mesh::io::check_attribute_name(name)?;
    }
    Ok(keep.then(|| KeptDocument {
        input: a.input.clone(),
        attribute: a.attribute.clone(),
    }))
}

/// Where and how a bake's values are written.
struct Written<'a> {
    output: &'a Path,
    kind: OutputKind,
    quantity: Quantity,
    keep: Option<&'a KeptDocument>,
}

fn bake_scene(
    scene: &aokit::scene::Scene,
    frames: &mut FrameSequence,
    to: &Written,
    quiet: bool,
) -> anyhow::Result<BakeSummary> {
    let (mut summary, out, mesh) = compute(scene, frames, quiet)?;
    let output = to.output;
    if let Some(keep) = to.keep {
        let values: Vec<f32>;
        let values = match &out.radiance {
            Some(rgb) => aokit::mesh::io::VertexValues::Rgb(rgb),
            None => {
                values = out
                    .visibility
                    .iter()
                    .map(|&v| to.quantity.from_visibility(v))
                    .collect();
                aokit::mesh::io::VertexValues::Grey(&values)
            }
        };
        summary.document = Some(aokit::mesh::io::add_vertex_occlusion(
            &keep.input,
            output,
            values,
            keep.attribute.as_deref(),
            &crate::common::reference_root(),
        )?);
        return Ok(summary);
    }
    match &out.radiance {
        Some(rgb) => match to.kind {
            OutputKind::Ply => aokit::mesh::io::write_ply_rgb(output, &mesh, rgb)?,
            OutputKind::Gltf => aokit::mesh::io::write_gltf_rgb(output, &mesh, rgb)?,
        },
        None => write_values(output, to.kind, &mesh, &out.visibility, to.quantity)?,
    }
    Ok(summary)
}

/// Writes per-vertex visibility as `quantity` (glTF `COLOR_0` then holds occlusion).
fn write_values(
    output: &Path,
    kind: OutputKind,
    mesh: &aokit::mesh::Mesh,
    visibility: &[f32],
    quantity: Quantity,
) -> anyhow::Result<()> {
    let values: Vec<f32> = visibility
        .iter()
        .map(|&v| quantity.from_visibility(v))
        .collect();
    match kind {
        OutputKind::Ply => write_ply_as(output, mesh, &values, quantity)?,
        OutputKind::Gltf => write_gltf(output, mesh, &values)?,
    }
    Ok(())
}
