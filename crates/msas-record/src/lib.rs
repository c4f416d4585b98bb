//! Converts the MSAS controller's serial stream into MCAP.
pub mod can;
pub mod gnss;
pub mod line;
pub mod reject;
pub mod slcan;
