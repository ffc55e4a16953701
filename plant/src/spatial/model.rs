//! The validated, immutable 3-D model built from a [`ModelSpec`].

use nalgebra::{Matrix3, Rotation3, SymmetricEigen, Vector3};
use thiserror::Error;

use super::spec::{FingerSpec, JointSpec, ModelSpec, SurfaceSpec};
use super::surface::Sphere;

/// A value the 3-D plant cannot simulate; `key` is its path in the scenario.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ModelError {
    #[error("{key} = {value}: must be a finite number greater than 0")]
    NotPositive { key: String, value: f64 },
    #[error("{key} = {value}: must be a finite number")]
    NotFinite { key: String, value: f64 },
    #[error("{key}: {got} values given, {expected} expected")]
    Length { key: String, expected: usize, got: usize },
    #[error("{key} = {value:?}: a joint axis needs a non-zero norm (norm {norm:e})")]
    ZeroAxis { key: String, value: Vec<f64>, norm: f64 },
    #[error("{key} = {value:?}: the inertia is not positive definite (smallest eigenvalue {min_eigenvalue:e} kg·m²)")]
    NotPositiveDefinite {
        key: String,
        value: Vec<f64>,
        min_eigenvalue: f64,
    },
    #[error("{key}: a finger needs at least one joint")]
    NoJoints { key: String },
    #[error("{key}: finger name {name:?} is used twice")]
    DuplicateFinger { key: String, name: String },
    #[error("{key}: no finger is named {name:?} (fingers: {known})")]
    UnknownFinger { key: String, name: String, known: String },
    #[error("{key}: finger {name:?} already has a contact (one contact per finger)")]
    DuplicateContact { key: String, name: String },
}

/// One revolute joint and the link it drives. The link frame is the joint frame turned by `q`
/// about `axis_in_joint`.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    pub origin_in_parent_m: Vector3<f64>,
    pub origin_rotation: Matrix3<f64>,
    /// Unit axis (the same in the joint and the link frame).
    pub axis_in_joint: Vector3<f64>,
    pub mass_kg: f64,
    pub com_in_link_m: Vector3<f64>,
    pub inertia_about_com_in_link_kgm2: Matrix3<f64>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Finger {
    pub name: String,
    pub joints: Vec<Joint>,
    pub tip_radius_m: f64,
    pub tip_center_in_link_m: Vector3<f64>,
    /// Index of this finger's first joint in `θ`.
    pub first_dof: usize,
}

impl Finger {
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    pub fn dofs(&self) -> std::ops::Range<usize> {
        self.first_dof..self.first_dof + self.joints.len()
    }

    /// A finger spec ⇒ the finger, or the first offending value under `key`.
    pub fn from_spec(spec: &FingerSpec, key: &str, first_dof: usize) -> Result<Self, ModelError> {
        if spec.joints.is_empty() {
            return Err(ModelError::NoJoints {
                key: format!("{key}.joints"),
            });
        }
        let joints = spec
            .joints
            .iter()
            .enumerate()
            .map(|(j, js)| joint_from_spec(js, &format!("{key}.joints[{j}]")))
            .collect::<Result<_, _>>()?;
        Ok(Self {
            name: spec.name.clone(),
            joints,
            tip_radius_m: positive(&format!("{key}.tip_radius_m"), spec.tip_radius_m)?,
            tip_center_in_link_m: vector3(&format!("{key}.tip_center_in_link_m"), &spec.tip_center_in_link_m)?,
            first_dof,
        })
    }
}

fn joint_from_spec(spec: &JointSpec, key: &str) -> Result<Joint, ModelError> {
    let rpy = vector3(&format!("{key}.origin_rpy_rad"), &spec.origin_rpy_rad)?;
    let axis_key = format!("{key}.axis_in_joint");
    let axis = vector3(&axis_key, &spec.axis_in_joint)?;
    // Below this norm the direction is round-off, not a choice.
    if axis.norm() < 1e-9 {
        return Err(ModelError::ZeroAxis {
            key: axis_key,
            value: spec.axis_in_joint.clone(),
            norm: axis.norm(),
        });
    }
    Ok(Joint {
        origin_in_parent_m: vector3(&format!("{key}.origin_in_parent_m"), &spec.origin_in_parent_m)?,
        origin_rotation: *Rotation3::from_euler_angles(rpy.x, rpy.y, rpy.z).matrix(),
        axis_in_joint: axis.normalize(),
        mass_kg: positive(&format!("{key}.mass_kg"), spec.mass_kg)?,
        com_in_link_m: vector3(&format!("{key}.com_in_link_m"), &spec.com_in_link_m)?,
        inertia_about_com_in_link_kgm2: inertia(
            &format!("{key}.inertia_about_com_kgm2"),
            &spec.inertia_about_com_kgm2,
        )?,
    })
}

/// The free object: its inertia and its contact surface.
#[derive(Debug, Clone, PartialEq)]
pub struct Object {
    pub mass_kg: f64,
    pub inertia_about_com_in_object_kgm2: Matrix3<f64>,
    /// The one surface kind so far; another kind implements `ObjectSurface` and joins an enum here.
    pub surface: Sphere,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Contact {
    pub finger: usize,
    pub friction_coefficient: f64,
    pub torsional_friction_m: f64,
}

/// The validated model. Generalised velocities `ν̇ = [θ̇_1, …, θ̇_F, v_O, ω_O]` (object linear
/// and angular velocity in the world); positions `[θ, p_O, quaternion (w, x, y, z)]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    gravity_in_world_m_per_s2: Vector3<f64>,
    fingers: Vec<Finger>,
    object: Object,
    contacts: Vec<Contact>,
    /// Number of joints of all fingers (`m`); the object's velocities start here.
    joint_count: usize,
    spec: ModelSpec,
}

impl Model {
    /// Validates a spec ⇒ the model, or the first offending value.
    pub fn new(spec: &ModelSpec) -> Result<Self, ModelError> {
        let gravity = vector3("model.gravity_in_world_m_per_s2", &spec.gravity_in_world_m_per_s2)?;
        let mut fingers: Vec<Finger> = Vec::with_capacity(spec.fingers.len());
        let mut first_dof = 0;
        for (i, f) in spec.fingers.iter().enumerate() {
            let key = format!("model.fingers[{i}]");
            if fingers.iter().any(|g| g.name == f.name) {
                return Err(ModelError::DuplicateFinger {
                    key: format!("{key}.name"),
                    name: f.name.clone(),
                });
            }
            let finger = Finger::from_spec(f, &key, first_dof)?;
            first_dof += finger.dof();
            fingers.push(finger);
        }
        let o = &spec.object;
        let object = Object {
            mass_kg: positive("model.object.mass_kg", o.mass_kg)?,
            inertia_about_com_in_object_kgm2: inertia(
                "model.object.inertia_about_com_kgm2",
                &o.inertia_about_com_kgm2,
            )?,
            surface: match o.surface {
                SurfaceSpec::Sphere { radius_m } => Sphere {
                    radius_m: positive("model.object.surface.radius_m", radius_m)?,
                },
            },
        };
        let mut contacts: Vec<Contact> = Vec::with_capacity(spec.contacts.len());
        for (c, cs) in spec.contacts.iter().enumerate() {
            let key = format!("model.contacts[{c}]");
            let finger = fingers
                .iter()
                .position(|f| f.name == cs.finger)
                .ok_or_else(|| ModelError::UnknownFinger {
                    key: format!("{key}.finger"),
                    name: cs.finger.clone(),
                    known: fingers.iter().map(|f| f.name.as_str()).collect::<Vec<_>>().join(", "),
                })?;
            if contacts.iter().any(|k| k.finger == finger) {
                return Err(ModelError::DuplicateContact {
                    key: format!("{key}.finger"),
                    name: cs.finger.clone(),
                });
            }
            contacts.push(Contact {
                finger,
                friction_coefficient: positive(&format!("{key}.friction_coefficient"), cs.friction_coefficient)?,
                torsional_friction_m: positive(&format!("{key}.torsional_friction_m"), cs.torsional_friction_m)?,
            });
        }
        Ok(Self {
            gravity_in_world_m_per_s2: gravity,
            fingers,
            object,
            contacts,
            joint_count: first_dof,
            spec: spec.clone(),
        })
    }

    /// Gravity in the world frame, m/s².
    pub fn gravity_in_world_m_per_s2(&self) -> &Vector3<f64> {
        &self.gravity_in_world_m_per_s2
    }

    /// The fingers, in model order.
    pub fn fingers(&self) -> &[Finger] {
        &self.fingers
    }

    /// The free object.
    pub fn object(&self) -> &Object {
        &self.object
    }

    /// The contacts, in model order.
    pub fn contacts(&self) -> &[Contact] {
        &self.contacts
    }

    /// Number of joints of all fingers (`m`); the object's velocities start here.
    pub fn joint_count(&self) -> usize {
        self.joint_count
    }

    /// The spec this model was built from.
    pub fn spec(&self) -> &ModelSpec {
        &self.spec
    }

    /// Length of `ν̇` (joints + 6).
    pub fn velocity_dof(&self) -> usize {
        self.joint_count + 6
    }

    /// Length of the position part of the state (joints + 3 + 4).
    pub fn position_len(&self) -> usize {
        self.joint_count + 7
    }

    /// Number of constraint rows (4 per contact).
    pub fn row_count(&self) -> usize {
        4 * self.contacts.len()
    }
}

fn positive(key: &str, value: f64) -> Result<f64, ModelError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(ModelError::NotPositive {
            key: key.to_string(),
            value,
        })
    }
}

fn finite_list(key: &str, values: &[f64], expected: usize) -> Result<(), ModelError> {
    if values.len() != expected {
        return Err(ModelError::Length {
            key: key.to_string(),
            expected,
            got: values.len(),
        });
    }
    match values.iter().position(|v| !v.is_finite()) {
        Some(i) => Err(ModelError::NotFinite {
            key: format!("{key}[{i}]"),
            value: values[i],
        }),
        None => Ok(()),
    }
}

fn vector3(key: &str, values: &[f64]) -> Result<Vector3<f64>, ModelError> {
    finite_list(key, values, 3)?;
    Ok(Vector3::new(values[0], values[1], values[2]))
}

/// `[ixx, iyy, izz, ixy, ixz, iyz]` ⇒ the symmetric matrix, if positive definite.
fn inertia(key: &str, values: &[f64]) -> Result<Matrix3<f64>, ModelError> {
    finite_list(key, values, 6)?;
    let [xx, yy, zz, xy, xz, yz] = [0, 1, 2, 3, 4, 5].map(|i| values[i]);
    let m = Matrix3::new(xx, xy, xz, xy, yy, yz, xz, yz, zz);
    let min_eigenvalue = SymmetricEigen::new(m).eigenvalues.min();
    if min_eigenvalue > 0.0 {
        Ok(m)
    } else {
        Err(ModelError::NotPositiveDefinite {
            key: key.to_string(),
            value: values.to_vec(),
            min_eigenvalue,
        })
    }
}
