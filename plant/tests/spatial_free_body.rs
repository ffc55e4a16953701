//! The free object alone (no fingers): the quaternion stays unit, a tumbling body with a full
//! inertia conserves energy and angular momentum, its centre of mass follows the parabola, and
//! a spin about a principal axis turns exactly as `exp(t·ω^)`.

mod spatial_support;

use handsim_plant::spatial::dynamics;
use handsim_plant::spatial::spec::{IntegratorSpec, ModelSpec};
use handsim_plant::spatial::{InitialSpec, Model, Plant};
use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use spatial_support::*;

const PERIOD_NS: u64 = 1_000_000;
const GRAVITY: [f64; 3] = [0.0, 0.0, -9.81];

fn free_body(inertia: Vec<f64>, initial: &InitialSpec) -> Plant {
    let mut object = sphere_object();
    object.inertia_about_com_kgm2 = inertia;
    let spec = ModelSpec {
        gravity_in_world_m_per_s2: GRAVITY.to_vec(),
        fingers: vec![],
        object,
        contacts: vec![],
    };
    let integrator = IntegratorSpec::Adaptive {
        relative_tolerance: 1e-12,
        absolute_tolerance: 1e-14,
    };
    Plant::new(Model::new(&spec).unwrap(), integrator, initial).unwrap()
}

fn angular_momentum(plant: &Plant) -> Vector3<f64> {
    let ws = plant.workspace();
    dynamics::object_inertia_in_world(plant.model(), &ws.object) * ws.object.angular_velocity_in_world_rad_per_s
}

#[test]
fn tumbling_body_keeps_a_unit_quaternion_energy_and_angular_momentum() {
    let initial = InitialSpec {
        object_position_in_world_m: [0.1, -0.2, 0.5],
        object_orientation_wxyz: Some([0.7, 0.1, -0.5, 0.3]),
        object_velocity_in_world_m_per_s: [0.3, 0.1, 2.0],
        object_angular_velocity_in_world_rad_per_s: [4.0, 20.0, -3.0],
        ..InitialSpec::default()
    };
    let mut plant = free_body(vec![3.2e-5, 2.6e-5, 1.9e-5, 2.0e-6, -1.0e-6, 1.5e-6], &initial);
    let l0 = angular_momentum(&plant);
    let e0 = plant.report().energy;
    let (mut worst_unit, mut worst_l, mut worst_e): (f64, f64, f64) = (0.0, 0.0, 0.0);
    for _ in 0..1000 {
        let report = plant.step(PERIOD_NS, &[]).unwrap().clone();
        let q = report.object.orientation_wxyz;
        worst_unit = worst_unit.max((q.iter().map(|v| v * v).sum::<f64>().sqrt() - 1.0).abs());
        worst_l = worst_l.max((angular_momentum(&plant) - l0).norm() / l0.norm());
        worst_e = worst_e.max((report.energy.total_j - e0.total_j).abs() / e0.kinetic_j);
    }
    let t: f64 = 1.0;
    let p = plant.report().object.position_in_world_m;
    let expected = Vector3::from(initial.object_position_in_world_m)
        + Vector3::from(initial.object_velocity_in_world_m_per_s) * t
        + Vector3::from(GRAVITY) * (0.5 * t * t);
    let parabola = (Vector3::from(p) - expected).norm();
    println!(
        "free tumble 1 s: |q| − 1 ≤ {worst_unit:.1e}, angular momentum {worst_l:.1e} relative, \
         energy {worst_e:.1e} of K0, centre of mass off the parabola by {parabola:.1e} m"
    );
    assert!(worst_unit < 1e-15);
    assert!(worst_l < 1e-9, "angular momentum drift {worst_l:e}");
    assert!(worst_e < 1e-9, "energy drift {worst_e:e}");
    assert!(parabola < 1e-12, "{parabola:e}");
}

#[test]
fn spin_about_a_principal_axis_is_a_uniform_rotation() {
    // Principal axes of a diagonal inertia are the object axes; the initial orientation maps
    // object y to the world direction `axis`.
    let q0 = UnitQuaternion::from_euler_angles(0.3, -0.4, 1.1);
    let axis = q0 * Vector3::y();
    let omega = axis * 7.0;
    let initial = InitialSpec {
        object_position_in_world_m: [0.0; 3],
        object_orientation_wxyz: Some([q0.w, q0.i, q0.j, q0.k]),
        object_angular_velocity_in_world_rad_per_s: omega.into(),
        ..InitialSpec::default()
    };
    let mut plant = free_body(vec![3.0e-5, 2.0e-5, 1.0e-5, 0.0, 0.0, 0.0], &initial);
    for _ in 0..500 {
        plant.step(PERIOD_NS, &[]).unwrap();
    }
    let q = plant.report().object.orientation_wxyz;
    let got = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[0], q[1], q[2], q[3]));
    let expected = UnitQuaternion::from_scaled_axis(omega * 0.5) * q0;
    let angle = got.angle_to(&expected);
    let r: Matrix3<f64> = got.to_rotation_matrix().into_inner();
    println!("principal spin 0.5 s: orientation off by {angle:.1e} rad");
    assert!(angle < 1e-9, "{angle:e}");
    assert!((r * r.transpose() - Matrix3::identity()).amax() < 1e-15);
}
