//! What the plant reports after every control step: the full state (ground truth), every
//! contact's forces and geometry, energies, residuals and events.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct StepReport {
    /// Control steps taken so far (0 = the initial state).
    pub step: u64,
    pub time_ns: u64,
    /// All joint angles, finger after finger.
    pub q_rad: Vec<f64>,
    pub qdot_rad_per_s: Vec<f64>,
    /// `None` without object.
    pub object: Option<ObjectReport>,
    /// One per finger.
    pub tips: Vec<TipReport>,
    /// One per contact, in model order.
    pub contacts: Vec<ContactReport>,
    pub energy: EnergyReport,
    pub residuals: ResidualReport,
    /// Events of the step that led to this state.
    pub events: Vec<PlantEvent>,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct ObjectReport {
    /// Centre (disc, slab) or pivot.
    pub position_m: [f64; 2],
    pub angle_rad: f64,
    pub velocity_m_per_s: [f64; 2],
    pub angular_velocity_rad_per_s: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct TipReport {
    pub tip_center_in_world_m: [f64; 2],
    /// Absolute angle of the last link.
    pub tip_angle_rad: f64,
    /// Disc object: smallest distance from the disc's surface to this finger's links (negative:
    /// a link passes through the disc — the plant has no link–object contact, only the tip's,
    /// so such a state is not physically realisable). Infinite for other objects.
    pub link_clearance_m: f64,
    /// With finger–finger collisions: the smallest gap between this finger's bodies (links,
    /// tip) and another finger's (negative: pressed into it); infinite without them.
    pub finger_clearance_m: f64,
    /// The force other fingers press on this one with (`k·δ²`, summed), N.
    pub finger_force_n: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct ContactReport {
    pub finger: String,
    /// `None` for the fingertip's contact; a link contact's link index on `finger`.
    pub link: Option<usize>,
    /// A finger–finger contact's second finger (`finger_contact.rs`): `finger`'s nearest body
    /// presses on it. Its forces are those of `finger` on `other_finger` (`f` along the normal
    /// `n` from `finger` to `other_finger`, `λ` along `t = n⊥`); `alpha_rad` is the normal's
    /// angle ([`ContactReport::alpha_rad`]), `distance_m` the bodies' axis distance, `along_link_m` the contact's position
    /// along `finger`'s body.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub other_finger: Option<String>,
    /// A link contact's position along its link from the proximal joint (0 for tips).
    pub along_link_m: f64,
    /// Rolling is enforced (a soft contact with δ ≤ 0 is lost; rigid contacts never are).
    pub in_contact: bool,
    /// `f`, force of the tip on the object along the normal (positive = pushing).
    pub normal_force_n: f64,
    /// `λ`, tangential force of the tip on the object along `t = s·n⊥`.
    pub tangential_force_n: f64,
    /// `δ`.
    pub deformation_m: f64,
    /// Disc: `D` (tip centre to object centre); face: tip centre to the face.
    pub distance_m: f64,
    pub contact_point_in_world_m: [f64; 2],
    pub normal_in_world: [f64; 2],
    /// `|λ|/(μ·f)`; above 1 a real contact would slip; infinite when `f ≤ 0` with `λ ≠ 0`.
    pub friction_cone_ratio: f64,
    /// Relative tangential velocity of the material points at the contact point.
    pub slip_velocity_m_per_s: f64,
    /// Stick, slip or off (`friction.rs`); ideal contacts stick unless lost.
    pub mode: Mode,
    /// Work taken by this contact's sliding friction since the start (≥ 0).
    pub friction_work_j: f64,
}

/// A contact's tangential mode, as reported.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    #[default]
    Stick,
    Slip,
    Off,
}

impl ContactReport {
    /// Paper 000's `α` ([`crate::contact::alpha_rad`]), from the normal where it is read: a step
    /// does not need it.
    pub fn alpha_rad(&self) -> f64 {
        crate::contact::alpha_rad(self.normal_in_world.into())
    }
}

impl Mode {
    pub fn name(self) -> &'static str {
        match self {
            Mode::Stick => "stick",
            Mode::Slip => "slip",
            Mode::Off => "off",
        }
    }

    /// The number recorded in trajectory columns: 0 off, 1 stick, 2 slip.
    pub fn code(self) -> f64 {
        match self {
            Mode::Off => 0.0,
            Mode::Stick => 1.0,
            Mode::Slip => 2.0,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct EnergyReport {
    pub kinetic_j: f64,
    pub gravity_j: f64,
    pub elastic_j: f64,
    /// Kinetic + gravity + elastic.
    pub total_j: f64,
    /// Work dissipated by joint friction since the start (≥ 0).
    pub dissipated_j: f64,
    /// Work done by the joint torques since the start.
    pub input_work_j: f64,
    /// Kinetic energy removed by rolling re-established on regained contacts (and by the
    /// tangential impulse that ends a slip).
    pub impact_loss_j: f64,
    /// Work taken by sliding friction at the contacts since the start (≥ 0).
    pub contact_friction_j: f64,
    /// `total − (total(0) + input − dissipated − impact loss − contact friction)`: zero for an
    /// exact integration.
    pub balance_error_j: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct ResidualReport {
    /// Largest |value| of the holonomic constraints (rigid contact, holonomic rolling).
    pub position_max_m: f64,
    /// Largest |G·ν̇| of the enforced constraint rows.
    pub velocity_max_m_per_s: f64,
    /// Largest |slip velocity| over contacts in contact (exact no-slip, whatever form is imposed).
    pub no_slip_max_m_per_s: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum PlantEvent {
    /// A soft tip's deformation reached zero: rolling released, the object moves freely.
    ContactLost { finger: String, time_ns: u64 },
    /// A lost soft contact pressed in again: rolling re-established (with an impulse).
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
    /// A link of this finger entered the disc (`link_clearance_m < 0`; the tip centre itself
    /// when the deformation exceeds the tip radius): the plant models tip–object contact
    /// only, so from here the state is not physically realisable until `LinkClear`.
    LinkInsideObject {
        finger: String,
        time_ns: u64,
        link_clearance_m: f64,
    },
    /// Every link of this finger is outside the disc again.
    LinkClear { finger: String, time_ns: u64 },
    /// A sticking contact's tangential force reached the static cone (located in time):
    /// it slides from here.
    SlipStarted {
        finger: String,
        /// `None` for the tip's contact, else the link's index.
        link: Option<usize>,
        /// A finger–finger contact's second finger (`link` is then `None`).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        other_finger: Option<String>,
        time_ns: u64,
        /// `|λ|/(μs·|f|)` at the located instant (1 up to the location tolerance; above 1 when
        /// a torque jump pushed it out of the cone at a step start).
        friction_cone_ratio: f64,
        normal_force_n: f64,
    },
    /// A link of this finger touched the object (its contact is soft, with friction).
    LinkContactStarted {
        finger: String,
        /// The link's index (0 = proximal).
        link: usize,
        time_ns: u64,
        /// Where along the link, from its joint.
        along_link_m: f64,
    },
    /// That link no longer touches the object.
    LinkContactEnded { finger: String, link: usize, time_ns: u64 },
    /// A slipping contact's slip velocity reached zero with the sticking force inside the
    /// static cone: it sticks again.
    SlipStopped {
        finger: String,
        link: Option<usize>,
        /// A finger–finger contact's second finger (`link` is then `None`).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        other_finger: Option<String>,
        time_ns: u64,
    },
}
