//! Reading meshes and scenes (OBJ, PLY, glTF) and writing results (PLY, glTF, PNG).
//!
//! Every reader checks what a file can get wrong (see [`Mesh::from_parts`]) and reports it as one
//! line naming the file. Every writer goes through [`write_atomic`], so a failed write leaves no
//! partial file behind.

pub(crate) mod gltf_check;
pub use crate::binfile::read_regular;
pub use gltf_check::uri_file as gltf_uri_file;

mod gltf_io;
mod obj;
mod ply;
mod ply_read;
mod png;
mod references;
pub mod scene_file;

pub use gltf_io::{
    add_occlusion_texture, add_vertex_occlusion, check_attribute_name, glb_bytes, gltf_summary,
    write_gltf, write_gltf_rgb, write_textured_glb, GltfSummary, OcclusionSummary, VertexAoSummary,
    VertexValues,
};
pub use ply::{write_ply, write_ply_as, write_ply_rgb};
pub use png::{
    encode_png_gray8, encode_png_rgb8, write_png_gray16, write_png_gray8, write_png_rgb8,
};
pub use references::ReferenceRoot;

use crate::error::{Error, ErrorKind, Result};
use crate::mesh::Mesh;
use crate::scene::Scene;
use std::io::Write;
use std::path::{Path, PathBuf};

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
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LoadOptions {
    /// Which texture-coordinate set to read (glTF `TEXCOORD_n`; OBJ and PLY have only set 0).
    pub uv_set: usize,
    /// For scene files, the time (seconds) at which to pose the objects.
    pub time: f32,
    /// Where the files the asset refers to may be (glTF buffers, a scene file's meshes).
    pub root: ReferenceRoot,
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
        let scene = scene_file::load_scene_file_within(path, &options.root)?.at(options.time);
        scene.check_world().map_err(|e| e.with_path(path))?;
        return Ok(scene);
    }
    // Not `/dev/zero` (read until memory runs out) nor a FIFO (blocks forever).
    let bytes = crate::binfile::read_regular(path)?;
    load_bytes_with(&bytes, format, path.parent(), options).map_err(|e| e.with_path(path))
}

/// The triangles a mesh file declares, read from its header alone (a PLY's `face` count, a glTF
/// file's index or position counts over the nodes that draw each mesh), so that a job can be
/// refused before its file is read. `None` for formats without a header (OBJ) and for scene
/// files (they bound their own total); a header that cannot be read gives `None` too, leaving
/// the error to the reader.
pub fn declared_triangles(path: &Path) -> Result<Option<usize>> {
    let format = Format::from_path(path)?;
    if !matches!(format, Format::Ply | Format::Glb | Format::Gltf) {
        return Ok(None);
    }
    crate::binfile::check_regular(path)?;
    use std::io::Read;
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, &e))?;
    // Appends the next `limit` bytes of the file (fewer where it ends) to `bytes`.
    let next = |bytes: &mut Vec<u8>, limit: u64| -> Result<()> {
        (&file)
            .take(limit)
            .read_to_end(bytes)
            .map_err(|e| Error::io(path, &e))?;
        Ok(())
    };
    let mut head = Vec::new();
    match format {
        Format::Ply => next(&mut head, 1 << 20)?,
        Format::Glb => {
            // The 12-byte header and the JSON chunk's 8-byte header, then that chunk alone.
            next(&mut head, 20)?;
            if let Some(n) = glb_json_length(&head) {
                next(&mut head, n)?;
            }
        }
        // A .gltf is all JSON, but data URIs can make it large: past 64 MiB the count is left
        // to the reader (a cut document does not parse).
        _ => next(&mut head, 64 << 20)?,
    }
    Ok(declared_triangles_in(&head, format))
}

/// [`declared_triangles`] from the start of a file in memory: the PLY header, the GLB
/// container's headers and JSON chunk, or a .gltf's JSON.
pub fn declared_triangles_in(head: &[u8], format: Format) -> Option<usize> {
    match format {
        Format::Ply => ply_read::declared_faces(head).ok(),
        Format::Glb => {
            let n = glb_json_length(head)? as usize;
            gltf_check::declared_triangles(head.get(20..20 + n)?)
        }
        Format::Gltf => gltf_check::declared_triangles(head),
        Format::Obj | Format::Scene => None,
    }
}

/// The length of a GLB's JSON chunk, from its first 20 bytes; `None` where they are not a GLB
/// container starting with one.
fn glb_json_length(head: &[u8]) -> Option<u64> {
    if !head.starts_with(b"glTF") || head.get(16..20) != Some(b"JSON") {
        return None;
    }
    let len = head.get(12..16)?;
    Some(u32::from_le_bytes(len.try_into().expect("4 bytes")) as u64)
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
    if options.time != 0.0 && format != Format::Scene {
        return Err(Error::parameter(format!(
            "time {} s was asked for, but this mesh is static (scene files are posed at a time, skinned glTF characters with a clip)",
            options.time
        )));
    }
    // The readers validate their input, but third-party parsers can still panic on inputs nobody
    // anticipated; a malformed file must give an error, never a crash.
    let result = std::panic::catch_unwind(|| match format {
        Format::Scene => std::str::from_utf8(bytes)
            .map_err(|_| Error::format("scene file is not UTF-8 text"))
            .and_then(|t| {
                scene_file::parse_within(t, base.unwrap_or(Path::new(".")), &options.root)
            })
            .map(|s| s.at(options.time)),
        Format::Obj => obj::read_obj(bytes).map(|(m, s)| Scene::from_mesh(m, s)),
        Format::Ply => ply_read::read_ply(bytes).map(|(m, s)| Scene::from_mesh(m, s)),
        Format::Gltf | Format::Glb => {
            gltf_io::read_gltf(bytes, base, &options.root, options.uv_set)
        }
    });
    let scene = match result {
        Ok(r) => r?,
        Err(_) => return Err(Error::format("malformed file (the parser gave up)")),
    };
    scene.check_world()?;
    Ok(scene)
}

/// Loads a single mesh: a scene's instances flattened into world space.
pub fn load_mesh(path: &Path) -> Result<(Mesh, crate::mesh::MeshStats)> {
    let scene = load(path)?;
    Ok((scene.world_mesh(), scene.stats))
}

/// Temporary files being written, so that an interrupted process can remove them
/// ([`remove_temporaries`]) instead of leaving `.NAME.tmpPID` files behind.
static TEMPORARIES: std::sync::Mutex<Vec<PathBuf>> = std::sync::Mutex::new(Vec::new());

thread_local! {
    /// Renames deferred by an [`OutputSet`] being staged on this thread.
    static STAGED: std::cell::RefCell<Option<Vec<(PathBuf, PathBuf)>>> =
        const { std::cell::RefCell::new(None) };
}

fn temporaries() -> std::sync::MutexGuard<'static, Vec<PathBuf>> {
    // A panic while holding the lock leaves the list usable: it is only a list of paths.
    TEMPORARIES.lock().unwrap_or_else(|e| e.into_inner())
}

fn forget_temporary(tmp: &Path) {
    temporaries().retain(|t| t != tmp);
}

/// Removes every temporary file this process is writing: for a signal handler, before exiting.
pub fn remove_temporaries() {
    remove_temporaries_where(|_| true);
}

/// Removes the listed temporaries that `select` picks (tests pick their own folder, so that a
/// test running beside them keeps its files).
fn remove_temporaries_where(select: impl Fn(&Path) -> bool) {
    let mut list = temporaries();
    list.retain(|t| {
        if select(t) {
            let _ = std::fs::remove_file(t);
            false
        } else {
            true
        }
    });
}

/// Writes a file through a temporary sibling and a rename, so that readers never see a partial
/// file and a failure leaves nothing behind. Inside [`OutputSet::stage`] the rename waits for
/// [`OutputSet::commit`].
pub fn write_atomic(
    path: &Path,
    write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let name = path
        .file_name()
        .and_then(|n| n.to_str())
        .unwrap_or("output");
    let tmp = dir.join(format!(".{name}.tmp{}", std::process::id()));
    temporaries().push(tmp.clone());
    let staged = STAGED.with(|s| s.borrow().is_some());
    let result = (|| {
        let file = std::fs::File::create(&tmp)?;
        let mut w = std::io::BufWriter::new(file);
        write(&mut w)?;
        w.flush()?;
        w.into_inner().map_err(|e| e.into_error())?.sync_all()?;
        if staged {
            return Ok(());
        }
        std::fs::rename(&tmp, path)
    })();
    match result {
        Ok(()) if staged => {
            STAGED.with(|s| {
                if let Some(list) = s.borrow_mut().as_mut() {
                    list.push((tmp, path.to_path_buf()));
                }
            });
            Ok(())
        }
        Ok(()) => {
            forget_temporary(&tmp);
            Ok(())
        }
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            forget_temporary(&tmp);
            Err(Error::io(path, &e))
        }
    }
}

/// Files written as one set, all or none: a multi-frame bake whose frame k fails leaves none of
/// frames 0..k. Writers called inside [`OutputSet::stage`] write their temporary files; only
/// [`OutputSet::commit`] renames them into place, and dropping an uncommitted set removes them.
#[derive(Debug, Default)]
pub struct OutputSet {
    staged: Vec<(PathBuf, PathBuf)>,
}

impl OutputSet {
    pub fn new() -> Self {
        Self::default()
    }

    /// Runs `write` (any of this module's writers) with its renames deferred to `commit`.
    pub fn stage<T, E>(&mut self, write: impl FnOnce() -> Result<T, E>) -> Result<T, E> {
        STAGED.with(|s| *s.borrow_mut() = Some(Vec::new()));
        let result = write();
        let staged = STAGED.with(|s| s.borrow_mut().take()).unwrap_or_default();
        self.staged.extend(staged);
        result
    }

    /// Final paths staged so far.
    pub fn len(&self) -> usize {
        self.staged.len()
    }

    pub fn is_empty(&self) -> bool {
        self.staged.is_empty()
    }

    /// Renames every staged file into place. A rename fails only on a file system error (say,
    /// a folder where a frame's file should go); the set is then undone: the files already
    /// renamed and the temporaries not yet renamed are removed.
    pub fn commit(mut self) -> Result<()> {
        let staged = std::mem::take(&mut self.staged);
        let mut done: Vec<PathBuf> = Vec::with_capacity(staged.len());
        let mut iter = staged.into_iter();
        while let Some((tmp, path)) = iter.next() {
            let renamed = std::fs::rename(&tmp, &path);
            forget_temporary(&tmp);
            if let Err(e) = renamed {
                let _ = std::fs::remove_file(&tmp);
                for (t, _) in iter {
                    let _ = std::fs::remove_file(&t);
                    forget_temporary(&t);
                }
                for d in &done {
                    let _ = std::fs::remove_file(d);
                }
                return Err(Error::io(&path, &e));
            }
            done.push(path);
        }
        Ok(())
    }
}

impl Drop for OutputSet {
    fn drop(&mut self) {
        for (tmp, _) in self.staged.drain(..) {
            let _ = std::fs::remove_file(&tmp);
            forget_temporary(&tmp);
        }
    }
}

/// Refuses an output path that names one of the inputs (the same file through any path), so
/// that `-o` can never overwrite what is being read, and one that is a directory (found only
/// when the finished file was renamed onto it, after the work and a "wrote" line).
pub fn check_output_is_not_input(output: &Path, inputs: &[&Path]) -> Result<()> {
    if output.is_dir() {
        return Err(Error::parameter(format!(
            "the output {} is a directory: name a file",
            output.display()
        )));
    }
    for input in inputs {
        if same_file(output, input) {
            return Err(Error::parameter(format!(
                "the output {} is the input {}: refusing to overwrite it",
                output.display(),
                input.display()
            )));
        }
    }
    Ok(())
}

/// Whether `a` and `b` name the same file through any path. Either may not exist yet: it is
/// compared through its (existing) parent directory; a path that cannot be resolved names
/// no file the other does.
pub fn same_file(a: &Path, b: &Path) -> bool {
    let resolve = |p: &Path| -> Option<PathBuf> {
        if let Ok(c) = p.canonicalize() {
            return Some(c);
        }
        let parent = match p.parent() {
            Some(d) if !d.as_os_str().is_empty() => d,
            _ => Path::new("."),
        };
        Some(parent.canonicalize().ok()?.join(p.file_name()?))
    };
    matches!((resolve(a), resolve(b)), (Some(x), Some(y)) if x == y)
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

#[cfg(test)]
mod tests {
    use super::*;

    /// What a signal handler removes: the temporary a writer is filling at that moment.
    #[test]
    fn temporaries_are_registered_while_written_and_removable() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("out.txt");
        let result = write_atomic(&out, |w| {
            w.write_all(b"partial")?;
            let tmp = dir
                .path()
                .join(format!(".out.txt.tmp{}", std::process::id()));
            assert!(tmp.exists() && temporaries().contains(&tmp));
            // What the signal handler's remove_temporaries does, limited to this test's folder:
            // the other tests of this binary run beside it and stage their own temporaries.
            remove_temporaries_where(|t| t.starts_with(dir.path()));
            assert!(!tmp.exists());
            Ok(())
        });
        // The interrupted write cannot complete, and leaves nothing behind.
        assert!(result.is_err());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }

    #[test]
    fn an_output_set_is_all_or_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let path = |k: usize| dir.path().join(format!("f{k}.txt"));
        // Dropped before commit: nothing.
        let mut set = OutputSet::new();
        for k in 0..3 {
            set.stage(|| write_atomic(&path(k), |w| w.write_all(b"x")))
                .unwrap();
        }
        assert_eq!(set.len(), 3);
        assert!(!path(0).exists());
        drop(set);
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
        // A rename failing at the last file undoes the first two.
        std::fs::create_dir(path(2)).unwrap();
        let mut set = OutputSet::new();
        for k in 0..3 {
            set.stage(|| write_atomic(&path(k), |w| w.write_all(b"x")))
                .unwrap();
        }
        assert!(set.commit().is_err());
        let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert_eq!(left.len(), 1, "only the folder is left");
        // Committed: all three.
        std::fs::remove_dir(path(2)).unwrap();
        let mut set = OutputSet::new();
        for k in 0..3 {
            set.stage(|| write_atomic(&path(k), |w| w.write_all(b"x")))
                .unwrap();
        }
        set.commit().unwrap();
        assert!((0..3).all(|k| path(k).is_file()));
    }
}
