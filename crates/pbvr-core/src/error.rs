//! The one error type of the core crate: every failure names what is at fault
//! (file, section or array, line, scene key) so the CLI can print it in one line.

use std::path::PathBuf;

/// Result with the core [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything that can go wrong between a file and a picture.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The operating system refused a file.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        #[source]
        source: std::io::Error,
    },
    /// A mesh file is malformed: names the file, the section or array, and for text the line.
    #[error("{file}: {section}{}: {message}", line.map(|l| format!(" (line {l})")).unwrap_or_default())]
    Parse {
        /// The file.
        file: String,
        /// Section, element or array at fault (e.g. `POINTS`, `Points/DataArray`).
        section: String,
        /// 1-based line for text formats.
        line: Option<usize>,
        /// What is wrong.
        message: String,
    },
    /// Mesh content is invalid (index out of range, NaN coordinate, wrong length).
    #[error("invalid mesh: {0}")]
    Invalid(String),
    /// A named field does not exist.
    #[error("no field named '{name}' (available: {available})")]
    MissingField {
        /// What was asked for.
        name: String,
        /// What the mesh has.
        available: String,
    },
    /// A scene file key is missing or has a bad value.
    #[error("scene: key '{key}': {message}")]
    Scene {
        /// The key at fault, dotted (`camera.view_angle`).
        key: String,
        /// What is wrong.
        message: String,
    },
    /// A derived field of a scene is wrong (docs/scene.md, "Derived fields"): `key` is
    /// `derived_fields.NAME`, and the message starts with `at character N:` where the
    /// expression is at fault there (`scene: derived_fields.q: at character 14: …`).
    #[error("scene: {key}: {message}")]
    Derived {
        /// `derived_fields.NAME`.
        key: String,
        /// What is wrong (and where).
        message: String,
    },
    /// A request the renderer refuses (absurd budget, non-finite field values, ...).
    #[error("refused: {0}")]
    Refused(String),
    /// The frame was cancelled through its control (e.g. Ctrl-C); no picture was made.
    #[error("cancelled")]
    Cancelled,
    /// A backend failed (device lost, out of device memory, a limit of the adapter): what
    /// happened and what to do.
    #[error("{backend} backend: {message}")]
    Backend {
        /// Which backend (`gpu`, ...).
        backend: String,
        /// What happened and what to do.
        message: String,
    },
    /// A broken internal invariant: a bug in pbvr, not a problem of the input. Please report it.
    #[error("internal error (a bug in pbvr, please report it): {0}")]
    Internal(String),
}

impl Error {
    /// An [`Error::Invalid`] from anything printable.
    pub fn invalid(msg: impl Into<String>) -> Error {
        Error::Invalid(msg.into())
    }

    /// An [`Error::Parse`] without a line number.
    pub fn parse(file: &str, section: &str, message: impl Into<String>) -> Error {
        Error::Parse { file: file.to_string(), section: section.to_string(), line: None, message: message.into() }
    }

    /// An [`Error::Scene`] naming `key`.
    pub fn scene(key: &str, message: impl Into<String>) -> Error {
        Error::Scene { key: key.to_string(), message: message.into() }
    }
}
