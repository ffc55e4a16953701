//! The 3-D scenario files: paper 002's files are the closed-loop cases the controller tests
//! check (`handsim_controller::paper002::setups`), value for value; bad 3-D scenarios are
//! rejected with the key and line; the bus commands refuse them clearly.

use std::path::{Path, PathBuf};

use handsim_controller::paper002::setups::{self, Setup};
use handsim_plant::IntegratorSpec;
use handsim_scenario::spatial::SpatialControllerSpec;
use handsim_scenario::SpatialScenario;
use handsim_scenario::{AnyScenario, Problem, SpecError};
use handsim_scenario::{PlanarScenario as Scenario, ScenarioError};

fn scenario_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../scenarios/{name}.toml"))
}

fn spatial(name: &str) -> SpatialScenario {
    match AnyScenario::load(scenario_path(name)).unwrap() {
        AnyScenario::Spatial(s) => s,
        AnyScenario::Planar(_) => panic!("{name} is a 3-D scenario"),
    }
}

fn assert_same_case(name: &str, setup: Setup) {
    let s = spatial(name);
    assert_eq!(s.sections.model, setup.model, "{name}: model");
    assert_eq!(s.sections.initial, setup.initial, "{name}: initial state");
    assert_eq!(
        s.sections.controller,
        SpatialControllerSpec::Paper002(setup.gains),
        "{name}: gains"
    );
    assert_eq!(s.timing.control_period_ns, setup.period_ns, "{name}: period");
    assert_eq!(s.timing.duration_s, setup.duration_s, "{name}: duration");
    assert_eq!(s.timing.solver.integrator, setup.integrator, "{name}: integrator");
}

#[test]
fn paper_002_files_are_the_closed_loop_cases_of_the_controller_tests() {
    assert_same_case(
        "paper002-two-3dof-fingers-rolling",
        setups::two_three_dof_fingers().unwrap(),
    );
    assert_same_case(
        "paper002-4-and-3-dof-fingers-null-motion",
        setups::four_and_three_dof_fingers().unwrap(),
    );
    assert_same_case(
        "paper002-two-4dof-fingers-null-motion",
        setups::two_four_dof_fingers().unwrap(),
    );
}

fn base() -> String {
    std::fs::read_to_string(scenario_path("paper002-4-and-3-dof-fingers-null-motion")).unwrap()
}

fn load_err(src: &str) -> ScenarioError {
    match AnyScenario::from_source(src.to_string(), "scenario.toml") {
        Ok(_) => panic!("the scenario should be rejected"),
        Err(e) => e,
    }
}

fn line_of(src: &str, needle: &str) -> usize {
    src.lines()
        .position(|l| l.contains(needle))
        .expect("needle in the source")
        + 1
}

#[test]
fn a_mistyped_key_is_named_with_its_line() {
    let src = base().replacen("tip_radius_m = 0.012", "tip_radius_mm = 0.012", 1);
    let e = load_err(&src);
    assert_eq!(e.key.as_deref(), Some("model.fingers[0].tip_radius_mm"), "{e}");
    assert_eq!(e.line, Some(line_of(&src, "tip_radius_mm")), "{e}");
}

#[test]
fn a_vector_of_the_wrong_length_is_named() {
    let src = base().replacen(
        "tip_center_in_link_m = [0.025, 0.0, 0.006]",
        "tip_center_in_link_m = [0.025, 0.0]",
        1,
    );
    let e = load_err(&src);
    assert_eq!(e.key.as_deref(), Some("model.fingers[0].tip_center_in_link_m"), "{e}");
    assert!(e.to_string().contains("2 values given, 3 expected"), "{e}");
    assert_eq!(
        e.line,
        Some(line_of(&src, "tip_center_in_link_m = [0.025, 0.0]")),
        "{e}"
    );
}

#[test]
fn a_tip_off_the_object_is_refused_at_load_time() {
    // The sphere's centre moved to x = 0.01 m: its surface leaves both tips.
    let moved = {
        let b = base();
        let start = b.find("object_position_in_world_m = [").unwrap() + "object_position_in_world_m = [".len();
        format!(
            "{}0.01, {}",
            &b[..start],
            &b[b[start..].find(", ").unwrap() + start + 2..]
        )
    };
    let e = load_err(&moved);
    assert!(matches!(*e.problem, Problem::SpatialInitial(_)), "{e}");
    assert!(e.to_string().contains("the tip is not on the object"), "{e}");
}

#[test]
fn a_bad_gain_is_named() {
    let src = base().replacen("k_omega_per_s = 40.0", "k_omega_per_s = -40.0", 1);
    let e = load_err(&src);
    assert_eq!(e.key.as_deref(), Some("controller.k_omega_per_s"), "{e}");
    assert_eq!(e.line, Some(line_of(&src, "k_omega_per_s = -40.0")), "{e}");
    let src = base().replacen("v_n_amplitude = [0.05]", "v_n_amplitude = [0.05, 0.05]", 1);
    let e = load_err(&src);
    assert_eq!(e.key.as_deref(), Some("controller.v_n_amplitude"), "{e}");
    assert!(e.to_string().contains("m − 6 = 1"), "{e}");
}

#[test]
fn an_unknown_signal_and_a_planar_only_key_are_refused() {
    let src = base().replacen("signal = \"left.u_f_rad\"", "signal = \"left.alpha_rad\"", 1);
    let e = load_err(&src);
    assert!(
        matches!(&*e.problem, Problem::Spec(SpecError::UnknownSignal { signal, .. }) if signal == "left.alpha_rad"),
        "{e}"
    );
    let src = base().replacen(
        "substeps = 2",
        "substeps = 2\nstabilization = \"baumgarte\"\nbaumgarte_alpha_per_s = 1.0\nbaumgarte_beta_per_s = 1.0",
        1,
    );
    let e = load_err(&src);
    assert_eq!(e.key.as_deref(), Some("timing.stabilization"), "{e}");
}

#[test]
fn an_unknown_plant_kind_is_refused_and_the_planar_loader_refuses_3d_scenarios() {
    let src = base().replacen("plant = \"spatial\"", "plant = \"cubic\"", 1);
    let e = load_err(&src);
    assert_eq!(e.key.as_deref(), Some("plant"), "{e}");
    assert!(e.to_string().contains("\"planar\" or \"spatial\""), "{e}");
    // The planar loader says why, not a model error.
    let e = Scenario::from_source(base(), "scenario.toml").unwrap_err();
    assert!(
        matches!(
            &*e.problem,
            Problem::Spec(SpecError::WrongKind { expected: "planar", .. })
        ),
        "{e}"
    );
    assert!(e.to_string().contains("AnyScenario"), "{e}");
}

#[test]
fn the_integrator_of_the_file_is_used() {
    let s = spatial("demo-spatial-free-fall-lossless");
    assert!(
        matches!(s.timing.solver.integrator, IntegratorSpec::Adaptive { .. }),
        "{:?}",
        s.timing
    );
    assert_eq!(s.sections.controller, SpatialControllerSpec::Zero);
}
