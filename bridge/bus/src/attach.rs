//! A recorder attached to a running plant from another process or host (`handsim view`,
//! `handsim record`): the plant's description fetched, then the bus recorder on a session of
//! its own, until the run finishes or the plant disappears.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError};
use std::sync::Arc;
use std::time::{Duration, Instant};

use handsim_schemas::{keys, Event};
use handsim_wire::codec::{decode, encode};
use handsim_wire::{unix_time_ns, BusMessage, SinkReport};
use zenoh::Wait;

use crate::controller_service;
use crate::services::{ServiceError, SinkFactory};
use crate::tap::{BusTap, Provenance};
use crate::{BusConfig, BusError, Role};

/// A recorder attached to the running plant of a session, from another process or host: it
/// fetched the plant's description and subscribes to everything of the session. Through a
/// Zenoh router it sees every message, the controllers' commands included; connected to the
/// plant as a peer it sees only the plant's publications (see [`handsim_schemas`]' topology
/// note): enough for a view, not for a log that `replay --verify` can check.
pub struct Attachment {
    session: zenoh::Session,
    session_name: String,
    tap: BusTap,
    /// `true`: the run finished; `false`: the plant's liveliness token disappeared.
    finished: Receiver<bool>,
    /// Ground truths seen: the heartbeat of the idle timeout.
    alive: Arc<AtomicU64>,
    subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
}

impl Attachment {
    /// Opens a session, fetches the plant's description (which must run `scenario`, when
    /// given) and starts recording into the sinks `sinks` makes of it. Messages published from
    /// the moment this returns are recorded.
    pub fn start(
        bus: &BusConfig,
        session_name: &str,
        scenario: Option<&str>,
        sinks: SinkFactory<'_>,
    ) -> Result<Self, ServiceError> {
        let session = bus.open(Role::Controller)?;
        Self::start_on(session.clone(), session_name, scenario, sinks).inspect_err(|_| {
            let _ = session.close().wait();
        })
    }

    fn start_on(
        session: zenoh::Session,
        session_name: &str,
        scenario: Option<&str>,
        sinks: SinkFactory<'_>,
    ) -> Result<Self, ServiceError> {
        let fits = controller_service::check_schema_version;
        let description =
            controller_service::fetch_description(&session, session_name, Duration::from_secs(10), &fits)?.description;
        if let Some(name) = scenario.filter(|name| *name != description.scenario) {
            return Err(ServiceError::Spec(format!(
                "the plant of session {session_name:?} runs scenario {:?}, not {name:?}",
                description.scenario
            )));
        }
        let (finished_tx, finished) = mpsc::channel::<bool>();
        let plant_gone_tx = finished_tx.clone();
        let finished_sub = session
            .declare_subscriber(keys::event(session_name))
            .callback(move |sample| {
                let event = decode::<Event>(&sample.payload().to_bytes());
                if matches!(event, Ok(Event::RunFinished { .. })) {
                    let _ = finished_tx.send(true);
                }
            })
            .wait()
            .map_err(BusError::zenoh)?;
        let plant_sub = session
            .liveliness()
            .declare_subscriber(keys::plant_token(session_name))
            .history(true)
            .callback(move |sample| {
                if sample.kind() == zenoh::sample::SampleKind::Delete {
                    let _ = plant_gone_tx.send(false);
                }
            })
            .wait()
            .map_err(BusError::zenoh)?;
        let alive = Arc::new(AtomicU64::new(0));
        let counter = alive.clone();
        let heartbeat_sub = session
            .declare_subscriber(keys::ground_truth_of(description.space, session_name))
            .callback(move |_| {
                counter.fetch_add(1, Ordering::Relaxed);
            })
            .wait()
            .map_err(BusError::zenoh)?;
        let mut sinks = sinks(&description).map_err(ServiceError::Sink)?.sinks;
        // The plant published its description before it could be fetched, so before this
        // recorder listened: log the fetched one first, or the log would lack it.
        let key = keys::description(session_name);
        let payload = encode(&description).map_err(BusError::from)?;
        let fetched = BusMessage {
            suffix: key
                .strip_prefix(&format!("{}/{session_name}/", keys::ROOT))
                .map(str::to_string),
            key,
            encoding: handsim_schemas::ENCODING.into(),
            payload_len: payload.len(),
            payload,
            received: Instant::now(),
            received_unix_ns: unix_time_ns(),
        };
        for sink in &mut sinks {
            sink.message(&fetched).map_err(ServiceError::Sink)?;
        }
        let tap = BusTap::start(
            &session,
            session_name,
            Provenance::Attached {
                plant_instance: description.instance.clone(),
            },
            sinks,
        )?;
        Ok(Self {
            session,
            session_name: session_name.into(),
            tap,
            finished,
            alive,
            subscribers: vec![finished_sub, heartbeat_sub, plant_sub],
        })
    }

    /// Records until the run finishes, the plant disappears or no ground truth has arrived
    /// for `idle_timeout`; then closes the log and the view (nothing seen is lost) and returns
    /// the recorder's summary. A plant that disappeared is [`BusError::PlantGone`].
    pub fn record_to_end(self, idle_timeout: Duration) -> Result<SinkReport, ServiceError> {
        let mut seen = 0;
        let plant_gone = loop {
            match self.finished.recv_timeout(idle_timeout) {
                Ok(finished) => break !finished,
                Err(RecvTimeoutError::Disconnected) => break false,
                Err(RecvTimeoutError::Timeout) => {
                    let now = self.alive.load(Ordering::Relaxed);
                    if now == seen {
                        break false;
                    }
                    seen = now;
                }
            }
        };
        drop(self.subscribers);
        // What was seen is written in any case.
        let summary = self.tap.finish();
        let _ = self.session.close().wait();
        let summary = summary?;
        if plant_gone {
            return Err(ServiceError::Bus(BusError::PlantGone(format!(
                "the plant of session {:?} left without finishing the run; what was recorded up to then is kept",
                self.session_name
            ))));
        }
        Ok(summary)
    }
}
