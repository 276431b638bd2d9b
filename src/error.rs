//! Errors are values that name the file and the place in it (field, frame, byte offset, line).

use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The file could not be opened, read or written.
    #[error("{}: {source}", file.display())]
    Io {
        file: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The file was read but its content is wrong; `at` names the field, byte offset or line.
    #[error("{}: {at}: {message}", file.display())]
    Format {
        file: PathBuf,
        at: String,
        message: String,
    },
    /// A glTF file needs an extension markerskin does not implement.
    #[error("{}: requires unsupported glTF extension {extension}", file.display())]
    UnsupportedExtension { file: PathBuf, extension: String },
    /// Input that is well-formed but cannot be used (missing markers, bad indices, ...).
    #[error("{0}")]
    Invalid(String),
    /// No usable GPU, or a GPU operation failed.
    #[error("gpu: {0}")]
    Gpu(String),
}

pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    pub fn io(file: impl AsRef<Path>, source: std::io::Error) -> Self {
        Error::Io {
            file: file.as_ref().to_path_buf(),
            source,
        }
    }
    pub fn format(
        file: impl AsRef<Path>,
        at: impl Into<String>,
        message: impl Into<String>,
    ) -> Self {
        Error::Format {
            file: file.as_ref().to_path_buf(),
            at: at.into(),
            message: message.into(),
        }
    }
}
