//! # handsim-wire
//!
//! handsim's messages on the wire, without a transport: what the Zenoh services, the MCAP log,
//! the views and external clients share.
//!
//! * [`codec`] — MessagePack with named fields;
//! * [`protocol`] — the key table and encoding rules of `handsim protocol` and PROTOCOL.md;
//! * [`message_of_key`], [`Stamp`] — which message a key carries, and the step and time every
//!   step message carries;
//! * [`MessageSink`] — what a recorder of bus messages implements (the MCAP log, the Rerun
//!   view): the bus recorder hands each one every message, in arrival order, on its own
//!   thread.

use std::time::{Instant, SystemTime};

use handsim_schemas::keys;
use serde::Deserialize;

pub mod codec;
pub mod protocol;

/// Key suffix (after `handsim/<s>/`) ⇒ name of its message in [`handsim_schemas::all_schemas`].
const MESSAGE_OF_KEY: [(&str, &str); 7] = [
    (keys::DESCRIPTION, "description"),
    (keys::STATE, "state"),
    (keys::COMMAND, "command"),
    (keys::EVENT, "event"),
    (keys::GROUND_TRUTH, "ground_truth"),
    (keys::GROUND_TRUTH_SPATIAL, "ground_truth_spatial"),
    (keys::CONTROL_ACTIVE, "activate_request"),
];

/// Key suffix (after `handsim/<s>/`) ⇒ the name of its message, if handsim knows the key.
pub fn message_of_key(suffix: &str) -> Option<&'static str> {
    MESSAGE_OF_KEY.iter().find(|(k, _)| *k == suffix).map(|(_, name)| *name)
}

/// The step and time fields every handsim message may carry (decoding only these skips the
/// rest of the message without building it).
#[derive(Debug, Clone, Copy, Deserialize)]
pub struct Stamp {
    pub k: Option<u64>,
    pub time_ns: Option<u64>,
}

/// The largest payload a recorder keeps whole: handsim's own messages are a few kB, and a
/// stranger's megabytes of garbage must neither fill the disk nor the recorder's queue.
pub const MAX_RECORDED_PAYLOAD_BYTES: usize = 256 * 1024;
/// The bytes a recorder keeps of a payload over [`MAX_RECORDED_PAYLOAD_BYTES`].
pub const OVERSIZE_HEAD_BYTES: usize = 1024;

/// One bus message as a recorder received it.
#[derive(Debug, Clone)]
pub struct BusMessage {
    /// The whole key (`handsim/<s>/state`, …).
    pub key: String,
    /// The key after `handsim/<s>/` (`state`, …); `None` for a key of another session.
    pub suffix: Option<String>,
    /// Zenoh's encoding of the payload (`application/msgpack` for handsim's messages).
    pub encoding: String,
    /// The payload, or of one over [`MAX_RECORDED_PAYLOAD_BYTES`] its first
    /// [`OVERSIZE_HEAD_BYTES`] only (a sink sees `payload_len` > `payload.len()`).
    pub payload: Vec<u8>,
    /// The payload's length as published.
    pub payload_len: usize,
    /// When the recorder's subscriber received it (for round trips).
    pub received: Instant,
    /// The same, in ns since the Unix epoch (the MCAP publish time).
    pub received_unix_ns: u64,
}

/// What a sink did, for the run's summary.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SinkReport {
    /// Messages written to a log.
    pub logged: u64,
    /// Steps a view could not take in time (dropped from the view, never from a log).
    pub dropped: u64,
}

impl std::ops::Add for SinkReport {
    type Output = Self;
    fn add(self, other: Self) -> Self {
        Self {
            logged: self.logged + other.logged,
            dropped: self.dropped + other.dropped,
        }
    }
}

/// A sink's error, as it describes it.
pub type SinkError = Box<dyn std::error::Error + Send + Sync>;

/// A recorder of bus messages: the MCAP log, the Rerun view. Called on the bus recorder's
/// thread, in arrival order; a sink that fails is dropped (its error reported at the end) and
/// the others go on.
pub trait MessageSink: Send {
    /// One message.
    fn message(&mut self, message: &BusMessage) -> Result<(), SinkError>;
    /// Nothing arrived for a while (a log closes a chunk that is due).
    fn idle(&mut self) -> Result<(), SinkError> {
        Ok(())
    }
    /// The last message has been handed over: close the files.
    fn finish(self: Box<Self>) -> Result<SinkReport, SinkError>;
}

/// Wall-clock time in ns since the Unix epoch (0 if the clock is before it).
pub fn unix_time_ns() -> u64 {
    SystemTime::now()
        .duration_since(SystemTime::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}
