//! Paper 002's rank conditions (Assumptions 4–6, eq. 45) as the controller reports them, the
//! typed error when an essential one fails, and the validation of gains and model knowledge.

mod paper002_support;

use handsim_controller::paper002::setups;
use handsim_controller::paper002::{Assumption, Paper002, Paper002Error, Paper002Gains, SpatialObservation};
use handsim_plant::spatial::chain::ChainKinematics;
use handsim_plant::spatial::{Model, Plant};
use nalgebra::Vector3;
use paper002_support::*;

fn ranks(setup: &setups::Setup) -> Vec<(Assumption, usize, usize)> {
    let mut lp = Loop::new(setup);
    lp.command()
        .checks
        .iter()
        .map(|c| (c.assumption, c.found, c.needed))
        .collect()
}

/// Every condition holds but 5 (ii), which fails at these generic grasps with m < 8 — the
/// module doc's reading: sufficient, not necessary, for Theorem 3 (whose test passes there) —
/// and holds with m = 8.
#[test]
fn every_rank_condition_is_reported_and_5_ii_fails_generically_below_m_8() {
    use Assumption::*;
    let m6 = ranks(&setups::two_three_dof_fingers().unwrap());
    let m7 = ranks(&setups::four_and_three_dof_fingers().unwrap());
    let m8 = ranks(&setups::two_four_dof_fingers().unwrap());
    println!("m = 6: {m6:?}\nm = 7: {m7:?}\nm = 8: {m8:?}");
    assert_eq!(
        m6,
        vec![
            (A4iObjectRows, 6, 6),
            (A5iFingerRows, 6, 6),
            (A5iiInternalForcesInFingerRange, 8, 6),
            (Theorem3InternalForcesActuated, 2, 2),
            (A6RollingRows, 12, 12),
            (Eq45Complement, 12, 12),
        ]
    );
    assert_eq!(
        m7,
        vec![
            (A4iObjectRows, 6, 6),
            (A5iFingerRows, 7, 7),
            (A5iiInternalForcesInFingerRange, 8, 7),
            (Theorem3InternalForcesActuated, 2, 2),
            (A6RollingRows, 12, 12),
            (Eq45Complement, 13, 13),
        ]
    );
    // With A_F of full row rank R(A_F) = ℝ⁸ and 5 (ii) holds.
    assert_eq!(
        m8,
        vec![
            (A4iObjectRows, 6, 6),
            (A5iFingerRows, 8, 8),
            (A5iiInternalForcesInFingerRange, 8, 8),
            (Theorem3InternalForcesActuated, 2, 2),
            (A6RollingRows, 12, 12),
            (Eq45Complement, 14, 14),
        ]
    );
}

/// Fingers facing each other with parallel flexion axes and no abduction: with the object
/// they form a planar four-bar linkage, a motion with `V_C = 0` at both contacts, so `𝒜`
/// loses a rank and the controller refuses to compute torques, naming Assumption 6.
#[test]
fn a_four_bar_grasp_fails_assumption_6_with_a_typed_error() {
    let mut setup = setups::two_three_dof_fingers().unwrap();
    for (f, yaw) in setup.model.fingers.iter_mut().zip([0.0, std::f64::consts::PI]) {
        f.joints[0].origin_in_parent_m[1] = 0.0;
        f.joints[0].origin_rpy_rad = vec![0.0, 0.0, yaw];
        f.joints[1].origin_rpy_rad = vec![0.0; 3];
        f.joints[1].axis_in_joint = vec![0.0, 1.0, 0.0];
    }
    let q = [0.0, 0.5, 0.6];
    setup.initial.q_rad = vec![q.to_vec(), q.to_vec()];
    let model = Model::new(&setup.model).unwrap();
    let tip = |f: usize| ChainKinematics::at(&model.fingers()[f], &q, &[0.0; 3]).tip_center_in_world_m;
    let (t1, t2) = (tip(0), tip(1));
    let reach = setups::TIP_RADIUS_M + setups::OBJECT_RADIUS_M;
    let half = 0.5 * (t2 - t1).norm();
    let centre = 0.5 * (t1 + t2) + Vector3::z() * (reach * reach - half * half).sqrt();
    setup.initial.object_position_in_world_m = centre.into();
    let plant = Plant::new(model.clone(), setup.integrator, &setup.initial).unwrap();
    let tips = &plant.report().tip_center_in_world_m;
    assert!(tips.iter().all(|t| t[1].abs() < 1e-12), "{tips:?}");
    let mut controller = Paper002::new(model, setup.gains).unwrap();
    let error = controller
        .step(&SpatialObservation::from_report(plant.report()))
        .unwrap_err();
    println!("{error}");
    assert_eq!(
        error,
        Paper002Error::Assumption {
            assumption: Assumption::A6RollingRows,
            found: 11,
            needed: 12
        }
    );
    assert!(error.to_string().contains("Assumption 6"), "{error}");
}

#[test]
fn gains_and_model_knowledge_are_validated_with_their_keys() {
    let setup = setups::four_and_three_dof_fingers().unwrap();
    let model = Model::new(&setup.model).unwrap();
    let with = |edit: fn(&mut Paper002Gains)| {
        let mut g = setup.gains.clone();
        edit(&mut g);
        Paper002::new(model.clone(), g).err().map(|e| e.to_string())
    };
    assert_eq!(with(|_| {}), None);
    let e = with(|g| g.f_n1_d_n = 0.0).unwrap();
    assert!(e.contains("controller.f_n1_d_n") && e.contains("greater than 0"), "{e}");
    let e = with(|g| g.k_omega_per_s = f64::NAN).unwrap();
    assert!(e.contains("controller.k_omega_per_s"), "{e}");
    let e = with(|g| g.alpha_d_rad[1][0] = f64::INFINITY).unwrap();
    assert!(e.contains("controller.alpha_d_rad[1][0]"), "{e}");
    let e = with(|g| g.v_n_amplitude = vec![0.1, 0.2]).unwrap();
    assert!(e.contains("controller.v_n_amplitude") && e.contains("m − 6 = 1"), "{e}");

    let text = "f_n1_d_n = 1.0\nk_omega_per_s = 40.0\nk_alpha_per_s = 4.0\nalpha_d_rad = [[0.1, 0.2], [0.3, 0.4]]\n";
    let gains: Paper002Gains = toml::from_str(&format!("{text}regulated = \"tip\"")).unwrap();
    assert_eq!(gains.f_n2_d_nm2, 0.0);
    let e = toml::from_str::<Paper002Gains>(&format!("{text}k_beta = 1.0")).unwrap_err();
    assert!(e.to_string().contains("k_beta"), "{e}");

    let mut one_contact = setup.model.clone();
    one_contact.contacts.pop();
    let e = Paper002::new(Model::new(&one_contact).unwrap(), setup.gains.clone())
        .err()
        .unwrap();
    assert!(matches!(e, Paper002Error::Knowledge { .. }), "{e}");
    let obs = SpatialObservation {
        q_rad: vec![0.0; 6],
        ..SpatialObservation::from_report(Loop::new(&setup).plant.report())
    };
    let e = Paper002::new(model, setup.gains).unwrap().step(&obs).unwrap_err();
    assert_eq!(
        e,
        Paper002Error::ObservationLength {
            key: "q_rad",
            expected: 7,
            got: 6
        }
    );
}
