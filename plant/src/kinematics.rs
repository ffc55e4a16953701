//! Planar serial-chain kinematics and rigid-body terms of one finger.
//!
//! Joint `m` sits at `p_m` (`p_1` = base); link `j` points along `β_j = β_b + s·Σ_{k≤j} q_k`.
//! Turning joint `m` rotates everything distal about `p_m` at rate `s·q̇_m`, so the Jacobian
//! column of any distal point `x` is `∂x/∂q_m = s·(x − p_m)⊥` with `(a, b)⊥ = (−b, a)`.
//! This one identity gives the tip Jacobian, the mass matrix and the gravity vector below.

use nalgebra::{DMatrix, DVector, Vector2};

use crate::model::Finger;

/// `(a, b)⊥ = (−b, a)`: rotation by +90°.
pub fn perp(v: Vector2<f64>) -> Vector2<f64> {
    Vector2::new(-v.y, v.x)
}

/// Unit vector at angle `a`.
pub fn unit(a: f64) -> Vector2<f64> {
    Vector2::new(a.cos(), a.sin())
}

/// Positions, rates and bias accelerations of one finger at one `(q, q̇)`.
/// Allocated once per finger, refilled by [`FingerKinematics::update`].
#[derive(Debug, Clone)]
pub struct FingerKinematics {
    sign: f64,
    /// `p_j`, position of joint `j` (index 0 = base).
    pub joint_in_world: Vec<Vector2<f64>>,
    /// `β_j`, absolute angle of link `j`.
    pub link_angle_rad: Vec<f64>,
    /// `(cos β_j, sin β_j)`, unit vector along link `j`.
    pub link_direction_in_world: Vec<Vector2<f64>>,
    /// `β̇_j`.
    pub link_rate_rad_per_s: Vec<f64>,
    /// `c_j`, centre of mass of link `j`.
    pub com_in_world: Vec<Vector2<f64>>,
    /// Acceleration of `c_j` when `q̈ = 0` (centripetal terms).
    pub com_bias_accel: Vec<Vector2<f64>>,
    /// `O`, centre of the tip hemisphere (distal end of the last link).
    pub tip_center_in_world: Vector2<f64>,
    /// `Ȯ`.
    pub tip_velocity: Vector2<f64>,
    /// `J̇_O·q̇`, acceleration of `O` when `q̈ = 0`.
    pub tip_bias_accel: Vector2<f64>,
}

impl FingerKinematics {
    pub fn new(finger: &Finger) -> Self {
        let n = finger.dof();
        Self {
            sign: finger.sign,
            joint_in_world: vec![Vector2::zeros(); n],
            link_angle_rad: vec![0.0; n],
            link_direction_in_world: vec![Vector2::zeros(); n],
            link_rate_rad_per_s: vec![0.0; n],
            com_in_world: vec![Vector2::zeros(); n],
            com_bias_accel: vec![Vector2::zeros(); n],
            tip_center_in_world: Vector2::zeros(),
            tip_velocity: Vector2::zeros(),
            tip_bias_accel: Vector2::zeros(),
        }
    }

    /// Builds and fills in one call (for controllers and tests).
    pub fn at(finger: &Finger, q: &[f64], qdot: &[f64]) -> Self {
        let mut k = Self::new(finger);
        k.update(finger, q, qdot);
        k
    }

    /// `(q, q̇)` of this finger ⇒ every field.
    pub fn update(&mut self, finger: &Finger, q: &[f64], qdot: &[f64]) {
        self.update_positions(finger, q);
        self.update_rates(finger, qdot);
    }

    /// `q` ⇒ link angles and directions, joint, centre-of-mass and tip-centre positions.
    pub fn update_positions(&mut self, finger: &Finger, q: &[f64]) {
        let n = finger.dof();
        let (q, joints, angles) = (&q[..n], &mut self.joint_in_world[..n], &mut self.link_angle_rad[..n]);
        let (directions, coms) = (&mut self.link_direction_in_world[..n], &mut self.com_in_world[..n]);
        let s = finger.sign;
        let mut angle = finger.base_link_angle_rad;
        for j in 0..n {
            angle += s * q[j];
            angles[j] = angle;
            directions[j] = unit(angle);
        }
        let mut joint = finger.base_in_world;
        for (j, link) in finger.links.iter().enumerate() {
            let u = directions[j];
            joints[j] = joint;
            coms[j] = joint + link.com_m * u;
            joint += link.length_m * u;
        }
        self.tip_center_in_world = joint;
    }

    /// Link directions (from [`Self::update_positions`]) and `q̇` ⇒ link rates, tip velocity and
    /// the centripetal (`q̈ = 0`) accelerations.
    pub fn update_rates(&mut self, finger: &Finger, qdot: &[f64]) {
        let n = finger.dof();
        let (qdot, directions) = (&qdot[..n], &self.link_direction_in_world[..n]);
        let (rates, com_accels) = (&mut self.link_rate_rad_per_s[..n], &mut self.com_bias_accel[..n]);
        let s = finger.sign;
        let mut rate = 0.0;
        let mut velocity = Vector2::zeros();
        // Centripetal acceleration of the current joint, accumulated link by link.
        let mut bias = Vector2::zeros();
        for (j, link) in finger.links.iter().enumerate() {
            rate += s * qdot[j];
            let u = directions[j];
            rates[j] = rate;
            com_accels[j] = bias - link.com_m * rate * rate * u;
            velocity += link.length_m * rate * perp(u);
            bias -= link.length_m * rate * rate * u;
        }
        self.tip_velocity = velocity;
        self.tip_bias_accel = bias;
    }

    pub fn dof(&self) -> usize {
        self.link_angle_rad.len()
    }

    /// `β_n`, absolute angle of the last link (the tip body's orientation).
    pub fn tip_angle_rad(&self) -> f64 {
        *self.link_angle_rad.last().expect("a finger has links")
    }

    /// `β̇_n`.
    pub fn tip_rate_rad_per_s(&self) -> f64 {
        *self.link_rate_rad_per_s.last().expect("a finger has links")
    }

    /// `∂β_n/∂q_m = s` for every joint.
    pub fn sign(&self) -> f64 {
        self.sign
    }

    /// Column `m` of the tip-centre Jacobian `J_O = ∂O/∂q`.
    pub fn tip_jacobian_column(&self, m: usize) -> Vector2<f64> {
        self.tip_column_about(self.joint_in_world[m])
    }

    /// The columns of `J_O = ∂O/∂q`, in joint order.
    pub fn tip_jacobian_columns(&self) -> impl Iterator<Item = Vector2<f64>> + '_ {
        self.joint_in_world.iter().map(|&p| self.tip_column_about(p))
    }

    /// `s·(O − p)⊥`: the tip centre's Jacobian column of the joint at `p`.
    fn tip_column_about(&self, joint: Vector2<f64>) -> Vector2<f64> {
        self.sign * perp(self.tip_center_in_world - joint)
    }

    /// `J_O = ∂O/∂q` (2 × n).
    pub fn tip_jacobian(&self) -> DMatrix<f64> {
        let n = self.dof();
        DMatrix::from_fn(2, n, |r, m| self.tip_jacobian_column(m)[r])
    }

    /// `p_{a+1}` for joint `a` (the tip centre after the last joint).
    fn next_joint(&self, a: usize) -> Vector2<f64> {
        self.joint_in_world
            .get(a + 1)
            .copied()
            .unwrap_or(self.tip_center_in_world)
    }

    /// Writes this finger's mass matrix `H(q)` into `mass` at rows/cols `offset..offset+n`:
    /// `H_ab = Σ_{j ≥ max(a,b)} m_j·(c_j − p_a)·(c_j − p_b) + I_j`, in O(n²) from the distal
    /// subchains (composite rigid bodies): with `M_b = Σ_{j≥b} m_j`, `S_b = Σ_{j≥b} m_j·(c_j − p_b)`
    /// and `J_b = Σ_{j≥b} m_j·|c_j − p_b|² + I_j` (parallel axes from joint `b+1` to `b`),
    /// `H_bb = J_b` and `H_ab = J_b + (p_b − p_a)·S_b` for `a < b`.
    pub fn add_mass_matrix(&self, finger: &Finger, mass: &mut DMatrix<f64>, offset: usize) {
        let stride = mass.nrows();
        let mass = mass.as_mut_slice(); // column-major: (r, c) at r + c·stride
        let n = self.dof();
        let (links, joints, coms) = (&finger.links[..n], &self.joint_in_world[..n], &self.com_in_world[..n]);
        let (mut mass_kg, mut moment, mut inertia) = (0.0, Vector2::zeros(), 0.0);
        for b in (0..n).rev() {
            let (link, p_b) = (&links[b], joints[b]);
            let d = self.next_joint(b) - p_b;
            let c = coms[b] - p_b;
            inertia +=
                2.0 * d.dot(&moment) + mass_kg * d.norm_squared() + link.mass_kg * c.norm_squared() + link.inertia_kgm2;
            moment += mass_kg * d + link.mass_kg * c;
            mass_kg += link.mass_kg;
            let (row_b, column_b) = (offset + b, (offset + b) * stride);
            mass[row_b + column_b] = inertia;
            for (a, p_a) in joints[..b].iter().enumerate() {
                let h = inertia + (p_b - p_a).dot(&moment);
                mass[offset + a + column_b] = h;
                mass[row_b + (offset + a) * stride] = h;
            }
        }
    }

    /// Coriolis and centripetal forces `C(q, q̇)·q̇ = Σ_j m_j·J_{c_j}ᵀ·c̈_j|_{q̈=0}` (link
    /// rotations add nothing: `∂β_j/∂q` is constant), written into `out[offset..offset+n]`:
    /// `(C·q̇)_a = s·Σ_{j≥a} m_j·(c_j − p_a)⊥·c̈_j`, accumulated from the tip with
    /// `B_a = Σ_{j≥a} m_j·c̈_j`.
    pub fn coriolis(&self, finger: &Finger, out: &mut DVector<f64>, offset: usize) {
        let n = self.dof();
        let out = &mut out.as_mut_slice()[offset..offset + n];
        let (links, joints, coms) = (&finger.links[..n], &self.joint_in_world[..n], &self.com_in_world[..n]);
        let accels = &self.com_bias_accel[..n];
        let (mut weighted_accel, mut h) = (Vector2::zeros(), 0.0);
        for a in (0..n).rev() {
            let (link, p_a, accel) = (&links[a], joints[a], accels[a]);
            h += perp(self.next_joint(a) - p_a).dot(&weighted_accel) + link.mass_kg * perp(coms[a] - p_a).dot(&accel);
            weighted_accel += link.mass_kg * accel;
            out[a] = self.sign * h;
        }
    }

    /// Generalised gravity `g(q) = ∂V/∂q` with `V = Σ m_j·g·y_{c_j}` (the sign that appears on
    /// the left of `H·q̈ + C·q̇ + g = τ`), written into `out[offset..offset+n]`:
    /// `g_a = s·g·Σ_{j≥a} m_j·(c_j − p_a)_x`, accumulated from the tip.
    pub fn gravity(&self, finger: &Finger, gravity_m_per_s2: f64, out: &mut DVector<f64>, offset: usize) {
        let n = self.dof();
        let out = &mut out.as_mut_slice()[offset..offset + n];
        let (links, joints, coms) = (&finger.links[..n], &self.joint_in_world[..n], &self.com_in_world[..n]);
        let (mut mass_kg, mut moment_x) = (0.0, 0.0);
        for a in (0..n).rev() {
            let (link, p_a) = (&links[a], joints[a]);
            moment_x += mass_kg * (self.next_joint(a).x - p_a.x) + link.mass_kg * (coms[a].x - p_a.x);
            mass_kg += link.mass_kg;
            out[a] = self.sign * gravity_m_per_s2 * moment_x;
        }
    }

    /// Gravitational potential `Σ m_j·g·y_{c_j}`.
    pub fn gravity_energy_j(&self, finger: &Finger, gravity_m_per_s2: f64) -> f64 {
        finger
            .links
            .iter()
            .zip(&self.com_in_world)
            .map(|(l, c)| l.mass_kg * gravity_m_per_s2 * c.y)
            .sum()
    }
}
