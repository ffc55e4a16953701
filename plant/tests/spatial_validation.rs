//! Bad input to the 3-D plant: every error names the offending key and carries its value.

mod spatial_support;

use handsim_plant::simulation::StepError;
use handsim_plant::spatial::plant::InitError;
use handsim_plant::spatial::spec::{InconsistentInitial, IntegratorSpec};
use handsim_plant::spatial::{Model, ModelError, ModelSpec, Plant};
use spatial_support::*;

const RK4: IntegratorSpec = IntegratorSpec::Rk4 { substeps: 1 };

fn model_error(edit: impl FnOnce(&mut ModelSpec)) -> ModelError {
    let (mut spec, _) = two_finger_grasp(9.81);
    edit(&mut spec);
    let err = Model::new(&spec).expect_err("invalid spec accepted");
    println!("{err}");
    err
}

fn key_of(err: &ModelError) -> String {
    match err {
        ModelError::NotPositive { key, .. }
        | ModelError::NotFinite { key, .. }
        | ModelError::Length { key, .. }
        | ModelError::ZeroAxis { key, .. }
        | ModelError::NotPositiveDefinite { key, .. }
        | ModelError::NoJoints { key }
        | ModelError::DuplicateFinger { key, .. }
        | ModelError::UnknownFinger { key, .. }
        | ModelError::DuplicateContact { key, .. } => key.clone(),
    }
}

#[test]
fn the_test_grasp_is_valid() {
    let (spec, initial) = two_finger_grasp(9.81);
    Plant::new(Model::new(&spec).unwrap(), RK4, &initial).unwrap();
}

#[test]
fn masses_must_be_positive() {
    let err = model_error(|s| s.fingers[1].joints[2].mass_kg = 0.0);
    assert_eq!(
        err,
        ModelError::NotPositive {
            key: "model.fingers[1].joints[2].mass_kg".into(),
            value: 0.0
        }
    );
    let err = model_error(|s| s.object.mass_kg = -0.1);
    assert_eq!(key_of(&err), "model.object.mass_kg");
    assert!(err.to_string().contains("-0.1"));
    let err = model_error(|s| s.fingers[0].tip_radius_m = f64::NAN);
    assert_eq!(key_of(&err), "model.fingers[0].tip_radius_m");
}

#[test]
fn inertias_must_be_symmetric_positive_definite() {
    // Positive diagonal, but the products make it indefinite.
    let bad = vec![1e-5, 1e-5, 1e-5, 2e-5, 0.0, 0.0];
    let err = model_error(|s| s.fingers[0].joints[1].inertia_about_com_kgm2 = bad.clone());
    match &err {
        ModelError::NotPositiveDefinite {
            key,
            value,
            min_eigenvalue,
        } => {
            assert_eq!(key, "model.fingers[0].joints[1].inertia_about_com_kgm2");
            assert_eq!(value, &bad);
            assert!((min_eigenvalue + 1e-5).abs() < 1e-12, "{min_eigenvalue}");
        }
        other => panic!("{other:?}"),
    }
    let err = model_error(|s| s.object.inertia_about_com_kgm2 = vec![1e-5, 1e-5, 0.0, 0.0, 0.0, 0.0]);
    assert_eq!(key_of(&err), "model.object.inertia_about_com_kgm2");
}

#[test]
fn joint_axes_need_a_norm() {
    let err = model_error(|s| s.fingers[1].joints[0].axis_in_joint = vec![0.0, 0.0, 0.0]);
    assert_eq!(
        err,
        ModelError::ZeroAxis {
            key: "model.fingers[1].joints[0].axis_in_joint".into(),
            value: vec![0.0; 3],
            norm: 0.0
        }
    );
}

#[test]
fn vectors_must_have_their_length() {
    let err = model_error(|s| s.fingers[0].joints[2].com_in_link_m = vec![0.01, 0.0]);
    assert_eq!(
        err,
        ModelError::Length {
            key: "model.fingers[0].joints[2].com_in_link_m".into(),
            expected: 3,
            got: 2
        }
    );
    let err = model_error(|s| s.object.inertia_about_com_kgm2.push(0.0));
    assert_eq!(
        err,
        ModelError::Length {
            key: "model.object.inertia_about_com_kgm2".into(),
            expected: 6,
            got: 7
        }
    );
    let err = model_error(|s| s.gravity_in_world_m_per_s2 = vec![-9.81]);
    assert_eq!(key_of(&err), "model.gravity_in_world_m_per_s2");
    let err = model_error(|s| s.fingers[1].joints[1].origin_rpy_rad = vec![0.0, f64::INFINITY, 0.0]);
    assert_eq!(
        err,
        ModelError::NotFinite {
            key: "model.fingers[1].joints[1].origin_rpy_rad[1]".into(),
            value: f64::INFINITY
        }
    );
}

#[test]
fn fingers_and_contacts_are_named_consistently() {
    let err = model_error(|s| s.contacts[1].finger = "thumb".into());
    assert_eq!(key_of(&err), "model.contacts[1].finger");
    assert!(err.to_string().contains("thumb") && err.to_string().contains("left, right"));
    let err = model_error(|s| s.fingers[1].name = "left".into());
    assert_eq!(key_of(&err), "model.fingers[1].name");
    let err = model_error(|s| s.contacts[1].finger = "left".into());
    assert!(matches!(err, ModelError::DuplicateContact { .. }));
    let err = model_error(|s| s.fingers[0].joints.clear());
    assert_eq!(key_of(&err), "model.fingers[0].joints");
}

/// A start with the object 1 mm higher: the error names the finger and the gap, measured here
/// independently; `inconsistent = "project"` moves the state onto the constraints instead.
#[test]
fn tips_off_the_sphere_are_an_error_or_projected() {
    let (spec, mut initial) = two_finger_grasp(9.81);
    initial.object_position_in_world_m[2] += 1e-3;
    let model = Model::new(&spec).unwrap();
    let err = Plant::new(model.clone(), RK4, &initial)
        .err()
        .expect("off-surface start accepted");
    println!("{err}");
    let t = tip_pose(&spec.fingers[0], &Q_LEFT).translation.vector;
    let expected_gap =
        (nalgebra::Vector3::from(initial.object_position_in_world_m) - t).norm() - TIP_RADIUS_M - OBJECT_RADIUS_M;
    match err {
        InitError::OffSurface { finger, gap_m } => {
            assert_eq!(finger, "left");
            assert!(
                (gap_m - expected_gap).abs() < 1e-15 && gap_m > 5e-4,
                "{gap_m} vs {expected_gap}"
            );
        }
        other => panic!("{other:?}"),
    }
    initial.inconsistent = InconsistentInitial::Project;
    let plant = Plant::new(model, RK4, &initial).unwrap();
    let r = plant.report();
    assert!(r.residuals.position_max_m < 1e-15 && r.residuals.velocity_max_m_or_rad_per_s < 1e-15);
    let moved = plant.data().initial_adjustment.position_change;
    // Mass-weighted: the light fingers move (radians) more than the object (metres).
    assert!(moved > 5e-4 && moved < 0.1, "{moved}");
}

#[test]
fn an_initial_velocity_that_breaks_rolling_is_an_error_or_projected() {
    let (spec, mut initial) = two_finger_grasp(9.81);
    initial.object_velocity_in_world_m_per_s = [0.0, 0.01, 0.0];
    let model = Model::new(&spec).unwrap();
    let err = Plant::new(model.clone(), RK4, &initial).err().unwrap();
    assert!(
        matches!(err, InitError::InconsistentVelocity { violation } if violation > 1e-3),
        "{err:?}"
    );
    initial.inconsistent = InconsistentInitial::Project;
    let plant = Plant::new(model, RK4, &initial).unwrap();
    assert!(plant.report().residuals.velocity_max_m_or_rad_per_s < 1e-15);
    assert!(plant.data().initial_adjustment.velocity_change > 1e-3);
}

#[test]
fn initial_lists_and_quaternion_are_checked() {
    let (spec, initial) = two_finger_grasp(9.81);
    let model = Model::new(&spec).unwrap();
    let try_with = |edit: &dyn Fn(&mut handsim_plant::spatial::InitialSpec)| {
        let mut i = initial.clone();
        edit(&mut i);
        Plant::new(model.clone(), RK4, &i)
            .err()
            .expect("bad initial state accepted")
    };
    assert!(matches!(
        try_with(&|i| i.q_rad.pop().map(drop).unwrap_or(())),
        InitError::FingerCount {
            key: "q_rad",
            expected: 2,
            got: 1
        }
    ));
    let err = try_with(&|i| i.q_rad[1].push(0.0));
    assert!(matches!(
        err,
        InitError::JointCount {
            finger_index: 1,
            expected: 3,
            got: 4,
            ..
        }
    ));
    assert!(err.to_string().contains("\"right\""));
    let err = try_with(&|i| i.q_rad[0][2] = f64::NAN);
    assert!(
        matches!(&err, InitError::NotFinite { key, .. } if key == "q_rad[0][2]"),
        "{err:?}"
    );
    let err = try_with(&|i| i.object_orientation_wxyz = Some([0.0; 4]));
    assert_eq!(err, InitError::ZeroQuaternion { value: [0.0; 4] });
    let err = try_with(&|i| i.object_angular_velocity_in_world_rad_per_s[1] = f64::INFINITY);
    assert!(
        matches!(&err, InitError::NotFinite { key, .. } if key == "object_angular_velocity_in_world_rad_per_s[1]"),
        "{err:?}"
    );
}

#[test]
fn torques_are_checked() {
    let (spec, initial) = two_finger_grasp(9.81);
    let mut plant = Plant::new(Model::new(&spec).unwrap(), RK4, &initial).unwrap();
    assert_eq!(
        plant.step(1_000_000, &[0.0; 5]).err(),
        Some(StepError::TorqueLength { expected: 6, got: 5 })
    );
    let mut torques = [0.0; 6];
    torques[4] = f64::NAN;
    assert!(matches!(
        plant.step(1_000_000, &torques),
        Err(StepError::NonFiniteTorque { index: 4, .. })
    ));
    assert_eq!(plant.step(0, &[0.0; 6]).err(), Some(StepError::ZeroPeriod));
}
