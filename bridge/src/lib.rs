//! # handsim-bridge
//!
//! Scenario files, runs and their outputs, and the `handsim` command line.
//!
//! * [`scenario`] — the scenario format (v1): [`Scenario::load`] reads and validates a TOML
//!   file; every error names the key path and the line;
//! * [`run`] — [`run_in_process`]: plant and controller in one loop;
//! * [`record`] — reports ⇒ named signal rows, statistics and expectation trackers (fed by the
//!   in-process loop here, by bus messages in a co-simulation);
//! * [`expect`] — evaluation of `[[expect]]` entries;
//! * [`output`] — `trajectory.csv`, `summary.json` and the text summary;
//! * [`bus`] — the Zenoh lockstep: configuration, codec, conversions, plant and controller
//!   services;
//! * [`cosim`] — those services built from a scenario (same recording as [`run_in_process`]);
//! * [`tap`] — the bus recorder: every message to MCAP, a decimated view to Rerun, off the
//!   lockstep path;
//! * [`mcap_log`] — the MCAP log format: writer, and a reader that tolerates a truncated tail;
//! * [`viewer`] — schema messages ⇒ a Rerun recording (scene, time series, blueprint);
//! * [`replay`] — a log re-simulated and checked bit for bit, or streamed into Rerun;
//! * [`export`] — a log as CSV per topic, or as JSON for Foxglove;
//! * [`bench`] — `handsim bench lockstep`: lockstep rate beside a raw Zenoh ping-pong.

pub mod bench;
pub mod bus;
pub mod cosim;
pub mod expect;
pub mod export;
mod locate;
pub mod mcap_log;
pub mod output;
pub mod plot;
pub mod record;
pub mod replay;
pub mod run;
pub mod scenario;
pub mod soak;
pub mod spatial;
pub mod tap;
pub mod viewer;

pub use expect::ExpectationResult;
pub use output::Summary;
pub use record::{Layout, Recorder, Recording};
pub use run::{run_in_process, Progress, RunError, RunOptions, RunResult, StepFailure};
pub use scenario::{AnyScenario, Criterion, Expectation, Scenario, ScenarioError, Sensors, Timing};
