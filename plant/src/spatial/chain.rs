//! Kinematics and rigid-body terms of one 3-D finger (a serial chain of revolute joints).
//!
//! Link `j`'s frame is `T_j = T_{j−1}·Trans(o_j)·Rot(rpy_j)·Rot(a_j, q_j)` (`T_{−1}` = world).
//! Its origin `p_j` lies on joint `j`'s axis, whose world direction `a_j` turns everything
//! distal about `p_j`, so the Jacobian column of a point `x` on link `j ≥ k` is
//! `∂x/∂q_k = a_k × (x − p_k)` and that of the link's rotation is `a_k`. The mass matrix,
//! Coriolis and gravity terms below are `Σ_j` of the links' Newton–Euler terms pulled back
//! through these columns.

use nalgebra::{DMatrix, DVector, Matrix3, Rotation3, Unit, Vector3};

use super::model::Finger;

/// Positions, velocities and bias accelerations (those at `q̈ = 0`) of every link of one
/// finger at one `(q, q̇)`. Allocated once, refilled by [`ChainKinematics::update`].
#[derive(Debug, Clone)]
pub struct ChainKinematics {
    /// `R_j`, rotation of link frame `j` in the world.
    pub link_rotation: Vec<Matrix3<f64>>,
    /// `p_j`, origin of link frame `j` (on joint `j`'s axis).
    pub joint_in_world_m: Vec<Vector3<f64>>,
    /// `a_j`, joint `j`'s unit axis in the world.
    pub axis_in_world: Vec<Vector3<f64>>,
    /// `c_j`, link `j`'s centre of mass.
    pub com_in_world_m: Vec<Vector3<f64>>,
    /// `R_j·I_j·R_jᵀ`, link `j`'s inertia about its centre of mass in world axes.
    pub inertia_in_world_kgm2: Vec<Matrix3<f64>>,
    /// `ṗ_j`.
    pub joint_velocity_m_per_s: Vec<Vector3<f64>>,
    /// `ω_j`, link `j`'s angular velocity in the world.
    pub angular_velocity_rad_per_s: Vec<Vector3<f64>>,
    /// `p̈_j` at `q̈ = 0`.
    pub joint_bias_accel_m_per_s2: Vec<Vector3<f64>>,
    /// `ω̇_j` at `q̈ = 0`.
    pub angular_bias_accel_rad_per_s2: Vec<Vector3<f64>>,
    /// Centre of the tip sphere.
    pub tip_center_in_world_m: Vector3<f64>,
}

impl ChainKinematics {
    pub fn new(finger: &Finger) -> Self {
        let n = finger.dof();
        Self {
            link_rotation: vec![Matrix3::identity(); n],
            joint_in_world_m: vec![Vector3::zeros(); n],
            axis_in_world: vec![Vector3::zeros(); n],
            com_in_world_m: vec![Vector3::zeros(); n],
            inertia_in_world_kgm2: vec![Matrix3::zeros(); n],
            joint_velocity_m_per_s: vec![Vector3::zeros(); n],
            angular_velocity_rad_per_s: vec![Vector3::zeros(); n],
            joint_bias_accel_m_per_s2: vec![Vector3::zeros(); n],
            angular_bias_accel_rad_per_s2: vec![Vector3::zeros(); n],
            tip_center_in_world_m: Vector3::zeros(),
        }
    }

    /// Builds and fills in one call (for controllers and tests).
    pub fn at(finger: &Finger, q: &[f64], qdot: &[f64]) -> Self {
        let mut k = Self::new(finger);
        k.update(finger, q, qdot);
        k
    }

    pub fn dof(&self) -> usize {
        self.link_rotation.len()
    }

    /// `(q, q̇)` of this finger ⇒ every field (one forward pass from the world).
    pub fn update(&mut self, finger: &Finger, q: &[f64], qdot: &[f64]) {
        debug_assert_eq!(q.len(), finger.dof());
        let (mut rotation, mut origin) = (Matrix3::identity(), Vector3::zeros());
        let (mut velocity, mut omega) = (Vector3::zeros(), Vector3::zeros());
        let (mut accel, mut alpha) = (Vector3::<f64>::zeros(), Vector3::zeros());
        for (j, joint) in finger.joints.iter().enumerate() {
            // The joint origin is fixed in the parent link (or the world).
            let lever = rotation * joint.origin_in_parent_m;
            origin += lever;
            accel += alpha.cross(&lever) + omega.cross(&omega.cross(&lever));
            velocity += omega.cross(&lever);
            let joint_rotation = rotation * joint.origin_rotation;
            let axis = joint_rotation * joint.axis_in_joint;
            let turn = Rotation3::from_axis_angle(&Unit::new_unchecked(joint.axis_in_joint), q[j]);
            rotation = joint_rotation * turn.matrix();
            // The axis is fixed in the parent, so it turns at the parent's rate.
            alpha += omega.cross(&axis) * qdot[j];
            omega += axis * qdot[j];
            self.link_rotation[j] = rotation;
            self.joint_in_world_m[j] = origin;
            self.axis_in_world[j] = axis;
            self.com_in_world_m[j] = origin + rotation * joint.com_in_link_m;
            self.inertia_in_world_kgm2[j] = rotation * joint.inertia_about_com_in_link_kgm2 * rotation.transpose();
            self.joint_velocity_m_per_s[j] = velocity;
            self.angular_velocity_rad_per_s[j] = omega;
            self.joint_bias_accel_m_per_s2[j] = accel;
            self.angular_bias_accel_rad_per_s2[j] = alpha;
        }
        self.tip_center_in_world_m = origin + rotation * finger.tip_center_in_link_m;
    }

    /// Index of the last link (the tip body).
    pub fn last(&self) -> usize {
        self.dof() - 1
    }

    /// Velocity of the point of link `j` at `x`.
    pub fn point_velocity(&self, j: usize, x: &Vector3<f64>) -> Vector3<f64> {
        self.joint_velocity_m_per_s[j] + self.angular_velocity_rad_per_s[j].cross(&(x - self.joint_in_world_m[j]))
    }

    /// Acceleration at `q̈ = 0` of the point of link `j` at `x`.
    pub fn point_bias_accel(&self, j: usize, x: &Vector3<f64>) -> Vector3<f64> {
        let r = x - self.joint_in_world_m[j];
        let w = &self.angular_velocity_rad_per_s[j];
        self.joint_bias_accel_m_per_s2[j] + self.angular_bias_accel_rad_per_s2[j].cross(&r) + w.cross(&w.cross(&r))
    }

    /// `∂x/∂q_k = a_k × (x − p_k)` for a point `x` on a link at or after `k`.
    pub fn point_jacobian_column(&self, k: usize, x: &Vector3<f64>) -> Vector3<f64> {
        self.axis_in_world[k].cross(&(x - self.joint_in_world_m[k]))
    }

    /// The finger's mass matrix `H(q)` (n × n):
    /// `H_ab = Σ_{j ≥ max(a,b)} m_j·(∂c_j/∂q_a)·(∂c_j/∂q_b) + a_aᵀ·I_j·a_b`.
    pub fn mass_matrix(&self, finger: &Finger) -> DMatrix<f64> {
        let n = self.dof();
        let mut h = DMatrix::zeros(n, n);
        for (j, joint) in finger.joints.iter().enumerate() {
            let c = &self.com_in_world_m[j];
            let inertia = &self.inertia_in_world_kgm2[j];
            for a in 0..=j {
                let ja = self.point_jacobian_column(a, c);
                let ia = inertia * self.axis_in_world[a];
                for b in 0..=a {
                    let jb = self.point_jacobian_column(b, c);
                    let v = joint.mass_kg * ja.dot(&jb) + ia.dot(&self.axis_in_world[b]);
                    h[(a, b)] += v;
                    if a != b {
                        h[(b, a)] += v;
                    }
                }
            }
        }
        h
    }

    /// Coriolis and centrifugal forces `C(q, q̇)·q̇ = Σ_j J_cjᵀ·m_j·c̈_j + J_ωjᵀ·(I_j·ω̇_j + ω_j × I_j·ω_j)`
    /// with the accelerations at `q̈ = 0`.
    pub fn coriolis(&self, finger: &Finger) -> DVector<f64> {
        let mut out = DVector::zeros(self.dof());
        for (j, joint) in finger.joints.iter().enumerate() {
            let c = &self.com_in_world_m[j];
            let force = joint.mass_kg * self.point_bias_accel(j, c);
            let w = &self.angular_velocity_rad_per_s[j];
            let inertia = &self.inertia_in_world_kgm2[j];
            let moment = inertia * self.angular_bias_accel_rad_per_s2[j] + w.cross(&(inertia * w));
            for a in 0..=j {
                out[a] += self.point_jacobian_column(a, c).dot(&force) + self.axis_in_world[a].dot(&moment);
            }
        }
        out
    }

    /// Generalised gravity `N(q) = ∂V/∂q = −Σ_j m_j·J_cjᵀ·g` (left-hand side of the equations).
    pub fn gravity(&self, finger: &Finger, gravity_in_world_m_per_s2: &Vector3<f64>) -> DVector<f64> {
        let mut out = DVector::zeros(self.dof());
        for (j, joint) in finger.joints.iter().enumerate() {
            let weight = joint.mass_kg * gravity_in_world_m_per_s2;
            for a in 0..=j {
                out[a] -= self.point_jacobian_column(a, &self.com_in_world_m[j]).dot(&weight);
            }
        }
        out
    }

    /// Gravitational potential `V = −Σ_j m_j·g·c_j`.
    pub fn gravity_energy_j(&self, finger: &Finger, gravity_in_world_m_per_s2: &Vector3<f64>) -> f64 {
        finger
            .joints
            .iter()
            .zip(&self.com_in_world_m)
            .map(|(joint, c)| -joint.mass_kg * gravity_in_world_m_per_s2.dot(c))
            .sum()
    }
}
