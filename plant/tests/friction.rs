//! Coulomb stick–slip at the tips (`friction.rs`), checked from first principles: the pinch
//! threshold `2·μs·f = M·g` and the sliding acceleration `g − 2·μk·f/M`, the stick ⇒ slip
//! switch located where `|λ| = μs·|f|`, the kinetic force opposing the slip, the energy
//! balance with friction work, and the Painlevé check of a rigid contact.

use handsim_plant::report::{Mode, PlantEvent};
use handsim_plant::spec::{
    CollisionSpec, ContactModelSpec, ContactSpec, FingerSpec, FrictionSpec, InconsistentInitial, LinkSpec, ObjectSpec,
    RollingForm,
};
use handsim_plant::{
    InitialSpec, IntegratorSpec, Model, ModelError, ModelSpec, Plant, SolverSpec, Stabilization, StepError,
};

const G: f64 = 9.81;
const DISC_MASS_KG: f64 = 0.1;
const DISC_RADIUS_M: f64 = 0.03;
const TIP_RADIUS_M: f64 = 0.01;
const LINK_M: f64 = 0.08;
const STIFFNESS: f64 = 1e6;
const MU_S: f64 = 0.5;
const MU_K: f64 = 0.4;
const PERIOD_NS: u64 = 1_000_000;

fn adaptive() -> SolverSpec {
    SolverSpec {
        integrator: IntegratorSpec::Adaptive {
            relative_tolerance: 1e-11,
            absolute_tolerance: 1e-13,
        },
        stabilization: Stabilization::Projection,
    }
}

fn rk4(substeps: u32) -> SolverSpec {
    SolverSpec {
        integrator: IntegratorSpec::Rk4 { substeps },
        stabilization: Stabilization::Projection,
    }
}

fn hanging_finger(name: &str, base_x_m: f64, mirrored: bool) -> FingerSpec {
    FingerSpec {
        name: name.into(),
        base_m: [base_x_m, LINK_M],
        base_angle_rad: -std::f64::consts::FRAC_PI_2,
        mirrored,
        tip_radius_m: TIP_RADIUS_M,
        links: vec![LinkSpec {
            length_m: LINK_M,
            com_m: LINK_M / 2.0,
            mass_kg: 0.05,
            inertia_kgm2: 0.05 * LINK_M * LINK_M / 12.0,
            viscous_nms_per_rad: 0.0,
            coulomb_nm: 0.0,
            coulomb_gain_s_per_rad: 100.0,
            radius_m: None,
        }],
    }
}

fn coulomb(finger: &str, model: ContactModelSpec) -> ContactSpec {
    ContactSpec {
        finger: finger.into(),
        surface: None,
        model,
        stiffness_n_per_m2: (model == ContactModelSpec::Soft).then_some(STIFFNESS),
        rolling: RollingForm::Exact,
        friction: FrictionSpec::Coulomb,
        friction_coefficient: MU_S,
        kinetic_friction_coefficient: Some(MU_K),
    }
}

/// Two hanging one-link fingers squeezing a disc with horizontal normals; the tips pressed in
/// by `δ = √(f/k)`, `f` the normal force at the start.
fn pinch_model(normal_force_n: f64, gravity_m_per_s2: f64) -> ModelSpec {
    let base_x_m = DISC_RADIUS_M + TIP_RADIUS_M - (normal_force_n / STIFFNESS).sqrt();
    ModelSpec {
        collisions: CollisionSpec::none(),
        gravity_m_per_s2,
        fingers: vec![
            hanging_finger("left", -base_x_m, true),
            hanging_finger("right", base_x_m, false),
        ],
        object: ObjectSpec::Disc {
            mass_kg: DISC_MASS_KG,
            inertia_kgm2: 0.5 * DISC_MASS_KG * DISC_RADIUS_M * DISC_RADIUS_M,
            radius_m: DISC_RADIUS_M,
        },
        contacts: vec![
            coulomb("left", ContactModelSpec::Soft),
            coulomb("right", ContactModelSpec::Soft),
        ],
    }
}

fn initial(qdot_rad_per_s: f64, object_angular_velocity_rad_per_s: f64) -> InitialSpec {
    InitialSpec {
        q_rad: Some(vec![vec![0.0], vec![0.0]]),
        qdot_rad_per_s: Some(vec![vec![qdot_rad_per_s], vec![qdot_rad_per_s]]),
        object_position_m: Some([0.0, 0.0]),
        object_angular_velocity_rad_per_s: Some(object_angular_velocity_rad_per_s),
        ..InitialSpec::default()
    }
}

/// The joint torque that holds a sticking tip with normal force `f` and tangential force `λ`:
/// the contact point is `r − δ` inboard of the hanging link, so `λ` has a moment too.
fn holding_torque_nm(normal_force_n: f64, tangential_force_n: f64) -> f64 {
    let delta_m = (normal_force_n / STIFFNESS).sqrt();
    -(LINK_M * normal_force_n + (TIP_RADIUS_M - delta_m) * tangential_force_n)
}

fn plant(spec: &ModelSpec, solver: SolverSpec, init: &InitialSpec) -> Plant {
    Plant::new(Model::new(spec).expect("model"), solver, init).expect("initial state")
}

#[test]
fn the_pinch_holds_above_the_threshold_and_slides_below_it() {
    let weight_n = DISC_MASS_KG * G;
    for (factor, holds) in [(1.1, true), (0.9, false)] {
        // Normal force that makes 2·μs·f = factor·M·g; the torque that would hold it.
        let f_n = factor * weight_n / (2.0 * MU_S);
        let tau = holding_torque_nm(f_n, weight_n / 2.0);
        // In balance at the start: with the holding force, or the sliding one below threshold.
        let start_n = if holds { f_n } else { sliding_normal_force_n(tau) };
        let mut p = plant(&pinch_model(start_n, G), adaptive(), &initial(0.0, 0.0));
        let torques = [tau, tau];
        let first = p.step(PERIOD_NS, &torques).expect("step").clone();
        let slip_started = first
            .events
            .iter()
            .filter(|e| matches!(e, PlantEvent::SlipStarted { time_ns: 0, .. }))
            .count();
        if holds {
            assert_eq!(slip_started, 0, "{:?}", first.events);
            for _ in 1..500 {
                let r = p.step(PERIOD_NS, &torques).expect("step");
                let y = r.object.unwrap().position_m[1];
                assert!(y.abs() < 1e-12, "t = {} ns: the held disc moved to y = {y}", r.time_ns);
                for c in &r.contacts {
                    assert_eq!(c.mode, Mode::Stick);
                    assert!(c.slip_velocity_m_per_s.abs() < 1e-12, "{}", c.slip_velocity_m_per_s);
                    assert!(c.friction_cone_ratio < 1.0 / 1.1 + 1e-9, "{}", c.friction_cone_ratio);
                }
            }
        } else {
            assert_eq!(slip_started, 2, "both contacts slip from t = 0: {:?}", first.events);
            // Over the first millisecond: the disc's mean acceleration against g − 2·μk·f/M
            // with f averaged over the same interval (trapezoid; f barely changes).
            let f_mean_n = 0.5 * (first.contacts[0].normal_force_n + start_n);
            let predicted = G - 2.0 * MU_K * f_mean_n / DISC_MASS_KG;
            let measured = -first.object.unwrap().velocity_m_per_s[1] / 1e-3;
            assert!(
                (measured / predicted - 1.0).abs() < 0.01,
                "acceleration {measured} m/s² against g − 2·μk·f/M = {predicted}"
            );
            let mut lost = false;
            for _ in 1..500 {
                let r = p.step(PERIOD_NS, &torques).expect("step");
                for e in &r.events {
                    if let PlantEvent::ContactLost { time_ns, .. } = e {
                        // Located where δ reaches zero, not at the end of a step.
                        assert!(time_ns % PERIOD_NS != 0, "contact lost at {time_ns} ns");
                        lost = true;
                    }
                }
                if !lost {
                    assert!(r.contacts.iter().all(|c| c.mode == Mode::Slip), "{:?}", r.contacts);
                }
            }
            assert!(lost, "the sliding disc leaves the fingers");
            assert!(p.report().object.unwrap().position_m[1] < -0.01);
        }
    }
}

/// Normal force of a hanging tip in balance while sliding: `|τ| = L·f + (r − δ)·μk·f`.
fn sliding_normal_force_n(tau: f64) -> f64 {
    let mut f = tau.abs() / LINK_M;
    for _ in 0..50 {
        let delta_m = (f / STIFFNESS).sqrt();
        f = tau.abs() / (LINK_M + (TIP_RADIUS_M - delta_m) * MU_K);
    }
    f
}

/// Fingers opening from a held pinch: the normal force falls, the sticking force reaches the
/// cone inside a control period, and the switch is located there.
#[test]
fn stick_to_slip_is_located_where_the_cone_is_reached() {
    let weight_n = DISC_MASS_KG * G;
    let f_n = 1.1 * weight_n / (2.0 * MU_S);
    let tau = holding_torque_nm(f_n, weight_n / 2.0);
    for solver in [adaptive(), rk4(4)] {
        let mut p = plant(&pinch_model(f_n, G), solver, &initial(1.0, 0.0));
        let mut found = None;
        for _ in 0..300 {
            let r = p.step(PERIOD_NS, &[tau, tau]).expect("step");
            if let Some(PlantEvent::SlipStarted {
                time_ns,
                friction_cone_ratio,
                ..
            }) = r.events.iter().find(|e| matches!(e, PlantEvent::SlipStarted { .. }))
            {
                found = Some((*time_ns, *friction_cone_ratio));
                break;
            }
        }
        let (time_ns, ratio) =
            found.unwrap_or_else(|| panic!("{solver:?}: the opening fingers never let the disc slip"));
        assert!(
            (ratio - 1.0).abs() < 1e-9,
            "{solver:?}: |λ|/(μs·f) = {ratio} at the switch"
        );
        assert!(
            time_ns % PERIOD_NS != 0,
            "{solver:?}: switch at {time_ns} ns, on a period boundary"
        );
    }
}

/// With `μk = μs` (the default) the force is continuous across stick ⇒ slip, so a slip
/// velocity starts with zero acceleration and round-off decides its first sign. The opening
/// pinch goes through stick–slip cycles as its normal force swings; every switch is located
/// where the cone is reached and none chatters (a chattering contact stops the run).
#[test]
fn with_equal_coefficients_the_opening_pinch_cycles_through_stick_and_slip_without_chattering() {
    let weight_n = DISC_MASS_KG * G;
    let f_n = 1.1 * weight_n / (2.0 * MU_S);
    let tau = holding_torque_nm(f_n, weight_n / 2.0);
    let mut spec = pinch_model(f_n, G);
    for contact in &mut spec.contacts {
        contact.kinetic_friction_coefficient = None;
    }
    for solver in [adaptive(), rk4(4)] {
        let mut p = plant(&spec, solver, &initial(1.0, 0.0));
        let mut ratios = Vec::new();
        for _ in 0..300 {
            let r = p
                .step(PERIOD_NS, &[tau, tau])
                .unwrap_or_else(|e| panic!("{solver:?}: {e}"));
            ratios.extend(r.events.iter().filter_map(|e| match e {
                PlantEvent::SlipStarted {
                    friction_cone_ratio, ..
                } => Some(*friction_cone_ratio),
                _ => None,
            }));
        }
        assert!(ratios.len() >= 4, "{solver:?}: {} slips", ratios.len());
        let located = ratios.iter().filter(|r| (*r - 1.0).abs() < 1e-9).count();
        // A switch of both tips at one instant is decided one tip after the other: the second
        // may push the first just past its cone, which then slips again at that instant.
        assert!(
            located + 2 >= ratios.len(),
            "{solver:?}: cone ratios at the slips {ratios:?}"
        );
        assert!(
            p.report().object.unwrap().position_m[1] < -1e-3,
            "{solver:?}: the disc slides down"
        );
    }
}

#[test]
fn the_kinetic_force_opposes_the_slip_and_its_work_only_grows() {
    let weight_n = DISC_MASS_KG * G;
    let f_n = 0.9 * weight_n / (2.0 * MU_S);
    let tau = holding_torque_nm(f_n, weight_n / 2.0);
    for solver in [adaptive(), rk4(4)] {
        let mut p = plant(&pinch_model(f_n, G), solver, &initial(0.0, 0.0));
        let mut slipping_samples = 0;
        let mut work = [0.0; 2];
        for _ in 0..200 {
            let r = p.step(PERIOD_NS, &[tau, tau]).expect("step");
            for (c, w) in r.contacts.iter().zip(&mut work) {
                if c.mode == Mode::Slip {
                    slipping_samples += 1;
                    assert!(
                        c.tangential_force_n * c.slip_velocity_m_per_s < 0.0,
                        "t = {} ns: force {} and slip velocity {} of {}",
                        r.time_ns,
                        c.tangential_force_n,
                        c.slip_velocity_m_per_s,
                        c.finger
                    );
                    let bound = MU_K * c.normal_force_n;
                    assert!((c.tangential_force_n.abs() - bound).abs() <= 1e-12 * bound);
                }
                assert!(c.friction_work_j >= *w, "friction work fell");
                *w = c.friction_work_j;
            }
        }
        assert!(slipping_samples > 100, "{slipping_samples}");
        assert!(p.report().energy.contact_friction_j > 0.0);
    }
}

/// A spinning disc between two pressing fingers without gravity: it starts sliding, friction
/// brakes it, it sticks again; 10 s adaptive, energy balance within 1e-9 of the initial energy.
#[test]
fn energy_balance_closes_with_friction_over_ten_seconds() {
    let f_n = 1.0;
    let tau = holding_torque_nm(f_n, 0.0);
    let mut spec = pinch_model(f_n, 0.0);
    // Damped joints: the grasp settles once the spin has stopped (an undamped one drifts into
    // a chaotic tumble within seconds).
    for finger in &mut spec.fingers {
        finger.links[0].viscous_nms_per_rad = 2e-3;
    }
    let mut p = plant(&spec, adaptive(), &initial(0.0, 20.0));
    assert!(p.data().modes.iter().all(|m| m.is_slip()), "{:?}", p.data().modes);
    let initial_j = p.report().energy.total_j;
    let mut stopped = false;
    let mut worst: f64 = 0.0;
    for _ in 0..10_000 {
        let r = p.step(PERIOD_NS, &[tau, tau]).expect("step");
        stopped |= r.events.iter().any(|e| matches!(e, PlantEvent::SlipStopped { .. }));
        worst = worst.max(r.energy.balance_error_j.abs());
    }
    let e = &p.report().energy;
    assert!(stopped, "friction never stopped the spin");
    assert!(
        e.contact_friction_j > 0.5 * initial_j,
        "friction took {} J of {initial_j} J",
        e.contact_friction_j
    );
    assert!(
        worst <= 1e-9 * initial_j.abs(),
        "balance error {worst} J, initial energy {initial_j} J"
    );
}

/// One rigid fingertip on a heavy pivoted face (normal −y into the face), the finger's link at
/// `π − ψ` so that a positive torque moves the tip at `ψ` from the normal: into the face and
/// along it. Sticking needs `|λ|/f = tan ψ`.
fn pusher(psi_rad: f64, mu: f64) -> Plant {
    let beta = std::f64::consts::PI - psi_rad;
    let length_m = 0.1;
    let tip = [length_m * beta.cos(), length_m * beta.sin()];
    let face_y_m = tip[1] - TIP_RADIUS_M;
    let spec = ModelSpec {
        collisions: CollisionSpec::none(),
        gravity_m_per_s2: 0.0,
        fingers: vec![FingerSpec {
            name: "pusher".into(),
            base_m: [0.0, 0.0],
            base_angle_rad: beta,
            mirrored: false,
            tip_radius_m: TIP_RADIUS_M,
            links: vec![LinkSpec {
                length_m,
                com_m: 0.05,
                mass_kg: 0.1,
                inertia_kgm2: 1e-4,
                viscous_nms_per_rad: 0.0,
                coulomb_nm: 0.0,
                coulomb_gain_s_per_rad: 100.0,
                radius_m: None,
            }],
        }],
        // Pivot on the face line, 5 cm to the side: turning moves the contact point along the
        // normal only, so the face resists the tip's tangential motion.
        object: ObjectSpec::Pivoted {
            pivot_m: [tip[0] + 0.05, face_y_m],
            inertia_kgm2: 1e-3,
            face_distance_m: 0.0,
            face_normal_angle_rad: std::f64::consts::FRAC_PI_2,
        },
        contacts: vec![ContactSpec {
            friction_coefficient: mu,
            kinetic_friction_coefficient: None,
            ..coulomb("pusher", ContactModelSpec::Rigid)
        }],
    };
    let init = InitialSpec {
        q_rad: Some(vec![vec![0.0]]),
        inconsistent: InconsistentInitial::Error,
        ..InitialSpec::default()
    };
    plant(&spec, rk4(4), &init)
}

/// `μ·tan ψ > 1`: the textbook Painlevé configuration of a rigid contact.
#[test]
fn a_painleve_configuration_is_an_error_naming_the_contact() {
    let mut p = pusher(70f64.to_radians(), 1.0);
    match p.step(PERIOD_NS, &[1.0]) {
        Err(e @ StepError::Painleve { .. }) => {
            let text = e.to_string();
            assert!(text.contains("\"pusher\"") && text.contains("Painlevé"), "{text}");
        }
        other => panic!("expected a Painlevé error, got {other:?}"),
    }
}

/// `tan ψ > μ` but `μ·tan ψ < 1`: a rigid tip slides, well-posed, with the kinetic force on
/// its normal multiplier; energy balance and the force's sign hold.
#[test]
fn a_rigid_tip_slides_along_a_face() {
    let mut p = pusher(30f64.to_radians(), 0.3);
    for _ in 0..200 {
        let r = p.step(PERIOD_NS, &[0.02]).expect("step");
        let c = &r.contacts[0];
        assert_eq!(c.mode, Mode::Slip, "t = {} ns", r.time_ns);
        assert!(c.normal_force_n > 0.0);
        assert!((c.tangential_force_n.abs() - 0.3 * c.normal_force_n).abs() < 1e-12 * c.normal_force_n);
        if r.step > 1 {
            assert!(c.tangential_force_n * c.slip_velocity_m_per_s < 0.0, "{c:?}");
        }
        assert!(r.residuals.position_max_m < 1e-12, "{:?}", r.residuals);
        assert!(
            r.energy.balance_error_j.abs() < 1e-9 * r.energy.input_work_j.abs().max(1e-9),
            "{:?}",
            r.energy
        );
    }
    assert!(p.report().energy.contact_friction_j > 0.0);
}

#[test]
fn friction_keys_are_checked() {
    let mut spec = pinch_model(1.0, G);
    spec.contacts[1].kinetic_friction_coefficient = Some(0.6);
    match Model::new(&spec) {
        Err(ModelError::KineticAboveStatic { key, kinetic, .. }) => {
            assert_eq!(key, "model.contacts[1].kinetic_friction_coefficient");
            assert_eq!(kinetic, 0.6);
        }
        other => panic!("{other:?}"),
    }
    spec.contacts[1].friction = FrictionSpec::Ideal;
    assert!(matches!(Model::new(&spec), Err(ModelError::KineticWithIdeal { .. })));
    spec.contacts[1].kinetic_friction_coefficient = None;
    let model = Model::new(&spec).expect("ideal without a kinetic coefficient");
    assert!(model.has_coulomb_friction(), "contact 0 is still Coulomb");
}
