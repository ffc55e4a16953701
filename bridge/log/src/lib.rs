//! # handsim-log
//!
//! The MCAP log of the bus and what reads it back; the only crate that knows MCAP.
//!
//! * [`mcap_log`] — the log format: [`LogWriter`] (a [`handsim_wire::MessageSink`] of the bus
//!   recorder) and [`read`], which tolerates a truncated tail and skips corrupt chunks;
//! * [`replay`] — [`replay::verify`]: a log re-simulated from its attached scenario and checked
//!   bit for bit and for completeness, for every plant kind;
//! * [`export`] — a log as CSV per topic, or as JSON for Foxglove, with a [`scene`] of the hand
//!   (`foxglove.SceneUpdate`).

pub mod export;
pub mod mcap_log;
pub mod replay;
pub mod scene;

pub use mcap_log::{read, Log, LogError, LogHeader, LogWriter};
