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
//!
//! UVs outside `[0, 1]` (issue 16): by default each UV island is moved by its whole tile into
//! `[0, 1]²` (one warning names the tiles; a GLB from OBJ/PLY then gets a REPEAT sampler);
//! `--udim` writes one PNG per UDIM tile instead, all or none, each tile's receivers numbered
//! from 0. UVs that cover no texel are an error, never a blank texture.

use crate::common;
use aokit::mesh::io::{self, LoadOptions};
use aokit::method::{Params, Receivers};
use aokit::texture::{denoise, dilate, TexelLayout, Tiling, UvTile, UvTiles};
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
    /// One texture per UDIM tile (1001 + u + 10·v) holding a UV island, written
    /// as OUT.1001.png, OUT.1002.png, … (--png and --bent-normals likewise); a triangle that
    /// straddles such tiles is baked into each. PNG output only. Without --udim, UVs outside
    /// [0, 1] are wrapped into one tile.
    #[arg(long)]
    pub udim: bool,
}

impl TextureArgs {
    /// Texture options without `--texture` are a mistake worth saying.
    pub fn reject_without_texture(&self) -> anyhow::Result<()> {
        if self.png.is_some()
            || self.bent_normals.is_some()
            || self.denoise
            || self.supersample != 1
            || self.uv_set != 0
            || self.udim
        {
            anyhow::bail!(
                "--png, --bent-normals, --denoise, --supersample, --uv-set and --udim need --texture SIZE"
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

/// A texture bake: what `aokit bake --texture` was asked for.
pub struct TextureJob<'a> {
    pub input: &'a Path,
    pub output: &'a Path,
    pub method: &'a str,
    pub params: &'a str,
    pub json: bool,
    pub texture: &'a TextureArgs,
    pub ao: &'a crate::common::AoOptions,
}

pub fn run(a: &TextureJob) -> anyhow::Result<()> {
    let t = &a.texture;
    let size = t.texture.expect("checked by the caller");
    a.ao.setup_threads()?;
    let (out_kind, tangent) = check_options(a)?;
    let input_format = io::Format::from_path(a.input)?;
    let start = Instant::now();
    let mut scene = io::load_with(
        a.input,
        &LoadOptions {
            uv_set: t.uv_set,
            time: a.ao.time,
            root: common::reference_root(),
        },
    )?;
    common::mark_parts(&mut scene, &a.ao.marks()).map_err(|e| e.with_path(a.input))?;
    let load_s = start.elapsed().as_secs_f64();
    crate::common::check_memory(a.input, scene.triangle_count(), a.ao.memory_budget())?;
    let mesh = scene.world_mesh();
    // A UV set other than the first that the file lacks is named, not reported as no
    // texture coordinates at all (the first set may well be there).
    if t.uv_set > 0 && mesh.corner_uvs.is_none() {
        anyhow::bail!(
            "{}: TEXCOORD_{} (--uv-set {}) is missing from its primitives (each needs it); `aokit info` lists the UV sets",
            a.input.display(),
            t.uv_set,
            t.uv_set
        );
    }
    let (tiles, layouts) = texel_layouts(a, &scene, &mesh, size)?;

    let (params, per_point) = texel_params(a.ao, a.method, a.params, t.supersample)?;
    let method = aokit::registry::create(a.method, &params)?;
    let t0 = Instant::now();
    let mut prepared = method.prepare(&scene)?;
    let prepare_s = t0.elapsed().as_secs_f64();
    let total_points: usize = layouts.iter().map(|(_, l)| l.positions.len()).sum();
    let pb = common::progress_bar(total_points as u64, "texels", a.ao.quiet);
    // Every file is staged and renamed into place only once all are written: all or none.
    let mut outputs = io::OutputSet::new();
    let mut baked = Vec::new();
    let mut materials = io::OcclusionSummary::default();
    let q = a.ao.quantity();
    for (tiling, layout) in &layouts {
        let udim = match tiling {
            Tiling::Only(tile) => tile.udim(),
            Tiling::Wrap => None,
        };
        let name = |p: &Path| match udim {
            Some(n) => tile_path(p, n),
            None => p.to_path_buf(),
        };
        let output = name(a.output);
        // Receivers are numbered from 0 in each tile, so a tile bakes as that tile alone would.
        let t0 = Instant::now();
        let (out, values, covered) =
            bake_layout(prepared.as_mut(), layout, size, t.margin, t.denoise, &|n| {
                pb.inc(n)
            })?;
        let ray_s = t0.elapsed().as_secs_f64();
        let covered_n = covered.iter().filter(|&&c| c).count();
        let written: Vec<f32> = values.iter().map(|&v| q.from_visibility(v)).collect();
        let covered_sum: f64 = values
            .iter()
            .zip(&covered)
            .filter(|(_, &c)| c)
            .map(|(&v, _)| v as f64)
            .sum();
        let tile = TileBake {
            layout,
            out: &out,
            values: &values,
            written: &written,
            covered: &covered,
            name: &name,
            output: &output,
        };
        let target = Target {
            kind: out_kind,
            input_format,
            tangent,
            mesh: &mesh,
            wrapped: tiles.wrapped(),
        };
        outputs.stage(|| -> anyhow::Result<()> {
            if let Some(summary) = write_tile(a, size, &target, &tile)? {
                materials = summary;
            }
            Ok(())
        })?;
        baked.push(Baked {
            udim,
            output,
            covered: covered_n,
            covered_sum,
            points: layout.positions.len(),
            rays: out.rays,
            seconds: ray_s,
        });
    }
    pb.finish_and_clear();
    outputs.commit()?;

    if a.json {
        let seconds = Seconds {
            load: load_s,
            prepare: prepare_s,
            total: start.elapsed().as_secs_f64(),
        };
        print_json(a, size, &tiles, &baked, total_points, per_point, seconds);
    }
    if !a.ao.quiet {
        report(a, size, &materials, &baked, per_point);
    }
    Ok(())
}

/// Refuses option sets that cannot be honoured, before any work: the output kind, and whether
/// bent normals go to tangent space.
fn check_options(a: &TextureJob) -> anyhow::Result<(Out, bool)> {
    let t = &a.texture;
    let out_kind = kind(a.output)?;
    for extra in [&t.png, &t.bent_normals].into_iter().flatten() {
        if kind(extra)? != Out::Png {
            anyhow::bail!("{}: expected a .png file", extra.display());
        }
        aokit::mesh::io::check_output_is_not_input(extra, &[a.input])?;
    }
    // Two outputs on one path: the second would replace the first (or, renamed in turn,
    // fail as a missing file).
    let named = [Some(a.output), t.png.as_deref(), t.bent_normals.as_deref()];
    for (i, first) in named.iter().enumerate() {
        for second in &named[i + 1..] {
            if let (Some(x), Some(y)) = (first, second) {
                if aokit::mesh::io::same_file(x, y) {
                    anyhow::bail!("{}: given as two outputs", x.display());
                }
            }
        }
    }
    let tangent = match t.bent_normal_space.as_str() {
        "object" => false,
        "tangent" => true,
        other => anyhow::bail!("--bent-normal-space '{other}' is not 'object' or 'tangent'"),
    };
    if t.udim && out_kind == Out::Glb {
        anyhow::bail!(
            "{}: --udim writes one PNG per UDIM tile and glTF has no UDIM tiles: use -o OUT.png (the GLB's wrapped bake needs no --udim)",
            a.output.display()
        );
    }
    if a.ao.invert && out_kind == Out::Glb {
        anyhow::bail!("glTF's occlusionTexture holds visibility (1 = open): --invert applies to PNG output only");
    }
    if t.orm
        && (out_kind != Out::Glb
            || matches!(
                io::Format::from_path(a.input)?,
                io::Format::Obj | io::Format::Ply
            ))
    {
        anyhow::bail!("--orm packs AO into a glTF input's ORM texture: it needs a .gltf/.glb input and -o OUT.glb");
    }
    let info = aokit::registry::info(a.method)?;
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
    Ok((out_kind, tangent))
}

/// The UV tiles of `mesh` and the texel layout of each texture to bake: one wrapping every
/// tile, or one per UDIM tile holding an island (tiles whose triangles cover no texel left
/// out); an error when no texel is left to bake.
#[allow(clippy::type_complexity)]
fn texel_layouts(
    a: &TextureJob,
    scene: &aokit::scene::Scene,
    mesh: &aokit::mesh::Mesh,
    size: u32,
) -> anyhow::Result<(UvTiles, Vec<(Tiling, TexelLayout)>)> {
    let t = &a.texture;
    let tiles = UvTiles::of(mesh, size).map_err(|e| e.with_path(a.input))?;
    // What to bake: one texture wrapping every tile, or one per UDIM tile.
    let jobs: Vec<Tiling> = if t.udim {
        if let Some((tile, n)) = tiles.home.iter().find(|(k, _)| k.udim().is_none()) {
            anyhow::bail!(
                "{}: {n} UV triangle(s) have their UV island in tile u {}, v {}, which has no UDIM number (u 0 to 9, v 0 to 99)",
                a.input.display(),
                tile.u,
                tile.v
            );
        }
        // The tiles holding islands; each gets every triangle overlapping it.
        tiles.home.keys().map(|&k| Tiling::Only(k)).collect()
    } else {
        if tiles.wrapped() && !a.ao.quiet {
            eprintln!(
                "aokit: warning: {}: UVs lie in {}; wrapped into one tile; --udim writes one texture per tile",
                a.input.display(),
                describe_tiles(&tiles)
            );
        }
        vec![Tiling::Wrap]
    };
    let mut layouts = Vec::new();
    let receiving = scene.receiving_triangles();
    for &tiling in &jobs {
        let mut layout = TexelLayout::new_tiled(mesh, size, t.supersample, tiling)
            .map_err(|e| e.with_path(a.input))?;
        // Occluders only (receiver: false) get no texels.
        if receiving.iter().any(|&r| !r) {
            layout.retain_triangles(&receiving);
        }
        // A tile whose triangles cover no texel (only possible at its very edge) is skipped.
        if !layout.samples.is_empty() {
            layouts.push((tiling, layout));
        }
    }
    if layouts.is_empty() {
        let triangles = mesh.triangles.len();
        if tiles.degenerate == triangles {
            anyhow::bail!(
                "{}: no texel to bake: all {triangles} triangles have degenerate (zero-area) UVs",
                a.input.display()
            );
        }
        anyhow::bail!(
            "{}: no texel to bake: the UVs of {} triangle(s) with a UV area cover no texel ({} degenerate)",
            a.input.display(),
            triangles - tiles.degenerate,
            tiles.degenerate
        );
    }
    Ok((tiles, layouts))
}

/// Where a texture bake goes.
struct Target<'a> {
    kind: Out,
    input_format: io::Format,
    tangent: bool,
    mesh: &'a aokit::mesh::Mesh,
    wrapped: bool,
}

/// One tile's bake, ready to write.
struct TileBake<'a> {
    layout: &'a TexelLayout,
    out: &'a aokit::method::AoOutput,
    values: &'a [f32],
    written: &'a [f32],
    covered: &'a [bool],
    /// The tile's name for an output path (its UDIM number inserted, or the path itself).
    name: &'a dyn Fn(&Path) -> PathBuf,
    output: &'a Path,
}

/// Writes one tile's files: the bent normals and the extra PNG if asked, then the output; for
/// a glTF input kept as glTF, what its materials got.
fn write_tile(
    a: &TextureJob,
    size: u32,
    target: &Target,
    tile: &TileBake,
) -> anyhow::Result<Option<io::OcclusionSummary>> {
    let t = &a.texture;
    let name = tile.name;
    if let Some(path) = &t.bent_normals {
        let bent = tile
            .out
            .bent_normals
            .as_ref()
            .expect("the reference reports bent normals");
        let local: Vec<Vec3> = if target.tangent {
            tangent_space(target.mesh, tile.layout, bent)
        } else {
            bent.clone()
        };
        let (mut dirs, _) = tile.layout.resolve(&local);
        let mut f = tile.covered.to_vec();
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
        io::write_png_rgb8(&name(path), size, size, &rgb)?;
    }
    if let Some(path) = &t.png {
        io::write_png_gray16(&name(path), size, size, tile.written)?;
    }
    Ok(match target.kind {
        Out::Png => {
            io::write_png_gray16(tile.output, size, size, tile.written)?;
            None
        }
        Out::Glb => match target.input_format {
            io::Format::Gltf | io::Format::Glb => Some(io::add_occlusion_texture(
                a.input,
                tile.output,
                tile.values,
                size,
                t.uv_set,
                t.orm,
                &common::reference_root(),
            )?),
            _ => {
                io::write_textured_glb(
                    tile.output,
                    target.mesh,
                    &io::encode_png_gray8(size, size, tile.values)?,
                    target.wrapped,
                )?;
                None
            }
        },
    })
}

/// The seconds a texture bake's JSON reports.
struct Seconds {
    load: f64,
    prepare: f64,
    total: f64,
}

/// The JSON line of `--json`.
fn print_json(
    a: &TextureJob,
    size: u32,
    tiles: &UvTiles,
    baked: &[Baked],
    total_points: usize,
    per_point: Option<u32>,
    seconds: Seconds,
) {
    let t = &a.texture;
    let covered_n: usize = baked.iter().map(|b| b.covered).sum();
    let texel_mean = mean(baked.iter().map(|b| b.covered_sum).sum(), covered_n);
    let rays: u64 = baked.iter().map(|b| b.rays).sum();
    let ray_s: f64 = baked.iter().map(|b| b.seconds).sum();
    let uv_tiles: Vec<serde_json::Value> = tiles
        .home
        .iter()
        .map(|(k, &n)| serde_json::json!({"u": k.u, "v": k.v, "udim": k.udim(), "triangles": n}))
        .collect();
    let mut j = serde_json::json!({
        "input": a.input.display().to_string(),
        "texture": size,
        "covered_texels": covered_n,
        "sample_points": total_points,
        "samples_per_point": per_point,
        "degenerate_uv_triangles": tiles.degenerate,
        "uv_tiles": uv_tiles,
        "wrapped": !t.udim && tiles.wrapped(),
        "straddling_uv_triangles": tiles.straddling,
        "rays": rays,
        "load_seconds": seconds.load,
        "prepare_seconds": seconds.prepare,
        "seconds": ray_s,
        "rays_per_s": rays as f64 / ray_s.max(1e-9),
        "mean_visibility": texel_mean,
        "total_seconds": seconds.total,
        "peak_memory_bytes": crate::common::peak_memory_bytes(),
    });
    if t.udim {
        j["tiles"] = baked
            .iter()
            .map(|b| {
                serde_json::json!({
                    "udim": b.udim,
                    "output": b.output.display().to_string(),
                    "covered_texels": b.covered,
                    "sample_points": b.points,
                    "rays": b.rays,
                    "seconds": b.seconds,
                    "mean_visibility": mean(b.covered_sum, b.covered),
                })
            })
            .collect();
    }
    println!("{j}");
}

/// The warnings about the input's materials and a line per texture written.
fn report(
    a: &TextureJob,
    size: u32,
    materials: &io::OcclusionSummary,
    baked: &[Baked],
    per_point: Option<u32>,
) {
    let t = &a.texture;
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
    for b in baked {
        let tile = b.udim.map(|n| format!(" tile {n}:")).unwrap_or_default();
        eprintln!(
            "{}:{tile} {size}x{size} texture, {} texels covered ({} points{}); {}; mean visibility {:.4}; wrote {}",
            a.input.display(),
            b.covered,
            b.points,
            per_point.map(|n| format!(", {n} rays each")).unwrap_or_default(),
            common::work(b.rays, b.seconds, 2),
            mean(b.covered_sum, b.covered),
            b.output.display()
        );
    }
}

/// The method's parameters for texel sample points, and the rays of each point where the
/// method traces rays (declares `samples`): the reference's rays of a texel (`--samples`) are
/// shared among its `supersample²` points.
pub fn texel_params(
    ao: &crate::common::AoOptions,
    method: &str,
    extra: &str,
    supersample: u32,
) -> anyhow::Result<(Params, Option<u32>)> {
    let samples = ao
        .samples
        .unwrap_or(aokit::methods::reference::DEFAULT_SAMPLES);
    let per_point = samples.div_ceil(supersample * supersample).max(1);
    let mut ao = ao.clone();
    let sampled = aokit::registry::info(method)?.declares("samples");
    if sampled {
        ao.samples = Some(per_point);
    }
    Ok((
        ao.params_for(method, &Params::parse_list(extra)?)?,
        sampled.then_some(per_point),
    ))
}

/// A prepared method's visibility over one texel layout: the method's output on the sample
/// points, then per texel (`size`², row by row) the resolved values, denoised if asked and grown
/// `margin` texels across seams (texels no triangle reaches hold 1), and which texels the
/// triangles cover.
pub fn bake_layout(
    method: &mut dyn aokit::method::PreparedAo,
    layout: &TexelLayout,
    size: u32,
    margin: u32,
    denoised: bool,
    progress: aokit::method::Progress,
) -> anyhow::Result<(aokit::method::AoOutput, Vec<f32>, Vec<bool>)> {
    let out = method.evaluate(
        &Receivers::Points {
            positions: &layout.positions,
            normals: &layout.normals,
        },
        progress,
    )?;
    let (mut values, covered) = layout.resolve(&out.visibility);
    if denoised {
        let (pos, _) = layout.resolve(&layout.positions);
        let (nrm, _) = layout.resolve(&layout.normals);
        values = denoise(&values, &covered, &pos, &nrm, size, 2);
    }
    let mut filled = covered.clone();
    dilate(&mut values, &mut filled, size, margin);
    for (v, &f) in values.iter_mut().zip(&filled) {
        if !f {
            *v = 1.0;
        }
    }
    Ok((out, values, covered))
}

/// One written texture's figures.
struct Baked {
    udim: Option<u32>,
    output: PathBuf,
    covered: usize,
    covered_sum: f64,
    points: usize,
    rays: u64,
    seconds: f64,
}

/// A mean that is 0 (not −0, the empty float sum) over no texels.
fn mean(sum: f64, n: usize) -> f64 {
    if n == 0 {
        0.0
    } else {
        sum / n as f64
    }
}

/// `OUT.png` → `OUT.1001.png`: the output's stem, the UDIM number, its extension.
fn tile_path(output: &Path, udim: u32) -> PathBuf {
    common::numbered_path(output, &udim.to_string())
}

/// "tiles u 1, v 2 (UDIM 1022)" or "tiles u 0 to 1, v 0 (UDIM 1001, 1002)": the range of the
/// tiles holding UV islands, and their UDIM numbers.
fn describe_tiles(tiles: &UvTiles) -> String {
    let keys: Vec<UvTile> = tiles.home.keys().copied().collect();
    let range = |f: fn(&UvTile) -> i32| {
        let lo = keys.iter().map(f).min().unwrap_or(0);
        let hi = keys.iter().map(f).max().unwrap_or(0);
        if lo == hi {
            format!("{lo}")
        } else {
            format!("{lo} to {hi}")
        }
    };
    let mut udims: Vec<String> = keys
        .iter()
        .filter_map(|k| k.udim())
        .map(|n| n.to_string())
        .collect();
    let without = keys.len() - udims.len();
    if udims.len() > 8 {
        let n = udims.len();
        udims.truncate(8);
        udims.push(format!("… {n} in all"));
    }
    let mut names = String::new();
    if !udims.is_empty() {
        names = format!("UDIM {}", udims.join(", "));
    }
    if without > 0 {
        if !names.is_empty() {
            names += "; ";
        }
        names += &format!("{without} tile(s) outside UDIM's u 0 to 9, v 0 to 99");
    }
    format!("tiles u {}, v {} ({names})", range(|k| k.u), range(|k| k.v))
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
