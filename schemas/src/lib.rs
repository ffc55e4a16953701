//! # handsim-schemas
//!
//! The messages of the handsim bus and the key expressions they travel on. Depends on serde
//! and schemars only, so that any client can implement the protocol: in Rust by using these
//! types, in another language from the JSON Schemas of [`all_schemas`] (`handsim schema`).
//!
//! ## Wire format
//! * Every payload is MessagePack with **named fields** (a struct is a map from field name to
//!   value; Rust encoders use `rmp_serde::to_vec_named`), Zenoh encoding [`ENCODING`]
//!   (`application/msgpack`). Decoders must ignore fields they do not know (forward
//!   compatibility); a field that is missing where the schema requires it is an error.
//! * Tagged enums ([`Event`], [`RejectReason`], [`FinishReason`], [`ObjectKind`]) are maps
//!   with the tag field (`event`, `kind`) beside the variant's own fields, e.g.
//!   `{"event": "deadline_missed", "controller_id": "pd", "k": 12, "waited_ns": 1000000}`.
//! * Times are integer nanoseconds of simulation time (`time_ns`), steps are `k` (state `k` is
//!   the state at `time_ns = k·control_period_ns`); SI units, named in the field names.
//! * Optional values are always present in what the plant publishes, as `nil` when absent.
//!
//! ## Protocol (lockstep)
//! The plant publishes [`Description`] on [`keys::description`] (and answers queries there),
//! waits for a controller's liveliness token on [`keys::controller_token`], then per step:
//! [`State`] `k` on [`keys::state`] → the active controller answers one [`Command`] for `k` on
//! [`keys::command`] → the plant integrates one control period with those torques held and
//! publishes [`GroundTruth`] `k+1` on [`keys::ground_truth`] (a 3-D plant:
//! [`SpatialGroundTruth`] on [`keys::ground_truth_spatial`]) and [`State`] `k+1`. Everything
//! noteworthy (rejected commands, controller changes, contact changes, the end) is an
//! [`Event`] on [`keys::event`]. A controller answers a state only when `State::active_controller`
//! is its own id; a change of that id at step `k` tells the new controller it takes over at `k`.
//! A controller fills [`Command::instance`] with an id of its process and declares its token
//! under that instance; the plant activates an id, binds it to the process whose first valid
//! command comes with a live token of that instance, and rejects every other process claiming
//! the id ([`RejectReason::DuplicateId`], or [`RejectReason::NoToken`] for a process without a
//! token). A token alone never binds: a new token under the active, unbound id has the state
//! re-published to it.
//!
//! Identities: the plant chooses a random [`Description::instance`] per run and stamps it on
//! every [`State`]; a controller answers only states of the instance of the description it
//! fetched, each `k` at most once and in increasing order (other states on the key are
//! ignored and counted). A controller that sees [`Event::CommandRejected`] for its own
//! `controller_id` and `instance` with reason `duplicate_id` (another process drives its id:
//! none of its commands will be applied), `no_token`, `wrong_length` or `non_finite` stops with an
//! error; `wrong_step` and `not_active` (a slow controller racing a fault or a swap) are counted.
//!
//! Topology: in the default peer configuration the plant listens and every controller or
//! tool connects to it; peers do not forward each other's declarations, so a tool sees the
//! plant's messages (state, events, ground truth) but not the controllers' liveliness
//! tokens: it learns who is live from the plant's `controller_joined` / `controller_left`
//! events, and the outcome of a swap request from `controller_activated` / `swap_refused`.

pub mod keys;
mod messages;

pub use messages::*;

/// Version of the message schemas; bumped on any incompatible change (2: fields renamed to
/// carry their units — `tip_center_in_world_m`, `contact_point_in_world_m`, `eta_rad`,
/// `velocity_max_m_or_rad_per_s`; 3: contact modes, friction work, link contacts; 4: a tip's
/// `finger_clearance_m` and `finger_force_n`; 5: the plant's `instance` in the description and every
/// state, the rejected command's `instance` in `command_rejected`; 6: the controller's instance in its
/// liveliness token key and in `controller_joined` / `controller_left`, rejection `no_token`).
pub const SCHEMA_VERSION: u32 = 6;

/// Zenoh encoding of every payload.
pub const ENCODING: &str = "application/msgpack";

/// Name and JSON Schema (2020-12) of every bus message, in protocol order.
pub fn all_schemas() -> Vec<(&'static str, schemars::Schema)> {
    vec![
        ("description", schemars::schema_for!(Description)),
        ("state", schemars::schema_for!(State)),
        ("command", schemars::schema_for!(Command)),
        ("event", schemars::schema_for!(Event)),
        ("ground_truth", schemars::schema_for!(GroundTruth)),
        ("ground_truth_spatial", schemars::schema_for!(SpatialGroundTruth)),
        ("activate_request", schemars::schema_for!(ActivateRequest)),
    ]
}
