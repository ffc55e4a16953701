//! Contact of two fingers: planar fingers share one plane, so they cannot pass through each
//! other, and where they press they rub with Coulomb friction.
//!
//! # Formulation
//!
//! A finger's bodies are its links' capsules and its tip's sphere ([`collision::finger_finger`]).
//! Between two fingers `a < b` the plant takes the pair of bodies with the smallest gap (body
//! `i` of `a`, body `j` of `b`): closest axis points `P_a`, `P_b`, unit normal `n` from `a` to
//! `b`, gap `|P_b − P_a| − r_a − r_b`, penetration `δ = −gap`. The pair is one contact of
//! `Model::all_contacts()` (after the link contacts), with the same [`ContactKinematics`] as a
//! tip's or a link's, so that the modes, rows, forces and friction of `dynamics.rs` and
//! `friction.rs` apply unchanged; only its rows' second block is the other finger's joints
//! instead of the object ([`crate::contact::Row::other_joints`]). Both rows are relative
//! velocities of `b`'s and `a`'s material points at one world point `P`:
//!
//! ```text
//! ṡ = n·(v_b(P) − v_a(P)),   v_t = t·(v_b(P) − v_a(P)),   t = n⊥,
//! v(P) = Σ_{m ≤ k} s·(P − p_m)⊥·q̇_m   (P carried by link k: body k, or the last link for the tip),
//! P = ½·((P_a + r_a·n) + (P_b − r_b·n)),
//! ```
//!
//! `P` the middle of the two surfaces' points: it lies on the normal line through `P_a` and
//! `P_b`, where `n·v(P)` is the same at every point (`(P' − P)⊥·n = 0`), so `ṡ` is the gap's
//! rate (the closest points' own motion does not change a distance to first order) and the
//! normal force `f = k·δ²` along it derives from the potential `k·δ³/3`, which the elastic
//! energy counts; and it treats the two fingers alike (swapping them gives the same point),
//! so the tangential forces `±λ·t` act at one point and make no couple. The gap of the nearest
//! pair is a minimum of continuous functions, so the potential is continuous where the
//! nearest pair changes (its force turns there).
//!
//! Friction: `λ` is the tangential force of `a` on `b` along `t` (`−λ·t` on `a`), power
//! `λ·v_t`, with the `[model.collisions]` keys of the link contacts (`friction`,
//! `friction_coefficient`, `kinetic_friction_coefficient`) and their modes: **stick** enforces
//! `v_t = 0` by a constraint row over both fingers' joints while `|λ| ≤ μs·f`; **slip** applies
//! `λ = −μk·f·σ` to both fingers (equal and opposite); **off** while `δ ≤ 0`. The switches and
//! their location in time are `friction.rs`'s, touching and leaving included. `friction =
//! "ideal"` makes the contact stick whenever the fingers touch (rolling-like: a touch is a
//! perfectly inelastic tangential impact, as an ideal tip's regained contact). The tangential
//! row's bias (its rate at zero accelerations) is the central difference of `v_t` along `ν̇`
//! with the pair of bodies held, as a link contact's (`link_contact.rs`).
//!
//! When the nearest pair changes while the contact sticks (or slips), the contact goes on in
//! its mode with the new pair's rows: the new pair is the same contact, as a link contact's
//! point passing along its link is; its sticking holds if the force it needs is inside the
//! cone (else the located switch makes it slip). Only the deepest pair presses: a second
//! contact between the same two fingers at the same time is left out.

use nalgebra::Vector2;

use crate::clearance::ClearanceBound;
use crate::collision::{self, BodyPair, FingerBodies};
use crate::contact::{ContactKinematics, Row};
use crate::kinematics::{perp, FingerKinematics};
use crate::link_contact;
use crate::model::Model;

/// The nearest bodies of two fingers and the force between them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FingerTouch {
    pub finger_a: usize,
    pub finger_b: usize,
    pub pair: BodyPair,
    /// `k·δ²` while they overlap, else 0.
    pub normal_force_n: f64,
}

impl FingerTouch {
    /// `δ = −gap` (positive while the bodies overlap).
    pub fn deformation_m(&self) -> f64 {
        -self.pair.gap_m
    }
}

/// Finger kinematics (positions) ⇒ every finger's bodies into `bodies` and one touch per pair of
/// fingers `a < b`, in order, into `out` (no allocation once sized). The broad phase of
/// [`collision::finger_finger`] starts from the pair each touch in `out` had (the previous
/// evaluation's nearest), which changes nothing in the result, only how fast it is found.
pub fn update_touches(
    model: &Model,
    fingers: &[FingerKinematics],
    bodies: &mut Vec<FingerBodies>,
    out: &mut Vec<FingerTouch>,
) {
    update(model, fingers, None, bodies, out);
}

/// As [`update_touches`], for the dynamics, which needs the forces only: a pair of fingers
/// proved apart (by `bound`, else by boxes: [`collision::fingers_may_touch`]) is only
/// marked apart (gap +∞, no force), its nearest pair left to [`update_touches`] for a report;
/// the bodies are built only when some pair may touch.
pub fn update_touch_forces(
    model: &Model,
    fingers: &[FingerKinematics],
    bound: &ClearanceBound,
    bodies: &mut Vec<FingerBodies>,
    out: &mut Vec<FingerTouch>,
) {
    update(model, fingers, Some(bound), bodies, out);
}

/// [`update_touches`] (exact: no `bound`) or [`update_touch_forces`].
fn update(
    model: &Model,
    fingers: &[FingerKinematics],
    bound: Option<&ClearanceBound>,
    bodies: &mut Vec<FingerBodies>,
    out: &mut Vec<FingerTouch>,
) {
    let Some(ff) = model.finger_finger() else {
        out.clear();
        return;
    };
    let mut bodies_built = false;
    let mut k = 0;
    for a in 0..fingers.len() {
        for b in a + 1..fingers.len() {
            let previous = out.get_mut(k).filter(|t| (t.finger_a, t.finger_b) == (a, b));
            let seed = previous
                .as_ref()
                .map_or((usize::MAX, usize::MAX), |t| (t.pair.body_a, t.pair.body_b));
            if let Some(apart) = previous.filter(|_| {
                bound.is_some_and(|bound| {
                    bound.pair_apart(k, a, b)
                        || !collision::fingers_may_touch(
                            &fingers[a],
                            &ff.body_radii_m[a],
                            &fingers[b],
                            &ff.body_radii_m[b],
                        )
                })
            }) {
                // Its bodies stay the next search's seed; the rest is stale.
                apart.pair.gap_m = f64::INFINITY;
                apart.normal_force_n = 0.0;
                k += 1;
                continue;
            }
            if !bodies_built {
                bodies.resize_with(fingers.len(), FingerBodies::default);
                for ((b, kin), radii) in bodies.iter_mut().zip(fingers).zip(&ff.body_radii_m) {
                    b.update(kin, radii);
                }
                bodies_built = true;
            }
            let pair = collision::finger_finger(&bodies[a], &bodies[b], seed);
            let deformation_m = -pair.gap_m;
            let touch = FingerTouch {
                finger_a: a,
                finger_b: b,
                pair,
                normal_force_n: if deformation_m > 0.0 {
                    ff.stiffness_n_per_m2 * deformation_m * deformation_m
                } else {
                    0.0
                },
            };
            match out.get_mut(k) {
                Some(slot) => *slot = touch,
                None => out.push(touch),
            }
            k += 1;
        }
    }
    out.truncate(k);
}

/// Finger kinematics (positions), a touch from [`update_touches`] or [`update_touch_forces`] ⇒
/// its contact's geometry in `out`: normal `n` (from `a` to `b`), tangent `t = n⊥`, contact
/// point `P`, the bodies' axis distance, `δ`, and while they overlap both rows over the two
/// fingers' joints (biases left untouched). A pair only boxed apart is marked apart
/// (`δ = −∞`, the rest stale).
pub fn evaluate_geometry(
    model: &Model,
    fingers: &[FingerKinematics],
    touch: &FingerTouch,
    out: &mut ContactKinematics,
) {
    out.deformation_m = touch.deformation_m();
    if touch.pair.gap_m == f64::INFINITY {
        return;
    }
    let Some(ff) = model.finger_finger() else {
        return;
    };
    let (a, b) = (touch.finger_a, touch.finger_b);
    let radii = (
        ff.body_radii_m[a][touch.pair.body_a],
        ff.body_radii_m[b][touch.pair.body_b],
    );
    let frame = Frame::of(&touch.pair.segments, radii);
    out.normal_in_world = frame.normal;
    out.tangent_in_world = frame.tangent;
    out.contact_point_in_world = frame.point;
    out.distance_m = touch.pair.segments.distance_m;
    out.along_link_m = touch.pair.segments.along_first_m;
    if touch.pair.gap_m < 0.0 {
        let bodies = (touch.pair.body_a, touch.pair.body_b);
        frame.rows(&fingers[a], &fingers[b], bodies, &mut out.normal, &mut out.rolling);
    }
}

/// Normal, tangent and contact point of a pair of bodies.
struct Frame {
    normal: Vector2<f64>,
    tangent: Vector2<f64>,
    point: Vector2<f64>,
}

impl Frame {
    /// The closest axis points of two bodies and their radii `(r_a, r_b)` ⇒ `n` (from `a` to
    /// `b`), `t = n⊥` and `P`, the middle of the two surfaces' points `P_a + r_a·n`, `P_b − r_b·n`.
    fn of(segments: &collision::SegmentPair, (radius_a_m, radius_b_m): (f64, f64)) -> Self {
        let n = segments.normal_in_world;
        let surface_a = segments.point_on_first_in_world + radius_a_m * n;
        let surface_b = segments.point_on_second_in_world - radius_b_m * n;
        Self {
            normal: n,
            tangent: perp(n),
            point: 0.5 * (surface_a + surface_b),
        }
    }

    /// Both fingers' kinematics and bodies ⇒ the rows `n·(v_b(P) − v_a(P))` and
    /// `t·(v_b(P) − v_a(P))` (joints of `a`, then `other_joints` of `b`; no object).
    fn rows(
        &self,
        kin_a: &FingerKinematics,
        kin_b: &FingerKinematics,
        (body_a, body_b): (usize, usize),
        normal: &mut Row,
        rolling: &mut Row,
    ) {
        for (row, direction) in [(normal, self.normal), (rolling, self.tangent)] {
            point_velocity_row(kin_a, body_a, self.point, -direction, &mut row.joints);
            point_velocity_row(kin_b, body_b, self.point, direction, &mut row.other_joints);
            row.object = [0.0; 3];
        }
    }
}

/// Kinematics of a finger, one of its bodies (the tip is carried by the last link), a world
/// point and a direction ⇒ `direction·v(P)` of that body's material point at `P` per joint rate.
fn point_velocity_row(
    kin: &FingerKinematics,
    body: usize,
    point: Vector2<f64>,
    direction: Vector2<f64>,
    out: &mut [f64],
) {
    let carrier = body.min(kin.dof() - 1);
    let s = kin.sign();
    for (m, g) in out.iter_mut().enumerate() {
        *g = if m <= carrier {
            direction.dot(&(s * perp(point - kin.joint_in_world[m])))
        } else {
            0.0
        };
    }
}

/// A finger–finger contact's geometry from [`evaluate_geometry`], its touch and both fingers'
/// `q, q̇` ⇒ its slip velocity and the tangential row's bias (the central difference of `v_t`
/// along `ν̇`, as a link contact's: `link_contact.rs`), or no rates while apart.
pub fn evaluate_rates(
    model: &Model,
    touch: &FingerTouch,
    (q_a_rad, q_b_rad): (&[f64], &[f64]),
    (qdot_a_rad_per_s, qdot_b_rad_per_s): (&[f64], &[f64]),
    out: &mut ContactKinematics,
) {
    if link_contact::is_apart(false, out) {
        link_contact::clear_rates(out);
        return;
    }
    let rate = |row: &Row| {
        let a: f64 = row.joints.iter().zip(qdot_a_rad_per_s).map(|(g, v)| g * v).sum();
        a + row
            .other_joints
            .iter()
            .zip(qdot_b_rad_per_s)
            .map(|(g, v)| g * v)
            .sum::<f64>()
    };
    out.slip_velocity_m_per_s = rate(&out.rolling);
    out.normal.bias = 0.0;
    let speed = qdot_a_rad_per_s
        .iter()
        .chain(qdot_b_rad_per_s)
        .fold(0.0f64, |m, v| m.max(v.abs()));
    if speed == 0.0 {
        out.rolling.bias = 0.0;
        return;
    }
    let Some(ff) = model.finger_finger() else {
        return;
    };
    let epsilon_s = link_contact::BIAS_DISPLACEMENT / speed;
    let (a, b) = (touch.finger_a, touch.finger_b);
    let bodies = (touch.pair.body_a, touch.pair.body_b);
    let radii = (ff.body_radii_m[a][bodies.0], ff.body_radii_m[b][bodies.1]);
    let at = |sign: f64| {
        let shifted = |finger: usize, q: &[f64], qdot: &[f64]| {
            let q: Vec<f64> = q.iter().zip(qdot).map(|(q, v)| q + sign * epsilon_s * v).collect();
            FingerKinematics::at(&model.fingers()[finger], &q, qdot)
        };
        let (kin_a, kin_b) = (
            shifted(a, q_a_rad, qdot_a_rad_per_s),
            shifted(b, q_b_rad, qdot_b_rad_per_s),
        );
        // The same pair of bodies: the row's derivative, not the nearest pair's.
        let (a0, a1) = collision::body_segment_in_world(&kin_a, bodies.0);
        let (b0, b1) = collision::body_segment_in_world(&kin_b, bodies.1);
        let frame = Frame::of(&collision::segment_segment(a0, a1, b0, b1), radii);
        let mut k = ContactKinematics::between(kin_a.dof(), kin_b.dof());
        frame.rows(&kin_a, &kin_b, bodies, &mut k.normal, &mut k.rolling);
        rate(&k.rolling)
    };
    out.rolling.bias = (at(1.0) - at(-1.0)) / (2.0 * epsilon_s);
}
