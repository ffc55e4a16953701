//! Time per 1 ms control step of the paper 000 two-finger soft-contact model (2 × 4 joints +
//! disc, gravity 9.81), with RK4 (1 and 4 substeps) and the adaptive pair, for two variants of
//! the same model, same initial state and same torques, side by side:
//!
//! * `ideal` — the papers' plant: ideal (never slipping) tips, no link collisions (the
//!   baseline, unchanged);
//! * `coulomb_collisions` — Coulomb stick–slip at both tips and every link a capsule (radius
//!   5 mm, k 1e6, Coulomb μs 0.5) colliding with the disc.
//!
//! The held grasp must stick, as a held grasp does, so that both variants integrate the same
//! motion and the difference is the cost of the Coulomb and collision code alone. This hold
//! does not squeeze: the contact normals are nearly horizontal, each tip carries about half
//! the disc's weight (≈ 0.49 N) tangentially on a normal force of ≈ 0.25 N that oscillates
//! down to ≈ 2e-6 N (near 570 ms), so `|λ|/f` reaches ≈ 2.5e5. With μs = 1 the tips slip at 8 ms
//! and the disc drops; the tips' static coefficient is therefore [`TIP_STATIC_MU`], far above
//! that ratio (μk 0.8). While a contact sticks its cost does not depend on μs: the rows, the
//! switching functions and their location are the same. The links stay clear of the disc
//! (≥ 6 mm), so the link contacts are off: the evaluations inside a step settle them by the
//! clearance bound (`clearance.rs`), the report computes their geometry exactly, no row.
//! Before timing, the bench checks this: Coulomb tips, link contacts present, 1000 steps of
//! both variants sticking throughout with the same joint angles.
//!
//! Criterion times each `<integrator>/<variant>` (one unit: the hold's torques, one step, the
//! grasp check). After its groups the bench times the variants again in the same process
//! (plus `coulomb_only` and `collisions_only`, to split the difference), in interleaved
//! batches, both per unit and per `Plant::step` alone, and prints the medians and the median
//! per-batch ratios to `ideal` per integrator. Run with
//! `cargo bench -p handsim-plant --bench step`.

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{criterion_group, Criterion};
use handsim_plant::kinematics::FingerKinematics;
use handsim_plant::model::{ContactKind, Friction};
use handsim_plant::report::Mode;
use handsim_plant::spec::{
    CollisionSpec, ContactModelSpec, ContactSpec, FingerSpec, FrictionSpec, LinkSpec, ObjectSpec, RollingForm,
};
use handsim_plant::{
    InitialSpec, IntegratorSpec, Model, ModelSpec, Plant, SolverSpec, Stabilization, StepError, StepReport,
};
use nalgebra::DVector;

/// Static friction coefficient of the Coulomb tips: far above the largest `|λ|/f` (≈ 2.5e5)
/// of this hold, so that the tips stick throughout (see the module docs).
const TIP_STATIC_MU: f64 = 1e7;

/// Kinetic friction coefficient of the Coulomb tips (never used: they stick).
const TIP_KINETIC_MU: f64 = 0.8;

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

/// Which physics the same two-finger disc model has.
#[derive(Clone, Copy, PartialEq)]
enum Variant {
    /// Ideal tips, no link collisions (the papers' plant, the baseline).
    Ideal,
    /// Coulomb tips and link–object collisions (the physical default).
    CoulombCollisions,
    /// Coulomb tips, no link collisions (breakdown only).
    CoulombOnly,
    /// Ideal tips, link–object collisions (breakdown only).
    CollisionsOnly,
}

impl Variant {
    fn name(self) -> &'static str {
        match self {
            Variant::Ideal => "ideal",
            Variant::CoulombCollisions => "coulomb_collisions",
            Variant::CoulombOnly => "coulomb_only",
            Variant::CollisionsOnly => "collisions_only",
        }
    }

    fn coulomb_tips(self) -> bool {
        matches!(self, Variant::CoulombCollisions | Variant::CoulombOnly)
    }

    fn link_collisions(self) -> bool {
        matches!(self, Variant::CoulombCollisions | Variant::CollisionsOnly)
    }
}

fn spec(variant: Variant) -> ModelSpec {
    let (friction, static_mu, kinetic_mu) = if variant.coulomb_tips() {
        (FrictionSpec::Coulomb, TIP_STATIC_MU, Some(TIP_KINETIC_MU))
    } else {
        (FrictionSpec::Ideal, 1.0, None)
    };
    let collisions = if variant.link_collisions() {
        CollisionSpec {
            link_object: Some(true),
            finger_finger: Some(true),
            // Less than the tip radius (0.02), so that the tips, not the last links, touch.
            link_radius_m: 0.005,
            stiffness_n_per_m2: 1e6,
            friction: FrictionSpec::Coulomb,
            friction_coefficient: 0.5,
            ..CollisionSpec::default()
        }
    } else {
        CollisionSpec::none()
    };
    ModelSpec {
        collisions,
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
                friction,
                friction_coefficient: static_mu,
                kinetic_friction_coefficient: kinetic_mu,
            })
            .collect(),
    }
}

fn plant(variant: Variant, integrator: IntegratorSpec) -> Plant {
    let initial = InitialSpec {
        q_rad: Some(vec![vec![0.75, 1.0, 0.65, 0.2], vec![0.85, 0.8, 0.8, 0.2]]),
        object_position_m: Some([0.075, 0.21]),
        ..Default::default()
    };
    let solver = SolverSpec {
        integrator,
        stabilization: Stabilization::Projection,
    };
    Plant::new(Model::new(&spec(variant)).unwrap(), solver, &initial).unwrap()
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

/// A plant of one variant held in its initial posture: one timed unit is `hold` + one 1 ms
/// step + the check that both tips still press (and, with Coulomb tips, stick).
struct Held {
    variant: Variant,
    plant: Plant,
    q0: Vec<f64>,
    tau: Vec<f64>,
}

impl Held {
    fn new(variant: Variant, integrator: IntegratorSpec) -> Self {
        let plant = plant(variant, integrator);
        let q0 = plant.report().q_rad.clone();
        let tau = vec![0.0; plant.model().joint_count()];
        let mut held = Self {
            variant,
            plant,
            q0,
            tau,
        };
        held.check_model();
        held.step();
        held
    }

    /// The variant's model really has what it says (before any timing).
    fn check_model(&self) {
        let model = self.plant.model();
        let (tips, all) = (model.contacts(), model.all_contacts());
        assert_eq!(tips.len(), 2);
        assert_eq!(
            model.has_coulomb_friction(),
            self.variant.coulomb_tips() || self.variant.link_collisions()
        );
        assert!(tips.iter().all(|c| c.kind == ContactKind::Tip));
        if self.variant.coulomb_tips() {
            assert!(tips.iter().all(|c| c.friction
                == Friction::Coulomb {
                    static_coefficient: TIP_STATIC_MU,
                    kinetic_coefficient: TIP_KINETIC_MU
                }));
        } else {
            assert!(tips.iter().all(|c| c.friction == Friction::Ideal));
        }
        if self.variant.link_collisions() {
            assert!(all.len() > tips.len(), "link contacts exist");
            let links = &all[tips.len()..model.first_finger_contact()];
            assert_eq!(links.len(), 8, "one link contact per link");
            assert_eq!(all.len(), links.len() + 3, "and one finger–finger contact");
            assert!(links
                .iter()
                .all(|c| matches!(c.kind, ContactKind::Link { radius_m, .. } if radius_m == 0.005)));
            assert!(links.iter().all(|c| matches!(c.friction, Friction::Coulomb { .. })));
        } else {
            assert_eq!(all.len(), tips.len(), "no link contacts");
        }
    }

    /// One timed unit (hold, step, check).
    fn step(&mut self) {
        hold(&self.plant, &self.q0, &mut self.tau);
        let report = self.plant.step(1_000_000, &self.tau);
        check_grasp(report);
    }

    /// The same unit ⇒ the time of `Plant::step` alone.
    fn timed_step(&mut self) -> Duration {
        hold(&self.plant, &self.q0, &mut self.tau);
        let start = Instant::now();
        let report = self.plant.step(1_000_000, &self.tau);
        let elapsed = start.elapsed();
        check_grasp(report);
        elapsed
    }
}

/// A step's outcome ⇒ panics unless both tips still press and stick.
fn check_grasp(report: Result<&StepReport, StepError>) {
    let report = report.expect("the held grasp integrates");
    let mut tips = report
        .contacts
        .iter()
        .filter(|c| c.link.is_none() && c.other_finger.is_none());
    assert!(
        tips.all(|c| c.in_contact && c.mode == Mode::Stick),
        "the grasp must hold (and stick)"
    );
    black_box(report);
}

/// Both variants from the same start for `steps` steps: the tips stick throughout (`step`
/// checks it), no link touches the disc and the joint angles agree, so the two integrate the
/// same motion.
fn check_same_motion(integrator: IntegratorSpec, steps: usize) {
    let mut ideal = Held::new(Variant::Ideal, integrator);
    let mut coulomb = Held::new(Variant::CoulombCollisions, integrator);
    for _ in 0..steps {
        ideal.step();
        coulomb.step();
        let report = coulomb.plant.report();
        assert!(
            report.contacts.iter().all(|c| c.link.is_none() || !c.in_contact),
            "no link touches the disc"
        );
    }
    let (a, b) = (&ideal.plant.report().q_rad, &coulomb.plant.report().q_rad);
    let gap = a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
    assert!(
        gap < 1e-9,
        "ideal and Coulomb grasps differ by {gap:e} rad after {steps} steps"
    );
}

fn integrators() -> [(&'static str, IntegratorSpec); 3] {
    [
        ("rk4_1", IntegratorSpec::Rk4 { substeps: 1 }),
        ("rk4_4", IntegratorSpec::Rk4 { substeps: 4 }),
        (
            "adaptive_1e-9",
            IntegratorSpec::Adaptive {
                relative_tolerance: 1e-9,
                absolute_tolerance: 1e-12,
            },
        ),
    ]
}

fn bench(c: &mut Criterion) {
    for (name, integrator) in integrators() {
        check_same_motion(integrator, 1000);
        let mut group = c.benchmark_group(name);
        for variant in [Variant::Ideal, Variant::CoulombCollisions] {
            let mut held = Held::new(variant, integrator);
            group.bench_function(variant.name(), |b| b.iter(|| held.step()));
        }
        group.finish();
    }
}

/// Median of a non-empty list.
fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// `steps` timed units ⇒ ns per unit (hold, step, check: what criterion times) and ns per
/// `Plant::step` alone.
fn time_batch(held: &mut Held, steps: usize) -> (f64, f64) {
    let mut step = Duration::ZERO;
    let start = Instant::now();
    for _ in 0..steps {
        step += held.timed_step();
    }
    let unit = start.elapsed();
    (
        unit.as_nanos() as f64 / steps as f64,
        step.as_nanos() as f64 / steps as f64,
    )
}

/// One variant's medians over the batches: ns per unit, ns per step, and the per-batch ratios
/// of both to `ideal` in the same batch round.
struct Timing {
    variant: Variant,
    unit_ns: f64,
    step_ns: f64,
    unit_ratio: f64,
    step_ratio: f64,
}

/// Every variant of one integrator, fresh plants stepped in lockstep (the same number of
/// steps each, so that they stay at the same simulated time), in interleaved batches of about
/// `batch` each ⇒ their timings.
fn ratios(integrator: IntegratorSpec, batches: usize, batch: Duration) -> Vec<Timing> {
    let variants = [
        Variant::Ideal,
        Variant::CoulombCollisions,
        Variant::CoulombOnly,
        Variant::CollisionsOnly,
    ];
    let mut helds: Vec<Held> = variants.iter().map(|&v| Held::new(v, integrator)).collect();
    // Warm up past the initial transient (1 s) and for at least `batch`, then size the batches
    // from the average unit.
    let warm = Instant::now();
    let mut warm_steps = 0;
    while warm_steps < 1000 || warm.elapsed() < batch {
        for h in helds.iter_mut() {
            h.step();
        }
        warm_steps += 1;
    }
    let average = warm.elapsed().as_secs_f64() / (warm_steps * variants.len()) as f64;
    let steps = ((batch.as_secs_f64() / average) as usize).max(10);
    let mut ns = vec![Vec::new(); variants.len()];
    for b in 0..batches {
        // Rotate the order so that no variant always runs first.
        for k in 0..variants.len() {
            let i = (b + k) % variants.len();
            ns[i].push(time_batch(&mut helds[i], steps));
        }
    }
    let ratio = |i: usize, pick: fn(&(f64, f64)) -> f64| {
        median(ns[i].iter().zip(&ns[0]).map(|(x, base)| pick(x) / pick(base)).collect())
    };
    variants
        .iter()
        .enumerate()
        .map(|(i, &variant)| Timing {
            variant,
            unit_ns: median(ns[i].iter().map(|x| x.0).collect()),
            step_ns: median(ns[i].iter().map(|x| x.1).collect()),
            unit_ratio: ratio(i, |x| x.0),
            step_ratio: ratio(i, |x| x.1),
        })
        .collect()
}

/// The ratio table, after criterion's groups (a short smoke run unless `cargo bench`).
fn print_ratios() {
    let args: Vec<String> = std::env::args().collect();
    // Listing prints names only; profiling (`--profile-time`) should sample criterion's
    // selected benchmark alone.
    if args.iter().any(|a| a == "--list" || a == "--profile-time") {
        return;
    }
    let full = args.iter().any(|a| a == "--bench") && !args.iter().any(|a| a == "--test");
    let (batches, batch) = if full {
        (15, Duration::from_millis(40))
    } else {
        (1, Duration::from_millis(1))
    };
    println!();
    println!(
        "ns per 1 ms control step, median of {batches} interleaved batches; ratio: median per-batch ratio to ideal"
    );
    println!("  unit = hold + Plant::step + check (what criterion times); step = Plant::step alone");
    println!(
        "{:<14} {:<20} {:>9} {:>9} {:>11} {:>11}",
        "integrator", "variant", "unit ns", "step ns", "unit/ideal", "step/ideal"
    );
    for (name, integrator) in integrators() {
        for t in ratios(integrator, batches, batch) {
            println!(
                "{name:<14} {:<20} {:>9.0} {:>9.0} {:>10.3}× {:>10.3}×",
                t.variant.name(),
                t.unit_ns,
                t.step_ns,
                t.unit_ratio,
                t.step_ratio
            );
        }
    }
    println!("target: coulomb_collisions step ≤ 1.3× ideal per 1 ms RK4 step");
}

criterion_group!(benches, bench);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
    print_ratios();
}
