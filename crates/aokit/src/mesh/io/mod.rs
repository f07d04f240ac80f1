//! Reading meshes and scenes (OBJ, PLY, glTF) and writing results (PLY, glTF, PNG).
//!
//! Every reader checks what a file can get wrong (see [`Mesh::from_parts`]) and reports it as one
//! line naming the file. Every writer goes through [`write_atomic`], so a failed write leaves no
//! partial file behind.

pub(crate) mod gltf_check;
mod gltf_io;
mod obj;
mod ply;
mod png;
pub mod scene_file;

pub use gltf_io::{
    add_occlusion_texture, write_gltf, write_gltf_rgb, write_textured_glb, OcclusionSummary,
};
pub use ply::{write_ply, write_ply_as, write_ply_rgb};
pub use png::{
    encode_png_gray8, encode_png_rgb8, write_png_gray16, write_png_gray8, write_png_rgb8,
};

use crate::error::{Error, ErrorKind, Result};
use crate::mesh::Mesh;
use crate::scene::Scene;
use std::io::Write;
use std::path::Path;

/// What a file's per-vertex or per-pixel values mean.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quantity {
    /// `1 − ao`: 1 = fully open (aokit's convention, glTF's `occlusionTexture`).
    Visibility,
    /// Eq. 1's `ao` itself: 1 = fully blocked (libigl's convention; `--invert`).
    Occlusion,
}

impl Quantity {
    /// The PLY property name.
    pub fn name(self) -> &'static str {
        match self {
            Quantity::Visibility => "visibility",
            Quantity::Occlusion => "occlusion",
        }
    }

    pub fn meaning(self) -> &'static str {
        match self {
            Quantity::Visibility => "visibility 1 = open",
            Quantity::Occlusion => "occlusion 1 = blocked",
        }
    }

    /// Converts visibility into this quantity.
    pub fn from_visibility(self, v: f32) -> f32 {
        match self {
            Quantity::Visibility => v,
            Quantity::Occlusion => 1.0 - v,
        }
    }
}

/// The formats aokit reads, by file extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    Obj,
    Ply,
    Gltf,
    Glb,
    /// An aokit scene file (`.json`, see [`scene_file`]).
    Scene,
}

impl Format {
    pub fn from_path(path: &Path) -> Result<Format> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .unwrap_or("")
            .to_ascii_lowercase();
        match ext.as_str() {
            "obj" => Ok(Format::Obj),
            "ply" => Ok(Format::Ply),
            "gltf" => Ok(Format::Gltf),
            "glb" => Ok(Format::Glb),
            "json" => Ok(Format::Scene),
            _ => Err(Error::new(
                ErrorKind::UnsupportedFormat,
                format!(
                    "unknown extension '{}' (expected .obj, .ply, .gltf, .glb or a .json scene)",
                    if ext.is_empty() { "<none>" } else { &ext }
                ),
            )
            .with_path(path)),
        }
    }
}

/// Options of [`load_with`].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LoadOptions {
    /// Which texture-coordinate set to read (glTF `TEXCOORD_n`; OBJ and PLY have only set 0).
    pub uv_set: usize,
    /// For scene files, the time (seconds) at which to pose the objects.
    pub time: f32,
}

/// Loads a mesh file into a scene.
pub fn load(path: &Path) -> Result<Scene> {
    load_with(path, &LoadOptions::default())
}

/// Loads a mesh file into a scene, with options.
pub fn load_with(path: &Path, options: &LoadOptions) -> Result<Scene> {
    let format = Format::from_path(path)?;
    if format == Format::Scene {
        if options.uv_set > 0 {
            return Err(Error::format("scene files carry no UV sets").with_path(path));
        }
        return Ok(scene_file::load_scene_file(path)?.at(options.time));
    }
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, &e))?;
    load_bytes_with(&bytes, format, path.parent(), options).map_err(|e| e.with_path(path))
}

/// Parses a mesh from memory. `base` resolves a glTF file's external buffers.
pub fn load_bytes(bytes: &[u8], format: Format, base: Option<&Path>) -> Result<Scene> {
    load_bytes_with(bytes, format, base, &LoadOptions::default())
}

/// [`load_bytes`] with options.
pub fn load_bytes_with(
    bytes: &[u8],
    format: Format,
    base: Option<&Path>,
    options: &LoadOptions,
) -> Result<Scene> {
    if options.uv_set > 0 && matches!(format, Format::Obj | Format::Ply) {
        return Err(Error::format(format!(
            "OBJ and PLY files have one UV set; set {} was asked for",
            options.uv_set
        )));
    }
    // The readers validate their input, but third-party parsers can still panic on inputs nobody
    // anticipated; a malformed file must give an error, never a crash.
    let result = std::panic::catch_unwind(|| match format {
        Format::Scene => std::str::from_utf8(bytes)
            .map_err(|_| Error::format("scene file is not UTF-8 text"))
            .and_then(|t| scene_file::parse(t, base.unwrap_or(Path::new("."))))
            .map(|s| s.at(options.time)),
        Format::Obj => obj::read_obj(bytes).map(|(m, s)| Scene::from_mesh(m, s)),
        Format::Ply => ply::read_ply(bytes).map(|(m, s)| Scene::from_mesh(m, s)),
        Format::Gltf | Format::Glb => gltf_io::read_gltf(bytes, base, options.uv_set),
    });
    match result {
        Ok(r) => r,
        Err(_) => Err(Error::format("malformed file (the parser gave up)")),
    }
}

/// Loads a single mesh: a scene's instances flattened into world space.
pub fn load_mesh(path: &Path) -> Result<(Mesh, crate::mesh::MeshStats)> {
    let scene = load(path)?;
    Ok((scene.world_mesh(), scene.stats))
}

/// Writes a file through a temporary sibling and a rename, so that readers never see a partial
/// file and a failure leaves nothing behind.
pub fn write_atomic(
    path: &Path,
    write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => std::path::PathBuf::from("."),
    };
    let name = path
        .file_name()
        .and_then(|n| n.to_str())
        .unwrap_or("output");
    let tmp = dir.join(format!(".{name}.tmp{}", std::process::id()));
    let result = (|| {
        let file = std::fs::File::create(&tmp)?;
        let mut w = std::io::BufWriter::new(file);
        write(&mut w)?;
        w.flush()?;
        w.into_inner().map_err(|e| e.into_error())?.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    result.map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        Error::io(path, &e)
    })
}

/// Checks values before they go into a file: never write NaN.
pub(crate) fn check_values(values: &[f32], expected: usize) -> Result<()> {
    if values.len() != expected {
        return Err(Error::parameter(format!(
            "{} values for {expected} vertices",
            values.len()
        )));
    }
    if values.iter().any(|v| !v.is_finite()) {
        return Err(Error::parameter("refusing to write non-finite values"));
    }
    Ok(())
}
