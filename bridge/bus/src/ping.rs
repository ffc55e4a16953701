//! The raw Zenoh ping-pong of `handsim bench lockstep`: the transport's floor, measured with
//! the same session settings and wait strategy as the lockstep (`handsim bench ping` listens
//! and measures, `handsim bench pong` connects and echoes).

use std::sync::Arc;
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};
use zenoh::qos::CongestionControl;
use zenoh::Wait;

use crate::inbox::{Inbox, WaitStrategy};
use crate::stats::{percentiles, Percentiles};
use crate::{BusConfig, BusError, Role};

const PING_KEY: &str = "handsim-bench/ping";
const PONG_KEY: &str = "handsim-bench/pong";

/// What `handsim bench ping` prints (one JSON line).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PingResult {
    pub size: usize,
    pub round_trips: usize,
    pub per_s: f64,
    pub round_trip_us: PingPercentiles,
}

/// [`Percentiles`] as read back from JSON.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct PingPercentiles {
    pub mean_us: f64,
    pub p50_us: f64,
    pub p90_us: f64,
    pub p99_us: f64,
}

impl From<Percentiles> for PingPercentiles {
    fn from(p: Percentiles) -> Self {
        Self {
            mean_us: p.mean_us,
            p50_us: p.p50_us,
            p90_us: p.p90_us,
            p99_us: p.p99_us,
        }
    }
}

/// Raw ping-pong: listens on `config`, waits for a ponger, then `count` round trips of a
/// `size`-byte payload (after `count / 10` warm-up ones), then tells the ponger to stop.
pub fn ping(config: &BusConfig, wait: WaitStrategy, size: usize, count: usize) -> Result<PingResult, BusError> {
    let session = config.open(Role::Plant)?;
    let publisher = session
        .declare_publisher(PING_KEY)
        .congestion_control(CongestionControl::Block)
        .express(true)
        .wait()
        .map_err(BusError::zenoh)?;
    let inbox = Arc::new(Inbox::new(wait));
    let _subscriber = {
        let inbox = inbox.clone();
        session
            .declare_subscriber(PONG_KEY)
            .callback(move |s| inbox.push(s.payload().len()))
            .wait()
            .map_err(BusError::zenoh)?
    };
    let give_up = Instant::now() + Duration::from_secs(20);
    while !publisher.matching_status().wait().map_err(BusError::zenoh)?.matching() {
        if Instant::now() >= give_up {
            return Err(BusError::Timeout("no ponger".into()));
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let payload = vec![0xA5u8; size.max(1)];
    let warmup = count / 10;
    let mut samples = Vec::with_capacity(count);
    let mut start = Instant::now();
    for i in 0..count + warmup {
        if i == warmup {
            samples.clear();
            start = Instant::now();
        }
        let t0 = Instant::now();
        publisher.put(payload.clone()).wait().map_err(BusError::zenoh)?;
        match inbox.pop(Some(t0 + Duration::from_secs(5))) {
            Some(n) if n == payload.len() => samples.push(t0.elapsed().as_nanos() as u64),
            Some(n) => return Err(BusError::Protocol(format!("pong of {n} bytes"))),
            None => return Err(BusError::Timeout("pong lost".into())),
        }
    }
    let wall = start.elapsed();
    // An empty payload stops the ponger.
    publisher.put(Vec::<u8>::new()).wait().map_err(BusError::zenoh)?;
    std::thread::sleep(Duration::from_millis(100));
    session.close().wait().map_err(BusError::zenoh)?;
    Ok(PingResult {
        size: payload.len(),
        round_trips: samples.len(),
        per_s: samples.len() as f64 / wall.as_secs_f64().max(1e-12),
        round_trip_us: percentiles(&samples).into(),
    })
}

/// Raw echo: connects to `config` and publishes every ping back, until an empty one (or 20 s
/// without any).
pub fn pong(config: &BusConfig, wait: WaitStrategy) -> Result<(), BusError> {
    let session = config.open(Role::Controller)?;
    let publisher = session
        .declare_publisher(PONG_KEY)
        .congestion_control(CongestionControl::Block)
        .express(true)
        .wait()
        .map_err(BusError::zenoh)?;
    let inbox = Arc::new(Inbox::new(wait));
    let _subscriber = {
        let inbox = inbox.clone();
        session
            .declare_subscriber(PING_KEY)
            .callback(move |s| inbox.push(s.payload().to_bytes().into_owned()))
            .wait()
            .map_err(BusError::zenoh)?
    };
    loop {
        let Some(bytes) = inbox.pop(Some(Instant::now() + Duration::from_secs(20))) else {
            return Err(BusError::Timeout("no ping for 20 s".into()));
        };
        if bytes.is_empty() {
            return session.close().wait().map_err(BusError::zenoh);
        }
        publisher.put(bytes).wait().map_err(BusError::zenoh)?;
    }
}
