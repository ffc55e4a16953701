//! The bus recorder: a subscriber on `handsim/<s>/**` that hands every message to its
//! [`MessageSink`]s (the MCAP log, the Rerun view), off the lockstep path.
//!
//! ```text
//! Zenoh callback ──(bounded, blocking)──▶ recorder thread ──▶ each sink, in arrival order
//! ```
//!
//! * The callback only copies the sample into a bounded queue. If a sink cannot keep up, the
//!   queue fills and the publisher waits: a log never silently loses a message. A sink that
//!   must not slow the run (a view) hands the messages on to a lossy queue of its own.
//! * The recorder thread runs in Linux's batch class at nice [`RECORDER_NICE`]: its wake-ups do
//!   not preempt the lockstep, yet unlike an idle-class thread it is never starved when other
//!   processes load every core (an idle-class recorder behind a full queue would stall the run).
//!   So its backlog stays short: with the small queue ([`TAP_QUEUE`]) and a log that closes
//!   its chunks every half second, a killed plant loses less than the last second.
//! * A sink that fails is dropped (its error is the recorder's result at the end); the queue is
//!   still drained, so a failing disk does not stall the run.
//! * In the plant process (as `handsim plant` and `handsim run` use it, [`Provenance::PlantSession`])
//!   it logs the plant's own publications as the plant made them (this session's, by origin),
//!   and every other process's messages: commands and swap requests as they are, and whatever
//!   another process published on one of the plant's own keys apart, under
//!   [`keys::intrusion`] of that key, with its exact bytes — whatever it claims to be.
//! * Attached from another process ([`Provenance::Attached`]) it can judge only by content: a
//!   message on the state key that is not a state of the plant's instance is logged apart.
//!   Either way the log's `state` channel holds the plant's states only.

use std::sync::mpsc::{self, Receiver, TryRecvError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use handsim_schemas::keys;
use handsim_wire::codec::decode;
use handsim_wire::{
    unix_time_ns, BusMessage, MessageSink, SinkError, SinkReport, MAX_RECORDED_PAYLOAD_BYTES, OVERSIZE_HEAD_BYTES,
};
use serde::Deserialize;
use thiserror::Error;
use zenoh::sample::Locality;
use zenoh::Wait;

/// Samples waiting for the recorder thread (≈ 0.3 s of lockstep at full rate, 3 samples a
/// step): what a killed plant loses besides the open chunk.
pub const TAP_QUEUE: usize = 4 * 1024;
/// Nice value of the recorder thread (0 is normal, 19 the lowest).
pub const RECORDER_NICE: i32 = 10;
/// How often the recorder thread looks at its queue when it is empty.
const POLL_PERIOD: Duration = Duration::from_millis(1);

#[derive(Debug, Error)]
pub enum TapError {
    #[error("zenoh: {0}")]
    Zenoh(String),
    #[error("{0}")]
    Sink(SinkError),
    #[error("the recorder thread panicked")]
    Panicked,
}

/// A running recorder; [`BusTap::finish`] stops it and closes its sinks.
pub struct BusTap {
    subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
    thread: JoinHandle<Result<SinkReport, TapError>>,
}

impl BusTap {
    /// Subscribes to everything of `session_name` and starts the recorder thread feeding `sinks`;
    /// `provenance` says how the plant's own messages are told from intrusions.
    pub fn start(
        session: &zenoh::Session,
        session_name: &str,
        provenance: Provenance,
        sinks: Vec<Box<dyn MessageSink>>,
    ) -> Result<Self, TapError> {
        let (tx, rx) = mpsc::sync_channel::<BusMessage>(TAP_QUEUE);
        let (origins, intrusions) = match provenance {
            // Everything this session publishes is the plant's; from elsewhere, on the plant's
            // keys, an intrusion.
            Provenance::PlantSession => (vec![(Locality::SessionLocal, false), (Locality::Remote, true)], None),
            Provenance::Attached { plant_instance } => (
                vec![(Locality::Any, false)],
                Some(StateIntrusions::new(session_name, plant_instance)),
            ),
        };
        let thread = std::thread::Builder::new()
            .name("handsim-recorder".into())
            .spawn(move || {
                move_this_thread_to_the_batch_class(RECORDER_NICE);
                record(rx, intrusions, sinks)
            })
            .map_err(|e| TapError::Zenoh(format!("cannot start the recorder thread: {e}")))?;
        let session_prefix = format!("{}/{session_name}/", keys::ROOT);
        let subscribers = origins
            .into_iter()
            .map(|(origin, foreign)| {
                let (tx, session_prefix) = (tx.clone(), session_prefix.clone());
                session
                    .declare_subscriber(keys::everything(session_name))
                    .allowed_origin(origin)
                    .callback(move |sample| {
                        let mut message = message_of(&sample, &session_prefix);
                        if let (true, Some(suffix)) = (foreign, message.suffix.as_deref()) {
                            if PLANT_SUFFIXES.contains(&suffix) {
                                let apart = keys::intrusion_suffix(suffix);
                                message.key = format!("{session_prefix}{apart}");
                                message.suffix = Some(apart);
                            }
                        }
                        // Blocks when the recorder is behind (never drops); fails only once it
                        // stopped.
                        let _ = tx.send(message);
                    })
                    .wait()
                    .map_err(|e| TapError::Zenoh(e.to_string()))
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self { subscribers, thread })
    }

    /// Stops listening, lets the recorder drain its queue, closes the sinks.
    pub fn finish(self) -> Result<SinkReport, TapError> {
        // Undeclaring drops the callbacks and with them the queue's senders: the thread then ends.
        for subscriber in self.subscribers {
            subscriber
                .undeclare()
                .wait()
                .map_err(|e| TapError::Zenoh(e.to_string()))?;
        }
        self.thread.join().map_err(|_| TapError::Panicked)?
    }
}

/// How a recorder tells the plant's own messages from what other processes publish on the
/// plant's keys (intrusions, logged apart under [`keys::intrusion`]).
pub enum Provenance {
    /// The recorder shares the plant's Zenoh session (`handsim plant`, `handsim run`): what this
    /// session published is the plant's, whatever it says; what reached it from another process
    /// on one of the plant's keys is an intrusion, whatever it says.
    PlantSession,
    /// A recorder in another process (`handsim record`, `handsim view`): it can only judge by
    /// content, so a message on the state key that is not a state of `plant_instance` is an
    /// intrusion.
    Attached { plant_instance: String },
}

/// The keys only the plant publishes on (suffixes under `handsim/<s>/`).
const PLANT_SUFFIXES: &[&str] = &[
    keys::DESCRIPTION,
    keys::STATE,
    keys::EVENT,
    keys::GROUND_TRUTH,
    keys::GROUND_TRUTH_SPATIAL,
];

/// `sample` as a [`BusMessage`]; an oversized payload as its head only (the log records its
/// size), copied without making the whole of it contiguous first.
fn message_of(sample: &zenoh::sample::Sample, session_prefix: &str) -> BusMessage {
    let key = sample.key_expr().as_str();
    let payload = sample.payload();
    let payload_len = payload.len();
    let kept = if payload_len > MAX_RECORDED_PAYLOAD_BYTES {
        let mut head = vec![0; OVERSIZE_HEAD_BYTES];
        let _ = std::io::Read::read_exact(&mut payload.reader(), &mut head);
        head
    } else {
        payload.to_bytes().into_owned()
    };
    BusMessage {
        key: key.to_string(),
        suffix: key.strip_prefix(session_prefix).map(str::to_string),
        encoding: sample.encoding().to_string(),
        payload: kept,
        payload_len,
        received: Instant::now(),
        received_unix_ns: unix_time_ns(),
    }
}

/// What marks a message on the state key as one of the plant's.
#[derive(Deserialize)]
struct StateInstance {
    instance: String,
}

/// Moves what another peer publishes on the state key to a key of its own (an attached
/// recorder, which judges by content).
struct StateIntrusions {
    /// `handsim/<s>/state`.
    state_key: String,
    /// `handsim/<s>/intrusion/state` and its suffix.
    intrusion_key: String,
    intrusion_suffix: String,
    /// The plant's instance.
    instance: String,
}

impl StateIntrusions {
    fn new(session_name: &str, instance: String) -> Self {
        Self {
            state_key: keys::state(session_name),
            intrusion_key: keys::intrusion(session_name, keys::STATE),
            intrusion_suffix: keys::intrusion_suffix(keys::STATE),
            instance,
        }
    }

    /// `message`, re-keyed under [`keys::intrusion`] if it is on the state key but not a state
    /// of the plant's instance (decoded in the recorder thread: off the lockstep's path).
    fn sort(&self, mut message: BusMessage) -> BusMessage {
        if message.key != self.state_key {
            return message;
        }
        let of_plant = decode::<StateInstance>(&message.payload).is_ok_and(|s| s.instance == self.instance);
        if !of_plant {
            message.key.clone_from(&self.intrusion_key);
            message.suffix = Some(self.intrusion_suffix.clone());
        }
        message
    }
}

/// The recorder thread: queue ⇒ (intrusions apart) ⇒ every sink.
fn record(
    rx: Receiver<BusMessage>,
    intrusions: Option<StateIntrusions>,
    mut sinks: Vec<Box<dyn MessageSink>>,
) -> Result<SinkReport, TapError> {
    let mut first_error = None;
    // A sink that fails is dropped; the queue is drained in any case (a stuck queue would
    // stall the run).
    let keep = |result: Result<(), SinkError>, error: &mut Option<SinkError>| match result {
        Ok(()) => true,
        Err(e) => {
            error.get_or_insert(e);
            false
        }
    };
    loop {
        // Polled, not woken per message: a wake-up per sample would cost the lockstep's own
        // thread wake-ups on two cores (the queue holds seconds of samples).
        match rx.try_recv() {
            Ok(message) => {
                let message = match &intrusions {
                    Some(intrusions) => intrusions.sort(message),
                    None => message,
                };
                sinks.retain_mut(|sink| keep(sink.message(&message), &mut first_error))
            }
            Err(TryRecvError::Empty) => {
                // Also while a paused run sends nothing: a log closes the chunk when it is due.
                sinks.retain_mut(|sink| keep(sink.idle(), &mut first_error));
                std::thread::sleep(POLL_PERIOD);
            }
            Err(TryRecvError::Disconnected) => break,
        }
    }
    let mut report = SinkReport::default();
    for sink in sinks {
        match sink.finish() {
            Ok(r) => report = report + r,
            Err(e) => {
                first_error.get_or_insert(e);
            }
        }
    }
    match first_error {
        Some(e) => Err(TapError::Sink(e)),
        None => Ok(report),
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

#[cfg(test)]
mod tests {
    use super::*;
    use handsim_schemas::State;
    use handsim_wire::codec::encode;

    fn message(key: String, payload: Vec<u8>) -> BusMessage {
        BusMessage {
            suffix: key.strip_prefix("handsim/s/").map(str::to_string),
            key,
            encoding: "application/msgpack".into(),
            payload_len: payload.len(),
            payload,
            received: Instant::now(),
            received_unix_ns: 0,
        }
    }

    fn state_of(instance: &str) -> Vec<u8> {
        encode(&State {
            instance: instance.into(),
            ..State::default()
        })
        .unwrap()
    }

    #[test]
    fn only_the_plants_states_stay_on_the_state_key() {
        let intrusions = StateIntrusions::new("s", "plant-1".into());
        let kept = intrusions.sort(message(keys::state("s"), state_of("plant-1")));
        assert_eq!(
            (kept.key.as_str(), kept.suffix.as_deref()),
            ("handsim/s/state", Some("state"))
        );
        for payload in [state_of("stranger"), b"\xc1 garbage".to_vec()] {
            let apart = intrusions.sort(message(keys::state("s"), payload.clone()));
            assert_eq!(
                (apart.key.as_str(), apart.suffix.as_deref()),
                ("handsim/s/intrusion/state", Some("intrusion/state"))
            );
            assert_eq!(apart.payload, payload, "bytes unchanged");
        }
        let command = intrusions.sort(message(keys::command("s"), b"\xc1".to_vec()));
        assert_eq!(command.key, "handsim/s/command", "other keys are not judged");
    }
}
