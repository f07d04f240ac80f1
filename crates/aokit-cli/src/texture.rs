//! `aokit bake --texture SIZE`: AO baked into the mesh's UV layout — a 16-bit PNG and/or a GLB
//! whose materials' `occlusionTexture` is the bake (R channel, 1 = unoccluded, linear).
//!
//! Decisions: each texel's value is the reference AO at its sample points (`--supersample`² per
//! texel, the `--samples` rays shared among them); seams are dilated by `--margin` texels
//! (default 16, as Blender); texels reached by neither stay 1. A glTF input keeps its nodes,
//! materials and textures, and every material in use gets the new occlusion texture; all
//! primitives are assumed to share one non-overlapping UV layout, as single-material assets do.
//! Bent normals: object space exactly, or tangent space with per-triangle tangents from the UV
//! derivatives (not MikkTSpace), encoded `0.5 + 0.5·n`.

use crate::bake::BakeArgs;
use crate::common;
use aokit::mesh::io::{self, LoadOptions};
use aokit::method::{Params, Receivers};
use aokit::texture::{denoise, dilate, TexelLayout};
use glam::{Vec2, Vec3};
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(clap::Args, Debug, Default)]
pub struct TextureArgs {
    /// Bake a SIZE × SIZE AO texture in the mesh's UV layout instead of per-vertex values.
    #[arg(long, value_name = "SIZE")]
    pub texture: Option<u32>,
    /// Texture-coordinate set to bake into (glTF TEXCOORD_n).
    #[arg(long, default_value_t = 0)]
    pub uv_set: usize,
    /// Texels to grow the bake across UV seams.
    #[arg(long, default_value_t = 16)]
    pub margin: u32,
    /// Sample points per texel side (N² points, the rays shared among them).
    #[arg(long, default_value_t = 1)]
    pub supersample: u32,
    /// Edge-aware denoise of the baked texture (position- and normal-guided bilateral filter).
    #[arg(long)]
    pub denoise: bool,
    /// Also write the bake as a 16-bit greyscale PNG here (with -o OUT.glb).
    #[arg(long, value_name = "FILE.png")]
    pub png: Option<PathBuf>,
    /// Write the average unoccluded direction per texel as an RGB PNG.
    #[arg(long, value_name = "FILE.png")]
    pub bent_normals: Option<PathBuf>,
    /// Space of the bent normals: object or tangent.
    #[arg(long, default_value = "object")]
    pub bent_normal_space: String,
    /// glTF input: write the AO into the R channel of each material's ORM
    /// (metallicRoughness) texture and use that one image for both slots.
    #[arg(long)]
    pub orm: bool,
}

impl TextureArgs {
    /// Texture options without `--texture` are a mistake worth saying.
    pub fn reject_without_texture(&self) -> anyhow::Result<()> {
        if self.png.is_some()
            || self.bent_normals.is_some()
            || self.denoise
            || self.supersample != 1
            || self.uv_set != 0
        {
            anyhow::bail!(
                "--png, --bent-normals, --denoise, --supersample and --uv-set need --texture SIZE"
            );
        }
        Ok(())
    }
}

#[derive(Clone, Copy, PartialEq)]
enum Out {
    Png,
    Glb,
}

fn kind(path: &Path) -> anyhow::Result<Out> {
    match path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .as_deref()
    {
        Some("png") => Ok(Out::Png),
        Some("glb") => Ok(Out::Glb),
        _ => anyhow::bail!("{}: a texture bake writes .png or .glb", path.display()),
    }
}

pub fn run(a: &BakeArgs) -> anyhow::Result<()> {
    let t = &a.texture;
    let size = t.texture.expect("checked by the caller");
    a.ao.setup_threads()?;
    let out_kind = kind(&a.output)?;
    for extra in [&t.png, &t.bent_normals].into_iter().flatten() {
        if kind(extra)? != Out::Png {
            anyhow::bail!("{}: expected a .png file", extra.display());
        }
    }
    let tangent = match t.bent_normal_space.as_str() {
        "object" => false,
        "tangent" => true,
        other => anyhow::bail!("--bent-normal-space '{other}' is not 'object' or 'tangent'"),
    };
    if a.ao.invert && out_kind == Out::Glb {
        anyhow::bail!("glTF's occlusionTexture holds visibility (1 = open): --invert applies to PNG output only");
    }
    if t.orm
        && (out_kind != Out::Glb
            || matches!(
                io::Format::from_path(&a.input)?,
                io::Format::Obj | io::Format::Ply
            ))
    {
        anyhow::bail!("--orm packs AO into a glTF input's ORM texture: it needs a .gltf/.glb input and -o OUT.glb");
    }
    let info = aokit::registry::info(&a.method)?;
    if !info
        .receivers
        .contains(&aokit::method::ReceiverKind::Points)
    {
        anyhow::bail!(
            "texture baking needs a method that takes point receivers; --method {} does not (reference and hemiraster do)",
            a.method
        );
    }
    if a.ao.environment.is_some() {
        anyhow::bail!("--environment writes vertex colours; it does not apply to --texture");
    }
    let input_format = io::Format::from_path(&a.input)?;
    let start = Instant::now();
    let scene = io::load_with(
        &a.input,
        &LoadOptions {
            uv_set: t.uv_set,
            time: a.ao.time,
        },
    )?;
    let load_s = start.elapsed().as_secs_f64();
    crate::common::check_memory(&a.input, scene.triangle_count(), a.ao.memory_budget())?;
    let mesh = scene.world_mesh();
    let layout = TexelLayout::new(&mesh, size, t.supersample).map_err(|e| e.with_path(&a.input))?;

    // The reference's rays of a texel are shared among its sample points.
    let samples =
        a.ao.samples
            .unwrap_or(aokit::methods::reference::DEFAULT_SAMPLES);
    let per_point = samples.div_ceil(t.supersample * t.supersample).max(1);
    let mut ao = a.ao.clone();
    if info.params.iter().any(|p| p.name == "samples") {
        ao.samples = Some(per_point);
    }
    let params = ao.params_for(&a.method, &Params::parse_list(&a.params)?)?;
    let mut method = aokit::registry::create(&a.method, &params)?;
    let t0 = Instant::now();
    method.prepare(&scene)?;
    let prepare_s = t0.elapsed().as_secs_f64();
    let pb = common::progress_bar(layout.positions.len() as u64, "texels", a.ao.quiet);
    let t0 = Instant::now();
    let out = method.evaluate(
        &Receivers::Points {
            positions: &layout.positions,
            normals: &layout.normals,
        },
        &|n| pb.inc(n),
    )?;
    let ray_s = t0.elapsed().as_secs_f64();
    pb.finish_and_clear();

    let (mut values, covered) = layout.resolve(&out.visibility);
    if t.denoise {
        let (pos, _) = layout.resolve(&layout.positions);
        let (nrm, _) = layout.resolve(&layout.normals);
        values = denoise(&values, &covered, &pos, &nrm, size, 2);
    }
    let mut filled = covered.clone();
    dilate(&mut values, &mut filled, size, t.margin);
    for (v, &f) in values.iter_mut().zip(&filled) {
        if !f {
            *v = 1.0;
        }
    }
    let covered_n = covered.iter().filter(|&&c| c).count();
    let q = a.ao.quantity();
    let written: Vec<f32> = values.iter().map(|&v| q.from_visibility(v)).collect();

    if let Some(path) = &t.bent_normals {
        let bent = out
            .bent_normals
            .as_ref()
            .expect("the reference reports bent normals");
        let local: Vec<Vec3> = if tangent {
            tangent_space(&mesh, &layout, bent)
        } else {
            bent.clone()
        };
        let (mut dirs, _) = layout.resolve(&local);
        let mut f = covered.clone();
        dilate(&mut dirs, &mut f, size, t.margin);
        let rgb: Vec<[f32; 3]> = dirs
            .iter()
            .zip(&f)
            .map(|(d, &ok)| {
                let d = if ok {
                    d.normalize_or_zero()
                } else {
                    Vec3::ZERO
                };
                (d * 0.5 + Vec3::splat(0.5)).to_array()
            })
            .collect();
        io::write_png_rgb8(path, size, size, &rgb)?;
    }
    if let Some(path) = &t.png {
        io::write_png_gray16(path, size, size, &written)?;
    }
    let mut materials = io::OcclusionSummary::default();
    match out_kind {
        Out::Png => io::write_png_gray16(&a.output, size, size, &written)?,
        Out::Glb => match input_format {
            io::Format::Gltf | io::Format::Glb => {
                materials =
                    io::add_occlusion_texture(&a.input, &a.output, &values, size, t.uv_set, t.orm)?
            }
            _ => io::write_textured_glb(
                &a.output,
                &mesh,
                &io::encode_png_gray8(size, size, &values)?,
            )?,
        },
    }
    let texel_mean = values
        .iter()
        .zip(&covered)
        .filter(|(_, &c)| c)
        .map(|(&v, _)| v as f64)
        .sum::<f64>()
        / covered_n.max(1) as f64;
    if a.json {
        println!(
            "{}",
            serde_json::json!({
                "input": a.input.display().to_string(),
                "texture": size,
                "covered_texels": covered_n,
                "sample_points": layout.positions.len(),
                "samples_per_point": per_point,
                "degenerate_uv_triangles": layout.degenerate_uv_triangles,
                "rays": out.rays,
                "load_seconds": load_s,
                "prepare_seconds": prepare_s,
                "seconds": ray_s,
                "rays_per_s": out.rays as f64 / ray_s.max(1e-9),
                "mean_visibility": texel_mean,
                "total_seconds": start.elapsed().as_secs_f64(),
            })
        );
    }
    if !a.ao.quiet {
        if materials.replaced > 0 {
            eprintln!(
                "aokit: warning: {}: replaced {} existing occlusion texture(s)",
                a.input.display(),
                materials.replaced
            );
        }
        if t.orm && materials.packed_orm < materials.materials {
            eprintln!(
                "aokit: warning: {}: {} of {} material(s) have no ORM texture on UV set {}; they get a separate occlusion texture",
                a.input.display(),
                materials.materials - materials.packed_orm,
                materials.materials,
                t.uv_set
            );
        }
        eprintln!(
            "{}: {size}x{size} texture, {covered_n} texels covered ({} points, {per_point} rays each); {} rays in {:.2} s ({}); mean visibility {:.4}; wrote {}",
            a.input.display(),
            layout.positions.len(),
            out.rays,
            ray_s,
            common::mrays(out.rays as f64 / ray_s.max(1e-9)),
            texel_mean,
            a.output.display()
        );
    }
    Ok(())
}

/// Bent normals in each sample's tangent frame: tangent and bitangent from its triangle's UV
/// derivatives, Gram–Schmidt against the interpolated normal.
fn tangent_space(mesh: &aokit::mesh::Mesh, layout: &TexelLayout, bent: &[Vec3]) -> Vec<Vec3> {
    let uvs = mesh
        .corner_uvs
        .as_ref()
        .expect("the layout was built from UVs");
    layout
        .samples
        .iter()
        .zip(&layout.normals)
        .zip(bent)
        .map(|((smp, &n), &b)| {
            let t = smp.triangle as usize;
            let [i0, i1, i2] = mesh.triangles[t].map(|i| mesh.positions[i as usize]);
            let [u0, u1, u2]: [Vec2; 3] = uvs[t];
            let (e1, e2) = (i1 - i0, i2 - i0);
            let (d1, d2) = (u1 - u0, u2 - u0);
            let det = d1.perp_dot(d2);
            let r = if det.abs() > 1e-20 { 1.0 / det } else { 0.0 };
            let tan = (e1 * d2.y - e2 * d1.y) * r;
            let bit = (e2 * d1.x - e1 * d2.x) * r;
            let tan = (tan - n * n.dot(tan))
                .try_normalize()
                .unwrap_or_else(|| aokit::sampling::orthonormal_basis(n).0);
            let sign = if n.cross(tan).dot(bit) < 0.0 {
                -1.0
            } else {
                1.0
            };
            let bt = n.cross(tan) * sign;
            Vec3::new(b.dot(tan), b.dot(bt), b.dot(n))
        })
        .collect()
}
