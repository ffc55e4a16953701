//! MessagePack with named fields (maps keyed by field name), as every handsim client expects.

use serde::{de::DeserializeOwned, Serialize};

pub use handsim_schemas::ENCODING;

/// Why a message could not be encoded.
pub type EncodeError = rmp_serde::encode::Error;

/// Message ⇒ MessagePack bytes (named fields).
pub fn encode<T: Serialize>(message: &T) -> Result<Vec<u8>, EncodeError> {
    rmp_serde::to_vec_named(message)
}

/// MessagePack bytes ⇒ message, or a one-line reason.
pub fn decode<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, String> {
    rmp_serde::from_slice(bytes).map_err(|e| e.to_string())
}
