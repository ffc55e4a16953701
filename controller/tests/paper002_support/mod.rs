//! Closed loop plant ⇄ paper 002 controller, and what the tests measure on the plant written
//! independently of the controller: `ω_C` from the links' angular velocities (eq. 33), `f_N`
//! from the plant's multipliers projected on `k_1`, `k_2` (eq. 36), accelerations from the
//! plant's own evaluation.
#![allow(dead_code)]

use handsim_controller::paper002::setups::Setup;
use handsim_controller::paper002::{Command, Paper002, SpatialObservation};
use handsim_plant::spatial::dynamics::{self, Workspace};
use handsim_plant::spatial::{plant, Model, Plant, StepReport};
use nalgebra::{DVector, Vector3, Vector4};

pub struct Loop {
    pub plant: Plant,
    pub controller: Paper002,
    pub period_ns: u64,
}

impl Loop {
    pub fn new(setup: &Setup) -> Self {
        let model = Model::new(&setup.model).unwrap();
        let plant = Plant::new(model.clone(), setup.integrator, &setup.initial).unwrap();
        let controller = Paper002::new(model, setup.gains.clone()).unwrap();
        Self {
            plant,
            controller,
            period_ns: setup.period_ns,
        }
    }

    /// The command for the current state (not yet applied).
    pub fn command(&mut self) -> Command {
        let obs = SpatialObservation::from_report(self.plant.report());
        self.controller.step(&obs).unwrap()
    }

    /// Applies `command` for one period ⇒ the new report.
    pub fn apply(&mut self, command: &Command) -> StepReport {
        self.plant.step(self.period_ns, &command.torques_nm).unwrap().clone()
    }
}

/// The plant's state vector `y` ⇒ a workspace with its kinematics.
pub fn kinematics(model: &Model, y: &DVector<f64>) -> Workspace {
    let (np, nv) = (model.position_len(), model.velocity_dof());
    let mut ws = Workspace::new(model);
    dynamics::update_kinematics(model, &y.as_slice()[..np], &y.as_slice()[np..np + nv], &mut ws);
    ws
}

/// Eq. (33): `ω_Ci = (x_f·(ω_F − ω_O), y_f·(ω_F − ω_O))` with `ω_F` the last link's.
pub fn rolling_velocity(model: &Model, ws: &Workspace) -> Vector4<f64> {
    let mut out = Vector4::zeros();
    for (c, contact) in model.contacts().iter().enumerate() {
        let chain = &ws.chains[contact.finger];
        let relative = chain.angular_velocity_rad_per_s[chain.last()] - ws.object.angular_velocity_in_world_rad_per_s;
        let frame = ws.contacts[c].tip_frame_in_world;
        out[2 * c] = frame.column(0).dot(&relative);
        out[2 * c + 1] = frame.column(1).dot(&relative);
    }
    out
}

/// The plant at state `y` with torques `τ` ⇒ `ẏ` and the workspace holding its multipliers.
pub fn plant_response(model: &Model, y: &DVector<f64>, torques_nm: &[f64]) -> (DVector<f64>, Workspace) {
    let mut ws = Workspace::new(model);
    let mut dy = DVector::zeros(y.len());
    plant::evaluate(model, &mut ws, torques_nm, y, &mut dy).unwrap();
    (dy, ws)
}

/// `k_1`, `k_2` of eq. (36) in world terms: per contact the force (3) and the moment about the
/// normal (1), `p_12 = x_c2 − x_c1`, `y = −p_12 × τ_N/|p_12|²`.
pub fn internal_directions(ws: &Workspace) -> [[(Vector3<f64>, f64); 2]; 2] {
    let (a, b) = (&ws.contacts[0], &ws.contacts[1]);
    let p = b.contact_point_in_world_m - a.contact_point_in_world_m;
    let e = p / p.norm();
    let (n1, n2) = (a.normal_in_world, b.normal_in_world);
    let tau = n1 / p.dot(&n1) - n2 / p.dot(&n2);
    let y = -p.cross(&tau) / p.norm_squared();
    [[(e, 0.0), (-e, 0.0)], [(y, 1.0 / p.dot(&n1)), (-y, -1.0 / p.dot(&n2))]]
}

/// Contact forces on the object (world force, moment about the normal) from the plant's
/// multipliers ⇒ `f_N = (k_jᵀ·F_C/|k_j|²)_j`: `k_1 ⊥ k_2` and both ⊥ `R(A_O)`, where
/// `(A_Oᵀ)⁺·F_O` lies.
pub fn internal_forces(ws: &Workspace) -> [f64; 2] {
    let forces: Vec<(Vector3<f64>, f64)> = (0..2)
        .map(|c| {
            let kin = &ws.contacts[c];
            let local = kin.contact_force(&ws.contact_multipliers(c));
            (kin.tip_frame_in_world * local.fixed_rows::<3>(0), local[3])
        })
        .collect();
    internal_directions(ws).map(|k| {
        let dot: f64 = k.iter().zip(&forces).map(|((f, m), (fc, mc))| f.dot(fc) + m * mc).sum();
        let norm: f64 = k.iter().map(|(f, m)| f.norm_squared() + m * m).sum();
        dot / norm
    })
}
