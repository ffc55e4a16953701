//! Events as the sentences of the view's event log: what happened, to which finger, link or
//! controller, with the numbers in their units (a `Debug` dump is cut off by the viewer and
//! unreadable beside the scene).

use handsim_schemas::{Event, FinishReason, RejectReason};

/// `t = 0.1290 s: <what happened>`; `time_s` is the event's simulated time.
pub(super) fn sentence(event: &Event, time_s: f64) -> String {
    format!("t = {time_s:.4} s: {}", what_happened(event))
}

fn what_happened(event: &Event) -> String {
    match event {
        Event::ContactLost { finger, .. } => {
            format!("{finger} tip lost contact with the object (no deformation left)")
        }
        Event::ContactRegained {
            finger, impact_loss_j, ..
        } => format!(
            "{finger} tip touches the object again (impact loss {:.3} mJ)",
            impact_loss_j * 1e3
        ),
        Event::ContactPulling {
            finger, normal_force_n, ..
        } => format!(
            "{finger} tip pulls on the object (normal force {normal_force_n:.3} N): a real contact would separate"
        ),
        Event::ContactPushing {
            finger, normal_force_n, ..
        } => format!("{finger} tip pushes on the object again (normal force {normal_force_n:.3} N)"),
        Event::LinkInsideObject {
            finger,
            link_clearance_m,
            ..
        } => format!(
            "a {finger} link is {:.1} mm inside the object (only tips touch in this model)",
            -link_clearance_m * 1e3
        ),
        Event::LinkClear { finger, .. } => format!("every {finger} link is outside the object again"),
        Event::SlipStarted {
            finger,
            link,
            friction_cone_ratio,
            normal_force_n,
            ..
        } => format!(
            "{} starts to slip (|λ|/(μs·f) = {friction_cone_ratio:.3}, normal force {normal_force_n:.3} N)",
            contact_name(finger, *link)
        ),
        Event::SlipStopped { finger, link, .. } => format!("{} sticks again", contact_name(finger, *link)),
        Event::LinkContactStarted {
            finger,
            link,
            along_link_m,
            ..
        } => format!(
            "{finger} link {link} touches the object at {:.1} mm along the link",
            along_link_m * 1e3
        ),
        Event::LinkContactEnded { finger, link, .. } => {
            format!("{finger} link {link} no longer touches the object")
        }
        Event::ControllerJoined {
            controller_id,
            instance,
            ..
        } => format!("controller \"{controller_id}\" joined (process {instance})"),
        Event::ControllerLeft {
            controller_id,
            instance,
            ..
        } => format!("controller \"{controller_id}\" left (process {instance})"),
        Event::ControllerActivated { controller_id, k } => {
            format!("controller \"{controller_id}\" answers from step {k} on")
        }
        Event::SwapRefused {
            controller_id, detail, ..
        } => format!("swap to controller \"{controller_id}\" refused: {detail}"),
        Event::DeadlineMissed {
            controller_id,
            k,
            waited_ns,
        } => format!(
            "controller \"{controller_id}\" did not answer step {k} within {:.1} ms",
            *waited_ns as f64 / 1e6
        ),
        Event::CommandRejected {
            controller_id,
            instance,
            k,
            reason,
        } => {
            let from = match (controller_id, instance) {
                (Some(id), Some(instance)) => format!("controller \"{id}\" (process {instance})"),
                (Some(id), None) => format!("controller \"{id}\""),
                (None, _) => "an unknown sender".to_string(),
            };
            format!("a command from {from} at step {k} was dropped: {}", rejection(reason))
        }
        Event::RunPaused { k, detail } => format!("run paused at step {k}: {detail}"),
        Event::RunResumed { k, controller_id } => {
            format!("run resumed at step {k} with controller \"{controller_id}\"")
        }
        Event::RunFinished { k, reason } => match reason {
            FinishReason::Completed => format!("run finished at step {k}: the scenario's duration was reached"),
            FinishReason::Aborted { detail } => format!("run aborted at step {k}: {detail}"),
            FinishReason::PlantError { detail } => format!("run stopped at step {k}, the plant failed: {detail}"),
        },
    }
}

/// `left tip` or `left link 2` (as the scene labels them).
fn contact_name(finger: &str, link: Option<u32>) -> String {
    match link {
        None => format!("{finger} tip"),
        Some(link) => format!("{finger} link {link}"),
    }
}

fn rejection(reason: &RejectReason) -> String {
    match reason {
        RejectReason::Undecodable { detail } => format!("not a MessagePack command ({detail})"),
        RejectReason::WrongStep { expected, got } => format!("it answers step {got}, step {expected} was awaited"),
        RejectReason::WrongLength { expected, got } => format!("{got} torques, {expected} expected"),
        RejectReason::NonFinite { index } => format!("torque {index} is not finite"),
        RejectReason::NotActive { active } => format!("not the active controller (\"{active}\" is)"),
        RejectReason::DuplicateId => "another process claims the active controller's id".to_string(),
        RejectReason::NoToken => "its process declares no liveliness token under that id".to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn events_read_as_sentences_with_units() {
        let link = Event::LinkContactStarted {
            finger: "left".into(),
            link: 2,
            time_ns: 129_000_000,
            along_link_m: 0.031,
        };
        assert_eq!(
            sentence(&link, 0.129),
            "t = 0.1290 s: left link 2 touches the object at 31.0 mm along the link"
        );
        let inside = Event::LinkInsideObject {
            finger: "right".into(),
            time_ns: 0,
            link_clearance_m: -0.0012,
        };
        assert_eq!(
            what_happened(&inside),
            "a right link is 1.2 mm inside the object (only tips touch in this model)"
        );
        let rejected = Event::CommandRejected {
            controller_id: Some("law".into()),
            instance: None,
            k: 7,
            reason: RejectReason::WrongLength { expected: 8, got: 3 },
        };
        assert_eq!(
            what_happened(&rejected),
            "a command from controller \"law\" at step 7 was dropped: 3 torques, 8 expected"
        );
    }
}
