//! Contact quantities the plant's kinematics do not give: the rate of the tip's contact frame
//! `Σ_CF` (for `𝒜̇·ν̇`) and Montana's rolling map `A_η⊥` of eq. (27) for two spheres.

use handsim_plant::spatial::contact::ContactCoordinates;
use handsim_plant::spatial::surface::sphere_chart;
use nalgebra::{Matrix2, Matrix3, SMatrix, Vector2, Vector3};

/// Rates of the columns `x, y` of [`sphere_chart`]`(d)` when `d` changes at `ḋ` (`d` need not
/// be a unit vector: the chart depends on its direction only). Columns: `ẋ, ẏ, 0`.
///
/// With `u = atan2(d_z, ρ)`, `v = atan2(−d_y, d_x)`, `ρ = √(d_x² + d_y²)`:
/// `x = (−sin u cos v, sin u sin v, cos u)`, `y = (−sin v, −cos v, 0)`.
pub fn sphere_chart_rate(d: &Vector3<f64>, d_dot: &Vector3<f64>) -> Matrix3<f64> {
    let rho = d.x.hypot(d.y);
    let rho_dot = (d.x * d_dot.x + d.y * d_dot.y) / rho;
    let u_dot = (rho * d_dot.z - d.z * rho_dot) / d.norm_squared();
    let v_dot = (d.y * d_dot.x - d.x * d_dot.y) / (rho * rho);
    let (u, v) = (d.z.atan2(rho), (-d.y).atan2(d.x));
    let (su, cu) = u.sin_cos();
    let (sv, cv) = v.sin_cos();
    let x_dot = Vector3::new(-cu * cv, cu * sv, -su) * u_dot + Vector3::new(su * sv, su * cv, 0.0) * v_dot;
    let y_dot = Vector3::new(-cv, sv, 0.0) * v_dot;
    Matrix3::from_columns(&[x_dot, y_dot, Vector3::zeros()])
}

/// `Σ_CF = R_F·chart(R_Fᵀ·n)` (the plant's tip frame) ⇒ `Σ̇_CF`, from the last link's rotation
/// `R_F` and angular velocity `ω_F` and the normal `n` and its rate `ṅ` (columns `ẋ_f, ẏ_f, 0`).
pub fn tip_frame_rate(
    link_rotation: &Matrix3<f64>,
    link_angular_velocity_rad_per_s: &Vector3<f64>,
    normal_in_world: &Vector3<f64>,
    normal_rate_per_s: &Vector3<f64>,
) -> Matrix3<f64> {
    let w = link_angular_velocity_rad_per_s;
    let d = link_rotation.transpose() * normal_in_world;
    // d/dt(R_Fᵀ·n) = R_Fᵀ·(ṅ − ω_F × n).
    let d_dot = link_rotation.transpose() * (normal_rate_per_s - w.cross(normal_in_world));
    let frame = link_rotation * sphere_chart(&d).frame;
    let mut rate = w.cross_matrix() * frame + link_rotation * sphere_chart_rate(&d, &d_dot);
    rate.column_mut(2).fill(0.0);
    rate
}

/// Montana's `A_η⊥ = H_i`'s rolling columns (eqs. 5, 27) for a sphere tip of radius `r` on a
/// sphere object of radius `R`, charted by [`sphere_chart`]: `η̇_i = A_η⊥·ω_Ci`.
///
/// Rows `α_f` (2), `α_o` (2), `ψ`: `M_gf⁻¹·K_R⁻¹·E`, `M_go⁻¹·R_ψ·K_R⁻¹·E`,
/// `T_gf·K_R⁻¹·E + T_go·R_ψ·K_R⁻¹·E`, with the sphere's metric `M_g = diag(ρ, ρ·cos u)`,
/// torsion `T_g = (0, −tan u/ρ)`, curvature `K_g = I/ρ`, so `K_R = (1/r + 1/R)·I` (`R_ψ² = I`).
pub fn rolling_map(eta: &ContactCoordinates, tip_radius_m: f64, object_radius_m: f64) -> SMatrix<f64, 5, 2> {
    let (r, big_r) = (tip_radius_m, object_radius_m);
    let k_r_inv_e = Matrix2::new(0.0, -1.0, 1.0, 0.0) * (r * big_r / (r + big_r));
    let (s, c) = eta.psi_rad.sin_cos();
    let r_psi = Matrix2::new(c, -s, -s, -c);
    let metric_inv = |rho: f64, u: f64| Matrix2::new(1.0 / rho, 0.0, 0.0, 1.0 / (rho * u.cos()));
    let torsion = |rho: f64, u: f64| Vector2::new(0.0, -u.tan() / rho).transpose();
    let tip = metric_inv(r, eta.tip_rad.x) * k_r_inv_e;
    let object = metric_inv(big_r, eta.object_rad.x) * r_psi * k_r_inv_e;
    let psi = torsion(r, eta.tip_rad.x) * k_r_inv_e + torsion(big_r, eta.object_rad.x) * r_psi * k_r_inv_e;
    let mut map = SMatrix::<f64, 5, 2>::zeros();
    map.fixed_view_mut::<2, 2>(0, 0).copy_from(&tip);
    map.fixed_view_mut::<2, 2>(2, 0).copy_from(&object);
    map.fixed_view_mut::<1, 2>(4, 0).copy_from(&psi);
    map
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chart_rate_is_the_derivative_of_the_chart() {
        let d = Vector3::new(0.3, -0.7, 0.4);
        let d_dot = Vector3::new(-1.1, 0.2, 0.9);
        let h = 1e-6;
        let fd = (sphere_chart(&(d + h * d_dot)).frame - sphere_chart(&(d - h * d_dot)).frame) / (2.0 * h);
        let rate = sphere_chart_rate(&d, &d_dot);
        for col in 0..2 {
            let err = (fd.column(col) - rate.column(col)).norm();
            assert!(err < 1e-8, "column {col}: {err:e}");
        }
    }
}
