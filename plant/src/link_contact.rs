//! Contact of a link (a capsule: the segment from its joint to the next, with a radius) with
//! the object's outline: the same [`ContactKinematics`] as a tip contact, so that the modes,
//! rows and forces of `dynamics.rs` and `friction.rs` apply unchanged.
//!
//! # Formulation
//!
//! [`crate::collision`] gives the deepest (or nearest) point `P_l` of the link's axis, the
//! facing point `P` of the object's boundary, the unit normal `n` from the link into the object
//! and the gap (negative when pressed in: `δ = −gap`). Both rows are relative velocities of the
//! object's and the link's rigid velocity fields at the same world point `P`:
//!
//! ```text
//! ṡ   = n·(v_obj(P) − v_link(P)),   v_t = t·(v_obj(P) − v_link(P)),   t = s·n⊥,
//! v_link(P) = Σ_{m ≤ j} s·(P − p_m)⊥·q̇_m,   v_obj(P) = ṗ + θ̇·(P − p)⊥.
//! ```
//!
//! `ṡ` is the gap's rate (the closest points' own motion does not change a distance to first
//! order), so the normal force `k·δ²` along it derives from the potential `k·δ³/3` and the
//! energy balance holds. The tangential row's bias (its rate at zero accelerations, needed
//! only while the contact sticks) is the central difference of `v_t` along `ν̇` over a
//! displacement of 1e-6 (m or rad), exact to O(1e-12) relative; the projection onto the
//! sticking rows removes what drift it leaves.
//!
//! # Rigid link contacts (`link_object_model = "rigid"`)
//!
//! The normal row becomes a unilateral constraint `s ≥ 0`, `f ≥ 0`, `f·s = 0`, enforced (at
//! acceleration level with the bias `Ġ_n·ν̇`, a central difference like the tangential one,
//! and projected onto `s = 0` with the positions) only while the contact touches:
//!
//! * **apart ⇒ touching** when the gap reaches zero, located in time like a friction switch.
//!   The touch is an impact, perfectly inelastic on every enforced row at once (the
//!   mass-weighted velocity projection: `ṡ = 0` after it, and the other contacts keep their
//!   rows). With Coulomb friction the link lands sticking when the impulses that take satisfy
//!   `|P_t| ≤ μs·P_n`; otherwise it lands slipping the way its material points were sliding,
//!   with the kinetic impulse `P_t = −μk·σ·P_n` (the slip mode's force direction
//!   `G_n − μk·σ·G_t`, `friction.rs`), which cannot reverse the slip. The kinetic energy the
//!   impact takes is the balance's impact loss.
//! * **touching ⇒ apart** when the normal multiplier `f` reaches zero (located), with no
//!   impulse: the force is continuous, and the link leaves with `ṡ = 0`.
//!
//! A touching contact whose point passes to the neighbour that owns it (see below) leaves, and
//! the neighbour's touches there. Rigid link contacts compute their rows at every gap, since
//! they may be enforced at `s = 0` exactly.
//!
//! A point two bodies share presses once: adjacent links meet at a joint and the last link
//! ends at the tip's centre, so where two bodies' nearest points are that same point, only one
//! of them (the later link, or the tip) has the contact ([`owns_nearest_point`]); two contacts
//! at one point would double the force and make the grasp singular.
//!
//! Most links are far from the object most of the time: the dynamics settles those by the
//! clearance bound of `clearance.rs` (the gap at the last report minus how far the link can
//! have moved since), and [`Precision::Dynamics`] the rest with squared distances (no square root; the farthest without a division either, from the
//! link's bounding circle), marks them apart and skips their rows, since an apart contact adds
//! no force; [`Precision::Report`] computes every gap exactly, [`Precision::Rows`] every row too.

use nalgebra::Vector2;

use crate::collision::{self, ObjectOutline, Proximity};
use crate::contact::{ContactKinematics, ObjectState, Row};
use crate::kinematics::{perp, FingerKinematics};
use crate::model::{Finger, Object};

/// Displacement along `ν̇` of the tangential bias's central difference (finger–finger
/// contacts' too).
pub(crate) const BIAS_DISPLACEMENT: f64 = 1e-6;

/// Margin of the division-free apart test, relative to the lengths and coordinates involved:
/// far above their rounding (≈ 1e-16 relative), far below any clearance that matters.
const PREFILTER_MARGIN: f64 = 1e-12;

/// How much of an apart link contact to compute.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Precision {
    /// What the dynamics needs: whether it touches, and its rows when it does. A link that
    /// clears a disc is only marked apart (`deformation_m = −∞`, the rest stale).
    Dynamics,
    /// The geometry exactly (reports), rows only when it touches.
    Report,
    /// The geometry exactly and both rows whatever the gap: a rigid contact's, which may be
    /// enforced at zero gap, and the shifted evaluations of the biases.
    Rows,
}

/// Object outline, link `link` (radius `radius_m`; `far_end_shared`: another contact owns
/// its far end), finger kinematics and object state ⇒ normal, tangent, contact point, gap
/// and, when touching (or for a report), both rows' coefficients, and the distance along the
/// link from its joint. A point the link does not own ([`owns_nearest_point`]) presses
/// nothing: its deformation is at most 0.
#[allow(clippy::too_many_arguments)]
#[inline] // the apart test, run for most links at every evaluation, belongs in the caller's loop
pub fn evaluate_geometry(
    outline: &ObjectOutline,
    link: usize,
    radius_m: f64,
    far_end_shared: bool,
    kin: &FingerKinematics,
    state: &ObjectState,
    precision: Precision,
    out: &mut ContactKinematics,
) {
    let (a, b) = collision::link_segment_in_world(kin, link);
    if precision == Precision::Dynamics && clears_disc(outline, a, b, radius_m) {
        out.deformation_m = f64::NEG_INFINITY;
        return;
    }
    evaluate_exact_geometry(
        outline,
        link,
        radius_m,
        far_end_shared,
        kin,
        state,
        precision,
        (a, b),
        out,
    );
}

/// Object outline, link axis `[a, b]`, capsule radius ⇒ whether the capsule clearly misses a
/// disc outline, from squared distances only (false for other outlines, or when in doubt).
fn clears_disc(outline: &ObjectOutline, a: Vector2<f64>, b: Vector2<f64>, radius_m: f64) -> bool {
    let ObjectOutline::Disc {
        center_in_world,
        radius_m: disc_m,
    } = *outline
    else {
        return false;
    };
    let (ab, ac) = (b - a, center_in_world - a);
    let (reach_m, length_squared) = (radius_m + disc_m, ab.norm_squared());
    // First without a division: every point of the axis is within `|ab|₁/2 ≥ |ab|/2` of its
    // middle, so a centre farther than that plus the reach (and a margin far above the
    // rounding) is also farther than the reach from the axis, as the exact test below
    // finds for any axis of nonzero length.
    let bound_m = reach_m + 0.5 * (ab.x.abs() + ab.y.abs());
    let margin_m = PREFILTER_MARGIN * (bound_m + center_in_world.amax() + a.amax());
    let (bound_m, to_middle) = (bound_m + margin_m, ac - 0.5 * ab);
    if length_squared > 0.0 && to_middle.norm_squared() > bound_m * bound_m {
        return true;
    }
    // Squared distance of the centre from the axis.
    let t = (ac.dot(&ab) / length_squared).clamp(0.0, 1.0);
    (ac - t * ab).norm_squared() > reach_m * reach_m
}

/// [`evaluate_geometry`] past the apart test, for the link's axis `(a, b)`.
#[allow(clippy::too_many_arguments)]
fn evaluate_exact_geometry(
    outline: &ObjectOutline,
    link: usize,
    radius_m: f64,
    far_end_shared: bool,
    kin: &FingerKinematics,
    state: &ObjectState,
    precision: Precision,
    (a, b): (Vector2<f64>, Vector2<f64>),
    out: &mut ContactKinematics,
) {
    let proximity = outline.capsule_proximity(a, b, radius_m);
    // Apart, a soft contact presses nothing whichever link owns its point (a report's links,
    // mostly): only a touching or rigid one needs to know.
    let owned = (precision == Precision::Report && proximity.gap_m > 0.0)
        || owns_nearest_point(outline, kin, link, far_end_shared, &proximity, (b - a).norm());
    if precision == Precision::Dynamics && !owned {
        out.deformation_m = f64::NEG_INFINITY;
        return;
    }
    let n = proximity.normal_in_world;
    let t = kin.sign() * perp(n);
    let point = proximity.point_on_object_in_world;
    out.normal_in_world = n;
    out.tangent_in_world = t;
    out.contact_point_in_world = point;
    out.distance_m = proximity.gap_m;
    out.deformation_m = if owned {
        -proximity.gap_m
    } else {
        (-proximity.gap_m).min(0.0)
    };
    out.along_link_m = proximity.along_m;
    out.link_axis_gap_m = proximity.axis_gap_m;
    out.owns_point = owned;
    if proximity.gap_m < 0.0 || precision == Precision::Rows {
        point_row(kin, link, point, state.position_in_world, n, &mut out.normal);
        point_row(kin, link, point, state.position_in_world, t, &mut out.rolling);
    }
}

/// Whether link `link` (of length `length_m`, nearest point `proximity`) owns that point. Two
/// links meet at a joint, and the last link ends at the tip's centre: where two bodies'
/// nearest points are that shared point, one contact presses there, not two (their rows would
/// be equal, the grasp singular, the force doubled). An interior point is the link's; its
/// start (joint `link`) is the link's only when the previous link's nearest point is that same
/// joint; its far end is the next link's, or the tip contact's for the last link
/// (`far_end_shared`; without a tip contact the last link owns it: the tip's centre entering
/// the object is a link contact). Where the nearest point moves from one link to the next it
/// does so through the shared point, at the same depth, so the force is continuous; against a
/// disc it jumps only where the disc is pressed far enough in to reach another link's axis
/// side (centimetres, with a stiff contact).
fn owns_nearest_point(
    outline: &ObjectOutline,
    kin: &FingerKinematics,
    link: usize,
    far_end_shared: bool,
    proximity: &Proximity,
    length_m: f64,
) -> bool {
    if proximity.along_m >= length_m {
        return !far_end_shared;
    }
    if proximity.along_m > 0.0 || link == 0 {
        return true;
    }
    // The nearest point does not depend on the capsule's radius.
    let (a, b) = collision::link_segment_in_world(kin, link - 1);
    outline.capsule_proximity(a, b, 0.0).along_m >= (b - a).norm()
}

/// Relative velocity along `direction` of the object's and link `link`'s velocity fields at
/// `point` ⇒ its row (`rate = joints·q̇ + object·(ẋ, ẏ, θ̇)`; bias left untouched).
fn point_row(
    kin: &FingerKinematics,
    link: usize,
    point: Vector2<f64>,
    object_reference: Vector2<f64>,
    direction: Vector2<f64>,
    row: &mut Row,
) {
    let s = kin.sign();
    for (m, g) in row.joints.iter_mut().enumerate() {
        *g = if m <= link {
            -direction.dot(&(s * perp(point - kin.joint_in_world[m])))
        } else {
            0.0
        };
    }
    row.object = [direction.x, direction.y, direction.dot(&perp(point - object_reference))];
}

/// Whether a link contact (`rigid` or soft) with this geometry is apart: no force, no slip,
/// its rows possibly stale (a rigid contact's rows are kept whatever the gap).
pub fn is_apart(rigid: bool, geometry: &ContactKinematics) -> bool {
    geometry.deformation_m <= 0.0 && !rigid
}

/// An apart link contact ⇒ its rates: no slip, no biases.
pub fn clear_rates(out: &mut ContactKinematics) {
    out.slip_velocity_m_per_s = 0.0;
    out.normal.bias = 0.0;
    out.rolling.bias = 0.0;
}

/// The finger's `q, q̇`, the object's state at `ν` and `ν ± ε·ν̇` (`shifted`), geometry from
/// [`evaluate_geometry`] ⇒ the tangential row's bias and the slip velocity (0 when apart); for
/// a `rigid` contact, whose rows may be enforced at any gap, both rows' biases whatever the gap.
#[allow(clippy::too_many_arguments)]
pub fn evaluate_rates(
    object: &Object,
    finger: &Finger,
    link: usize,
    radius_m: f64,
    rigid: bool,
    q_rad: &[f64],
    qdot_rad_per_s: &[f64],
    object_velocity: [f64; 3],
    shifted: impl Fn(f64) -> ObjectState,
    out: &mut ContactKinematics,
) {
    if is_apart(rigid, out) {
        clear_rates(out);
        return;
    }
    let rate = |row: &Row| {
        let joints: f64 = row.joints.iter().zip(qdot_rad_per_s).map(|(g, v)| g * v).sum();
        joints + row.object.iter().zip(&object_velocity).map(|(g, v)| g * v).sum::<f64>()
    };
    out.slip_velocity_m_per_s = rate(&out.rolling);
    out.normal.bias = 0.0;
    let speed = qdot_rad_per_s
        .iter()
        .chain(&object_velocity)
        .fold(0.0f64, |m, v| m.max(v.abs()));
    if speed == 0.0 {
        out.rolling.bias = 0.0;
        return;
    }
    let epsilon_s = BIAS_DISPLACEMENT / speed;
    let at = |sign: f64| {
        let q: Vec<f64> = q_rad
            .iter()
            .zip(qdot_rad_per_s)
            .map(|(q, v)| q + sign * epsilon_s * v)
            .collect();
        let kin = FingerKinematics::at(finger, &q, qdot_rad_per_s);
        let mut k = ContactKinematics::new(finger.dof());
        let state = shifted(sign * epsilon_s);
        let outline = ObjectOutline::from_model(object, &state).expect("link contacts exist only with an object");
        // Ownership changes the deformation, never the rows.
        evaluate_geometry(&outline, link, radius_m, false, &kin, &state, Precision::Rows, &mut k);
        (rate(&k.normal), rate(&k.rolling))
    };
    let ((normal_ahead, rolling_ahead), (normal_behind, rolling_behind)) = (at(1.0), at(-1.0));
    out.rolling.bias = (rolling_ahead - rolling_behind) / (2.0 * epsilon_s);
    // A soft contact's normal row is never enforced: its bias would go unused.
    if rigid {
        out.normal.bias = (normal_ahead - normal_behind) / (2.0 * epsilon_s);
    }
}
