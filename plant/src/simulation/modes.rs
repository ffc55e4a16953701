//! Stick–slip switching of Coulomb contacts: switches found at a step's start
//! ([`Plant::settle_modes`]) or located inside a step ([`Plant::locate_switches`]), and the
//! rules that pick the next mode ([`Plant::switch_modes`]). The formulation is in
//! `friction.rs`.

use nalgebra::DVector;

use super::{failure, Held, Plant};
use crate::contact;
use crate::dynamics::{self, RowKind};
use crate::friction::{self, ContactMode};
use crate::model::{Contact, ContactKind, ContactLaw, Friction, Model};
use crate::report::PlantEvent;
use crate::{Stabilization, StepError};

/// A switching value below `−SWITCH_TOLERANCE` means the mode no longer holds (values are
/// dimensionless for stick, in m/s for slip, in N for a rigid tip's normal sign).
const SWITCH_TOLERANCE: f64 = 1e-12;
/// Location stops when the bracket is this fraction of the step, or after this many trials.
const LOCATION_RESOLUTION: f64 = 1e-13;
const LOCATION_TRIALS: usize = 200;
/// More switches of one contact in one control period than this is chattering.
const MAX_SWITCHES_PER_PERIOD: u32 = 64;

/// Bookkeeping of the switches in the current control period.
#[derive(Debug, Clone)]
pub(super) struct Switching {
    /// The state at the start of the step being taken (to go back to a switch inside it).
    start: DVector<f64>,
    /// The step's end as integrated, while [`Plant::keep_step`] checks it projected.
    candidate: DVector<f64>,
    period_start_ns: u64,
    /// Time advanced in the current period.
    elapsed_s: f64,
    /// Switches per contact in the current period.
    switches: Vec<u32>,
}

impl Switching {
    pub(super) fn new(model: &Model) -> Self {
        Self {
            start: DVector::zeros(0),
            candidate: DVector::zeros(0),
            period_start_ns: 0,
            elapsed_s: 0.0,
            switches: vec![0; model.all_contacts().len()],
        }
    }

    /// A new control period starts at `time_ns`.
    pub(super) fn period_start(&mut self, time_ns: u64) {
        self.period_start_ns = time_ns;
        self.elapsed_s = 0.0;
        self.switches.fill(0);
    }

    /// The state a step starts from (copied without allocating once sized).
    pub(super) fn remember_start(&mut self, state: &DVector<f64>) {
        if self.start.len() != state.len() {
            self.start = DVector::zeros(state.len());
            self.candidate = DVector::zeros(state.len());
        }
        self.start.copy_from(state);
    }

    /// The candidate kept before its projection ⇒ `state`.
    fn state_from_candidate(&self, state: &mut DVector<f64>) {
        state.copy_from(&self.candidate);
    }

    /// Time of an event at the current point of the period, in ns.
    pub(super) fn event_time_ns(&self) -> u64 {
        self.period_start_ns + (self.elapsed_s * 1e9).round() as u64
    }

    fn event_time_s(&self) -> f64 {
        self.period_start_ns as f64 * 1e-9 + self.elapsed_s
    }
}

/// The switching values of one contact (`friction.rs`): tangential, and a rigid tip's normal sign.
#[derive(Debug, Clone, Copy)]
struct Values {
    tangential: Option<f64>,
    normal_sign: Option<f64>,
    /// A soft contact's touching state: `δ` while it presses, `−δ` while apart (m).
    touching: Option<f64>,
}

impl Values {
    fn min(self) -> f64 {
        [self.tangential, self.normal_sign, self.touching]
            .into_iter()
            .flatten()
            .fold(f64::INFINITY, f64::min)
    }

    /// Whether the friction mode (not the touching state) broke.
    fn friction_broke(self) -> bool {
        self.tangential.is_some_and(|v| v < 0.0) || self.normal_sign.is_some_and(|v| v < 0.0)
    }
}

impl Plant {
    /// State with evaluated multipliers ⇒ contact `c`'s switching values.
    fn switching_values(&self, c: usize) -> Values {
        let (model, ws, modes) = (&self.model, &self.data.ws, &self.data.modes);
        let contact = &model.all_contacts()[c];
        // Soft Coulomb contacts also locate where they touch and leave. Ideal ones keep
        // detecting it at the substep's end, as the papers' models always did: an ideal contact
        // takes any tangential force at zero normal force, so where it grazes, every touch
        // stops the tangential motion at once and the location would chatter.
        let deformation_m = ws.contacts[c].deformation_m;
        let soft_coulomb = matches!(contact.law, ContactLaw::Soft { .. }) && contact.friction != Friction::Ideal;
        let touching = if contact.is_unilateral_rigid() {
            // Apart: the gap. Touching: the normal force (N), while the contact point stays this
            // link's (handed to a neighbour, it counts as broken: −1).
            Some(match (modes[c], ws.contacts[c].owns_point) {
                (ContactMode::Off, _) => -deformation_m,
                (_, true) => dynamics::contact_forces(model, ws, modes, c).0,
                (_, false) => -1.0,
            })
        } else {
            soft_coulomb.then_some(if modes[c] == ContactMode::Off {
                -deformation_m
            } else {
                deformation_m
            })
        };
        if modes[c] == ContactMode::Off || contact.friction == Friction::Ideal {
            return Values {
                tangential: None,
                normal_sign: None,
                touching,
            };
        }
        let (f, lambda) = dynamics::contact_forces(model, ws, modes, c);
        let n = model.dof();
        let velocity = &self.data.state.as_slice()[n..2 * n];
        let rate = || dynamics::contact_row_rate(model, contact, &ws.contacts[c].rolling, velocity);
        // A rigid tip's normal row is bilateral and its force may change sign; a rigid link's
        // leaves when its force reaches zero (`touching`).
        let rigid = matches!(contact.law, ContactLaw::Rigid) && !contact.is_unilateral_rigid();
        Values {
            tangential: friction::switching_value(modes[c], contact.friction, f, lambda, rate),
            normal_sign: if rigid {
                friction::normal_sign_value(modes[c], f)
            } else {
                None
            },
            touching,
        }
    }

    /// Contacts whose mode no longer holds at the evaluated current state (allocates only
    /// when there are some).
    fn broken_modes(&self) -> Vec<usize> {
        // An apart contact's only switching value is its gap (≥ 0): links far from the object
        // are skipped without evaluating their values, settled fingers' links without a look.
        let apart = |c: usize| self.data.modes[c] == ContactMode::Off && self.data.ws.contacts[c].deformation_m <= 0.0;
        let broken = |c: &usize| !apart(*c) && self.switching_values(*c).min() < -SWITCH_TOLERANCE;
        let live = self.data.ws.live_contacts();
        if !live.iter().any(broken) {
            return Vec::new();
        }
        live.iter().copied().filter(broken).collect()
    }

    /// State, new torques ⇒ modes that hold at this instant (switching at once where a torque
    /// jump broke one).
    pub(super) fn settle_modes(&mut self, torques_nm: &[f64], events: &mut Vec<PlantEvent>) -> Result<(), StepError> {
        if !self.model.switches_modes() {
            return Ok(());
        }
        for _ in 0..=self.model.all_contacts().len() {
            self.evaluate_here(torques_nm)?;
            let broken = self.broken_modes();
            if broken.is_empty() {
                self.check_painleve(torques_nm)?;
                return Ok(());
            }
            self.switch_modes(&broken, torques_nm, events)?;
        }
        Err(self.chattering(0))
    }

    /// The candidate `h` after the step's start is the current state (factored) ⇒ unchanged
    /// (or projected) when every mode holds there; else the state at the first switch inside
    /// the step, with the new modes. Returns the time advanced and whether the state is
    /// projected already.
    pub(super) fn locate_switches(
        &mut self,
        h: f64,
        torques_nm: &[f64],
        events: &mut Vec<PlantEvent>,
    ) -> Result<(f64, bool), StepError> {
        if let Some(projected) = self.keep_step(h, torques_nm)? {
            return Ok((h, projected));
        }
        let broken = self.broken_modes();
        // φ(τ) = the smallest switching value of the broken contacts, τ after the start, plus
        // the tolerance: φ(0) ≥ 0, φ(h) < 0. The switch is where a value reaches −tolerance
        // (where it counts as broken), so a mode just switched into, whose value starts within
        // the tolerance of zero, is never found broken at its own start. Illinois (regula falsi
        // that halves the value at a kept end) keeps a bracket and converges superlinearly.
        let phi = |plant: &Plant| {
            broken
                .iter()
                .map(|&c| plant.switching_values(c).min())
                .fold(f64::INFINITY, f64::min)
                + SWITCH_TOLERANCE
        };
        let mut hi = (h, phi(self));
        let mut best = self.data.state.clone();
        self.trial(0.0, torques_nm)?;
        let mut lo = (0.0, phi(self));
        if lo.1 <= 0.0 {
            best.copy_from(&self.data.state);
            hi = lo;
        }
        let mut kept_side = 0i8;
        for _ in 0..LOCATION_TRIALS {
            if hi.0 - lo.0 <= LOCATION_RESOLUTION * h || hi.1 > -SWITCH_TOLERANCE || hi.0 == 0.0 {
                break;
            }
            let mut tau = hi.0 - hi.1 * (hi.0 - lo.0) / (hi.1 - lo.1);
            if !(tau > lo.0 && tau < hi.0) {
                tau = 0.5 * (lo.0 + hi.0);
            }
            self.trial(tau, torques_nm)?;
            let value = phi(self);
            if value < 0.0 {
                hi = (tau, value);
                best.copy_from(&self.data.state);
                if kept_side == -1 {
                    lo.1 *= 0.5;
                }
                kept_side = -1;
            } else {
                lo = (tau, value);
                if kept_side == 1 {
                    hi.1 *= 0.5;
                }
                kept_side = 1;
            }
        }
        // The switch is at `hi.0` (just past φ = 0): the state there, evaluated, switched.
        self.data.state.copy_from(&best);
        self.data.held = Held::Nothing;
        self.factor_here()?;
        self.evaluate_here(torques_nm)?;
        self.data.switching.elapsed_s += hi.0;
        let switching: Vec<usize> = broken
            .into_iter()
            .filter(|&c| self.switching_values(c).min() < -SWITCH_TOLERANCE)
            .collect();
        self.switch_modes(&switching, torques_nm, events)?;
        Ok((hi.0, false))
    }

    /// The candidate `h` after the step's start is the current state (factored) ⇒ `Some`
    /// (whether it was projected) when every mode holds at the step's end, time advanced; else
    /// `None`, the candidate as it was, evaluated. Most steps switch nothing: where the
    /// contact set stays, the modes are checked on the state the step keeps, projected, so that
    /// the report and the next step's first stage reuse that evaluation.
    fn keep_step(&mut self, h: f64, torques_nm: &[f64]) -> Result<Option<bool>, StepError> {
        // A settled finger's links stay apart and off: their set does not change.
        let projecting = self.solver.stabilization == Stabilization::Projection
            && !self
                .data
                .ws
                .live_contacts()
                .iter()
                .any(|&c| self.contact_set_changes(c));
        if projecting {
            self.data.switching.candidate.copy_from(&self.data.state);
            let time_ns = self.data.time_ns;
            self.project_states()
                .map_err(|_| StepError::SingularConstraints { time_ns })?;
        }
        self.evaluate_here(torques_nm)?;
        if self.broken_modes().is_empty() {
            self.check_painleve(torques_nm)?;
            self.data.switching.elapsed_s += h;
            return Ok(Some(projecting));
        }
        if projecting {
            // A mode broke inside the step: locate it from the candidate as integrated.
            self.data.switching.state_from_candidate(&mut self.data.state);
            self.data.held = Held::Nothing;
            self.factor_here()?;
            self.evaluate_here(torques_nm)?;
        }
        Ok(None)
    }

    /// The step's start ⇒ the current state is the start advanced by `tau`, evaluated.
    fn trial(&mut self, tau: f64, torques_nm: &[f64]) -> Result<(), StepError> {
        let start = self.data.switching.start.clone();
        self.data.state.copy_from(&start);
        self.data.held = Held::Nothing;
        if tau > 0.0 {
            let next = match self.solver.integrator.embedded() {
                None => self.rk4_step(tau, torques_nm)?,
                Some(spec) => self.embedded_attempt(spec, &start, tau, torques_nm)?.0,
            };
            // `rk4_step` remembered its own start: the same state.
            self.data.state = next;
            self.data.held = Held::Nothing;
        }
        self.factor_here()?;
        self.evaluate_here(torques_nm)
    }

    /// Current position ⇒ its factors, or the step error of a failed factorisation.
    fn factor_here(&mut self) -> Result<(), StepError> {
        let time_ns = self.data.time_ns;
        self.factor_at_state()
            .map_err(|_| failure(time_ns, self.data.state.as_slice(), &self.data.ws))
    }

    /// Evaluated current state and the contacts whose mode broke ⇒ their next modes (events
    /// pushed), factored for them. Rules in `friction.rs`.
    fn switch_modes(
        &mut self,
        broken: &[usize],
        torques_nm: &[f64],
        events: &mut Vec<PlantEvent>,
    ) -> Result<(), StepError> {
        let time_ns = self.data.switching.event_time_ns();
        for &c in broken {
            self.data.switching.switches[c] += 1;
            if self.data.switching.switches[c] > MAX_SWITCHES_PER_PERIOD {
                return Err(self.chattering(c));
            }
            let contact = self.model.all_contacts()[c].clone();
            if contact.is_unilateral_rigid() && self.switching_values(c).touching.is_some_and(|v| v < -SWITCH_TOLERANCE)
            {
                self.touch_or_leave(c, events)?;
                continue;
            }
            let Friction::Coulomb { static_coefficient, .. } = contact.friction else {
                continue;
            };
            let finger = self.model.fingers()[contact.finger].name.clone();
            let link = match contact.kind {
                ContactKind::Tip | ContactKind::Finger { .. } => None,
                ContactKind::Link { link, .. } => Some(link),
            };
            let other_finger = contact.other_finger().map(|o| self.model.fingers()[o].name.clone());
            let values = self.switching_values(c);
            if !values.friction_broke() {
                continue; // touching or leaving: the contact set update that follows switches it
            }
            let (f, lambda) = dynamics::contact_forces(&self.model, &self.data.ws, &self.data.modes, c);
            match self.data.modes[c] {
                ContactMode::Off => {}
                ContactMode::Stick => {
                    self.data.modes[c] = ContactMode::Slip {
                        direction: -friction::sign(lambda),
                        normal_sign: friction::sign(f),
                    };
                    events.push(PlantEvent::SlipStarted {
                        finger,
                        link,
                        other_finger,
                        time_ns,
                        friction_cone_ratio: lambda.abs() / (static_coefficient * f.abs()),
                        normal_force_n: f,
                    });
                }
                ContactMode::Slip { direction, normal_sign } if values.normal_sign.is_some_and(|v| v < 0.0) => {
                    self.data.modes[c] = ContactMode::Slip {
                        direction,
                        normal_sign: -normal_sign,
                    };
                }
                ContactMode::Slip { .. } => {
                    // The slip velocity reached zero: stick if the force that takes is inside
                    // the static cone, else slide the way that force cannot stop. Either way
                    // `v_t` is set to zero exactly (a tangential impulse of the size of the
                    // tolerance), so the next mode's value starts at zero, not just below it.
                    // A holonomic rolling constraint holds from here: its reference is now.
                    let ws = &self.data.ws;
                    self.data.references[c] =
                        contact::rolling_reference(&contact, &ws.fingers[contact.finger], &ws.object, &ws.contacts[c]);
                    self.data.modes[c] = ContactMode::Stick;
                    self.factor_here()?;
                    self.end_slip_impulse()?;
                    self.evaluate_here(torques_nm)?;
                    let (f, lambda) = dynamics::contact_forces(&self.model, &self.data.ws, &self.data.modes, c);
                    if lambda.abs() <= static_coefficient * f.abs() {
                        events.push(PlantEvent::SlipStopped {
                            finger,
                            link,
                            other_finger,
                            time_ns,
                        });
                    } else {
                        self.data.modes[c] = ContactMode::Slip {
                            direction: -friction::sign(lambda),
                            normal_sign: friction::sign(f),
                        };
                    }
                }
            }
        }
        self.data.held = Held::Nothing;
        self.factor_here()?;
        self.evaluate_here(torques_nm)?;
        self.check_painleve(torques_nm)
    }

    /// Evaluated state, rigid link contact `c` whose touching value broke ⇒ it leaves (off: its
    /// force reached zero, no impulse) or touches: on the surface exactly, then a perfectly
    /// inelastic impact on every enforced row, sticking when the impulse that takes is inside
    /// the static cone (always with ideal friction), else sliding the way it was going with the
    /// kinetic impulse (`link_contact.rs`); events pushed, the impact's energy counted as impact
    /// loss, factored for the new mode.
    fn touch_or_leave(&mut self, c: usize, events: &mut Vec<PlantEvent>) -> Result<(), StepError> {
        let contact = self.model.all_contacts()[c].clone();
        let ContactKind::Link { link, .. } = contact.kind else {
            unreachable!("only link contacts are unilateral");
        };
        let finger = self.model.fingers()[contact.finger].name.clone();
        let time_ns = self.data.switching.event_time_ns();
        if self.data.modes[c] != ContactMode::Off {
            self.data.modes[c] = ContactMode::Off;
            events.push(PlantEvent::LinkContactEnded { finger, link, time_ns });
            return self.factor_here();
        }
        let singular = |_| StepError::SingularConstraints { time_ns };
        self.data.modes[c] = ContactMode::Stick;
        self.factor_here()?;
        // On the surface, so that a contact leaving at once is not found touching again.
        self.project_positions().map_err(singular)?;
        let n = self.model.dof();
        let approach: Vec<f64> = self.data.state.as_slice()[n..2 * n].to_vec();
        let before = self.kinetic_energy();
        self.project_velocities().map_err(singular)?;
        if let Friction::Coulomb { static_coefficient, .. } = contact.friction {
            let (normal_n_s, tangential_n_s) = dynamics::impact_impulses(&self.data.ws, c);
            if tangential_n_s.abs() > static_coefficient * normal_n_s {
                let ws = &self.data.ws;
                let rate = dynamics::contact_row_rate(&self.model, &contact, &ws.contacts[c].rolling, &approach);
                self.data.modes[c] = ContactMode::Slip {
                    direction: friction::sign(rate),
                    normal_sign: 1.0,
                };
                self.data.state.as_mut_slice()[n..2 * n].copy_from_slice(&approach);
                self.factor_here()?;
                self.project_velocities().map_err(singular)?;
            }
        }
        self.data.impact_loss_j += before - self.kinetic_energy();
        events.push(PlantEvent::LinkContactStarted {
            finger,
            link,
            time_ns,
            along_link_m: self.data.ws.contacts[c].along_link_m,
        });
        Ok(())
    }

    /// A contact that just stuck at `v_t ≈ 0` ⇒ velocities on its rolling row (the tiny
    /// tangential impulse's energy counted as impact loss).
    fn end_slip_impulse(&mut self) -> Result<(), StepError> {
        let before = self.kinetic_energy();
        let time_ns = self.data.time_ns;
        self.project_velocities()
            .map_err(|_| StepError::SingularConstraints { time_ns })?;
        self.data.impact_loss_j += before - self.kinetic_energy();
        Ok(())
    }

    /// Evaluated current state ⇒ an error unless every slipping rigid tip's normal force
    /// answers its own row positively for both signs of `f` (`friction.rs`, Painlevé).
    fn check_painleve(&mut self, torques_nm: &[f64]) -> Result<(), StepError> {
        let rigid = |c: &Contact| matches!(c.law, ContactLaw::Rigid);
        if !self
            .model
            .all_contacts()
            .iter()
            .zip(&self.data.modes)
            .any(|(c, m)| rigid(c) && m.is_slip())
        {
            return Ok(());
        }
        let rigid_slipping: Vec<usize> = (0..self.model.all_contacts().len())
            .filter(|&c| matches!(self.model.all_contacts()[c].law, ContactLaw::Rigid) && self.data.modes[c].is_slip())
            .collect();
        for c in rigid_slipping {
            for flip in [false, true] {
                let saved = self.data.modes[c];
                if let (true, ContactMode::Slip { direction, normal_sign }) = (flip, saved) {
                    self.data.modes[c] = ContactMode::Slip {
                        direction,
                        normal_sign: -normal_sign,
                    };
                    self.factor_here()?;
                }
                let ws = &self.data.ws;
                let row = ws
                    .rows
                    .iter()
                    .position(|r| r.contact == c && r.kind == RowKind::Normal)
                    .expect("a rigid contact always has its normal row");
                let response = dynamics::own_response(ws, row);
                if flip {
                    self.data.modes[c] = saved;
                    self.factor_here()?;
                    self.evaluate_here(torques_nm)?;
                }
                if response <= 0.0 {
                    let contact = &self.model.all_contacts()[c];
                    let kinetic_coefficient = match contact.friction {
                        Friction::Coulomb {
                            kinetic_coefficient, ..
                        } => kinetic_coefficient,
                        Friction::Ideal => 0.0,
                    };
                    return Err(StepError::Painleve {
                        finger: self.model.fingers()[contact.finger].name.clone(),
                        time_s: self.data.switching.event_time_s(),
                        kinetic_coefficient,
                        problem: if flip {
                            "two consistent motions (its normal force could take either sign)"
                        } else {
                            "no consistent motion (its normal force answers its own row negatively)"
                        },
                    });
                }
            }
        }
        Ok(())
    }

    fn chattering(&self, c: usize) -> StepError {
        StepError::FrictionChattering {
            contact: self.model.contact_name(c),
            time_s: self.data.switching.event_time_s(),
            switches: self.data.switching.switches[c],
        }
    }
}
