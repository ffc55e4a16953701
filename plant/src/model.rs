//! The validated, immutable model built from a [`ModelSpec`].
//!
//! Generalised coordinates `ν = [q_1, …, q_F, object]`: every finger's joint angles in model
//! order, then the object's coordinates (`x, y, θ` for a disc or slab, `θ` for a pivoted body,
//! none without object).

use nalgebra::Vector2;
use thiserror::Error;

use crate::spec::{
    CollisionSpec, ContactModelSpec, ContactSpec, FingerSpec, FrictionSpec, ModelSpec, ObjectSpec, RollingForm,
};

/// A scenario value the plant cannot simulate. `key` is the path of the offending value in the
/// scenario (e.g. `model.fingers[1].links[0].mass_kg`).
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ModelError {
    #[error("{key} = {value}: must be a finite number greater than 0")]
    NotPositive { key: String, value: f64 },
    #[error("{key} = {value}: must be a finite number, 0 or more")]
    Negative { key: String, value: f64 },
    #[error("{key} = {value}: must be a finite number")]
    NotFinite { key: String, value: f64 },
    #[error("{key}: the centre of mass ({com_m} m) must lie on the link (0 to {length_m} m)")]
    ComOffLink { key: String, com_m: f64, length_m: f64 },
    #[error("model.fingers: a model needs at least one finger")]
    NoFingers,
    #[error("{key}: a finger needs at least one link")]
    NoLinks { key: String },
    #[error("{key}: finger name {name:?} is used twice")]
    DuplicateFinger { key: String, name: String },
    #[error("{key}: no finger is named {name:?} (fingers: {known})")]
    UnknownFinger { key: String, name: String, known: String },
    #[error("{key}: finger {name:?} already has a contact (one contact per finger)")]
    DuplicateContact { key: String, name: String },
    #[error("{key}: contacts need an object (model.object.kind is \"none\")")]
    ContactWithoutObject { key: String },
    #[error("{key}: unknown surface {surface:?} for this object (surfaces: {known})")]
    UnknownSurface {
        key: String,
        surface: String,
        known: String,
    },
    #[error("{key}: a soft contact needs stiffness_n_per_m2")]
    MissingStiffness { key: String },
    #[error("{key}: stiffness_n_per_m2 applies only to soft contacts")]
    StiffnessOnRigid { key: String },
    #[error("{key} = {kinetic}: the kinetic coefficient must not exceed the static one (friction_coefficient = {static_coefficient})")]
    KineticAboveStatic {
        key: String,
        kinetic: f64,
        static_coefficient: f64,
    },
    #[error(
        "{key}: a kinetic coefficient applies only to friction = \"coulomb\" (this contact's friction is \"ideal\")"
    )]
    KineticWithIdeal { key: String },
    #[error("{key} = {radius_m}: a link's capsule radius must be less than the finger's tip radius ({tip_radius_m} m), so that the tip touches first")]
    LinkRadiusAboveTip {
        key: String,
        radius_m: f64,
        tip_radius_m: f64,
    },
}

/// One link of a finger (joint `j` drives link `j`).
#[derive(Debug, Clone, PartialEq)]
pub struct Link {
    pub length_m: f64,
    pub com_m: f64,
    pub mass_kg: f64,
    pub inertia_kgm2: f64,
    pub viscous_nms_per_rad: f64,
    pub coulomb_nm: f64,
    pub coulomb_gain_s_per_rad: f64,
    /// Capsule radius for link collisions (0: a segment).
    pub radius_m: f64,
}

/// A finger: link `j` points along `β_j = base_link_angle_rad + sign·(q_1 + … + q_j)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Finger {
    pub name: String,
    pub base_in_world: Vector2<f64>,
    /// `β_b`: `base_angle_rad`, or `π − base_angle_rad` when mirrored.
    pub base_link_angle_rad: f64,
    /// `s`: +1, or −1 when mirrored.
    pub sign: f64,
    pub tip_radius_m: f64,
    pub links: Vec<Link>,
    /// Index of this finger's first joint in `ν`.
    pub first_dof: usize,
}

impl Finger {
    pub fn dof(&self) -> usize {
        self.links.len()
    }

    /// Joint range of this finger inside `ν`.
    pub fn dofs(&self) -> std::ops::Range<usize> {
        self.first_dof..self.first_dof + self.links.len()
    }

    fn from_spec(
        spec: &FingerSpec,
        key: &str,
        first_dof: usize,
        collisions: &CollisionSpec,
    ) -> Result<Self, ModelError> {
        finite(&format!("{key}.base_m[0]"), spec.base_m[0])?;
        finite(&format!("{key}.base_m[1]"), spec.base_m[1])?;
        finite(&format!("{key}.base_angle_rad"), spec.base_angle_rad)?;
        positive(&format!("{key}.tip_radius_m"), spec.tip_radius_m)?;
        if spec.links.is_empty() {
            return Err(ModelError::NoLinks {
                key: format!("{key}.links"),
            });
        }
        let mut links = Vec::with_capacity(spec.links.len());
        for (j, l) in spec.links.iter().enumerate() {
            let k = format!("{key}.links[{j}]");
            positive(&format!("{k}.length_m"), l.length_m)?;
            positive(&format!("{k}.mass_kg"), l.mass_kg)?;
            positive(&format!("{k}.inertia_kgm2"), l.inertia_kgm2)?;
            non_negative(&format!("{k}.com_m"), l.com_m)?;
            if l.com_m > l.length_m {
                return Err(ModelError::ComOffLink {
                    key: format!("{k}.com_m"),
                    com_m: l.com_m,
                    length_m: l.length_m,
                });
            }
            non_negative(&format!("{k}.viscous_nms_per_rad"), l.viscous_nms_per_rad)?;
            non_negative(&format!("{k}.coulomb_nm"), l.coulomb_nm)?;
            positive(&format!("{k}.coulomb_gain_s_per_rad"), l.coulomb_gain_s_per_rad)?;
            let radius_key = match l.radius_m {
                Some(_) => format!("{k}.radius_m"),
                None => "model.collisions.link_radius_m".to_string(),
            };
            let radius_m = l.radius_m.unwrap_or(collisions.link_radius_m);
            non_negative(&radius_key, radius_m)?;
            if radius_m >= spec.tip_radius_m {
                return Err(ModelError::LinkRadiusAboveTip {
                    key: radius_key,
                    radius_m,
                    tip_radius_m: spec.tip_radius_m,
                });
            }
            links.push(Link {
                length_m: l.length_m,
                com_m: l.com_m,
                mass_kg: l.mass_kg,
                inertia_kgm2: l.inertia_kgm2,
                viscous_nms_per_rad: l.viscous_nms_per_rad,
                coulomb_nm: l.coulomb_nm,
                coulomb_gain_s_per_rad: l.coulomb_gain_s_per_rad,
                radius_m,
            });
        }
        let (base_link_angle_rad, sign) = if spec.mirrored {
            (std::f64::consts::PI - spec.base_angle_rad, -1.0)
        } else {
            (spec.base_angle_rad, 1.0)
        };
        Ok(Self {
            name: spec.name.clone(),
            base_in_world: Vector2::new(spec.base_m[0], spec.base_m[1]),
            base_link_angle_rad,
            sign,
            tip_radius_m: spec.tip_radius_m,
            links,
            first_dof,
        })
    }
}

/// A flat face of an object, in the object frame: the points `x` with `m·x = offset`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Face {
    /// Outward unit normal in the object frame.
    pub normal_in_object: Vector2<f64>,
    /// Distance of the face from the object's reference point (pivot or centre of mass).
    pub offset_m: f64,
}

impl Face {
    fn new(normal_angle_rad: f64, offset_m: f64) -> Self {
        Self {
            normal_in_object: Vector2::new(normal_angle_rad.cos(), normal_angle_rad.sin()),
            offset_m,
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub enum Object {
    None,
    Disc {
        mass_kg: f64,
        inertia_kgm2: f64,
        radius_m: f64,
    },
    Pivoted {
        pivot_in_world: Vector2<f64>,
        inertia_kgm2: f64,
        face: Face,
    },
    Slab {
        mass_kg: f64,
        inertia_kgm2: f64,
        /// `[left, right]`.
        faces: [Face; 2],
    },
}

impl Object {
    /// Number of object coordinates in `ν`.
    pub fn dof(&self) -> usize {
        match self {
            Object::None => 0,
            Object::Pivoted { .. } => 1,
            Object::Disc { .. } | Object::Slab { .. } => 3,
        }
    }

    /// Whether the object translates (has x, y coordinates).
    pub fn is_free(&self) -> bool {
        self.dof() == 3
    }

    /// Mass and moment of inertia (about the reference point) — the object's diagonal mass matrix.
    pub fn mass_and_inertia(&self) -> (f64, f64) {
        match *self {
            Object::None => (0.0, 0.0),
            Object::Disc {
                mass_kg, inertia_kgm2, ..
            }
            | Object::Slab {
                mass_kg, inertia_kgm2, ..
            } => (mass_kg, inertia_kgm2),
            Object::Pivoted { inertia_kgm2, .. } => (0.0, inertia_kgm2),
        }
    }

    fn surface_names(&self) -> &'static [&'static str] {
        match self {
            Object::None => &[],
            Object::Disc { .. } => &["disc"],
            Object::Pivoted { .. } => &["face"],
            Object::Slab { .. } => &["left", "right"],
        }
    }

    fn from_spec(spec: &ObjectSpec) -> Result<Self, ModelError> {
        let k = "model.object";
        Ok(match *spec {
            ObjectSpec::None => Object::None,
            ObjectSpec::Disc {
                mass_kg,
                inertia_kgm2,
                radius_m,
            } => {
                positive(&format!("{k}.mass_kg"), mass_kg)?;
                positive(&format!("{k}.inertia_kgm2"), inertia_kgm2)?;
                positive(&format!("{k}.radius_m"), radius_m)?;
                Object::Disc {
                    mass_kg,
                    inertia_kgm2,
                    radius_m,
                }
            }
            ObjectSpec::Pivoted {
                pivot_m,
                inertia_kgm2,
                face_distance_m,
                face_normal_angle_rad,
            } => {
                finite(&format!("{k}.pivot_m[0]"), pivot_m[0])?;
                finite(&format!("{k}.pivot_m[1]"), pivot_m[1])?;
                positive(&format!("{k}.inertia_kgm2"), inertia_kgm2)?;
                non_negative(&format!("{k}.face_distance_m"), face_distance_m)?;
                finite(&format!("{k}.face_normal_angle_rad"), face_normal_angle_rad)?;
                Object::Pivoted {
                    pivot_in_world: Vector2::new(pivot_m[0], pivot_m[1]),
                    inertia_kgm2,
                    face: Face::new(face_normal_angle_rad, face_distance_m),
                }
            }
            ObjectSpec::Slab {
                mass_kg,
                inertia_kgm2,
                left_face_distance_m,
                right_face_distance_m,
            } => {
                positive(&format!("{k}.mass_kg"), mass_kg)?;
                positive(&format!("{k}.inertia_kgm2"), inertia_kgm2)?;
                positive(&format!("{k}.left_face_distance_m"), left_face_distance_m)?;
                positive(&format!("{k}.right_face_distance_m"), right_face_distance_m)?;
                Object::Slab {
                    mass_kg,
                    inertia_kgm2,
                    faces: [
                        Face::new(std::f64::consts::PI, left_face_distance_m),
                        Face::new(0.0, right_face_distance_m),
                    ],
                }
            }
        })
    }
}

/// Which surface of the object a contact touches.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Surface {
    Disc { radius_m: f64 },
    Face(Face),
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ContactLaw {
    Soft { stiffness_n_per_m2: f64 },
    Rigid,
}

/// The tangential law of a contact (`friction.rs`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Friction {
    /// Never slips.
    Ideal,
    Coulomb {
        static_coefficient: f64,
        kinetic_coefficient: f64,
    },
}

/// What touches the object.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ContactKind {
    /// The fingertip's hemisphere (one per `[[model.contacts]]` entry).
    Tip,
    /// Link `link` of the finger, a capsule of `radius_m`, on the object's outline
    /// (`[model.collisions] link_object`). `far_end_shared`: the link's far end belongs to
    /// another contact (the next link's, or the last link's to the finger's tip contact).
    Link {
        link: usize,
        radius_m: f64,
        far_end_shared: bool,
    },
    /// The nearest bodies of finger `finger` and finger `other` (`finger < other`), one contact
    /// per pair of fingers (`[model.collisions] finger_finger`, `finger_contact.rs`).
    Finger { other: usize },
}

#[derive(Debug, Clone, PartialEq)]
pub struct Contact {
    pub kind: ContactKind,
    /// The finger whose body touches (a finger–finger contact's first finger).
    pub finger: usize,
    /// The object's surface a tip or link touches; a finger–finger contact has none and carries
    /// `Disc { radius_m: 0 }`, which nothing reads (its rolling row is never holonomic).
    pub surface: Surface,
    pub law: ContactLaw,
    pub rolling: RollingForm,
    pub friction: Friction,
    /// μ of the reported cone ratio (the static coefficient).
    pub friction_coefficient: f64,
}

impl Contact {
    /// Whether the rolling row is the derivative of a position constraint (a tip's, see
    /// `contact.rs`; a link's tangential row never is).
    pub fn rolling_is_holonomic(&self) -> bool {
        self.kind == ContactKind::Tip && (matches!(self.law, ContactLaw::Rigid) || self.rolling == RollingForm::Paper)
    }

    /// The second finger of a finger–finger contact (`None` for an object contact).
    pub fn other_finger(&self) -> Option<usize> {
        match self.kind {
            ContactKind::Finger { other } => Some(other),
            ContactKind::Tip | ContactKind::Link { .. } => None,
        }
    }

    /// A rigid link contact: its normal row is a unilateral constraint (`link_contact.rs`).
    pub fn is_unilateral_rigid(&self) -> bool {
        matches!(self.kind, ContactKind::Link { .. }) && matches!(self.law, ContactLaw::Rigid)
    }
}

/// Finger–finger collisions (`finger_contact.rs`).
#[derive(Debug, Clone, PartialEq)]
pub struct FingerFinger {
    /// `k` of the normal force `k·δ²`.
    pub stiffness_n_per_m2: f64,
    /// Per finger, its bodies' radii: each link's capsule, then the tip's sphere.
    pub body_radii_m: Vec<Vec<f64>>,
}

/// The validated model. Immutable once built.
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    gravity_m_per_s2: f64,
    fingers: Vec<Finger>,
    object: Object,
    /// Tip contacts (model order), then link contacts (finger by finger, link by link).
    contacts: Vec<Contact>,
    /// Number of tip contacts at the head of `contacts`.
    tip_contacts: usize,
    /// Index of the first finger–finger contact in `contacts` (its length without them).
    finger_contacts: usize,
    /// Per joint (a finger's link), the index of its link contact, if it has one.
    link_contact_of_joint: Vec<Option<usize>>,
    /// Index of the object's first coordinate in `ν` (= number of joints).
    object_first_dof: usize,
    /// Length of `ν`.
    dof: usize,
    /// Some contact has Coulomb friction.
    coulomb: bool,
    /// Finger–finger collisions, when on.
    finger_finger: Option<FingerFinger>,
    /// The spec this model was built from (kept for reports and controllers' defaults).
    spec: ModelSpec,
}

impl Model {
    /// Validates a spec ⇒ the model, or the first offending value.
    pub fn new(spec: &ModelSpec) -> Result<Self, ModelError> {
        non_negative("model.gravity_m_per_s2", spec.gravity_m_per_s2)?;
        if spec.fingers.is_empty() {
            return Err(ModelError::NoFingers);
        }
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
            let finger = Finger::from_spec(f, &key, first_dof, &spec.collisions)?;
            first_dof += finger.dof();
            fingers.push(finger);
        }
        let object = Object::from_spec(&spec.object)?;
        let mut contacts: Vec<Contact> = Vec::with_capacity(spec.contacts.len());
        for (c, cs) in spec.contacts.iter().enumerate() {
            let contact = Self::contact_from_spec(cs, &format!("model.contacts[{c}]"), &fingers, &object)?;
            if contacts.iter().any(|o| o.finger == contact.finger) {
                return Err(ModelError::DuplicateContact {
                    key: format!("model.contacts[{c}].finger"),
                    name: cs.finger.clone(),
                });
            }
            contacts.push(contact);
        }
        let tip_contacts = contacts.len();
        let links = Self::link_contacts_from_spec(&spec.collisions, &fingers, &object, &contacts)?;
        contacts.extend(links);
        let finger_contacts = contacts.len();
        let dof = first_dof + object.dof();
        let finger_finger = spec
            .collisions
            .finger_finger
            .unwrap_or(fingers.len() > 1)
            .then(|| FingerFinger {
                stiffness_n_per_m2: spec.collisions.stiffness_n_per_m2,
                body_radii_m: fingers
                    .iter()
                    .map(|f| f.links.iter().map(|l| l.radius_m).chain([f.tip_radius_m]).collect())
                    .collect(),
            });
        if finger_finger.is_some() {
            contacts.extend(Self::finger_contacts_from_spec(&spec.collisions, fingers.len())?);
        }
        let coulomb = contacts.iter().any(|c| matches!(c.friction, Friction::Coulomb { .. }));
        let mut link_contact_of_joint = vec![None; first_dof];
        for (c, contact) in contacts.iter().enumerate() {
            if let ContactKind::Link { link, .. } = contact.kind {
                link_contact_of_joint[fingers[contact.finger].first_dof + link] = Some(c);
            }
        }
        Ok(Self {
            coulomb,
            link_contact_of_joint,
            finger_finger,
            tip_contacts,
            finger_contacts,
            gravity_m_per_s2: spec.gravity_m_per_s2,
            fingers,
            object,
            contacts,
            object_first_dof: first_dof,
            dof,
            spec: spec.clone(),
        })
    }

    fn contact_from_spec(
        cs: &ContactSpec,
        key: &str,
        fingers: &[Finger],
        object: &Object,
    ) -> Result<Contact, ModelError> {
        let finger = fingers
            .iter()
            .position(|f| f.name == cs.finger)
            .ok_or_else(|| ModelError::UnknownFinger {
                key: format!("{key}.finger"),
                name: cs.finger.clone(),
                known: fingers.iter().map(|f| f.name.as_str()).collect::<Vec<_>>().join(", "),
            })?;
        let names = object.surface_names();
        if names.is_empty() {
            return Err(ModelError::ContactWithoutObject { key: key.to_string() });
        }
        let index = match &cs.surface {
            None if names.len() == 1 => 0,
            None => {
                return Err(ModelError::UnknownSurface {
                    key: format!("{key}.surface"),
                    surface: String::new(),
                    known: names.join(", "),
                })
            }
            Some(s) => names
                .iter()
                .position(|n| n == s)
                .ok_or_else(|| ModelError::UnknownSurface {
                    key: format!("{key}.surface"),
                    surface: s.clone(),
                    known: names.join(", "),
                })?,
        };
        let surface = match object {
            Object::Disc { radius_m, .. } => Surface::Disc { radius_m: *radius_m },
            Object::Pivoted { face, .. } => Surface::Face(*face),
            Object::Slab { faces, .. } => Surface::Face(faces[index]),
            Object::None => unreachable!("checked above: no surfaces"),
        };
        let law = match (cs.model, cs.stiffness_n_per_m2) {
            (ContactModelSpec::Soft, Some(k)) => {
                positive(&format!("{key}.stiffness_n_per_m2"), k)?;
                ContactLaw::Soft { stiffness_n_per_m2: k }
            }
            (ContactModelSpec::Soft, None) => return Err(ModelError::MissingStiffness { key: key.to_string() }),
            (ContactModelSpec::Rigid, None) => ContactLaw::Rigid,
            (ContactModelSpec::Rigid, Some(_)) => {
                return Err(ModelError::StiffnessOnRigid {
                    key: format!("{key}.stiffness_n_per_m2"),
                })
            }
        };
        let friction = friction_from_spec(
            key,
            cs.friction,
            cs.friction_coefficient,
            cs.kinetic_friction_coefficient,
        )?;
        Ok(Contact {
            kind: ContactKind::Tip,
            finger,
            surface,
            law,
            rolling: cs.rolling,
            friction,
            friction_coefficient: cs.friction_coefficient,
        })
    }

    /// `[model.collisions]`, the tip contacts ⇒ one potential contact per link and object
    /// (none without object).
    fn link_contacts_from_spec(
        collisions: &CollisionSpec,
        fingers: &[Finger],
        object: &Object,
        tip_contacts: &[Contact],
    ) -> Result<Vec<Contact>, ModelError> {
        let friction = collision_friction(collisions)?;
        // On by default against a disc; a pivoted body's or a slab's faces are unbounded
        // lines, which a link far along them would cross where the real body has ended, so
        // there the scenario asks for them.
        let surface = match (collisions.link_object, object) {
            (Some(false), _) | (_, Object::None) | (None, Object::Pivoted { .. } | Object::Slab { .. }) => {
                return Ok(Vec::new())
            }
            (_, Object::Disc { radius_m, .. }) => Surface::Disc { radius_m: *radius_m },
            (_, Object::Pivoted { face, .. }) => Surface::Face(*face),
            (_, Object::Slab { faces, .. }) => Surface::Face(faces[0]),
        };
        let law = match collisions.link_object_model {
            ContactModelSpec::Soft => ContactLaw::Soft {
                stiffness_n_per_m2: collisions.stiffness_n_per_m2,
            },
            ContactModelSpec::Rigid => ContactLaw::Rigid,
        };
        Ok(fingers
            .iter()
            .enumerate()
            .flat_map(|(f, finger)| {
                let tipped = tip_contacts.iter().any(|c| c.finger == f);
                let last = finger.links.len() - 1;
                finger.links.iter().enumerate().map(move |(link, l)| Contact {
                    kind: ContactKind::Link {
                        link,
                        radius_m: l.radius_m,
                        far_end_shared: link < last || tipped,
                    },
                    finger: f,
                    surface,
                    law,
                    rolling: RollingForm::Exact,
                    friction,
                    friction_coefficient: collisions.friction_coefficient,
                })
            })
            .collect())
    }

    /// `[model.collisions]`, the number of fingers ⇒ one soft contact per pair of fingers
    /// `a < b`, in order, with the link contacts' friction law (`finger_contact.rs`).
    fn finger_contacts_from_spec(collisions: &CollisionSpec, fingers: usize) -> Result<Vec<Contact>, ModelError> {
        let friction = collision_friction(collisions)?;
        Ok((0..fingers)
            .flat_map(|a| (a + 1..fingers).map(move |b| (a, b)))
            .map(|(finger, other)| Contact {
                kind: ContactKind::Finger { other },
                finger,
                surface: Surface::Disc { radius_m: 0.0 },
                law: ContactLaw::Soft {
                    stiffness_n_per_m2: collisions.stiffness_n_per_m2,
                },
                rolling: RollingForm::Exact,
                friction,
                friction_coefficient: collisions.friction_coefficient,
            })
            .collect())
    }

    /// Gravity along world `−y`, m/s² (0 or more).
    pub fn gravity_m_per_s2(&self) -> f64 {
        self.gravity_m_per_s2
    }

    /// The fingers, in model order.
    pub fn fingers(&self) -> &[Finger] {
        &self.fingers
    }

    /// The object (`Object::None` without one).
    pub fn object(&self) -> &Object {
        &self.object
    }

    /// Finger–finger collisions, when on.
    pub fn finger_finger(&self) -> Option<&FingerFinger> {
        self.finger_finger.as_ref()
    }

    /// The fingertip contacts, in model order.
    pub fn contacts(&self) -> &[Contact] {
        &self.contacts[..self.tip_contacts]
    }

    /// Every contact the dynamics handles: the tips' (as [`Model::contacts`]), then each
    /// link's with the object, then one per pair of fingers (finger–finger collisions on).
    pub fn all_contacts(&self) -> &[Contact] {
        &self.contacts
    }

    /// Index in [`Model::all_contacts`] of the first finger–finger contact: the one of the
    /// first touch of `finger_contact::update_touches` (the rest follow in the same order).
    pub fn first_finger_contact(&self) -> usize {
        self.finger_contacts
    }

    /// Finger `finger`'s link `link` ⇒ the index of its link contact in
    /// [`Model::all_contacts`], if it has one.
    pub fn link_contact(&self, finger: usize, link: usize) -> Option<usize> {
        self.link_contact_of_joint[self.fingers[finger].first_dof + link]
    }

    /// Number of joints of all fingers, which is also the index of the object's first
    /// coordinate in `ν`.
    pub fn joint_count(&self) -> usize {
        self.object_first_dof
    }

    /// Length of `ν`.
    pub fn dof(&self) -> usize {
        self.dof
    }

    /// The spec this model was built from (kept for reports and controllers' defaults).
    pub fn spec(&self) -> &ModelSpec {
        &self.spec
    }

    /// Whether some contact has Coulomb friction (the state then carries friction work).
    pub fn has_coulomb_friction(&self) -> bool {
        self.coulomb
    }

    /// Whether some contact switches mode in time (`simulation/modes.rs`): Coulomb friction,
    /// or a rigid link contact touching and leaving.
    pub fn switches_modes(&self) -> bool {
        self.coulomb || self.contacts.iter().any(Contact::is_unilateral_rigid)
    }

    /// Contact `c`'s name, as columns and errors give it: `<finger>` for a tip,
    /// `<finger>.link<j>` for a link, `<finger>.<other finger>` for two fingers.
    pub fn contact_name(&self, c: usize) -> String {
        let contact = &self.contacts[c];
        let finger = &self.fingers[contact.finger].name;
        match contact.kind {
            ContactKind::Tip => finger.clone(),
            ContactKind::Link { link, .. } => format!("{finger}.link{link}"),
            ContactKind::Finger { other } => format!("{finger}.{}", self.fingers[other].name),
        }
    }

    /// The contact made by finger `finger`, if any.
    pub fn contact_of(&self, finger: usize) -> Option<usize> {
        self.contacts().iter().position(|c| c.finger == finger)
    }
}

/// `[model.collisions]` ⇒ the friction law of the link and finger–finger contacts (their
/// stiffness checked too), or the offending value.
fn collision_friction(collisions: &CollisionSpec) -> Result<Friction, ModelError> {
    let key = "model.collisions";
    positive(&format!("{key}.stiffness_n_per_m2"), collisions.stiffness_n_per_m2)?;
    friction_from_spec(
        key,
        collisions.friction,
        collisions.friction_coefficient,
        collisions.kinetic_friction_coefficient,
    )
}

/// A contact's friction keys (under `key`) ⇒ its law, or the offending value.
fn friction_from_spec(
    key: &str,
    friction: FrictionSpec,
    static_coefficient: f64,
    kinetic: Option<f64>,
) -> Result<Friction, ModelError> {
    positive(&format!("{key}.friction_coefficient"), static_coefficient)?;
    let kinetic_key = format!("{key}.kinetic_friction_coefficient");
    match (friction, kinetic) {
        (FrictionSpec::Ideal, None) => Ok(Friction::Ideal),
        (FrictionSpec::Ideal, Some(_)) => Err(ModelError::KineticWithIdeal { key: kinetic_key }),
        (FrictionSpec::Coulomb, kinetic) => {
            let kinetic_coefficient = kinetic.unwrap_or(static_coefficient);
            positive(&kinetic_key, kinetic_coefficient)?;
            if kinetic_coefficient > static_coefficient {
                return Err(ModelError::KineticAboveStatic {
                    key: kinetic_key,
                    kinetic: kinetic_coefficient,
                    static_coefficient,
                });
            }
            Ok(Friction::Coulomb {
                static_coefficient,
                kinetic_coefficient,
            })
        }
    }
}

fn finite(key: &str, value: f64) -> Result<(), ModelError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(ModelError::NotFinite {
            key: key.to_string(),
            value,
        })
    }
}

fn positive(key: &str, value: f64) -> Result<(), ModelError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(ModelError::NotPositive {
            key: key.to_string(),
            value,
        })
    }
}

fn non_negative(key: &str, value: f64) -> Result<(), ModelError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(ModelError::Negative {
            key: key.to_string(),
            value,
        })
    }
}
