//! Placeholder for the legacy reader (being written): refuses with a clear error.

use super::raw::RawMesh;
use crate::error::{Error, Result};

/// Reads a file (not available yet: returns an error).
pub fn read(file: &str, _bytes: &[u8]) -> Result<(RawMesh, String)> {
    Err(Error::parse(file, "header", "this format's reader is not available yet"))
}
