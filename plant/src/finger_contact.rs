//! Contact of two fingers: planar fingers share one plane, so they cannot pass through each
//! other.
//!
//! # Formulation
//!
//! A finger's bodies are its links' capsules and its tip's sphere ([`collision::finger_finger`]).
//! Between two fingers `a` and `b` the plant takes the pair of bodies with the smallest gap:
//! closest axis points `P_a`, `P_b`, unit normal `n` from `a` to `b`, gap
//! `|P_b − P_a| − r_a − r_b`, penetration `δ = −gap`. While `δ > 0` a normal force
//! `f = k·δ²` pushes `b` along `n` at `P_b` and `a` along `−n` at `P_a`:
//!
//! ```text
//! Q = f·(J_b(P_b)ᵀ·n − J_a(P_a)ᵀ·n),   J(P) q̇ = Σ_{m ≤ j} s·(P − p_m)⊥·q̇_m  (P on body j),
//! ```
//!
//! `J(P)` the velocity of the body's material point at `P`. The gap's rate is `n·(v_b − v_a)`
//! at those points (the closest points' own motion does not change a distance to first
//! order), so `Q` is minus the gradient of the potential `k·δ³/3`, which the elastic energy
//! counts: the energy balance holds. The gap of the nearest pair is a minimum of continuous
//! functions, so the potential is continuous where the nearest pair changes (its force turns
//! there).
//!
//! Left out: friction between fingers (a sticking contact would need a constraint row over
//! two fingers' joints; the contact is frictionless), and a second contact between the same two
//! fingers at the same time (only the deepest pair presses).

use nalgebra::Vector2;

use crate::clearance::ClearanceBound;
use crate::collision::{self, BodyPair, FingerBodies};
use crate::kinematics::{perp, FingerKinematics};
use crate::model::{FingerFinger, Model};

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

/// Touches ⇒ their generalised forces added to `force` (over `ν`).
pub fn add_forces(model: &Model, fingers: &[FingerKinematics], touches: &[FingerTouch], force: &mut [f64]) {
    for t in touches.iter().filter(|t| t.normal_force_n > 0.0) {
        let n = t.pair.segments.normal_in_world;
        let sides = [
            (t.finger_a, t.pair.body_a, t.pair.segments.point_on_first_in_world, -n),
            (t.finger_b, t.pair.body_b, t.pair.segments.point_on_second_in_world, n),
        ];
        for (f, body, point, direction) in sides {
            add_point_force(model, f, &fingers[f], body, point, t.normal_force_n * direction, force);
        }
    }
}

/// A force `force_n` at `point` of body `body` (the tip is carried by the last link) of finger
/// `f` ⇒ its generalised force added to the finger's joints.
fn add_point_force(
    model: &Model,
    f: usize,
    kin: &FingerKinematics,
    body: usize,
    point: Vector2<f64>,
    force_n: Vector2<f64>,
    out: &mut [f64],
) {
    let finger = &model.fingers()[f];
    let carrier = body.min(finger.dof() - 1);
    for m in 0..=carrier {
        out[finger.first_dof + m] += force_n.dot(&(kin.sign() * perp(point - kin.joint_in_world[m])));
    }
}

/// Touches ⇒ their elastic potential `Σ k·δ³/3`.
pub fn elastic_energy_j(ff: &FingerFinger, touches: &[FingerTouch]) -> f64 {
    touches
        .iter()
        .map(|t| t.deformation_m())
        .filter(|&d| d > 0.0)
        .map(|d| ff.stiffness_n_per_m2 * d.powi(3) / 3.0)
        .sum()
}
