//! Contact geometry of the object's surface, behind [`ObjectSurface`] so that other regular
//! surfaces can follow the sphere, and the spherical chart used for Montana's coordinates.

use nalgebra::{Matrix3, Vector2, Vector3};

/// The surface point nearest to a point outside (or slightly inside) a convex surface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Closest {
    /// Signed distance of the point from the surface (negative inside).
    pub distance_m: f64,
    /// Outward unit normal at the nearest surface point (= the distance's gradient).
    pub normal: Vector3<f64>,
    /// `∂normal/∂point` (3 × 3, the distance's Hessian), for the normal's rate.
    pub normal_gradient_per_m: Matrix3<f64>,
}

/// Local chart coordinates `α = (u, v)` of a surface point and the chart's orthonormal frame
/// `[x, y, z]` (columns: `x ∥ ∂c/∂u`, `y ∥ ∂c/∂v`, `z` the outward normal), Montana's `Σ_C`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Chart {
    pub coordinates_rad: Vector2<f64>,
    pub frame: Matrix3<f64>,
}

/// A smooth convex object surface in the object frame.
pub trait ObjectSurface {
    /// A point in the object frame ⇒ its distance from the surface, normal and normal gradient.
    fn closest(&self, point_in_object_m: &Vector3<f64>) -> Closest;
    /// A surface point in the object frame ⇒ its chart coordinates and frame.
    fn chart(&self, point_in_object_m: &Vector3<f64>) -> Chart;
}

/// A sphere centred on the object frame's origin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sphere {
    pub radius_m: f64,
}

impl ObjectSurface for Sphere {
    fn closest(&self, point_in_object_m: &Vector3<f64>) -> Closest {
        let d = point_in_object_m.norm();
        let normal = point_in_object_m / d;
        Closest {
            distance_m: d - self.radius_m,
            normal,
            normal_gradient_per_m: (Matrix3::identity() - normal * normal.transpose()) / d,
        }
    }

    fn chart(&self, point_in_object_m: &Vector3<f64>) -> Chart {
        sphere_chart(&point_in_object_m.normalize())
    }
}

/// Chart of a sphere at the outward unit direction `d`: `c(u, v) = ρ·(cos u cos v, −cos u sin v,
/// sin u)` (latitude `u`, longitude `v`; the sign of the y term makes `x × y` outward). Singular
/// at the poles `d = ±z`, where `v` is undefined (the chart is local, as in Montana).
pub fn sphere_chart(d: &Vector3<f64>) -> Chart {
    let rho = d.x.hypot(d.y);
    let u = d.z.atan2(rho);
    let v = (-d.y).atan2(d.x);
    let (su, cu) = u.sin_cos();
    let (sv, cv) = v.sin_cos();
    let x = Vector3::new(-su * cv, su * sv, cu);
    let y = Vector3::new(-sv, -cv, 0.0);
    Chart {
        coordinates_rad: Vector2::new(u, v),
        frame: Matrix3::from_columns(&[x, y, x.cross(&y)]),
    }
}
