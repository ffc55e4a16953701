//! The bus recorder: a subscriber on `handsim/<s>/**` that logs every message to MCAP and
//! feeds the Rerun view, off the lockstep path.
//!
//! ```text
//! Zenoh callback ──(bounded, blocking)──▶ recorder thread ──▶ MCAP file
//!                                               │
//!                                    (bounded, lossy, decimated)
//!                                               ▼
//!                                         viewer thread ──▶ Rerun (.rrd file, live viewer)
//! ```
//!
//! * The callback only copies the sample into a bounded queue. If the disk cannot keep up, the
//!   queue fills and the publisher waits: the MCAP log never silently loses a message.
//! * The view is best effort: the recorder hands it the decimated steps through a small queue
//!   and drops (and counts) what a slow or absent viewer cannot take, so a viewer never slows
//!   or stalls a run.
//! * The viewer thread (and the threads Rerun starts from it, which inherit it) runs in
//!   Linux's idle scheduling class: it takes only the CPU time the lockstep leaves, so on two
//!   cores it never preempts the plant, the controller or Zenoh's threads; what it cannot
//!   take in time is dropped from the view, not from the log.
//! * The recorder thread runs in Linux's batch class at nice [`RECORDER_NICE`]: its wake-ups do
//!   not preempt the lockstep, yet unlike an idle-class thread it is never starved when other
//!   processes load every core (an idle-class recorder behind a full queue would stall the run).
//!   So its backlog stays short: with the small queue ([`TAP_QUEUE`]) and chunks closed every
//!   [`crate::mcap_log::FLUSH_PERIOD`], a killed plant loses less than the last second.
//!   When it cannot keep up, the full queue makes the publisher wait.
//! * In the plant process (as `handsim plant` and `handsim run` use it) the subscriber sees the
//!   plant's own publications and every controller's commands, external ones included.

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::mpsc::{self, Receiver, SyncSender, TryRecvError, TrySendError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use handsim_schemas::{keys, Description, Event, GroundTruth, SpatialGroundTruth};
use thiserror::Error;
use zenoh::Wait;

use crate::bus::codec::decode;
use crate::mcap_log::{self, LogError, LogHeader, LogWriter, Stamp};
use crate::viewer::{FinishReport, RunViewer, ViewerError, ViewerOptions, ViewerSinks};

/// Samples waiting for the recorder thread (≈ 0.3 s of lockstep at full rate, 3 samples a
/// step): what a killed plant loses besides the open chunk.
const TAP_QUEUE: usize = 4 * 1024;
/// Nice value of the recorder thread (0 is normal, 19 the lowest).
pub const RECORDER_NICE: i32 = 10;
/// How often the recorder thread looks at its queue when it is empty.
const POLL_PERIOD: Duration = Duration::from_millis(1);
/// Decimated steps waiting for the viewer thread.
const VIEWER_QUEUE: usize = 256;
/// How long the viewer may take to flush at the end.
const VIEWER_FLUSH_TIMEOUT: Duration = Duration::from_secs(5);

#[derive(Debug, Error)]
pub enum TapError {
    #[error("zenoh: {0}")]
    Zenoh(String),
    #[error(transparent)]
    Log(#[from] LogError),
    #[error(transparent)]
    Viewer(#[from] ViewerError),
    #[error("the recorder thread panicked")]
    Panicked,
}

/// What to record.
#[derive(Debug, Clone, Default)]
pub struct TapOptions {
    /// Write the MCAP log here.
    pub mcap: Option<PathBuf>,
    /// Needed with `mcap`.
    pub header: Option<LogHeader>,
    /// Feed a Rerun view (an .rrd file and/or a live viewer).
    pub viewer: Option<(ViewerSinks, ViewerOptions)>,
}

/// What the recorder did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TapSummary {
    /// Messages written to the MCAP log.
    pub logged: u64,
    /// Steps the viewer could not take in time (dropped from the view, never from the log).
    pub viewer_dropped: u64,
}

/// One sample as the callback saw it.
struct Tapped {
    key: String,
    encoding: String,
    payload: Vec<u8>,
    received: Instant,
    publish_time_ns: u64,
}

enum ViewerInput {
    GroundTruth(Box<GroundTruth>),
    SpatialGroundTruth(Box<SpatialGroundTruth>),
    Event(Event),
    RoundTrip { k: u64, time_ns: u64, round_trip_ns: u64 },
}

/// A running recorder; [`BusTap::finish`] stops it and closes its files.
pub struct BusTap {
    subscriber: zenoh::pubsub::Subscriber<()>,
    thread: JoinHandle<Result<TapSummary, TapError>>,
}

impl BusTap {
    /// Subscribes to everything of `session_name` and starts the recorder (and viewer) threads.
    /// The viewer needs the plant's `description` (for the scene's static parts).
    pub fn start(
        session: &zenoh::Session,
        session_name: &str,
        description: &Description,
        options: &TapOptions,
    ) -> Result<Self, TapError> {
        let log = match (&options.mcap, &options.header) {
            (Some(path), Some(header)) => Some(LogWriter::create(path, header)?),
            _ => None,
        };
        let viewer = match &options.viewer {
            Some((sinks, viewer_options)) => Some(ViewerFeed::start(description, sinks, viewer_options)?),
            None => None,
        };
        let (tx, rx) = mpsc::sync_channel::<Tapped>(TAP_QUEUE);
        let session_prefix = format!("{}/{session_name}/", keys::ROOT);
        let thread = std::thread::Builder::new()
            .name("handsim-recorder".into())
            .spawn(move || {
                move_this_thread_to_the_batch_class(RECORDER_NICE);
                record(rx, log, viewer, &session_prefix)
            })
            .map_err(|e| TapError::Zenoh(format!("cannot start the recorder thread: {e}")))?;
        let subscriber = session
            .declare_subscriber(keys::everything(session_name))
            .callback(move |sample| {
                let tapped = Tapped {
                    key: sample.key_expr().as_str().to_string(),
                    encoding: sample.encoding().to_string(),
                    payload: sample.payload().to_bytes().into_owned(),
                    received: Instant::now(),
                    publish_time_ns: mcap_log::unix_time_ns(),
                };
                // Blocks when the recorder is behind (never drops); fails only once it stopped.
                let _ = tx.send(tapped);
            })
            .wait()
            .map_err(|e| TapError::Zenoh(e.to_string()))?;
        Ok(Self { subscriber, thread })
    }

    /// Stops listening, lets the recorder drain its queue, closes the log and the view.
    pub fn finish(self) -> Result<TapSummary, TapError> {
        // Undeclaring drops the callback and with it the queue's sender: the thread then ends.
        self.subscriber
            .undeclare()
            .wait()
            .map_err(|e| TapError::Zenoh(e.to_string()))?;
        self.thread.join().map_err(|_| TapError::Panicked)?
    }
}

/// The recorder thread: queue ⇒ MCAP log (every message) and viewer feed (decimated).
fn record(
    rx: Receiver<Tapped>,
    mut log: Option<LogWriter>,
    mut viewer: Option<ViewerFeed>,
    session_prefix: &str,
) -> Result<TapSummary, TapError> {
    let mut summary = TapSummary::default();
    let mut first_error = None;
    loop {
        // Polled, not woken per message: a wake-up per sample would cost the lockstep's own
        // thread wake-ups on two cores (the queue holds seconds of samples).
        let tapped = match rx.try_recv() {
            Ok(t) => t,
            Err(TryRecvError::Empty) => {
                // Also while a paused run sends nothing: close the chunk when it is due.
                if let Some(Err(e)) = log.as_mut().map(LogWriter::flush_if_due) {
                    first_error.get_or_insert(TapError::Log(e));
                    log = None;
                }
                std::thread::sleep(POLL_PERIOD);
                continue;
            }
            Err(TryRecvError::Disconnected) => break,
        };
        if let Some(writer) = log.as_mut() {
            match writer.write(&tapped.key, &tapped.encoding, &tapped.payload, tapped.publish_time_ns) {
                Ok(()) => summary.logged += 1,
                // Keep draining the queue (a stuck queue would stall the run), stop logging.
                Err(e) => {
                    first_error.get_or_insert(TapError::Log(e));
                    log = None;
                }
            }
        }
        if let Some(feed) = viewer.as_mut() {
            if let Some(suffix) = tapped.key.strip_prefix(session_prefix) {
                feed.offer(suffix, &tapped);
            }
        }
    }
    if let Some(writer) = log {
        if let Err(e) = writer.finish() {
            first_error.get_or_insert(TapError::Log(e));
        }
    }
    if let Some(feed) = viewer {
        match feed.finish() {
            Ok(dropped) => summary.viewer_dropped = dropped,
            Err(e) => {
                first_error.get_or_insert(e);
            }
        }
    }
    match first_error {
        Some(e) => Err(e),
        None => Ok(summary),
    }
}

/// The recorder's side of the viewer thread.
struct ViewerFeed {
    tx: SyncSender<ViewerInput>,
    thread: JoinHandle<Result<FinishReport, ViewerError>>,
    every_n_steps: u64,
    /// When state `k` went out, until its command comes back.
    state_sent: HashMap<u64, (Instant, u64)>,
    dropped: u64,
}

impl ViewerFeed {
    /// Starts the viewer thread, which opens the view itself so that Rerun's own threads
    /// inherit its idle scheduling class.
    fn start(description: &Description, sinks: &ViewerSinks, options: &ViewerOptions) -> Result<Self, TapError> {
        let (description, sinks, options) = (description.clone(), sinks.clone(), options.clone());
        let (opened_tx, opened_rx) = mpsc::sync_channel::<Result<u64, ViewerError>>(1);
        let (tx, rx) = mpsc::sync_channel::<ViewerInput>(VIEWER_QUEUE);
        let thread = std::thread::Builder::new()
            .name("handsim-viewer".into())
            .spawn(move || {
                move_this_thread_to_the_idle_class();
                let viewer = RunViewer::new(&description, &sinks, &options);
                let viewer = match viewer {
                    Ok(viewer) => {
                        let _ = opened_tx.send(Ok(viewer.stride_steps()));
                        viewer
                    }
                    Err(e) => {
                        let _ = opened_tx.send(Err(e));
                        return Ok(FinishReport::default());
                    }
                };
                show(rx, viewer)
            })
            .map_err(|e| TapError::Zenoh(format!("cannot start the viewer thread: {e}")))?;
        let every_n_steps = opened_rx.recv().map_err(|_| TapError::Panicked)??;
        Ok(Self {
            tx,
            thread,
            every_n_steps,
            state_sent: HashMap::new(),
            dropped: 0,
        })
    }

    fn wants(&self, k: u64) -> bool {
        k.is_multiple_of(self.every_n_steps)
    }

    /// A tapped message ⇒ the viewer's queue, if the view wants it and has room. Only the
    /// step is decoded of the steps the view skips (most of them).
    fn offer(&mut self, key_suffix: &str, tapped: &Tapped) {
        let Ok(Stamp { k: Some(k), time_ns }) = decode::<Stamp>(&tapped.payload) else {
            if key_suffix == keys::EVENT {
                if let Ok(event) = decode::<Event>(&tapped.payload) {
                    self.send(ViewerInput::Event(event));
                }
            }
            return;
        };
        let input = match key_suffix {
            keys::GROUND_TRUTH if self.wants(k) => match decode::<GroundTruth>(&tapped.payload) {
                Ok(gt) => ViewerInput::GroundTruth(Box::new(gt)),
                Err(_) => return,
            },
            keys::GROUND_TRUTH_SPATIAL if self.wants(k) => match decode::<SpatialGroundTruth>(&tapped.payload) {
                Ok(gt) => ViewerInput::SpatialGroundTruth(Box::new(gt)),
                Err(_) => return,
            },
            keys::EVENT => match decode::<Event>(&tapped.payload) {
                Ok(event) => ViewerInput::Event(event),
                Err(_) => return,
            },
            keys::STATE if self.wants(k) => {
                self.state_sent
                    .insert(k, (tapped.received, time_ns.unwrap_or_default()));
                return;
            }
            keys::COMMAND => match self.state_sent.remove(&k) {
                Some((sent, time_ns)) => ViewerInput::RoundTrip {
                    k,
                    time_ns,
                    round_trip_ns: tapped.received.saturating_duration_since(sent).as_nanos() as u64,
                },
                None => return,
            },
            _ => return,
        };
        self.send(input);
    }

    fn send(&mut self, input: ViewerInput) {
        match self.tx.try_send(input) {
            Ok(()) => {}
            Err(TrySendError::Full(_)) => self.dropped += 1,
            // The viewer thread ended (its error comes out of `finish`).
            Err(TrySendError::Disconnected(_)) => {}
        }
    }

    /// Closes the view; the steps it dropped, here and on the way to a live viewer.
    fn finish(self) -> Result<u64, TapError> {
        drop(self.tx);
        let report = self.thread.join().map_err(|_| TapError::Panicked)??;
        Ok(self.dropped + report.live_messages_dropped)
    }
}

/// Moves the calling thread to Linux's batch scheduling class (its wake-ups do not preempt
/// running threads, but it gets its fair share) at nice value `nice` (Linux; elsewhere a
/// no-op). Best effort: if the kernel refuses, the thread keeps its priority.
fn move_this_thread_to_the_batch_class(nice: i32) {
    #[cfg(target_os = "linux")]
    {
        let param = libc::sched_param { sched_priority: 0 };
        // SAFETY: plain syscalls on the calling thread's own id (0 for sched_setscheduler);
        // `param` is valid for the call. Neither change needs a privilege.
        unsafe {
            let _ = libc::sched_setscheduler(0, libc::SCHED_BATCH, &param);
            let _ = libc::setpriority(libc::PRIO_PROCESS, libc::gettid() as libc::id_t, nice);
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = nice;
}

/// Moves the calling thread to the idle scheduling class (Linux; elsewhere a no-op). Best
/// effort: if the kernel refuses, the thread keeps its normal priority and the run goes on.
fn move_this_thread_to_the_idle_class() {
    #[cfg(target_os = "linux")]
    {
        let param = libc::sched_param { sched_priority: 0 };
        // SAFETY: pid 0 names the calling thread; `param` is a valid, initialised struct that
        // outlives the call. Lowering one's own class needs no privilege.
        let _ = unsafe { libc::sched_setscheduler(0, libc::SCHED_IDLE, &param) };
    }
}

/// The viewer thread: decimated inputs ⇒ Rerun. Stops at the first logging error (the
/// recorder then only sees a closed queue), and closes the recording in any case.
fn show(rx: Receiver<ViewerInput>, mut viewer: RunViewer) -> Result<FinishReport, ViewerError> {
    let logged = rx.iter().try_for_each(|input| match input {
        ViewerInput::GroundTruth(gt) => viewer.log_ground_truth(&gt),
        ViewerInput::SpatialGroundTruth(gt) => viewer.log_spatial_ground_truth(&gt),
        ViewerInput::Event(event) => viewer.log_event(&event),
        ViewerInput::RoundTrip {
            k,
            time_ns,
            round_trip_ns,
        } => viewer.log_round_trip(k, time_ns, round_trip_ns),
    });
    let finished = viewer.finish(VIEWER_FLUSH_TIMEOUT);
    logged.and(finished)
}
