//! The contact rows of paper 002 eq. (14) and their velocity bias against finite differences
//! of independently computed geometry along random motions (`θ(s) = θ + s·θ̇`, `p_O(s) = p_O +
//! s·v_O`, `R_O(s) = exp(s·ω_O^)·R_O`, so `ν̈ = 0` along the path), and Montana's coordinates
//! η against eqs. (1)–(2).

mod spatial_support;

use handsim_plant::spatial::dynamics::{self, Workspace};
use handsim_plant::spatial::spec::IntegratorSpec;
use handsim_plant::spatial::{Model, Plant};
use nalgebra::{DVector, Matrix3, Point3, UnitQuaternion, Vector3};
use spatial_support::*;

const H: f64 = 1e-6;

struct Setup {
    spec: handsim_plant::spatial::ModelSpec,
    model: Model,
    /// Positions on the constraint manifold.
    position: Vec<f64>,
}

fn setup() -> Setup {
    let (spec, initial) = two_finger_grasp(9.81);
    let model = Model::new(&spec).unwrap();
    let plant = Plant::new(model.clone(), IntegratorSpec::Rk4 { substeps: 1 }, &initial).unwrap();
    let position = plant.data().state.as_slice()[..model.position_len()].to_vec();
    Setup { spec, model, position }
}

/// The position `s` along the straight motion with velocity `velocity`.
fn along(model: &Model, position: &[f64], velocity: &[f64], s: f64) -> Vec<f64> {
    let m = model.joint_count();
    let mut out = position.to_vec();
    for i in 0..m + 3 {
        out[i] += s * velocity[i];
    }
    let q = UnitQuaternion::from_scaled_axis(Vector3::from_column_slice(&velocity[m + 3..m + 6]) * s)
        * dynamics::object_rotation(model, position);
    out[m + 3..m + 7].copy_from_slice(&[q.w, q.i, q.j, q.k]);
    out
}

fn kinematics(model: &Model, position: &[f64], velocity: &[f64]) -> Workspace {
    let mut ws = Workspace::new(model);
    dynamics::update_kinematics(model, position, velocity, &mut ws);
    dynamics::update_mass_and_rows(model, &mut ws);
    ws
}

fn object_pose(model: &Model, position: &[f64]) -> (Vector3<f64>, Matrix3<f64>) {
    let m = model.joint_count();
    let r = dynamics::object_rotation(model, position)
        .to_rotation_matrix()
        .into_inner();
    (Vector3::from_column_slice(&position[m..m + 3]), r)
}

fn finger_q<'a>(model: &Model, position: &'a [f64], finger: usize) -> &'a [f64] {
    &position[model.fingers()[finger].dofs()]
}

/// Random states near the grasp: on it, and moved off it (the rows hold everywhere).
fn states(setup: &Setup, rng: &mut Lcg) -> Vec<(Vec<f64>, Vec<f64>)> {
    let nv = setup.model.velocity_dof();
    (0..6)
        .map(|i| {
            let velocity: Vec<f64> = rng.vec(nv).iter().map(|v| 0.7 * v).collect();
            let position = if i % 2 == 0 {
                setup.position.clone()
            } else {
                let kick: Vec<f64> = rng.vec(nv).iter().map(|v| 0.02 * v).collect();
                along(&setup.model, &setup.position, &kick, 1.0)
            };
            (position, velocity)
        })
        .collect()
}

#[test]
fn rows_are_the_relative_velocity_of_the_material_points_and_spin() {
    let s = setup();
    let model = &s.model;
    let mut rng = Lcg(11);
    let mut worst: [f64; 3] = [0.0; 3];
    for (position, velocity) in states(&s, &mut rng) {
        let ws = kinematics(model, &position, &velocity);
        let rates = &ws.jacobian * DVector::from_column_slice(&velocity);
        let (before, after) = (
            along(model, &position, &velocity, -H),
            along(model, &position, &velocity, H),
        );
        for (c, contact) in model.contacts().iter().enumerate() {
            let f = contact.finger;
            let kin = &ws.contacts[c];
            let x_c = Point3::from(kin.contact_point_in_world_m);
            // Material points at x_c, fixed in the last link and in the object.
            let last = |p: &[f64]| *link_poses(&s.spec.fingers[f], finger_q(model, p, f)).last().unwrap();
            let in_tip = last(&position).inverse() * x_c;
            let (p_o, r_o) = object_pose(model, &position);
            let in_object = r_o.transpose() * (x_c.coords - p_o);
            let object_point = |p: &[f64]| {
                let (p_o, r_o) = object_pose(model, p);
                p_o + r_o * in_object
            };
            let v_tip = (last(&after) * in_tip - last(&before) * in_tip) / (2.0 * H);
            let v_object = (object_point(&after) - object_point(&before)) / (2.0 * H);
            let slip = v_tip - v_object;
            let w_tip = angular_velocity(
                &last(&before).rotation.to_rotation_matrix(),
                &last(&after).rotation.to_rotation_matrix(),
                H,
            );
            let w_object = Vector3::from_column_slice(&velocity[model.joint_count() + 3..]);
            let spin = kin.normal_in_world.dot(&(w_tip - w_object));
            let rows = rates.fixed_rows::<3>(4 * c).into_owned();
            worst[0] = worst[0]
                .max((rows - slip).amax())
                .max((kin.slip_velocity_in_world_m_per_s - slip).amax());
            worst[1] = worst[1]
                .max((rates[4 * c + 3] - spin).abs())
                .max((kin.spin_rate_rad_per_s - spin).abs());

            // The normal row is the rate of δ = r + R − |p_O − t|.
            let delta = |p: &[f64]| {
                let t = tip_pose(&s.spec.fingers[f], finger_q(model, p, f)).translation.vector;
                TIP_RADIUS_M + OBJECT_RADIUS_M - (object_pose(model, p).0 - t).norm()
            };
            assert!((delta(&position) - kin.penetration_m).abs() < 1e-15);
            let delta_rate = (delta(&after) - delta(&before)) / (2.0 * H);
            worst[2] = worst[2].max((kin.normal_in_world.dot(&rows) - delta_rate).abs());
        }
    }
    println!(
        "rows vs FD: slip {:.2e} m/s, spin {:.2e} rad/s, normal {:.2e} m/s",
        worst[0], worst[1], worst[2]
    );
    assert!(worst.iter().all(|w| *w < 1e-9), "{worst:?}");
}

#[test]
fn velocity_bias_is_the_rate_of_the_rows_along_the_motion() {
    let s = setup();
    let model = &s.model;
    let mut rng = Lcg(12);
    let mut worst: f64 = 0.0;
    for (position, velocity) in states(&s, &mut rng) {
        let v = DVector::from_column_slice(&velocity);
        let ws = kinematics(model, &position, &velocity);
        let row_rates = |p: &[f64]| &kinematics(model, p, &velocity).jacobian * &v;
        let fd = (row_rates(&along(model, &position, &velocity, H))
            - row_rates(&along(model, &position, &velocity, -H)))
            / (2.0 * H);
        let err = (&ws.bias - &fd).amax() / fd.amax();
        worst = worst.max(err);
    }
    println!("bias vs FD of G·ν̇: {worst:.2e} relative");
    assert!(worst < 1e-8, "{worst:e}");
}

/// Paper 002 eq. (15): `A_F·θ̇_i − A_O·ẋ_O = B_Cᵀ·V_C`, the relative velocity of the material
/// points in `Σ_CF` and the relative spin.
#[test]
fn paper_rows_give_the_relative_motion_in_the_contact_frame() {
    let s = setup();
    let model = &s.model;
    let mut rng = Lcg(13);
    for (position, velocity) in states(&s, &mut rng) {
        let ws = kinematics(model, &position, &velocity);
        let m = model.joint_count();
        for (c, contact) in model.contacts().iter().enumerate() {
            let kin = &ws.contacts[c];
            let (a_f, a_o) = kin.paper_rows();
            let dofs = model.fingers()[contact.finger].dofs();
            let theta_dot = DVector::from_column_slice(&velocity[dofs]);
            let x_o_dot = nalgebra::Vector6::from_column_slice(&velocity[m..m + 6]);
            let lhs = &a_f * theta_dot - DVector::from_column_slice((a_o * x_o_dot).as_slice());
            let slip = kin.tip_frame_in_world.transpose() * kin.slip_velocity_in_world_m_per_s;
            let expected = [slip.x, slip.y, slip.z, kin.spin_rate_rad_per_s];
            for i in 0..4 {
                assert!(
                    (lhs[i] - expected[i]).abs() < 1e-14,
                    "row {i}: {} vs {}",
                    lhs[i],
                    expected[i]
                );
            }
        }
    }
}

/// The chart of a sphere of radius `rho`, written out: `c(u, v)` and the frame `[c_u, c_v, n]`
/// normalised.
fn chart(rho: f64, u: f64, v: f64) -> (Vector3<f64>, Matrix3<f64>) {
    let (su, cu, sv, cv) = (u.sin(), u.cos(), v.sin(), v.cos());
    let point = rho * Vector3::new(cu * cv, -cu * sv, su);
    let x = Vector3::new(-su * cv, su * sv, cu);
    let y = Vector3::new(-sv, -cv, 0.0);
    (point, Matrix3::from_columns(&[x, y, x.cross(&y)]))
}

/// Eqs. (1)–(2) with η: the two charts give the same world point, and
/// `R_BF·R_FCF = R_BO·R_OCO·R_COCF(ψ)` with `R_COCF = [[c, −s, 0], [−s, −c, 0], [0, 0, −1]]`.
#[test]
fn contact_coordinates_satisfy_the_contact_equations() {
    let s = setup();
    let model = &s.model;
    let velocity = vec![0.0; model.velocity_dof()];
    let ws = kinematics(model, &s.position, &velocity);
    let (p_o, r_o) = object_pose(model, &s.position);
    for (c, contact) in model.contacts().iter().enumerate() {
        let f = contact.finger;
        let eta = ws.contacts[c].eta;
        let last = *link_poses(&s.spec.fingers[f], finger_q(model, &s.position, f))
            .last()
            .unwrap();
        let centre = Vector3::from_column_slice(&s.spec.fingers[f].tip_center_in_link_m);
        let (on_tip, tip_frame) = chart(TIP_RADIUS_M, eta.tip_rad.x, eta.tip_rad.y);
        let (on_object, object_frame) = chart(OBJECT_RADIUS_M, eta.object_rad.x, eta.object_rad.y);
        let from_finger = last * Point3::from(centre + on_tip);
        let from_object = p_o + r_o * on_object;
        assert!(
            (from_finger.coords - from_object).norm() < 1e-15,
            "eq. (1), contact {c}"
        );
        let (sp, cp) = eta.psi_rad.sin_cos();
        let r_co_cf = Matrix3::new(cp, -sp, 0.0, -sp, -cp, 0.0, 0.0, 0.0, -1.0);
        let lhs = last.rotation.to_rotation_matrix().into_inner() * tip_frame;
        let rhs = r_o * object_frame * r_co_cf;
        assert!((lhs - rhs).amax() < 1e-14, "eq. (2), contact {c}: {lhs} vs {rhs}");
    }
}
