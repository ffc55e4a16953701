//! The Rerun view as a sink of the bus recorder: the decimated steps go to a viewer thread
//! through a small lossy queue, so a slow or absent viewer never slows or stalls a run (what
//! it cannot take is dropped from the view and counted, never from the log).
//!
//! The viewer thread (and the threads Rerun starts from it, which inherit it) runs in Linux's
//! idle scheduling class: it takes only the CPU time the lockstep leaves, so on two cores it
//! never preempts the plant, the controller or Zenoh's threads.

use std::collections::HashMap;
use std::sync::mpsc::{self, Receiver, SyncSender, TrySendError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use handsim_schemas::{keys, Description, Event};
use handsim_wire::codec::decode;
use handsim_wire::{BusMessage, MessageSink, SinkError, SinkReport, Stamp};

use crate::viewer::{FinishReport, RunViewer, ViewerError, ViewerOptions, ViewerSinks};

/// Decimated steps waiting for the viewer thread.
const VIEWER_QUEUE: usize = 256;
/// How long the viewer may take to flush at the end.
const VIEWER_FLUSH_TIMEOUT: Duration = Duration::from_secs(5);

enum ViewerInput {
    /// A wanted step's ground truth, decoded on the viewer thread.
    GroundTruth(Vec<u8>),
    Event(Event),
    RoundTrip {
        k: u64,
        time_ns: u64,
        round_trip_ns: u64,
    },
}

/// The recorder's side of the viewer thread.
pub struct ViewerFeed {
    tx: SyncSender<ViewerInput>,
    thread: JoinHandle<Result<FinishReport, ViewerError>>,
    every_n_steps: u64,
    ground_truth_suffix: &'static str,
    /// When state `k` went out, until its command comes back.
    state_sent: HashMap<u64, (Instant, u64)>,
    dropped: u64,
}

impl ViewerFeed {
    /// Starts the viewer thread, which opens the view itself so that Rerun's own threads
    /// inherit its idle scheduling class.
    pub fn start(description: &Description, sinks: &ViewerSinks, options: &ViewerOptions) -> Result<Self, ViewerError> {
        let (description, sinks, options) = (description.clone(), sinks.clone(), options.clone());
        let ground_truth_suffix = keys::ground_truth_suffix(description.space);
        let (opened_tx, opened_rx) = mpsc::sync_channel::<Result<u64, ViewerError>>(1);
        let (tx, rx) = mpsc::sync_channel::<ViewerInput>(VIEWER_QUEUE);
        let thread = std::thread::Builder::new()
            .name("handsim-viewer".into())
            .spawn(move || {
                move_this_thread_to_the_idle_class();
                let viewer = match RunViewer::new(&description, &sinks, &options) {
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
            .map_err(|source| ViewerError::Thread {
                name: "handsim-viewer",
                source,
            })?;
        let every_n_steps = opened_rx.recv().map_err(|_| ViewerError::ThreadDied)??;
        Ok(Self {
            tx,
            thread,
            every_n_steps,
            ground_truth_suffix,
            state_sent: HashMap::new(),
            dropped: 0,
        })
    }

    fn wants(&self, k: u64) -> bool {
        k.is_multiple_of(self.every_n_steps)
    }

    fn send(&mut self, input: ViewerInput) {
        match self.tx.try_send(input) {
            Ok(()) => {}
            Err(TrySendError::Full(_)) => self.dropped += 1,
            // The viewer thread ended (its error comes out of `finish`).
            Err(TrySendError::Disconnected(_)) => {}
        }
    }
}

impl MessageSink for ViewerFeed {
    /// A bus message ⇒ the viewer's queue, if the view wants it and has room. Only the step is
    /// decoded of the steps the view skips (most of them).
    fn message(&mut self, m: &BusMessage) -> Result<(), SinkError> {
        let Some(suffix) = m.suffix.as_deref() else {
            return Ok(());
        };
        if suffix == keys::EVENT {
            if let Ok(event) = decode::<Event>(&m.payload) {
                self.send(ViewerInput::Event(event));
            }
            return Ok(());
        }
        let Ok(Stamp { k: Some(k), time_ns }) = decode::<Stamp>(&m.payload) else {
            return Ok(());
        };
        let input = if suffix == self.ground_truth_suffix && self.wants(k) {
            ViewerInput::GroundTruth(m.payload.clone())
        } else if suffix == keys::STATE && self.wants(k) {
            self.state_sent.insert(k, (m.received, time_ns.unwrap_or_default()));
            return Ok(());
        } else if suffix == keys::COMMAND {
            let Some((sent, time_ns)) = self.state_sent.remove(&k) else {
                return Ok(());
            };
            ViewerInput::RoundTrip {
                k,
                time_ns,
                round_trip_ns: m.received.saturating_duration_since(sent).as_nanos() as u64,
            }
        } else {
            return Ok(());
        };
        self.send(input);
        Ok(())
    }

    /// Closes the view; the steps it dropped, here and on the way to a live viewer.
    fn finish(self: Box<Self>) -> Result<SinkReport, SinkError> {
        let Self {
            tx, thread, dropped, ..
        } = *self;
        drop(tx);
        let report = thread.join().map_err(|_| ViewerError::ThreadDied)??;
        Ok(SinkReport {
            logged: 0,
            dropped: dropped + report.live_messages_dropped,
        })
    }
}

/// The viewer thread: decimated inputs ⇒ Rerun. Stops at the first logging error (the
/// recorder then only sees a closed queue), and closes the recording in any case.
fn show(rx: Receiver<ViewerInput>, mut viewer: RunViewer) -> Result<FinishReport, ViewerError> {
    let logged = rx.iter().try_for_each(|input| match input {
        ViewerInput::GroundTruth(payload) => viewer.log_ground_truth_bytes(&payload).map(|_| ()),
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

/// What [`replay`] streamed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Replayed {
    /// Simulation steps in the log (its ground truths).
    pub steps: u64,
    /// Of those, the steps drawn (one per view frame, see the viewer's decimation).
    pub drawn: u64,
}

/// A recorded run's messages `(key suffix, payload)`, in log order ⇒ a Rerun view (an .rrd
/// file or a viewer).
pub fn replay<'a>(
    description: &Description,
    messages: impl IntoIterator<Item = (&'a str, &'a [u8])>,
    sinks: &ViewerSinks,
    options: &ViewerOptions,
) -> Result<Replayed, ViewerError> {
    let mut viewer = RunViewer::new(description, sinks, options)?;
    let mut replayed = Replayed::default();
    for (suffix, payload) in messages {
        if suffix == viewer.ground_truth_suffix() {
            replayed.steps += 1;
            replayed.drawn += u64::from(viewer.log_ground_truth_bytes(payload)?);
        } else if suffix == keys::EVENT {
            let event = decode::<Event>(payload).map_err(|detail| ViewerError::Undecodable {
                suffix: keys::EVENT,
                detail,
            })?;
            viewer.log_event(&event)?;
        }
    }
    viewer.finish(Duration::from_secs(10))?;
    Ok(replayed)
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
