//! The 3-D plant: a validated [`Model`] and its [`Data`], advanced one control period at a time.
//!
//! [`Plant::step`] reads as its stages:
//! 1. `check_torques`    — torques ⇒ error unless one finite value per joint;
//! 2. `integrate_period` — state, held torques ⇒ state one period later (RK4 substeps or
//!    Dormand–Prince steps, each accepted one followed by `accept`: unit quaternion, positions
//!    onto `δ = 0`, velocities onto all rows);
//! 3. `update_report`    — final state ⇒ forces, η, energies, residuals, events.
//!
//! State vector `y = [θ, p_O, q_O (w, x, y, z), θ̇, v_O, ω_O, input work]`.

use nalgebra::{DMatrix, DVector, Quaternion, UnitQuaternion, Vector3, Vector4};
use thiserror::Error;

use super::dynamics::{self, Singular, Workspace};
use super::model::{Contact, Model};
use super::report::{ContactReport, EnergyReport, Event, ObjectReport, ResidualReport, StepReport};
use super::spec::{InconsistentInitial, InitialSpec, IntegratorSpec};
use crate::integrate;
use crate::simulation::{InitialAdjustment, StepError};

/// Beyond these an initial state is called inconsistent.
const INITIAL_POSITION_TOLERANCE_M: f64 = 1e-9;
const INITIAL_VELOCITY_TOLERANCE: f64 = 1e-9;
/// Position projection stops below this `|δ|` (or after `PROJECTION_ITERATIONS`).
const PROJECTION_TOLERANCE_M: f64 = 1e-15;
const PROJECTION_ITERATIONS: usize = 4;

#[derive(Debug, Clone, PartialEq, Error)]
pub enum InitError {
    #[error("initial.{key}: {got} joint lists given, the model has {expected} fingers")]
    FingerCount {
        key: &'static str,
        expected: usize,
        got: usize,
    },
    #[error("initial.{key}[{finger_index}] (finger {finger:?}): {got} values given, the finger has {expected} joints")]
    JointCount {
        key: &'static str,
        finger_index: usize,
        finger: String,
        expected: usize,
        got: usize,
    },
    #[error("initial.{key} = {value}: must be finite")]
    NotFinite { key: String, value: f64 },
    #[error("initial.object_orientation_wxyz = {value:?}: a quaternion needs a non-zero norm")]
    ZeroQuaternion { value: [f64; 4] },
    #[error(
        "finger {finger:?}: the tip is not on the object (gap {gap_m:.6e} m between tip and surface); \
         fix the initial state or set initial.inconsistent = \"project\""
    )]
    OffSurface { finger: String, gap_m: f64 },
    #[error(
        "the initial velocity violates the contact constraints by {violation:.3e} (m/s or rad/s); \
         fix it or set initial.inconsistent = \"project\""
    )]
    InconsistentVelocity { violation: f64 },
    #[error("the initial contact constraints are dependent (singular grasp)")]
    Singular,
    #[error("projecting the initial state onto the constraints did not converge (residual {residual_m:.3e} m)")]
    ProjectionFailed { residual_m: f64 },
}

/// Everything that changes during a run.
#[derive(Debug, Clone)]
pub struct Data {
    pub step: u64,
    pub time_ns: u64,
    pub state: DVector<f64>,
    /// Whether each contact was last seen pulling.
    pub pulling: Vec<bool>,
    pub initial_energy_j: f64,
    /// Last accepted step of the adaptive integrator.
    pub adaptive_step_s: f64,
    pub initial_adjustment: InitialAdjustment,
    rk4: integrate::Rk4,
    embedded: integrate::Embedded,
    ws: Workspace,
    report: StepReport,
}

pub struct Plant {
    model: Model,
    integrator: IntegratorSpec,
    data: Data,
}

impl Plant {
    /// Model, integrator and initial spec ⇒ a plant at step 0, or why the initial state is impossible.
    pub fn new(model: Model, integrator: IntegratorSpec, initial: &InitialSpec) -> Result<Self, InitError> {
        let state = initial_state(&model, initial)?;
        let mut plant = Self {
            data: Data {
                step: 0,
                time_ns: 0,
                state,
                pulling: vec![false; model.contacts().len()],
                initial_energy_j: 0.0,
                adaptive_step_s: 0.0,
                initial_adjustment: InitialAdjustment::default(),
                rk4: integrate::Rk4::default(),
                embedded: integrate::Embedded::default(),
                ws: Workspace::new(&model),
                report: StepReport::default(),
            },
            model,
            integrator,
        };
        plant.make_initial_state_consistent(initial.inconsistent)?;
        let zero = vec![0.0; plant.model.joint_count()];
        plant.update_report(&zero).map_err(|_| InitError::Singular)?;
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

    /// Kinematics, rows and solution of the last evaluation (the reported state).
    pub fn workspace(&self) -> &Workspace {
        &self.data.ws
    }

    pub fn report(&self) -> &StepReport {
        &self.data.report
    }

    /// Advances one control period of `dt_ns` with `torques_nm` held ⇒ the new report.
    pub fn step(&mut self, dt_ns: u64, torques_nm: &[f64]) -> Result<&StepReport, StepError> {
        self.check_torques(torques_nm)?;
        let end_ns = crate::simulation::period_end_ns(self.data.time_ns, dt_ns)?;
        self.integrate_period(dt_ns as f64 * 1e-9, torques_nm)?;
        self.data.time_ns = end_ns;
        self.data.step += 1;
        let time_ns = self.data.time_ns;
        self.update_report(torques_nm)
            .map_err(|_| StepError::SingularConstraints { time_ns })?;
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
    fn integrate_period(&mut self, dt_s: f64, torques_nm: &[f64]) -> Result<(), StepError> {
        let time_ns = self.data.time_ns;
        let model = &self.model;
        let data = &mut self.data;
        if let IntegratorSpec::Rk4 { substeps } = self.integrator {
            let h = dt_s / f64::from(substeps.max(1));
            for _ in 0..substeps.max(1) {
                let mut y = data.state.clone();
                let ws = &mut data.ws;
                data.rk4.step(&mut y, h, &mut |y, dy| {
                    derivative(model, ws, torques_nm, y, dy, time_ns)
                })?;
                accept(model, ws, &mut y, time_ns)?;
                data.state = y;
            }
        } else if let Some(spec) = self.integrator.embedded() {
            integrate::adaptive_period(
                &mut AdaptivePeriod {
                    model,
                    data,
                    torques_nm,
                    time_ns,
                    spec,
                },
                dt_s,
            )?;
        }
        Ok(())
    }

    /// Initial state ⇒ on the constraints (checked, or projected when allowed).
    fn make_initial_state_consistent(&mut self, policy: InconsistentInitial) -> Result<(), InitError> {
        let before = self.data.state.clone();
        let (model, ws, y) = (&self.model, &mut self.data.ws, &mut self.data.state);
        let (np, nv) = (model.position_len(), model.velocity_dof());
        refresh(model, ws, y).map_err(|_| InitError::Singular)?;
        if policy == InconsistentInitial::Error {
            for (contact, kin) in model.contacts().iter().zip(&ws.contacts) {
                if kin.penetration_m.abs() > INITIAL_POSITION_TOLERANCE_M {
                    return Err(InitError::OffSurface {
                        finger: model.fingers()[contact.finger].name.clone(),
                        gap_m: -kin.penetration_m,
                    });
                }
            }
        }
        let residual = project_positions(model, ws, y).map_err(|_| InitError::Singular)?;
        if residual > INITIAL_POSITION_TOLERANCE_M * 1e-3 {
            return Err(InitError::ProjectionFailed { residual_m: residual });
        }
        let violation = (&ws.jacobian * y.rows(np, nv)).amax();
        if violation > INITIAL_VELOCITY_TOLERANCE && policy == InconsistentInitial::Error {
            return Err(InitError::InconsistentVelocity { violation });
        }
        project_velocities(model, ws, y).map_err(|_| InitError::Singular)?;
        self.data.initial_adjustment = InitialAdjustment {
            position_change: (y.rows(0, np) - before.rows(0, np)).norm(),
            velocity_change: (y.rows(np, nv) - before.rows(np, nv)).norm(),
        };
        Ok(())
    }

    /// Final state and held torques ⇒ the report (forces are those at the end of the period).
    fn update_report(&mut self, torques_nm: &[f64]) -> Result<(), Singular> {
        let model = &self.model;
        let (np, nv) = (model.position_len(), model.velocity_dof());
        let m = model.joint_count();
        let data = &mut self.data;
        let time_ns = data.time_ns;
        let mut dy = DVector::zeros(data.state.len());
        evaluate(model, &mut data.ws, torques_nm, &data.state, &mut dy)?;
        let ws = &data.ws;
        let s = data.state.as_slice();
        let (pos, vel) = (&s[..np], &s[np..np + nv]);
        let rates = &ws.jacobian * DVector::from_column_slice(vel);

        let mut residuals = ResidualReport {
            velocity_max_m_or_rad_per_s: rates.amax(),
            ..ResidualReport::default()
        };
        let mut contacts = Vec::with_capacity(model.contacts().len());
        let mut events = Vec::new();
        for (c, (contact, kin)) in model.contacts().iter().zip(&ws.contacts).enumerate() {
            let finger = model.fingers()[contact.finger].name.clone();
            let force = kin.contact_force(&ws.contact_multipliers(c));
            let normal_force_n = force[2];
            let friction_cone_ratio = soft_finger_cone_ratio(contact, &force);
            let pulling = normal_force_n < 0.0;
            if pulling != data.pulling[c] {
                data.pulling[c] = pulling;
                let finger = finger.clone();
                events.push(if pulling {
                    Event::ContactPulling {
                        finger,
                        time_ns,
                        normal_force_n,
                    }
                } else {
                    Event::ContactPushing {
                        finger,
                        time_ns,
                        normal_force_n,
                    }
                });
            }
            residuals.position_max_m = residuals.position_max_m.max(kin.penetration_m.abs());
            residuals.no_slip_max_m_per_s = residuals
                .no_slip_max_m_per_s
                .max(kin.slip_velocity_in_world_m_per_s.norm());
            residuals.no_spin_max_rad_per_s = residuals.no_spin_max_rad_per_s.max(kin.spin_rate_rad_per_s.abs());
            let eta = &kin.eta;
            contacts.push(ContactReport {
                finger,
                normal_force_n,
                tangential_force_n: [force.x, force.y],
                contact_frame_x_in_world: kin.tip_frame_in_world.column(0).into(),
                spin_moment_nm: force[3],
                friction_cone_ratio,
                contact_point_in_world_m: kin.contact_point_in_world_m.into(),
                normal_in_world: kin.normal_in_world.into(),
                eta_rad: [
                    eta.tip_rad.x,
                    eta.tip_rad.y,
                    eta.object_rad.x,
                    eta.object_rad.y,
                    eta.psi_rad,
                ],
                penetration_m: kin.penetration_m,
            });
        }
        let kinetic_j = dynamics::kinetic_energy_j(ws, vel);
        let gravity_j = dynamics::gravity_energy_j(model, ws);
        let total_j = kinetic_j + gravity_j;
        let input_work_j = s[np + nv];
        let quaternion = dynamics::object_rotation(model, pos);
        data.report = StepReport {
            step: data.step,
            time_ns,
            q_rad: pos[..m].to_vec(),
            qdot_rad_per_s: vel[..m].to_vec(),
            object: ObjectReport {
                position_in_world_m: [pos[m], pos[m + 1], pos[m + 2]],
                orientation_wxyz: [quaternion.w, quaternion.i, quaternion.j, quaternion.k],
                velocity_in_world_m_per_s: [vel[m], vel[m + 1], vel[m + 2]],
                angular_velocity_in_world_rad_per_s: [vel[m + 3], vel[m + 4], vel[m + 5]],
            },
            tip_center_in_world_m: ws.chains.iter().map(|k| k.tip_center_in_world_m.into()).collect(),
            contacts,
            energy: EnergyReport {
                kinetic_j,
                gravity_j,
                total_j,
                input_work_j,
                balance_error_j: total_j - (data.initial_energy_j + input_work_j),
            },
            residuals,
            events,
        };
        Ok(())
    }
}

/// Contact force `[f_x, f_y, f_N, m_N]` ⇒ `max(|f_t|/(μ·f_N), |m_N|/(γ·f_N))`, the soft-finger
/// cone of Murray, Li & Sastry (1994) §5.2 (0 without force, infinite when `f_N ≤ 0` with force).
fn soft_finger_cone_ratio(contact: &Contact, force: &Vector4<f64>) -> f64 {
    let tangential = force.x.hypot(force.y);
    let normal = force[2];
    if tangential == 0.0 && force[3] == 0.0 {
        0.0
    } else if normal > 0.0 {
        (tangential / (contact.friction_coefficient * normal))
            .max(force[3].abs() / (contact.torsional_friction_m * normal))
    } else {
        f64::INFINITY
    }
}

/// One evaluation: state, torques ⇒ `ẏ = [θ̇, v_O, q̇_O, ν̈, τ·θ̇]`, with `λ` left in `ws`.
pub fn evaluate(
    model: &Model,
    ws: &mut Workspace,
    torques_nm: &[f64],
    y: &DVector<f64>,
    dy: &mut DVector<f64>,
) -> Result<(), Singular> {
    let (np, nv, m) = (model.position_len(), model.velocity_dof(), model.joint_count());
    let s = y.as_slice();
    let (pos, vel) = (&s[..np], &s[np..np + nv]);
    refresh(model, ws, y)?;
    dynamics::update_forces(model, torques_nm, ws);
    dynamics::solve_accelerations(ws);
    dy.rows_mut(0, m + 3).copy_from_slice(&vel[..m + 3]);
    // q̇ = ½·(0, ω)⊗q with ω in the world, on the stored (not renormalised) quaternion.
    let q = Quaternion::new(pos[m + 3], pos[m + 4], pos[m + 5], pos[m + 6]);
    let omega = Quaternion::from_imag(Vector3::from_column_slice(&vel[m + 3..m + 6]));
    let q_dot = (omega * q) * 0.5;
    dy[m + 3] = q_dot.w;
    dy[m + 4] = q_dot.i;
    dy[m + 5] = q_dot.j;
    dy[m + 6] = q_dot.k;
    dy.rows_mut(np, nv).copy_from(&ws.acceleration);
    dy[np + nv] = (0..m).map(|i| torques_nm[i] * vel[i]).sum();
    Ok(())
}

/// State ⇒ kinematics, mass matrix, rows and their factors in `ws`.
fn refresh(model: &Model, ws: &mut Workspace, y: &DVector<f64>) -> Result<(), Singular> {
    let (np, nv) = (model.position_len(), model.velocity_dof());
    let s = y.as_slice();
    dynamics::update_kinematics(model, &s[..np], &s[np..np + nv], ws);
    dynamics::update_mass_and_rows(model, ws);
    dynamics::factor(ws)
}

/// The integrator's derivative: a singular system becomes `StepError` (diverged if not finite).
fn derivative(
    model: &Model,
    ws: &mut Workspace,
    torques_nm: &[f64],
    y: &DVector<f64>,
    dy: &mut DVector<f64>,
    time_ns: u64,
) -> Result<(), StepError> {
    evaluate(model, ws, torques_nm, y, dy).map_err(|_| failure(y, time_ns))
}

fn failure(y: &DVector<f64>, time_ns: u64) -> StepError {
    if y.iter().all(|v| v.is_finite()) {
        StepError::SingularConstraints { time_ns }
    } else {
        StepError::Diverged { time_ns }
    }
}

/// An accepted step's state ⇒ unit quaternion, positions on `δ = 0`, velocities on all rows.
fn accept(model: &Model, ws: &mut Workspace, y: &mut DVector<f64>, time_ns: u64) -> Result<(), StepError> {
    if y.iter().any(|v| !v.is_finite()) {
        return Err(StepError::Diverged { time_ns });
    }
    let q = dynamics::object_rotation(model, y.as_slice());
    dynamics::set_object_rotation(model, y.as_mut_slice(), &q);
    let singular = |_| StepError::SingularConstraints { time_ns };
    project_positions(model, ws, y).map_err(singular)?;
    project_velocities(model, ws, y).map_err(singular)
}

/// Positions ⇒ on the holonomic normal constraints `δ = 0` (mass-weighted Gauss–Newton, the
/// object turned by the rotation vector of the step); returns the final `max |δ|` with `ws`
/// refreshed at the result.
fn project_positions(model: &Model, ws: &mut Workspace, y: &mut DVector<f64>) -> Result<f64, Singular> {
    let (m, nv) = (model.joint_count(), model.velocity_dof());
    let k = model.contacts().len();
    refresh(model, ws, y)?;
    for _ in 0..PROJECTION_ITERATIONS {
        let penetration = DVector::from_iterator(k, ws.contacts.iter().map(|c| c.penetration_m));
        if penetration.amax() <= PROJECTION_TOLERANCE_M {
            break;
        }
        // `δ̇ = nᵀ·(translational rows)·ν̇`: the gradient of δ in velocity coordinates.
        let rows = DMatrix::from_fn(k, nv, |c, j| {
            (0..3)
                .map(|i| ws.contacts[c].normal_in_world[i] * ws.jacobian[(4 * c + i, j)])
                .sum()
        });
        let step = dynamics::constraint_correction(ws, &rows, &penetration)?;
        for j in 0..m + 3 {
            y[j] -= step[j];
        }
        let turn = UnitQuaternion::from_scaled_axis(-Vector3::from_column_slice(&step.as_slice()[m + 3..m + 6]));
        let q = turn * dynamics::object_rotation(model, y.as_slice());
        dynamics::set_object_rotation(model, y.as_mut_slice(), &q);
        refresh(model, ws, y)?;
    }
    Ok(ws.contacts.iter().map(|c| c.penetration_m.abs()).fold(0.0, f64::max))
}

/// Velocities ⇒ satisfying every row (mass-weighted, the impulsive solution); needs `ws`
/// refreshed at the current positions.
fn project_velocities(model: &Model, ws: &mut Workspace, y: &mut DVector<f64>) -> Result<(), Singular> {
    if model.contacts().is_empty() {
        return Ok(());
    }
    let (np, nv) = (model.position_len(), model.velocity_dof());
    let rate = &ws.jacobian * y.rows(np, nv);
    let step = dynamics::constraint_correction(ws, &ws.jacobian, &rate)?;
    let mut vel = y.rows_mut(np, nv);
    vel -= step;
    Ok(())
}

/// Initial spec ⇒ `y` (counts and finiteness checked, quaternion normalised).
fn initial_state(model: &Model, initial: &InitialSpec) -> Result<DVector<f64>, InitError> {
    let (np, nv, m) = (model.position_len(), model.velocity_dof(), model.joint_count());
    let mut y = DVector::zeros(np + nv + 1);
    write_joint_lists(model, &initial.q_rad, "q_rad", &mut y, 0)?;
    if let Some(qdot) = &initial.qdot_rad_per_s {
        write_joint_lists(model, qdot, "qdot_rad_per_s", &mut y, np)?;
    }
    let quaternion = initial.object_orientation_wxyz.unwrap_or([1.0, 0.0, 0.0, 0.0]);
    let vectors: [(&str, &[f64], usize); 4] = [
        ("object_position_in_world_m", &initial.object_position_in_world_m, m),
        ("object_orientation_wxyz", &quaternion, m + 3),
        (
            "object_velocity_in_world_m_per_s",
            &initial.object_velocity_in_world_m_per_s,
            np + m,
        ),
        (
            "object_angular_velocity_in_world_rad_per_s",
            &initial.object_angular_velocity_in_world_rad_per_s,
            np + m + 3,
        ),
    ];
    for (key, values, at) in vectors {
        for (i, v) in values.iter().enumerate() {
            if !v.is_finite() {
                return Err(InitError::NotFinite {
                    key: format!("{key}[{i}]"),
                    value: *v,
                });
            }
            y[at + i] = *v;
        }
    }
    let norm = y.fixed_rows::<4>(m + 3).norm();
    // Below this the direction is round-off, not a choice.
    if norm < 1e-9 {
        return Err(InitError::ZeroQuaternion { value: quaternion });
    }
    y.fixed_rows_mut::<4>(m + 3).unscale_mut(norm);
    Ok(y)
}

/// One control period of the spatial plant under an embedded pair.
struct AdaptivePeriod<'a> {
    model: &'a Model,
    data: &'a mut Data,
    torques_nm: &'a [f64],
    time_ns: u64,
    spec: integrate::EmbeddedSpec,
}

impl integrate::AdaptiveSystem for AdaptivePeriod<'_> {
    type Error = StepError;

    fn pair(&self) -> integrate::Pair {
        self.spec.pair
    }

    fn attempt(&mut self, h: f64) -> Result<(DVector<f64>, f64), StepError> {
        let (model, torques_nm, time_ns) = (self.model, self.torques_nm, self.time_ns);
        let ws = &mut self.data.ws;
        self.data
            .embedded
            .attempt(self.spec, &self.data.state, h, &mut |y, dy| {
                derivative(model, ws, torques_nm, y, dy, time_ns)
            })
    }

    fn accept(&mut self, mut next: DVector<f64>, h: f64) -> Result<f64, StepError> {
        accept(self.model, &mut self.data.ws, &mut next, self.time_ns)?;
        self.data.state = next;
        Ok(h)
    }

    fn step_s(&mut self) -> &mut f64 {
        &mut self.data.adaptive_step_s
    }

    fn underflow(&self, step_s: f64) -> StepError {
        StepError::StepSizeUnderflow {
            time_ns: self.time_ns,
            step_s,
        }
    }
}

fn write_joint_lists(
    model: &Model,
    lists: &[Vec<f64>],
    key: &'static str,
    y: &mut DVector<f64>,
    offset: usize,
) -> Result<(), InitError> {
    if lists.len() != model.fingers().len() {
        return Err(InitError::FingerCount {
            key,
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
            y[offset + finger.first_dof + j] = *v;
        }
    }
    Ok(())
}
