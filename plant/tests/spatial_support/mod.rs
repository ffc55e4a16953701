//! Models and independent geometry for the 3-D plant's tests: link poses are composed here
//! from the spec with `Isometry3` products, not with the plant's recursion.
#![allow(dead_code)]

use handsim_plant::spatial::spec::{ContactSpec, FingerSpec, JointSpec, ObjectSpec, SurfaceSpec};
use handsim_plant::spatial::{InitialSpec, ModelSpec};
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};

pub const TIP_RADIUS_M: f64 = 0.012;
pub const OBJECT_RADIUS_M: f64 = 0.03;

/// A small deterministic generator (tests must not depend on a random crate).
pub struct Lcg(pub u64);

impl Lcg {
    /// Uniform in [−1, 1).
    pub fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }

    pub fn vec(&mut self, n: usize) -> Vec<f64> {
        (0..n).map(|_| self.next()).collect()
    }

    pub fn vector3(&mut self) -> Vector3<f64> {
        Vector3::new(self.next(), self.next(), self.next())
    }
}

fn joint(origin: [f64; 3], rpy: [f64; 3], axis: [f64; 3], mass: f64, com: [f64; 3], inertia: [f64; 6]) -> JointSpec {
    JointSpec {
        origin_in_parent_m: origin.to_vec(),
        origin_rpy_rad: rpy.to_vec(),
        axis_in_joint: axis.to_vec(),
        mass_kg: mass,
        com_in_link_m: com.to_vec(),
        inertia_about_com_kgm2: inertia.to_vec(),
    }
}

/// A 3-joint finger (abduction about z, then two flexion joints about y), with off-axis
/// centres of mass, products of inertia and tilted joint frames so that nothing is special.
/// `base` and `yaw` place it in the world.
pub fn finger3(name: &str, base: [f64; 3], yaw: f64) -> FingerSpec {
    FingerSpec {
        name: name.into(),
        joints: vec![
            joint(
                base,
                [0.0, 0.0, yaw],
                [0.0, 0.0, 1.0],
                0.06,
                [0.004, 0.001, -0.002],
                [2.0e-5, 2.4e-5, 1.8e-5, 1.0e-6, -2.0e-6, 5.0e-7],
            ),
            joint(
                [0.01, 0.0, 0.005],
                [0.05, -0.1, 0.02],
                [0.0, 1.0, 0.1],
                0.05,
                [0.025, 0.002, 0.001],
                [4.0e-6, 1.2e-5, 1.1e-5, 5.0e-7, 3.0e-7, -2.0e-7],
            ),
            joint(
                [0.05, 0.0, 0.0],
                [0.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
                0.03,
                [0.018, -0.001, 0.0015],
                [2.0e-6, 6.0e-6, 5.5e-6, -2.0e-7, 1.0e-7, 1.5e-7],
            ),
        ],
        tip_radius_m: TIP_RADIUS_M,
        tip_center_in_link_m: vec![0.04, 0.0, 0.0],
    }
}

pub fn sphere_object() -> ObjectSpec {
    ObjectSpec {
        mass_kg: 0.08,
        // Deliberately not isotropic: a grasped sphere may have any mass distribution.
        inertia_about_com_kgm2: vec![3.2e-5, 2.6e-5, 2.9e-5, 2.0e-6, -1.0e-6, 1.5e-6],
        surface: SurfaceSpec::Sphere {
            radius_m: OBJECT_RADIUS_M,
        },
    }
}

pub fn contact(finger: &str) -> ContactSpec {
    ContactSpec {
        finger: finger.into(),
        friction_coefficient: 0.8,
        torsional_friction_m: 0.01,
    }
}

/// Joint angles of the two fingers in the test grasp.
pub const Q_LEFT: [f64; 3] = [0.12, 0.35, 0.55];
pub const Q_RIGHT: [f64; 3] = [-0.08, 0.3, 0.6];

/// Two 3-DoF fingers facing each other across x, gravity `gravity` along −z, both touching
/// a sphere whose centre is placed exactly at `r + R` from both tip centres.
pub fn two_finger_grasp(gravity: f64) -> (ModelSpec, InitialSpec) {
    let model = ModelSpec {
        gravity_in_world_m_per_s2: vec![0.0, 0.0, -gravity],
        fingers: vec![
            finger3("left", [-0.095, 0.0, 0.1], 0.0),
            finger3("right", [0.095, 0.004, 0.1], std::f64::consts::PI),
        ],
        object: sphere_object(),
        contacts: vec![contact("left"), contact("right")],
    };
    let t1 = tip_pose(&model.fingers[0], &Q_LEFT).translation.vector;
    let t2 = tip_pose(&model.fingers[1], &Q_RIGHT).translation.vector;
    let mid = 0.5 * (t1 + t2);
    let half = 0.5 * (t2 - t1).norm();
    let reach = TIP_RADIUS_M + OBJECT_RADIUS_M;
    // Any direction normal to t2 − t1: the one closest to +z keeps the object above the tips.
    let d = (t2 - t1).normalize();
    let up = (Vector3::z() - d * d.z).normalize();
    let centre = mid + up * (reach * reach - half * half).sqrt();
    let initial = InitialSpec {
        q_rad: vec![Q_LEFT.to_vec(), Q_RIGHT.to_vec()],
        object_position_in_world_m: centre.into(),
        object_orientation_wxyz: Some([0.9, 0.2, -0.3, 0.25].map(|v| v / (0.81f64 + 0.04 + 0.09 + 0.0625).sqrt())),
        ..InitialSpec::default()
    };
    (model, initial)
}

/// Pose of link `j`'s frame, composed independently from the spec.
pub fn link_poses(finger: &FingerSpec, q: &[f64]) -> Vec<Isometry3<f64>> {
    let mut pose = Isometry3::identity();
    finger
        .joints
        .iter()
        .zip(q)
        .map(|(j, &qj)| {
            let o = &j.origin_in_parent_m;
            let r = &j.origin_rpy_rad;
            let origin = Isometry3::from_parts(
                Translation3::new(o[0], o[1], o[2]),
                UnitQuaternion::from_euler_angles(r[0], r[1], r[2]),
            );
            let axis = nalgebra::Unit::new_normalize(Vector3::from_column_slice(&j.axis_in_joint));
            let turn = Isometry3::from_parts(Translation3::identity(), UnitQuaternion::from_axis_angle(&axis, qj));
            pose = pose * origin * turn;
            pose
        })
        .collect()
}

pub fn tip_pose(finger: &FingerSpec, q: &[f64]) -> Isometry3<f64> {
    let last = *link_poses(finger, q).last().unwrap();
    let c = &finger.tip_center_in_link_m;
    last * Isometry3::from_parts(Translation3::new(c[0], c[1], c[2]), UnitQuaternion::identity())
}

pub fn inertia_matrix(v: &[f64]) -> Matrix3<f64> {
    Matrix3::new(v[0], v[3], v[4], v[3], v[1], v[5], v[4], v[5], v[2])
}

/// Angular velocity from rotations a step `h` before and after: `log(R₊·R₋ᵀ)/(2h)`, through
/// the quaternion's `atan2` (an `acos` of the trace loses half the digits at small angles).
pub fn angular_velocity(before: &Rotation3<f64>, after: &Rotation3<f64>, h: f64) -> Vector3<f64> {
    let turn = UnitQuaternion::from_rotation_matrix(&(after * before.inverse()));
    let (v, w) = (turn.imag(), turn.w);
    if v.norm() == 0.0 {
        return Vector3::zeros();
    }
    v.normalize() * (2.0 * v.norm().atan2(w)) / (2.0 * h)
}

/// `q + s·q̇` for a list of lists.
pub fn advance(q: &[f64], qdot: &[f64], s: f64) -> Vec<f64> {
    q.iter().zip(qdot).map(|(a, b)| a + s * b).collect()
}
