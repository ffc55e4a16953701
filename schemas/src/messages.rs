//! The bus messages. Field names carry their units; vectors of joint values are "all joints,
//! finger after finger in model order" (the order of [`Description::fingers`]).

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// What the plant is: published on `handsim/<s>/description` before the run (periodically
/// until a controller is active, and on query), so that a controller can check it fits.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Description {
    /// [`SCHEMA_VERSION`](crate::SCHEMA_VERSION) of the plant; a client refuses another one.
    pub schema_version: u32,
    /// The Zenoh session name (second key chunk).
    pub session: String,
    /// The scenario's name.
    pub scenario: String,
    /// Simulation time between two states; torques are held over it (zero-order hold).
    pub control_period_ns: u64,
    /// In model order.
    pub fingers: Vec<FingerDescription>,
    /// Sum of the fingers' `dof`: the length of `q_rad`, `qdot_rad_per_s` and `torques_nm`.
    pub joint_count: u32,
    /// The grasped object (its coordinates are never commanded).
    pub object: ObjectKind,
    /// Its outline, for viewers.
    pub object_geometry: ObjectGeometry,
    /// Which object measurements [`State`] carries.
    pub sensors: Sensors,
    /// Planar (paper 000/001: x–y plane, angles about z) or 3-D (paper 002). Decoders of
    /// planar-only plants without this field read `planar`.
    #[serde(default)]
    pub space: Space,
    /// An id the plant chooses at random for each run, carried by every [`State`] it
    /// publishes: a controller acts only on states of the instance of the description it
    /// fetched, so that states another peer publishes on the key are ignored.
    pub instance: String,
}

/// The space a plant lives in: it says which object fields [`State`] fills and which
/// ground-truth message the plant publishes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema, Default)]
#[serde(rename_all = "snake_case")]
pub enum Space {
    /// `State::object_position_m` / `object_angle_rad`; [`GroundTruth`] on `ground_truth`.
    #[default]
    Planar,
    /// `State::object_3d`; [`SpatialGroundTruth`] on `ground_truth_spatial`.
    Spatial,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct FingerDescription {
    pub name: String,
    /// Joint names, proximal to distal.
    pub joints: Vec<String>,
    /// Number of joints.
    pub dof: u32,
    /// Radius of the hemispherical tip (for viewers).
    pub tip_radius_m: f64,
}

/// The object's outline in its own frame (for viewers): a disc and/or flat faces. The frame's
/// origin is [`ObjectTruth::position_m`] (the centre of mass, or the pivot), rotated by
/// [`ObjectTruth::angle_rad`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema, Default)]
#[schemars(transform = every_property_required)]
pub struct ObjectGeometry {
    /// Disc radius.
    pub radius_m: Option<f64>,
    pub faces: Vec<FaceGeometry>,
}

/// A flat face: the points `x` of the object frame with `normal_in_object · x = offset_m`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema, Default)]
pub struct FaceGeometry {
    pub normal_in_object: [f64; 2],
    pub offset_m: f64,
}

/// The kind of grasped object.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum ObjectKind {
    /// Fingers alone.
    None,
    /// Free disc (paper 000).
    Disc,
    /// Body on a fixed pivot with one flat face (paper 001 §2).
    Pivoted,
    /// Free body with two parallel faces (paper 001 §5).
    Slab,
    /// Free sphere in 3-D (paper 002); `ObjectGeometry::radius_m` is its radius.
    Sphere,
}

/// The object sensors of the scenario.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema, Default)]
pub struct Sensors {
    /// `State::object_position_m` is given (object centre, or the pivot).
    pub object_position: bool,
    /// `State::object_angle_rad` and `object_angular_velocity_rad_per_s` are given
    /// (3-D: the orientation and angular velocity of `State::object_3d`).
    pub object_angle: bool,
}

/// The measured state at step `k`: exactly what a controller may see. Published on
/// `handsim/<s>/state`; answered by one [`Command`] with the same `k`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema, Default)]
#[schemars(transform = every_property_required)]
pub struct State {
    /// Step index (0 = initial state).
    pub k: u64,
    /// Simulation time, `k·control_period_ns`.
    pub time_ns: u64,
    /// The controller expected to answer this state. A controller that sees its id here for
    /// the first time (or again after another one) takes over at this `k` and resets.
    pub active_controller: String,
    /// All joint angles.
    pub q_rad: Vec<f64>,
    /// All joint velocities.
    pub qdot_rad_per_s: Vec<f64>,
    /// Object centre (disc, slab) or pivot; `nil` without a position sensor.
    pub object_position_m: Option<[f64; 2]>,
    /// Object angle (counter-clockwise); `nil` without an angle sensor.
    pub object_angle_rad: Option<f64>,
    /// Object angular velocity; `nil` without an angle sensor.
    pub object_angular_velocity_rad_per_s: Option<f64>,
    /// 3-D plants ([`Space::Spatial`]): the object's measured motion; `nil` for planar plants
    /// (and missing in what older planar plants publish).
    #[serde(default)]
    pub object_3d: Option<ObjectState3d>,
    /// [`Description::instance`] of the plant that published this state.
    pub instance: String,
}

/// The motion of a 3-D object in the world frame; a part is `nil` without its sensor.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema, Default)]
#[schemars(transform = every_property_required)]
pub struct ObjectState3d {
    /// Centre of the object (position sensor).
    pub position_in_world_m: Option<[f64; 3]>,
    pub velocity_in_world_m_per_s: Option<[f64; 3]>,
    /// Unit quaternion `[w, x, y, z]`, object frame to world (angle sensor).
    pub orientation_wxyz: Option<[f64; 4]>,
    pub angular_velocity_in_world_rad_per_s: Option<[f64; 3]>,
}

/// Torques answering [`State`] `k`, published by a controller on `handsim/<s>/command`.
/// The decoder accepts any number (NaN included): the plant checks `k`, the sender, the length
/// and finiteness, and rejects a bad command with an [`Event::CommandRejected`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema, Default)]
pub struct Command {
    /// The `k` of the state this answers.
    pub k: u64,
    /// The sender (the id of its liveliness token).
    pub controller_id: String,
    /// One torque per joint, held over the next control period.
    pub torques_nm: Vec<f64>,
    /// An id the sending process chooses once (e.g. its Zenoh session id). Optional; with it
    /// the plant tells apart two processes claiming the same `controller_id` (the second is
    /// rejected with `duplicate_id`); liveliness cannot, as equal tokens merge into one.
    #[serde(default)]
    pub instance: Option<String>,
    /// Optional named diagnostic values of the law at this step (`[name, value]` pairs, e.g.
    /// `["f_d_left_n", 1.2]`), recorded by the plant as `controller.<name>` columns. Omitted
    /// when empty.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub signals: Vec<(String, f64)>,
}

/// A request (on `handsim/<s>/control/active`) to make another live controller active; the
/// plant switches at the next step boundary and publishes [`Event::ControllerActivated`].
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub struct ActivateRequest {
    pub controller_id: String,
}

/// Something noteworthy, published on `handsim/<s>/event` (plant events also appear in
/// [`GroundTruth::events`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "event", rename_all = "snake_case")]
#[schemars(transform = every_property_required)]
pub enum Event {
    /// A soft tip's deformation reached zero: rolling released, the object moves freely.
    ContactLost { finger: String, time_ns: u64 },
    /// A lost soft contact pressed in again (rolling re-established with an impulse).
    ContactRegained {
        finger: String,
        time_ns: u64,
        impact_loss_j: f64,
    },
    /// A rigid contact's normal multiplier became negative: a real contact would separate.
    ContactPulling {
        finger: String,
        time_ns: u64,
        normal_force_n: f64,
    },
    /// A pulling rigid contact pushes again.
    ContactPushing {
        finger: String,
        time_ns: u64,
        normal_force_n: f64,
    },
    /// A link of this finger entered the disc (`link_clearance_m < 0`): the plant models
    /// tip–object contact only, so the state is not physically realisable until `link_clear`.
    LinkInsideObject {
        finger: String,
        time_ns: u64,
        link_clearance_m: f64,
    },
    /// Every link of this finger is outside the disc again.
    LinkClear { finger: String, time_ns: u64 },
    /// A sticking contact's tangential force reached the static friction cone (located in
    /// time): it slides from here.
    SlipStarted {
        finger: String,
        /// `nil` for the tip's contact, else the link's index.
        link: Option<u32>,
        time_ns: u64,
        /// `|λ|/(μs·|f|)` at that instant (1 up to the location tolerance; above 1 when a
        /// torque jump at a step start pushed it out of the cone).
        friction_cone_ratio: f64,
        normal_force_n: f64,
    },
    /// A slipping contact's slip velocity reached zero with the sticking force inside the cone.
    SlipStopped {
        finger: String,
        link: Option<u32>,
        time_ns: u64,
    },
    /// A link of this finger touched the object.
    LinkContactStarted {
        finger: String,
        /// The link's index (0 = proximal).
        link: u32,
        time_ns: u64,
        /// Where along the link, from its joint.
        along_link_m: f64,
    },
    /// That link no longer touches the object.
    LinkContactEnded { finger: String, link: u32, time_ns: u64 },
    /// A controller process's liveliness token appeared (at plant step `k`): one event per
    /// process (`instance`), so two processes claiming one id are two joins.
    ControllerJoined {
        controller_id: String,
        instance: String,
        k: u64,
    },
    /// A controller process's liveliness token disappeared (it exited, was killed, or its link
    /// lease expired).
    ControllerLeft {
        controller_id: String,
        instance: String,
        k: u64,
    },
    /// From state `k` on, `controller_id` answers.
    ControllerActivated { controller_id: String, k: u64 },
    /// A swap request (or scheduled swap) to `controller_id` was not carried out at step `k`.
    SwapRefused {
        controller_id: String,
        k: u64,
        detail: String,
    },
    /// The active controller did not answer state `k` within the wall-clock deadline.
    DeadlineMissed {
        controller_id: String,
        k: u64,
        waited_ns: u64,
    },
    /// A command was dropped; `k` is the step the plant was waiting on. `controller_id` and
    /// `instance` are the command's (`nil` when the payload could not be decoded, or the
    /// command had no instance): a controller recognises the rejection of its own commands by
    /// both.
    CommandRejected {
        controller_id: Option<String>,
        instance: Option<String>,
        k: u64,
        reason: RejectReason,
    },
    /// Lockstep paused at state `k` (no active controller: policy `pause`).
    RunPaused { k: u64, detail: String },
    /// Lockstep resumed at state `k` with `controller_id`.
    RunResumed { k: u64, controller_id: String },
    /// The run ended at state `k`; the last message of a run.
    RunFinished { k: u64, reason: FinishReason },
}

impl Event {
    /// An event of the bus and the lockstep (joins, swaps, pauses, rejections, the end), not
    /// of the plant's physics (contacts, links).
    pub fn is_bus_event(&self) -> bool {
        !matches!(
            self,
            Event::ContactLost { .. }
                | Event::ContactRegained { .. }
                | Event::ContactPulling { .. }
                | Event::ContactPushing { .. }
                | Event::LinkInsideObject { .. }
                | Event::LinkClear { .. }
                | Event::SlipStarted { .. }
                | Event::SlipStopped { .. }
                | Event::LinkContactStarted { .. }
                | Event::LinkContactEnded { .. }
        )
    }
}

/// Why a [`Command`] was rejected.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum RejectReason {
    /// Not a MessagePack [`Command`].
    Undecodable { detail: String },
    /// Answers another step than the one awaited (late, early or repeated).
    WrongStep { expected: u64, got: u64 },
    /// Not one torque per joint.
    WrongLength { expected: u32, got: u32 },
    /// `torques_nm[index]` is NaN or infinite.
    NonFinite { index: u32 },
    /// Sent by a controller that is not the active one.
    NotActive { active: String },
    /// Another process (another `Command::instance`) claims the active controller's id.
    DuplicateId,
    /// The command's process declares no liveliness token under the command's id
    /// ([`keys::controller_token`](crate::keys::controller_token) of its `instance`): activation
    /// takes the token and the first command from one process.
    NoToken,
}

impl RejectReason {
    /// Its tag on the wire (`duplicate_id`, …): how summaries count and messages name it.
    pub fn kind(&self) -> &'static str {
        match self {
            RejectReason::Undecodable { .. } => "undecodable",
            RejectReason::WrongStep { .. } => "wrong_step",
            RejectReason::WrongLength { .. } => "wrong_length",
            RejectReason::NonFinite { .. } => "non_finite",
            RejectReason::NotActive { .. } => "not_active",
            RejectReason::DuplicateId => "duplicate_id",
            RejectReason::NoToken => "no_token",
        }
    }
}

/// Why a run ended.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum FinishReason {
    /// The scenario's duration was reached.
    Completed,
    /// Stopped by a fault policy (`abort`) or by the user.
    Aborted { detail: String },
    /// The plant could not integrate (diverged, singular constraints, …).
    PlantError { detail: String },
}

/// The full state after step `k`, for recording: published on `handsim/<s>/ground_truth`
/// just before [`State`] `k`. Never shown to controllers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema, Default)]
#[schemars(transform = every_property_required)]
pub struct GroundTruth {
    pub k: u64,
    pub time_ns: u64,
    /// All joint angles.
    pub q_rad: Vec<f64>,
    pub qdot_rad_per_s: Vec<f64>,
    /// Torques held over the period that ended at this state (zeros at `k = 0`).
    pub torques_nm: Vec<f64>,
    /// Who commanded `torques_nm` (`nil` at `k = 0`).
    pub controller_id: Option<String>,
    /// `nil` without object.
    pub object: Option<ObjectTruth>,
    /// One per finger.
    pub tips: Vec<TipTruth>,
    /// One per contact, in model order.
    pub contacts: Vec<ContactTruth>,
    pub energy: EnergyTruth,
    pub residuals: ResidualTruth,
    /// Plant events (`contact_*`, `link_*`) of the step that led to this state.
    pub events: Vec<Event>,
    /// The law's signals sent with the command applied over that step (empty for step 0).
    pub signals: Vec<(String, f64)>,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema, Default)]
pub struct ObjectTruth {
    /// Centre (disc, slab) or pivot.
    pub position_m: [f64; 2],
    pub angle_rad: f64,
    pub velocity_m_per_s: [f64; 2],
    pub angular_velocity_rad_per_s: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema, Default)]
pub struct TipTruth {
    /// `p_j`: the finger's joints, base first (the links run from each to the next, the last
    /// one to the tip centre).
    pub joints_in_world_m: Vec<[f64; 2]>,
    pub tip_center_in_world_m: [f64; 2],
    /// Absolute angle of the last link.
    pub tip_angle_rad: f64,
    /// Disc object: smallest distance from the disc's surface to this finger's links
    /// (negative: a link passes through the disc). Infinite for other objects.
    pub link_clearance_m: f64,
    /// With finger–finger collisions: the smallest gap between this finger's bodies (links,
    /// tip) and another finger's (negative: pressed into it); infinite without them.
    pub finger_clearance_m: f64,
    /// The force other fingers press on this one with, N.
    pub finger_force_n: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema, Default)]
#[schemars(transform = every_property_required)]
pub struct ContactTruth {
    pub finger: String,
    /// `nil` for the fingertip's contact; for a link contact, the link's index (0 = the
    /// proximal link) on `finger`.
    pub link: Option<u32>,
    /// A link contact's position along its link from the link's proximal joint (0 for tips).
    pub along_link_m: f64,
    /// Rolling is enforced (a soft contact with `δ ≤ 0` is lost).
    pub in_contact: bool,
    /// `f`, force of the tip on the object along the normal (positive = pushing).
    pub normal_force_n: f64,
    /// `λ`, tangential force of the tip on the object.
    pub tangential_force_n: f64,
    /// `δ`.
    pub deformation_m: f64,
    /// Paper 000's `α`.
    pub alpha_rad: f64,
    /// `D`: tip centre to object centre (disc) or to the face.
    pub distance_m: f64,
    pub contact_point_in_world_m: [f64; 2],
    pub normal_in_world: [f64; 2],
    /// `|λ|/(μ·f)`; above 1 a real contact would slip; infinite when `f ≤ 0` with `λ ≠ 0`.
    pub friction_cone_ratio: f64,
    /// Relative tangential velocity of the material points at the contact point.
    pub slip_velocity_m_per_s: f64,
    /// Stick, slip, or off (a soft tip that no longer presses).
    pub mode: ContactMode,
    /// Work taken by this contact's sliding friction since the start.
    pub friction_work_j: f64,
}

/// A contact's tangential mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema, Default)]
#[serde(rename_all = "snake_case")]
pub enum ContactMode {
    /// No slip: the tangential force is inside the static cone.
    #[default]
    Stick,
    /// Sliding, with the kinetic force opposing the slip.
    Slip,
    /// Not touching.
    Off,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema, Default)]
pub struct EnergyTruth {
    pub kinetic_j: f64,
    pub gravity_j: f64,
    pub elastic_j: f64,
    /// Kinetic + gravity + elastic.
    pub total_j: f64,
    /// Work dissipated by joint friction since the start.
    pub dissipated_j: f64,
    /// Work done by the joint torques since the start.
    pub input_work_j: f64,
    /// Kinetic energy removed when rolling is re-established.
    pub impact_loss_j: f64,
    /// Work taken by sliding friction at the contacts since the start.
    pub contact_friction_j: f64,
    /// `total − (total(0) + input − dissipated − impact loss − contact friction)`.
    pub balance_error_j: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema, Default)]
pub struct ResidualTruth {
    /// Largest |holonomic constraint value|.
    pub position_max_m: f64,
    /// Largest |constraint velocity|.
    pub velocity_max_m_per_s: f64,
    /// Largest |slip velocity| over contacts in contact.
    pub no_slip_max_m_per_s: f64,
}

/// The full state of a 3-D plant after step `k`, for recording: published on
/// `handsim/<s>/ground_truth_spatial` just before [`State`] `k`. Never shown to controllers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema, Default)]
#[schemars(transform = every_property_required)]
pub struct SpatialGroundTruth {
    pub k: u64,
    pub time_ns: u64,
    pub q_rad: Vec<f64>,
    pub qdot_rad_per_s: Vec<f64>,
    /// Torques held over the period that ended at this state (zeros at `k = 0`).
    pub torques_nm: Vec<f64>,
    /// Who commanded `torques_nm` (`nil` at `k = 0`).
    pub controller_id: Option<String>,
    pub object: ObjectTruth3d,
    /// One per finger.
    pub tips: Vec<SpatialTipTruth>,
    /// One per contact, in model order.
    pub contacts: Vec<SpatialContactTruth>,
    /// Elastic energy, dissipation and impact losses are zero (rigid, lossless contacts).
    pub energy: EnergyTruth,
    pub residuals: SpatialResidualTruth,
    /// Plant events (`contact_pulling`, `contact_pushing`) of the step that led to this state.
    pub events: Vec<Event>,
    /// The law's signals sent with the command applied over that step (empty for step 0).
    pub signals: Vec<(String, f64)>,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema, Default)]
pub struct ObjectTruth3d {
    pub position_in_world_m: [f64; 3],
    /// Unit quaternion `[w, x, y, z]`, object frame to world.
    pub orientation_wxyz: [f64; 4],
    pub velocity_in_world_m_per_s: [f64; 3],
    pub angular_velocity_in_world_rad_per_s: [f64; 3],
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema, Default)]
pub struct SpatialTipTruth {
    /// `p_j`: the finger's joint origins, base first (the links run from each to the next,
    /// the last one to the tip centre).
    pub joints_in_world_m: Vec<[f64; 3]>,
    pub tip_center_in_world_m: [f64; 3],
}

/// A soft-finger contact: forces of the tip on the object in the tip's contact frame `Σ_CF`
/// (`x_f`, `y_f = n × x_f` tangent, `n` the normal).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema, Default)]
pub struct SpatialContactTruth {
    pub finger: String,
    /// Positive = pushing.
    pub normal_force_n: f64,
    /// Along the contact frame's `x` and `y`.
    pub tangential_force_n: [f64; 2],
    pub contact_frame_x_in_world: [f64; 3],
    /// Moment about the normal (the no-spin constraint's multiplier).
    pub spin_moment_nm: f64,
    /// Soft-finger cone ratio `max(|f_t|/(μ·f_N), |m_N|/(γ·f_N))`: above 1 a real contact
    /// would slip or twist; infinite when `f_N ≤ 0` with a non-zero force.
    pub friction_cone_ratio: f64,
    pub contact_point_in_world_m: [f64; 3],
    /// `n`, from the tip into the object.
    pub normal_in_world: [f64; 3],
    /// Montana's contact coordinates `(u_f, v_f, u_o, v_o, ψ)`.
    pub eta_rad: [f64; 5],
    /// The normal constraint's value (≈ 0: the contact is holonomic).
    pub penetration_m: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema, Default)]
pub struct SpatialResidualTruth {
    /// Largest |holonomic constraint value|.
    pub position_max_m: f64,
    /// Largest |row of the constraint velocity| (m/s and rad/s rows, so the unit is either).
    pub velocity_max_m_or_rad_per_s: f64,
    pub no_slip_max_m_per_s: f64,
    /// Largest |relative angular velocity about a contact normal|.
    pub no_spin_max_rad_per_s: f64,
}

/// Marks every property required, `Option`s included (they stay nullable): what the plant
/// publishes always carries every field, `nil` for an absent value. (schemars' own
/// `#[schemars(required)]` would also drop the `null` alternative.) Recurses into `oneOf`.
fn every_property_required(schema: &mut schemars::Schema) {
    if let Some(variants) = schema.get_mut("oneOf").and_then(|v| v.as_array_mut()) {
        for variant in variants {
            if let Ok(variant) = <&mut schemars::Schema>::try_from(variant) {
                every_property_required(variant);
            }
        }
    }
    let names = match schema.get("properties").and_then(|p| p.as_object()) {
        Some(properties) => properties.keys().cloned().collect::<Vec<String>>(),
        None => return,
    };
    schema.insert("required".into(), names.into());
}

#[cfg(test)]
mod tests;
