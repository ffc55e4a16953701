//! Constrained equations of motion, solved for accelerations and multipliers at every
//! evaluation:
//!
//! ```text
//! H(ν)·ν̈ + C(ν,ν̇)·ν̇ + g(ν) = u − τ_F(q̇) + Σ_soft f_i·G_n,iᵀ + Gᵀ·λ,     G(ν)·ν̈ = −Ġ·ν̇ (− Baumgarte)
//! ```
//!
//! with the saddle point eliminated through the Schur complement `G·H⁻¹·Gᵀ`.

use nalgebra::{DMatrix, DVector};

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
    pub mass: DMatrix<f64>,
    /// Generalised forces except constraint forces, minus Coriolis.
    pub force: DVector<f64>,
    pub rows: Vec<ActiveRow>,
    pub jacobian: DMatrix<f64>,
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
            mass: DMatrix::zeros(n, n),
            force: DVector::zeros(n),
            rows: Vec::new(),
            jacobian: DMatrix::zeros(0, n),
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

/// Kinematics ⇒ the block-diagonal mass matrix `H(ν)` in `ws.mass`.
pub fn update_mass_matrix(model: &Model, ws: &mut Workspace) {
    ws.mass.fill(0.0);
    for (finger, kin) in model.fingers.iter().zip(&ws.fingers) {
        kin.add_mass_matrix(finger, &mut ws.mass, finger.first_dof);
    }
    let o = model.object_first_dof;
    let (mass, inertia) = model.object.mass_and_inertia();
    match model.object {
        Object::None => {}
        Object::Pivoted { .. } => ws.mass[(o, o)] = inertia,
        Object::Disc { .. } | Object::Slab { .. } => {
            ws.mass[(o, o)] = mass;
            ws.mass[(o + 1, o + 1)] = mass;
            ws.mass[(o + 2, o + 2)] = inertia;
        }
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
            let friction = link.viscous_nms_per_rad * qd + link.coulomb_nm * (link.coulomb_gain_s_per_rad * qd).tanh();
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

/// Mass matrix, forces and rows ⇒ `ws.acceleration` and `ws.multipliers`.
pub fn solve_accelerations(
    model: &Model,
    ws: &mut Workspace,
    velocity: &[f64],
    stabilization: Stabilization,
    references: &[contact::RollingReference],
) -> Result<(), SingularConstraints> {
    let chol = ws.mass.clone().cholesky().ok_or(SingularConstraints)?;
    let free = chol.solve(&ws.force);
    let m = ws.rows.len();
    if m == 0 {
        ws.acceleration.copy_from(&free);
        ws.multipliers = DVector::zeros(0);
        return Ok(());
    }
    let mut rhs = DVector::from_iterator(
        m,
        ws.rows.iter().map(|row| {
            let k = &ws.contacts[row.contact];
            match row.kind {
                RowKind::Rolling => -k.rolling.bias,
                RowKind::Normal => -k.normal.bias,
            }
        }),
    );
    if let Stabilization::Baumgarte {
        alpha_per_s,
        beta_per_s,
    } = stabilization
    {
        let v = nalgebra::DVectorView::from_slice(velocity, velocity.len());
        let rate = &ws.jacobian * v;
        let pos = row_positions(model, ws, references);
        rhs -= 2.0 * alpha_per_s * rate + beta_per_s * beta_per_s * pos;
    }
    rhs -= &ws.jacobian * &free;
    let minv_gt = chol.solve(&ws.jacobian.transpose());
    let schur = &ws.jacobian * &minv_gt;
    let lambda = schur.cholesky().ok_or(SingularConstraints)?.solve(&rhs);
    ws.acceleration.copy_from(&(free + minv_gt * &lambda));
    ws.multipliers = lambda;
    Ok(())
}

/// Kinetic energy `½·ν̇ᵀ·H·ν̇` (needs an up-to-date mass matrix).
pub fn kinetic_energy_j(ws: &Workspace, velocity: &[f64]) -> f64 {
    let v = nalgebra::DVectorView::from_slice(velocity, velocity.len());
    0.5 * v.dot(&(&ws.mass * v))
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
