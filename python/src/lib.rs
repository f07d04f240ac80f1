//! `aokit._aokit`: the native half of the Python package (the Python half, `aokit/__init__.py`,
//! holds the keyword arguments, the trimesh helper and the Ray driver).
//!
//! Every function runs the command line's own code (`aokit_cli`): the same parameter
//! assembly as `aokit bake`'s options, the same bake, texture, render, compare and batch, so a
//! value from Python is the command's value for the same mesh and options, bit for bit. The GIL
//! is released while aokit works; errors are raised as `aokit.AokitError` with the command's
//! one-line message.
//!
//! Arrays: positions and normals are read from float32 or float64 arrays of shape (n, 3),
//! faces from any integer array of shape (m, 3), in whatever strides numpy hands over; they
//! are copied once, into the mesh aokit builds (which owns its arrays, as the BVH and every
//! method need).

use aokit::mesh::{Mesh, MeshStats};
use aokit::method::{Params, ReceiverKind, Receivers};
use aokit::scene::Scene;
use aokit_cli::common::AoOptions;
use glam::{Vec2, Vec3};
use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray2, PyReadonlyArray3, PyUntypedArrayMethods};
use pyo3::exceptions::{PyException, PyTypeError};
use pyo3::prelude::*;
use serde_json::Value;

pyo3::create_exception!(_aokit, AokitError, PyException);

fn err(e: anyhow::Error) -> PyErr {
    AokitError::new_err(format!("{e:#}"))
}

/// Rows of an (n, K) float array, float32 or float64.
fn float_rows<const K: usize>(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<[f32; K]>> {
    fn rows<T: Copy + numpy::Element, const K: usize>(
        a: PyReadonlyArray2<'_, T>,
        what: &str,
        f: impl Fn(T) -> f32,
    ) -> PyResult<Vec<[f32; K]>> {
        let v = a.as_array();
        if v.ncols() != K {
            return Err(AokitError::new_err(format!(
                "{what}: expected shape (n, {K}), got {:?}",
                a.shape()
            )));
        }
        Ok(v.rows()
            .into_iter()
            .map(|r| std::array::from_fn(|k| f(r[k])))
            .collect())
    }
    if let Ok(a) = obj.extract::<PyReadonlyArray2<'_, f32>>() {
        return rows(a, what, |x| x);
    }
    if let Ok(a) = obj.extract::<PyReadonlyArray2<'_, f64>>() {
        return rows(a, what, |x| x as f32);
    }
    Err(PyTypeError::new_err(format!(
        "{what} must be a float32 or float64 numpy array of shape (n, {K})"
    )))
}

fn vec3s(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<Vec3>> {
    Ok(float_rows::<3>(obj, what)?
        .into_iter()
        .map(Vec3::from_array)
        .collect())
}

/// Triangles from an (m, 3) integer array of any integer type.
fn faces(obj: &Bound<'_, PyAny>) -> PyResult<Vec<[u32; 3]>> {
    fn rows<T: Copy + numpy::Element + TryInto<u32> + std::fmt::Display>(
        a: PyReadonlyArray2<'_, T>,
    ) -> PyResult<Vec<[u32; 3]>> {
        let v = a.as_array();
        if v.ncols() != 3 {
            return Err(AokitError::new_err(format!(
                "faces: expected shape (m, 3) (triangles), got {:?}",
                a.shape()
            )));
        }
        let mut out = Vec::with_capacity(v.nrows());
        for (t, r) in v.rows().into_iter().enumerate() {
            let mut tri = [0u32; 3];
            for k in 0..3 {
                tri[k] = r[k].try_into().map_err(|_| {
                    AokitError::new_err(format!(
                        "faces: face {t} has index {} (indices are 0 to 2^32 − 1)",
                        r[k]
                    ))
                })?;
            }
            out.push(tri);
        }
        Ok(out)
    }
    macro_rules! try_type {
        ($($t:ty),*) => {$(
            if let Ok(a) = obj.extract::<PyReadonlyArray2<'_, $t>>() {
                return rows(a);
            }
        )*};
    }
    try_type!(i64, i32, u32, u64, i16, u16, u8, i8);
    Err(PyTypeError::new_err(
        "faces must be an integer numpy array of shape (m, 3)",
    ))
}

/// Per-vertex (n, 2) or per-corner (m, 3, 2) texture coordinates, glTF's convention (v down).
fn uvs(obj: &Bound<'_, PyAny>, triangles: &[[u32; 3]], n: usize) -> PyResult<Vec<[Vec2; 3]>> {
    if let Ok(a) = obj.extract::<PyReadonlyArray3<'_, f32>>() {
        return corners(a.as_array().mapv(|x| x as f64).view(), triangles.len());
    }
    if let Ok(a) = obj.extract::<PyReadonlyArray3<'_, f64>>() {
        return corners(a.as_array(), triangles.len());
    }
    let per_vertex = float_rows::<2>(obj, "uvs")?;
    if per_vertex.len() != n {
        return Err(AokitError::new_err(format!(
            "uvs: {} rows for {n} vertices (give one UV per vertex, or (m, 3, 2) per corner)",
            per_vertex.len()
        )));
    }
    Ok(triangles
        .iter()
        .map(|t| {
            t.map(|i| {
                per_vertex
                    .get(i as usize)
                    .map_or(Vec2::ZERO, |&u| Vec2::from_array(u))
            })
        })
        .collect())
}

fn corners(a: numpy::ndarray::ArrayView3<'_, f64>, m: usize) -> PyResult<Vec<[Vec2; 3]>> {
    if a.shape() != [m, 3, 2] {
        return Err(AokitError::new_err(format!(
            "uvs: per-corner UVs need shape ({m}, 3, 2), got {:?}",
            a.shape()
        )));
    }
    Ok((0..m)
        .map(|t| std::array::from_fn(|k| Vec2::new(a[[t, k, 0]] as f32, a[[t, k, 1]] as f32)))
        .collect())
}

/// The mesh of the arrays, checked as a file's would be.
fn mesh_of(
    vertices: &Bound<'_, PyAny>,
    faces_obj: &Bound<'_, PyAny>,
    normals: Option<&Bound<'_, PyAny>>,
    uv: Option<&Bound<'_, PyAny>>,
) -> PyResult<(Mesh, MeshStats)> {
    let positions = vec3s(vertices, "vertices")?;
    let triangles = faces(faces_obj)?;
    let normals = normals.map(|n| vec3s(n, "normals")).transpose()?;
    let corner_uvs = uv
        .map(|u| uvs(u, &triangles, positions.len()))
        .transpose()?;
    Mesh::from_parts_with_corner_uvs(positions, triangles, normals, corner_uvs)
        .map_err(|e| err(e.into()))
}

/// The options of a call: `aokit bake`'s, by the same names.
struct Options {
    method: String,
    params: String,
    ao: AoOptions,
}

fn options(json: &str) -> anyhow::Result<Options> {
    let v: Value = serde_json::from_str(json)?;
    let text = |k: &str| v.get(k).and_then(Value::as_str).map(str::to_string);
    let max_distance = v
        .get("max_distance")
        .and_then(Value::as_f64)
        .map(|d| d as f32);
    if let Some(d) = max_distance {
        if d.is_nan() || d <= 0.0 {
            anyhow::bail!("max_distance must be positive, got {d}");
        }
    }
    let ao = AoOptions {
        samples: v
            .get("samples")
            .and_then(Value::as_u64)
            .map(|s| u32::try_from(s).map_err(|_| anyhow::anyhow!("samples {s} is too many")))
            .transpose()?,
        max_distance,
        seed: v.get("seed").and_then(Value::as_u64),
        threads: None,
        quiet: true,
        invert: v.get("invert").and_then(Value::as_bool).unwrap_or(false),
        time: 0.0,
        preset: text("preset"),
        environment: text("environment").map(Into::into),
        max_memory: None,
        not_occluder: Vec::new(),
        not_receiver: Vec::new(),
    };
    Ok(Options {
        method: text("method").unwrap_or_else(|| "reference".into()),
        params: text("params").unwrap_or_default(),
        ao,
    })
}

impl Options {
    fn params(&self) -> anyhow::Result<Params> {
        self.ao
            .params_for(&self.method, &Params::parse_list(&self.params)?)
    }

    fn method(&self) -> anyhow::Result<Box<dyn aokit::method::AoMethod>> {
        Ok(aokit::registry::create(&self.method, &self.params()?)?)
    }

    fn written(&self, visibility: Vec<f32>) -> Vec<f32> {
        let q = self.ao.quantity();
        visibility
            .into_iter()
            .map(|v| q.from_visibility(v))
            .collect()
    }
}

/// Runs `f` on a pool of `threads` workers (None: rayon's global pool, every core); results
/// do not depend on the count.
fn with_threads<T: Send>(
    threads: Option<usize>,
    f: impl FnOnce() -> anyhow::Result<T> + Send,
) -> anyhow::Result<T> {
    match threads {
        None => f(),
        Some(0) => anyhow::bail!("threads must be at least 1"),
        Some(n) => rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()?
            .install(f),
    }
}

fn receives(o: &Options, kind: ReceiverKind, what: &str) -> anyhow::Result<()> {
    if !aokit::registry::info(&o.method)?.receivers.contains(&kind) {
        anyhow::bail!(
            "method '{}' has no {what} receivers (see aokit.methods())",
            o.method
        );
    }
    Ok(())
}

/// Per-vertex visibility (or, with an environment, RGB radiance) of the mesh: `aokit bake`.
#[pyfunction]
#[pyo3(signature = (vertices, faces, normals, options, threads))]
fn bake<'py>(
    py: Python<'py>,
    vertices: &Bound<'py, PyAny>,
    faces: &Bound<'py, PyAny>,
    normals: Option<&Bound<'py, PyAny>>,
    options: &str,
    threads: Option<usize>,
) -> PyResult<Bound<'py, PyAny>> {
    let (mesh, stats) = mesh_of(vertices, faces, normals, None)?;
    let o = self::options(options).map_err(err)?;
    let (values, rgb) = py
        .detach(|| {
            with_threads(threads, || {
                receives(&o, ReceiverKind::Vertices, "vertex")?;
                let method = o.method()?;
                let scene = Scene::from_mesh(mesh, stats);
                let (_, out, _) = aokit_cli::bake::compute(
                    &scene,
                    &mut aokit::method::FrameSequence::new(method.as_ref()),
                    true,
                )?;
                Ok((o.written(out.visibility), out.radiance))
            })
        })
        .map_err(err)?;
    match rgb {
        Some(rgb) => {
            let n = rgb.len();
            let flat: Vec<f32> = rgb.into_iter().flat_map(|c| c.to_array()).collect();
            Ok(PyArray1::from_vec(py, flat).reshape([n, 3])?.into_any())
        }
        None => Ok(PyArray1::from_vec(py, values).into_any()),
    }
}

/// Visibility at points with unit normals (receivers `Points`).
#[pyfunction]
#[pyo3(signature = (vertices, faces, normals, points, point_normals, options, threads))]
#[allow(clippy::too_many_arguments)]
fn bake_points<'py>(
    py: Python<'py>,
    vertices: &Bound<'py, PyAny>,
    faces: &Bound<'py, PyAny>,
    normals: Option<&Bound<'py, PyAny>>,
    points: &Bound<'py, PyAny>,
    point_normals: &Bound<'py, PyAny>,
    options: &str,
    threads: Option<usize>,
) -> PyResult<Bound<'py, PyArray1<f32>>> {
    let (mesh, stats) = mesh_of(vertices, faces, normals, None)?;
    let positions = vec3s(points, "points")?;
    let dirs = vec3s(point_normals, "point_normals")?;
    if positions.len() != dirs.len() {
        return Err(AokitError::new_err(format!(
            "{} points but {} point normals",
            positions.len(),
            dirs.len()
        )));
    }
    if let Some(i) = positions.iter().position(|p| !p.is_finite()) {
        return Err(AokitError::new_err(format!("point {i} is not finite")));
    }
    let unit: Vec<Vec3> = dirs.iter().map(|d| d.normalize_or_zero()).collect();
    if let Some(i) = unit.iter().position(|d| *d == Vec3::ZERO || !d.is_finite()) {
        return Err(AokitError::new_err(format!(
            "point normal {i} is zero or not finite"
        )));
    }
    let o = self::options(options).map_err(err)?;
    let values = py
        .detach(|| {
            with_threads(threads, || {
                receives(&o, ReceiverKind::Points, "point")?;
                let method = o.method()?;
                let mut method = method.prepare(&Scene::from_mesh(mesh, stats))?;
                let out = method.evaluate(
                    &Receivers::Points {
                        positions: &positions,
                        normals: &unit,
                    },
                    &aokit::method::no_progress,
                )?;
                Ok(o.written(out.visibility))
            })
        })
        .map_err(err)?;
    Ok(PyArray1::from_vec(py, values))
}

/// A size × size AO texture in the mesh's UV layout: `aokit bake --texture SIZE -o OUT.png`'s
/// values before quantization (rows from the top, glTF's v).
#[pyfunction]
#[pyo3(signature = (vertices, faces, normals, uvs, size, margin, supersample, denoise, options, threads))]
#[allow(clippy::too_many_arguments)]
fn bake_texture<'py>(
    py: Python<'py>,
    vertices: &Bound<'py, PyAny>,
    faces: &Bound<'py, PyAny>,
    normals: Option<&Bound<'py, PyAny>>,
    uvs: &Bound<'py, PyAny>,
    size: u32,
    margin: u32,
    supersample: u32,
    denoise: bool,
    options: &str,
    threads: Option<usize>,
) -> PyResult<Bound<'py, PyAny>> {
    let (mesh, stats) = mesh_of(vertices, faces, normals, Some(uvs))?;
    let o = self::options(options).map_err(err)?;
    let values = py
        .detach(|| {
            with_threads(threads, || {
                if size == 0 || size > 16384 {
                    anyhow::bail!("size {size} is not within 1..=16384");
                }
                if supersample == 0 {
                    anyhow::bail!("supersample must be at least 1");
                }
                receives(&o, ReceiverKind::Points, "point")?;
                aokit::texture::UvTiles::of(&mesh, size)?;
                let layout = aokit::texture::TexelLayout::new_tiled(
                    &mesh,
                    size,
                    supersample,
                    aokit::texture::Tiling::Wrap,
                )?;
                if layout.samples.is_empty() {
                    anyhow::bail!("no texel to bake: the UVs cover no texel");
                }
                let (params, _) =
                    aokit_cli::texture::texel_params(&o.ao, &o.method, &o.params, supersample)?;
                let method = aokit::registry::create(&o.method, &params)?;
                let mut method = method.prepare(&Scene::from_mesh(mesh, stats))?;
                let (_, values, _) = aokit_cli::texture::bake_layout(
                    method.as_mut(),
                    &layout,
                    size,
                    margin,
                    denoise,
                    &aokit::method::no_progress,
                )?;
                Ok(o.written(values))
            })
        })
        .map_err(err)?;
    let s = size as usize;
    Ok(PyArray1::from_vec(py, values).reshape([s, s])?.into_any())
}

/// Per-pixel AO of a camera view: `aokit render`'s values before quantization.
#[pyfunction]
#[pyo3(signature = (vertices, faces, normals, width, height, eye, target, up, fov, options, threads))]
#[allow(clippy::too_many_arguments)]
fn render<'py>(
    py: Python<'py>,
    vertices: &Bound<'py, PyAny>,
    faces: &Bound<'py, PyAny>,
    normals: Option<&Bound<'py, PyAny>>,
    width: u32,
    height: u32,
    eye: Option<[f32; 3]>,
    target: Option<[f32; 3]>,
    up: Option<[f32; 3]>,
    fov: f32,
    options: &str,
    threads: Option<usize>,
) -> PyResult<Bound<'py, PyAny>> {
    let (mesh, stats) = mesh_of(vertices, faces, normals, None)?;
    let o = self::options(options).map_err(err)?;
    let values = py
        .detach(|| {
            with_threads(threads, || {
                aokit_cli::render::check_size(width, height)?;
                let scene = Scene::from_mesh(mesh, stats);
                let view = aokit_cli::render::ViewArgs {
                    eye: eye.map(Vec3::from_array),
                    target: target.map(Vec3::from_array),
                    up: up.map(Vec3::from_array),
                    fov,
                };
                let camera = view.camera(&scene, width, height, true)?;
                let (out, _) = aokit_cli::render::render_values(
                    &scene,
                    &camera,
                    width,
                    height,
                    &o.method,
                    &o.params()?,
                    true,
                )?;
                Ok(o.written(out.visibility))
            })
        })
        .map_err(err)?;
    Ok(PyArray1::from_vec(py, values)
        .reshape([height as usize, width as usize])?
        .into_any())
}

/// Runs an `aokit` command line in this process (the first item is the program's name);
/// `compare` uses it with `--json FILE --no-table`.
#[pyfunction]
#[pyo3(signature = (argv, threads))]
fn run_command(py: Python<'_>, argv: Vec<String>, threads: Option<usize>) -> PyResult<()> {
    py.detach(|| with_threads(threads, || aokit_cli::run_args(&argv)))
        .map_err(err)
}

/// A mesh file's world-space mesh: (vertices, faces, normals, corner UVs or None).
#[pyfunction]
#[allow(clippy::type_complexity)]
fn load<'py>(
    py: Python<'py>,
    path: std::path::PathBuf,
) -> PyResult<(
    Bound<'py, PyAny>,
    Bound<'py, PyAny>,
    Bound<'py, PyAny>,
    Option<Bound<'py, PyAny>>,
)> {
    let mesh = py
        .detach(|| -> anyhow::Result<Mesh> {
            let (scene, _) = aokit_cli::common::load(&path, true)?;
            Ok(scene.world_mesh())
        })
        .map_err(err)?;
    let (n, m) = (mesh.positions.len(), mesh.triangles.len());
    let flat3 = |v: &[Vec3]| v.iter().flat_map(|p| p.to_array()).collect::<Vec<f32>>();
    let vertices = PyArray1::from_vec(py, flat3(&mesh.positions)).reshape([n, 3])?;
    let normals = PyArray1::from_vec(py, flat3(&mesh.normals)).reshape([n, 3])?;
    let tris: Vec<u32> = mesh.triangles.iter().flatten().copied().collect();
    let faces = PyArray1::from_vec(py, tris).reshape([m, 3])?;
    let uvs = match &mesh.corner_uvs {
        Some(c) => {
            let flat: Vec<f32> = c.iter().flatten().flat_map(|u| u.to_array()).collect();
            Some(PyArray1::from_vec(py, flat).reshape([m, 3, 2])?.into_any())
        }
        None => None,
    };
    Ok((
        vertices.into_any(),
        faces.into_any(),
        normals.into_any(),
        uvs,
    ))
}

/// The registered methods and pose models, as JSON.
#[pyfunction]
fn methods() -> String {
    let spec = |p: &aokit::method::ParamSpec| serde_json::json!({
        "name": p.name, "default": p.default, "help": p.help,
        "unit": p.unit, "valid": p.valid, "applies": p.applies,
    });
    let kind = |k: &ReceiverKind| match k {
        ReceiverKind::Vertices => "vertices",
        ReceiverKind::Points => "points",
        ReceiverKind::Pixels => "pixels",
    };
    let mut list: Vec<Value> = aokit::registry::methods()
        .into_iter()
        .map(|m| {
            serde_json::json!({
                "name": m.name, "title": m.title, "paper": m.paper,
                "receivers": m.receivers.iter().map(kind).collect::<Vec<_>>(),
                "params": m.params.iter().map(spec).collect::<Vec<_>>(),
                "presets": m.presets.iter().map(|p| serde_json::json!({
                    "name": p.name, "params": p.params, "compare": p.compare,
                })).collect::<Vec<_>>(),
                "inter_object": m.inter_object,
                "complexity": m.complexity,
                "pose_model": false,
            })
        })
        .collect();
    list.extend(aokit::animated::MODELS.iter().map(|m| {
        serde_json::json!({
            "name": m.name, "title": m.help, "receivers": ["vertices"],
            "params": m.params.iter().map(spec).collect::<Vec<_>>(),
            "pose_model": true,
        })
    }));
    Value::Array(list).to_string()
}

/// A batch's plan as JSON: `aokit batch`'s first stage.
#[pyfunction]
#[pyo3(signature = (input, output, sets, seed, shard))]
fn batch_plan(
    input: std::path::PathBuf,
    output: std::path::PathBuf,
    sets: Vec<String>,
    seed: Option<u64>,
    shard: Option<String>,
) -> PyResult<String> {
    let shard = shard
        .as_deref()
        .map(aokit_cli::batch::parse_shard)
        .transpose()
        .map_err(err)?;
    let plan = aokit_cli::batch::plan(&input, &output, &sets, seed, shard).map_err(err)?;
    Ok(plan.to_json().to_string())
}

/// One asset of a plan, baked (or found current) into `output`: the result as JSON. Never
/// raises for the asset's own failure, which is its result.
#[pyfunction]
#[pyo3(signature = (asset, output, force, threads))]
fn batch_asset(
    py: Python<'_>,
    asset: &str,
    output: std::path::PathBuf,
    force: bool,
    threads: Option<usize>,
) -> PyResult<String> {
    let asset = serde_json::from_str::<Value>(asset)
        .map_err(anyhow::Error::from)
        .and_then(|v| aokit_cli::batch::Asset::from_json(&v))
        .map_err(err)?;
    py.detach(|| {
        with_threads(threads, || {
            std::fs::create_dir_all(&output).map_err(|e| aokit::error::Error::io(&output, &e))?;
            Ok(aokit_cli::batch::run_asset(&asset, &output, force)
                .to_json()
                .to_string())
        })
    })
    .map_err(err)
}

/// Writes a batch's summary from its plan and its results (JSON, in the plan's order);
/// returns the summary's JSON.
#[pyfunction]
fn batch_summary(plan: &str, results: Vec<String>, output: std::path::PathBuf) -> PyResult<String> {
    let run = || -> anyhow::Result<String> {
        let plan = aokit_cli::batch::Plan::from_json(&serde_json::from_str(plan)?)?;
        let results = results
            .iter()
            .map(|r| aokit_cli::batch::AssetResult::from_json(&serde_json::from_str(r)?))
            .collect::<anyhow::Result<Vec<_>>>()?;
        if results.len() != plan.assets.len() {
            anyhow::bail!("{} results for {} assets", results.len(), plan.assets.len());
        }
        std::fs::create_dir_all(&output).map_err(|e| aokit::error::Error::io(&output, &e))?;
        aokit_cli::batch::write_summary(&plan, &results, &output)?;
        Ok(aokit_cli::batch::summary(&plan, &results).to_string())
    };
    run().map_err(err)
}

#[pymodule]
fn _aokit(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("AokitError", m.py().get_type::<AokitError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_function(wrap_pyfunction!(bake, m)?)?;
    m.add_function(wrap_pyfunction!(bake_points, m)?)?;
    m.add_function(wrap_pyfunction!(bake_texture, m)?)?;
    m.add_function(wrap_pyfunction!(render, m)?)?;
    m.add_function(wrap_pyfunction!(run_command, m)?)?;
    m.add_function(wrap_pyfunction!(load, m)?)?;
    m.add_function(wrap_pyfunction!(methods, m)?)?;
    m.add_function(wrap_pyfunction!(batch_plan, m)?)?;
    m.add_function(wrap_pyfunction!(batch_asset, m)?)?;
    m.add_function(wrap_pyfunction!(batch_summary, m)?)?;
    Ok(())
}
