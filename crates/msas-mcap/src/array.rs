//! The array configuration (CONTRACT §4), defined beside the wire format in `msas-wire`
//! (so that the simulator needs no MCAP), stored in a recording's `msas.array` metadata.

pub use msas_wire::array::ArrayError;
pub use msas_wire::{ArrayConfig, Scales};

impl From<ArrayError> for crate::Error {
    fn from(e: ArrayError) -> Self {
        match e {
            ArrayError::Json { context, source } => crate::Error::Json { context, source },
            ArrayError::Invalid(reason) => crate::Error::ArrayConfig(reason),
            ArrayError::Io { path, source } => crate::Error::io(path, source),
        }
    }
}
