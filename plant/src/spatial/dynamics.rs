//! Equations of motion (paper 002 eqs. 17–18) with the motion constraint (14), solved for
//! accelerations and multipliers at every evaluation:
//!
//! ```text
//! M_F·θ̈ + C_F·θ̇ + N_F = τ + G_Fᵀ·λ,    M_O·ν̈_O + C_O·ν̇_O + N_O = G_Oᵀ·λ,    G·ν̈ = −Ġ·ν̇
//! ```
//!
//! with `ν̇_O = (v_O, ω_O)`, `M_O = diag(m·I, I_O)` (`I_O = R_O·I_body·R_Oᵀ`), `C_O·ν̇_O =
//! (0, ω_O × I_O·ω_O)`, `N_O = (−m·g, 0)`; the saddle point is eliminated through the Schur
//! complement `G·H⁻¹·Gᵀ`.

use nalgebra::{Cholesky, DMatrix, DVector, Dyn, Matrix3, Quaternion, UnitQuaternion, Vector3, Vector4};

use super::chain::ChainKinematics;
use super::contact::{ContactKinematics, ObjectState};
use super::model::Model;

/// Raised when the mass matrix or the constraint rows are singular (a singular grasp).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Singular;

/// Scratch reused across evaluations.
#[derive(Debug, Clone)]
pub struct Workspace {
    pub chains: Vec<ChainKinematics>,
    pub object: ObjectState,
    pub contacts: Vec<ContactKinematics>,
    /// `H = diag(M_F, M_O)` over `ν̇`.
    pub mass: DMatrix<f64>,
    /// `τ − C·ν̇ − N`: every generalised force but the constraint forces.
    pub force: DVector<f64>,
    /// `G`, 4 rows per contact.
    pub jacobian: DMatrix<f64>,
    /// `Ġ·ν̇`.
    pub bias: DVector<f64>,
    mass_factor: Option<Cholesky<f64, Dyn>>,
    /// `H⁻¹·Gᵀ`.
    minv_gt: DMatrix<f64>,
    schur_factor: Option<Cholesky<f64, Dyn>>,
    pub acceleration: DVector<f64>,
    /// `λ`, 4 per contact in row order.
    pub multipliers: DVector<f64>,
}

impl Workspace {
    pub fn new(model: &Model) -> Self {
        let (n, rows) = (model.velocity_dof(), model.row_count());
        Self {
            chains: model.fingers().iter().map(ChainKinematics::new).collect(),
            object: ObjectState::default(),
            contacts: model
                .contacts()
                .iter()
                .map(|c| ContactKinematics::new(model.fingers()[c.finger].dof()))
                .collect(),
            mass: DMatrix::zeros(n, n),
            force: DVector::zeros(n),
            jacobian: DMatrix::zeros(rows, n),
            bias: DVector::zeros(rows),
            mass_factor: None,
            minv_gt: DMatrix::zeros(n, rows),
            schur_factor: None,
            acceleration: DVector::zeros(n),
            multipliers: DVector::zeros(rows),
        }
    }

    /// Multipliers of contact `c`'s four rows.
    pub fn contact_multipliers(&self, c: usize) -> Vector4<f64> {
        self.multipliers.fixed_rows::<4>(4 * c).into_owned()
    }
}

/// The quaternion `[w, x, y, z]` stored at `position[m + 3..m + 7]` ⇒ the object's rotation
/// (normalised here, so that a stage of an integrator may leave the unit sphere slightly).
pub fn object_rotation(model: &Model, position: &[f64]) -> UnitQuaternion<f64> {
    let o = model.joint_count() + 3;
    UnitQuaternion::from_quaternion(Quaternion::new(
        position[o],
        position[o + 1],
        position[o + 2],
        position[o + 3],
    ))
}

/// A rotation ⇒ stored as the quaternion `[w, x, y, z]` at `position[m + 3..m + 7]`.
pub fn set_object_rotation(model: &Model, position: &mut [f64], rotation: &UnitQuaternion<f64>) {
    let o = model.joint_count() + 3;
    position[o..o + 4].copy_from_slice(&[rotation.w, rotation.i, rotation.j, rotation.k]);
}

/// Positions and velocities ⇒ the object's pose and velocity.
pub fn object_state(model: &Model, position: &[f64], velocity: &[f64]) -> ObjectState {
    let m = model.joint_count();
    ObjectState {
        position_in_world_m: Vector3::from_column_slice(&position[m..m + 3]),
        rotation: object_rotation(model, position).to_rotation_matrix().into_inner(),
        velocity_in_world_m_per_s: Vector3::from_column_slice(&velocity[m..m + 3]),
        angular_velocity_in_world_rad_per_s: Vector3::from_column_slice(&velocity[m + 3..m + 6]),
    }
}

/// Positions, velocities ⇒ chain, object and contact kinematics in `ws`.
pub fn update_kinematics(model: &Model, position: &[f64], velocity: &[f64], ws: &mut Workspace) {
    for (finger, chain) in model.fingers().iter().zip(ws.chains.iter_mut()) {
        chain.update(finger, &position[finger.dofs()], &velocity[finger.dofs()]);
    }
    ws.object = object_state(model, position, velocity);
    for (contact, kin) in model.contacts().iter().zip(ws.contacts.iter_mut()) {
        let f = contact.finger;
        kin.update(&model.fingers()[f], &ws.chains[f], &ws.object, &model.object().surface);
    }
}

/// `I_O = R_O·I_body·R_Oᵀ`.
pub fn object_inertia_in_world(model: &Model, object: &ObjectState) -> Matrix3<f64> {
    object.rotation * model.object().inertia_about_com_in_object_kgm2 * object.rotation.transpose()
}

/// Kinematics ⇒ `H`, `G` and `Ġ·ν̇` in `ws`.
pub fn update_mass_and_rows(model: &Model, ws: &mut Workspace) {
    let m = model.joint_count();
    ws.mass.fill(0.0);
    for (finger, chain) in model.fingers().iter().zip(&ws.chains) {
        let r = finger.dofs();
        ws.mass
            .view_mut((r.start, r.start), (r.len(), r.len()))
            .copy_from(&chain.mass_matrix(finger));
    }
    ws.mass
        .view_mut((m, m), (3, 3))
        .copy_from(&(Matrix3::identity() * model.object().mass_kg));
    ws.mass
        .view_mut((m + 3, m + 3), (3, 3))
        .copy_from(&object_inertia_in_world(model, &ws.object));
    ws.jacobian.fill(0.0);
    for (c, (contact, kin)) in model.contacts().iter().zip(&ws.contacts).enumerate() {
        let first = model.fingers()[contact.finger].first_dof;
        ws.jacobian
            .view_mut((4 * c, first), (4, kin.finger_rows.ncols()))
            .copy_from(&kin.finger_rows);
        ws.jacobian.fixed_view_mut::<4, 6>(4 * c, m).copy_from(&kin.object_rows);
        ws.bias.fixed_rows_mut::<4>(4 * c).copy_from(&kin.bias);
    }
}

/// Kinematics, torques ⇒ `τ − C·ν̇ − N` in `ws`.
pub fn update_forces(model: &Model, torques_nm: &[f64], ws: &mut Workspace) {
    let g = model.gravity_in_world_m_per_s2();
    let m = model.joint_count();
    for (finger, chain) in model.fingers().iter().zip(&ws.chains) {
        let rest = chain.coriolis(finger) + chain.gravity(finger, g);
        for (k, i) in finger.dofs().enumerate() {
            ws.force[i] = torques_nm[i] - rest[k];
        }
    }
    let inertia = object_inertia_in_world(model, &ws.object);
    let w = ws.object.angular_velocity_in_world_rad_per_s;
    ws.force.fixed_rows_mut::<3>(m).copy_from(&(model.object().mass_kg * g));
    ws.force.fixed_rows_mut::<3>(m + 3).copy_from(&-w.cross(&(inertia * w)));
}

/// `H`, `G` ⇒ the Cholesky factors of `H` and of `G·H⁻¹·Gᵀ`, and `H⁻¹·Gᵀ`.
pub fn factor(ws: &mut Workspace) -> Result<(), Singular> {
    let factor = Cholesky::new(ws.mass.clone()).ok_or(Singular)?;
    ws.minv_gt = factor.solve(&ws.jacobian.transpose());
    ws.mass_factor = Some(factor);
    ws.schur_factor = if ws.jacobian.nrows() == 0 {
        None
    } else {
        Some(Cholesky::new(&ws.jacobian * &ws.minv_gt).ok_or(Singular)?)
    };
    Ok(())
}

/// Factors, forces, bias ⇒ `ν̈` and `λ` with `H·ν̈ = force + Gᵀ·λ`, `G·ν̈ = −Ġ·ν̇`.
pub fn solve_accelerations(ws: &mut Workspace) {
    let mass = ws.mass_factor.as_ref().expect("factored before solving");
    ws.acceleration = mass.solve(&ws.force);
    if let Some(schur) = &ws.schur_factor {
        ws.multipliers = schur.solve(&(-&ws.bias - &ws.jacobian * &ws.acceleration));
        ws.acceleration += &ws.minv_gt * &ws.multipliers;
    }
}

/// Mass factor, rows `A` (any independent rows over `ν̇`) and their residual `r` ⇒ the smallest
/// mass-weighted change `H⁻¹·Aᵀ·(A·H⁻¹·Aᵀ)⁻¹·r` of `ν̇` (or of the positions' tangent) that removes it.
pub fn constraint_correction(
    ws: &Workspace,
    rows: &DMatrix<f64>,
    residual: &DVector<f64>,
) -> Result<DVector<f64>, Singular> {
    let mass = ws.mass_factor.as_ref().expect("factored before projecting");
    let minv_at = mass.solve(&rows.transpose());
    let schur = Cholesky::new(rows * &minv_at).ok_or(Singular)?;
    Ok(minv_at * schur.solve(residual))
}

/// Kinetic energy `½·ν̇ᵀ·H·ν̇`.
pub fn kinetic_energy_j(ws: &Workspace, velocity: &[f64]) -> f64 {
    let v = DVector::from_column_slice(velocity);
    0.5 * v.dot(&(&ws.mass * &v))
}

/// Gravitational potential of the links and the object.
pub fn gravity_energy_j(model: &Model, ws: &Workspace) -> f64 {
    let g = model.gravity_in_world_m_per_s2();
    let fingers: f64 = model
        .fingers()
        .iter()
        .zip(&ws.chains)
        .map(|(f, k)| k.gravity_energy_j(f, g))
        .sum();
    fingers - model.object().mass_kg * g.dot(&ws.object.position_in_world_m)
}
