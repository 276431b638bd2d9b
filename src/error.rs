//! Errors are values that name the file and the place in it (field, frame, byte offset, line).

use std::path::{Path, PathBuf};

/// Everything the library can fail with. New kinds may be added: match with a `_` arm.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The file could not be opened, read or written.
    #[error("{}: {source}", file.display())]
    Io {
        /// The file.
        file: PathBuf,
        /// What the operating system said.
        #[source]
        source: std::io::Error,
    },
    /// The file was read but its content is wrong; `at` names the field, byte offset or line.
    #[error("{}: {at}: {message}", file.display())]
    Format {
        /// The file.
        file: PathBuf,
        /// Where in it: a field, byte offset or line.
        at: String,
        /// What is wrong there.
        message: String,
    },
    /// A glTF file needs an extension markerskin does not implement.
    #[error("{}: requires unsupported glTF extension {extension}", file.display())]
    UnsupportedExtension {
        /// The glTF file.
        file: PathBuf,
        /// The extension's name, as in `extensionsRequired`.
        extension: String,
    },
    /// Input that is well-formed but cannot be used (missing markers, bad indices, ...):
    /// `input` names the stage or input it was given to (`bind`, `rbf`, `take`, `fidelity`,
    /// a correspondence ...), `field` the option, marker or element at fault where there is
    /// one, `message` what is wrong with it.
    #[error("{input}: {message}")]
    Invalid {
        /// The stage or input that refused it.
        input: String,
        /// The field at fault, for matching: an option by its field name (`k`, `rest_frame`,
        /// `scale`), an element by its collection and name or index (`markers[Mouth_Up]`,
        /// `pairs[brow_L]`, `weights[3]`); `None` where the whole input is at fault.
        field: Option<String>,
        /// What is wrong, in words (it names the field too).
        message: String,
    },
    /// No usable GPU, or a GPU operation failed; `fault` says which, so a caller can retry
    /// on a lost device, shrink work that ran out of memory, or fall back to the CPU path.
    #[error("gpu: {message}")]
    Gpu {
        /// What went wrong.
        fault: GpuFault,
        /// The adapter and operation, as wgpu reported them.
        message: String,
    },
}

/// How a GPU operation failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum GpuFault {
    /// No adapter, or none could be opened as a device.
    NoDevice,
    /// The device was lost (driver reset, removal, or destroyed) and nothing it made is valid.
    DeviceLost,
    /// The device ran out of memory.
    OutOfMemory,
    /// The work does not fit the device's limits (a storage binding, a buffer size).
    LimitsExceeded,
    /// wgpu rejected a call, in an error scope or outside one.
    Validation,
    /// Results could not be read back from the device.
    Readback,
}

/// The library's result.
pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    /// An I/O error on `file`.
    pub fn io(file: impl AsRef<Path>, source: std::io::Error) -> Self {
        Error::Io {
            file: file.as_ref().to_path_buf(),
            source,
        }
    }
    /// Wrong content in `file` at `at` (a field, byte offset or line).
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

    /// Input `input` (a stage's name or the input's) that cannot be used as a whole, and why.
    pub fn invalid(input: impl Into<String>, message: impl Into<String>) -> Self {
        Error::Invalid {
            input: input.into(),
            field: None,
            message: message.into(),
        }
    }

    /// Input `input` whose `field` (see [`Error::Invalid`]) cannot be used, and why.
    pub fn invalid_field(
        input: impl Into<String>,
        field: impl Into<String>,
        message: impl Into<String>,
    ) -> Self {
        Error::Invalid {
            input: input.into(),
            field: Some(field.into()),
            message: message.into(),
        }
    }

    /// The field an invalid input names, when it names one.
    pub fn field(&self) -> Option<&str> {
        match self {
            Error::Invalid { field, .. } => field.as_deref(),
            _ => None,
        }
    }

    /// A GPU failure of kind `fault`.
    pub fn gpu(fault: GpuFault, message: impl Into<String>) -> Self {
        Error::Gpu {
            fault,
            message: message.into(),
        }
    }

    /// The GPU fault, when this is one.
    pub fn gpu_fault(&self) -> Option<GpuFault> {
        match self {
            Error::Gpu { fault, .. } => Some(*fault),
            _ => None,
        }
    }
}
