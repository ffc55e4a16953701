//! One test per kind of scenario mistake: each error must name the key path and its line.

mod common;

use common::{line_of, replace_nth, BASE};
use handsim_plant::{InitError, ModelError};
use handsim_scenario::{PlanarScenario as Scenario, ScenarioError};
use handsim_scenario::{Problem, SpecError};

const FILE: &str = "scenario.toml";

fn load_err(src: &str) -> ScenarioError {
    match Scenario::from_source(src, FILE) {
        Ok(_) => panic!("the scenario should be rejected"),
        Err(e) => e,
    }
}

/// The error is at `line`, about `key`, and its message says so (`scenario.toml:LINE: KEY…`).
fn assert_located(e: &ScenarioError, key: &str, line: usize) {
    let text = e.to_string();
    assert_eq!(e.key.as_deref(), Some(key), "key of: {text}");
    assert_eq!(e.line, Some(line), "line of: {text}");
    assert!(text.starts_with(&format!("{FILE}:{line}: ")), "{text}");
    assert!(text.contains(key), "{text}");
    assert!(
        e.snippet().is_some_and(|s| s.contains(&line.to_string())),
        "{:?}",
        e.snippet()
    );
}

#[test]
fn the_base_scenario_is_valid() {
    let s = Scenario::from_source(BASE, FILE).unwrap();
    assert_eq!(s.name, "scenario");
    assert_eq!(s.timing.steps, 100);
    assert_eq!(s.timing.control_period_ns, 500_000);
    assert_eq!(s.expectations.len(), 3);
}

#[test]
fn unknown_key_in_a_link() {
    // The right finger's first link (5th link of the file).
    let src = replace_nth(BASE, "com_m = 0.045", "comm_m = 0.045", 1);
    let e = load_err(&src);
    assert_located(&e, "model.fingers[1].links[0].comm_m", line_of(&src, "comm_m", 0));
    let text = e.to_string();
    assert!(text.contains("unknown field `comm_m`"), "{text}");
    assert!(text.contains("`com_m`"), "the known fields are listed: {text}");
}

#[test]
fn unknown_key_in_an_internally_tagged_table() {
    // serde reports unknown keys of `[model.object]` at its header; the error points at the key.
    let src = BASE.replace("radius_m = 0.05", "radius_mm = 0.05");
    let e = load_err(&src);
    assert_located(&e, "model.object.radius_mm", line_of(&src, "radius_mm", 0));
}

#[test]
fn negative_mass() {
    let src = replace_nth(BASE, "mass_kg = 0.5", "mass_kg = -1.0", 1);
    let e = load_err(&src);
    assert_located(
        &e,
        "model.fingers[1].links[0].mass_kg",
        line_of(&src, "mass_kg = -1.0", 0),
    );
    assert!(matches!(*e.problem, Problem::Model(ModelError::NotPositive { value, .. }) if value == -1.0));
    assert!(
        e.to_string().contains("= -1: must be a finite number greater than 0"),
        "{e}"
    );
}

#[test]
fn zero_tip_radius() {
    let src = replace_nth(BASE, "tip_radius_m = 0.02", "tip_radius_m = 0.0", 0);
    let e = load_err(&src);
    assert_located(
        &e,
        "model.fingers[0].tip_radius_m",
        line_of(&src, "tip_radius_m = 0.0", 0),
    );
}

#[test]
fn finger_without_links() {
    let thumb = "[[model.fingers]]\nname = \"thumb\"\nbase_m = [0.05, 0.0]\ntip_radius_m = 0.02\nlinks = []\n\n";
    let src = BASE.replace("[model.object]", &format!("{thumb}[model.object]"));
    let e = load_err(&src);
    assert_located(&e, "model.fingers[2].links", line_of(&src, "links = []", 0));
    assert!(matches!(*e.problem, Problem::Model(ModelError::NoLinks { .. })));
}

#[test]
fn contact_naming_an_unknown_finger() {
    let src = replace_nth(BASE, "finger = \"right\"", "finger = \"rigth\"", 0);
    let e = load_err(&src);
    assert_located(&e, "model.contacts[1].finger", line_of(&src, "\"rigth\"", 0));
    let text = e.to_string();
    assert!(text.contains("\"rigth\"") && text.contains("left, right"), "{text}");
}

#[test]
fn soft_contact_without_stiffness() {
    let src = replace_nth(BASE, "stiffness_n_per_m2 = 10000.0\n", "", 0);
    let e = load_err(&src);
    // The key is the contact table itself: its `[[model.contacts]]` header.
    assert_located(&e, "model.contacts[0]", line_of(&src, "[[model.contacts]]", 0));
    assert!(matches!(
        *e.problem,
        Problem::Model(ModelError::MissingStiffness { .. })
    ));
    assert!(e.to_string().contains("stiffness_n_per_m2"), "{e}");
}

#[test]
fn wrong_number_of_initial_joint_angles() {
    let src = BASE.replace("[0.85, 0.8, 0.8, 0.2]", "[0.85, 0.8, 0.8]");
    let e = load_err(&src);
    assert_located(&e, "initial.q_rad[1]", line_of(&src, "[0.85, 0.8, 0.8]", 0));
    assert!(matches!(
        *e.problem,
        Problem::Initial(InitError::JointCount {
            expected: 4,
            got: 3,
            ..
        })
    ));
    assert!(e.to_string().contains("\"right\""), "names the finger: {e}");
}

#[test]
fn impossible_soft_grasp() {
    // Move the disc up by 4 cm: the left tip no longer reaches it.
    let src = BASE.replace("object_position_m = [0.075, 0.21]", "object_position_m = [0.075, 0.25]");
    let e = load_err(&src);
    assert_located(&e, "initial.q_rad[0]", line_of(&src, "[0.75, 1.0, 0.65, 0.2]", 0));
    let Problem::Initial(InitError::NoDeformation { finger, deformation_m }) = &*e.problem else {
        panic!("expected NoDeformation, got {e}");
    };
    assert_eq!(finger, "left");
    // Left tip centre at paper 000's initial posture (DESIGN-NOTES §1): gap = D − (r + R).
    let (tip_x, tip_y): (f64, f64) = (0.011041083098120446, 0.20287558373996134);
    let gap_m = ((0.075 - tip_x).powi(2) + (0.25 - tip_y).powi(2)).sqrt() - 0.07;
    assert!((-deformation_m - gap_m).abs() < 1e-9, "{deformation_m} vs {gap_m}");
    let text = e.to_string();
    assert!(text.contains("\"left\""), "{text}");
    assert!(text.contains(&format!("{:.3} mm outside", gap_m * 1e3)), "{text}");
}

#[test]
fn unknown_controller_law() {
    let src = BASE.replace("law = \"joint_pd\"", "law = \"joint_pdd\"");
    let e = load_err(&src);
    assert_located(&e, "controller.law", line_of(&src, "law = \"joint_pdd\"", 0));
    let text = e.to_string();
    assert!(text.contains("unknown variant `joint_pdd`"), "{text}");
    assert!(text.contains("`joint_pd`"), "lists the laws: {text}");
}

#[test]
fn zero_control_period() {
    let src = BASE.replace("control_period_s = 0.0005", "control_period_s = 0.0");
    let e = load_err(&src);
    assert_located(
        &e,
        "timing.control_period_s",
        line_of(&src, "control_period_s = 0.0", 0),
    );
    assert!(matches!(*e.problem, Problem::Spec(SpecError::NotPositive { .. })));
}

#[test]
fn control_period_not_whole_nanoseconds() {
    let src = BASE.replace("control_period_s = 0.0005", "control_period_s = 1.5e-9");
    let e = load_err(&src);
    assert_located(&e, "timing.control_period_s", line_of(&src, "control_period_s", 0));
    assert!(e.to_string().contains("not a whole number of nanoseconds"), "{e}");
}

#[test]
fn baumgarte_key_with_projection() {
    let src = BASE.replace("substeps = 4\n", "substeps = 4\nbaumgarte_alpha_per_s = 10.0\n");
    let e = load_err(&src);
    assert_located(
        &e,
        "timing.baumgarte_alpha_per_s",
        line_of(&src, "baumgarte_alpha_per_s", 0),
    );
    let text = e.to_string();
    assert!(
        text.contains("stabilization = \"baumgarte\"") && text.contains("\"projection\""),
        "{text}"
    );
}

#[test]
fn unknown_expectation_signal() {
    let src = BASE.replace("signal = \"object.theta_rad\"", "signal = \"object.thetaa_rad\"");
    let e = load_err(&src);
    assert_located(&e, "expect[1].signal", line_of(&src, "object.thetaa_rad", 0));
    let text = e.to_string();
    assert!(text.contains("close names: object.theta_rad"), "{text}");
}

#[test]
fn expectation_without_a_bound() {
    let src = BASE.replace("min = 1.0\n", "");
    let e = load_err(&src);
    assert_located(&e, "expect[2]", line_of(&src, "[[expect]]", 2));
}

#[test]
fn expectation_window_beyond_the_run() {
    let src = BASE.replace("max_abs = 0.1\n", "max_abs = 0.1\nto_s = 2.0\n");
    let e = load_err(&src);
    assert_located(&e, "expect[1].to_s", line_of(&src, "to_s = 2.0", 0));
}

#[test]
fn syntax_error_has_its_line() {
    let src = BASE.replace("kind = \"disc\"", "kind = \"disc");
    let e = load_err(&src);
    assert_eq!(e.line, Some(line_of(&src, "kind = \"disc", 0)), "{e}");
    assert!(
        e.to_string().starts_with(&format!("{FILE}:{}: ", e.line.unwrap())),
        "{e}"
    );
}

#[test]
fn schedule_names_a_known_controller_within_the_run() {
    let src = format!("{BASE}\n[[schedule]]\nat_s = 0.01\ncontroller = \"nobody\"\n");
    let e = load_err(&src);
    assert_located(&e, "schedule[0]", line_of(&src, "[[schedule]]", 0));
    assert!(e.to_string().contains("nobody"), "{e}");
    let src =
        format!("{BASE}\n[controllers.other]\nlaw = \"zero\"\n\n[[schedule]]\nat_s = 1e3\ncontroller = \"other\"\n");
    let e = load_err(&src);
    assert_located(&e, "schedule[0]", line_of(&src, "[[schedule]]", 0));
    let src =
        format!("{BASE}\n[controllers.other]\nlaw = \"zero\"\n\n[[schedule]]\nat_s = 0.01\ncontroller = \"other\"\n");
    let s = Scenario::from_source(&src, FILE).unwrap();
    assert_eq!(s.schedule.len(), 1);
    assert_eq!(s.schedule[0].at_ns, 10_000_000);
    assert_eq!(s.controller_ids(), vec!["controller".to_string(), "other".to_string()]);
}

#[test]
fn object_sensor_without_object() {
    let src = std::fs::read_to_string(common::scenarios_dir().join("demo-finger-swing.toml")).unwrap();
    let src = format!("{src}\n[sensors]\nobject_angle = true\n");
    let e = load_err(&src);
    assert_located(&e, "sensors.object_angle", line_of(&src, "object_angle = true", 0));
}

#[test]
fn controller_gain_error_is_located() {
    let src = BASE.replace("kp_nm_per_rad = 5.0", "kp_nm_per_rad = -5.0");
    let e = load_err(&src);
    assert_located(&e, "controller.kp_nm_per_rad", line_of(&src, "kp_nm_per_rad", 0));
}

#[test]
fn controller_model_errors_name_their_table() {
    // A controller model with a wrong link mass, written as its own table.
    let model = &BASE[BASE.find("[model]").unwrap()..BASE.find("[initial]").unwrap()];
    let knowledge = model
        .replace("[model", "[controller_model")
        .replacen("mass_kg = 0.3", "mass_kg = -0.3", 1);
    let src = format!("{BASE}\n{knowledge}");
    let e = load_err(&src);
    assert_located(
        &e,
        "controller_model.fingers[0].links[1].mass_kg",
        line_of(&src, "mass_kg = -0.3", 0),
    );
}
