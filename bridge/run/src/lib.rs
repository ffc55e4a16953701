//! # handsim-run
//!
//! Runs of a scenario and their outputs, for every plant kind and without a transport:
//!
//! * [`run`] — [`run_in_process`]: plant and controllers in one loop (`handsim sim`); the
//!   recorder start and the run's finish that the bus plant service shares;
//! * [`record`] — reports ⇒ rows of named signals, run statistics and expectation trackers
//!   (fed by the in-process loop here, by the plant service on the bus);
//! * [`output`] — `trajectory.csv`, `summary.json` and the text summary;
//! * [`digest`] — events in bounded memory: counted by kind, the first and last of each kept;
//! * [`batch`] — many scenario files run in process on a few threads, results in file order;
//! * [`report`] — the reproduction report (`REPRODUCTION.md`): the papers' claims, as the paper
//!   scenarios' runs judged them.

pub mod batch;
pub mod digest;
pub mod output;
pub mod record;
pub mod report;
pub mod run;

pub use output::{ExpectationCounts, Summary};
pub use record::{Recorder, Recording};
pub use run::{run_any, run_in_process, Progress, RunError, RunOptions, RunResult, StepFailure};
