//! Zenoh key expressions, all under `handsim/<session>/…`.
//!
//! | key | publisher | payload |
//! | --- | --- | --- |
//! | `handsim/<s>/description` | plant (also a queryable) | [`Description`](crate::Description) |
//! | `handsim/<s>/state` | plant | [`State`](crate::State) |
//! | `handsim/<s>/command` | controllers | [`Command`](crate::Command) |
//! | `handsim/<s>/event` | plant | [`Event`](crate::Event) |
//! | `handsim/<s>/ground_truth` | plant (planar) | [`GroundTruth`](crate::GroundTruth) |
//! | `handsim/<s>/ground_truth_spatial` | plant (3-D) | [`SpatialGroundTruth`](crate::SpatialGroundTruth) |
//! | `handsim/<s>/control/active` | anyone (swap requests) | [`ActivateRequest`](crate::ActivateRequest) |
//! | `handsim/<s>/controllers/<id>/<instance>` | controllers (liveliness tokens; `<instance>` is the `Command::instance` of the process) | none |
//! | `handsim/<s>/plant` | the plant (liveliness token: its disappearance tells controllers and recorders the plant is gone) | none |
//! | `handsim/<s>/intrusion/<key>` | nobody: where the plant's recorder logs what other processes published on its key `<key>` | any bytes |
//!
//! With the QoS and the encoding rules: `handsim protocol` and `PROTOCOL.md`.
//!
//! Session names and controller ids are single key chunks: see [`is_valid_name`].

/// First chunk of every handsim key.
pub const ROOT: &str = "handsim";
/// Default session name.
pub const DEFAULT_SESSION: &str = "default";

pub const DESCRIPTION: &str = "description";
pub const STATE: &str = "state";
pub const COMMAND: &str = "command";
pub const EVENT: &str = "event";
pub const GROUND_TRUTH: &str = "ground_truth";
pub const GROUND_TRUTH_SPATIAL: &str = "ground_truth_spatial";
pub const CONTROL_ACTIVE: &str = "control/active";
pub const CONTROLLERS: &str = "controllers";
pub const PLANT: &str = "plant";
pub const INTRUSION: &str = "intrusion";

fn key(session: &str, suffix: &str) -> String {
    format!("{ROOT}/{session}/{suffix}")
}

/// `handsim/<s>/description`.
pub fn description(session: &str) -> String {
    key(session, DESCRIPTION)
}
/// `handsim/<s>/state`.
pub fn state(session: &str) -> String {
    key(session, STATE)
}
/// `handsim/<s>/command`.
pub fn command(session: &str) -> String {
    key(session, COMMAND)
}
/// `handsim/<s>/event`.
pub fn event(session: &str) -> String {
    key(session, EVENT)
}
/// `handsim/<s>/ground_truth`.
pub fn ground_truth(session: &str) -> String {
    key(session, GROUND_TRUTH)
}
/// `handsim/<s>/ground_truth_spatial` (3-D plants).
pub fn ground_truth_spatial(session: &str) -> String {
    key(session, GROUND_TRUTH_SPATIAL)
}
/// The ground-truth key suffix of a plant of `space`.
pub fn ground_truth_suffix(space: crate::Space) -> &'static str {
    match space {
        crate::Space::Planar => GROUND_TRUTH,
        crate::Space::Spatial => GROUND_TRUTH_SPATIAL,
    }
}
/// The ground-truth key of a plant of `space`.
pub fn ground_truth_of(space: crate::Space, session: &str) -> String {
    key(session, ground_truth_suffix(space))
}
/// `handsim/<s>/control/active`: swap requests ([`ActivateRequest`](crate::ActivateRequest)).
pub fn control_active(session: &str) -> String {
    key(session, CONTROL_ACTIVE)
}
/// `handsim/<s>/controllers/<id>/<instance>`: the liveliness token of the process `instance`
/// (its `Command::instance`) serving controller `id`. The instance is in the key so that the
/// plant tells two processes claiming one id apart (liveliness merges equal keys).
pub fn controller_token(session: &str, controller_id: &str, instance: &str) -> String {
    format!("{ROOT}/{session}/{CONTROLLERS}/{controller_id}/{instance}")
}
/// `handsim/<s>/controllers/*/*`: every controller's liveliness token.
pub fn controller_tokens(session: &str) -> String {
    key(session, &format!("{CONTROLLERS}/*/*"))
}
/// `handsim/<s>/plant`: the plant's liveliness token.
pub fn plant_token(session: &str) -> String {
    key(session, PLANT)
}
/// `intrusion/<suffix>`: the suffix under which a recorder logs apart what another peer published
/// on the plant's key `suffix`.
pub fn intrusion_suffix(suffix: &str) -> String {
    format!("{INTRUSION}/{suffix}")
}
/// `handsim/<s>/intrusion/<suffix>` (see [`intrusion_suffix`]).
pub fn intrusion(session: &str, suffix: &str) -> String {
    key(session, &intrusion_suffix(suffix))
}
/// `handsim/<s>/**`: everything of a session (recorders).
pub fn everything(session: &str) -> String {
    key(session, "**")
}

/// Controller id and instance of a liveliness token key of `session`, or `None` for another key.
pub fn controller_of_token<'a>(session: &str, token_key: &'a str) -> Option<(&'a str, &'a str)> {
    let rest = token_key
        .strip_prefix(ROOT)?
        .strip_prefix('/')?
        .strip_prefix(session)?
        .strip_prefix('/')?
        .strip_prefix(CONTROLLERS)?
        .strip_prefix('/')?;
    let (id, instance) = rest.split_once('/')?;
    (is_valid_name(id) && is_valid_name(instance)).then_some((id, instance))
}

/// Whether `name` can be a session name or a controller id: one key chunk of 1 to 64 ASCII
/// letters, digits, `-`, `_` or `.` (no `/`, no wildcard or special character of Zenoh key
/// expressions).
pub fn is_valid_name(name: &str) -> bool {
    !name.is_empty()
        && name.len() <= 64
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'-' | b'_' | b'.'))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_are_under_the_session() {
        assert_eq!(description("s1"), "handsim/s1/description");
        assert_eq!(state("s1"), "handsim/s1/state");
        assert_eq!(command("s1"), "handsim/s1/command");
        assert_eq!(event("s1"), "handsim/s1/event");
        assert_eq!(ground_truth("s1"), "handsim/s1/ground_truth");
        assert_eq!(control_active("s1"), "handsim/s1/control/active");
        assert_eq!(controller_token("s1", "pd", "ab12"), "handsim/s1/controllers/pd/ab12");
        assert_eq!(controller_tokens("s1"), "handsim/s1/controllers/*/*");
        assert_eq!(everything("s1"), "handsim/s1/**");
        assert_eq!(intrusion("s1", STATE), "handsim/s1/intrusion/state");
    }

    #[test]
    fn token_keys_give_back_the_controller_id_and_instance() {
        assert_eq!(
            controller_of_token("s1", &controller_token("s1", "pd-2", "9f")),
            Some(("pd-2", "9f"))
        );
        assert_eq!(controller_of_token("s2", &controller_token("s1", "pd", "9f")), None);
        assert_eq!(
            controller_of_token("s1", "handsim/s1/controllers/pd"),
            None,
            "no instance"
        );
        assert_eq!(controller_of_token("s1", "handsim/s1/controllers/a/b/c"), None);
        assert_eq!(controller_of_token("s1", "handsim/s1/state"), None);
    }

    #[test]
    fn names_are_single_plain_chunks() {
        for ok in ["default", "pd", "run-3", "a_b.c", "X9"] {
            assert!(is_valid_name(ok), "{ok}");
        }
        for bad in [
            "",
            "a/b",
            "*",
            "a*",
            "**",
            "$x",
            "a?",
            "a#",
            "a b",
            "é",
            &"x".repeat(65),
        ] {
            assert!(!is_valid_name(bad), "{bad}");
        }
    }
}
