//! Constrained equations of motion, solved for accelerations and multipliers at every
//! evaluation:
//!
//! ```text
//! H(ν)·ν̈ + C(ν,ν̇)·ν̇ + g(ν) = u − τ_F(q̇) + Σ_soft f_i·G_n,iᵀ + Gᵀ·λ,     G(ν)·ν̈ = −Ġ·ν̇ (− Baumgarte)
//! ```
//!
//! with the saddle point eliminated through the Schur complement `G·H⁻¹·Gᵀ`.

use nalgebra::{Cholesky, DMatrix, DVector, Dyn};

use crate::contact::{self, ContactKinematics, ObjectState};
use crate::kinematics::FingerKinematics;
use crate::model::{ContactLaw, Model, Object};
use crate::spec::Stabilization;

/// What a constraint row enforces.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RowKind {
    /// No slip (multiplier λ, tangential force).
    Rolling,
    /// Rigid normal contact (multiplier f, normal force).
    Normal,
}

/// One active constraint row and where it came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ActiveRow {
    pub contact: usize,
    pub kind: RowKind,
}

/// Scratch reused across evaluations: kinematics of every finger and contact, the system
/// matrices, and the last solution.
#[derive(Debug, Clone)]
pub struct Workspace {
    pub fingers: Vec<FingerKinematics>,
    pub contacts: Vec<ContactKinematics>,
    pub object: ObjectState,
    /// Each finger's mass matrix `H_i(q_i)` (the plant's `H` is block diagonal).
    pub finger_mass: Vec<DMatrix<f64>>,
    /// Cholesky factors of `finger_mass` (storage reused across evaluations).
    finger_factor: Vec<Option<Cholesky<f64, Dyn>>>,
    /// Diagonal of the object's mass matrix.
    pub object_mass: [f64; 3],
    /// Generalised forces except constraint forces, minus Coriolis.
    pub force: DVector<f64>,
    pub rows: Vec<ActiveRow>,
    /// `G`, one row per active constraint.
    pub jacobian: DMatrix<f64>,
    /// `H⁻¹·Gᵀ`.
    minv_gt: DMatrix<f64>,
    /// Cholesky factor of the Schur complement `G·H⁻¹·Gᵀ`.
    schur_factor: Option<Cholesky<f64, Dyn>>,
    /// Scratch of the row count.
    row_scratch: DVector<f64>,
    pub acceleration: DVector<f64>,
    /// Multipliers of `rows`, in order.
    pub multipliers: DVector<f64>,
    /// Power dissipated by joint friction, `q̇·τ_F ≥ 0`.
    pub dissipated_power_w: f64,
    /// Power injected by the joint torques, `u·q̇`.
    pub input_power_w: f64,
    coriolis: DVector<f64>,
    gravity: DVector<f64>,
}

impl Workspace {
    pub fn new(model: &Model) -> Self {
        let n = model.dof;
        Self {
            fingers: model.fingers.iter().map(FingerKinematics::new).collect(),
            contacts: model
                .contacts
                .iter()
                .map(|c| ContactKinematics::new(model.fingers[c.finger].dof()))
                .collect(),
            object: ObjectState::default(),
            finger_mass: model.fingers.iter().map(|f| DMatrix::zeros(f.dof(), f.dof())).collect(),
            finger_factor: model.fingers.iter().map(|_| None).collect(),
            object_mass: [0.0; 3],
            force: DVector::zeros(n),
            rows: Vec::new(),
            jacobian: DMatrix::zeros(0, n),
            minv_gt: DMatrix::zeros(n, 0),
            schur_factor: None,
            row_scratch: DVector::zeros(0),
            acceleration: DVector::zeros(n),
            multipliers: DVector::zeros(0),
            dissipated_power_w: 0.0,
            input_power_w: 0.0,
            coriolis: DVector::zeros(n),
            gravity: DVector::zeros(n),
        }
    }
}

/// Raised when the constraint rows are dependent (a singular grasp).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SingularConstraints;

/// `ν, ν̇` ⇒ object state (pivoted objects sit at their pivot).
pub fn object_state(model: &Model, position: &[f64], velocity: &[f64]) -> ObjectState {
    let o = model.object_first_dof;
    match &model.object {
        Object::None => ObjectState::default(),
        Object::Pivoted { pivot_in_world, .. } => ObjectState {
            position_in_world: *pivot_in_world,
            angle_rad: position[o],
            velocity_in_world: nalgebra::Vector2::zeros(),
            angular_velocity_rad_per_s: velocity[o],
        },
        Object::Disc { .. } | Object::Slab { .. } => ObjectState {
            position_in_world: nalgebra::Vector2::new(position[o], position[o + 1]),
            angle_rad: position[o + 2],
            velocity_in_world: nalgebra::Vector2::new(velocity[o], velocity[o + 1]),
            angular_velocity_rad_per_s: velocity[o + 2],
        },
    }
}

/// `ν, ν̇` ⇒ finger, object and contact kinematics in `ws`.
pub fn update_kinematics(model: &Model, position: &[f64], velocity: &[f64], ws: &mut Workspace) {
    for (finger, kin) in model.fingers.iter().zip(ws.fingers.iter_mut()) {
        let r = finger.dofs();
        kin.update(finger, &position[r.clone()], &velocity[r]);
    }
    ws.object = object_state(model, position, velocity);
    for (c, contact) in model.contacts.iter().enumerate() {
        let finger = &model.fingers[contact.finger];
        contact::evaluate(
            contact,
            finger.tip_radius_m,
            &ws.fingers[contact.finger],
            &ws.object,
            &mut ws.contacts[c],
        );
    }
}

/// Kinematics ⇒ the finger blocks `H_i` of the block-diagonal mass matrix, their Cholesky
/// factors, and the object's diagonal.
pub fn factor_mass(model: &Model, ws: &mut Workspace) -> Result<(), SingularConstraints> {
    for (i, (finger, kin)) in model.fingers.iter().zip(&ws.fingers).enumerate() {
        kin.add_mass_matrix(finger, &mut ws.finger_mass[i], 0);
        let mut storage = match ws.finger_factor[i].take() {
            Some(factor) => factor.unpack_dirty(),
            None => DMatrix::zeros(finger.dof(), finger.dof()),
        };
        storage.copy_from(&ws.finger_mass[i]);
        ws.finger_factor[i] = Some(Cholesky::new(storage).ok_or(SingularConstraints)?);
    }
    let (mass, inertia) = model.object.mass_and_inertia();
    ws.object_mass = match model.object {
        Object::None => [0.0; 3],
        Object::Pivoted { .. } => [inertia, 0.0, 0.0],
        Object::Disc { .. } | Object::Slab { .. } => [mass, mass, inertia],
    };
    Ok(())
}

/// `v ⇒ H⁻¹·v` in place, block by block (needs `factor_mass`).
fn solve_mass<S>(
    model: &Model,
    ws_factor: &[Option<Cholesky<f64, Dyn>>],
    object_mass: &[f64; 3],
    v: &mut nalgebra::Matrix<f64, Dyn, nalgebra::U1, S>,
) where
    S: nalgebra::StorageMut<f64, Dyn, nalgebra::U1>,
{
    for (finger, factor) in model.fingers.iter().zip(ws_factor) {
        let factor = factor.as_ref().expect("mass factored before solving");
        factor.solve_mut(&mut v.rows_mut(finger.first_dof, finger.dof()));
    }
    let o = model.object_first_dof;
    for j in 0..model.object.dof() {
        v[o + j] /= object_mass[j];
    }
}

/// Active set ⇒ the list of constraint rows (rolling for every active contact, normal for rigid).
pub fn update_rows(model: &Model, active: &[bool], ws: &mut Workspace) {
    ws.rows.clear();
    for (c, contact) in model.contacts.iter().enumerate() {
        if matches!(contact.law, ContactLaw::Rigid) {
            ws.rows.push(ActiveRow {
                contact: c,
                kind: RowKind::Normal,
            });
        }
        if active[c] {
            ws.rows.push(ActiveRow {
                contact: c,
                kind: RowKind::Rolling,
            });
        }
    }
    let n = model.dof;
    if ws.jacobian.nrows() != ws.rows.len() {
        ws.jacobian = DMatrix::zeros(ws.rows.len(), n);
    }
    ws.jacobian.fill(0.0);
    for (i, row) in ws.rows.iter().enumerate() {
        let contact = &model.contacts[row.contact];
        let k = &ws.contacts[row.contact];
        let r = match row.kind {
            RowKind::Rolling => &k.rolling,
            RowKind::Normal => &k.normal,
        };
        scatter_row(model, contact.finger, r, &mut ws.jacobian, i);
    }
}

/// A contact row over one finger's joints and the object ⇒ row `i` of a matrix over `ν`.
fn scatter_row(model: &Model, finger: usize, row: &contact::Row, out: &mut DMatrix<f64>, i: usize) {
    let first = model.fingers[finger].first_dof;
    for (m, &c) in row.joints.iter().enumerate() {
        out[(i, first + m)] = c;
    }
    let o = model.object_first_dof;
    match model.object {
        Object::None => {}
        Object::Pivoted { .. } => out[(i, o)] = row.object[2],
        Object::Disc { .. } | Object::Slab { .. } => {
            for (j, &c) in row.object.iter().enumerate() {
                out[(i, o + j)] = c;
            }
        }
    }
}

/// Soft-contact normal force `f = k·δ²` for `δ > 0`, else 0.
pub fn soft_normal_force_n(law: ContactLaw, deformation_m: f64) -> f64 {
    match law {
        ContactLaw::Soft { stiffness_n_per_m2 } if deformation_m > 0.0 => {
            stiffness_n_per_m2 * deformation_m * deformation_m
        }
        _ => 0.0,
    }
}

/// Kinematics, torques and `q̇` ⇒ `ws.force` (all generalised forces but constraint forces,
/// minus `C·ν̇`), friction and input power.
pub fn update_forces(model: &Model, torques_nm: &[f64], velocity: &[f64], ws: &mut Workspace) {
    let g = model.gravity_m_per_s2;
    for (finger, kin) in model.fingers.iter().zip(&ws.fingers) {
        kin.coriolis(finger, &mut ws.coriolis, finger.first_dof);
        kin.gravity(finger, g, &mut ws.gravity, finger.first_dof);
    }
    let mut dissipated = 0.0;
    let mut input = 0.0;
    for finger in &model.fingers {
        for (j, link) in finger.links.iter().enumerate() {
            let i = finger.first_dof + j;
            let qd = velocity[i];
            let mut friction = link.viscous_nms_per_rad * qd;
            if link.coulomb_nm != 0.0 {
                friction += link.coulomb_nm * (link.coulomb_gain_s_per_rad * qd).tanh();
            }
            dissipated += friction * qd;
            input += torques_nm[i] * qd;
            ws.force[i] = torques_nm[i] - friction - ws.coriolis[i] - ws.gravity[i];
        }
    }
    let o = model.object_first_dof;
    match model.object {
        Object::None => {}
        Object::Pivoted { .. } => ws.force[o] = 0.0,
        Object::Disc { mass_kg, .. } | Object::Slab { mass_kg, .. } => {
            ws.force[o] = 0.0;
            ws.force[o + 1] = -mass_kg * g;
            ws.force[o + 2] = 0.0;
        }
    }
    for (c, contact) in model.contacts.iter().enumerate() {
        let k = &ws.contacts[c];
        let f = soft_normal_force_n(contact.law, k.deformation_m);
        if f != 0.0 {
            let first = model.fingers[contact.finger].first_dof;
            for (m, &gc) in k.normal.joints.iter().enumerate() {
                ws.force[first + m] += f * gc;
            }
            match model.object {
                Object::None => {}
                Object::Pivoted { .. } => ws.force[o] += f * k.normal.object[2],
                Object::Disc { .. } | Object::Slab { .. } => {
                    for j in 0..3 {
                        ws.force[o + j] += f * k.normal.object[j];
                    }
                }
            }
        }
    }
    ws.dissipated_power_w = dissipated;
    ws.input_power_w = input;
}

/// Position-level values of the active holonomic rows (0 for non-holonomic rows).
pub fn row_positions(model: &Model, ws: &Workspace, references: &[contact::RollingReference]) -> DVector<f64> {
    DVector::from_iterator(
        ws.rows.len(),
        ws.rows.iter().map(|row| {
            let contact = &model.contacts[row.contact];
            let k = &ws.contacts[row.contact];
            match row.kind {
                RowKind::Normal => -k.deformation_m,
                RowKind::Rolling if contact.rolling_is_holonomic() => contact::rolling_position(
                    contact,
                    model.fingers[contact.finger].tip_radius_m,
                    &ws.fingers[contact.finger],
                    &ws.object,
                    k,
                    &references[row.contact],
                ),
                RowKind::Rolling => 0.0,
            }
        }),
    )
}

/// Whether row `i` is the derivative of a position constraint.
pub fn row_is_holonomic(model: &Model, row: &ActiveRow) -> bool {
    match row.kind {
        RowKind::Normal => true,
        RowKind::Rolling => model.contacts[row.contact].rolling_is_holonomic(),
    }
}

/// Rows and mass factors ⇒ `H⁻¹·Gᵀ` and the factored Schur complement `G·H⁻¹·Gᵀ`.
pub fn factor_constraints(model: &Model, ws: &mut Workspace) -> Result<(), SingularConstraints> {
    let (n, m) = (model.dof, ws.rows.len());
    if ws.minv_gt.ncols() != m {
        ws.minv_gt = DMatrix::zeros(n, m);
        ws.row_scratch = DVector::zeros(m);
        ws.multipliers = DVector::zeros(m);
        ws.schur_factor = None;
    }
    if m == 0 {
        return Ok(());
    }
    ws.jacobian.transpose_to(&mut ws.minv_gt);
    for j in 0..m {
        solve_mass(model, &ws.finger_factor, &ws.object_mass, &mut ws.minv_gt.column_mut(j));
    }
    let mut storage = match ws.schur_factor.take() {
        Some(factor) => factor.unpack_dirty(),
        None => DMatrix::zeros(m, m),
    };
    storage.gemm(1.0, &ws.jacobian, &ws.minv_gt, 0.0);
    ws.schur_factor = Some(Cholesky::new(storage).ok_or(SingularConstraints)?);
    Ok(())
}

/// Factors, forces and row biases ⇒ `ws.acceleration` and `ws.multipliers`.
pub fn solve_accelerations(
    model: &Model,
    ws: &mut Workspace,
    velocity: &[f64],
    stabilization: Stabilization,
    references: &[contact::RollingReference],
) {
    ws.acceleration.copy_from(&ws.force);
    solve_mass(model, &ws.finger_factor, &ws.object_mass, &mut ws.acceleration);
    if ws.rows.is_empty() {
        return;
    }
    for (i, row) in ws.rows.iter().enumerate() {
        let k = &ws.contacts[row.contact];
        ws.row_scratch[i] = match row.kind {
            RowKind::Rolling => -k.rolling.bias,
            RowKind::Normal => -k.normal.bias,
        };
    }
    if let Stabilization::Baumgarte {
        alpha_per_s,
        beta_per_s,
    } = stabilization
    {
        let v = nalgebra::DVectorView::from_slice(velocity, velocity.len());
        let pos = row_positions(model, ws, references);
        ws.row_scratch.gemv(-2.0 * alpha_per_s, &ws.jacobian, &v, 1.0);
        ws.row_scratch.axpy(-beta_per_s * beta_per_s, &pos, 1.0);
    }
    ws.row_scratch.gemv(-1.0, &ws.jacobian, &ws.acceleration, 1.0);
    ws.multipliers.copy_from(&ws.row_scratch);
    ws.schur_factor
        .as_ref()
        .expect("constraints factored")
        .solve_mut(&mut ws.multipliers);
    ws.acceleration.gemv(1.0, &ws.minv_gt, &ws.multipliers, 1.0);
}

/// Factors and a residual `r` of every row ⇒ `H⁻¹·Gᵀ·(G·H⁻¹·Gᵀ)⁻¹·r`, the smallest
/// mass-weighted change of `ν` or `ν̇` that removes it.
pub fn constraint_correction(ws: &Workspace, residual: &DVector<f64>) -> DVector<f64> {
    let mut mult = residual.clone();
    ws.schur_factor
        .as_ref()
        .expect("constraints factored")
        .solve_mut(&mut mult);
    &ws.minv_gt * mult
}

/// Kinetic energy `½·ν̇ᵀ·H·ν̇` (needs `factor_mass` at this position).
pub fn kinetic_energy_j(model: &Model, ws: &Workspace, velocity: &[f64]) -> f64 {
    let fingers: f64 = model
        .fingers
        .iter()
        .zip(&ws.finger_mass)
        .map(|(f, h)| {
            let v = nalgebra::DVectorView::from_slice(&velocity[f.dofs()], f.dof());
            0.5 * v.dot(&(h * v))
        })
        .sum();
    let o = model.object_first_dof;
    let object: f64 = (0..model.object.dof())
        .map(|j| 0.5 * ws.object_mass[j] * velocity[o + j].powi(2))
        .sum();
    fingers + object
}

/// Gravitational potential of fingers and object.
pub fn gravity_energy_j(model: &Model, ws: &Workspace) -> f64 {
    let g = model.gravity_m_per_s2;
    let fingers: f64 = model
        .fingers
        .iter()
        .zip(&ws.fingers)
        .map(|(f, k)| k.gravity_energy_j(f, g))
        .sum();
    let (mass, _) = model.object.mass_and_inertia();
    fingers + mass * g * ws.object.position_in_world.y
}

/// Elastic potential `Σ k·δ³/3` of the soft tips (the potential of `f = k·δ²`).
pub fn elastic_energy_j(model: &Model, ws: &Workspace) -> f64 {
    model
        .contacts
        .iter()
        .zip(&ws.contacts)
        .map(|(c, k)| match c.law {
            ContactLaw::Soft { stiffness_n_per_m2 } if k.deformation_m > 0.0 => {
                stiffness_n_per_m2 * k.deformation_m.powi(3) / 3.0
            }
            _ => 0.0,
        })
        .sum()
}
