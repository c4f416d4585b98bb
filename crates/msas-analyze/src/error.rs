use std::path::PathBuf;

/// Everything that stops an analysis.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The recording cannot be read.
    #[error(transparent)]
    Recording(#[from] msas_mcap::Error),
    /// An input file cannot be read or an output written.
    #[error("{path}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What the system said.
        #[source]
        source: std::io::Error,
    },
    /// An output exists (and `--force` was not given) or cannot be put in place.
    #[error(transparent)]
    Output(#[from] msas_output::Error),
    /// An input is malformed or does not fit the recording.
    #[error("{0}")]
    Input(String),
    /// The data cannot support the analysis asked for.
    #[error("{0}")]
    Data(String),
}

impl From<msas_track::Error> for Error {
    fn from(e: msas_track::Error) -> Self {
        match e {
            msas_track::Error::Io { path, source } => Error::Io { path, source },
            msas_track::Error::Input(what) => Error::Input(what),
            other => Error::Data(other.to_string()),
        }
    }
}

impl Error {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }
}

/// Decodes a message read raw from the recording at `path`; a message that does not decode is
/// [`Error::Data`] naming the file and the topic.
pub(crate) fn decode<T: serde::de::DeserializeOwned>(
    path: &std::path::Path,
    message: &msas_mcap::RawMessage<'_>,
) -> Result<T> {
    serde_json::from_slice(message.data).map_err(|e| {
        Error::Data(format!(
            "{}: a {} message is not valid: {e}",
            path.display(),
            message.topic
        ))
    })
}

/// Result with this crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;
