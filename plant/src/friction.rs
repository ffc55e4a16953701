//! Coulomb friction with stick and slip at a tip contact (and, by the same rows and modes, at
//! a link's contact with the object and between two fingers: `link_contact.rs`,
//! `finger_contact.rs`, where the second body is the other finger and `λ` acts on it).
//!
//! # Formulation
//!
//! Every contact has a tangential row `G_t` (its rolling row, see `contact.rs`) whose rate
//! `v_t = G_t·ν̇` is the tangential velocity of the object's material point relative to the
//! tip's along `t`, and whose multiplier, when the row is enforced, is the tangential force
//! `λ` on the object along `t` (power `λ·v_t`). With the exact rolling form `v_t` is the true
//! slip velocity; with the papers' form it is the papers' no-slip measure, and Coulomb's law
//! acts on that measure (the form is an idealisation either way).
//!
//! A contact is in one of three modes ([`ContactMode`]):
//!
//! * **stick** — the row is enforced (`v_t = 0`) and `λ` is its multiplier. It holds while
//!   `|λ| ≤ μs·|f|` (`f` the normal force: `k·δ²` for a soft tip, the normal multiplier for a
//!   rigid one). Stick ⇒ slip when `|λ|` reaches `μs·|f|`, with direction `σ = −sign λ`.
//! * **slip** (direction `σ = ±1`) — the row is released and the tangential force is
//!   `λ = −μk·|f|·σ`, so its power `λ·v_t = −μk·|f|·|v_t|` is never positive. Slip ⇒ stick
//!   when `v_t` crosses zero and the force that sticking needs there is inside the static
//!   cone; otherwise the contact slips the other way (`σ = −sign λ_stick`).
//! * **off** — a soft tip that no longer presses (`δ ≤ 0`): no force at all.
//!
//! Rolling goes on during slip: the tip still turns on the surface, only the material points
//! slide. The switches are located in time: each mode has a switching function that is
//! positive while the mode holds ([`switching_value`]); the plant finds the instant a function
//! crosses zero inside a substep (RK4) or an adaptive step and switches there (where it
//! reaches `−tolerance`, so that a mode just switched into never counts as broken at once). A
//! soft Coulomb contact's touching and leaving (`δ` through zero) are located the same way.
//!
//! A soft tip's `f` is a known function of the positions, so its slip force is an applied
//! force. A rigid tip's `f` is a multiplier, so in slip its normal row's force direction
//! becomes `G_n − μk·σ·s_f·G_t` (`s_f` the sign of `f`, tracked as part of the mode; rigid
//! normal rows are bilateral, as in paper 001) and the constraint system is no longer
//! symmetric. There Coulomb friction can admit no consistent motion, or two (Painlevé): that
//! is the case exactly when, for either sign of `f`, the normal force's response to its own
//! row is not positive (`(A⁻¹)_nn ≤ 0`, `A = G·H⁻¹·Wᵀ`). The plant checks it at every accepted
//! state of a slipping rigid contact and stops with an error naming the contact and the time;
//! it never picks a mode arbitrarily.
//!
//! In 3-D the same structure holds with a tangent plane: the row becomes two rows, `σ` a unit
//! slip direction, `|λ| ≤ μs·f` a disc, and the switching function of slip the slip speed
//! (whose zero crossing is located the same way); only [`switching_value`] and the slip force
//! change shape.

use crate::model::Friction;
use crate::report::Mode;

/// Tangential state of one contact.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ContactMode {
    /// A soft tip that no longer presses (`δ ≤ 0`).
    Off,
    /// No slip: the tangential row is enforced.
    Stick,
    /// Sliding with `v_t` of sign `direction`; `normal_sign` is the sign of `f` assumed for a
    /// rigid tip (+1 for soft tips).
    Slip { direction: f64, normal_sign: f64 },
}

impl ContactMode {
    pub fn is_stick(self) -> bool {
        self == ContactMode::Stick
    }

    pub fn is_slip(self) -> bool {
        matches!(self, ContactMode::Slip { .. })
    }

    /// The mode as reported.
    pub fn report(self) -> Mode {
        match self {
            ContactMode::Off => Mode::Off,
            ContactMode::Stick => Mode::Stick,
            ContactMode::Slip { .. } => Mode::Slip,
        }
    }
}

/// Mode, friction law and `|f|`, `λ`, `v_t` now ⇒ a value that is positive while the mode
/// holds and crosses zero where it must switch (`None`: the mode never switches by friction).
/// `f` and `λ` are scaled by `μs·|f| + |λ|` so that the value is dimensionless. `v_t` is
/// asked for only by a slipping contact (a sticking one's value is in its forces).
pub fn switching_value(
    mode: ContactMode,
    friction: Friction,
    normal_force_n: f64,
    tangential_force_n: f64,
    slip_velocity_m_per_s: impl FnOnce() -> f64,
) -> Option<f64> {
    let Friction::Coulomb { static_coefficient, .. } = friction else {
        return None;
    };
    match mode {
        ContactMode::Off => None,
        ContactMode::Stick => {
            let bound = static_coefficient * normal_force_n.abs();
            let scale = bound + tangential_force_n.abs();
            Some(if scale > 0.0 {
                (bound - tangential_force_n.abs()) / scale
            } else {
                0.0
            })
        }
        ContactMode::Slip { direction, .. } => Some(direction * slip_velocity_m_per_s()),
    }
}

/// The rigid-tip normal-sign condition of a slipping contact: positive while `f` has the
/// assumed sign.
pub fn normal_sign_value(mode: ContactMode, normal_force_n: f64) -> Option<f64> {
    match mode {
        ContactMode::Slip { normal_sign, .. } => Some(normal_sign * normal_force_n),
        _ => None,
    }
}

/// Kinetic tangential force on the object along `t` in slip: `−μk·|f|·σ`.
pub fn slip_force_n(friction: Friction, normal_force_n: f64, direction: f64) -> f64 {
    match friction {
        Friction::Coulomb {
            kinetic_coefficient, ..
        } => -kinetic_coefficient * normal_force_n.abs() * direction,
        Friction::Ideal => 0.0,
    }
}

/// `±1` of a force or velocity, `+1` at zero (a direction must be a direction).
pub fn sign(value: f64) -> f64 {
    if value < 0.0 {
        -1.0
    } else {
        1.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const COULOMB: Friction = Friction::Coulomb {
        static_coefficient: 0.5,
        kinetic_coefficient: 0.4,
    };

    #[test]
    fn stick_value_is_zero_on_the_cone() {
        let v = switching_value(ContactMode::Stick, COULOMB, 2.0, -1.0, || 0.0).unwrap();
        assert!(v.abs() < 1e-15, "{v}");
        assert!(switching_value(ContactMode::Stick, COULOMB, 2.0, 0.9, || 0.0).unwrap() > 0.0);
        assert!(switching_value(ContactMode::Stick, COULOMB, 2.0, 1.1, || 0.0).unwrap() < 0.0);
        assert_eq!(
            switching_value(ContactMode::Stick, Friction::Ideal, 2.0, 9.0, || 0.0),
            None
        );
    }

    #[test]
    fn slip_force_opposes_the_slip_direction_and_does_negative_work() {
        for direction in [-1.0, 1.0] {
            for f in [-3.0, 3.0] {
                let lambda = slip_force_n(COULOMB, f, direction);
                assert_eq!(lambda.abs(), 0.4 * 3.0);
                assert!(lambda * direction < 0.0);
            }
        }
        let slip = ContactMode::Slip {
            direction: -1.0,
            normal_sign: 1.0,
        };
        assert!(switching_value(slip, COULOMB, 1.0, 0.0, || -0.2).unwrap() > 0.0);
        assert!(switching_value(slip, COULOMB, 1.0, 0.0, || 0.2).unwrap() < 0.0);
    }
}
