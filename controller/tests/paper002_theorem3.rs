//! Paper 002 Theorem 3 against the 3-D plant: with the compensator (49) the closed loop has
//! `ω̇_C = u_ω`, `v̇_N = u_v`, `f_N = u_f` (53). `ω̇_C` is the derivative of eq. (33) evaluated
//! on the plant's kinematics along the plant's own `ẏ` (central difference of `ω_C(y ± ε·ẏ)`,
//! exact to `O(ε²)`); `v̇_N = T_𝒜ᵀ·ν̈` with the plant's `ν̈`; `f_N` projects the plant's contact
//! forces (its multipliers) on eq. (36)'s `k_1`, `k_2`, built here from the contact geometry.
//! All at the state where the command was computed, along closed-loop runs.

mod paper002_support;

use handsim_controller::paper002::contact::rolling_map;
use handsim_controller::paper002::setups::{self, Setup};
use handsim_controller::paper002::Decomposition;
use nalgebra::{DMatrix, DVector};
use paper002_support::*;

const EPSILON_S: f64 = 1e-6;

/// Largest `|measured − commanded|` over a run, relative to `max(1, |commanded|)`.
#[derive(Debug, Default)]
struct Worst {
    omega_dot: f64,
    v_n_dot: f64,
    f_n: f64,
    largest_u_omega: f64,
    largest_u_v: f64,
}

impl std::fmt::Display for Worst {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "ω̇_C − u_ω {:.1e}, v̇_N − u_v {:.1e}, f_N − u_f {:.1e} (relative); largest |u_ω| {:.2} rad/s², |u_v| {:.3}",
            self.omega_dot, self.v_n_dot, self.f_n, self.largest_u_omega, self.largest_u_v
        )
    }
}

/// `|measured − commanded|` over `max(|commanded|, floor)`.
fn relative(measured: f64, commanded: f64, floor: f64) -> f64 {
    (measured - commanded).abs() / commanded.abs().max(floor)
}

/// Floors of [`relative`]: rad/s², units of `v̇_N`, N, N·m².
const FLOORS: [f64; 4] = [1.0, 1.0, 1.0, 1e-4];

/// A moment pair about the normals (eq. 37 units; ≈ 3 mN·m at these contacts), so that `k_2`
/// of (36) is exercised too.
const F_N2_D_NM2: f64 = 2e-4;

fn theorem_3_along(mut setup: Setup, steps: usize) -> Worst {
    setup.gains.f_n2_d_nm2 = F_N2_D_NM2;
    let mut lp = Loop::new(&setup);
    let model = lp.plant.model().clone();
    let (np, nv) = (model.position_len(), model.velocity_dof());
    let mut worst = Worst::default();
    for _ in 0..steps {
        let command = lp.command();
        let y = lp.plant.data().state.clone();
        let (dy, ws) = plant_response(&model, &y, &command.torques_nm);
        let plus = rolling_velocity(&model, &kinematics(&model, &(&y + &dy * EPSILON_S)));
        let minus = rolling_velocity(&model, &kinematics(&model, &(&y - &dy * EPSILON_S)));
        let omega_dot = (plus - minus) / (2.0 * EPSILON_S);
        for i in 0..4 {
            let u = command.u_omega_rad_per_s2[i];
            worst.omega_dot = worst.omega_dot.max(relative(omega_dot[i], u, FLOORS[0]));
            worst.largest_u_omega = worst.largest_u_omega.max(u.abs());
        }
        let t_a = lp.controller.velocity_complement().unwrap();
        let v_n_dot = t_a.transpose() * dy.rows(np, nv);
        for (measured, u) in v_n_dot.iter().zip(command.u_v.iter()) {
            worst.v_n_dot = worst.v_n_dot.max(relative(*measured, *u, FLOORS[1]));
            worst.largest_u_v = worst.largest_u_v.max(u.abs());
        }
        for (i, (measured, u)) in internal_forces(&ws).iter().zip(command.u_f.iter()).enumerate() {
            worst.f_n = worst.f_n.max(relative(*measured, *u, FLOORS[2 + i]));
        }
        lp.apply(&command);
    }
    worst
}

#[test]
fn theorem_3_holds_along_a_run_with_two_3_dof_fingers() {
    let worst = theorem_3_along(setups::two_three_dof_fingers().unwrap(), 400);
    println!("m = 6, 0.4 s: {worst}");
    // The inputs must be far from zero for the comparison to mean something.
    assert!(worst.largest_u_omega > 1.0, "{worst:?}");
    assert!(worst.omega_dot < 1e-6 && worst.f_n < 1e-6, "{worst:?}");
}

#[test]
fn theorem_3_holds_along_a_run_with_4_and_3_dof_fingers() {
    let worst = theorem_3_along(setups::four_and_three_dof_fingers().unwrap(), 400);
    println!("m = 7, 0.4 s: {worst}");
    assert!(worst.largest_u_omega > 1.0 && worst.largest_u_v > 0.1, "{worst:?}");
    assert!(
        worst.omega_dot < 1e-6 && worst.v_n_dot < 1e-6 && worst.f_n < 1e-6,
        "{worst:?}"
    );
}

#[test]
fn theorem_3_holds_along_a_run_with_two_4_dof_fingers() {
    let worst = theorem_3_along(setups::two_four_dof_fingers().unwrap(), 400);
    println!("m = 8, 0.4 s: {worst}");
    assert!(worst.largest_u_omega > 1.0 && worst.largest_u_v > 0.1, "{worst:?}");
    assert!(
        worst.omega_dot < 1e-6 && worst.v_n_dot < 1e-6 && worst.f_n < 1e-6,
        "{worst:?}"
    );
}

/// Lemma 1 (40)–(41) with the plant's `A_O`, Lemma 2 (46)–(47), and eq. (42) for the plant's
/// velocity, at a moving state of the m = 7 run.
#[test]
fn lemmas_1_and_2_and_eq_42_hold_at_a_moving_state() {
    let mut lp = Loop::new(&setups::four_and_three_dof_fingers().unwrap());
    for _ in 0..100 {
        let command = lp.command();
        lp.apply(&command);
    }
    let command = lp.command();
    let model = lp.plant.model().clone();
    let ws = lp.controller.workspace().clone();
    let y = lp.plant.data().state.clone();
    let (np, nv) = (model.position_len(), model.velocity_dof());
    let velocity = DVector::from_column_slice(&y.as_slice()[np..np + nv]);
    let t_a = lp.controller.velocity_complement().unwrap().clone();
    let d = Decomposition::new(&model, &ws, &velocity, &t_a).unwrap();

    let mut a_o = DMatrix::zeros(8, 6);
    for c in 0..2 {
        a_o.view_mut((4 * c, 0), (4, 6))
            .copy_from(&ws.contacts[c].paper_rows().1);
    }
    let lemma_1_i = (a_o.transpose() * &d.k_ao).amax();
    let lemma_1_ii = d.k_ao.column(0).dot(&d.k_ao.column(1)).abs();
    let lemma_2_i = (&d.rolling * &d.a_minus - DMatrix::identity(12, 12)).amax() + (&d.rolling * &d.k_a).amax();
    let w: DVector<f64> = DVector::from_iterator(nv - 8, d.omega_c_rad_per_s.iter().chain(d.v_n.iter()).copied());
    let eq_42 = (&d.s * &w - &velocity).amax() / velocity.amax();
    let measured = rolling_velocity(&model, &ws);
    let omega_c = (DVector::from_column_slice(measured.as_slice()) - &d.omega_c_rad_per_s).amax();
    println!(
        "Lemma 1: |A_Oᵀ·K| {lemma_1_i:.1e}, |k_1ᵀk_2| {lemma_1_ii:.1e}; Lemma 2: {lemma_2_i:.1e}; \
         eq. (42): {eq_42:.1e} relative; ω_C vs eq. (33): {omega_c:.1e} rad/s (|ν̇| = {:.2e})",
        velocity.amax()
    );
    assert!(velocity.amax() > 0.01 && command.v_n.amax() > 1e-3);
    assert!(lemma_1_i < 1e-12 && lemma_1_ii < 1e-12 && lemma_2_i < 1e-10);
    assert!(eq_42 < 1e-9 && omega_c < 1e-12);
}

/// Eq. (27) with the controller's reading of `H_i` (spheres, the plant's charts) against the
/// plant's `η̇` (central difference of `η(y ± ε·ẏ)`) and `ω_C` of eq. (33).
#[test]
fn rolling_map_of_eq_27_gives_the_plants_contact_coordinate_rates() {
    let mut lp = Loop::new(&setups::two_three_dof_fingers().unwrap());
    for _ in 0..50 {
        let command = lp.command();
        lp.apply(&command);
    }
    let command = lp.command();
    let model = lp.plant.model().clone();
    let y = lp.plant.data().state.clone();
    let (dy, _) = plant_response(&model, &y, &command.torques_nm);
    let at = kinematics(&model, &y);
    let (plus, minus) = (
        kinematics(&model, &(&y + &dy * EPSILON_S)),
        kinematics(&model, &(&y - &dy * EPSILON_S)),
    );
    let omega_c = rolling_velocity(&model, &at);
    for c in 0..2 {
        let eta = |ws: &handsim_plant::spatial::dynamics::Workspace| {
            let e = ws.contacts[c].eta;
            DVector::from_column_slice(&[e.tip_rad.x, e.tip_rad.y, e.object_rad.x, e.object_rad.y, e.psi_rad])
        };
        let rate = (eta(&plus) - eta(&minus)) / (2.0 * EPSILON_S);
        let map = rolling_map(
            &at.contacts[c].eta,
            model.fingers()[model.contacts()[c].finger].tip_radius_m,
            model.object().surface.radius_m,
        );
        let predicted = map * omega_c.fixed_rows::<2>(2 * c);
        let error = (DVector::from_column_slice(predicted.as_slice()) - &rate).amax();
        println!(
            "contact {c}: η̇ {:.3e} (largest), eq. (27) error {error:.1e}",
            rate.amax()
        );
        assert!(rate.amax() > 0.1 && error < 1e-7 * rate.amax(), "{rate} {predicted}");
    }
}

/// Theorem 3 on the plant's own integration: at every 20th control instant the held torque
/// is applied over two substeps of `h` before the rest of the period, and `ω̇_C`, `v̇_N` are the
/// one-sided second-order differences `(−3·x_0 + 4·x_1 − x_2)/(2h)` of eq. (33) and
/// `T_𝒜ᵀ·ν̇` on the plant's states (error `O(h²)`).
#[test]
fn theorem_3_holds_on_finite_differences_of_the_plants_states() {
    let mut setup = setups::four_and_three_dof_fingers().unwrap();
    setup.integrator = handsim_plant::spatial::spec::IntegratorSpec::Rk4 { substeps: 1 };
    let mut lp = Loop::new(&setup);
    let model = lp.plant.model().clone();
    let (np, nv) = (model.position_len(), model.velocity_dof());
    // Halving h divides both errors by 4 (10 → 5 → 2.5 µs): what remains is the truncation.
    let h_ns = 5_000;
    let h = h_ns as f64 * 1e-9;
    let mut worst: [f64; 2] = [0.0; 2];
    let mut largest_u: f64 = 0.0;
    for k in 0..400 {
        let command = lp.command();
        if k % 20 != 0 {
            lp.apply(&command);
            continue;
        }
        let t_a = lp.controller.velocity_complement().unwrap().clone();
        let measure = |plant: &handsim_plant::spatial::Plant| {
            let y = &plant.data().state;
            let v_n = t_a.transpose() * y.rows(np, nv);
            let omega = rolling_velocity(&model, &kinematics(&model, y));
            DVector::from_iterator(4 + v_n.len(), omega.iter().chain(v_n.iter()).copied())
        };
        let x0 = measure(&lp.plant);
        lp.plant.step(h_ns, &command.torques_nm).unwrap();
        let x1 = measure(&lp.plant);
        lp.plant.step(h_ns, &command.torques_nm).unwrap();
        let x2 = measure(&lp.plant);
        lp.plant.step(setup.period_ns - 2 * h_ns, &command.torques_nm).unwrap();
        let rate = (x1 * 4.0 - x0 * 3.0 - x2) / (2.0 * h);
        let u: Vec<f64> = command
            .u_omega_rad_per_s2
            .iter()
            .chain(command.u_v.iter())
            .copied()
            .collect();
        for (i, (r, u)) in rate.iter().zip(&u).enumerate() {
            let which = usize::from(i >= 4);
            worst[which] = worst[which].max(relative(*r, *u, FLOORS[which]));
            largest_u = largest_u.max(u.abs());
        }
    }
    println!(
        "finite differences (h = {h_ns} ns): ω̇_C − u_ω {:.1e}, v̇_N − u_v {:.1e} relative; largest |u| {largest_u:.2}",
        worst[0], worst[1]
    );
    assert!(largest_u > 1.0 && worst[0] < 1e-6 && worst[1] < 1e-6, "{worst:?}");
}
