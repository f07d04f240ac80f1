//! Where the files an asset refers to may be: glTF buffer and image URIs, a scene file's
//! meshes and precomputed files.
//!
//! An asset is untrusted input: a `.gltf` whose buffer URI is `file:///etc/hostname` or
//! `../../../../etc/hostname` would otherwise be read, its bytes turned into positions, and its
//! size told in an error. So every reference resolves inside a root folder:
//!
//! - by default ([`ReferenceRoot::AboveAsset`]) the folder *above* the asset's own, so that an
//!   asset in `model/gltf/scene.gltf` still reads `../textures/wood.png` (a layout exporters
//!   write), while `../../` and anything absolute outside it are refused;
//! - for a batch ([`ReferenceRoot::Folder`]) its input folder, so that no asset of the batch
//!   reads outside what was handed to it;
//! - with `--allow-outside-root` ([`ReferenceRoot::Anywhere`]), anywhere, as before.
//!
//! The check is on the path as the reference spells it once percent-decoded (`%2e%2e/` is
//! `../`), with `.` and `..` resolved lexically, and again on the file it names with symbolic
//! links resolved, so a link inside the root that points out of it is refused too. A refused
//! reference's message names the reference and the root, never whether the target exists nor
//! anything of it.

use std::path::{Component, Path, PathBuf};

/// The folder an asset's references must stay inside.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub enum ReferenceRoot {
    /// The folder above the asset's own folder (the default for single files).
    #[default]
    AboveAsset,
    /// This folder (a batch's input folder).
    Folder(PathBuf),
    /// No confinement (`--allow-outside-root`).
    Anywhere,
}

impl ReferenceRoot {
    /// The root as a canonical path for an asset in the folder `dir`; `None` for
    /// [`ReferenceRoot::Anywhere`].
    fn folder(&self, dir: &Path) -> Result<Option<PathBuf>, String> {
        let canonical = |p: &Path| {
            std::fs::canonicalize(if p.as_os_str().is_empty() {
                Path::new(".")
            } else {
                p
            })
            .map_err(|e| format!("the references' root {} cannot be read ({e})", p.display()))
        };
        Ok(match self {
            ReferenceRoot::Anywhere => None,
            ReferenceRoot::Folder(f) => Some(canonical(f)?),
            ReferenceRoot::AboveAsset => {
                let own = canonical(dir)?;
                Some(own.parent().map(Path::to_path_buf).unwrap_or(own))
            }
        })
    }

    /// The file that `reference` (already percent-decoded; `shown` as the asset spells it)
    /// names for an asset in the folder `dir`, or the message refusing it.
    pub(crate) fn resolve(
        &self,
        reference: &str,
        shown: &str,
        dir: &Path,
    ) -> Result<PathBuf, String> {
        let Some(root) = self.folder(dir)? else {
            return Ok(dir.join(reference));
        };
        let refused = || {
            format!(
                "'{shown}' is not a file inside {}, the folder an asset's references must stay in (--allow-outside-root lifts this)",
                root.display()
            )
        };
        let own = std::fs::canonicalize(if dir.as_os_str().is_empty() {
            Path::new(".")
        } else {
            dir
        })
        .map_err(|e| format!("{}: {e}", dir.display()))?;
        let lexical = lexically_normal(&own.join(reference));
        if !lexical.starts_with(&root) {
            return Err(refused());
        }
        match std::fs::canonicalize(&lexical) {
            Ok(target) if target.starts_with(&root) => Ok(target),
            Ok(_) => Err(refused()),
            Err(_) => {
                // A plain missing file inside the root is said to be missing; one reached
                // through a link is refused like any other (its target may lie outside).
                let through_link = lexical
                    .ancestors()
                    .take_while(|a| a.starts_with(&root) && *a != root)
                    .any(|a| {
                        a.symlink_metadata()
                            .is_ok_and(|m| m.file_type().is_symlink())
                    });
                if through_link {
                    Err(refused())
                } else {
                    Err(format!("{}: no such file", lexical.display()))
                }
            }
        }
    }
}

/// `path` with `.` dropped and each `..` taking away the component before it (never above
/// the root of an absolute path), without touching the file system.
fn lexically_normal(path: &Path) -> PathBuf {
    let mut out = PathBuf::new();
    for c in path.components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir => {
                out.pop();
            }
            other => out.push(other.as_os_str()),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lexical_normalization_resolves_dots_without_the_file_system() {
        assert_eq!(
            lexically_normal(Path::new("/a/b/../c/./d")),
            Path::new("/a/c/d")
        );
        assert_eq!(
            lexically_normal(Path::new("/a/../../../etc")),
            Path::new("/etc")
        );
    }
}
