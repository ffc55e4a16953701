//! # handsim-schemas
//!
//! Message types exchanged on the handsim bus. Depends on serde only, so that any client
//! (Rust, or another language through the JSON Schemas) can implement the protocol.
//! The co-simulation messages are not defined yet: this crate holds the schema version.

/// Version of the message schemas; bumped on any incompatible change.
pub const SCHEMA_VERSION: u32 = 0;
