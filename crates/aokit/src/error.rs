//! The one error type of the library: what went wrong, and with which file.

use std::fmt;
use std::path::{Path, PathBuf};

/// What kind of problem an [`Error`] reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrorKind {
    /// The file could not be read or written.
    Io,
    /// The file was read but its content is malformed or unusable.
    Format,
    /// The file's extension names no format aokit reads or writes.
    UnsupportedFormat,
    /// A method or parameter name or value was rejected.
    Parameter,
}

/// An error with the file it concerns (when there is one) and a one-line message.
#[derive(Debug, Clone)]
pub struct Error {
    pub kind: ErrorKind,
    pub path: Option<PathBuf>,
    pub message: String,
}

impl Error {
    pub fn new(kind: ErrorKind, message: impl Into<String>) -> Self {
        Self {
            kind,
            path: None,
            message: one_line(message.into()),
        }
    }

    pub fn format(message: impl Into<String>) -> Self {
        Self::new(ErrorKind::Format, message)
    }

    pub fn parameter(message: impl Into<String>) -> Self {
        Self::new(ErrorKind::Parameter, message)
    }

    pub fn io(path: &Path, err: &std::io::Error) -> Self {
        let what = match err.kind() {
            // Say which is missing: a file's folder that does not exist reads as "no such
            // file" from the OS, for an output too.
            std::io::ErrorKind::NotFound => match path.parent() {
                Some(dir) if !dir.as_os_str().is_empty() && !dir.is_dir() => {
                    format!("no such folder '{}'", dir.display())
                }
                _ => "no such file".to_string(),
            },
            std::io::ErrorKind::PermissionDenied => "permission denied".to_string(),
            std::io::ErrorKind::UnexpectedEof => "file ends early (truncated)".to_string(),
            _ => err.to_string(),
        };
        Self::new(ErrorKind::Io, what).with_path(path)
    }

    /// Attaches a path unless one is already set (the innermost path is the most precise).
    pub fn with_path(mut self, path: &Path) -> Self {
        if self.path.is_none() {
            self.path = Some(path.to_path_buf());
        }
        self
    }
}

/// Messages are printed on one line: collapse whatever a parser put on several.
fn one_line(s: String) -> String {
    if s.contains('\n') {
        s.split_whitespace().collect::<Vec<_>>().join(" ")
    } else {
        s
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.path {
            Some(p) => write!(f, "{}: {}", p.display(), self.message),
            None => write!(f, "{}", self.message),
        }
    }
}

impl std::error::Error for Error {}

pub type Result<T, E = Error> = std::result::Result<T, E>;
