//! The plant: a validated [`Model`] and its [`Data`], advanced one control period at a time.
//!
//! [`Plant::step`] reads as its stages:
//! 1. `check_torques`       — torques ⇒ error unless one finite value per joint;
//! 2. `settle_modes`        — state, new torques ⇒ friction modes consistent with them
//!    (a torque jump can push a sticking contact out of its cone at once; `modes.rs`);
//! 3. `integrate_period`    — state, held torques ⇒ state one period later (RK4 substeps or
//!    adaptive steps, each followed by `accept`: friction switches located inside the step,
//!    contact set update, then projection);
//! 4. `update_report`       — final state ⇒ forces, energies, residuals, events.

use nalgebra::DVector;
use thiserror::Error;

use crate::collision::{self, ObjectOutline};
use crate::contact::{self, RollingReference};
use crate::dynamics::{self, Workspace};
use crate::friction::{self, ContactMode};
use crate::integrate;
use crate::model::{ContactKind, ContactLaw, Friction, Model};
use crate::report::{ContactReport, EnergyReport, ObjectReport, PlantEvent, ResidualReport, StepReport, TipReport};

mod modes;
use crate::spec::{InconsistentInitial, InitialSpec, IntegratorSpec, SolverSpec, Stabilization};

/// Tolerance on an initial rigid contact's distance from the surface, and on initial
/// constraint velocities, beyond which the initial state is called inconsistent.
const INITIAL_POSITION_TOLERANCE_M: f64 = 1e-9;
const INITIAL_VELOCITY_TOLERANCE_M_PER_S: f64 = 1e-9;
/// A sticking finger–finger contact whose slip velocity exceeds this at an accepted state has a
/// new pair of bodies (a sticking row holds `v_t` to round-off, far below).
const NEW_PAIR_SLIP_M_PER_S: f64 = 1e-9;
/// Position projection stops below this residual (or after `PROJECTION_ITERATIONS`).
const PROJECTION_TOLERANCE_M: f64 = 1e-15;
const PROJECTION_ITERATIONS: usize = 4;

#[derive(Debug, Clone, PartialEq, Error)]
pub enum InitError {
    #[error("initial.q: {got} joint lists given, the model has {expected} fingers")]
    FingerCount { expected: usize, got: usize },
    #[error("initial.{key}[{finger_index}] (finger {finger:?}): {got} values given, the finger has {expected} joints")]
    JointCount {
        key: &'static str,
        finger_index: usize,
        finger: String,
        expected: usize,
        got: usize,
    },
    #[error("initial: give either {rad} or {deg}, not both")]
    RadAndDeg { rad: &'static str, deg: &'static str },
    #[error("initial.q_rad: joint angles are missing")]
    MissingJointAngles,
    #[error("initial.object_position_m: a free object needs its initial position")]
    MissingObjectPosition,
    #[error("initial.{key} = {value}: must be finite")]
    NotFinite { key: String, value: f64 },
    #[error(
        "finger {finger:?}: a soft grasp is claimed but the tip does not press into the object \
         (deformation δ = {deformation_m:.6e} m ≤ 0; the tip is {gap_mm:.3} mm outside)",
        gap_mm = -deformation_m * 1e3
    )]
    NoDeformation { finger: String, deformation_m: f64 },
    #[error(
        "finger {finger:?}: rigid contact is not on the surface (distance off by {gap_m:.6e} m); \
         fix the initial state or set initial.inconsistent = \"project\""
    )]
    OffSurface { finger: String, gap_m: f64 },
    #[error(
        "the initial velocity violates the contact constraints by {velocity_m_per_s:.3e} m/s; \
         fix it or set initial.inconsistent = \"project\""
    )]
    InconsistentVelocity { velocity_m_per_s: f64 },
    #[error(
        "finger {finger:?}: link {link} starts {depth_m:.6e} m inside the object, which its rigid contact \
         forbids; fix the initial state or set initial.inconsistent = \"project\""
    )]
    LinkInsideObject { finger: String, link: usize, depth_m: f64 },
    #[error("the initial contact constraints are dependent (singular grasp)")]
    Singular,
    #[error("projecting the initial state onto the constraints did not converge (residual {residual_m:.3e} m)")]
    ProjectionFailed { residual_m: f64 },
}

#[derive(Debug, Clone, PartialEq, Error)]
pub enum StepError {
    #[error("torque vector has {got} values, the plant has {expected} joints")]
    TorqueLength { expected: usize, got: usize },
    #[error("torque[{index}] = {value} is not finite")]
    NonFiniteTorque { index: usize, value: f64 },
    #[error("control period must be longer than 0 ns")]
    ZeroPeriod,
    #[error("at t = {time_ns} ns a period of {dt_ns} ns would end past the largest time in nanoseconds (u64)")]
    TimeOverflow { time_ns: u64, dt_ns: u64 },
    #[error("at t = {time_ns} ns the contact constraints became dependent (singular grasp)")]
    SingularConstraints { time_ns: u64 },
    #[error("at t = {time_ns} ns the state became non-finite (the simulation diverged)")]
    Diverged { time_ns: u64 },
    #[error("at t = {time_ns} ns the adaptive step fell to {step_s:.3e} s without meeting the tolerances")]
    StepSizeUnderflow { time_ns: u64, step_s: f64 },
    #[error(
        "at t = {time_s:.9} s contact {finger:?} (rigid, slipping, μk = {kinetic_coefficient}) has {problem}: \
         Coulomb friction on a rigid contact is inconsistent here (Painlevé); make the contact soft \
         or lower its friction"
    )]
    Painleve {
        finger: String,
        time_s: f64,
        kinetic_coefficient: f64,
        problem: &'static str,
    },
    /// `contact` is a finger's name for its tip, `finger.link<j>` for its link `j` (the
    /// trajectory's column prefix).
    #[error("at t = {time_s:.9} s contact {contact:?} switched between stick and slip {switches} times in one control period (Zeno chattering); shorten the control period or soften the contact")]
    FrictionChattering {
        contact: String,
        time_s: f64,
        switches: u32,
    },
}

/// How far `initial.inconsistent = "project"` moved the initial state.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct InitialAdjustment {
    /// Norm of the change of `ν`.
    pub position_change: f64,
    /// Norm of the change of `ν̇`.
    pub velocity_change: f64,
}

/// Everything that changes during a run.
#[derive(Debug, Clone)]
pub struct Data {
    pub step: u64,
    pub time_ns: u64,
    /// `[ν, ν̇, joint friction work, input work]`, then each contact's friction work when
    /// some contact has Coulomb friction.
    pub state: DVector<f64>,
    /// Each contact's tangential mode (ideal friction: stick, or off when a soft tip is lost).
    pub modes: Vec<ContactMode>,
    pub references: Vec<RollingReference>,
    /// Whether each rigid contact was last seen pulling.
    pub pulling: Vec<bool>,
    /// Whether each finger was last seen with a link inside the object.
    pub link_inside: Vec<bool>,
    pub impact_loss_j: f64,
    pub initial_energy_j: f64,
    /// Last accepted step of the adaptive integrator.
    pub adaptive_step_s: f64,
    pub initial_adjustment: InitialAdjustment,
    /// What `ws` holds about the current state.
    held: Held,
    /// Friction switching bookkeeping (Coulomb contacts only).
    switching: modes::Switching,
    rk4: integrate::Rk4,
    embedded: integrate::Embedded,
    ws: Workspace,
    report: StepReport,
}

/// What the workspace holds about the current state, from least to most.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Held {
    Nothing,
    /// Position kinematics, constraint rows, mass and constraint factors of the current `ν`.
    Factors,
    /// Also rate kinematics and passive forces of the current `ν̇`: only torques are missing.
    Evaluation,
    /// Also the multipliers and friction powers for the current control period's torques.
    Solved,
}

pub struct Plant {
    model: Model,
    solver: SolverSpec,
    data: Data,
}

impl Plant {
    /// Model, solver and initial spec ⇒ a plant at step 0, or why the initial state is impossible.
    pub fn new(model: Model, solver: SolverSpec, initial: &InitialSpec) -> Result<Self, InitError> {
        let mut state = DVector::zeros(state_len(&model));
        fill_initial_state(&model, initial, &mut state)?;
        let mut plant = Self {
            data: Data {
                step: 0,
                time_ns: 0,
                state,
                // Tips start sticking, links and fingers apart (until the initial state says otherwise).
                modes: model
                    .all_contacts()
                    .iter()
                    .map(|c| match c.kind {
                        ContactKind::Tip => ContactMode::Stick,
                        ContactKind::Link { .. } | ContactKind::Finger { .. } => ContactMode::Off,
                    })
                    .collect(),
                references: vec![RollingReference::default(); model.all_contacts().len()],
                pulling: vec![false; model.all_contacts().len()],
                link_inside: vec![false; model.fingers().len()],
                impact_loss_j: 0.0,
                initial_energy_j: 0.0,
                adaptive_step_s: 0.0,
                initial_adjustment: InitialAdjustment::default(),
                held: Held::Nothing,
                switching: modes::Switching::new(&model),
                rk4: integrate::Rk4::default(),
                embedded: integrate::Embedded::default(),
                ws: Workspace::new(&model),
                report: StepReport::default(),
            },
            model,
            solver,
        };
        plant.make_initial_state_consistent(initial.inconsistent)?;
        let zero = vec![0.0; plant.model.joint_count()];
        plant
            .update_report(&zero, Vec::new())
            .map_err(|_| InitError::Singular)?;
        plant.data.initial_energy_j = plant.data.report.energy.total_j;
        plant.data.report.energy.balance_error_j = 0.0;
        Ok(plant)
    }

    pub fn model(&self) -> &Model {
        &self.model
    }

    pub fn data(&self) -> &Data {
        &self.data
    }

    pub fn solver(&self) -> &SolverSpec {
        &self.solver
    }

    /// The report of the current state.
    pub fn report(&self) -> &StepReport {
        &self.data.report
    }

    /// Advances one control period of `dt_ns` with `torques_nm` held ⇒ the new report.
    pub fn step(&mut self, dt_ns: u64, torques_nm: &[f64]) -> Result<&StepReport, StepError> {
        self.check_torques(torques_nm)?;
        let end_ns = period_end_ns(self.data.time_ns, dt_ns)?;
        // The multipliers held were solved for the previous period's torques.
        if self.data.held == Held::Solved {
            self.data.held = Held::Evaluation;
        }
        let mut events = Vec::new();
        self.data.switching.period_start(self.data.time_ns);
        self.settle_modes(torques_nm, &mut events)?;
        self.integrate_period(dt_ns as f64 * 1e-9, torques_nm, &mut events)?;
        self.data.time_ns = end_ns;
        self.data.step += 1;
        self.update_report(torques_nm, events)?;
        Ok(&self.data.report)
    }

    /// Torques ⇒ error unless one finite value per joint.
    fn check_torques(&self, torques_nm: &[f64]) -> Result<(), StepError> {
        let expected = self.model.joint_count();
        if torques_nm.len() != expected {
            return Err(StepError::TorqueLength {
                expected,
                got: torques_nm.len(),
            });
        }
        match torques_nm.iter().position(|t| !t.is_finite()) {
            Some(index) => Err(StepError::NonFiniteTorque {
                index,
                value: torques_nm[index],
            }),
            None => Ok(()),
        }
    }

    /// State, held torques ⇒ state `dt_s` later.
    fn integrate_period(
        &mut self,
        dt_s: f64,
        torques_nm: &[f64],
        events: &mut Vec<PlantEvent>,
    ) -> Result<(), StepError> {
        if let IntegratorSpec::Rk4 { substeps } = self.solver.integrator {
            let h = dt_s / f64::from(substeps.max(1));
            for _ in 0..substeps.max(1) {
                // A friction switch inside the substep splits it at the switch.
                let mut left_s = h;
                while left_s > h * 1e-12 {
                    let y = self.rk4_step(left_s, torques_nm)?;
                    left_s -= self.accept(y, left_s, torques_nm, events)?;
                }
            }
        } else if let Some(spec) = self.solver.integrator.embedded() {
            integrate::adaptive_period(
                &mut AdaptivePeriod {
                    plant: self,
                    torques_nm,
                    events,
                    spec,
                },
                dt_s,
            )?;
        }
        Ok(())
    }

    /// `y` ⇒ one attempt of the embedded pair of `spec` of size `h` (candidate, error norm).
    fn embedded_attempt(
        &mut self,
        spec: integrate::EmbeddedSpec,
        y: &DVector<f64>,
        h: f64,
        torques_nm: &[f64],
    ) -> Result<(DVector<f64>, f64), StepError> {
        let mut embedded = std::mem::take(&mut self.data.embedded);
        let attempt = embedded.attempt(spec, y, h, &mut self.derivative_fn(torques_nm));
        self.data.embedded = embedded;
        attempt
    }

    /// Current state ⇒ the candidate one RK4 step of `h` later (the start is remembered when
    /// a friction switch may have to be located inside the step).
    fn rk4_step(&mut self, h: f64, torques_nm: &[f64]) -> Result<DVector<f64>, StepError> {
        if self.model.switches_modes() {
            self.data.switching.remember_start(&self.data.state);
        }
        let mut y = std::mem::take(&mut self.data.state);
        let mut rk4 = std::mem::take(&mut self.data.rk4);
        let result = rk4.step(&mut y, h, &mut self.derivative_fn(torques_nm));
        self.data.rk4 = rk4;
        if let Err(e) = result {
            self.data.state = y; // a failed step leaves `y` untouched
            return Err(e);
        }
        Ok(y)
    }

    /// `y ⇒ ẏ = [ν̇, ν̈, joint friction power, input power, contact friction powers]` with the
    /// contact modes of the substep start.
    fn derivative_fn<'a>(
        &'a mut self,
        torques_nm: &'a [f64],
    ) -> impl FnMut(&DVector<f64>, &mut DVector<f64>) -> Result<(), StepError> + 'a {
        let model = &self.model;
        let stabilization = self.solver.stabilization;
        let data = &mut self.data;
        let time_ns = data.time_ns;
        // The first evaluation is at the accepted state, of which `ws` usually holds much.
        let mut first = true;
        move |y: &DVector<f64>, dy: &mut DVector<f64>| {
            let n = model.dof();
            let (pos, vel) = (&y.as_slice()[..n], &y.as_slice()[n..2 * n]);
            let (modes, refs) = (&data.modes, &data.references);
            let at_state = std::mem::replace(&mut first, false);
            let held = if at_state { data.held } else { Held::Nothing };
            data.held = Held::Nothing;
            evaluate(
                model,
                &mut data.ws,
                held,
                modes,
                refs,
                stabilization,
                torques_nm,
                pos,
                vel,
            )
            .map_err(|_| failure(time_ns, y.as_slice(), &data.ws))?;
            dynamics::solve_accelerations(model, &mut data.ws);
            if at_state {
                data.held = Held::Solved;
            }
            dy.as_mut_slice()[..n].copy_from_slice(vel);
            dy.as_mut_slice()[n..2 * n].copy_from_slice(data.ws.acceleration.as_slice());
            dy[2 * n] = data.ws.dissipated_power_w;
            dy[2 * n + 1] = data.ws.input_power_w;
            if dy.len() > 2 * n + 2 {
                dy.as_mut_slice()[2 * n + 2..].copy_from_slice(&data.ws.friction_power_w);
            }
            Ok(())
        }
    }

    /// A candidate `h` after the current state ⇒ stored (or, when a friction mode switches
    /// inside the step, the state at the switch with the new modes), factored, contact set
    /// updated (events), projected. Returns the time taken (`h`, or the switch's offset).
    fn accept(
        &mut self,
        next: DVector<f64>,
        h: f64,
        torques_nm: &[f64],
        events: &mut Vec<PlantEvent>,
    ) -> Result<f64, StepError> {
        if next.as_slice().iter().any(|v| !v.is_finite()) {
            return Err(StepError::Diverged {
                time_ns: self.data.time_ns,
            });
        }
        self.data.state = next;
        let time_ns = self.data.time_ns;
        self.factor_at_state()
            .map_err(|_| failure(time_ns, self.data.state.as_slice(), &self.data.ws))?;
        let (taken, projected) = if self.model.switches_modes() {
            self.locate_switches(h, torques_nm, events)?
        } else {
            (h, false)
        };
        let singular = |_| StepError::SingularConstraints { time_ns };
        let (changed, regained) = self.update_contact_set(events);
        if changed {
            self.factor_at_state().map_err(singular)?;
        }
        if regained {
            // Rolling re-established: the mass-weighted velocity projection is the impulsive
            // (perfectly inelastic tangential) impact; its kinetic-energy loss is accounted.
            let before = self.kinetic_energy();
            self.project_velocities().map_err(singular)?;
            let loss = before - self.kinetic_energy();
            self.data.impact_loss_j += loss;
            for e in events.iter_mut() {
                if let PlantEvent::ContactRegained {
                    impact_loss_j,
                    time_ns: t,
                    ..
                } = e
                {
                    if *t == time_ns && *impact_loss_j == 0.0 {
                        *impact_loss_j = loss;
                    }
                }
            }
        }
        if self.solver.stabilization == Stabilization::Projection && !projected {
            self.project_states().map_err(singular)?;
        }
        Ok(taken)
    }

    /// `ν, ν̇` ⇒ both on the enforced rows (positions first: the velocities' rows depend on them).
    fn project_states(&mut self) -> Result<(), dynamics::SingularConstraints> {
        self.project_positions()?;
        self.project_velocities()
    }

    /// Contact kinematics of the current state ⇒ soft contacts lost (δ ≤ 0) or regained
    /// (δ > 0, with a new rolling reference), and sticking finger–finger contacts whose new
    /// pair of bodies slides ([`Self::new_pair_landing`]); returns (set changed, some contact
    /// regained).
    fn update_contact_set(&mut self, events: &mut Vec<PlantEvent>) -> (bool, bool) {
        let (mut changed, mut regained) = (false, false);
        // A settled finger's links stay apart and off; the live list does not change here.
        for i in 0..self.data.ws.live_contacts().len() {
            let c = self.data.ws.live_contacts()[i];
            if !self.contact_set_changes(c) {
                continue;
            }
            let contact = &self.model.all_contacts()[c];
            let pressed = self.data.ws.contacts[c].deformation_m > 0.0;
            if pressed && contact.other_finger().is_some() && self.data.modes[c].is_stick() {
                match self.new_pair_landing(c) {
                    None => {}
                    Some(ContactMode::Stick) => (changed, regained) = (true, true),
                    Some(mode) => (changed, self.data.modes[c]) = (true, mode),
                }
                continue;
            }
            changed = true;
            let finger = self.model.fingers()[contact.finger].name.clone();
            let time_ns = self.data.switching.event_time_ns();
            if pressed {
                let ws = &self.data.ws;
                self.data.references[c] =
                    contact::rolling_reference(contact, &ws.fingers[contact.finger], &ws.object, &ws.contacts[c]);
                self.data.modes[c] = match contact.friction {
                    // Rolling re-established by an impulse (a perfectly inelastic tangential impact).
                    Friction::Ideal => {
                        regained = true;
                        ContactMode::Stick
                    }
                    // At touch-down `f = 0`: a soft tip with a tangential velocity lands sliding.
                    Friction::Coulomb { .. } => {
                        let n = self.model.dof();
                        let velocity = &self.data.state.as_slice()[n..2 * n];
                        let rate = dynamics::contact_row_rate(&self.model, contact, &ws.contacts[c].rolling, velocity);
                        ContactMode::Slip {
                            direction: friction::sign(rate),
                            normal_sign: 1.0,
                        }
                    }
                };
                // Two fingers touching or leaving are seen in their clearance, as before they had
                // friction: no event.
                events.extend(match contact.kind {
                    ContactKind::Tip => Some(PlantEvent::ContactRegained {
                        finger,
                        time_ns,
                        impact_loss_j: 0.0,
                    }),
                    ContactKind::Link { link, .. } => Some(PlantEvent::LinkContactStarted {
                        finger,
                        link,
                        time_ns,
                        along_link_m: ws.contacts[c].along_link_m,
                    }),
                    ContactKind::Finger { .. } => None,
                });
            } else {
                self.data.modes[c] = ContactMode::Off;
                events.extend(match contact.kind {
                    ContactKind::Tip => Some(PlantEvent::ContactLost { finger, time_ns }),
                    ContactKind::Link { link, .. } => Some(PlantEvent::LinkContactEnded { finger, link, time_ns }),
                    ContactKind::Finger { .. } => None,
                });
            }
        }
        (changed, regained)
    }

    /// Contact kinematics of the current state ⇒ whether soft contact `c` starts or stops
    /// pressing here, or is a sticking finger–finger contact whose new pair of bodies slides.
    fn contact_set_changes(&self, c: usize) -> bool {
        let contact = &self.model.all_contacts()[c];
        if !matches!(contact.law, ContactLaw::Soft { .. }) {
            return false;
        }
        let pressed = self.data.ws.contacts[c].deformation_m > 0.0;
        if pressed && contact.other_finger().is_some() && self.data.modes[c].is_stick() {
            return self.new_pair_landing(c).is_some();
        }
        (self.data.modes[c] != ContactMode::Off) != pressed
    }

    /// A sticking finger–finger contact `c` at an accepted state ⇒ `None` unless its material
    /// points slide (`|v_t|` above round-off, which a sticking row leaves only where the nearest
    /// pair of bodies changed inside the step, `finger_contact.rs`); then the new pair lands as
    /// a touch does: sliding the way it slides (Coulomb), or `Stick` by a perfectly inelastic
    /// tangential impact (ideal: the caller projects the velocities and counts the loss).
    fn new_pair_landing(&self, c: usize) -> Option<ContactMode> {
        let contact = &self.model.all_contacts()[c];
        let n = self.model.dof();
        let velocity = &self.data.state.as_slice()[n..2 * n];
        let rate = dynamics::contact_row_rate(&self.model, contact, &self.data.ws.contacts[c].rolling, velocity);
        if rate.abs() <= NEW_PAIR_SLIP_M_PER_S {
            return None;
        }
        Some(match contact.friction {
            Friction::Ideal => ContactMode::Stick,
            Friction::Coulomb { .. } => ContactMode::Slip {
                direction: friction::sign(rate),
                normal_sign: 1.0,
            },
        })
    }

    /// Kinetic energy of the current state (needs the mass factored at this position).
    fn kinetic_energy(&self) -> f64 {
        let n = self.model.dof();
        dynamics::kinetic_energy_j(&self.model, &self.data.ws, &self.data.state.as_slice()[n..2 * n])
    }

    /// Current position ⇒ position kinematics, factored mass matrix and constraint rows.
    fn factor_at_state(&mut self) -> Result<(), dynamics::SingularConstraints> {
        let n = self.model.dof();
        let s = self.data.state.as_slice();
        let ws = &mut self.data.ws;
        dynamics::update_position_kinematics(&self.model, &s[..n], &s[n..2 * n], ws);
        dynamics::factor_mass(&self.model, ws)?;
        dynamics::update_rows(&self.model, &self.data.modes, ws);
        dynamics::factor_constraints(&self.model, ws)?;
        self.data.held = Held::Factors;
        Ok(())
    }

    /// `ν` ⇒ `ν` on the holonomic constraints (mass-weighted Gauss–Newton; non-holonomic rows
    /// are held at zero change); returns the residual.
    fn project_positions(&mut self) -> Result<f64, dynamics::SingularConstraints> {
        let n = self.model.dof();
        let any_holonomic = |model: &Model, modes: &[ContactMode]| {
            model
                .all_contacts()
                .iter()
                .zip(modes)
                .any(|(c, m)| matches!(c.law, ContactLaw::Rigid) || (m.is_stick() && c.rolling_is_holonomic()))
        };
        if !any_holonomic(&self.model, &self.data.modes) {
            return Ok(0.0);
        }
        let mut residual = 0.0;
        for _ in 0..PROJECTION_ITERATIONS {
            if self.data.held == Held::Nothing {
                self.factor_at_state()?;
            }
            residual = dynamics::load_row_positions(&self.model, &mut self.data.ws, &self.data.references);
            if residual <= PROJECTION_TOLERANCE_M {
                break;
            }
            dynamics::subtract_correction(&mut self.data.ws, &mut self.data.state.as_mut_slice()[..n]);
            self.data.held = Held::Nothing;
        }
        if self.data.held == Held::Nothing {
            self.factor_at_state()?;
        }
        Ok(residual)
    }

    /// `ν̇` ⇒ `ν̇` satisfying every enforced row (mass-weighted, i.e. the impulsive solution).
    fn project_velocities(&mut self) -> Result<(), dynamics::SingularConstraints> {
        if self.data.held == Held::Nothing {
            self.factor_at_state()?;
        }
        let n = self.model.dof();
        let velocity = &mut self.data.state.as_mut_slice()[n..2 * n];
        dynamics::load_row_rates(&mut self.data.ws, velocity);
        dynamics::subtract_correction(&mut self.data.ws, velocity);
        self.data.held = Held::Factors;
        Ok(())
    }

    /// Initial state ⇒ consistent with the contacts (checked, or projected when allowed), and
    /// rolling references taken from it.
    fn make_initial_state_consistent(&mut self, policy: InconsistentInitial) -> Result<(), InitError> {
        let n = self.model.dof();
        let before = self.data.state.clone();
        {
            let s = self.data.state.as_slice();
            dynamics::update_kinematics(&self.model, &s[..n], &s[n..2 * n], &mut self.data.ws);
        }
        for (c, contact) in self.model.all_contacts().iter().enumerate() {
            let finger = self.model.fingers()[contact.finger].name.clone();
            let deformation_m = self.data.ws.contacts[c].deformation_m;
            if let ContactKind::Finger { .. } = contact.kind {
                if deformation_m > 0.0 {
                    self.data.modes[c] = ContactMode::Stick;
                }
                continue;
            }
            if let ContactKind::Link { link, .. } = contact.kind {
                if contact.is_unilateral_rigid()
                    && deformation_m > INITIAL_POSITION_TOLERANCE_M
                    && policy == InconsistentInitial::Error
                {
                    return Err(InitError::LinkInsideObject {
                        finger,
                        link,
                        depth_m: deformation_m,
                    });
                }
                if deformation_m > 0.0 {
                    self.data.modes[c] = ContactMode::Stick;
                }
                continue;
            }
            match contact.law {
                ContactLaw::Soft { .. } if deformation_m <= 0.0 => {
                    return Err(InitError::NoDeformation { finger, deformation_m })
                }
                ContactLaw::Rigid
                    if deformation_m.abs() > INITIAL_POSITION_TOLERANCE_M && policy == InconsistentInitial::Error =>
                {
                    return Err(InitError::OffSurface {
                        finger,
                        gap_m: -deformation_m,
                    })
                }
                _ => {}
            }
        }
        // Rolling references must exist before projecting (rolling rows are then zero).
        self.take_rolling_references();
        let residual = self.project_positions().map_err(|_| InitError::Singular)?;
        if residual > INITIAL_POSITION_TOLERANCE_M * 1e-3 {
            return Err(InitError::ProjectionFailed { residual_m: residual });
        }
        self.take_rolling_references();
        self.start_sliding_contacts();
        let velocity_violation = {
            let s = self.data.state.as_slice();
            dynamics::update_kinematics(&self.model, &s[..n], &s[n..2 * n], &mut self.data.ws);
            dynamics::update_rows(&self.model, &self.data.modes, &mut self.data.ws);
            dynamics::load_row_rates(&mut self.data.ws, &s[n..2 * n])
        };
        if velocity_violation > INITIAL_VELOCITY_TOLERANCE_M_PER_S && policy == InconsistentInitial::Error {
            return Err(InitError::InconsistentVelocity {
                velocity_m_per_s: velocity_violation,
            });
        }
        self.project_velocities().map_err(|_| InitError::Singular)?;
        self.data.initial_adjustment = InitialAdjustment {
            position_change: (self.data.state.rows(0, n) - before.rows(0, n)).norm(),
            velocity_change: (self.data.state.rows(n, n) - before.rows(n, n)).norm(),
        };
        Ok(())
    }

    /// Initial velocities ⇒ Coulomb contacts whose material points slide start in slip (the
    /// others stick; an ideal contact's sliding is an inconsistent initial state).
    fn start_sliding_contacts(&mut self) {
        let n = self.model.dof();
        let velocity = &self.data.state.as_slice()[n..2 * n];
        for (c, contact) in self.model.all_contacts().iter().enumerate() {
            if matches!(contact.friction, Friction::Ideal) || self.data.modes[c] == ContactMode::Off {
                continue;
            }
            let row = &self.data.ws.contacts[c].rolling;
            let rate = dynamics::contact_row_rate(&self.model, contact, row, velocity);
            if rate.abs() > INITIAL_VELOCITY_TOLERANCE_M_PER_S {
                self.data.modes[c] = ContactMode::Slip {
                    direction: friction::sign(rate),
                    normal_sign: 1.0,
                };
            }
        }
    }

    fn take_rolling_references(&mut self) {
        let n = self.model.dof();
        let s = self.data.state.as_slice();
        dynamics::update_kinematics(&self.model, &s[..n], &s[n..2 * n], &mut self.data.ws);
        let ws = &self.data.ws;
        for (c, contact) in self.model.all_contacts().iter().enumerate() {
            self.data.references[c] =
                contact::rolling_reference(contact, &ws.fingers[contact.finger], &ws.object, &ws.contacts[c]);
        }
    }

    /// Current state (factored), torques ⇒ the evaluation held in `ws`.
    fn evaluate_here(&mut self, torques_nm: &[f64]) -> Result<(), StepError> {
        let n = self.model.dof();
        let (model, data) = (&self.model, &mut self.data);
        let s = data.state.as_slice();
        let time_ns = data.time_ns;
        evaluate(
            model,
            &mut data.ws,
            data.held,
            &data.modes,
            &data.references,
            self.solver.stabilization,
            torques_nm,
            &s[..n],
            &s[n..2 * n],
        )
        .map_err(|_| failure(time_ns, s, &data.ws))?;
        data.held = Held::Solved;
        Ok(())
    }

    /// Final state and held torques ⇒ the report (forces are those at the end of the period).
    fn update_report(&mut self, torques_nm: &[f64], mut events: Vec<PlantEvent>) -> Result<(), StepError> {
        // The projection usually left the factors of this position: only velocity terms change.
        self.evaluate_here(torques_nm)?;
        let model = &self.model;
        let n = model.dof();
        let time_ns = self.data.time_ns;
        let data = &mut self.data;
        let s = data.state.as_slice();
        let (pos, vel) = (&s[..n], &s[n..2 * n]);

        let report = &mut data.report;
        // Reuse the report's buffers: a step allocates nothing here unless an event occurs.
        if report.contacts.len() != model.all_contacts().len() {
            report.contacts = model
                .all_contacts()
                .iter()
                .map(|c| ContactReport {
                    finger: model.fingers()[c.finger].name.clone(),
                    link: match c.kind {
                        ContactKind::Tip | ContactKind::Finger { .. } => None,
                        ContactKind::Link { link, .. } => Some(link),
                    },
                    other_finger: c.other_finger().map(|o| model.fingers()[o].name.clone()),
                    ..ContactReport::default()
                })
                .collect();
        }
        // Apart links and fingers were only bounded during the evaluation: the report has exact gaps.
        dynamics::complete_geometry(model, &mut data.ws);
        let ws = &data.ws;
        let mut residuals = ResidualReport::default();
        for (c, contact) in model.all_contacts().iter().enumerate() {
            let k = &ws.contacts[c];
            // A soft contact that does not press has no rows and no forces (most links).
            let pressless =
                data.modes[c] == ContactMode::Off && dynamics::soft_normal_force_n(contact.law, k.deformation_m) == 0.0;
            let (normal_force_n, tangential_force_n) = if pressless {
                (0.0, 0.0)
            } else {
                dynamics::contact_forces(model, ws, &data.modes, c)
            };
            for (i, row) in ws.rows.iter().enumerate().filter(|(_, r)| !pressless && r.contact == c) {
                let rate = dynamics::row_rate(ws, i, vel);
                residuals.velocity_max_m_per_s = residuals.velocity_max_m_per_s.max(rate.abs());
                if dynamics::row_is_holonomic(model, row) {
                    let position = dynamics::row_position(model, ws, &data.references, row);
                    residuals.position_max_m = residuals.position_max_m.max(position.abs());
                }
            }
            if data.modes[c].is_stick() {
                residuals.no_slip_max_m_per_s = residuals.no_slip_max_m_per_s.max(k.slip_velocity_m_per_s.abs());
            }
            if matches!(contact.law, ContactLaw::Rigid) {
                let finger = model.fingers()[contact.finger].name.clone();
                let pulling = normal_force_n < 0.0;
                if pulling != data.pulling[c] {
                    data.pulling[c] = pulling;
                    events.push(if pulling {
                        PlantEvent::ContactPulling {
                            finger: finger.clone(),
                            time_ns,
                            normal_force_n,
                        }
                    } else {
                        PlantEvent::ContactPushing {
                            finger: finger.clone(),
                            time_ns,
                            normal_force_n,
                        }
                    });
                }
            }
            let friction_cone_ratio = if tangential_force_n == 0.0 {
                0.0
            } else if normal_force_n > 0.0 {
                tangential_force_n.abs() / (contact.friction_coefficient * normal_force_n)
            } else {
                f64::INFINITY
            };
            let out = &mut report.contacts[c];
            out.in_contact = data.modes[c] != ContactMode::Off;
            out.along_link_m = k.along_link_m;
            out.mode = data.modes[c].report();
            out.friction_work_j = data.state.get(2 * n + 2 + c).copied().unwrap_or(0.0);
            out.normal_force_n = normal_force_n;
            out.tangential_force_n = tangential_force_n;
            out.deformation_m = k.deformation_m;
            out.distance_m = k.distance_m;
            out.contact_point_in_world_m = k.contact_point_in_world.into();
            out.normal_in_world = k.normal_in_world.into();
            out.friction_cone_ratio = friction_cone_ratio;
            out.slip_velocity_m_per_s = k.slip_velocity_m_per_s;
        }

        let kinetic_j = dynamics::kinetic_energy_j(model, ws, vel);
        let gravity_j = dynamics::gravity_energy_j(model, ws);
        let elastic_j = dynamics::elastic_energy_j(model, ws);
        let total_j = kinetic_j + gravity_j + elastic_j;
        let dissipated_j = s[2 * n];
        let input_work_j = s[2 * n + 1];
        let contact_friction_j: f64 = s[2 * n + 2..].iter().sum();
        let energy = EnergyReport {
            kinetic_j,
            gravity_j,
            elastic_j,
            total_j,
            dissipated_j,
            input_work_j,
            impact_loss_j: data.impact_loss_j,
            contact_friction_j,
            balance_error_j: total_j
                - (data.initial_energy_j + input_work_j - dissipated_j - data.impact_loss_j - contact_friction_j),
        };
        let object = (model.object().dof() > 0).then(|| ObjectReport {
            position_m: ws.object.position_in_world.into(),
            angle_rad: ws.object.angle_rad,
            velocity_m_per_s: ws.object.velocity_in_world.into(),
            angular_velocity_rad_per_s: ws.object.angular_velocity_rad_per_s,
        });
        report.step = data.step;
        report.time_ns = time_ns;
        report.q_rad.clear();
        report.q_rad.extend_from_slice(&pos[..model.joint_count()]);
        report.qdot_rad_per_s.clear();
        report.qdot_rad_per_s.extend_from_slice(&vel[..model.joint_count()]);
        report.object = object;
        report.tips.clear();
        let outline = ObjectOutline::from_model(model.object(), &ws.object);
        // A link with a contact has its axis gap already (exact for the report, above).
        let clearance = |f: usize, k: &crate::kinematics::FingerKinematics| match &outline {
            Some(outline) => (0..k.dof())
                .map(|j| match model.link_contact(f, j) {
                    Some(c) => ws.contacts[c].link_axis_gap_m,
                    None => {
                        let (a, b) = collision::link_segment_in_world(k, j);
                        outline.capsule_proximity(a, b, 0.0).axis_gap_m
                    }
                })
                .fold(f64::INFINITY, f64::min),
            None => f64::INFINITY,
        };
        let touching = |f: usize| {
            ws.finger_touches
                .iter()
                .filter(move |t| t.finger_a == f || t.finger_b == f)
        };
        report
            .tips
            .extend(ws.fingers.iter().enumerate().map(|(f, k)| TipReport {
                tip_center_in_world_m: k.tip_center_in_world.into(),
                tip_angle_rad: k.tip_angle_rad(),
                link_clearance_m: clearance(f, k),
                finger_clearance_m: touching(f).map(|t| t.pair.gap_m).fold(f64::INFINITY, f64::min),
                finger_force_n: touching(f).map(|t| t.normal_force_n).sum(),
            }));
        for (f, tip) in report.tips.iter().enumerate() {
            let inside = tip.link_clearance_m < 0.0;
            if inside != data.link_inside[f] {
                data.link_inside[f] = inside;
                let finger = model.fingers()[f].name.clone();
                events.push(if inside {
                    PlantEvent::LinkInsideObject {
                        finger,
                        time_ns,
                        link_clearance_m: tip.link_clearance_m,
                    }
                } else {
                    PlantEvent::LinkClear { finger, time_ns }
                });
            }
        }
        report.energy = energy;
        report.residuals = residuals;
        report.events = events;
        Ok(())
    }
}

/// A failed factorisation ⇒ `Diverged` when the state or the system it produced is not
/// finite (the integration blew up), else `SingularConstraints` (dependent contact rows).
fn failure(time_ns: u64, state: &[f64], ws: &Workspace) -> StepError {
    let finite = state
        .iter()
        .chain(ws.passive_force.iter())
        .chain(ws.jacobian_transpose.iter())
        .all(|v| v.is_finite());
    if finite {
        StepError::SingularConstraints { time_ns }
    } else {
        StepError::Diverged { time_ns }
    }
}

/// State, torques, contact modes and what `ws` already `held` of this state ⇒ the multipliers
/// (constraint forces) in `ws`, which then holds the whole evaluation of this state but the
/// accelerations ([`dynamics::solve_accelerations`], not needed by the report).
#[allow(clippy::too_many_arguments)]
fn evaluate(
    model: &Model,
    ws: &mut Workspace,
    held: Held,
    modes: &[ContactMode],
    references: &[RollingReference],
    stabilization: Stabilization,
    torques_nm: &[f64],
    position: &[f64],
    velocity: &[f64],
) -> Result<(), dynamics::SingularConstraints> {
    match held {
        Held::Nothing => {
            dynamics::update_kinematics(model, position, velocity, ws);
            dynamics::factor_mass(model, ws)?;
            dynamics::update_passive_forces(model, modes, velocity, ws);
            dynamics::update_rows(model, modes, ws);
            dynamics::factor_constraints(model, ws)?;
        }
        Held::Factors => {
            dynamics::update_rate_kinematics(model, position, velocity, ws);
            dynamics::update_passive_forces(model, modes, velocity, ws);
        }
        Held::Evaluation => {}
        Held::Solved => return Ok(()),
    }
    dynamics::apply_torques(model, torques_nm, velocity, ws);
    dynamics::solve_multipliers(model, ws, velocity, stabilization, references);
    if model.has_coulomb_friction() {
        dynamics::update_friction_power(model, modes, velocity, ws);
    }
    Ok(())
}

/// `[ν, ν̇, joint friction work, input work]`, and one friction work per contact when some
/// contact has Coulomb friction (ideal models keep the papers' state, and so their steps).
fn state_len(model: &Model) -> usize {
    let friction = if model.has_coulomb_friction() {
        model.all_contacts().len()
    } else {
        0
    };
    2 * model.dof() + 2 + friction
}

impl InitialSpec {
    /// The initial joint angles in radians, one list per finger (`q_rad`, or `q_deg`
    /// converted), as the plant starts from them.
    pub fn joint_angles_rad(&self) -> Result<Vec<Vec<f64>>, InitError> {
        match (&self.q_rad, &self.q_deg) {
            (Some(_), Some(_)) => Err(InitError::RadAndDeg {
                rad: "q_rad",
                deg: "q_deg",
            }),
            (Some(q), None) => Ok(q.clone()),
            (None, Some(q)) => Ok(q.iter().map(|f| f.iter().map(|v| v.to_radians()).collect()).collect()),
            (None, None) => Err(InitError::MissingJointAngles),
        }
    }
}

/// Initial spec ⇒ `[ν, ν̇, 0, …]`, checking counts and units.
fn fill_initial_state(model: &Model, initial: &InitialSpec, state: &mut DVector<f64>) -> Result<(), InitError> {
    let n = model.dof();
    let q = initial.joint_angles_rad()?;
    let key = if initial.q_rad.is_some() { "q_rad" } else { "q_deg" };
    write_joint_lists(model, &q, key, state, 0)?;
    if let Some(qd) = &initial.qdot_rad_per_s {
        write_joint_lists(model, qd, "qdot_rad_per_s", state, n)?;
    }
    let angle = match (initial.object_angle_rad, initial.object_angle_deg) {
        (Some(_), Some(_)) => {
            return Err(InitError::RadAndDeg {
                rad: "object_angle_rad",
                deg: "object_angle_deg",
            })
        }
        (Some(a), None) => a,
        (None, Some(a)) => a.to_radians(),
        (None, None) => 0.0,
    };
    let o = model.joint_count();
    let omega = initial.object_angular_velocity_rad_per_s.unwrap_or(0.0);
    let values = [("object_angle", angle), ("object_angular_velocity_rad_per_s", omega)];
    for (key, value) in values {
        if !value.is_finite() {
            return Err(InitError::NotFinite {
                key: key.to_string(),
                value,
            });
        }
    }
    match model.object().dof() {
        0 => {}
        1 => {
            state[o] = angle;
            state[n + o] = omega;
        }
        _ => {
            let p = initial.object_position_m.ok_or(InitError::MissingObjectPosition)?;
            let v = initial.object_velocity_m_per_s.unwrap_or([0.0, 0.0]);
            for (key, value) in [("object_position_m", p), ("object_velocity_m_per_s", v)] {
                if let Some(bad) = value.iter().find(|x| !x.is_finite()) {
                    return Err(InitError::NotFinite {
                        key: key.to_string(),
                        value: *bad,
                    });
                }
            }
            state[o] = p[0];
            state[o + 1] = p[1];
            state[o + 2] = angle;
            state[n + o] = v[0];
            state[n + o + 1] = v[1];
            state[n + o + 2] = omega;
        }
    }
    Ok(())
}

/// One control period of the planar plant under an embedded pair.
struct AdaptivePeriod<'a> {
    plant: &'a mut Plant,
    torques_nm: &'a [f64],
    events: &'a mut Vec<PlantEvent>,
    spec: integrate::EmbeddedSpec,
}

impl integrate::AdaptiveSystem for AdaptivePeriod<'_> {
    type Error = StepError;

    fn pair(&self) -> integrate::Pair {
        self.spec.pair
    }

    fn attempt(&mut self, h: f64) -> Result<(DVector<f64>, f64), StepError> {
        if self.plant.model.switches_modes() {
            self.plant.data.switching.remember_start(&self.plant.data.state);
        }
        let y = self.plant.data.state.clone();
        self.plant.embedded_attempt(self.spec, &y, h, self.torques_nm)
    }

    fn accept(&mut self, next: DVector<f64>, h: f64) -> Result<f64, StepError> {
        self.plant.accept(next, h, self.torques_nm, self.events)
    }

    fn step_s(&mut self) -> &mut f64 {
        &mut self.plant.data.adaptive_step_s
    }

    fn underflow(&self, step_s: f64) -> StepError {
        StepError::StepSizeUnderflow {
            time_ns: self.plant.data.time_ns,
            step_s,
        }
    }
}

fn write_joint_lists(
    model: &Model,
    lists: &[Vec<f64>],
    key: &'static str,
    state: &mut DVector<f64>,
    offset: usize,
) -> Result<(), InitError> {
    if lists.len() != model.fingers().len() {
        return Err(InitError::FingerCount {
            expected: model.fingers().len(),
            got: lists.len(),
        });
    }
    for (i, (finger, values)) in model.fingers().iter().zip(lists).enumerate() {
        if values.len() != finger.dof() {
            return Err(InitError::JointCount {
                key,
                finger_index: i,
                finger: finger.name.clone(),
                expected: finger.dof(),
                got: values.len(),
            });
        }
        for (j, v) in values.iter().enumerate() {
            if !v.is_finite() {
                return Err(InitError::NotFinite {
                    key: format!("{key}[{i}][{j}]"),
                    value: *v,
                });
            }
            state[offset + finger.first_dof + j] = *v;
        }
    }
    Ok(())
}

/// The end of a control period of `dt_ns` from `time_ns`, or why there is none.
pub(crate) fn period_end_ns(time_ns: u64, dt_ns: u64) -> Result<u64, StepError> {
    if dt_ns == 0 {
        return Err(StepError::ZeroPeriod);
    }
    time_ns
        .checked_add(dt_ns)
        .ok_or(StepError::TimeOverflow { time_ns, dt_ns })
}
