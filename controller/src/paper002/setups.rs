//! Closed-loop cases of paper 002 against the 3-D plant: two fingers of chosen DoF facing each
//! other across `x`, a sphere held between their tips under gravity, gains and targets. A
//! scenario loader (or a test) builds the plant from `model`, `initial`, `integrator` and runs
//! [`super::Paper002`] with `gains` every `period_ns` for `duration_s`.

use handsim_plant::spatial::spec::{ContactSpec, FingerSpec, IntegratorSpec, JointSpec, ObjectSpec, SurfaceSpec};
use handsim_plant::spatial::{InitError, InitialSpec, Model, ModelError, ModelSpec, Plant};
use nalgebra::{Rotation3, Unit, Vector3};

use super::{Paper002Gains, RegulatedPoint};

pub const TIP_RADIUS_M: f64 = 0.012;
pub const OBJECT_RADIUS_M: f64 = 0.03;
pub const GRAVITY_M_PER_S2: f64 = 9.81;

/// One closed-loop case.
#[derive(Debug, Clone, PartialEq)]
pub struct Setup {
    pub model: ModelSpec,
    pub initial: InitialSpec,
    pub integrator: IntegratorSpec,
    pub period_ns: u64,
    pub duration_s: f64,
    pub gains: Paper002Gains,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SetupError {
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error(transparent)]
    Init(#[from] InitError),
}

/// A joint of the fingers below: light links, centres of mass off the axes, products of inertia.
fn joint(origin_m: [f64; 3], rpy_rad: [f64; 3], axis: [f64; 3], mass_kg: f64, com_m: [f64; 3]) -> JointSpec {
    let i = mass_kg * 1e-4;
    JointSpec {
        origin_in_parent_m: origin_m.to_vec(),
        origin_rpy_rad: rpy_rad.to_vec(),
        axis_in_joint: axis.to_vec(),
        mass_kg,
        com_in_link_m: com_m.to_vec(),
        inertia_about_com_kgm2: vec![0.3 * i, 1.1 * i, 1.0 * i, 0.02 * i, -0.03 * i, 0.01 * i],
    }
}

/// A finger at `base_m` turned by `base_rpy_rad`: abduction about `z`, two flexion joints
/// about `y` (links along `x`), and with `twist` a fourth joint about the distal link's `x`
/// axis, off which the tip sits. The distal link frame is rolled by π/2 about `x` so that the
/// contact normal is near the equator of the tip's chart (its poles are on the link's `z`).
fn finger(name: &str, base_m: [f64; 3], base_rpy_rad: [f64; 3], twist: bool) -> FingerSpec {
    let roll = [std::f64::consts::FRAC_PI_2, 0.0, 0.0];
    let mut joints = vec![
        joint(base_m, base_rpy_rad, [0.0, 0.0, 1.0], 0.05, [0.004, 0.001, -0.002]),
        joint(
            [0.01, 0.0, 0.005],
            [0.04, -0.08, 0.02],
            [0.0, 1.0, 0.05],
            0.04,
            [0.025, 0.002, 0.001],
        ),
    ];
    let tip_center_in_link_m = if twist {
        joints.push(joint(
            [0.05, 0.0, 0.0],
            [0.0; 3],
            [0.0, 1.0, 0.0],
            0.03,
            [0.018, -0.001, 0.0015],
        ));
        joints.push(joint(
            [0.02, 0.0, 0.0],
            roll,
            [1.0, 0.0, 0.0],
            0.02,
            [0.012, 0.001, 0.002],
        ));
        vec![0.025, 0.0, 0.006]
    } else {
        // Rolled by π/2 about x, the parent's y is the joint frame's −z.
        joints.push(joint(
            [0.05, 0.0, 0.0],
            roll,
            [0.0, 0.0, -1.0],
            0.03,
            [0.018, -0.001, 0.0015],
        ));
        vec![0.045, 0.0, 0.0]
    };
    FingerSpec {
        name: name.into(),
        joints,
        tip_radius_m: TIP_RADIUS_M,
        tip_center_in_link_m,
    }
}

/// Both fingers yawed by 0.4 rad towards +y: facing each other across `x` with parallel
/// flexion axes, fingers and a rigidly held object would form a planar four-bar linkage, a
/// motion with `V_C = 0` at both contacts (`𝒜` nearly singular, Assumption 6; `S` then maps
/// rolling rates to joint rates 40 times larger).
const LEFT_BASE_RPY_RAD: [f64; 3] = [0.0, 0.0, 0.4];
const RIGHT_BASE_RPY_RAD: [f64; 3] = [0.0, 0.0, std::f64::consts::PI - 0.4];

/// Tip centre of a finger spec at `q` (composed from the spec, for placing the object).
fn tip_center(finger: &FingerSpec, q: &[f64]) -> Vector3<f64> {
    let (mut rotation, mut origin) = (Rotation3::identity(), Vector3::zeros());
    for (j, qj) in finger.joints.iter().zip(q) {
        let v = |x: &[f64]| Vector3::new(x[0], x[1], x[2]);
        origin += rotation * v(&j.origin_in_parent_m);
        let rpy = v(&j.origin_rpy_rad);
        let axis = Unit::new_normalize(v(&j.axis_in_joint));
        rotation =
            rotation * Rotation3::from_euler_angles(rpy.x, rpy.y, rpy.z) * Rotation3::from_axis_angle(&axis, *qj);
    }
    let c = &finger.tip_center_in_link_m;
    origin + rotation * Vector3::new(c[0], c[1], c[2])
}

/// Two fingers, a sphere touching both tips above them, at rest.
fn grasp(left: FingerSpec, q_left: &[f64], right: FingerSpec, q_right: &[f64]) -> (ModelSpec, InitialSpec) {
    let contact = |finger: &str| ContactSpec {
        finger: finger.into(),
        friction_coefficient: 0.8,
        torsional_friction_m: 0.01,
    };
    let (t1, t2) = (tip_center(&left, q_left), tip_center(&right, q_right));
    let model = ModelSpec {
        gravity_in_world_m_per_s2: vec![0.0, 0.0, -GRAVITY_M_PER_S2],
        contacts: vec![contact(&left.name), contact(&right.name)],
        fingers: vec![left, right],
        object: ObjectSpec {
            mass_kg: 0.05,
            inertia_about_com_kgm2: vec![1.9e-5, 1.7e-5, 1.8e-5, 1.0e-6, -5.0e-7, 8.0e-7],
            surface: SurfaceSpec::Sphere {
                radius_m: OBJECT_RADIUS_M,
            },
        },
    };
    // The centre is at r + R from both tip centres: on a circle about t2 − t1; its highest point.
    let reach = TIP_RADIUS_M + OBJECT_RADIUS_M;
    let d = (t2 - t1).normalize();
    let up = (Vector3::z() - d * d.z).normalize();
    let half = 0.5 * (t2 - t1).norm();
    let centre = 0.5 * (t1 + t2) + up * (reach * reach - half * half).sqrt();
    let initial = InitialSpec {
        q_rad: vec![q_left.to_vec(), q_right.to_vec()],
        object_position_in_world_m: centre.into(),
        // The object's z axis near the world's −y: both contacts near its equator, away from the
        // chart's poles.
        object_orientation_wxyz: Some([0.7, 0.68, 0.1, -0.08]),
        ..InitialSpec::default()
    };
    (model, initial)
}

/// The initial contact coordinates `η` of a grasp (from the plant, for targets relative to them).
fn initial_eta(
    model: &ModelSpec,
    initial: &InitialSpec,
    integrator: IntegratorSpec,
) -> Result<Vec<[f64; 5]>, SetupError> {
    let plant = Plant::new(Model::new(model)?, integrator, initial)?;
    Ok(plant.report().contacts.iter().map(|c| c.eta_rad).collect())
}

/// Targets of the `side` coordinates: the initial ones moved by `offset_rad` (per contact).
fn targets(eta: &[[f64; 5]], side: RegulatedPoint, offset_rad: [[f64; 2]; 2]) -> [[f64; 2]; 2] {
    let i = side.offset();
    [0, 1].map(|c| [eta[c][i] + offset_rad[c][0], eta[c][i + 1] + offset_rad[c][1]])
}

/// Where the contacts move on the tips (rad; ≈ 1 mm on a 12 mm tip). Moving them as far on the
/// object (`α_o`, 2.5 times the arc) takes the fingers near the singular grasps of Assumption 6.
pub const OFFSETS_RAD: [[f64; 2]; 2] = [[0.08, -0.1], [-0.06, 0.1]];

const INTEGRATOR: IntegratorSpec = IntegratorSpec::Rk4 { substeps: 2 };

/// The null motion `v_Nd = a·sin(2π·f·t)` of the cases with `m > 6`: amplitude per component
/// (units of `ν̇`), frequency, and the gain `k_v`.
const NULL_MOTION_AMPLITUDE: f64 = 0.05;
const NULL_MOTION_FREQUENCY_HZ: f64 = 0.5;
const K_V_PER_S: f64 = 20.0;

/// The sphere between a left and a right finger, each with a distal twist joint or not; the
/// contacts rolled to [`OFFSETS_RAD`] on the tips with `f_N1 = 1.5 N` (the sphere weighs
/// 0.49 N) and, when `m > 6`, every component of `v_N` tracking the null motion above.
fn sphere_grasp(left_twist: bool, right_twist: bool) -> Result<Setup, SetupError> {
    let (q_left, q_right) = ([0.0, 0.5, 0.6, 0.2], [0.0, 0.52, 0.55, -0.2]);
    let dof = |twist: bool| if twist { 4 } else { 3 };
    let (model, initial) = grasp(
        finger("left", [-0.11, 0.0, 0.1], LEFT_BASE_RPY_RAD, left_twist),
        &q_left[..dof(left_twist)],
        finger("right", [0.11, 0.005, 0.1], RIGHT_BASE_RPY_RAD, right_twist),
        &q_right[..dof(right_twist)],
    );
    let eta = initial_eta(&model, &initial, INTEGRATOR)?;
    let null_dof = dof(left_twist) + dof(right_twist) - 6;
    Ok(Setup {
        gains: Paper002Gains {
            f_n1_d_n: 1.5,
            f_n2_d_nm2: 0.0,
            k_omega_per_s: 40.0,
            k_alpha_per_s: 4.0,
            regulated: RegulatedPoint::Tip,
            alpha_d_rad: targets(&eta, RegulatedPoint::Tip, OFFSETS_RAD),
            k_v_per_s: K_V_PER_S,
            v_n_amplitude: vec![NULL_MOTION_AMPLITUDE; null_dof],
            v_n_frequency_hz: NULL_MOTION_FREQUENCY_HZ,
        },
        model,
        initial,
        integrator: INTEGRATOR,
        period_ns: 1_000_000,
        duration_s: 2.0,
    })
}

/// `m = 6`: two 3-DoF fingers; no null motion.
pub fn two_three_dof_fingers() -> Result<Setup, SetupError> {
    sphere_grasp(false, false)
}

/// `m = 7`: a 4-DoF finger (with a distal twist) and a 3-DoF one; `v_N` has one component.
pub fn four_and_three_dof_fingers() -> Result<Setup, SetupError> {
    sphere_grasp(true, false)
}

/// `m = 8`: two 4-DoF fingers; `A_F` has full row rank, so Assumption 5 (ii) holds.
pub fn two_four_dof_fingers() -> Result<Setup, SetupError> {
    sphere_grasp(true, true)
}
