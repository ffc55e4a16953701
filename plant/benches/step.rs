//! Time per 1 ms control step of the paper 000 two-finger soft-contact model (2 × 4 joints +
//! disc, gravity 9.81), with RK4 (1 and 4 substeps) and the adaptive pair. Run with
//! `cargo bench -p handsim-plant`.

use criterion::{criterion_group, criterion_main, Criterion};
use handsim_plant::kinematics::FingerKinematics;
use handsim_plant::spec::{CollisionSpec, ContactModelSpec, ContactSpec, FingerSpec, FrictionSpec, LinkSpec, ObjectSpec, RollingForm};
use handsim_plant::{InitialSpec, IntegratorSpec, Model, ModelSpec, Plant, SolverSpec, Stabilization};
use nalgebra::DVector;

fn finger(name: &str, base_x: f64, mirrored: bool) -> FingerSpec {
    let (l, lc, m, i) = (
        [0.1, 0.08, 0.06, 0.03],
        [0.045, 0.035, 0.025, 0.01],
        [0.5, 0.3, 0.15, 0.1],
        [6.5e-4, 2.5e-4, 5e-5, 2e-6],
    );
    FingerSpec {
        name: name.into(),
        base_m: [base_x, 0.0],
        base_angle_rad: 0.0,
        mirrored,
        tip_radius_m: 0.02,
        links: (0..4)
            .map(|j| LinkSpec {
                length_m: l[j],
                com_m: lc[j],
                mass_kg: m[j],
                inertia_kgm2: i[j],
                viscous_nms_per_rad: 0.0,
                coulomb_nm: 0.0,
                coulomb_gain_s_per_rad: 100.0,
                radius_m: None,
            })
            .collect(),
    }
}

fn plant(integrator: IntegratorSpec) -> Plant {
    let spec = ModelSpec {
        collisions: CollisionSpec::none(),
        gravity_m_per_s2: 9.81,
        fingers: vec![finger("left", 0.0, true), finger("right", 0.1523, false)],
        object: ObjectSpec::Disc {
            mass_kg: 0.1,
            inertia_kgm2: 2e-3,
            radius_m: 0.05,
        },
        contacts: ["left", "right"]
            .iter()
            .map(|f| ContactSpec {
                finger: f.to_string(),
                surface: None,
                model: ContactModelSpec::Soft,
                stiffness_n_per_m2: Some(1e4),
                rolling: RollingForm::Exact,
                friction: FrictionSpec::Ideal,
                friction_coefficient: 1.0,
                kinetic_friction_coefficient: None,
            })
            .collect(),
    };
    let initial = InitialSpec {
        q_rad: Some(vec![vec![0.75, 1.0, 0.65, 0.2], vec![0.85, 0.8, 0.8, 0.2]]),
        object_position_m: Some([0.075, 0.21]),
        ..Default::default()
    };
    let solver = SolverSpec {
        integrator,
        stabilization: Stabilization::Projection,
    };
    Plant::new(Model::new(&spec).unwrap(), solver, &initial).unwrap()
}

/// A gravity-compensated joint PD hold of the initial posture (kp 1 N·m/rad, kd 0.002
/// N·m·s/rad: below the 2·H₄₄/period limit where a zero-order-held damping term turns
/// unstable): the disc stays wedged between the tips, so every step has both soft contacts
/// pressed and rolling.
fn hold(p: &Plant, q0: &[f64], tau: &mut [f64]) {
    let (model, r) = (p.model(), p.report());
    let mut g = DVector::zeros(model.joint_count());
    for f in model.fingers() {
        let k = FingerKinematics::at(f, &r.q_rad[f.dofs()], &r.qdot_rad_per_s[f.dofs()]);
        k.gravity(f, model.gravity_m_per_s2(), &mut g, f.first_dof);
    }
    for (i, t) in tau.iter_mut().enumerate() {
        *t = g[i] - (r.q_rad[i] - q0[i]) - 0.002 * r.qdot_rad_per_s[i];
    }
}

fn bench(c: &mut Criterion) {
    let cases = [
        ("rk4_1_substep", IntegratorSpec::Rk4 { substeps: 1 }),
        ("rk4_4_substeps", IntegratorSpec::Rk4 { substeps: 4 }),
        (
            "adaptive_1e-9",
            IntegratorSpec::Adaptive {
                relative_tolerance: 1e-9,
                absolute_tolerance: 1e-12,
            },
        ),
    ];
    let mut group = c.benchmark_group("control_step_1ms_two_fingers_soft_disc");
    for (name, integrator) in cases {
        let mut p = plant(integrator);
        let q0 = p.report().q_rad.clone();
        let mut tau = vec![0.0; 8];
        group.bench_function(name, |b| {
            b.iter(|| {
                hold(&p, &q0, &mut tau);
                let report = p.step(1_000_000, &tau).expect("the held grasp integrates");
                assert!(report.contacts.iter().all(|c| c.in_contact), "the grasp must hold");
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
