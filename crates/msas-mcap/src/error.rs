use std::path::PathBuf;

/// Everything that can go wrong while reading or writing an MSAS MCAP file.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The file could not be opened, read, created or written.
    #[error("{path}")]
    Io {
        /// The file concerned.
        path: PathBuf,
        /// What the operating system said.
        #[source]
        source: std::io::Error,
    },
    /// The MCAP layer refused the file or the write.
    #[error("{context}")]
    Mcap {
        /// What was being done.
        context: String,
        /// What the MCAP library said.
        #[source]
        source: mcap::McapError,
    },
    /// A message or metadata record does not hold the JSON its schema describes.
    #[error("{context}")]
    Json {
        /// Which message or record.
        context: String,
        /// What serde_json said.
        #[source]
        source: serde_json::Error,
    },
    /// The array configuration is inconsistent.
    #[error("invalid array configuration: {0}")]
    ArrayConfig(String),
    /// The file is an MCAP file but not one that msas-record wrote.
    #[error("{path}: {reason}")]
    NotMsas {
        /// The file concerned.
        path: PathBuf,
        /// What is missing.
        reason: String,
    },
}

/// Result with this crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    pub(crate) fn mcap(context: impl Into<String>, source: mcap::McapError) -> Self {
        Error::Mcap {
            context: context.into(),
            source,
        }
    }

    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }
}
