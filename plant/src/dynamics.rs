//! Constrained equations of motion, solved for accelerations and multipliers at every
//! evaluation:
//!
//! ```text
//! H(ν)·ν̈ + C(ν,ν̇)·ν̇ + g(ν) = u − τ_F(q̇) + Σ_soft f_i·G_n,iᵀ + Gᵀ·λ,     G(ν)·ν̈ = −Ġ·ν̇ (− Baumgarte)
//! ```
//!
//! with the saddle point eliminated through the Schur complement `G·H⁻¹·Gᵀ`. Coulomb friction
//! in slip (`friction.rs`) adds the soft tips' kinetic forces `λ_i·G_t,iᵀ` to the applied
//! forces and turns a slipping rigid tip's normal force direction into `w = G_n − μk·σ·s_f·G_t`:
//! the system is then `G·H⁻¹·Wᵀ·λ = …`, unsymmetric, and solved by LU instead of `L·D·Lᵀ`.

use nalgebra::{DMatrix, DVector, Dyn, LU};

use crate::clearance::ClearanceBound;
use crate::collision::{FingerBodies, ObjectOutline};
use crate::contact::{self, ContactKinematics, ObjectState};
use crate::finger_contact;
use crate::friction::{self, ContactMode};
use crate::kinematics::FingerKinematics;
use crate::link_contact;
use crate::model::{Contact, ContactKind, ContactLaw, Model, Object};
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
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActiveRow {
    pub contact: usize,
    pub kind: RowKind,
    /// `c` in the row's force direction `G_n + c·G_t`: `−μk·σ·s_f` for the normal row of a
    /// slipping rigid tip, else 0 (the force acts along the row itself).
    pub tangential_coupling: f64,
}

/// Scratch reused across evaluations: kinematics of every finger and contact, the system
/// matrices, and the last solution.
#[derive(Debug, Clone)]
pub struct Workspace {
    pub fingers: Vec<FingerKinematics>,
    pub contacts: Vec<ContactKinematics>,
    pub object: ObjectState,
    /// `L_i·D_i·L_iᵀ` factors (see [`factor_ldlt`]) of each finger's mass matrix `H_i(q_i)` (the
    /// plant's `H` is block diagonal).
    finger_factor: Vec<DMatrix<f64>>,
    /// Diagonal of the object's mass matrix.
    pub object_mass: [f64; 3],
    /// Generalised forces except joint torques and constraint forces, minus Coriolis.
    pub passive_force: DVector<f64>,
    /// `passive_force` plus the joint torques.
    pub force: DVector<f64>,
    pub rows: Vec<ActiveRow>,
    /// `Gᵀ`: column `i` is active constraint row `i` over `ν`.
    pub jacobian_transpose: DMatrix<f64>,
    /// `Wᵀ`, the rows' force directions, when some differ from `Gᵀ` (slipping rigid tips).
    force_transpose: Option<DMatrix<f64>>,
    /// `H⁻¹·Wᵀ` (`W = G` unless `force_transpose`).
    minv_gt: DMatrix<f64>,
    /// `L·D·Lᵀ` factors of the Schur complement `G·H⁻¹·Gᵀ`.
    schur_factor: DMatrix<f64>,
    /// LU factors of `G·H⁻¹·Wᵀ` instead, when `W ≠ G`.
    schur_lu: Option<LU<f64, Dyn, Dyn>>,
    /// A residual per row, removed by [`subtract_correction`].
    row_scratch: DVector<f64>,
    pub acceleration: DVector<f64>,
    /// Multipliers of `rows`, in order.
    pub multipliers: DVector<f64>,
    /// Power dissipated by joint friction, `q̇·τ_F ≥ 0`.
    pub dissipated_power_w: f64,
    /// Power injected by the joint torques, `u·q̇`.
    pub input_power_w: f64,
    /// Per contact: the kinetic tangential force in slip (`λ`, on the object along `t`), else 0.
    pub slip_force_n: Vec<f64>,
    /// Per contact: power taken by friction sliding, `−λ·v_t` (≥ 0 while the slip direction holds).
    pub friction_power_w: Vec<f64>,
    /// One per pair of fingers with finger–finger collisions on (else empty).
    pub finger_touches: Vec<finger_contact::FingerTouch>,
    /// Every finger's bodies at the current position (finger–finger collisions' broad phase).
    finger_bodies: Vec<FingerBodies>,
    /// Gaps at the last report and the motion since: apart link contacts and fingers settled
    /// without their geometry.
    clearance: ClearanceBound,
    coriolis: DVector<f64>,
    gravity: DVector<f64>,
}

impl Workspace {
    /// The contacts the dynamics visits: all but the links of fingers proved far from the
    /// object (`clearance.rs`), which stay off, apart and forceless while they are settled.
    pub fn live_contacts(&self) -> &[usize] {
        self.clearance.live_contacts()
    }

    pub fn new(model: &Model) -> Self {
        let n = model.dof();
        Self {
            fingers: model.fingers().iter().map(FingerKinematics::new).collect(),
            contacts: model
                .all_contacts()
                .iter()
                .map(|c| {
                    let other_dof = c.other_finger().map_or(0, |o| model.fingers()[o].dof());
                    ContactKinematics::between(model.fingers()[c.finger].dof(), other_dof)
                })
                .collect(),
            object: ObjectState::default(),
            finger_factor: model
                .fingers()
                .iter()
                .map(|f| DMatrix::zeros(f.dof(), f.dof()))
                .collect(),
            object_mass: [0.0; 3],
            passive_force: DVector::zeros(n),
            force: DVector::zeros(n),
            rows: Vec::new(),
            jacobian_transpose: DMatrix::zeros(n, 0),
            force_transpose: None,
            minv_gt: DMatrix::zeros(n, 0),
            schur_factor: DMatrix::zeros(0, 0),
            schur_lu: None,
            row_scratch: DVector::zeros(0),
            acceleration: DVector::zeros(n),
            multipliers: DVector::zeros(0),
            dissipated_power_w: 0.0,
            input_power_w: 0.0,
            slip_force_n: vec![0.0; model.all_contacts().len()],
            friction_power_w: vec![0.0; model.all_contacts().len()],
            finger_touches: Vec::new(),
            finger_bodies: Vec::new(),
            clearance: ClearanceBound::new(model),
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
    let o = model.joint_count();
    match model.object() {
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
    update_position_kinematics(model, position, velocity, ws);
    update_rate_kinematics(model, position, velocity, ws);
}

/// `ν` (and `ν̇` for the object state) ⇒ finger positions, object state, contact geometry and
/// finger touches in `ws`, as far as the forces need them ([`complete_geometry`] does the
/// rest); finger rates and contact biases are left stale (see [`update_rate_kinematics`]).
pub fn update_position_kinematics(model: &Model, position: &[f64], velocity: &[f64], ws: &mut Workspace) {
    for (finger, kin) in model.fingers().iter().zip(ws.fingers.iter_mut()) {
        kin.update_positions(finger, &position[finger.dofs()]);
    }
    ws.object = object_state(model, position, velocity);
    ws.clearance.update_motion(&ws.fingers, &ws.object);
    update_contact_geometry(model, link_contact::Precision::Dynamics, ws);
    finger_contact::update_touch_forces(
        model,
        &ws.fingers,
        &ws.clearance,
        &mut ws.finger_bodies,
        &mut ws.finger_touches,
    );
    update_finger_contact_geometry(model, ws);
}

/// Finger positions and touches in `ws` ⇒ the finger–finger contacts' geometry.
fn update_finger_contact_geometry(model: &Model, ws: &mut Workspace) {
    let first = model.first_finger_contact();
    for (touch, out) in ws.finger_touches.iter().zip(&mut ws.contacts[first..]) {
        finger_contact::evaluate_geometry(model, &ws.fingers, touch, out);
    }
}

/// Finger and object positions in `ws` ⇒ what the dynamics only bounded (apart link contacts,
/// apart fingers) computed exactly, for a report, and taken as the reference of the next
/// bounds; no force changes, so an evaluation held in `ws` stays valid.
pub fn complete_geometry(model: &Model, ws: &mut Workspace) {
    let links = model.all_contacts().len() > model.contacts().len();
    if links {
        update_contact_geometry(model, link_contact::Precision::Report, ws);
    }
    finger_contact::update_touches(model, &ws.fingers, &mut ws.finger_bodies, &mut ws.finger_touches);
    update_finger_contact_geometry(model, ws);
    if !links && ws.finger_touches.is_empty() {
        return; // nothing to bound
    }
    let pair_gaps_m = ws.finger_touches.iter().map(|t| t.pair.gap_m);
    ws.clearance
        .take_reference(&ws.fingers, &ws.object, &ws.contacts, pair_gaps_m);
}

/// Finger and object positions in `ws` ⇒ every object contact's geometry, link contacts to
/// `precision` (for a report: the link contacts alone, the rest being exact already); the
/// finger–finger contacts' comes from the touches.
pub fn update_contact_geometry(model: &Model, precision: link_contact::Precision, ws: &mut Workspace) {
    let outline = ObjectOutline::from_model(model.object(), &ws.object);
    let (fingers, object) = (&ws.fingers, &ws.object);
    let geometry = |c: usize, out: &mut ContactKinematics| {
        contact_geometry(model, c, precision, outline.as_ref(), fingers, object, out);
    };
    match precision {
        link_contact::Precision::Dynamics => {
            // Links proved apart by `clearance.rs`: whole fingers far from the object, or this link.
            for links in ws.clearance.settled_links() {
                for k in &mut ws.contacts[links] {
                    k.deformation_m = f64::NEG_INFINITY;
                }
            }
            for &c in ws.clearance.live_contacts() {
                let contact = &model.all_contacts()[c];
                if matches!(contact.kind, ContactKind::Link { .. }) && ws.clearance.link_apart(c, contact.finger) {
                    ws.contacts[c].deformation_m = f64::NEG_INFINITY;
                } else {
                    geometry(c, &mut ws.contacts[c]);
                }
            }
        }
        link_contact::Precision::Rows => {
            for (c, out) in ws.contacts.iter_mut().enumerate() {
                geometry(c, out);
            }
        }
        link_contact::Precision::Report => {
            let first = model.contacts().len();
            for (c, out) in ws.contacts.iter_mut().enumerate().skip(first) {
                geometry(c, out);
            }
        }
    }
}

/// Finger and object positions ⇒ object contact `c`'s geometry (a link's to `precision`; a
/// finger–finger contact's comes from its touch, left as it is).
#[inline(always)]
fn contact_geometry(
    model: &Model,
    c: usize,
    precision: link_contact::Precision,
    outline: Option<&ObjectOutline>,
    fingers: &[FingerKinematics],
    object: &ObjectState,
    out: &mut ContactKinematics,
) {
    let contact = &model.all_contacts()[c];
    let (finger, kin) = (&model.fingers()[contact.finger], &fingers[contact.finger]);
    // A rigid contact's rows may be enforced at any gap: always computed.
    let precision = match contact.law {
        ContactLaw::Rigid => link_contact::Precision::Rows,
        ContactLaw::Soft { .. } => precision,
    };
    match (contact.kind, outline) {
        (ContactKind::Tip, _) => contact::evaluate_geometry(contact, finger.tip_radius_m, kin, object, out),
        (
            ContactKind::Link {
                link,
                radius_m,
                far_end_shared,
            },
            Some(outline),
        ) => {
            link_contact::evaluate_geometry(outline, link, radius_m, far_end_shared, kin, object, precision, out);
        }
        (ContactKind::Link { .. }, None) => unreachable!("link contacts exist only with an object"),
        (ContactKind::Finger { .. }, _) => {}
    }
}

/// `ν̇` at the `ν` of the last position update ⇒ finger rates, object state, contact
/// biases and slip in `ws` (no trigonometry, no geometry: the positions' terms are kept).
pub fn update_rate_kinematics(model: &Model, position: &[f64], velocity: &[f64], ws: &mut Workspace) {
    for (finger, kin) in model.fingers().iter().zip(ws.fingers.iter_mut()) {
        kin.update_rates(finger, &velocity[finger.dofs()]);
    }
    ws.object = object_state(model, position, velocity);
    let o = &ws.object;
    let object_velocity = [
        o.velocity_in_world.x,
        o.velocity_in_world.y,
        o.angular_velocity_rad_per_s,
    ];
    for links in ws.clearance.settled_links() {
        for k in &mut ws.contacts[links] {
            link_contact::clear_rates(k); // far from the object, no geometry
        }
    }
    for &c in ws.clearance.live_contacts() {
        let contact = &model.all_contacts()[c];
        let (finger, kin) = (&model.fingers()[contact.finger], &ws.fingers[contact.finger]);
        let out = &mut ws.contacts[c];
        match contact.kind {
            ContactKind::Tip => contact::evaluate_rates(contact, finger.tip_radius_m, kin, &ws.object, out),
            ContactKind::Finger { other } => {
                let touch = &ws.finger_touches[c - model.first_finger_contact()];
                let dofs = (finger.dofs(), model.fingers()[other].dofs());
                finger_contact::evaluate_rates(
                    model,
                    touch,
                    (&position[dofs.0.clone()], &position[dofs.1.clone()]),
                    (&velocity[dofs.0], &velocity[dofs.1]),
                    out,
                );
            }
            ContactKind::Link { .. } if link_contact::is_apart(matches!(contact.law, ContactLaw::Rigid), out) => {
                // Most links, most of the time: settled before the shifted evaluations are set up.
                link_contact::clear_rates(out);
            }
            ContactKind::Link { link, radius_m, .. } => {
                let shifted = |tau_s: f64| ObjectState {
                    position_in_world: o.position_in_world + tau_s * o.velocity_in_world,
                    angle_rad: o.angle_rad + tau_s * o.angular_velocity_rad_per_s,
                    ..*o
                };
                link_contact::evaluate_rates(
                    model.object(),
                    finger,
                    link,
                    radius_m,
                    matches!(contact.law, ContactLaw::Rigid),
                    &position[finger.dofs()],
                    &velocity[finger.dofs()],
                    object_velocity,
                    shifted,
                    out,
                );
            }
        }
    }
}

/// Kinematics ⇒ the finger blocks `H_i` of the block-diagonal mass matrix, factored as
/// `L_i·D_i·L_iᵀ`, and the object's diagonal.
pub fn factor_mass(model: &Model, ws: &mut Workspace) -> Result<(), SingularConstraints> {
    for (i, (finger, kin)) in model.fingers().iter().zip(&ws.fingers).enumerate() {
        kin.add_mass_matrix(finger, &mut ws.finger_factor[i], 0);
        factor_ldlt(&mut ws.finger_factor[i])?;
    }
    let (mass, inertia) = model.object().mass_and_inertia();
    ws.object_mass = match *model.object() {
        Object::None => [0.0; 3],
        Object::Pivoted { .. } => [inertia, 0.0, 0.0],
        Object::Disc { .. } | Object::Slab { .. } => [mass, mass, inertia],
    };
    Ok(())
}

/// Symmetric positive definite `a` ⇒ its factors `a = L·D·Lᵀ` in place: `D` on the diagonal,
/// the unit lower-triangular `L` below it (only the lower triangle is read). No square roots,
/// one division per column. Error unless positive definite.
fn factor_ldlt(a: &mut DMatrix<f64>) -> Result<(), SingularConstraints> {
    let n = a.nrows();
    let l = a.as_mut_slice(); // column-major: (i, j) at i + j·n
    for j in 0..n {
        let mut d = l[j + j * n];
        for k in 0..j {
            d -= l[j + k * n] * l[j + k * n] * l[k + k * n];
        }
        if d.is_nan() || d <= 0.0 {
            return Err(SingularConstraints);
        }
        l[j + j * n] = d;
        let inverse_d = 1.0 / d;
        for i in j + 1..n {
            let mut v = l[i + j * n];
            for k in 0..j {
                v -= l[i + k * n] * l[j + k * n] * l[k + k * n];
            }
            l[i + j * n] = v * inverse_d;
        }
    }
    Ok(())
}

/// Factors from [`factor_ldlt`] and `b` ⇒ `(L·D·Lᵀ)⁻¹·b` in place.
fn solve_ldlt(l: &DMatrix<f64>, b: &mut [f64]) {
    let n = b.len();
    let l = &l.as_slice()[..n * n];
    // L·y = b, column by column.
    for i in 0..n {
        let (column, y_i) = (&l[i * n..i * n + n], b[i]);
        for k in i + 1..n {
            b[k] -= column[k] * y_i;
        }
    }
    // D·z = y.
    for (i, b_i) in b.iter_mut().enumerate() {
        *b_i /= l[i + i * n];
    }
    // Lᵀ·x = z, row by row of L.
    for i in (0..n).rev() {
        let x_i = b[i];
        for k in 0..i {
            b[k] -= l[i + k * n] * x_i;
        }
    }
}

/// `v ⇒` its object part divided by the object's masses, in place.
fn solve_object_mass(model: &Model, object_mass: &[f64; 3], v: &mut [f64]) {
    let o = model.joint_count();
    for j in 0..model.object().dof() {
        v[o + j] /= object_mass[j];
    }
}

/// `v ⇒ H⁻¹·v` in place, block by block (needs `factor_mass`).
fn solve_mass(model: &Model, finger_factor: &[DMatrix<f64>], object_mass: &[f64; 3], v: &mut [f64]) {
    for (finger, factor) in model.fingers().iter().zip(finger_factor) {
        solve_ldlt(factor, &mut v[finger.dofs()]);
    }
    solve_object_mass(model, object_mass, v);
}

/// Contact modes ⇒ the list of constraint rows (normal for rigid tips, rolling for sticking
/// ones) and their force directions.
pub fn update_rows(model: &Model, modes: &[ContactMode], ws: &mut Workspace) {
    ws.rows.clear();
    let mut coupled = false;
    for &c in ws.clearance.live_contacts() {
        let contact = &model.all_contacts()[c];
        if normal_is_enforced(contact, modes[c]) {
            let tangential_coupling = match modes[c] {
                ContactMode::Slip { direction, normal_sign } => {
                    normal_sign * friction::slip_force_n(contact.friction, 1.0, direction)
                }
                _ => 0.0,
            };
            coupled |= tangential_coupling != 0.0;
            ws.rows.push(ActiveRow {
                contact: c,
                kind: RowKind::Normal,
                tangential_coupling,
            });
        }
        if modes[c].is_stick() {
            ws.rows.push(ActiveRow {
                contact: c,
                kind: RowKind::Rolling,
                tangential_coupling: 0.0,
            });
        }
    }
    let n = model.dof();
    if ws.jacobian_transpose.ncols() != ws.rows.len() {
        ws.jacobian_transpose = DMatrix::zeros(n, ws.rows.len());
        ws.row_scratch = DVector::zeros(ws.rows.len());
    }
    ws.jacobian_transpose.as_mut_slice().fill(0.0);
    for (i, row) in ws.rows.iter().enumerate() {
        let contact = &model.all_contacts()[row.contact];
        let k = &ws.contacts[row.contact];
        let r = match row.kind {
            RowKind::Rolling => &k.rolling,
            RowKind::Normal => &k.normal,
        };
        scatter_row(model, contact, r, column_mut(&mut ws.jacobian_transpose, i));
    }
    ws.force_transpose = coupled.then(|| {
        let mut w = ws.jacobian_transpose.clone();
        let mut tangent = vec![0.0; n];
        for (i, row) in ws.rows.iter().enumerate().filter(|(_, r)| r.tangential_coupling != 0.0) {
            let contact = &model.all_contacts()[row.contact];
            scatter_row(model, contact, &ws.contacts[row.contact].rolling, &mut tangent);
            for (w_k, t_k) in column_mut(&mut w, i).iter_mut().zip(&tangent) {
                *w_k += row.tangential_coupling * t_k;
            }
        }
        w
    });
}

/// Whether a contact's normal row is enforced in `mode`: a rigid tip's always (bilateral, as in
/// paper 001), a rigid link's while it touches (unilateral, `link_contact.rs`).
pub fn normal_is_enforced(contact: &Contact, mode: ContactMode) -> bool {
    matches!(contact.law, ContactLaw::Rigid) && (contact.kind == ContactKind::Tip || mode != ContactMode::Off)
}

/// Column `j` of a (column-major) matrix.
fn column(a: &DMatrix<f64>, j: usize) -> &[f64] {
    let n = a.nrows();
    &a.as_slice()[j * n..(j + 1) * n]
}

/// Column `j` of a (column-major) matrix, mutable.
fn column_mut(a: &mut DMatrix<f64>, j: usize) -> &mut [f64] {
    let n = a.nrows();
    &mut a.as_mut_slice()[j * n..(j + 1) * n]
}

/// `x ⇒ x + scale·A·c`, column by column.
fn add_columns(a: &DMatrix<f64>, scale: f64, c: &[f64], x: &mut [f64]) {
    for (j, &c_j) in c.iter().enumerate() {
        let f = scale * c_j;
        for (x_k, a_kj) in x.iter_mut().zip(column(a, j)) {
            *x_k += f * a_kj;
        }
    }
}

/// `a·b` with four partial sums (short dependency chains, vectorisable).
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let (a4, b4) = (a.chunks_exact(4), b.chunks_exact(4));
    let tail: f64 = a4.remainder().iter().zip(b4.remainder()).map(|(x, y)| x * y).sum();
    let mut partial = [0.0; 4];
    for (x, y) in a4.zip(b4) {
        for l in 0..4 {
            partial[l] += x[l] * y[l];
        }
    }
    (partial[0] + partial[1]) + (partial[2] + partial[3]) + tail
}

/// The coordinates of `ν` a contact's rows span besides its finger's joints: the object's, or
/// for a finger–finger contact the other finger's joints.
enum SecondBlock {
    Object(std::ops::Range<usize>),
    Finger(std::ops::Range<usize>),
}

impl SecondBlock {
    fn of(model: &Model, contact: &Contact) -> Self {
        match contact.other_finger() {
            Some(other) => SecondBlock::Finger(model.fingers()[other].dofs()),
            None => {
                let o = model.joint_count();
                SecondBlock::Object(o..o + model.object().dof())
            }
        }
    }

    /// A row ⇒ its coefficients over this block, in order (a pivoted object's one coordinate
    /// is its angle, the row's third object entry).
    fn coefficients<'r>(&self, row: &'r contact::Row) -> &'r [f64] {
        match self {
            SecondBlock::Finger(_) => &row.other_joints,
            SecondBlock::Object(range) => &row.object[3 - range.len()..],
        }
    }

    fn range(&self) -> std::ops::Range<usize> {
        match self {
            SecondBlock::Object(range) | SecondBlock::Finger(range) => range.clone(),
        }
    }
}

/// A contact row over its finger's joints and second block ⇒ the same row over `ν`.
fn scatter_row(model: &Model, contact: &Contact, row: &contact::Row, out: &mut [f64]) {
    let first = model.fingers()[contact.finger].first_dof;
    out[first..first + row.joints.len()].copy_from_slice(&row.joints);
    let second = SecondBlock::of(model, contact);
    out[second.range()].copy_from_slice(second.coefficients(row));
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

/// Kinematics, contact modes and `q̇` ⇒ `ws.passive_force` (all generalised forces but joint
/// torques and constraint forces, minus `C·ν̇`; soft tips' slip forces included) and the
/// joint friction power.
pub fn update_passive_forces(model: &Model, modes: &[ContactMode], velocity: &[f64], ws: &mut Workspace) {
    let g = model.gravity_m_per_s2();
    for (finger, kin) in model.fingers().iter().zip(&ws.fingers) {
        kin.coriolis(finger, &mut ws.coriolis, finger.first_dof);
        kin.gravity(finger, g, &mut ws.gravity, finger.first_dof);
    }
    let force = ws.passive_force.as_mut_slice();
    let (coriolis, gravity) = (ws.coriolis.as_slice(), ws.gravity.as_slice());
    let mut dissipated = 0.0;
    for finger in model.fingers() {
        for (j, link) in finger.links.iter().enumerate() {
            let i = finger.first_dof + j;
            let qd = velocity[i];
            let mut friction = link.viscous_nms_per_rad * qd;
            if link.coulomb_nm != 0.0 {
                friction += link.coulomb_nm * (link.coulomb_gain_s_per_rad * qd).tanh();
            }
            dissipated += friction * qd;
            force[i] = -friction - coriolis[i] - gravity[i];
        }
    }
    let o = model.joint_count();
    match *model.object() {
        Object::None => {}
        Object::Pivoted { .. } => force[o] = 0.0,
        Object::Disc { mass_kg, .. } | Object::Slab { mass_kg, .. } => {
            force[o] = 0.0;
            force[o + 1] = -mass_kg * g;
            force[o + 2] = 0.0;
        }
    }
    for links in ws.clearance.settled_links() {
        ws.slip_force_n[links].fill(0.0); // soft links far from the object
    }
    for &c in ws.clearance.live_contacts() {
        let (contact, k) = (&model.all_contacts()[c], &ws.contacts[c]);
        let f = soft_normal_force_n(contact.law, k.deformation_m);
        if f != 0.0 {
            add_row_force(model, contact, &k.normal, f, force);
            let lambda = match modes[c] {
                ContactMode::Slip { direction, .. } => friction::slip_force_n(contact.friction, f, direction),
                _ => 0.0,
            };
            ws.slip_force_n[c] = lambda;
            if lambda != 0.0 {
                add_row_force(model, contact, &k.rolling, lambda, force);
            }
        } else if matches!(contact.law, ContactLaw::Soft { .. }) {
            ws.slip_force_n[c] = 0.0;
        }
    }
    ws.dissipated_power_w = dissipated;
}

/// A contact row, a force along it and the generalised forces ⇒ `force + f·rowᵀ`.
fn add_row_force(model: &Model, contact: &Contact, row: &contact::Row, f: f64, force: &mut [f64]) {
    let first = model.fingers()[contact.finger].first_dof;
    for (out, gc) in force[first..].iter_mut().zip(&row.joints) {
        *out += f * gc;
    }
    let second = SecondBlock::of(model, contact);
    for (out, gc) in force[second.range()].iter_mut().zip(second.coefficients(row)) {
        *out += f * gc;
    }
}

/// Multipliers and modes ⇒ contact `c`'s normal force `f` and tangential force `λ` (stick: the
/// rolling multiplier; slip: the kinetic force; off: none).
pub fn contact_forces(model: &Model, ws: &Workspace, modes: &[ContactMode], c: usize) -> (f64, f64) {
    let contact = &model.all_contacts()[c];
    let mut normal_force_n = soft_normal_force_n(contact.law, ws.contacts[c].deformation_m);
    let mut tangential_force_n = if modes[c].is_slip() { ws.slip_force_n[c] } else { 0.0 };
    for (i, row) in ws.rows.iter().enumerate().filter(|(_, r)| r.contact == c) {
        match row.kind {
            RowKind::Rolling => tangential_force_n = ws.multipliers[i],
            RowKind::Normal => normal_force_n = ws.multipliers[i],
        }
    }
    (normal_force_n, tangential_force_n)
}

/// A contact's row and `ν̇` ⇒ the row's rate.
pub fn contact_row_rate(model: &Model, contact: &Contact, row: &contact::Row, velocity: &[f64]) -> f64 {
    let first = model.fingers()[contact.finger].first_dof;
    let joints = dot(&row.joints, &velocity[first..first + row.joints.len()]);
    let second = SecondBlock::of(model, contact);
    joints + dot(second.coefficients(row), &velocity[second.range()])
}

/// Multipliers, modes and `ν̇` ⇒ every contact's slip force (rigid tips: from their normal
/// multiplier) and the power friction sliding takes, `−λ·v_t`.
pub fn update_friction_power(model: &Model, modes: &[ContactMode], velocity: &[f64], ws: &mut Workspace) {
    if !modes.iter().any(|m| m.is_slip()) {
        ws.friction_power_w.fill(0.0); // a held grasp, most of the time
        return;
    }
    for (c, contact) in model.all_contacts().iter().enumerate() {
        if !modes[c].is_slip() {
            ws.friction_power_w[c] = 0.0;
            continue;
        }
        if matches!(contact.law, ContactLaw::Rigid) {
            let (i, row) = ws
                .rows
                .iter()
                .enumerate()
                .find(|(_, r)| r.contact == c && r.kind == RowKind::Normal)
                .expect("a rigid contact always has its normal row");
            ws.slip_force_n[c] = row.tangential_coupling * ws.multipliers[i];
        }
        let rate = contact_row_rate(model, contact, &ws.contacts[c].rolling, velocity);
        ws.friction_power_w[c] = -ws.slip_force_n[c] * rate;
    }
}

/// Passive forces, torques and `q̇` ⇒ `ws.force` (passive forces plus torques) and the input
/// power.
pub fn apply_torques(model: &Model, torques_nm: &[f64], velocity: &[f64], ws: &mut Workspace) {
    let joints = model.joint_count();
    let (joint_force, object_force) = ws.force.as_mut_slice().split_at_mut(joints);
    let (joint_passive, object_passive) = ws.passive_force.as_slice().split_at(joints);
    let mut input = 0.0;
    for (((f, p), u), qd) in joint_force.iter_mut().zip(joint_passive).zip(torques_nm).zip(velocity) {
        *f = p + u;
        input += u * qd;
    }
    object_force.copy_from_slice(object_passive);
    ws.input_power_w = input;
}

/// Position-level value of an active holonomic row (0 for a non-holonomic row).
pub fn row_position(model: &Model, ws: &Workspace, references: &[contact::RollingReference], row: &ActiveRow) -> f64 {
    let contact = &model.all_contacts()[row.contact];
    let k = &ws.contacts[row.contact];
    match row.kind {
        RowKind::Normal => -k.deformation_m,
        RowKind::Rolling if contact.rolling_is_holonomic() => contact::rolling_position(
            contact,
            model.fingers()[contact.finger].tip_radius_m,
            &ws.fingers[contact.finger],
            &ws.object,
            k,
            &references[row.contact],
        ),
        RowKind::Rolling => 0.0,
    }
}

/// Rows and `ν̇` ⇒ the rate `G_i·ν̇` of row `i`.
pub fn row_rate(ws: &Workspace, i: usize, velocity: &[f64]) -> f64 {
    dot(column(&ws.jacobian_transpose, i), velocity)
}

/// Whether row `i` is the derivative of a position constraint.
pub fn row_is_holonomic(model: &Model, row: &ActiveRow) -> bool {
    match row.kind {
        RowKind::Normal => true,
        RowKind::Rolling => model.all_contacts()[row.contact].rolling_is_holonomic(),
    }
}

/// Rows and mass factors ⇒ `H⁻¹·Gᵀ` and the factored Schur complement `G·H⁻¹·Gᵀ`.
pub fn factor_constraints(model: &Model, ws: &mut Workspace) -> Result<(), SingularConstraints> {
    let (n, m) = (model.dof(), ws.rows.len());
    if ws.minv_gt.ncols() != m {
        ws.minv_gt = DMatrix::zeros(n, m);
        ws.multipliers = DVector::zeros(m);
        ws.schur_factor = DMatrix::zeros(m, m);
    }
    let directions = ws.force_transpose.as_ref().unwrap_or(&ws.jacobian_transpose);
    ws.minv_gt.as_mut_slice().copy_from_slice(directions.as_slice());
    for (j, row) in ws.rows.iter().enumerate() {
        // Row j touches one finger and the object, or two fingers: `H⁻¹` (block diagonal) keeps
        // the other blocks' zeros.
        let contact = &model.all_contacts()[row.contact];
        let x = column_mut(&mut ws.minv_gt, j);
        solve_ldlt(
            &ws.finger_factor[contact.finger],
            &mut x[model.fingers()[contact.finger].dofs()],
        );
        match contact.other_finger() {
            Some(other) => solve_ldlt(&ws.finger_factor[other], &mut x[model.fingers()[other].dofs()]),
            None => solve_object_mass(model, &ws.object_mass, x),
        }
    }
    if ws.force_transpose.is_some() {
        let mut a = DMatrix::zeros(m, m);
        for j in 0..m {
            for i in 0..m {
                a[(i, j)] = dot(column(&ws.jacobian_transpose, i), column(&ws.minv_gt, j));
            }
        }
        let lu = a.lu();
        if !lu.is_invertible() {
            return Err(SingularConstraints);
        }
        ws.schur_lu = Some(lu);
        return Ok(());
    }
    ws.schur_lu = None;
    // Lower triangle of `G·H⁻¹·Gᵀ` (all that the factorisation reads).
    for j in 0..m {
        for i in j..m {
            ws.schur_factor[(i, j)] = dot(column(&ws.jacobian_transpose, i), column(&ws.minv_gt, j));
        }
    }
    factor_ldlt(&mut ws.schur_factor)
}

/// Schur factors and `b` ⇒ `(G·H⁻¹·Wᵀ)⁻¹·b` in place.
fn solve_schur(schur_factor: &DMatrix<f64>, schur_lu: &Option<LU<f64, Dyn, Dyn>>, b: &mut DVector<f64>) {
    match schur_lu {
        Some(lu) => {
            // Invertible: checked when factored.
            lu.solve_mut(b);
        }
        None => solve_ldlt(schur_factor, b.as_mut_slice()),
    }
}

/// Schur factors ⇒ `(A⁻¹)_ii` of row `i`: how that row's multiplier answers its own
/// right-hand side (positive for a well-posed row; see the Painlevé check in `friction.rs`).
pub fn own_response(ws: &Workspace, i: usize) -> f64 {
    let mut e = DVector::zeros(ws.rows.len());
    e[i] = 1.0;
    solve_schur(&ws.schur_factor, &ws.schur_lu, &mut e);
    e[i]
}

/// Factors, forces and row biases ⇒ `ws.multipliers` from `G·H⁻¹·Gᵀ·λ = rhs − (H⁻¹·Gᵀ)ᵀ·f`
/// (`G·H⁻¹·f` without solving for `H⁻¹·f`, which only the accelerations need).
pub fn solve_multipliers(
    model: &Model,
    ws: &mut Workspace,
    velocity: &[f64],
    stabilization: Stabilization,
    references: &[contact::RollingReference],
) {
    for (i, row) in ws.rows.iter().enumerate() {
        let k = &ws.contacts[row.contact];
        let mut rhs = match row.kind {
            RowKind::Rolling => -k.rolling.bias,
            RowKind::Normal => -k.normal.bias,
        };
        if let Stabilization::Baumgarte {
            alpha_per_s,
            beta_per_s,
        } = stabilization
        {
            rhs -= 2.0 * alpha_per_s * row_rate(ws, i, velocity)
                + beta_per_s * beta_per_s * row_position(model, ws, references, row);
        }
        // `G·H⁻¹·f`: with `W ≠ G` the columns of `H⁻¹·Wᵀ` are not `H⁻¹·Gᵀ`'s, so solve for `H⁻¹·f`.
        ws.multipliers[i] = rhs;
    }
    if ws.force_transpose.is_some() {
        let mut minv_f = ws.force.clone();
        solve_mass(model, &ws.finger_factor, &ws.object_mass, minv_f.as_mut_slice());
        for i in 0..ws.rows.len() {
            ws.multipliers[i] -= dot(column(&ws.jacobian_transpose, i), minv_f.as_slice());
        }
    } else {
        for i in 0..ws.rows.len() {
            ws.multipliers[i] -= dot(column(&ws.minv_gt, i), ws.force.as_slice());
        }
    }
    solve_schur(&ws.schur_factor, &ws.schur_lu, &mut ws.multipliers);
}

/// Factors, forces and multipliers ⇒ `ws.acceleration = H⁻¹·f + H⁻¹·Gᵀ·λ`.
pub fn solve_accelerations(model: &Model, ws: &mut Workspace) {
    let acceleration = ws.acceleration.as_mut_slice();
    acceleration.copy_from_slice(ws.force.as_slice());
    solve_mass(model, &ws.finger_factor, &ws.object_mass, acceleration);
    add_columns(&ws.minv_gt, 1.0, ws.multipliers.as_slice(), acceleration);
}

/// Rows and `ν` ⇒ the position of every row in the residual scratch; returns their largest magnitude.
pub fn load_row_positions(model: &Model, ws: &mut Workspace, references: &[contact::RollingReference]) -> f64 {
    let mut largest: f64 = 0.0;
    for (i, row) in ws.rows.iter().enumerate() {
        let value = row_position(model, ws, references, row);
        ws.row_scratch[i] = value;
        largest = largest.max(value.abs());
    }
    largest
}

/// Rows and `ν̇` ⇒ the rate of every row in the residual scratch; returns their largest magnitude.
pub fn load_row_rates(ws: &mut Workspace, velocity: &[f64]) -> f64 {
    let mut largest: f64 = 0.0;
    for i in 0..ws.rows.len() {
        let value = row_rate(ws, i, velocity);
        ws.row_scratch[i] = value;
        largest = largest.max(value.abs());
    }
    largest
}

/// Factors and the residual `r` loaded by [`load_row_positions`] or [`load_row_rates`] ⇒
/// `x − H⁻¹·Gᵀ·(G·H⁻¹·Gᵀ)⁻¹·r`, the smallest mass-weighted change of `x` (`ν` or `ν̇`) that
/// removes it (the scratch is left holding `(G·H⁻¹·Gᵀ)⁻¹·r`).
pub fn subtract_correction(ws: &mut Workspace, x: &mut [f64]) {
    if ws.rows.is_empty() {
        return;
    }
    solve_schur(&ws.schur_factor, &ws.schur_lu, &mut ws.row_scratch);
    add_columns(&ws.minv_gt, -1.0, ws.row_scratch.as_slice(), x);
}

/// After a velocity projection ([`load_row_rates`], [`subtract_correction`]) ⇒ contact `c`'s
/// normal and tangential impulses (N·s, 0 for a row not enforced): the projection is an
/// impact whose impulse along row `i` is minus the solved scratch.
pub fn impact_impulses(ws: &Workspace, c: usize) -> (f64, f64) {
    let (mut normal_n_s, mut tangential_n_s) = (0.0, 0.0);
    for (i, row) in ws.rows.iter().enumerate().filter(|(_, r)| r.contact == c) {
        match row.kind {
            RowKind::Normal => normal_n_s = -ws.row_scratch[i],
            RowKind::Rolling => tangential_n_s = -ws.row_scratch[i],
        }
    }
    (normal_n_s, tangential_n_s)
}

/// Kinetic energy `½·ν̇ᵀ·H·ν̇` (needs `factor_mass` at this position).
pub fn kinetic_energy_j(model: &Model, ws: &Workspace, velocity: &[f64]) -> f64 {
    let fingers: f64 = model
        .fingers()
        .iter()
        .zip(&ws.finger_factor)
        .map(|(f, factor)| {
            // ½·q̇ᵀ·L·D·Lᵀ·q̇ = ½·Σ D_i·(Lᵀ·q̇)_i²
            let (v, n) = (&velocity[f.dofs()], f.dof());
            let column = |i: usize| &factor.as_slice()[i * n..(i + 1) * n];
            let lt_v = |i: usize| v[i] + dot(&column(i)[i + 1..], &v[i + 1..]);
            0.5 * (0..n).map(|i| column(i)[i] * lt_v(i).powi(2)).sum::<f64>()
        })
        .sum();
    let o = model.joint_count();
    let object: f64 = (0..model.object().dof())
        .map(|j| 0.5 * ws.object_mass[j] * velocity[o + j].powi(2))
        .sum();
    fingers + object
}

/// Gravitational potential of fingers and object.
pub fn gravity_energy_j(model: &Model, ws: &Workspace) -> f64 {
    let g = model.gravity_m_per_s2();
    let fingers: f64 = model
        .fingers()
        .iter()
        .zip(&ws.fingers)
        .map(|(f, k)| k.gravity_energy_j(f, g))
        .sum();
    let (mass, _) = model.object().mass_and_inertia();
    fingers + mass * g * ws.object.position_in_world.y
}

/// Elastic potential `Σ k·δ³/3` of the soft tip, link and finger–finger contacts (the
/// potential of `f = k·δ²`).
pub fn elastic_energy_j(model: &Model, ws: &Workspace) -> f64 {
    model
        .all_contacts()
        .iter()
        .zip(&ws.contacts)
        .map(|(c, k)| match c.law {
            ContactLaw::Soft { stiffness_n_per_m2 } if k.deformation_m > 0.0 => {
                stiffness_n_per_m2 * k.deformation_m.powi(3) / 3.0
            }
            _ => 0.0,
        })
        .sum::<f64>()
}
