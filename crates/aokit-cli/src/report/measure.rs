//! The suite's tables: every method run on the same receivers as the reference and judged
//! against it, with the *captured fraction* of each effect Table 1 asks about.
//!
//! A table judges its rows against one truth (the reference counting `truth`'s occluders) and
//! measures, for each baseline that lacks an effect, how much of that effect each row
//! reproduces ([`aokit::eval::metrics::captured_fraction`], over the receivers where the effect
//! exceeds [`SIGNAL_THRESHOLD`]):
//! - self-occlusion: truth against open (1) on single meshes;
//! - inter-object occlusion: truth against each object alone (`occluders=own`) on the rigid
//!   scene; for the inter-object methods, the other-objects truth against open;
//! - deformation: a character's held-out pose against its rest pose's AO carried by the skin
//!   (what a method whose data does not follow the mesh would show).

use super::pictures::VertexPicture;
use super::suite::{CharacterCase, Suite};
use crate::animated::{load_character, timed_evaluation};
use aokit::animated::select::clip_poses as poses;
use aokit::animated::skin::Character;
use aokit::animated::{model_entry, pose_set, with_features, Encoding, ModelFile, PoseRef, MODELS};
use aokit::eval::compare::{
    judged_mask, reference_truth, row, run_row, std_error_summary, RowRun, RowSpec,
};
use aokit::eval::images::{write_grey, write_heat_map};
use aokit::eval::metrics::{captured_fraction, pool, SignalFrame};
use aokit::method::{no_progress, AoOutput, MethodInfo, Params, ReceiverKind, Receivers};
use aokit::methods::reference::OccluderSet;
use aokit::raster::gbuffer::screen_radius_default;
use aokit::raster::Camera;
use aokit::registry;
use aokit::scene::{Instance, Scene};
use serde_json::{json, Value};
use std::path::Path;
use std::time::Instant;

/// Receivers whose effect (baseline − truth) is at most this are not counted in a captured
/// fraction: there, every answer is as right as the baseline.
pub const SIGNAL_THRESHOLD: f32 = 0.05;

pub use aokit::eval::images::HEAT_RANGE;

/// What every stage needs.
pub struct Ctx<'a> {
    pub suite: &'a Suite,
    /// The report folder being written.
    pub out: &'a Path,
    /// Where the suite's assets are.
    pub assets: &'a Path,
    pub seed: u64,
    pub quiet: bool,
}

impl Ctx<'_> {
    pub fn stage(&self, what: &str) {
        if !self.quiet {
            eprintln!("aokit report: {what}");
        }
    }
}

/// Parameters that make a method the technique its paper describes, where its defaults go
/// beyond it: the report measures the survey's techniques. AO fields and proximity grids take
/// planes and convex polyhedra in closed form by default; in the report every occluder goes
/// through its field or grid (`closed_form=none`; the contact scene's ground occludes nothing
/// there, and its crate is a box).
pub fn as_published(info: &MethodInfo) -> Params {
    if info.params.iter().any(|p| p.name == "closed_form") {
        Params::new().with("closed_form", "none")
    } else {
        Params::new()
    }
}

/// The preset a method is shown with in Table 1 and the pictures: the one named `default`,
/// else the middle one of those `aokit compare` runs by default.
pub fn representative(info: &MethodInfo) -> &'static str {
    if info.presets.iter().any(|p| p.name == "default") {
        return "default";
    }
    let compared: Vec<_> = info.presets.iter().filter(|p| p.compare).collect();
    let list = if compared.is_empty() {
        info.presets.iter().collect()
    } else {
        compared
    };
    list[list.len() / 2].name
}

/// A row to run, and whether it is its method's representative.
struct Planned {
    spec: RowSpec,
    representative: bool,
}

/// The rows of a table on receivers of `kind`: inter-object methods (judged against the other
/// objects) or the others; the reference's compared presets for scale in both.
fn rows_for(ctx: &Ctx, kind: ReceiverKind, inter: bool, max_distance: f32) -> Vec<Planned> {
    let mut rows = Vec::new();
    for info in registry::methods() {
        if !info.receivers.contains(&kind) {
            continue;
        }
        let is_reference = info.name == "reference";
        if !is_reference && info.inter_object != inter {
            continue;
        }
        let rep = representative(info);
        for p in info.presets {
            let wanted = if is_reference || ctx.suite.every_preset {
                p.compare
            } else {
                p.name == rep
            };
            if !wanted {
                continue;
            }
            let extra = if is_reference && inter {
                Params::new().with("occluders", "others")
            } else {
                as_published(info)
            };
            let spec = row(info.name, Some(p.name), &extra, max_distance, ctx.seed)
                .expect("registered presets are valid");
            rows.push(Planned {
                spec,
                representative: p.name == rep,
            });
        }
    }
    rows
}

/// Each inter-object method at its representative preset, for tables judged against every
/// occluder (where they should show what they lack).
fn inter_rows(ctx: &Ctx, kind: ReceiverKind, max_distance: f32) -> Vec<Planned> {
    registry::methods()
        .into_iter()
        .filter(|i| i.inter_object && i.receivers.contains(&kind))
        .map(|info| Planned {
            spec: row(
                info.name,
                Some(representative(info)),
                &as_published(info),
                max_distance,
                ctx.seed,
            )
            .expect("registered presets are valid"),
            representative: true,
        })
        .collect()
}

/// A row that has run.
pub struct Ran {
    pub method: String,
    pub preset: String,
    pub representative: bool,
    pub run: RowRun,
}

fn run_planned(
    ctx: &Ctx,
    rows: Vec<Planned>,
    frames: &[(f32, Scene)],
    receivers: &Receivers,
) -> anyhow::Result<Vec<Ran>> {
    rows.into_iter()
        .map(|p| {
            ctx.stage(&format!("  {} @{}", p.spec.method, p.spec.preset));
            let run = run_row(&p.spec, frames, receivers, &no_progress)?;
            Ok(Ran {
                method: p.spec.method,
                preset: p.spec.preset,
                representative: p.representative,
                run,
            })
        })
        .collect()
}

/// What lacks an effect, per frame.
pub enum Baseline {
    /// Visibility 1 everywhere.
    Open,
    /// The reference counting these occluders.
    Truth(OccluderSet),
    /// Given values per frame.
    Values(Vec<Vec<f32>>),
}

/// How a table's pictures are taken.
pub enum Pictures {
    /// Per-vertex values interpolated over the world mesh of frame `frame`, seen by `camera`.
    Vertices { camera: Camera, frame: usize },
    /// The pixels themselves, of frame `frame`.
    Pixels { frame: usize },
}

/// One table to judge.
pub struct TableSpec<'a> {
    pub id: String,
    pub title: String,
    pub about: String,
    pub input: String,
    pub frames: &'a [(f32, Scene)],
    pub receivers: Receivers<'a>,
    pub max_distance: f32,
    pub reference_samples: u32,
    pub truth: OccluderSet,
    /// (effect name, its baseline).
    pub baselines: Vec<(&'static str, Baseline)>,
    pub pictures: Pictures,
}

/// Judges `rows` against the table's truth; writes its pictures; returns the table's JSON.
fn judge(ctx: &Ctx, mut t: TableSpec, rows: &[Ran]) -> anyhow::Result<Value> {
    ctx.stage(&format!("  reference ({} rays)", t.reference_samples));
    let seed = ctx.seed.wrapping_add(1);
    let (truth, seconds) = reference_truth(
        t.frames,
        &t.receivers,
        t.reference_samples,
        t.max_distance,
        seed,
        t.truth,
        &no_progress,
    )?;
    let effects = std::mem::take(&mut t.baselines);
    let baselines = baseline_values(&t, effects, &truth, seed)?;
    let masks: Vec<Vec<bool>> = t
        .frames
        .iter()
        .enumerate()
        .map(|(f, (_, scene))| {
            judged_mask(scene, &truth[f], rows.iter().map(|r| &r.run.outputs[f]))
        })
        .collect();
    let (mean_se, rms_se) = std_error_summary(&truth, &masks);
    let signal_receivers: Vec<Value> = baselines
        .iter()
        .map(|(name, base)| {
            let n: usize = truth
                .iter()
                .zip(base)
                .zip(&masks)
                .map(|((tr, b), m)| {
                    (0..m.len())
                        .filter(|&i| m[i] && (b[i] - tr.visibility[i]).abs() > SIGNAL_THRESHOLD)
                        .count()
                })
                .sum();
            json!({"effect": name, "receivers": n})
        })
        .collect();
    let pictures = TablePictures::new(ctx, &t, &masks);
    let images = match &pictures {
        Some(p) => p.reference(&truth)?,
        None => json!(null),
    };
    let judged = Judged {
        truth: &truth,
        masks: &masks,
        baselines: &baselines,
        rms_se,
    };
    let rows_json = rows
        .iter()
        .map(|r| row_json(r, &judged, pictures.as_ref()))
        .collect::<anyhow::Result<Vec<_>>>()?;
    Ok(json!({
        "id": t.id,
        "title": t.title,
        "about": t.about,
        "input": t.input,
        "receivers": match t.receivers.kind() {
            ReceiverKind::Pixels => "pixels",
            _ => "vertices",
        },
        "judged_receivers": masks[0].iter().filter(|&&m| m).count(),
        "frames": t.frames.iter().map(|(time, _)| *time).collect::<Vec<_>>(),
        "max_distance": if t.max_distance.is_finite() { json!(t.max_distance) } else { json!("inf") },
        "truth": t.truth.name(),
        "effects": signal_receivers,
        "reference": {
            "samples": t.reference_samples,
            "seed": seed,
            "mean_std_error": mean_se,
            "rms_std_error": rms_se,
            "seconds": seconds,
        },
        "images": images,
        "rows": rows_json,
    }))
}

/// The values of each effect's baseline (what the table would read without the effect), per
/// frame.
#[allow(clippy::type_complexity)]
fn baseline_values(
    t: &TableSpec,
    effects: Vec<(&'static str, Baseline)>,
    truth: &[AoOutput],
    seed: u64,
) -> anyhow::Result<Vec<(&'static str, Vec<Vec<f32>>)>> {
    let mut baselines = Vec::new();
    for (name, b) in effects {
        let values: Vec<Vec<f32>> = match b {
            Baseline::Open => truth
                .iter()
                .map(|o| vec![1.0; o.visibility.len()])
                .collect(),
            Baseline::Truth(set) => reference_truth(
                t.frames,
                &t.receivers,
                t.reference_samples,
                t.max_distance,
                seed,
                set,
                &no_progress,
            )?
            .0
            .into_iter()
            .map(|o| o.visibility)
            .collect(),
            Baseline::Values(v) => v,
        };
        baselines.push((name, values));
    }
    Ok(baselines)
}

/// What a table's rows are judged against.
struct Judged<'a> {
    truth: &'a [AoOutput],
    masks: &'a [Vec<bool>],
    baselines: &'a [(&'static str, Vec<Vec<f32>>)],
    /// The reference's own noise (RMS standard error), removed from `rmse_corrected`.
    rms_se: f64,
}

/// A table's pictures: one frame drawn from a camera (per-vertex values splatted into the
/// picture) or its pixels as they are, into `images/TABLE/`.
struct TablePictures {
    frame: usize,
    vertices: Option<VertexPicture>,
    covered: Vec<bool>,
    size: (u32, u32),
    dir: std::path::PathBuf,
    id: String,
}

impl TablePictures {
    fn new(ctx: &Ctx, t: &TableSpec, masks: &[Vec<bool>]) -> Option<TablePictures> {
        let (frame, vertices, covered, size) = match &t.pictures {
            Pictures::Vertices { camera, frame } => {
                let (w, h) = ctx.suite.picture;
                let mesh = t.frames[*frame].1.world_mesh();
                let pic = VertexPicture::new(&mesh, camera, w, h);
                let covered = pic.covered(&masks[*frame]);
                (*frame, Some(pic), covered, (w, h))
            }
            Pictures::Pixels { frame } => match t.receivers {
                Receivers::Pixels { width, height, .. } => {
                    (*frame, None, masks[*frame].clone(), (width, height))
                }
                _ => return None,
            },
        };
        Some(TablePictures {
            frame,
            vertices,
            covered,
            size,
            dir: ctx.out.join("images").join(&t.id),
            id: t.id.clone(),
        })
    }

    fn rel(&self, name: &str) -> String {
        format!("images/{}/{name}", self.id)
    }

    fn image(&self, values: &[f32]) -> Vec<f32> {
        match &self.vertices {
            Some(p) => p.image(values),
            None => values.to_vec(),
        }
    }

    /// Writes the reference's picture; its JSON.
    fn reference(&self, truth: &[AoOutput]) -> anyhow::Result<Value> {
        let dir = &self.dir;
        std::fs::create_dir_all(dir).map_err(|e| aokit::Error::io(dir, &e))?;
        let (w, h) = self.size;
        write_grey(
            &dir.join("reference.png"),
            w,
            h,
            &self.image(&truth[self.frame].visibility),
        )?;
        Ok(
            json!({"reference": self.rel("reference.png"), "frame": self.frame, "width": w, "height": h}),
        )
    }

    /// Writes a row's picture and its error heat map; their JSON.
    fn row(&self, r: &Ran, truth: &[AoOutput]) -> anyhow::Result<Value> {
        let (w, h) = self.size;
        let f = self.frame;
        let stem = crate::common::file_stem(&r.method);
        let values = self.image(&r.run.outputs[f].visibility);
        let reference = self.image(&truth[f].visibility);
        write_grey(&self.dir.join(format!("{stem}.png")), w, h, &values)?;
        write_heat_map(
            &self.dir.join(format!("{stem}.error.png")),
            w,
            h,
            &values,
            &reference,
            &self.covered,
            HEAT_RANGE,
        )?;
        Ok(
            json!({"ao": self.rel(&format!("{stem}.png")), "error": self.rel(&format!("{stem}.error.png"))}),
        )
    }
}

/// One row's errors, captured effects and pictures, as the table's JSON holds them.
fn row_json(r: &Ran, j: &Judged, pictures: Option<&TablePictures>) -> anyhow::Result<Value> {
    let (truth, masks, baselines, rms_se) = (j.truth, j.masks, j.baselines, j.rms_se);
    let frame_errors = r.run.frame_errors(truth, masks);
    let e = pool(&frame_errors);
    let worst = frame_errors.iter().map(|s| s.rmse).fold(0.0, f64::max);
    let captured: serde_json::Map<String, Value> = baselines
        .iter()
        .map(|(name, base)| {
            let parts: Vec<SignalFrame> = (0..truth.len())
                .map(|f| SignalFrame {
                    values: &r.run.outputs[f].visibility,
                    truth: &truth[f].visibility,
                    baseline: &base[f],
                    mask: &masks[f],
                })
                .collect();
            let c = captured_fraction(&parts, SIGNAL_THRESHOLD).map(|(c, _)| c);
            (name.to_string(), json!(c))
        })
        .collect();
    let row_images = match pictures {
        Some(p) if r.representative => p.row(r, truth)?,
        _ => json!(null),
    };
    Ok(json!({
        "method": r.method,
        "preset": r.preset,
        "representative": r.representative,
        "params": r.run.params,
        "precompute_s": r.run.precompute_s,
        "evaluate_s": r.run.evaluate_s,
        "memory_bytes": r.run.memory_bytes,
        "rmse": e.rmse,
        "rmse_corrected": (e.rmse * e.rmse - rms_se * rms_se).max(0.0).sqrt(),
        "mae": e.mae,
        "max_abs": e.max_abs,
        "bias": e.bias,
        "worst_frame_rmse": worst,
        "captured": captured,
        "images": row_images,
    }))
}

/// A camera framing the scene's occluding objects (a receiver-only ground would otherwise
/// shrink them to a corner), looking down at them as `aokit render` does.
pub fn framing(scene: &Scene, width: u32, height: u32) -> Camera {
    let any_occluder = scene.instances().iter().any(|i| i.occluder);
    framing_of(
        scene
            .instances()
            .iter()
            .filter(|i| i.occluder || !any_occluder),
        width,
        height,
    )
}

/// A camera framing the world bounds of `instances`.
fn framing_of<'a>(
    instances: impl IntoIterator<Item = &'a Instance>,
    width: u32,
    height: u32,
) -> Camera {
    let (mut lo, mut hi) = (
        glam::Vec3::splat(f32::INFINITY),
        glam::Vec3::splat(f32::NEG_INFINITY),
    );
    for inst in instances {
        for p in &inst.mesh.positions {
            let w = inst.transform.transform_point3(*p);
            lo = lo.min(w);
            hi = hi.max(w);
        }
    }
    Camera::framing(lo, hi, width as f32 / height as f32, 40.0)
}

fn load_mesh(ctx: &Ctx, asset: &str) -> anyhow::Result<Scene> {
    let path = ctx.assets.join(asset);
    Ok(aokit::mesh::io::load(&path)?)
}

/// Self-occlusion: each mesh alone, every vertex method (and the inter-object methods, which
/// should show nothing here), judged against eq. 1.
pub fn self_occlusion(ctx: &Ctx) -> anyhow::Result<Vec<Value>> {
    let mut tables = Vec::new();
    for &(id, asset) in ctx.suite.meshes {
        ctx.stage(&format!("self-occlusion: {asset}"));
        let frames = vec![(0.0, load_mesh(ctx, asset)?)];
        let mut rows = rows_for(ctx, ReceiverKind::Vertices, false, f32::INFINITY);
        rows.extend(inter_rows(ctx, ReceiverKind::Vertices, f32::INFINITY));
        let ran = run_planned(ctx, rows, &frames, &Receivers::Vertices)?;
        let (w, h) = ctx.suite.picture;
        let camera = framing(&frames[0].1, w, h);
        tables.push(judge(
            ctx,
            TableSpec {
                id: format!("self-{id}"),
                title: format!("Self-occlusion: {asset}"),
                about: format!(
                    "Per-vertex AO of {asset} alone (eq. 1, unbounded distance); the captured self-occlusion is against visibility 1."
                ),
                input: asset.into(),
                frames: &frames,
                receivers: Receivers::Vertices,
                max_distance: f32::INFINITY,
                reference_samples: ctx.suite.reference_samples,
                truth: OccluderSet::All,
                baselines: vec![("self-occlusion", Baseline::Open)],
                pictures: Pictures::Vertices { camera, frame: 0 },
            },
            &ran,
        )?);
    }
    Ok(tables)
}

/// The rigid-object scene: its frames over the first half of its animation (the objects
/// approach; the second half mirrors it), per vertex for everything and per pixel for the
/// image-space methods.
pub fn rigid_scene(ctx: &Ctx) -> anyhow::Result<Vec<Value>> {
    let asset = "scenes/contact.json";
    ctx.stage(&format!("inter-object: {asset}"));
    let file = aokit::mesh::io::scene_file::load_scene_file(&ctx.assets.join(asset))?;
    let n = ctx.suite.scene_frames.max(1);
    let half = file.duration * 0.5;
    let times: Vec<f32> = if n == 1 {
        vec![half]
    } else {
        (0..n).map(|k| half * k as f32 / (n - 1) as f32).collect()
    };
    let frames: Vec<(f32, Scene)> = times.iter().map(|&t| (t, file.at(t))).collect();
    let last = frames.len() - 1;
    let (w, h) = ctx.suite.picture;
    let camera = framing(&frames[last].1, w, h);
    let mut tables = Vec::new();

    let rows = rows_for(ctx, ReceiverKind::Vertices, false, f32::INFINITY);
    let ran = run_planned(ctx, rows, &frames, &Receivers::Vertices)?;
    tables.push(judge(
        ctx,
        TableSpec {
            id: "scene-all".into(),
            title: "Rigid objects, every occluder".into(),
            about: format!(
                "Per-vertex AO of {asset} over {} frames (t = {}), judged against eq. 1 with every object; the captured inter-object occlusion is against each object alone (occluders=own).",
                frames.len(),
                join_times(&times)
            ),
            input: asset.into(),
            frames: &frames,
            receivers: Receivers::Vertices,
            max_distance: f32::INFINITY,
            reference_samples: ctx.suite.reference_samples,
            truth: OccluderSet::All,
            baselines: vec![("inter-object", Baseline::Truth(OccluderSet::Own))],
            pictures: Pictures::Vertices {
                camera,
                frame: last,
            },
        },
        &ran,
    )?);

    ctx.stage(&format!("inter-object methods: {asset}"));
    let rows = rows_for(ctx, ReceiverKind::Vertices, true, f32::INFINITY);
    let ran = run_planned(ctx, rows, &frames, &Receivers::Vertices)?;
    tables.push(judge(
        ctx,
        TableSpec {
            id: "scene-others".into(),
            title: "Rigid objects, other objects only".into(),
            about: format!(
                "The inter-object methods on {asset} over the same frames, judged against the occlusion by the other objects only (occluders=others), as their papers define it; captured against visibility 1."
            ),
            input: asset.into(),
            frames: &frames,
            receivers: Receivers::Vertices,
            max_distance: f32::INFINITY,
            reference_samples: ctx.suite.reference_samples,
            truth: OccluderSet::Others,
            baselines: vec![("inter-object", Baseline::Open)],
            pictures: Pictures::Vertices {
                camera,
                frame: last,
            },
        },
        &ran,
    )?);

    // Image space: the last frame (objects closest), and the bunny alone.
    let (w, h) = ctx.suite.view;
    let view_frames = vec![(times[last], file.at(times[last]))];
    let camera = framing(&view_frames[0].1, w, h);
    tables.push(pixel_table(
        ctx,
        "view-scene",
        "Image space: rigid objects",
        format!(
            "Per-pixel AO of {asset} at t = {}, {w}×{h}; the captured inter-object occlusion is against each object alone.",
            times[last]
        ),
        asset,
        &view_frames,
        &camera,
        vec![("inter-object", Baseline::Truth(OccluderSet::Own))],
    )?);
    let bunny = ctx.suite.meshes[0].1;
    let bunny_frames = vec![(0.0, load_mesh(ctx, bunny)?)];
    let camera = framing(&bunny_frames[0].1, w, h);
    tables.push(pixel_table(
        ctx,
        "view-self",
        &format!("Image space: {bunny} alone"),
        format!("Per-pixel AO of {bunny} alone, {w}×{h}; the captured self-occlusion is against visibility 1."),
        bunny,
        &bunny_frames,
        &camera,
        vec![("self-occlusion", Baseline::Open)],
    )?);
    Ok(tables)
}

fn join_times(times: &[f32]) -> String {
    times
        .iter()
        .map(|t| format!("{t}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The image-space methods (and reference rows) on a view, within a tenth of the diagonal.
#[allow(clippy::too_many_arguments)]
fn pixel_table(
    ctx: &Ctx,
    id: &str,
    title: &str,
    about: String,
    input: &str,
    frames: &[(f32, Scene)],
    camera: &Camera,
    baselines: Vec<(&'static str, Baseline)>,
) -> anyhow::Result<Value> {
    ctx.stage(&format!("image space: {title}"));
    let (width, height) = ctx.suite.view;
    let max_distance = screen_radius_default(f32::INFINITY, &frames[0].1.world_mesh());
    let receivers = Receivers::Pixels {
        camera,
        width,
        height,
    };
    let rows = rows_for(ctx, ReceiverKind::Pixels, false, max_distance);
    let ran = run_planned(ctx, rows, frames, &receivers)?;
    judge(
        ctx,
        TableSpec {
            id: id.into(),
            title: title.into(),
            about: format!(
                "{about} Max distance {max_distance:.4} (a tenth of the scene's diagonal)."
            ),
            input: input.into(),
            frames,
            receivers,
            max_distance,
            reference_samples: ctx.suite.pixel_reference_samples,
            truth: OccluderSet::All,
            baselines,
            pictures: Pictures::Pixels {
                frame: frames.len() - 1,
            },
        },
        &ran,
    )
}

/// `n` items spread over `items` (both ends), or all of them.
fn spread<T: Clone>(items: &[T], n: usize) -> Vec<T> {
    if items.len() <= n || n == 0 {
        return items.to_vec();
    }
    if n == 1 {
        return vec![items[items.len() / 2].clone()];
    }
    (0..n)
        .map(|k| items[k * (items.len() - 1) / (n - 1)].clone())
        .collect()
}

/// Each pose's mesh as a one-object scene, at the pose's time.
fn posed_frames(c: &Character, poses: &[PoseRef]) -> Vec<(f32, Scene)> {
    poses
        .iter()
        .map(|p| {
            let k = c.clip_index(&p.clip).expect("a clip of the character");
            let mesh = c.pose(&c.locals_at(k, p.time));
            (p.time, Scene::from_mesh(mesh, Default::default()))
        })
        .collect()
}

/// A skinned character: both pose models trained on its training poses, judged with every
/// vertex method on held-out poses (between the training frames; a clip left out), and the
/// image-space methods on a view of held-out poses.
pub fn character(ctx: &Ctx, case: &CharacterCase) -> anyhow::Result<(Vec<Value>, Value)> {
    let path = ctx.assets.join(case.asset);
    ctx.stage(&format!("character: {}", case.asset));
    let c = load_character(&path, true)?;
    let test_clip = case
        .test_clip
        .map(|n| c.clip_index(n).map_err(|e| e.with_path(&path)))
        .transpose()?;
    let train_clips: Vec<usize> = (0..c.clips.len())
        .filter(|&k| Some(k) != test_clip)
        .collect();
    let s = ctx.suite;
    let train = poses(&c, &train_clips, s.training_frames, false);
    ctx.stage(&format!(
        "  training reference: {} poses at {} rays",
        train.len(),
        s.training_samples
    ));
    let t = Instant::now();
    let set = pose_set(&c, &train, Encoding::Matrix, s.training_samples, ctx.seed)?;
    let training_reference_s = t.elapsed().as_secs_f64();
    let models = train_models(ctx, &c, &set)?;
    // The rest pose's AO, carried by the skin: what a method that does not follow the
    // deformation would show.
    let rest_scene = vec![(0.0, Scene::from_mesh(c.rest.clone(), Default::default()))];
    let (rest, _) = reference_truth(
        &rest_scene,
        &Receivers::Vertices,
        s.reference_samples,
        f32::INFINITY,
        ctx.seed.wrapping_add(1),
        OccluderSet::All,
        &no_progress,
    )?;
    let rest = rest.into_iter().next().expect("one frame").visibility;

    let mut groups = vec![(
        "between",
        "between training frames".to_string(),
        spread(
            &poses(&c, &train_clips, s.training_frames, true),
            s.held_out_poses,
        ),
    )];
    if let Some(k) = test_clip {
        groups.push((
            "clip",
            format!("clip {} (not trained on)", c.clips[k].name),
            spread(&poses(&c, &[k], s.training_frames, false), s.held_out_poses),
        ));
    }
    let stored = train.len() * c.rest.vertex_count() * 4;
    let mut tables = Vec::new();
    for (gid, group, poses) in &groups {
        ctx.stage(&format!("  held-out poses: {group}"));
        let frames = posed_frames(&c, poses);
        let mut rows = rows_for(ctx, ReceiverKind::Vertices, false, f32::INFINITY);
        rows.extend(inter_rows(ctx, ReceiverKind::Vertices, f32::INFINITY));
        let mut ran = run_planned(ctx, rows, &frames, &Receivers::Vertices)?;
        ran.extend(model_rows(&c, &models, poses, training_reference_s)?);
        let mid = frames.len() / 2;
        let (w, h) = s.picture;
        let camera = framing(&frames[mid].1, w, h);
        tables.push(judge(
            ctx,
            TableSpec {
                id: format!("character-{}-{gid}", case.id),
                title: format!("Character {}: {group}", case.asset),
                about: format!(
                    "Per-vertex self-occlusion of {} at {} held-out poses ({group}); the pose models were trained on {} poses of clips {}. Captured deformation is against the rest pose's AO carried by the skin; captured self-occlusion against visibility 1.",
                    case.asset,
                    poses.len(),
                    train.len(),
                    train_clips.iter().map(|&k| c.clips[k].name.as_str()).collect::<Vec<_>>().join(", "),
                ),
                input: case.asset.into(),
                frames: &frames,
                receivers: Receivers::Vertices,
                max_distance: f32::INFINITY,
                reference_samples: s.reference_samples,
                truth: OccluderSet::All,
                baselines: vec![
                    ("deformation", Baseline::Values(vec![rest.clone(); frames.len()])),
                    ("self-occlusion", Baseline::Open),
                ],
                pictures: Pictures::Vertices { camera, frame: mid },
            },
            &ran,
        )?);
    }

    // Image space on the deforming character: a few held-out poses under one camera.
    let view_poses = spread(&groups[0].2, s.view_poses);
    let frames = posed_frames(&c, &view_poses);
    let (w, h) = s.view;
    // One camera holding every pose.
    let camera = framing_of(frames.iter().flat_map(|(_, f)| f.instances()), w, h);
    let stale: Vec<Vec<f32>> = frames
        .iter()
        .map(|(_, f)| VertexPicture::new(&f.world_mesh(), &camera, w, h).image(&rest))
        .collect();
    tables.push(pixel_table(
        ctx,
        &format!("character-{}-view", case.id),
        &format!("Image space: character {}", case.asset),
        format!(
            "Per-pixel AO of {} at {} held-out poses, {w}×{h}; captured deformation is against the rest pose's AO carried by the skin and interpolated over the posed mesh.",
            case.asset,
            frames.len()
        ),
        case.asset,
        &frames,
        &camera,
        vec![
            ("deformation", Baseline::Values(stale)),
            ("self-occlusion", Baseline::Open),
        ],
    )?);
    let info = json!({
        "asset": case.asset,
        "vertices": c.rest.vertex_count(),
        "training_poses": train.len(),
        "training_clips": train_clips.iter().map(|&k| c.clips[k].name.clone()).collect::<Vec<_>>(),
        "test_clip": case.test_clip,
        "training_samples": s.training_samples,
        "training_reference_s": training_reference_s,
        "stored_training_bytes": stored,
        "models": models.iter().map(|(f, fit)| json!({
            "model": f.model.name(), "fit_s": fit, "bytes": f.model.bytes(),
            "ratio_to_training_ao": stored as f64 / f.model.bytes().max(1) as f64,
        })).collect::<Vec<_>>(),
    });
    Ok((tables, info))
}

/// Each pose model trained at its defaults on the training poses, with its fitting time.
fn train_models(
    ctx: &Ctx,
    c: &aokit::animated::skin::Character,
    set: &aokit::animated::PoseSet,
) -> anyhow::Result<Vec<(ModelFile, f64)>> {
    let mut models = Vec::new();
    for entry in MODELS {
        ctx.stage(&format!("  training {}", entry.name));
        let encoding = model_entry(entry.name)?.default_features;
        let set = with_features(c, set, encoding)?;
        let t = Instant::now();
        let model = (entry.train)(&set, &Params::new())?;
        let fit_s = t.elapsed().as_secs_f64();
        let file = ModelFile {
            model,
            encoding,
            character: aokit::occluder::fingerprint(&c.rest),
            vertices: c.rest.vertex_count(),
            poses: set.poses.clone(),
        };
        models.push((file, fit_s));
    }
    Ok(models)
}

/// The pose models' rows on held-out `poses`: each pose's visibility from its trained model.
fn model_rows(
    c: &aokit::animated::skin::Character,
    models: &[(ModelFile, f64)],
    poses: &[aokit::animated::PoseRef],
    training_reference_s: f64,
) -> anyhow::Result<Vec<Ran>> {
    let mut ran = Vec::new();
    for (file, fit_s) in models {
        let mut outputs = Vec::new();
        let mut seconds = 0.0;
        let mut out = vec![0.0; c.rest.vertex_count()];
        let guard = aokit::animated::Guard::of_file(c, file)?;
        for p in poses {
            let k = c.clip_index(&p.clip)?;
            let locals = c.locals_at(k, p.time);
            seconds += timed_evaluation(c, file, &guard, &locals, &mut out);
            outputs.push(AoOutput {
                visibility: out.clone(),
                ..Default::default()
            });
        }
        let mut params = file.model.params();
        params.insert("features".into(), file.encoding.name().into());
        ran.push(Ran {
            method: file.model.name().into(),
            preset: "default".into(),
            representative: true,
            run: RowRun {
                params,
                // Training: the training poses' reference and the fit.
                precompute_s: training_reference_s + fit_s,
                evaluate_s: seconds / poses.len() as f64,
                memory_bytes: file.model.bytes(),
                outputs,
            },
        });
    }
    Ok(ran)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn representative_presets() {
        let rep = |n: &str| representative(registry::info(n).unwrap());
        assert_eq!(rep("reference"), "default");
        assert_eq!(rep("hemiraster"), "m32");
        assert_eq!(rep("lightsphere"), "258x512");
        assert_eq!(rep("gtao"), "medium");
    }

    #[test]
    fn spread_keeps_both_ends() {
        let v: Vec<u32> = (0..10).collect();
        assert_eq!(spread(&v, 3), vec![0, 4, 9]);
        assert_eq!(spread(&v, 1), vec![5]);
        assert_eq!(spread(&v, 20), v);
    }
}
