//! The Zenoh bus: configuration, codec, conversions, and the two lockstep services.
//!
//! * [`config`] — Zenoh session configuration (peer mode, loopback endpoints, latency knobs);
//! * [`codec`] — MessagePack (named fields) encoding of the schema messages;
//! * [`convert`] — plant/controller types ⇄ schema messages;
//! * [`inbox`] — what Zenoh callbacks deliver, and the blocking / busy-polling wait on it;
//! * [`plant_service`] — publishes description and states, runs the lockstep loop;
//! * [`controller_service`] — answers states with a law (a planar
//!   [`handsim_controller::Controller`] or paper 002's 3-D one);
//! * [`stats`] — round-trip percentiles.

pub mod codec;
pub mod config;
pub mod controller_service;
pub mod convert;
pub mod inbox;
pub mod plant_service;
pub mod stats;

pub use config::{open_router, BusConfig, Role, RouterConfig};
pub use inbox::WaitStrategy;

/// Anything that can go wrong on the bus.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    #[error("zenoh: {0}")]
    Zenoh(String),
    #[error("zenoh config: {0}")]
    Config(String),
    #[error("encode: {0}")]
    Encode(#[from] rmp_serde::encode::Error),
    #[error("{0}")]
    Protocol(String),
    #[error("timed out: {0}")]
    Timeout(String),
    #[error("controller: {0}")]
    Controller(#[from] handsim_controller::ControllerError),
    #[error("controller: {0}")]
    Paper002(#[from] handsim_controller::paper002::Paper002Error),
    /// The plant's liveliness token disappeared (its process exited or was killed).
    #[error("the plant is gone: {0}")]
    PlantGone(String),
}

impl BusError {
    pub(crate) fn zenoh(e: impl std::fmt::Display) -> Self {
        BusError::Zenoh(e.to_string())
    }
}
