//! # handsim-bus
//!
//! handsim over Zenoh: the only crate that knows Zenoh. Everything here is written against
//! [`handsim_scenario::PlantKind`], so every plant kind runs on the bus the same way.
//!
//! * [`config`] — Zenoh session configuration (peer mode, loopback endpoints closed by
//!   user/password authentication, no gossip, latency knobs, a user file verbatim) and the router;
//! * [`inbox`] — what Zenoh callbacks deliver, and the blocking / busy-polling wait on it;
//! * [`plant_service`] — publishes description and states, runs the lockstep loop, faults;
//! * [`client`] — the controller's side of the protocol, pull-style (`next` → `send`): the one
//!   implementation under the controller service and the C library;
//! * [`controller_service`] — answers states with a [`handsim_scenario::Law`], a loop over [`client`];
//! * [`tap`] — the bus recorder: every message of a session, off the lockstep path, to
//!   [`handsim_wire::MessageSink`]s (the MCAP log, the Rerun view);
//! * [`services`] — those services built from a scenario (`handsim plant`, `handsim
//!   controller`, `handsim swap`), with the same recording as the in-process run;
//! * [`attach`] — a recorder attached to a running plant from another process or host;
//! * [`ping`] — the raw Zenoh ping-pong that `handsim bench lockstep` measures the lockstep
//!   against;
//! * [`flood`] — bad commands at a steady rate, for the soak under a flood;
//! * [`stats`] — round-trip percentiles;
//! * [`breakdown`] — the lockstep's per-stage timing (`handsim bench lockstep --breakdown`).

use std::path::PathBuf;

pub mod attach;
pub mod breakdown;
pub mod client;
pub mod config;
pub mod controller_service;
pub mod flood;
pub mod inbox;
mod membership;
pub mod pacing;
pub mod ping;
pub mod plant_service;
pub mod services;
pub mod stats;
pub mod tap;

pub use config::{open_router, BusConfig, Credentials, CredentialsFile, Role, RouterConfig, Transport};
pub use inbox::WaitStrategy;
/// Zenoh itself, for tools and tests that speak to the bus as a raw peer (impostors, observers):
/// so that this crate stays the only one that depends on it.
pub use zenoh;

/// Anything that can go wrong on the bus.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    #[error("zenoh: {0}")]
    Zenoh(String),
    #[error("zenoh config: {0}")]
    Config(String),
    /// A loopback bus credentials file (or its directory) that cannot be used, and why.
    #[error("bus credentials {}: {problem}", path.display())]
    Credentials { path: PathBuf, problem: String },
    #[error("encode: {0}")]
    Encode(#[from] handsim_wire::codec::EncodeError),
    #[error("{0}")]
    Protocol(String),
    #[error("timed out: {0}")]
    Timeout(String),
    #[error("controller: {0}")]
    Law(#[from] handsim_scenario::LawError),
    /// The plant rejected this controller's own command for a reason that ends the run
    /// (`duplicate_id`: another process has bound its id; `no_token`, `wrong_length`,
    /// `non_finite`, `undecodable`).
    #[error("rejected: {0}")]
    Rejected(String),
    /// A call out of the client's contract (a command for a state it was not given, a wrong
    /// number of torques): nothing was sent.
    #[error("{0}")]
    Usage(String),
    /// The plant's liveliness token disappeared (its process exited or was killed).
    #[error("the plant is gone: {0}")]
    PlantGone(String),
}

impl BusError {
    pub(crate) fn zenoh(e: impl std::fmt::Display) -> Self {
        BusError::Zenoh(e.to_string())
    }
}
