//! Stabilisation methods compared on the same run, and the errors a bad initial state or bad
//! torques produce.

mod common;

use handsim_plant::spec::{RollingForm, Stabilization};
use handsim_plant::{InitError, Model, Plant, SolverSpec, StepError};

fn max_position_residual(stabilization: Stabilization) -> f64 {
    // Paper 001 pinching: four holonomic constraints, pushed around by constant torques.
    let solver = SolverSpec {
        stabilization,
        ..common::rk4(1)
    };
    let mut plant = common::plant(&common::paper001_pinching(), solver);
    let tau = [0.004, -0.002, -0.004, 0.002];
    (0..2000)
        .map(|_| plant.step(1_000_000, &tau).unwrap().residuals.position_max_m)
        .fold(0.0, f64::max)
}

#[test]
fn projection_beats_baumgarte_which_beats_nothing() {
    let projection = max_position_residual(Stabilization::Projection);
    let baumgarte = max_position_residual(Stabilization::Baumgarte {
        alpha_per_s: 20.0,
        beta_per_s: 20.0,
    });
    let none = max_position_residual(Stabilization::None);
    eprintln!("max position residual: projection {projection:e}, baumgarte {baumgarte:e}, none {none:e}");
    assert!(projection <= 1e-12, "projection {projection:e}");
    assert!(baumgarte > projection, "baumgarte {baumgarte:e}");
    assert!(none > 100.0 * baumgarte, "none {none:e} vs baumgarte {baumgarte:e}");
}

#[test]
fn an_impossible_soft_grasp_names_the_finger_and_the_gap() {
    let (model, mut initial) = common::paper000(0.0, RollingForm::Exact);
    initial.object_position_m = Some([0.075, 0.30]);
    let err = Plant::new(Model::new(&model).unwrap(), common::rk4(1), &initial)
        .err()
        .unwrap();
    match &err {
        InitError::NoDeformation { finger, deformation_m } => {
            assert_eq!(finger, "left");
            assert!(*deformation_m < -0.01, "{deformation_m}");
        }
        other => panic!("unexpected {other:?}"),
    }
    let msg = err.to_string();
    assert!(msg.contains("\"left\"") && msg.contains("mm outside"), "{msg}");
}

#[test]
fn a_rigid_contact_off_the_surface_is_an_error_unless_projection_is_asked() {
    let (model, mut initial) = common::paper001_pivoted();
    initial.inconsistent = handsim_plant::spec::InconsistentInitial::Error;
    let err = Plant::new(Model::new(&model).unwrap(), common::rk4(1), &initial)
        .err()
        .unwrap();
    assert!(
        matches!(&err, InitError::OffSurface { finger, gap_m } if finger == "finger" && gap_m.abs() > 1e-9 && gap_m.abs() < 1e-5),
        "{err:?}"
    );
    assert!(err.to_string().contains("inconsistent = \"project\""));
}

#[test]
fn bad_torques_are_rejected_and_leave_the_state_untouched() {
    let mut plant = common::plant(&common::paper000(9.81, RollingForm::Exact), common::rk4(1));
    let before = plant.data().state.clone();
    assert_eq!(
        plant.step(1_000_000, &[0.0; 3]).err(),
        Some(StepError::TorqueLength { expected: 8, got: 3 })
    );
    let mut tau = [0.0; 8];
    tau[5] = f64::NAN;
    assert!(matches!(
        plant.step(1_000_000, &tau),
        Err(StepError::NonFiniteTorque { index: 5, .. })
    ));
    assert_eq!(plant.step(0, &[0.0; 8]).err(), Some(StepError::ZeroPeriod));
    assert_eq!(plant.data().state, before);
    assert_eq!(plant.data().step, 0);
    // A period whose end is past u64 nanoseconds is refused before anything moves.
    plant.step(1_000_000, &[0.0; 8]).unwrap();
    let (state, time_ns) = (plant.data().state.clone(), plant.data().time_ns);
    assert_eq!(
        plant.step(u64::MAX, &[0.0; 8]).err(),
        Some(StepError::TimeOverflow {
            time_ns: 1_000_000,
            dt_ns: u64::MAX
        })
    );
    assert_eq!((&plant.data().state, plant.data().time_ns), (&state, time_ns));
}
