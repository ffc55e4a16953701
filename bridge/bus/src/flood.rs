//! A command flood for `handsim bench soak --flood-per-s N`: bad commands at a steady rate on a
//! session's command key, as a careless or hostile peer would send them, so that the soak can
//! show the plant's memory stays flat while it rejects them.
//!
//! The flood cycles through four kinds: a command under an id that is not active
//! (`not_active`), a NaN torque (`non_finite`, or `not_active`), bytes that are no MessagePack
//! (`undecodable`) and, one in a hundred, a megabyte of garbage (`undecodable`; the log keeps
//! only its size and first bytes).

use std::time::{Duration, Instant};

use handsim_schemas::{keys, Command};
use handsim_wire::codec::encode;
use zenoh::qos::CongestionControl;
use zenoh::Wait;

use crate::{BusConfig, BusError, Role};

/// Publishes `per_s` bad commands a second on `session_name`'s command key for `duration`.
/// Returns how many it sent.
pub fn flood(config: &BusConfig, session_name: &str, per_s: u64, duration: Duration) -> Result<u64, BusError> {
    let session = config.open(Role::Controller)?;
    let publisher = session
        .declare_publisher(keys::command(session_name))
        // A flood that cannot be delivered is dropped, as a real one would be, not queued.
        .congestion_control(CongestionControl::Drop)
        .wait()
        .map_err(BusError::zenoh)?;
    let not_active = encode(&Command {
        controller_id: "flood".into(),
        torques_nm: vec![0.0; 8],
        ..Command::default()
    })?;
    let non_finite = encode(&Command {
        controller_id: "flood".into(),
        torques_nm: vec![f64::NAN; 8],
        ..Command::default()
    })?;
    let garbage = vec![0xc1u8; 64]; // 0xc1 is never used by MessagePack
    let megabyte = vec![0xc1u8; 1 << 20];
    let period = Duration::from_secs_f64(1.0 / per_s.max(1) as f64);
    let start = Instant::now();
    let mut sent = 0u64;
    while start.elapsed() < duration {
        let payload: &[u8] = match sent % 100 {
            99 => &megabyte,
            n if n % 3 == 0 => &not_active,
            n if n % 3 == 1 => &non_finite,
            _ => &garbage,
        };
        publisher.put(payload).wait().map_err(BusError::zenoh)?;
        sent += 1;
        // Paced against the start, so that a slow put does not lower the rate.
        if let Some(wait) = period.mul_f64(sent as f64).checked_sub(start.elapsed()) {
            std::thread::sleep(wait);
        }
    }
    let _ = session.close().wait();
    Ok(sent)
}
