//! Nakashima's decompositions at one state — contact force (35)–(41), velocity (42)–(48) —
//! the rank conditions of Assumptions 4–6, and the linearizing compensator (49)–(52).
//!
//! Everything is built from a plant [`Workspace`] refreshed at the observed state (kinematics,
//! `H`, rows and bias, and `τ − C·ν̇ − N` at `τ = 0`): the controller's model knowledge.

use std::fmt;

use handsim_plant::spatial::dynamics::Workspace;
use handsim_plant::spatial::Model;
use nalgebra::{Cholesky, DMatrix, DVector, Matrix3, SymmetricEigen, Vector3, LU};
use serde::{Deserialize, Serialize};

use super::contact::tip_frame_rate;
use super::Paper002Error;

/// A singular value below this fraction of the largest counts as zero in a rank.
pub const RANK_RELATIVE_TOLERANCE: f64 = 1e-9;

/// The rank conditions the controller checks at every step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Assumption {
    /// Assumption 4 (i): `A_Oᵀ` (6 × 8) has full row rank.
    A4iObjectRows,
    /// Assumption 5 (i): `A_Fᵀ` (m × 8) has maximal rank `min(m, 8)`.
    A5iFingerRows,
    /// Assumption 5 (ii): `N(A_Oᵀ) ⊂ R((A_Fᵀ)⁺) = R(A_F)`, checked as `rank [A_F | K] = rank A_F`.
    A5iiInternalForcesInFingerRange,
    /// What the proof of Theorem 3 draws from Assumption 5: `A_Fᵀ·K_{A_Oᵀ}` has full column rank 2.
    Theorem3InternalForcesActuated,
    /// Assumption 6: `𝒜` (12 × (m + 6)) has full row rank.
    A6RollingRows,
    /// Eq. (45): `𝒜̄ = [𝒜; T_𝒜ᵀ]` is nonsingular.
    Eq45Complement,
}

impl Assumption {
    /// Without these the compensator is undefined or Theorem 3 does not hold.
    pub fn is_essential(self) -> bool {
        !matches!(self, Self::A5iFingerRows | Self::A5iiInternalForcesInFingerRange)
    }
}

impl fmt::Display for Assumption {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::A4iObjectRows => "Assumption 4 (i), A_Oᵀ full row rank",
            Self::A5iFingerRows => "Assumption 5 (i), A_Fᵀ maximal rank",
            Self::A5iiInternalForcesInFingerRange => {
                "Assumption 5 (ii), N(A_Oᵀ) ⊂ R((A_Fᵀ)⁺) (rank [A_F | K] vs rank A_F)"
            }
            Self::Theorem3InternalForcesActuated => "Theorem 3's rank A_Fᵀ·K_{A_Oᵀ} = 2",
            Self::A6RollingRows => "Assumption 6, 𝒜 full row rank",
            Self::Eq45Complement => "eq. (45), 𝒜̄ nonsingular",
        })
    }
}

/// One rank condition at one state.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RankCheck {
    pub assumption: Assumption,
    pub found: usize,
    pub needed: usize,
    /// `σ_needed/σ_1` of the matrix checked (its columns mix units, so this is a scale-dependent
    /// margin, for trends along a run).
    pub relative_margin: f64,
}

impl RankCheck {
    pub fn holds(&self) -> bool {
        self.found == self.needed
    }
}

/// Singular values (descending) ⇒ rank and `σ_k/σ_1` for the `k`-th value needed.
fn rank_of(matrix: &DMatrix<f64>, needed: usize) -> (usize, f64) {
    let mut sigma: Vec<f64> = matrix.singular_values().iter().copied().collect();
    sigma.sort_by(|a, b| b.total_cmp(a));
    let largest = sigma.first().copied().unwrap_or(0.0);
    let rank = sigma.iter().filter(|&&s| s > RANK_RELATIVE_TOLERANCE * largest).count();
    let margin = match needed {
        0 => 1.0,
        k if largest > 0.0 => sigma.get(k - 1).copied().unwrap_or(0.0) / largest,
        _ => 0.0,
    };
    (rank, margin)
}

fn check(assumption: Assumption, matrix: &DMatrix<f64>, needed: usize) -> RankCheck {
    let (found, relative_margin) = rank_of(matrix, needed);
    RankCheck {
        assumption,
        found,
        needed,
        relative_margin,
    }
}

/// An essential check that fails ⇒ the error naming it.
fn require(c: RankCheck) -> Result<RankCheck, Paper002Error> {
    if c.holds() || !c.assumption.is_essential() {
        Ok(c)
    } else {
        Err(Paper002Error::Assumption {
            assumption: c.assumption,
            found: c.found,
            needed: c.needed,
        })
    }
}

/// `P_c = [x_fᵀ; y_fᵀ]` of contact `c` and the relative angular velocity `ω_F − ω_O`.
fn rolling_axes(ws: &Workspace, model: &Model, c: usize) -> (Matrix3<f64>, Vector3<f64>) {
    let chain = &ws.chains[model.contacts()[c].finger];
    let relative = chain.angular_velocity_rad_per_s[chain.last()] - ws.object.angular_velocity_in_world_rad_per_s;
    (ws.contacts[c].tip_frame_in_world, relative)
}

/// `𝒜` of eqs. (29)–(30): per contact the 4 rows of (14) in `Σ_CF` (`B_Cᵀ·V_C`: `v_Cx, v_Cy,
/// v_Cz, ω_Cz`) then the 2 rolling rows of (34) (`ω_Cx, ω_Cy`), over `ν̇ = (θ̇, v_O, ω_O)`.
pub fn rolling_matrix(model: &Model, ws: &Workspace) -> DMatrix<f64> {
    let m = model.joint_count();
    let mut a = DMatrix::zeros(12, m + 6);
    for (c, (contact, kin)) in model.contacts().iter().zip(&ws.contacts).enumerate() {
        let finger = &model.fingers()[contact.finger];
        let (a_f, a_o) = kin.paper_rows();
        a.view_mut((6 * c, finger.first_dof), (4, finger.dof())).copy_from(&a_f);
        a.view_mut((6 * c, m), (4, 6)).copy_from(&-a_o);
        let (frame, _) = rolling_axes(ws, model, c);
        let chain = &ws.chains[contact.finger];
        for row in 0..2 {
            let axis = frame.column(row);
            for (k, j) in finger.dofs().enumerate() {
                a[(6 * c + 4 + row, j)] = axis.dot(&chain.axis_in_world[k]);
            }
            for i in 0..3 {
                a[(6 * c + 4 + row, m + 3 + i)] = -axis[i];
            }
        }
    }
    a
}

/// `Ā_ω_C` of eq. (31): `𝒜·ν̇ = Ā_ω_C·ω_C` puts `ω_C` on the rolling rows, 0 on the others.
pub fn rolling_selector() -> DMatrix<f64> {
    let mut a = DMatrix::zeros(12, 4);
    for c in 0..2 {
        a[(6 * c + 4, 2 * c)] = 1.0;
        a[(6 * c + 5, 2 * c + 1)] = 1.0;
    }
    a
}

/// An orthonormal basis of `N(𝒜)` ((m + 6) × (m − 6)): a `T_𝒜` that makes `𝒜̄` nonsingular
/// (eq. 45) when `𝒜` has full row rank; the eigenvectors of `𝒜ᵀ·𝒜` of the smallest eigenvalues.
pub fn null_space_basis(a: &DMatrix<f64>) -> DMatrix<f64> {
    let n = a.ncols();
    let k = n.saturating_sub(a.nrows());
    let eigen = SymmetricEigen::new(a.transpose() * a);
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&i, &j| eigen.eigenvalues[i].total_cmp(&eigen.eigenvalues[j]));
    DMatrix::from_fn(n, k, |r, c| eigen.eigenvectors[(r, order[c])])
}

/// The decompositions at one state.
#[derive(Debug, Clone)]
pub struct Decomposition {
    /// `A_F` (8 × m) and `A_O` (8 × 6) of eq. (15), rows in `Σ_CF`.
    pub a_f: DMatrix<f64>,
    pub a_o: DMatrix<f64>,
    /// `(A_Oᵀ)⁺` (8 × 6).
    pub a_o_t_pinv: DMatrix<f64>,
    /// `K_{A_Oᵀ} = [k_1 k_2]` (8 × 2) of eq. (36).
    pub k_ao: DMatrix<f64>,
    /// `𝒜` (12 × (m + 6)), eq. (29).
    pub rolling: DMatrix<f64>,
    /// `𝒜⁻` ((m + 6) × 12), eq. (43).
    pub a_minus: DMatrix<f64>,
    /// `K_𝒜` ((m + 6) × (m − 6)), eq. (44).
    pub k_a: DMatrix<f64>,
    /// `S = [𝒜⁻·Ā_ω_C, K_𝒜]` ((m + 6) × (m − 2)), eq. (52).
    pub s: DMatrix<f64>,
    /// `Ṡ·[ω_C; v_N]` along the current motion.
    pub s_dot_w: DVector<f64>,
    /// `ω_C = (ω_Cx1, ω_Cy1, ω_Cx2, ω_Cy2)` (rad/s), eq. (34).
    pub omega_c_rad_per_s: DVector<f64>,
    /// `v_N = T_𝒜ᵀ·ν̇` (eq. 47), in the units of `ν̇`'s components.
    pub v_n: DVector<f64>,
    /// Every rank condition, in the order of [`Assumption`].
    pub checks: Vec<RankCheck>,
}

impl Decomposition {
    /// `ws` refreshed at the observed state, its velocities `ν̇ = (θ̇, v_O, ω_O)` and `T_𝒜` ⇒
    /// the decompositions, or the first essential rank condition that fails.
    pub fn new(
        model: &Model,
        ws: &Workspace,
        velocity: &DVector<f64>,
        t_a: &DMatrix<f64>,
    ) -> Result<Self, Paper002Error> {
        let m = model.joint_count();
        let mut a_f = DMatrix::zeros(8, m);
        let mut a_o = DMatrix::zeros(8, 6);
        for (c, (contact, kin)) in model.contacts().iter().zip(&ws.contacts).enumerate() {
            let finger = &model.fingers()[contact.finger];
            let (f, o) = kin.paper_rows();
            a_f.view_mut((4 * c, finger.first_dof), (4, finger.dof())).copy_from(&f);
            a_o.view_mut((4 * c, 0), (4, 6)).copy_from(&o);
        }
        let k_ao = internal_force_basis(ws);
        let rolling = rolling_matrix(model, ws);
        let mut complement = rolling.clone().insert_rows(12, t_a.ncols(), 0.0);
        complement.rows_mut(12, t_a.ncols()).copy_from(&t_a.transpose());

        let a_ft_k = a_f.transpose() * &k_ao;
        let mut with_k = a_f.clone().insert_columns(m, 2, 0.0);
        with_k.columns_mut(m, 2).copy_from(&k_ao);
        let finger_rank = rank_of(&a_f, m.min(8)).0;
        let checks = vec![
            require(check(Assumption::A4iObjectRows, &a_o, 6))?,
            check(Assumption::A5iFingerRows, &a_f, m.min(8)),
            RankCheck {
                needed: finger_rank,
                ..check(Assumption::A5iiInternalForcesInFingerRange, &with_k, finger_rank)
            },
            require(check(Assumption::Theorem3InternalForcesActuated, &a_ft_k, 2))?,
            require(check(Assumption::A6RollingRows, &rolling, 12))?,
            require(check(Assumption::Eq45Complement, &complement, m + 6))?,
        ];

        let singular = |assumption| Paper002Error::NumericallySingular { assumption };
        // Full row rank ⇒ the Moore–Penrose inverses are right inverses `Xᵀ·(X·Xᵀ)⁻¹`.
        let a_o_t_pinv = right_inverse(&a_o.transpose()).ok_or(singular(Assumption::A4iObjectRows))?;
        let a_plus = right_inverse(&rolling).ok_or(singular(Assumption::A6RollingRows))?;
        let lu = LU::new(complement);
        let n_null = t_a.ncols();
        let mut lower_identity = DMatrix::zeros(m + 6, n_null);
        lower_identity.view_mut((12, 0), (n_null, n_null)).fill_with_identity();
        let k_a = lu.solve(&lower_identity).ok_or(singular(Assumption::Eq45Complement))?;
        let a_minus = &a_plus - &k_a * (t_a.transpose() * &a_plus);
        let mut s = DMatrix::zeros(m + 6, m - 2);
        s.columns_mut(0, 4).copy_from(&(&a_minus * rolling_selector()));
        s.columns_mut(4, n_null).copy_from(&k_a);

        // 𝒜̄·S = [Ā_ω 0; 0 I] is constant (T_𝒜 constant), so Ṡ·w = −𝒜̄⁻¹·[𝒜̇·ν̇; 0].
        let rate = rolling_rate(model, ws);
        let s_dot_w = -lu
            .solve(&rate.insert_rows(12, n_null, 0.0))
            .ok_or(singular(Assumption::Eq45Complement))?;
        let all_rates = &rolling * velocity;
        let omega_c_rad_per_s = DVector::from_fn(4, |i, _| all_rates[6 * (i / 2) + 4 + i % 2]);
        let v_n = t_a.transpose() * velocity;
        Ok(Self {
            a_f,
            a_o,
            a_o_t_pinv,
            k_ao,
            rolling,
            a_minus,
            k_a,
            s,
            s_dot_w,
            omega_c_rad_per_s,
            v_n,
            checks,
        })
    }

    /// Eqs. (49)–(52): new inputs `u_ω_C` (rad/s²), `u_v_N`, `u_f_N` ⇒ joint torques and the
    /// contact force (35) they produce. With `ν̈* = S·[u_ω; u_v] + Ṡ·[ω_C; v_N]` and
    /// `g = H·ν̈* + C·ν̇ + N` split into fingers `g_F` and object `g_O`:
    /// `τ = g_F + A_Fᵀ·F_C`, `F_C = (A_Oᵀ)⁺·g_O + K_{A_Oᵀ}·u_f` — eq. (49) regrouped.
    pub fn compensate(
        &self,
        ws: &Workspace,
        u_omega: &DVector<f64>,
        u_v: &DVector<f64>,
        u_f: &DVector<f64>,
    ) -> Compensation {
        let m = self.a_f.ncols();
        let mut u = DVector::zeros(m - 2);
        u.rows_mut(0, 4).copy_from(u_omega);
        u.rows_mut(4, m - 6).copy_from(u_v);
        let acceleration = &self.s * u + &self.s_dot_w;
        // `ws.force` holds `−(C·ν̇ + N)` (evaluated at zero torque).
        let g = &ws.mass * &acceleration - &ws.force;
        let contact_force = &self.a_o_t_pinv * g.rows(m, 6) + &self.k_ao * u_f;
        let torques_nm = g.rows(0, m) + self.a_f.transpose() * &contact_force;
        Compensation {
            torques_nm,
            contact_force,
        }
    }
}

/// What the compensator commands.
#[derive(Debug, Clone, PartialEq)]
pub struct Compensation {
    pub torques_nm: DVector<f64>,
    /// The contact force (35) the torques produce, `[f_x, f_y, f_N, m_N]` per contact in `Σ_CF`.
    pub contact_force: DVector<f64>,
}

/// `X` with full row rank ⇒ `Xᵀ·(X·Xᵀ)⁻¹`.
fn right_inverse(x: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let gram = Cholesky::new(x * x.transpose())?;
    Some(gram.solve(x).transpose())
}

/// `𝒜̇·ν̇` (the rate of `𝒜·ν̇` at `ν̈ = 0`): per contact
/// `[Σ̇_CFᵀ·Δv + Σ_CFᵀ·(Ġ·ν̇)_{1..3}; (Ġ·ν̇)_4; Ṗ·(ω_F − ω_O) + P·ω̇_F|_{θ̈=0}]`.
fn rolling_rate(model: &Model, ws: &Workspace) -> DVector<f64> {
    let mut rate = DVector::zeros(12);
    for (c, (contact, kin)) in model.contacts().iter().zip(&ws.contacts).enumerate() {
        let chain = &ws.chains[contact.finger];
        let last = chain.last();
        let frame_rate = tip_frame_rate(
            &chain.link_rotation[last],
            &chain.angular_velocity_rad_per_s[last],
            &kin.normal_in_world,
            &kin.normal_rate_per_s,
        );
        let (frame, relative) = rolling_axes(ws, model, c);
        let translational = frame_rate.transpose() * kin.slip_velocity_in_world_m_per_s
            + frame.transpose() * kin.bias.fixed_rows::<3>(0);
        let rolling = frame_rate.transpose() * relative + frame.transpose() * chain.angular_bias_accel_rad_per_s2[last];
        rate.fixed_rows_mut::<3>(6 * c).copy_from(&translational);
        rate[6 * c + 3] = kin.bias[3];
        rate[6 * c + 4] = rolling.x;
        rate[6 * c + 5] = rolling.y;
    }
    rate
}

/// `K_{A_Oᵀ} = [k_1 k_2]` of eqs. (36)–(39), with `p_12 = x_c2 − x_c1` (eq. 38) and
/// `(p_12^)⁺ = −p_12^/|p_12|²`:
/// `k_1 = (Σ_CF1ᵀ·e_12, 0, Σ_CF2ᵀ·e_21, 0)`,
/// `k_2 = (Σ_CF1ᵀ·y, 1/(p_12ᵀe_1z), −Σ_CF2ᵀ·y, −1/(p_12ᵀe_2z))`, `y = (p_12^)⁺·τ_N`,
/// `τ_N = e_1z/(p_12ᵀe_1z) − e_2z/(p_12ᵀe_2z)`.
pub fn internal_force_basis(ws: &Workspace) -> DMatrix<f64> {
    let (c1, c2) = (&ws.contacts[0], &ws.contacts[1]);
    let p12 = c2.contact_point_in_world_m - c1.contact_point_in_world_m;
    let e12 = p12.normalize();
    let (e1z, e2z) = (c1.normal_in_world, c2.normal_in_world);
    let (d1, d2) = (p12.dot(&e1z), p12.dot(&e2z));
    let tau_n = e1z / d1 - e2z / d2;
    let y = -p12.cross(&tau_n) / p12.norm_squared();
    let (r1, r2) = (c1.tip_frame_in_world.transpose(), c2.tip_frame_in_world.transpose());
    let mut k = DMatrix::zeros(8, 2);
    k.fixed_view_mut::<3, 1>(0, 0).copy_from(&(r1 * e12));
    k.fixed_view_mut::<3, 1>(4, 0).copy_from(&(r2 * -e12));
    k.fixed_view_mut::<3, 1>(0, 1).copy_from(&(r1 * y));
    k[(3, 1)] = 1.0 / d1;
    k.fixed_view_mut::<3, 1>(4, 1).copy_from(&(r2 * -y));
    k[(7, 1)] = -1.0 / d2;
    k
}
