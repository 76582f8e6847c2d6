//! Error types, one per boundary, each naming the file and the place in it.
//!
//! Display formats are `"{path}: {place}: {message}"`; the crate [`Error`] wraps them all and tells
//! the binary which exit code fits ([`Error::exit_code`]: 2 = bad input, 1 = processing failed).

use std::path::{Path, PathBuf};

/// Formats an optional place as `": place"`.
fn place_sep(place: &str) -> String {
    if place.is_empty() {
        String::new()
    } else {
        format!(": {place}")
    }
}

macro_rules! file_error {
    ($(#[$meta:meta])* $name:ident) => {
        $(#[$meta])*
        #[derive(Debug, thiserror::Error)]
        #[non_exhaustive]
        pub enum $name {
            /// The file could not be read.
            #[error("{}: {source}", path.display())]
            Io {
                /// The file.
                path: PathBuf,
                /// The underlying error.
                source: std::io::Error,
            },
            /// The file was read but its content is wrong.
            #[error("{}{}: {message}", path.display(), place_sep(place))]
            Format {
                /// The file.
                path: PathBuf,
                /// Where in the file (line, frame, marker, field); may be empty.
                place: String,
                /// What is wrong.
                message: String,
            },
        }

        impl $name {
            /// An I/O error while reading `path`.
            pub fn io(path: &Path, source: std::io::Error) -> Self {
                Self::Io { path: path.to_path_buf(), source }
            }

            /// A content error at `place` in `path`.
            pub fn format(path: &Path, place: impl Into<String>, message: impl Into<String>) -> Self {
                Self::Format { path: path.to_path_buf(), place: place.into(), message: message.into() }
            }
        }
    };
}

file_error!(
    /// Reading a PLY file failed.
    PlyError
);
file_error!(
    /// Reading a C3D file failed.
    C3dError
);
file_error!(
    /// A TOML configuration (calibration, rig, segments, marker set, training) is invalid.
    ConfigError
);
file_error!(
    /// A capture folder is incomplete or inconsistent (scans, timestamps, views).
    CaptureError
);
file_error!(
    /// A body-model or marker-set file is invalid.
    BodyError
);
file_error!(
    /// A decoder folder (weights, card, checkpoint state) is invalid.
    DecoderError
);
file_error!(
    /// A motion dataset file or its sidecar is invalid.
    DatasetError
);
file_error!(
    /// A BVH file cannot be read or mapped onto the body's skeleton.
    BvhError
);

impl From<BodyError> for DatasetError {
    /// A safetensors array file read for a dataset (the reader is shared with the body model).
    fn from(e: BodyError) -> Self {
        match e {
            BodyError::Io { path, source } => DatasetError::Io { path, source },
            BodyError::Format {
                path,
                place,
                message,
            } => DatasetError::Format {
                path,
                place,
                message,
            },
        }
    }
}

/// A fit that could not be set up or run.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum FitError {
    /// A fit option out of range.
    #[error("fit option {option}: {message}")]
    Option {
        /// The option (field of [`crate::fit::FitOptions`]).
        option: &'static str,
        /// What is wrong.
        message: String,
    },
    /// A parameter vector of the wrong length.
    #[error("parameter vector of length {got}, the layout has {expected}")]
    Layout {
        /// Expected length.
        expected: usize,
        /// Given length.
        got: usize,
    },
    /// A non-finite value where the optimiser needs a finite one.
    #[error("non-finite {what} at evaluation {evaluation}")]
    NonFinite {
        /// What (cost, gradient).
        what: &'static str,
        /// Evaluation number.
        evaluation: usize,
    },
    /// A worker thread stopped (a bug).
    #[error("a {0} worker stopped")]
    Worker(&'static str),
    /// Tensor data could not be read (a bug).
    #[error("tensor data: {0}")]
    Tensor(String),
    /// The optimiser could not be set up.
    #[error("optimiser: {0}")]
    Optimiser(String),
    /// A free-χ layout without the refinement's anchor (a bug).
    #[error("a refinement objective without its anchor")]
    MissingAnchor,
    /// No start of the first stage could be run.
    #[error("segment {0}: no start could be evaluated")]
    NoStart(String),
}

impl FitError {
    /// Whether the error is the caller's (bad options) rather than the fit's.
    pub fn is_usage(&self) -> bool {
        matches!(self, FitError::Option { .. })
    }
}

/// Formats a toml error on one line.
pub(crate) fn toml_msg(e: &toml::de::Error) -> String {
    let mut m = e.to_string().replace('\n', " ");
    while m.contains("  ") {
        m = m.replace("  ", " ");
    }
    m.trim().to_string()
}

/// Writing an output file failed (the partial file has been removed).
#[derive(Debug, thiserror::Error)]
#[error("cannot write {}: {source}", path.display())]
pub struct WriteError {
    /// The output that could not be written.
    pub path: PathBuf,
    /// The underlying error.
    pub source: std::io::Error,
}

/// Any error of the library.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// See [`PlyError`].
    #[error(transparent)]
    Ply(#[from] PlyError),
    /// See [`C3dError`].
    #[error(transparent)]
    C3d(#[from] C3dError),
    /// See [`ConfigError`].
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// See [`CaptureError`].
    #[error(transparent)]
    Capture(#[from] CaptureError),
    /// See [`BodyError`].
    #[error(transparent)]
    Body(#[from] BodyError),
    /// See [`DecoderError`].
    #[error(transparent)]
    Decoder(#[from] DecoderError),
    /// See [`DatasetError`].
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    /// See [`BvhError`].
    #[error(transparent)]
    Bvh(#[from] BvhError),
    /// See [`FitError`].
    #[error(transparent)]
    Fit(#[from] FitError),
    /// See [`WriteError`].
    #[error(transparent)]
    Write(#[from] WriteError),
    /// A value given by the caller is out of range or names nothing known (not a file's content).
    #[error("{0}")]
    Usage(String),
    /// An output could not be encoded (JSON, safetensors): a value the format cannot hold.
    #[error("encoding {what}: {message}")]
    Encode {
        /// What was being encoded.
        what: String,
        /// The encoder's message.
        message: String,
    },
    /// Data embedded in the binary is corrupt (a broken build).
    #[error("embedded {what}: {message}")]
    Embedded {
        /// Which embedded file.
        what: &'static str,
        /// What is wrong.
        message: String,
    },
    /// Some segments of a capture could not be fitted.
    #[error("{failed} of {total} segments failed: {details}")]
    Segments {
        /// Failed segments.
        failed: usize,
        /// All segments.
        total: usize,
        /// Each failure, `name: reason`.
        details: String,
    },
    /// A worker thread stopped (a bug); its share of the work is lost, so the whole job fails.
    #[error("a {0} worker thread stopped")]
    Worker(&'static str),
}

impl Error {
    /// The process exit code for this error: 2 for bad input or usage, 1 for a failed run.
    pub fn exit_code(&self) -> i32 {
        match self {
            Error::Write(_)
            | Error::Encode { .. }
            | Error::Embedded { .. }
            | Error::Worker(_)
            | Error::Segments { .. } => 1,
            Error::Fit(f) if !f.is_usage() => 1,
            _ => 2,
        }
    }

    /// An encoding failure of `what`.
    pub fn encode(what: impl Into<String>, e: impl std::fmt::Display) -> Self {
        Error::Encode {
            what: what.into(),
            message: e.to_string(),
        }
    }
}

/// Pretty JSON of `value`, or [`Error::Encode`] naming `what`.
///
/// # Errors
/// A value JSON cannot hold (a map with non-string keys).
pub fn to_json_pretty<T: serde::Serialize + ?Sized>(value: &T, what: &str) -> Result<String> {
    serde_json::to_string_pretty(value).map_err(|e| Error::encode(what, e))
}

/// Result alias of the library.
pub type Result<T, E = Error> = std::result::Result<T, E>;
