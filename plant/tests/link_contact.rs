//! Link contacts (`link_contact.rs`) from first principles: the normal row is the gap's
//! gradient and the tangential row the relative velocity of the two bodies' material points
//! at the contact point (both by finite differences of the geometry, at random poses of a
//! disc, a pivoted face and a slab); in a run, a link contact's force is `k·δ²` at the
//! measured `δ` and the energy balance holds.

mod common;

use common::{link, Rng};
use handsim_plant::collision::ObjectOutline;
use handsim_plant::contact::{ContactKinematics, ObjectState};
use handsim_plant::kinematics::FingerKinematics;
use handsim_plant::link_contact::{self, Precision};
use handsim_plant::model::{ContactKind, Object};
use handsim_plant::report::{Mode, PlantEvent};
use handsim_plant::spec::{
    CollisionSpec, ContactModelSpec, ContactSpec, FingerSpec, FrictionSpec, ObjectSpec, RollingForm,
};
use handsim_plant::{InitialSpec, Model, ModelSpec, Plant};
use nalgebra::Vector2;

fn model(object: ObjectSpec, mirrored: bool) -> Model {
    model_with_tips(object, mirrored, vec![])
}

/// [`model`] with these tip contacts.
fn model_with_tips(object: ObjectSpec, mirrored: bool, contacts: Vec<ContactSpec>) -> Model {
    Model::new(&ModelSpec {
        gravity_m_per_s2: 0.0,
        fingers: vec![FingerSpec {
            name: "finger".into(),
            base_m: [0.0, 0.0],
            base_angle_rad: 0.3,
            mirrored,
            tip_radius_m: 0.01,
            links: vec![link(0.08), link(0.06), link(0.04)],
        }],
        object,
        contacts,
        collisions: CollisionSpec {
            link_radius_m: 0.004,
            ..CollisionSpec::default()
        },
    })
    .expect("model")
}

fn objects() -> [ObjectSpec; 3] {
    [
        ObjectSpec::Disc {
            mass_kg: 0.1,
            inertia_kgm2: 1e-4,
            radius_m: 0.03,
        },
        ObjectSpec::Pivoted {
            pivot_m: [0.05, 0.1],
            inertia_kgm2: 1e-3,
            face_distance_m: 0.02,
            face_normal_angle_rad: -1.2,
        },
        ObjectSpec::Slab {
            mass_kg: 0.1,
            inertia_kgm2: 1e-4,
            left_face_distance_m: 0.02,
            right_face_distance_m: 0.03,
        },
    ]
}

/// Object coordinates (free: x, y, θ; pivoted: θ) ⇒ its state (rates zero).
fn object_state(object: &Object, coordinates: &[f64]) -> ObjectState {
    match object {
        Object::Pivoted { pivot_in_world, .. } => ObjectState {
            position_in_world: *pivot_in_world,
            angle_rad: coordinates[0],
            ..ObjectState::default()
        },
        _ => ObjectState {
            position_in_world: Vector2::new(coordinates[0], coordinates[1]),
            angle_rad: coordinates[2],
            ..ObjectState::default()
        },
    }
}

/// Finger joints then object coordinates ⇒ the link contact's kinematics.
fn evaluate(model: &Model, link: usize, nu: &[f64]) -> ContactKinematics {
    let finger = &model.fingers()[0];
    let kin = FingerKinematics::at(finger, &nu[..3], &[0.0; 3]);
    let mut out = ContactKinematics::new(3);
    let radius_m = finger.links[link].radius_m;
    let state = object_state(model.object(), &nu[3..]);
    let outline = ObjectOutline::from_model(model.object(), &state).expect("an object");
    // The model's own flag; without link contacts (faces), an inner link's far end is shared.
    let far_end_shared = model
        .all_contacts()
        .iter()
        .find_map(|c| match c.kind {
            ContactKind::Link {
                link: l,
                far_end_shared,
                ..
            } if l == link => Some(far_end_shared),
            _ => None,
        })
        .unwrap_or(link + 1 < finger.links.len());
    link_contact::evaluate_geometry(
        &outline,
        link,
        radius_m,
        far_end_shared,
        &kin,
        &state,
        Precision::Rows,
        &mut out,
    );
    out
}

/// A row over the finger's joints and the object's coordinates ⇒ its rate along `d`.
fn row_rate(row: &handsim_plant::contact::Row, object: &Object, d: &[f64]) -> f64 {
    let joints: f64 = row.joints.iter().zip(&d[..3]).map(|(g, v)| g * v).sum();
    let object_part = match object {
        Object::Pivoted { .. } => row.object[2] * d[3],
        _ => row.object.iter().zip(&d[3..6]).map(|(g, v)| g * v).sum(),
    };
    joints + object_part
}

/// World position, after `ν + ε·d`, of the material point of body `body` (a link, or the
/// object when `None`) that sits at `point` at `ν`.
fn carried(model: &Model, body: Option<usize>, nu: &[f64], moved: &[f64], point: Vector2<f64>) -> Vector2<f64> {
    let rotate = |a: f64, v: Vector2<f64>| Vector2::new(a.cos() * v.x - a.sin() * v.y, a.sin() * v.x + a.cos() * v.y);
    match body {
        Some(j) => {
            let finger = &model.fingers()[0];
            let before = FingerKinematics::at(finger, &nu[..3], &[0.0; 3]);
            let after = FingerKinematics::at(finger, &moved[..3], &[0.0; 3]);
            let turn = after.link_angle_rad[j] - before.link_angle_rad[j];
            after.joint_in_world[j] + rotate(turn, point - before.joint_in_world[j])
        }
        None => {
            let (b, a) = (
                object_state(model.object(), &nu[3..]),
                object_state(model.object(), &moved[3..]),
            );
            a.position_in_world + rotate(a.angle_rad - b.angle_rad, point - b.position_in_world)
        }
    }
}

#[test]
fn link_contact_rows_are_the_gap_gradient_and_the_relative_material_velocity() {
    let mut rng = Rng(0x5eed_1234_abcd_0001);
    let mut checked = 0;
    for object in objects() {
        for mirrored in [false, true] {
            let model = model(object.clone(), mirrored);
            let object_dof = model.object().dof();
            for _ in 0..300 {
                let mut nu: Vec<f64> = (0..3).map(|_| rng.uniform(-1.2, 1.2)).collect();
                match object_dof {
                    1 => nu.push(rng.uniform(-0.5, 0.5)),
                    _ => nu.extend([rng.uniform(0.0, 0.12), rng.uniform(-0.05, 0.12), rng.uniform(-1.0, 1.0)]),
                }
                let d: Vec<f64> = (0..nu.len()).map(|_| rng.uniform(-1.0, 1.0)).collect();
                let link = (rng.uniform(0.0, 3.0) as usize).min(2);
                let k = evaluate(&model, link, &nu);
                if k.distance_m.abs() > 0.05 {
                    continue; // far away: the closest point may sit at a switching pose
                }
                let eps = 1e-6;
                let shifted = |s: f64| -> Vec<f64> { nu.iter().zip(&d).map(|(x, v)| x + s * eps * v).collect() };
                let (plus, minus) = (shifted(1.0), shifted(-1.0));
                let gap_rate = (evaluate(&model, link, &plus).distance_m - evaluate(&model, link, &minus).distance_m)
                    / (2.0 * eps);
                let normal = row_rate(&k.normal, model.object(), &d);
                assert!(
                    (gap_rate - normal).abs() < 1e-7 * (1.0 + normal.abs()),
                    "{object:?} link {link}: gap rate {gap_rate}, normal row {normal}"
                );
                // The material points of object and link at P, carried along d.
                let p = k.contact_point_in_world;
                let rel = |s: &[f64]| carried(&model, None, &nu, s, p) - carried(&model, Some(link), &nu, s, p);
                let velocity = (rel(&plus) - rel(&minus)) / (2.0 * eps);
                let tangential = row_rate(&k.rolling, model.object(), &d);
                let expected = k.tangent_in_world.dot(&velocity);
                assert!(
                    (expected - tangential).abs() < 1e-7 * (1.0 + tangential.abs()),
                    "{object:?} link {link}: relative velocity {expected}, tangential row {tangential}"
                );
                checked += 1;
            }
        }
    }
    assert!(checked > 500, "{checked}");
}

/// The disc swept on a circle around a bent joint, 1 mm deep were the joint its nearest point:
/// no two pressing links share a contact point (where both links' nearest point is the joint,
/// one of them presses), and while the disc is no more than 5 mm in, the links' total
/// deformation changes continuously (the joint passes from one link to the next at one depth).
#[test]
fn a_joint_two_links_share_presses_once() {
    let model = model(objects()[0].clone(), false);
    let finger = &model.fingers()[0];
    let q = [0.2, 1.2, 0.0];
    let joint = FingerKinematics::at(finger, &q, &[0.0; 3]).joint_in_world[1];
    let distance_m = 0.03 + 0.004 - 0.001;
    let samples = 20_000;
    let (mut previous, mut largest_jump, mut at_joint): (Option<f64>, f64, u32) = (None, 0.0, 0);
    for i in 0..=samples {
        let angle = std::f64::consts::TAU * i as f64 / samples as f64;
        let center = joint + distance_m * Vector2::new(angle.cos(), angle.sin());
        let nu = [q[0], q[1], q[2], center.x, center.y, 0.0];
        let pressing: Vec<(usize, ContactKinematics)> = (0..3)
            .map(|link| (link, evaluate(&model, link, &nu)))
            .filter(|(_, k)| k.deformation_m > 0.0)
            .collect();
        for (a, b) in pressing.iter().zip(pressing.iter().skip(1)) {
            assert!(
                (a.1.contact_point_in_world - b.1.contact_point_in_world).norm() > 1e-6,
                "links {} and {} press at one point at angle {angle}",
                a.0,
                b.0
            );
        }
        at_joint += pressing
            .iter()
            .filter(|(link, k)| *link == 1 && k.along_link_m == 0.0)
            .count() as u32;
        let shallow = pressing.iter().all(|(_, k)| k.deformation_m < 0.005);
        let total: f64 = pressing.iter().map(|(_, k)| k.deformation_m).sum();
        if let (Some(before), true) = (previous, shallow) {
            largest_jump = largest_jump.max((total - before).abs());
        }
        previous = shallow.then_some(total);
    }
    // One sample moves the centre 1e-5 m: a joint pressed by both links would jump by 1e-3 m.
    assert!(largest_jump < 1e-4, "the total deformation jumps by {largest_jump} m");
    assert!(
        at_joint > 100,
        "the sweep has the joint as the nearest point {at_joint} times"
    );
}

/// A disc beyond the end of the last link: with a tip contact, the tip's centre is the tip's
/// and the last link presses nothing there; without one, the last link's far end presses (the
/// tip's centre entering the object is a link contact).
#[test]
fn the_tip_owns_the_end_of_the_last_link_when_it_has_a_contact() {
    let tip = ContactSpec {
        finger: "finger".into(),
        surface: None,
        model: ContactModelSpec::Soft,
        stiffness_n_per_m2: Some(1e4),
        rolling: RollingForm::Exact,
        friction: FrictionSpec::Coulomb,
        friction_coefficient: 0.5,
        kinetic_friction_coefficient: None,
    };
    let q = [0.2, 0.5, 0.4];
    for (contacts, tip_owns) in [(vec![tip], true), (vec![], false)] {
        let model = model_with_tips(objects()[0].clone(), false, contacts);
        let finger = &model.fingers()[0];
        let kin = FingerKinematics::at(finger, &q, &[0.0; 3]);
        let (start, tip_center) = (kin.joint_in_world[2], kin.tip_center_in_world);
        let axis = (tip_center - start).normalize();
        let side = Vector2::new(-axis.y, axis.x);
        let center = tip_center + (0.03 + 0.004 - 0.001) * (0.8 * axis + 0.6 * side);
        let nu = [q[0], q[1], q[2], center.x, center.y, 0.0];
        let k = evaluate(&model, 2, &nu);
        assert!(
            k.distance_m < 0.0,
            "the capsule alone would press: gap {}",
            k.distance_m
        );
        assert!(
            (k.along_link_m - 0.04).abs() < 1e-12,
            "the nearest point is the far end: {}",
            k.along_link_m
        );
        if tip_owns {
            assert!(k.deformation_m <= 0.0, "the last link presses: {}", k.deformation_m);
        } else {
            assert!(
                (k.deformation_m + k.distance_m).abs() < 1e-15,
                "without a tip contact the link presses"
            );
        }
    }
}

/// One finger swept by a constant torque into a free disc: the link contact's force is `k·δ²`.
#[test]
fn a_link_contact_pushes_with_k_delta_squared_and_keeps_the_balance() {
    let stiffness = 1e6;
    let collisions = CollisionSpec {
        stiffness_n_per_m2: stiffness,
        friction: FrictionSpec::Coulomb,
        friction_coefficient: 0.5,
        kinetic_friction_coefficient: Some(0.4),
        ..CollisionSpec::default()
    };
    let mut plant = finger_under_disc(collisions, [0.0, 0.0]);
    let model = plant.model();
    assert_eq!(model.contacts().len(), 0, "no tip contacts");
    assert!(matches!(
        model.all_contacts()[0].kind,
        ContactKind::Link { link: 0, .. }
    ));
    let (mut touching, mut started) = (0, false);
    for _ in 0..150 {
        let r = plant.step(1_000_000, &[0.02, 0.0]).expect("step");
        started |= r
            .events
            .iter()
            .any(|e| matches!(e, PlantEvent::LinkContactStarted { link: 0, .. }));
        let c = &r.contacts[0];
        if c.in_contact {
            touching += 1;
            let expected = stiffness * c.deformation_m * c.deformation_m;
            assert!((c.normal_force_n - expected).abs() <= 1e-12 * expected, "{c:?}");
            assert!(c.along_link_m > 0.0 && c.along_link_m < 0.08, "{c:?}");
        }
        assert!(!r.contacts[1].in_contact, "the distal link stays clear");
        assert!(
            r.energy.balance_error_j.abs() < 1e-9 * r.energy.input_work_j.abs().max(1e-6),
            "{:?}",
            r.energy
        );
    }
    assert!(
        started && touching > 3,
        "the link never pushed the disc ({touching} samples)"
    );
}

/// A finger swung up by a torque at its first joint into the face of a pivoted body
/// (`link_object = true`; no tip contact): the joint between its links (the distal link lags
/// behind) strikes the face as one link contact with force `k·δ²`, the body turns, and the
/// energy balance holds.
#[test]
fn a_finger_swung_onto_a_pivoted_face_turns_it_through_a_link_contact() {
    let stiffness = 1e6;
    let spec = ModelSpec {
        gravity_m_per_s2: 0.0,
        fingers: vec![two_link_finger()],
        // The face is the line y = 0.02 (outward normal −y), the body above it.
        object: ObjectSpec::Pivoted {
            pivot_m: [0.05, 0.05],
            inertia_kgm2: 1e-4,
            face_distance_m: 0.03,
            face_normal_angle_rad: -std::f64::consts::FRAC_PI_2,
        },
        contacts: vec![],
        collisions: CollisionSpec {
            link_object: Some(true),
            link_radius_m: 0.004,
            stiffness_n_per_m2: stiffness,
            friction: FrictionSpec::Coulomb,
            friction_coefficient: 0.5,
            kinetic_friction_coefficient: Some(0.4),
            ..CollisionSpec::default()
        },
    };
    let model = Model::new(&spec).expect("model");
    assert_eq!(model.all_contacts().len(), 2, "one contact per link");
    let solver = common::adaptive(1e-10);
    let initial = InitialSpec {
        q_rad: Some(vec![vec![0.0, 0.0]]),
        object_angle_rad: Some(0.0),
        ..InitialSpec::default()
    };
    let mut plant = Plant::new(model, solver, &initial).expect("plant");
    let (mut touching, mut deepest_m) = (0, 0.0f64);
    for _ in 0..300 {
        let r = plant.step(1_000_000, &[0.02, 0.0]).expect("step");
        let pressing: Vec<_> = r.contacts.iter().filter(|c| c.in_contact).collect();
        assert!(pressing.len() <= 1, "one contact at a time: {pressing:?}");
        for c in pressing {
            touching += 1;
            deepest_m = deepest_m.max(c.deformation_m);
            let expected = stiffness * c.deformation_m * c.deformation_m;
            assert!((c.normal_force_n - expected).abs() <= 1e-12 * expected, "{c:?}");
        }
        assert!(
            r.energy.balance_error_j.abs() < 1e-9 * r.energy.input_work_j.abs().max(1e-6),
            "{:?}",
            r.energy
        );
    }
    let turned_rad = plant.report().object.unwrap().angle_rad;
    assert!(touching > 10, "the finger never pushed the face ({touching} samples)");
    assert!(turned_rad > 0.01, "the face turned by {turned_rad} rad");
    // Statically this torque presses 0.5 mm in; the strike overshoots that.
    assert!(deepest_m < 5e-3, "the link went {deepest_m} m into the face");
}

/// A finger of two links (0.08 m, 0.05 m) along +x from the origin, tip radius 10 mm.
fn two_link_finger() -> FingerSpec {
    FingerSpec {
        name: "finger".into(),
        base_m: [0.0, 0.0],
        base_angle_rad: 0.0,
        mirrored: false,
        tip_radius_m: 0.01,
        links: vec![link(0.08), link(0.05)],
    }
}

/// One two-link finger along +x, a free disc above its proximal link, no gravity, link
/// contacts with the given collision spec (`link_object_model`, friction) and no tip contact.
fn finger_under_disc(collisions: CollisionSpec, object_velocity_m_per_s: [f64; 2]) -> Plant {
    let spec = ModelSpec {
        gravity_m_per_s2: 0.0,
        fingers: vec![two_link_finger()],
        object: ObjectSpec::Disc {
            mass_kg: 0.05,
            inertia_kgm2: 5.6e-6,
            radius_m: 0.015,
        },
        contacts: vec![],
        collisions: CollisionSpec {
            link_radius_m: 0.004,
            ..collisions
        },
    };
    let solver = common::adaptive(1e-10);
    let initial = InitialSpec {
        q_rad: Some(vec![vec![0.0, 0.0]]),
        object_position_m: Some([0.05, 0.03]),
        object_velocity_m_per_s: Some(object_velocity_m_per_s),
        ..InitialSpec::default()
    };
    Plant::new(Model::new(&spec).expect("model"), solver, &initial).expect("plant")
}

fn rigid_links(friction: FrictionSpec, friction_coefficient: f64) -> CollisionSpec {
    CollisionSpec {
        link_object_model: ContactModelSpec::Rigid,
        friction,
        friction_coefficient,
        kinetic_friction_coefficient: (friction == FrictionSpec::Coulomb).then_some(0.8 * friction_coefficient),
        ..CollisionSpec::default()
    }
}

/// A rigid link contact (`link_object_model = "rigid"`): the proximal link swung into the disc
/// strikes it (an inelastic impact whose loss the balance counts), then carries it on the
/// surface (penetration within the projection's tolerance, a compressive force), and lets it go
/// as the torque ramps down (the force reaches zero: the contact leaves); the energy balance
/// holds throughout. With ideal and with Coulomb friction.
#[test]
fn a_rigid_link_contact_strikes_carries_and_lets_go_without_penetrating() {
    for friction in [FrictionSpec::Ideal, FrictionSpec::Coulomb] {
        let mut plant = finger_under_disc(rigid_links(friction, 0.5), [0.0, 0.0]);
        assert!(plant.model().all_contacts()[0].is_unilateral_rigid());
        let (mut started_ns, mut ended_ns, mut carried) = (None, None, 0);
        let mut deepest_m = f64::NEG_INFINITY;
        for k in 0..400 {
            let torque_nm = if k < 150 { 0.02 } else { 0.02 - 5e-4 * (k - 150) as f64 };
            let r = plant.step(1_000_000, &[torque_nm, 0.0]).expect("step");
            for e in &r.events {
                match e {
                    PlantEvent::LinkContactStarted { link: 0, time_ns, .. } => {
                        started_ns.get_or_insert(*time_ns);
                    }
                    PlantEvent::LinkContactEnded { link: 0, time_ns, .. } => {
                        ended_ns.get_or_insert(*time_ns);
                    }
                    _ => {}
                }
            }
            let c = &r.contacts[0];
            if c.in_contact {
                carried += 1;
                deepest_m = deepest_m.max(c.deformation_m);
                assert!(
                    c.normal_force_n >= -1e-9,
                    "{friction:?} step {k}: a pulling contact {c:?}"
                );
                assert!(c.along_link_m > 0.0 && c.along_link_m < 0.08, "{c:?}");
            }
            assert!(!r.contacts[1].in_contact, "the distal link stays clear");
            let scale = r.energy.input_work_j.abs().max(1e-6);
            assert!(
                r.energy.balance_error_j.abs() < 1e-9 * scale,
                "{friction:?} step {k}: {:?}",
                r.energy
            );
        }
        let (started, ended) = (
            started_ns.expect("the link struck the disc"),
            ended_ns.expect("the disc left"),
        );
        assert!(
            started < ended && ended > 150_000_000,
            "{friction:?}: touched {started} ns, left {ended} ns"
        );
        assert!(carried > 10, "{friction:?}: carried for {carried} samples only");
        assert!(
            deepest_m <= 1e-15,
            "{friction:?}: the rigid link went {deepest_m:e} m into the disc"
        );
        let energy = plant.report().energy;
        assert!(
            energy.impact_loss_j > 0.0,
            "{friction:?}: the strike lost no energy: {energy:?}"
        );
        let disc = plant.report().object.expect("disc");
        assert!(
            disc.velocity_m_per_s[1] > 0.05,
            "{friction:?}: the disc was not thrown: {disc:?}"
        );
    }
}

/// A disc sliding along the link as the link strikes it: with a small static coefficient the
/// impulse that would stop the sliding is outside the cone, so the contact lands slipping
/// (the kinetic impulse against the slip) and friction opposes the slip; with a large one it
/// lands sticking.
#[test]
fn a_rigid_link_struck_by_a_sliding_disc_lands_slipping_unless_the_cone_holds_it() {
    for (mu, lands) in [(0.05, Mode::Slip), (3.0, Mode::Stick)] {
        let mut plant = finger_under_disc(rigid_links(FrictionSpec::Coulomb, mu), [-0.3, -0.2]);
        let mut first = None;
        for k in 0..60 {
            let r = plant.step(1_000_000, &[0.0, 0.0]).expect("step");
            let c = r.contacts[0].clone();
            if c.in_contact {
                first.get_or_insert(c.mode);
                if c.mode == Mode::Slip {
                    assert!(
                        c.tangential_force_n * c.slip_velocity_m_per_s <= 0.0,
                        "μ = {mu}, step {k}: friction drives the slip: {c:?}"
                    );
                }
            }
            let scale = r.energy.kinetic_j.abs().max(1e-6);
            assert!(
                r.energy.balance_error_j.abs() < 1e-9 * scale,
                "μ = {mu} step {k}: {:?}",
                r.energy
            );
        }
        assert_eq!(first, Some(lands), "μ = {mu}: the disc landed {first:?}");
    }
}
