//! The 3-D scene and series of a 3-D plant's run ([`SpatialGroundTruth`]), logged by
//! [`RunViewer::log_ground_truth_bytes`](super::RunViewer::log_ground_truth_bytes).
//!
//! Scene (a 3-D view, world coordinates in metres):
//!
//! | path | archetype | content |
//! |---|---|---|
//! | `scene/fingers/<name>/links` | `LineStrips3D` | base joint → … → last joint → tip centre |
//! | `scene/fingers/<name>/joints` | `Points3D` | the joint origins |
//! | `scene/fingers/<name>/tip` | `Ellipsoids3D` | the spherical tip (wireframe) |
//! | `scene/object` | `Ellipsoids3D` | the sphere, rotated by the object's quaternion (its wireframe shows the rotation) |
//! | `scene/contacts/<name>/frame` | `Arrows3D` | the tip's contact frame `x_f`, `y_f = n × x_f`, `n` (red, green, blue; one tip radius long) |
//! | `scene/contacts/<name>/normal_force` | `Arrows3D` | `f_N·n` at the contact point |
//! | `scene/contacts/<name>/tangential_force` | `Arrows3D` | `λx·x_f + λy·y_f` at the contact point |
//!
//! Series (names with units; every finger in its colour, the components of one vector in
//! distinct colours, a target or prediction lighter than its measured value):
//!
//! | path | value |
//! |---|---|
//! | `series/force/<name>/f_n` | contact `normal_force_n` [N] |
//! | `series/force/<name>/f_n_predicted` | the law's `predicted_normal_force_<c>_n` of contact `c` (the finger of the ground truth's contact `c`) [N] |
//! | `series/friction_cone/<name>` | contact `friction_cone_ratio` (soft-finger cone) |
//! | `series/eta/<name>/{u_f,v_f,u_o,v_o,psi}` | contact `eta_rad` [rad] (a view per finger) |
//! | `series/alpha_error/<name>/{u,v}` | the law's `alpha_error_<c>{u,v}_rad` [rad] |
//! | `series/omega_c/<name>/{x,y}`, `…/{x,y}_d` | the law's `omega_c_<i>_rad_per_s`, `omega_c_d_<i>_rad_per_s` (`ω_C = (ω_Cx1, ω_Cy1, ω_Cx2, ω_Cy2)`) [rad/s] (a view per finger) |
//! | `series/v_n/<i>/{v_n,v_n_d}` | the law's `v_n_<i>_m_or_rad_per_s`, `v_n_d_<i>_m_or_rad_per_s` (none without null motion, m = 6) |
//! | `series/energy/{kinetic,gravity,total}` | `energy.*_j` [J] |
//! | `series/residuals/{position,velocity,no_slip,no_spin}` | `log10` of the residuals, as the planar ones |
//!
//! The world frame's `z` is up (every 3-D scenario's gravity is along −z): `scene` carries
//! `ViewCoordinates` right-handed, z up, so the 3-D view's camera is upright. The force arrows
//! (magenta normal, amber tangential) are coloured apart from the contact frame's red, green and
//! blue axes.

use handsim_schemas::{Description, SpatialContactTruth, SpatialGroundTruth};
use rerun::blueprint::{ContainerLike, Spatial3DView};
use rerun::{Arrows3D, EntityPath, FillMode, LineStrips3D, Points3D, Radius, RecordingStream, ViewCoordinates};

use super::{
    decode_truth, lighten, log, log10_residual, log_error, rgb, Panel, Scene, Series, ViewerError, COMPONENT_COLORS,
    FINGER_COLORS, JOINT_RADIUS_UI, LINE_RADIUS_UI, OBJECT_COLOR,
};

/// The contact frame's `x_f`, `y_f`, `n`.
const FRAME_COLORS: [[u8; 3]; 3] = [[214, 39, 40], [44, 160, 44], [31, 119, 180]];
const NORMAL_FORCE_COLOR: [u8; 3] = [204, 0, 153];
const TANGENTIAL_FORCE_COLOR: [u8; 3] = [255, 170, 0];
/// Montana's contact coordinates: entity name and legend.
const ETA: [(&str, &str); 5] = [
    ("u_f", "u_f, on the tip"),
    ("v_f", "v_f, on the tip"),
    ("u_o", "u_o, on the object"),
    ("v_o", "v_o, on the object"),
    ("psi", "ψ, angle between the contact frames"),
];

pub(super) struct SpatialScene {
    fingers: Vec<FingerView3d>,
    object_radius_m: f64,
    object: EntityPath,
    energy: [Series; 3],
    residuals: [Series; 4],
    /// Law signals shown as series: (signal name, series), created on first sight.
    signals: Vec<(String, Series)>,
}

struct FingerView3d {
    name: String,
    color: [u8; 3],
    tip_radius_m: f64,
    links: EntityPath,
    joints: EntityPath,
    tip: EntityPath,
    frame: EntityPath,
    normal_force: EntityPath,
    tangential_force: EntityPath,
    f_n: Series,
    cone: Series,
    eta: Vec<Series>,
}

impl SpatialScene {
    pub(super) fn new(description: &Description) -> Self {
        let fingers = description
            .fingers
            .iter()
            .enumerate()
            .map(|(i, f)| {
                let name = f.name.clone();
                let color = FINGER_COLORS[i % FINGER_COLORS.len()];
                FingerView3d {
                    color,
                    tip_radius_m: f.tip_radius_m,
                    links: format!("scene/fingers/{name}/links").into(),
                    joints: format!("scene/fingers/{name}/joints").into(),
                    tip: format!("scene/fingers/{name}/tip").into(),
                    frame: format!("scene/contacts/{name}/frame").into(),
                    normal_force: format!("scene/contacts/{name}/normal_force").into(),
                    tangential_force: format!("scene/contacts/{name}/tangential_force").into(),
                    f_n: Series::new(
                        format!("series/force/{name}/f_n"),
                        format!("f_N, {name} tip [N]"),
                        color,
                        2.0,
                    ),
                    cone: Series::new(
                        format!("series/friction_cone/{name}"),
                        format!("soft-finger cone ratio, {name} tip [dimensionless]"),
                        color,
                        2.0,
                    ),
                    eta: ETA
                        .iter()
                        .zip(COMPONENT_COLORS)
                        .map(|(&(entity, legend), c)| {
                            Series::new(
                                format!("series/eta/{name}/{entity}"),
                                format!("{legend}, {name} tip [rad]"),
                                c,
                                1.5,
                            )
                        })
                        .collect(),
                    name,
                }
            })
            .collect();
        let [c0, c1, c2, c3, _] = COMPONENT_COLORS;
        Self {
            fingers,
            object_radius_m: description.object_geometry.radius_m.unwrap_or(0.0),
            object: "scene/object".into(),
            energy: [
                Series::new("series/energy/kinetic", "kinetic [J]", c0, 1.5),
                Series::new("series/energy/gravity", "gravity [J]", c1, 1.5),
                Series::new("series/energy/total", "total [J]", c2, 2.5),
            ],
            residuals: [
                Series::new(
                    "series/residuals/position",
                    "log10 max |normal gap δ| [log10 m]",
                    c0,
                    1.5,
                ),
                Series::new(
                    "series/residuals/velocity",
                    "log10 max |constraint velocity row| [log10 m/s or rad/s]",
                    c1,
                    1.5,
                ),
                Series::new(
                    "series/residuals/no_slip",
                    "log10 max |slip velocity| [log10 m/s]",
                    c2,
                    1.5,
                ),
                Series::new(
                    "series/residuals/no_spin",
                    "log10 max |spin velocity| [log10 rad/s]",
                    c3,
                    1.5,
                ),
            ],
            signals: Vec::new(),
        }
    }

    /// One ground truth ⇒ the scene and series at the time already set.
    pub(super) fn log_truth(
        &mut self,
        rec: &RecordingStream,
        gt: &SpatialGroundTruth,
        force_arrow_m_per_n: f64,
    ) -> Result<(), ViewerError> {
        let o = &gt.object;
        let [w, x, y, z] = o.orientation_wxyz;
        let sphere = rerun::Ellipsoids3D::from_centers_and_half_sizes(
            [f32x3(o.position_in_world_m)],
            [[self.object_radius_m as f32; 3]],
        )
        .with_quaternions([rerun::datatypes::Quaternion::from_xyzw([
            x as f32, y as f32, z as f32, w as f32,
        ])])
        .with_fill_mode(FillMode::DenseWireframe)
        .with_colors([rgb(OBJECT_COLOR)]);
        log(rec, &self.object, &sphere)?;
        for (finger, tip) in self.fingers.iter().zip(&gt.tips) {
            let chain: Vec<[f32; 3]> = tip
                .joints_in_world_m
                .iter()
                .chain(std::iter::once(&tip.tip_center_in_world_m))
                .map(|&p| f32x3(p))
                .collect();
            let links = LineStrips3D::new([chain])
                .with_radii([Radius::new_ui_points(LINE_RADIUS_UI)])
                .with_colors([rgb(finger.color)]);
            log(rec, &finger.links, &links)?;
            let joints = Points3D::new(tip.joints_in_world_m.iter().map(|&p| f32x3(p)))
                .with_radii([Radius::new_ui_points(JOINT_RADIUS_UI)])
                .with_colors([rgb(finger.color)]);
            log(rec, &finger.joints, &joints)?;
            let sphere = rerun::Ellipsoids3D::from_centers_and_half_sizes(
                [f32x3(tip.tip_center_in_world_m)],
                [[finger.tip_radius_m as f32; 3]],
            )
            .with_fill_mode(FillMode::MajorWireframe)
            .with_colors([rgb(finger.color)]);
            log(rec, &finger.tip, &sphere)?;
        }
        for contact in &gt.contacts {
            self.log_contact(rec, contact, force_arrow_m_per_n)?;
        }
        for (signal, value) in &gt.signals {
            let at = match self.signals.iter().position(|(s, _)| s == signal) {
                Some(at) => at,
                None => {
                    let Some(series) = self.signal_series(signal, gt) else {
                        continue;
                    };
                    self.signals.push((signal.clone(), series));
                    self.signals.len() - 1
                }
            };
            self.signals[at].1.log(rec, *value)?;
        }
        let e = &gt.energy;
        for (series, value) in self.energy.iter_mut().zip([e.kinetic_j, e.gravity_j, e.total_j]) {
            series.log(rec, value)?;
        }
        let r = &gt.residuals;
        let residuals = [
            r.position_max_m,
            r.velocity_max_m_or_rad_per_s,
            r.no_slip_max_m_per_s,
            r.no_spin_max_rad_per_s,
        ];
        for (series, value) in self.residuals.iter_mut().zip(residuals) {
            series.log(rec, log10_residual(value))?;
        }
        Ok(())
    }

    /// The series of a law signal, if it is one of those plotted ([`SignalKind`]); a contact's
    /// signals go to the finger of that contact in `gt`.
    fn signal_series(&self, signal: &str, gt: &SpatialGroundTruth) -> Option<Series> {
        let kind = SignalKind::parse(signal)?;
        let finger_of = |contact: usize| {
            let name = &gt.contacts.get(contact)?.finger;
            let index = self.fingers.iter().position(|f| &f.name == name)?;
            Some((name.as_str(), self.fingers[index].color))
        };
        let series = match kind {
            SignalKind::PredictedNormalForce { contact } => {
                let (finger, color) = finger_of(contact)?;
                Series::new(
                    format!("series/force/{finger}/f_n_predicted"),
                    format!("f_N predicted by the law, {finger} tip [N]"),
                    lighten(color),
                    1.5,
                )
            }
            SignalKind::AlphaError { contact, component } => {
                let (finger, color) = finger_of(contact)?;
                let c = ["u", "v"][component];
                Series::new(
                    format!("series/alpha_error/{finger}/{c}"),
                    format!("{c} − {c}_d, {finger} contact [rad]"),
                    if component == 0 { color } else { darken(color) },
                    2.0,
                )
            }
            SignalKind::RollingVelocity { contact, axis, target } => {
                let (finger, _) = finger_of(contact)?;
                let a = ["x", "y"][axis];
                let color = COMPONENT_COLORS[axis];
                match target {
                    false => Series::new(
                        format!("series/omega_c/{finger}/{a}"),
                        format!("ω_C {a} measured, {finger} contact [rad/s]"),
                        color,
                        2.0,
                    ),
                    true => Series::new(
                        format!("series/omega_c/{finger}/{a}_d"),
                        format!("ω_C,d {a} target, {finger} contact [rad/s]"),
                        lighten(color),
                        1.5,
                    ),
                }
            }
            SignalKind::NullMotion { component, target } => {
                let i = component + 1;
                let color = COMPONENT_COLORS[component % COMPONENT_COLORS.len()];
                match target {
                    false => Series::new(
                        format!("series/v_n/{i}/v_n"),
                        format!("v_N,{i} measured [m/s or rad/s]"),
                        color,
                        2.0,
                    ),
                    true => Series::new(
                        format!("series/v_n/{i}/v_n_d"),
                        format!("v_Nd,{i} target [m/s or rad/s]"),
                        lighten(color),
                        1.5,
                    ),
                }
            }
        };
        Some(series)
    }

    fn log_contact(
        &mut self,
        rec: &RecordingStream,
        contact: &SpatialContactTruth,
        force_arrow_m_per_n: f64,
    ) -> Result<(), ViewerError> {
        let Some(finger) = self.fingers.iter_mut().find(|f| f.name == contact.finger) else {
            return Ok(());
        };
        let n = contact.normal_in_world;
        let x = contact.contact_frame_x_in_world;
        let y = cross(n, x);
        let origin = f32x3(contact.contact_point_in_world_m);
        let arrows = |vectors: Vec<[f64; 3]>, colors: Vec<[u8; 3]>| {
            Arrows3D::from_vectors(vectors.into_iter().map(f32x3))
                .with_origins(std::iter::repeat_n(origin, colors.len()))
                .with_radii([Radius::new_ui_points(LINE_RADIUS_UI)])
                .with_colors(colors.into_iter().map(rgb))
        };
        let r = finger.tip_radius_m;
        log(
            rec,
            &finger.frame,
            &arrows(vec![scale(r, x), scale(r, y), scale(r, n)], FRAME_COLORS.to_vec()),
        )?;
        let s = force_arrow_m_per_n;
        log(
            rec,
            &finger.normal_force,
            &arrows(vec![scale(s * contact.normal_force_n, n)], vec![NORMAL_FORCE_COLOR]),
        )?;
        let [tx, ty] = contact.tangential_force_n;
        let tangential = add(scale(s * tx, x), scale(s * ty, y));
        log(
            rec,
            &finger.tangential_force,
            &arrows(vec![tangential], vec![TANGENTIAL_FORCE_COLOR]),
        )?;
        finger.f_n.log(rec, contact.normal_force_n)?;
        finger.cone.log(rec, contact.friction_cone_ratio)?;
        for (series, value) in finger.eta.iter_mut().zip(contact.eta_rad) {
            series.log(rec, value)?;
        }
        Ok(())
    }
}

/// The law signals plotted: paper 002's predicted normal forces (beside the measured ones), its
/// regulated contact-point errors, `ω_C` and its target, `v_N` and its target. Contacts and
/// components are 0-based here (the signal names count from 1).
#[derive(Debug, PartialEq)]
enum SignalKind {
    PredictedNormalForce { contact: usize },
    AlphaError { contact: usize, component: usize },
    RollingVelocity { contact: usize, axis: usize, target: bool },
    NullMotion { component: usize, target: bool },
}

impl SignalKind {
    fn parse(signal: &str) -> Option<Self> {
        let index = |digits: &str| digits.parse::<usize>().ok()?.checked_sub(1);
        if let Some(rest) = signal.strip_prefix("predicted_normal_force_") {
            let contact = index(rest.strip_suffix("_n")?)?;
            return Some(Self::PredictedNormalForce { contact });
        }
        if let Some(rest) = signal.strip_prefix("alpha_error_") {
            let rest = rest.strip_suffix("_rad")?;
            let (digits, component) = rest.split_at(rest.len().checked_sub(1)?);
            let component = ["u", "v"].iter().position(|&c| c == component)?;
            return Some(Self::AlphaError {
                contact: index(digits)?,
                component,
            });
        }
        // `ω_C = (ω_Cx1, ω_Cy1, ω_Cx2, ω_Cy2)`.
        let rolling = |i: usize, target| Self::RollingVelocity {
            contact: i / 2,
            axis: i % 2,
            target,
        };
        if let Some(rest) = signal.strip_prefix("omega_c_d_") {
            return Some(rolling(index(rest.strip_suffix("_rad_per_s")?)?, true));
        }
        if let Some(rest) = signal.strip_prefix("omega_c_") {
            return Some(rolling(index(rest.strip_suffix("_rad_per_s")?)?, false));
        }
        if let Some(rest) = signal.strip_prefix("v_n_d_") {
            let component = index(rest.strip_suffix("_m_or_rad_per_s")?)?;
            return Some(Self::NullMotion {
                component,
                target: true,
            });
        }
        let rest = signal.strip_prefix("v_n_")?;
        let component = index(rest.strip_suffix("_m_or_rad_per_s")?)?;
        Some(Self::NullMotion {
            component,
            target: false,
        })
    }
}

impl Scene for SpatialScene {
    fn log(&mut self, rec: &RecordingStream, payload: &[u8], force_arrow_m_per_n: f64) -> Result<(), ViewerError> {
        let gt = decode_truth::<SpatialGroundTruth>(payload)?;
        self.log_truth(rec, &gt, force_arrow_m_per_n)
    }

    fn start(&mut self, rec: &RecordingStream) -> Result<(), ViewerError> {
        let scene = EntityPath::from("scene");
        rec.log_static(scene.clone(), &ViewCoordinates::RIGHT_HAND_Z_UP())
            .map_err(|source| log_error(&scene, source))
    }

    fn view(&self) -> ContainerLike {
        Spatial3DView::new("Scene (z up, metres)").with_origin("scene").into()
    }

    fn panels(&self) -> Vec<Panel> {
        let mut panels = vec![
            Panel::new(
                "Normal force f_N: measured and predicted by the law [N]",
                "series/force",
                true,
            ),
            Panel::new(
                "Soft-finger cone ratio max(|f_t|/(μ·f_N), |m_N|/(γ·f_N)) [dimensionless]",
                "series/friction_cone",
                true,
            ),
        ];
        for f in &self.fingers {
            panels.push(Panel::new(
                format!("Contact coordinates η, {} tip [rad]", f.name),
                format!("series/eta/{}", f.name),
                true,
            ));
        }
        panels.push(Panel::new(
            "Contact-point error α − α_d of the regulated coordinates [rad]",
            "series/alpha_error",
            false,
        ));
        for f in &self.fingers {
            panels.push(Panel::new(
                format!("Rolling velocity ω_C, {} contact: measured and target [rad/s]", f.name),
                format!("series/omega_c/{}", f.name),
                false,
            ));
        }
        panels.extend([
            Panel::new(
                "Null motion v_N: measured and target v_Nd [m/s or rad/s]",
                "series/v_n",
                false,
            ),
            Panel::new("Energy [J]", "series/energy", true),
            Panel::new(
                "Constraint residuals, log10 (exact 0 drawn at −20) [log10 of SI units]",
                "series/residuals",
                true,
            ),
        ]);
        panels
    }

    fn series(&self) -> Vec<&Series> {
        self.fingers
            .iter()
            .flat_map(|f| [&f.f_n, &f.cone].into_iter().chain(&f.eta))
            .chain(self.signals.iter().map(|(_, s)| s))
            .chain(&self.energy)
            .chain(&self.residuals)
            .collect()
    }
}

/// The second component's colour beside the first's (the finger's): the same hue, darker.
fn darken(color: [u8; 3]) -> [u8; 3] {
    color.map(|c| (u16::from(c) * 11 / 20) as u8)
}

fn f32x3(p: [f64; 3]) -> [f32; 3] {
    p.map(|v| v as f32)
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn scale(s: f64, v: [f64; 3]) -> [f64; 3] {
    v.map(|c| s * c)
}

fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_law_signals_plotted_are_parsed_by_contact_and_component() {
        use SignalKind::*;
        let cases = [
            (
                "alpha_error_1u_rad",
                Some(AlphaError {
                    contact: 0,
                    component: 0,
                }),
            ),
            (
                "alpha_error_2v_rad",
                Some(AlphaError {
                    contact: 1,
                    component: 1,
                }),
            ),
            (
                "omega_c_3_rad_per_s",
                Some(RollingVelocity {
                    contact: 1,
                    axis: 0,
                    target: false,
                }),
            ),
            (
                "omega_c_d_2_rad_per_s",
                Some(RollingVelocity {
                    contact: 0,
                    axis: 1,
                    target: true,
                }),
            ),
            (
                "v_n_d_2_m_or_rad_per_s",
                Some(NullMotion {
                    component: 1,
                    target: true,
                }),
            ),
            (
                "v_n_1_m_or_rad_per_s",
                Some(NullMotion {
                    component: 0,
                    target: false,
                }),
            ),
            ("predicted_normal_force_2_n", Some(PredictedNormalForce { contact: 1 })),
            ("u_f_1_n", None),
            ("rank_conditions_failing", None),
            ("alpha_error_0u_rad", None),
            ("alpha_error_1w_rad", None),
            ("omega_c_x_rad_per_s", None),
        ];
        for (signal, expected) in cases {
            assert_eq!(SignalKind::parse(signal), expected, "{signal}");
        }
        // y_f = n × x_f completes a right-handed frame.
        assert_eq!(cross([0.0, 0.0, 1.0], [1.0, 0.0, 0.0]), [0.0, 1.0, 0.0]);
    }
}
