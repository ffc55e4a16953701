//! Closed-loop checks of the paper laws against the plant: the sign and angle conventions are
//! right only if the object does what the papers' figures show.

mod common;

use common::*;
use handsim_controller::paper000::{GraspTarget, GravitySigns, MeasuredAngleGains, OrientationGains, SynergyGains};
use handsim_controller::ControllerSpec;
use handsim_plant::spec::RollingForm;

fn time_s(s: &Sample) -> f64 {
    s.report.time_ns as f64 * 1e-9
}

#[test]
fn pivot_stop_reaches_y_zero_within_0_6_s_fig_4() {
    let (model, initial) = paper001_pivot();
    let spec = ControllerSpec::Paper001PivotStop(Default::default());
    let run = run(&model, &initial, &spec, 1e-3, 1.0, 10).unwrap();
    assert!((run[0].signal("y_m") - 0.002).abs() < 1e-6);
    for s in run.iter().filter(|s| time_s(s) >= 0.6) {
        let c = &s.report.contacts[0];
        assert!(
            s.signal("y_m").abs() < 2e-5,
            "t = {}: Y = {}",
            time_s(s),
            s.signal("y_m")
        );
        assert!((c.normal_force_n - 0.5).abs() < 2e-3, "f = {}", c.normal_force_n);
        assert!(c.tangential_force_n.abs() < 2e-3, "λ = {}", c.tangential_force_n);
    }
    // Fig. 5: ξ0 stays around 1.4.
    assert!(run.iter().all(|s| (1.35..1.45).contains(&s.signal("xi0"))));
}

#[test]
fn pivot_posture_turns_the_object_to_5_degrees_fig_7() {
    let (model, initial) = paper001_pivot();
    let spec = ControllerSpec::Paper001PivotPosture(Default::default());
    let run = run(&model, &initial, &spec, 1e-3, 60.0, 1000).unwrap();
    let last = run.last().unwrap();
    let theta_d = 5f64.to_radians();
    assert!(
        (last.signal("theta_rad") - theta_d).abs() < 2e-4,
        "θ = {}",
        last.signal("theta_rad")
    );
    // Paper θ is clockwise: the plant reports the opposite angle.
    assert!((last.report.object.unwrap().angle_rad + theta_d).abs() < 2e-4);
    assert!(last.signal("y_m").abs() < 2e-5);
    assert!((last.report.contacts[0].normal_force_n - 0.5).abs() < 1e-3);
    // Much slower than eq. (16) (Fig. 6 vs Fig. 4): Y is still 0.1 mm or more after 2 s.
    let early = run.iter().find(|s| time_s(s) >= 2.0).unwrap();
    assert!(early.signal("y_m").abs() > 1e-4);
}

#[test]
fn pinch_grasp_balances_y1_minus_y2_fig_10() {
    let (model, initial) = paper001_pinch();
    let spec = ControllerSpec::Paper001PinchGrasp(Default::default());
    let run = run(&model, &initial, &spec, 1e-3, 10.0, 100).unwrap();
    assert!((run[0].signal("y1_minus_y2_m") + 0.003).abs() < 1e-6);
    let last = run.last().unwrap();
    assert!(
        last.signal("y1_minus_y2_m").abs() < 1e-5,
        "{}",
        last.signal("y1_minus_y2_m")
    );
    for c in &last.report.contacts {
        assert!(
            (c.normal_force_n - 0.5).abs() < 1e-3 && c.tangential_force_n.abs() < 1e-3,
            "{c:?}"
        );
    }
    assert!(run.iter().all(|s| s.signal("zeta0") > 1.22), "Fig. 10: ζ0 > 1.24");
}

#[test]
fn pinch_orientation_reaches_5_degrees_fig_11() {
    let (model, initial) = paper001_pinch();
    let spec = ControllerSpec::Paper001PinchOrientation(Default::default());
    let run = run(&model, &initial, &spec, 1e-3, 25.0, 500).unwrap();
    let last = run.last().unwrap();
    let theta_d = 5f64.to_radians();
    assert!(
        (last.signal("theta_rad") - theta_d).abs() < 1e-4,
        "θ = {}",
        last.signal("theta_rad")
    );
    assert!((last.report.object.unwrap().angle_rad + theta_d).abs() < 1e-4);
    assert!(last.signal("y1_minus_y2_m").abs() < 1e-5);
    assert!(
        run.iter().all(|s| (0.008..0.02).contains(&s.signal("zeta_e"))),
        "Fig. 11: ζe ≈ 0.012"
    );
}

fn paper000_grasp_converged(s: &Sample, tol_n: f64) {
    for (c, side) in s.report.contacts.iter().zip(["left", "right"]) {
        assert!(c.in_contact);
        let f_d = s.signal(&format!("f_d_{side}_n"));
        let lambda_d = s.signal(&format!("lambda_d_{side}_n"));
        assert!(
            (c.normal_force_n - f_d).abs() < tol_n,
            "{side}: f = {} vs F_d = {f_d}",
            c.normal_force_n
        );
        assert!(
            (c.tangential_force_n - lambda_d).abs() < tol_n,
            "{side}: λ = {} vs λ_d = {lambda_d}",
            c.tangential_force_n
        );
        assert!(
            (s.signal(&format!("delta_f_est_{side}_n")) - (c.normal_force_n - f_d)).abs() < 1e-9,
            "the controller's force estimate is the plant's force"
        );
    }
}

#[test]
fn paper000_optimal_grasping_reaches_alpha1_eq_alpha2_figs_6_7() {
    let (model, initial) = paper000(0.0, RollingForm::Paper);
    let spec = ControllerSpec::Paper000OptimalGrasping(Default::default());
    let run = run(&model, &initial, &spec, 1e-3, 10.0, 100).unwrap();
    let last = run.last().unwrap();
    paper000_grasp_converged(last, 5e-3);
    assert!((last.signal("f_d_left_n") - 2.5).abs() < 1e-4);
    assert!(
        last.signal("delta_alpha_rad").abs() < 2e-3,
        "{}",
        last.signal("delta_alpha_rad")
    );
    let moved = (last.report.object.unwrap().position_m[1] - 0.21).abs();
    assert!(moved < 0.02, "object moved {moved} m");
}

#[test]
fn paper000_optimal_grasping_with_exact_rolling_needs_a_shorter_period() {
    let (model, initial) = paper000(0.0, RollingForm::Exact);
    let spec = ControllerSpec::Paper000OptimalGrasping(Default::default());
    assert!(run(&model, &initial, &spec, 1e-3, 0.2, 10).is_err(), "diverges at 1 ms");
    let run = run(&model, &initial, &spec, 5e-4, 20.0, 400).unwrap();
    let last = run.last().unwrap();
    paper000_grasp_converged(last, 5e-3);
    assert!(last.signal("delta_alpha_rad").abs() < 2e-3);
}

fn orientation(theta_d: f64, target: GraspTarget) -> ControllerSpec {
    ControllerSpec::Paper000Orientation(OrientationGains {
        theta_d_rad: theta_d,
        grasp_target: target,
        ..Default::default()
    })
}

#[test]
fn paper000_orientation_turns_theta_hat_to_theta_d() {
    let (model, initial) = paper000(0.0, RollingForm::Paper);
    for theta_d in [0.0, 0.2, -0.2] {
        let run = run(
            &model,
            &initial,
            &orientation(theta_d, GraspTarget::Collinear),
            5e-4,
            30.0,
            1000,
        )
        .unwrap();
        let last = run.last().unwrap();
        assert!(last.signal("delta_theta_bar_rad").abs() < 1e-3, "θ_d = {theta_d}");
        paper000_grasp_converged(last, 5e-3);
        // Collinear grasp along the tip line: α_1 = α_2 = θ̂ = θ_d.
        for side in ["left", "right"] {
            assert!((last.signal(&format!("alpha_{side}_rad")) - theta_d).abs() < 2e-3);
        }
        // The object turned the same way (clockwise θ_d ⇒ negative plant angle), though θ ≠ θ̂.
        let angle = last.report.object.unwrap().angle_rad;
        if theta_d != 0.0 {
            assert!(-angle * theta_d > 0.0, "θ_d = {theta_d}, plant angle {angle}");
        }
    }
}

#[test]
fn paper000_printed_target_has_no_rest_state_for_nonzero_theta_d() {
    // The reason for grasp_target = "collinear": with Δα = α1 − α2 + θ_d and β_d = π − θ_d the
    // two normal forces cannot balance, and the grasp is lost or keeps moving.
    let (model, initial) = paper000(0.0, RollingForm::Paper);
    match run(
        &model,
        &initial,
        &orientation(0.2, GraspTarget::Printed),
        5e-4,
        10.0,
        1000,
    ) {
        Err(_) => {}
        Ok(run) => {
            let last = run.last().unwrap();
            assert!(last.signal("f_beta_n").abs() > 0.05 || last.signal("delta_theta_bar_rad").abs() > 0.01);
        }
    }
}

#[test]
fn paper000_gravity_law_holds_the_object() {
    let (model, initial) = paper000(9.81, RollingForm::Paper);
    let spec = ControllerSpec::Paper000Gravity(Default::default());
    let run = run(&model, &initial, &spec, 1e-3, 10.0, 100).unwrap();
    let last = run.last().unwrap();
    paper000_grasp_converged(last, 5e-3);
    assert!(run.iter().all(|s| s.report.events.is_empty()), "no contact lost");
    let y = last.report.object.unwrap().position_m[1];
    assert!((y - 0.21).abs() < 0.02, "object at y = {y}");
    assert!(last.report.object.unwrap().velocity_m_per_s[1].abs() < 1e-4);
    // The tangential forces carry the weight: λ_d ≈ −½·(D/r)·M·g.
    let d = last.signal("d_left_m");
    assert!((last.signal("lambda_d_left_n") + 0.5 * d / 0.02 * 0.1 * 9.81).abs() < 0.02);
}

#[test]
fn paper000_gravity_law_with_joint_friction_remark_8() {
    // Remark 8: viscous B_c·q̇ and Coulomb C·tanh(D·q̇) friction on every joint of the plant; the
    // law stays (30) and its model knowledge has no friction.
    let (knowledge, initial) = paper000(9.81, RollingForm::Paper);
    let mut plant_model = knowledge.clone();
    for link in plant_model.fingers.iter_mut().flat_map(|f| f.links.iter_mut()) {
        link.viscous_nms_per_rad = 0.02;
        link.coulomb_nm = 0.005;
    }
    let spec = ControllerSpec::Paper000Gravity(Default::default());
    let with = run_with_knowledge(&plant_model, &knowledge, &initial, &spec, 1e-3, 10.0, 100).unwrap();
    let last = with.last().unwrap();
    assert!(with.iter().all(|s| s.report.events.is_empty()), "no contact lost");
    assert!(last.report.energy.dissipated_j > 0.0, "the joints did dissipate");
    let y = last.report.object.unwrap().position_m[1];
    assert!((y - 0.21).abs() < 0.02, "object at y = {y}");
    for (c, side) in last.report.contacts.iter().zip(["left", "right"]) {
        let f_d = last.signal(&format!("f_d_{side}_n"));
        assert!(
            (c.normal_force_n - f_d).abs() < 0.05,
            "{side}: f = {} vs {f_d}",
            c.normal_force_n
        );
    }
}

#[test]
fn paper000_synergy_moves_the_tips_to_the_desired_position() {
    let (model, initial) = paper000(9.81, RollingForm::Paper);
    let spec = ControllerSpec::Paper000Synergy(SynergyGains {
        f_d_n: 2.5,
        k_q_nms_per_rad: 0.05,
        k_beta_p_n_per_m: 20.0,
        k_beta_v_ns_per_m: 8.0,
        theta_d_rad: 0.0,
        grasp_target: GraspTarget::Collinear,
        beta_theta_nm_per_rad: 0.5,
        gamma_x_n_per_m: 10.0,
        gamma_y_n_per_m: 10.0,
        x_d_m: 0.09,
        y_d_m: 0.22,
        gravity_signs: GravitySigns::Carrying,
    });
    let run = run(&model, &initial, &spec, 5e-4, 30.0, 1000).unwrap();
    let last = run.last().unwrap();
    assert!(
        (last.signal("x_bar_m") - 0.09).abs() < 5e-4,
        "x̄ = {}",
        last.signal("x_bar_m")
    );
    assert!(
        (last.signal("y_bar_m") - 0.22).abs() < 1e-3,
        "ȳ = {}",
        last.signal("y_bar_m")
    );
    let start = &run[0];
    assert!((start.signal("x_bar_m") - 0.09).abs() > 0.01, "it had to move");
}

#[test]
fn paper000_measured_angle_drives_the_true_angle_fig_10() {
    // Fig. 10's initial state; the right base (not printed) makes both contacts equally deep.
    let (mut model, mut initial) = paper000(0.0, RollingForm::Paper);
    model.fingers[1].base_m = [0.154_811, 0.0];
    initial.q_rad = Some(vec![vec![0.55, 1.1, 1.4, 0.12], vec![0.60, 1.1, 1.05, 0.5]]);
    initial.object_position_m = Some([0.075, 0.155]);
    initial.object_angle_rad = Some(-0.2); // θ(0) = 0.2 clockwise
    let measured = ControllerSpec::Paper000MeasuredAngle(MeasuredAngleGains::default());
    let run_m = run(&model, &initial, &measured, 5e-4, 20.0, 1000).unwrap();
    let last = run_m.last().unwrap();
    assert!(
        last.signal("delta_theta_rad").abs() < 1e-3,
        "Δθ = {}",
        last.signal("delta_theta_rad")
    );
    assert!(last.report.object.unwrap().angle_rad.abs() < 1e-3);
    paper000_grasp_converged(last, 5e-3);
    // The angle-free law regulates θ̂ instead, and leaves θ elsewhere.
    let run_e = run(
        &model,
        &initial,
        &orientation(0.0, GraspTarget::Collinear),
        5e-4,
        20.0,
        1000,
    )
    .unwrap();
    let last = run_e.last().unwrap();
    assert!(last.signal("delta_theta_bar_rad").abs() < 1e-3);
    assert!(last.report.object.unwrap().angle_rad.abs() > 0.05);
}
