//! The clearance bound (`clearance.rs`) against exact geometry at random poses: whatever it
//! proves apart (a link contact, all of a finger's links, a pair of fingers) has a positive
//! exact gap at the moved pose, and it proves most far links apart for the small motions of
//! one integration step (so that it does what it is for). The poses come from a fixed-seed
//! xorshift generator: failures reproduce.

mod common;

use common::Rng;

use handsim_plant::clearance::ClearanceBound;
use handsim_plant::dynamics::{self, Workspace};
use handsim_plant::model::ContactKind;
use handsim_plant::spec::{CollisionSpec, RollingForm};
use handsim_plant::Model;

const CASES: usize = 12_000;

/// Paper 000's two fingers and disc, every link a 5 mm capsule, links and fingers colliding.
fn model() -> Model {
    let (mut spec, _) = common::paper000(9.81, RollingForm::Exact);
    spec.collisions = CollisionSpec {
        link_object: Some(true),
        finger_finger: Some(true),
        link_radius_m: 0.005,
        ..CollisionSpec::default()
    };
    Model::new(&spec).unwrap()
}

/// `ν` ⇒ a workspace with every gap exact there.
fn exact_at(model: &Model, position: &[f64]) -> Workspace {
    let mut ws = Workspace::new(model);
    dynamics::update_position_kinematics(model, position, &vec![0.0; model.dof()], &mut ws);
    dynamics::complete_geometry(model, &mut ws);
    ws
}

#[test]
fn what_the_bound_proves_apart_is_apart_and_it_proves_far_links_apart() {
    let model = model();
    let mut rng = Rng(0x5eed_c1ea_2a4c_e000);
    let links: Vec<usize> = (0..model.all_contacts().len())
        .filter(|&c| matches!(model.all_contacts()[c].kind, ContactKind::Link { .. }))
        .collect();
    assert_eq!(links.len(), 8, "one link contact per link");
    let (mut far_small_moves, mut proved_far_small_moves, mut pair_proofs) = (0, 0, 0);
    for case in 0..CASES {
        // A pose about the paper's grasp (links from touching to far), then a move of it: from
        // a step's worth (1e-5) to far more than any step (0.3 rad, 3 cm).
        let base = [0.75, 1.0, 0.65, 0.2, 0.85, 0.8, 0.8, 0.2, 0.075, 0.21, 0.0];
        let reference: Vec<f64> = base.iter().map(|v| v + rng.uniform(-0.4, 0.4) * 0.3).collect();
        let size = 10f64.powf(rng.uniform(-5.0, -0.5));
        let moved: Vec<f64> = reference
            .iter()
            .enumerate()
            .map(|(i, v)| v + size * rng.uniform(-1.0, 1.0) * if i >= 8 { 0.1 } else { 1.0 })
            .collect();
        let at_reference = exact_at(&model, &reference);
        let now = exact_at(&model, &moved);
        let mut bound = ClearanceBound::new(&model);
        let pair_gaps_m = at_reference.finger_touches.iter().map(|t| t.pair.gap_m);
        bound.take_reference(
            &at_reference.fingers,
            &at_reference.object,
            &at_reference.contacts,
            pair_gaps_m,
        );
        bound.update_motion(&now.fingers, &now.object);
        for &c in &links {
            let finger = model.all_contacts()[c].finger;
            let proved = bound.link_apart(c, finger) || !bound.live_contacts().contains(&c);
            let gap_m = now.contacts[c].distance_m;
            assert!(
                !proved || gap_m > 0.0,
                "case {case}: contact {c} proved apart with exact gap {gap_m:e} m"
            );
            let gap_m = at_reference.contacts[c].distance_m;
            if gap_m > 1e-3 && gap_m < 5e-3 && size < 1e-4 {
                far_small_moves += 1;
                proved_far_small_moves += usize::from(proved);
            }
        }
        for (k, touch) in now.finger_touches.iter().enumerate() {
            if bound.pair_apart(k, touch.finger_a, touch.finger_b) {
                pair_proofs += 1;
                assert!(
                    touch.pair.gap_m > 0.0,
                    "case {case}: fingers proved apart with exact gap {:e} m",
                    touch.pair.gap_m
                );
            }
        }
    }
    // A step's move (< 1e-4 rad or m: a point of the finger moves < 0.1 mm, its reach being
    // ≈ 0.27 m) of a link 1–5 mm clear is inside the bound: all but a few proved (a bound ten
    // times looser would not prove most of them).
    assert!(far_small_moves > 100, "enough far links sampled: {far_small_moves}");
    let share = proved_far_small_moves as f64 / far_small_moves as f64;
    assert!(
        share > 0.98,
        "the bound proves {share:.3} of far links apart after a step's move"
    );
    assert!(pair_proofs > CASES / 4, "finger pairs proved apart {pair_proofs} times");
}
