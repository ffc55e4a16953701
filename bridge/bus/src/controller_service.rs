//! The controller service: answers the plant's states with a [`Law`] of any plant kind, a
//! short loop over [`ControllerClient`] (which holds the protocol: description, token,
//! instance filter, `k` order, standby and takeover, rejections, the plant's token):
//!
//! ```text
//! open ⇒ loop { next ⇒ State (reset the law on takeover) ⇒ law.answer ⇒ send | Finished ⇒ stop } ⇒ close
//! ```

use std::time::Duration;

use handsim_scenario::Law;
use handsim_schemas::Description;
use zenoh::Session;

use crate::breakdown::Stage;
use crate::client::{check_description, ClientOptions, ControllerClient, ControllerSummary, Next};
use crate::BusError;

#[derive(Debug, Clone)]
pub struct ControllerOptions {
    /// Who it is and how it waits.
    pub client: ClientOptions,
    /// Give up when no state arrives for this long (`None`: wait for ever).
    pub idle_timeout: Option<Duration>,
    /// Testing aid: wait this long before computing each answer (a slow law), to exercise the
    /// plant's deadline and fault policies.
    pub answer_delay: Duration,
}

impl Default for ControllerOptions {
    fn default() -> Self {
        Self {
            client: ClientOptions::default(),
            idle_timeout: None,
            answer_delay: Duration::ZERO,
        }
    }
}

/// Runs `law` against the plant of `options.session` until the run finishes.
pub fn run(
    session: &Session,
    law: &mut dyn Law,
    joint_count: usize,
    options: &ControllerOptions,
) -> Result<ControllerSummary, BusError> {
    let space = law.space();
    let fits = move |d: &Description| check_description(d, space, joint_count);
    let mut client = ControllerClient::open(session, &options.client, &fits)?;
    let mut torques_nm = vec![0.0; joint_count];
    let mut signals = Vec::new();
    let result = loop {
        let (state, takeover) = match client.next(options.idle_timeout) {
            Ok(Next::State { state, takeover }) => (state, takeover),
            Ok(Next::Finished(_)) => break Ok(()),
            Err(e) => break Err(e),
        };
        if takeover {
            law.reset();
        }
        std::thread::sleep(options.answer_delay);
        let answering = client.breakdown().now();
        if let Err(e) = law.answer(&state, &mut torques_nm, &mut signals) {
            break Err(BusError::Law(e));
        }
        client.breakdown().lap(Stage::Law, answering);
        if let Err(e) = client.send(state.k, &torques_nm, &signals) {
            break Err(e);
        }
    };
    let summary = client.close()?;
    result.map(|()| summary)
}
