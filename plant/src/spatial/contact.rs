//! Tip–object contact: geometry, Montana's contact coordinates η and the motion constraint.
//!
//! The tip sphere (radius `r`, centre `t` on the last link `n`) touches the object surface.
//! With `d(t)` the signed distance of `t` from the surface, the contact normal
//! `n = −(outward object normal)` points from the tip into the object, the contact point is
//! `x_c = t + r·n`, and the penetration `δ = r − d(t)` is the holonomic normal constraint
//! (`δ = 0`; for a sphere `|p_O − t| = r + R`).
//!
//! **Rows.** Paper 002 eq. (14) asks, per contact, that the material points of tip and object
//! at `x_c` have the same velocity (3 rows, `v_Cx, v_Cy, v_Cz` in `Σ_CF`) and the same angular
//! velocity about `n` (1 row, `ω_Cz`). The plant imposes the translational rows in world axes,
//! `Δv = v_F(x_c) − v_O(x_c) = 0`, an invertible recombination (`Σ_CF` is a rotation) whose
//! bias `d/dt(Δv)` needs no derivative of the contact frame; [`ContactKinematics::paper_rows`]
//! gives the paper's `B_Cᵀ·D_JF` and `B_Cᵀ·D_TO` rows (eqs. 10–11, 15; `T_O = I` because the
//! object's velocities are `(v_O, ω_O)` in the world). The normal row `nᵀ·Δv = δ̇` exactly
//! (`r·n` and `x_c − t` are parallel to `n`), so position projection acts on `δ`.
//!
//! **Signs.** `G·ν̇ = 0` with `G = [A_F | −A_O]` (world rows); multipliers `λ` enter as
//! `H·ν̈ = … + Gᵀ·λ`, so the paper's contact force on the object is `F_C = −λ` (rows
//! recombined into `Σ_CF`): `f_N > 0` pushes the object along `n`.
//!
//! **η (eqs. 1–2).** Both surfaces are charted with [`sphere_chart`] (the object through
//! [`ObjectSurface::chart`]); `Σ_CF = R_n·chart_tip`, `Σ_CO = R_O·chart_object`, and
//! `ψ = atan2(−x_f·y_o, x_f·x_o)`, which makes `R_{C_O C_F}` the paper's eq. (7) block with
//! `z_f = −z_o`.

use nalgebra::{DMatrix, Matrix3, SMatrix, Vector2, Vector3, Vector4};

use super::chain::ChainKinematics;
use super::model::Finger;
use super::surface::{sphere_chart, ObjectSurface};

/// Pose and velocity of the free object.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectState {
    pub position_in_world_m: Vector3<f64>,
    /// `R_O`, object axes in the world.
    pub rotation: Matrix3<f64>,
    pub velocity_in_world_m_per_s: Vector3<f64>,
    pub angular_velocity_in_world_rad_per_s: Vector3<f64>,
}

impl Default for ObjectState {
    fn default() -> Self {
        Self {
            position_in_world_m: Vector3::zeros(),
            rotation: Matrix3::identity(),
            velocity_in_world_m_per_s: Vector3::zeros(),
            angular_velocity_in_world_rad_per_s: Vector3::zeros(),
        }
    }
}

impl ObjectState {
    /// Velocity of the object's material point at `x`.
    pub fn point_velocity(&self, x: &Vector3<f64>) -> Vector3<f64> {
        self.velocity_in_world_m_per_s
            + self
                .angular_velocity_in_world_rad_per_s
                .cross(&(x - self.position_in_world_m))
    }
}

/// Montana's contact coordinates `η_i = (α_f, α_o, ψ)` (paper 002 §2.1).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ContactCoordinates {
    /// `α_f = (u, v)` on the tip sphere (chart in the last-link frame).
    pub tip_rad: Vector2<f64>,
    /// `α_o = (u, v)` on the object surface.
    pub object_rad: Vector2<f64>,
    pub psi_rad: f64,
}

/// Everything about one contact at one state.
#[derive(Debug, Clone)]
pub struct ContactKinematics {
    /// `δ = r − d(t)`.
    pub penetration_m: f64,
    /// `n`, from the tip into the object.
    pub normal_in_world: Vector3<f64>,
    /// `ṅ`.
    pub normal_rate_per_s: Vector3<f64>,
    /// `x_c = t + r·n`.
    pub contact_point_in_world_m: Vector3<f64>,
    /// `Σ_CF`: columns `x_f, y_f, z_f = n`.
    pub tip_frame_in_world: Matrix3<f64>,
    /// `Σ_CO`: columns `x_o, y_o, z_o = −n`.
    pub object_frame_in_world: Matrix3<f64>,
    pub eta: ContactCoordinates,
    /// Rows `[Δv_x, Δv_y, Δv_z, ω_Cz]` over this finger's joints (4 × m_i).
    pub finger_rows: DMatrix<f64>,
    /// The same rows over the object's `(v_O, ω_O)`.
    pub object_rows: SMatrix<f64, 4, 6>,
    /// `Ġ·ν̇` of the rows (their rate at `ν̈ = 0`).
    pub bias: Vector4<f64>,
    /// `Δv = v_F(x_c) − v_O(x_c)`, relative velocity of the material points at the contact.
    pub slip_velocity_in_world_m_per_s: Vector3<f64>,
    /// `nᵀ·(ω_F − ω_O)`, relative spin about the normal.
    pub spin_rate_rad_per_s: f64,
}

impl ContactKinematics {
    pub fn new(finger_dof: usize) -> Self {
        Self {
            penetration_m: 0.0,
            normal_in_world: Vector3::z(),
            normal_rate_per_s: Vector3::zeros(),
            contact_point_in_world_m: Vector3::zeros(),
            tip_frame_in_world: Matrix3::identity(),
            object_frame_in_world: Matrix3::identity(),
            eta: ContactCoordinates::default(),
            finger_rows: DMatrix::zeros(4, finger_dof),
            object_rows: SMatrix::zeros(),
            bias: Vector4::zeros(),
            slip_velocity_in_world_m_per_s: Vector3::zeros(),
            spin_rate_rad_per_s: 0.0,
        }
    }

    /// Finger and object kinematics ⇒ every field.
    pub fn update(
        &mut self,
        finger: &Finger,
        chain: &ChainKinematics,
        object: &ObjectState,
        surface: &dyn ObjectSurface,
    ) {
        let last = chain.last();
        let r = finger.tip_radius_m;
        let t = chain.tip_center_in_world_m;
        let t_dot = chain.point_velocity(last, &t);
        let (p_o, rot_o) = (object.position_in_world_m, object.rotation);
        let (v_o, w_o) = (
            object.velocity_in_world_m_per_s,
            object.angular_velocity_in_world_rad_per_s,
        );
        let closest = surface.closest(&(rot_o.transpose() * (t - p_o)));
        let n = -(rot_o * closest.normal);
        let t_dot_in_object = rot_o.transpose() * (t_dot - object.point_velocity(&t));
        let n_dot = w_o.cross(&n) - rot_o * (closest.normal_gradient_per_m * t_dot_in_object);
        let x_c = t + r * n;
        let x_c_dot = t_dot + r * n_dot;
        self.penetration_m = r - closest.distance_m;
        self.normal_in_world = n;
        self.normal_rate_per_s = n_dot;
        self.contact_point_in_world_m = x_c;

        let rot_f = chain.link_rotation[last];
        let tip_chart = sphere_chart(&(rot_f.transpose() * n));
        let object_point = rot_o.transpose() * (t - p_o) - closest.distance_m * closest.normal;
        let object_chart = surface.chart(&object_point);
        self.tip_frame_in_world = rot_f * tip_chart.frame;
        self.object_frame_in_world = rot_o * object_chart.frame;
        let (x_f, x_o, y_o) = (
            self.tip_frame_in_world.column(0),
            self.object_frame_in_world.column(0),
            self.object_frame_in_world.column(1),
        );
        self.eta = ContactCoordinates {
            tip_rad: tip_chart.coordinates_rad,
            object_rad: object_chart.coordinates_rad,
            psi_rad: (-x_f.dot(&y_o)).atan2(x_f.dot(&x_o)),
        };

        for k in 0..chain.dof() {
            let column = chain.point_jacobian_column(k, &x_c);
            self.finger_rows.fixed_view_mut::<3, 1>(0, k).copy_from(&column);
            self.finger_rows[(3, k)] = n.dot(&chain.axis_in_world[k]);
        }
        self.object_rows
            .fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&-Matrix3::identity());
        self.object_rows
            .fixed_view_mut::<3, 3>(0, 3)
            .copy_from(&(x_c - p_o).cross_matrix());
        self.object_rows.fixed_view_mut::<1, 3>(3, 0).fill(0.0);
        self.object_rows.fixed_view_mut::<1, 3>(3, 3).copy_from(&-n.transpose());

        let w_f = chain.angular_velocity_rad_per_s[last];
        let alpha_f = chain.angular_bias_accel_rad_per_s2[last];
        let p_f = chain.joint_in_world_m[last];
        let tip_point_rate = chain.joint_bias_accel_m_per_s2[last]
            + alpha_f.cross(&(x_c - p_f))
            + w_f.cross(&(x_c_dot - chain.joint_velocity_m_per_s[last]));
        let object_point_rate = w_o.cross(&(x_c_dot - v_o));
        let translational = tip_point_rate - object_point_rate;
        self.bias = Vector4::new(
            translational.x,
            translational.y,
            translational.z,
            n_dot.dot(&(w_f - w_o)) + n.dot(&alpha_f),
        );
        self.slip_velocity_in_world_m_per_s = chain.point_velocity(last, &x_c) - object.point_velocity(&x_c);
        self.spin_rate_rad_per_s = n.dot(&(w_f - w_o));
    }

    /// The paper's rows in `Σ_CF` (eq. 15): `(A_F, A_O)` with `A_F·θ̇_i − A_O·ẋ_O = B_Cᵀ·V_C`.
    pub fn paper_rows(&self) -> (DMatrix<f64>, SMatrix<f64, 4, 6>) {
        let mut to_contact = SMatrix::<f64, 4, 4>::identity();
        to_contact
            .fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&self.tip_frame_in_world.transpose());
        let a_f = DMatrix::from_fn(4, self.finger_rows.ncols(), |i, k| {
            (0..4).map(|l| to_contact[(i, l)] * self.finger_rows[(l, k)]).sum()
        });
        (a_f, -(to_contact * self.object_rows))
    }

    /// Multipliers of the 4 rows ⇒ the paper's contact force on the object in `Σ_CF`:
    /// `[f_x, f_y, f_N, m_N]`.
    pub fn contact_force(&self, multipliers: &Vector4<f64>) -> Vector4<f64> {
        let force = -(self.tip_frame_in_world.transpose() * multipliers.fixed_rows::<3>(0));
        Vector4::new(force.x, force.y, force.z, -multipliers[3])
    }
}
