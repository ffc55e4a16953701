//! The planar scene: ground truths of a planar plant ⇒ the 2-D scene and the series listed in
//! the [module doc of the viewer](super) (fingers, tips, object, contact points and force arrows
//! coloured by tangential mode, link contacts, `θ̂`; forces, α, contact modes, slip velocities,
//! friction-cone ratios, object angle, orientation error, energies, residuals) and its views.

use std::f64::consts::{FRAC_PI_2, PI};

use handsim_schemas::{ContactMode, ContactTruth, Description, GroundTruth, ObjectGeometry, ObjectKind};
use rerun::blueprint::{ContainerLike, Spatial2DView};
use rerun::{Arrows2D, Clear, EntityPath, LineStrips2D, Points2D, Radius, RecordingStream};

use super::{
    lighten, log, log10_residual, rgb, Panel, Scene, Series, ViewerError, CIRCLE_SEGMENTS, COMPONENT_COLORS,
    FACE_LENGTH_TIP_RADII, FINGER_COLORS, HANDEDNESS_MIN_JOINT_RAD, HANDEDNESS_TOLERANCE_RAD, HEMISPHERE_SEGMENTS,
    JOINT_RADIUS_UI, LINE_RADIUS_UI, OBJECT_COLOR,
};

const THETA_HAT_COLOR: [u8; 3] = [30, 30, 30];
/// Marker radius of a tip's contact point.
const TIP_CONTACT_RADIUS_UI: f32 = 4.0;
/// Marker radius of a link's contact point: larger, so that a link contact stands out.
const LINK_CONTACT_RADIUS_UI: f32 = 6.0;

/// The colours of a contact's point and force arrows in one tangential mode.
#[derive(Clone, Copy)]
struct ModeColors {
    point: [u8; 3],
    normal: [u8; 3],
    tangential: [u8; 3],
}

/// Tip contacts: greens while sticking, oranges while slipping, grey when off.
const TIP_STICK: ModeColors = ModeColors {
    point: [44, 160, 44],
    normal: [0, 109, 44],
    tangential: [116, 196, 118],
};
const TIP_SLIP: ModeColors = ModeColors {
    point: [255, 127, 14],
    normal: [217, 72, 1],
    tangential: [253, 174, 107],
};
const TIP_OFF: ModeColors = ModeColors {
    point: [160, 160, 160],
    normal: [160, 160, 160],
    tangential: [200, 200, 200],
};
/// Link contacts: teals while sticking, crimsons while slipping (never drawn off).
const LINK_STICK: ModeColors = ModeColors {
    point: [1, 133, 113],
    normal: [1, 102, 94],
    tangential: [128, 205, 193],
};
const LINK_SLIP: ModeColors = ModeColors {
    point: [202, 0, 32],
    normal: [165, 0, 38],
    tangential: [244, 109, 67],
};

/// What the planar scene draws, and its series.
pub(super) struct PlanarScene {
    /// Whether the hand holds an object (its angle series then come with every step).
    has_object: bool,
    fingers: Vec<FingerView>,
    object: ObjectOutline,
    theta_hat_line: EntityPath,
    theta: Series,
    theta_hat: Series,
    delta_theta_bar: Series,
    energy: [Series; 5],
    residuals: [Series; 3],
}

impl PlanarScene {
    /// The fingers, the object's outline and the series of `description`.
    pub(super) fn new(description: &Description) -> Self {
        let largest_tip_radius_m = description.fingers.iter().map(|f| f.tip_radius_m).fold(0.0, f64::max);
        let mut joint_offset = 0;
        let fingers = description
            .fingers
            .iter()
            .enumerate()
            .map(|(i, finger)| {
                let view = FingerView::new(finger, joint_offset, FINGER_COLORS[i % FINGER_COLORS.len()]);
                joint_offset += view.dof;
                view
            })
            .collect();
        let [c0, c1, c2, c3, c4] = COMPONENT_COLORS;
        Self {
            has_object: description.object != ObjectKind::None,
            fingers,
            object: ObjectOutline::new(
                &description.object_geometry,
                FACE_LENGTH_TIP_RADII / 2.0 * largest_tip_radius_m,
            ),
            theta_hat_line: "scene/theta_hat".into(),
            theta: Series::new("series/object/theta_cw", "θ true (plant), clockwise [rad]", c0, 2.0),
            theta_hat: Series::new(
                "series/object/theta_hat_cw",
                "θ estimated from the tips, clockwise [rad]",
                c1,
                2.0,
            ),
            delta_theta_bar: Series::new(
                "series/orientation_error/delta_theta_bar_cw",
                "θ estimated − θ_d, clockwise [rad]",
                c2,
                2.0,
            ),
            energy: [
                Series::new("series/energy/kinetic", "kinetic [J]", c0, 1.5),
                Series::new("series/energy/gravity", "gravity [J]", c1, 1.5),
                Series::new("series/energy/elastic", "elastic [J]", c2, 1.5),
                Series::new("series/energy/total", "total [J]", c3, 2.5),
                Series::new("series/energy/contact_friction", "contact friction work [J]", c4, 1.5),
            ],
            residuals: [
                Series::new(
                    "series/residuals/position",
                    "log10 max |position constraint| [log10 m]",
                    c0,
                    1.5,
                ),
                Series::new(
                    "series/residuals/velocity",
                    "log10 max |constraint velocity| [log10 m/s]",
                    c1,
                    1.5,
                ),
                Series::new(
                    "series/residuals/no_slip",
                    "log10 max |slip velocity of sticking contacts| [log10 m/s]",
                    c2,
                    1.5,
                ),
            ],
        }
    }

    /// One ground truth ⇒ the scene and the series, at the time the viewer set.
    /// [`GroundTruth::events`] are not logged: the viewer logs the event topic.
    pub(super) fn log_truth(
        &mut self,
        rec: &RecordingStream,
        gt: &GroundTruth,
        force_arrow_m_per_n: f64,
    ) -> Result<(), ViewerError> {
        self.log_fingers(rec, gt)?;
        self.log_object(rec, gt)?;
        for contact in &gt.contacts {
            self.log_contact(rec, contact, gt, force_arrow_m_per_n)?;
        }
        if let [first, second, ..] = gt.tips.as_slice() {
            let line = [view(first.tip_center_in_world_m), view(second.tip_center_in_world_m)];
            log(rec, &self.theta_hat_line, &strips([line], THETA_HAT_COLOR))?;
        }
        if let Some(object) = &gt.object {
            self.theta.log(rec, -object.angle_rad)?;
        }
        if let Some(v) = signal(gt, "theta_hat_rad") {
            self.theta_hat.log(rec, v)?;
        }
        if let Some(v) = signal(gt, "delta_theta_bar_rad") {
            self.delta_theta_bar.log(rec, v)?;
        }
        let e = &gt.energy;
        let energies = [e.kinetic_j, e.gravity_j, e.elastic_j, e.total_j, e.contact_friction_j];
        for (series, value) in self.energy.iter_mut().zip(energies) {
            series.log(rec, value)?;
        }
        let r = &gt.residuals;
        let residuals = [r.position_max_m, r.velocity_max_m_per_s, r.no_slip_max_m_per_s];
        for (series, value) in self.residuals.iter_mut().zip(residuals) {
            series.log(rec, log10_residual(value))?;
        }
        Ok(())
    }

    fn log_fingers(&mut self, rec: &RecordingStream, gt: &GroundTruth) -> Result<(), ViewerError> {
        for (finger, tip) in self.fingers.iter_mut().zip(&gt.tips) {
            let mut chain = tip.joints_in_world_m.clone();
            chain.push(tip.tip_center_in_world_m);
            if finger.handedness.is_none() {
                let q = gt.q_rad.get(finger.joint_offset..finger.joint_offset + finger.dof);
                finger.handedness = q.and_then(|q| infer_handedness(&chain, q));
            }
            let color = finger.color;
            log(rec, &finger.links, &strips([chain.iter().map(|&p| view(p))], color))?;
            let joints = Points2D::new(tip.joints_in_world_m.iter().map(|&p| view(p)))
                .with_radii([Radius::new_ui_points(JOINT_RADIUS_UI)])
                .with_colors([rgb(color)]);
            log(rec, &finger.joints, &joints)?;
            let hemisphere = (0..=HEMISPHERE_SEGMENTS)
                .map(|i| tip.tip_angle_rad - FRAC_PI_2 + PI * i as f64 / HEMISPHERE_SEGMENTS as f64)
                .map(|a| add(tip.tip_center_in_world_m, scale(finger.tip_radius_m, angle_dir(a))))
                .chain(std::iter::once(add(
                    tip.tip_center_in_world_m,
                    scale(finger.tip_radius_m, angle_dir(tip.tip_angle_rad - FRAC_PI_2)),
                )))
                .map(view);
            log(rec, &finger.tip, &strips([hemisphere], color))?;
        }
        Ok(())
    }

    fn log_object(&self, rec: &RecordingStream, gt: &GroundTruth) -> Result<(), ViewerError> {
        let (Some(object), false) = (&gt.object, self.object.strips_in_object_m.is_empty()) else {
            return Ok(());
        };
        let to_world = |p: [f64; 2]| add(object.position_m, rotate(object.angle_rad, p));
        let outline = self
            .object
            .strips_in_object_m
            .iter()
            .map(|s| s.iter().map(|&p| view(to_world(p))));
        log(rec, &self.object.outline, &strips(outline, OBJECT_COLOR))?;
        let mark = [
            view(object.position_m),
            view(to_world([self.object.mark_length_m, 0.0])),
        ];
        log(rec, &self.object.mark, &strips([mark], OBJECT_COLOR))
    }

    fn log_contact(
        &mut self,
        rec: &RecordingStream,
        contact: &ContactTruth,
        gt: &GroundTruth,
        force_arrow_m_per_n: f64,
    ) -> Result<(), ViewerError> {
        let Some(finger) = self.fingers.iter_mut().find(|f| f.name == contact.finger) else {
            return Ok(());
        };
        match contact.link {
            None => finger.log_tip_contact(rec, contact, gt, force_arrow_m_per_n),
            Some(link) => finger.log_link_contact(rec, contact, link, force_arrow_m_per_n),
        }
    }
}

impl Scene for PlanarScene {
    fn log(&mut self, rec: &RecordingStream, payload: &[u8], force_arrow_m_per_n: f64) -> Result<(), ViewerError> {
        let gt = super::decode_truth::<GroundTruth>(payload)?;
        self.log_truth(rec, &gt, force_arrow_m_per_n)
    }

    /// Nothing: a 2-D view has no up axis to declare (`y` is negated instead, see the module
    /// doc of the viewer).
    fn start(&mut self, _rec: &RecordingStream) -> Result<(), ViewerError> {
        Ok(())
    }

    fn view(&self) -> ContainerLike {
        Spatial2DView::new("Scene (y up, metres)").with_origin("scene").into()
    }

    fn panels(&self) -> Vec<Panel> {
        let contacts = !self.fingers.is_empty() && self.has_object;
        vec![
            Panel::new("Normal force f: measured and desired f_d [N]", "series/force", contacts),
            Panel::new(
                "Tangential force λ: measured and desired λ_d [N]",
                "series/tangential",
                contacts,
            ),
            Panel::new("Contact angle α (paper 000) [rad]", "series/alpha", contacts),
            Panel::new(
                "Object angle θ, clockwise: true and estimated from the tips [rad]",
                "series/object",
                self.has_object,
            ),
            Panel::new(
                "Orientation error: θ estimated − θ_d, clockwise [rad]",
                "series/orientation_error",
                false,
            ),
            Panel::new("Energy [J]", "series/energy", true),
            Panel::new(
                "Constraint residuals, log10 (exact 0 drawn at −20) [log10 m, log10 m/s]",
                "series/residuals",
                true,
            ),
            Panel::new(
                "Friction-cone ratio |λ|/(μs·f) [dimensionless]",
                "series/friction_cone",
                contacts,
            ),
            Panel::new("Contact mode [0 off, 1 stick, 2 slip]", "series/contact_mode", contacts),
            Panel::new("Slip velocity [m/s]", "series/slip_velocity", contacts),
        ]
    }

    fn series(&self) -> Vec<&Series> {
        let fingers = self.fingers.iter().flat_map(|f| {
            [
                &f.f,
                &f.f_d,
                &f.lambda,
                &f.lambda_d,
                &f.alpha,
                &f.friction_cone,
                &f.mode,
                &f.slip_velocity,
            ]
            .into_iter()
            .chain(
                f.link_contacts
                    .iter()
                    .flat_map(|l| [&l.mode, &l.slip_velocity, &l.friction_cone]),
            )
        });
        fingers
            .chain([&self.theta, &self.theta_hat, &self.delta_theta_bar])
            .chain(&self.energy)
            .chain(&self.residuals)
            .collect()
    }
}

/// One finger's entity paths, series and learnt handedness.
struct FingerView {
    name: String,
    joint_offset: usize,
    dof: usize,
    tip_radius_m: f64,
    /// `s = ±1`, once inferred ([`infer_handedness`]).
    handedness: Option<f64>,
    color: [u8; 3],
    links: EntityPath,
    joints: EntityPath,
    tip: EntityPath,
    normal_force: EntityPath,
    tangential_force: EntityPath,
    /// The tip's contact point, coloured by mode.
    contact_point: EntityPath,
    f: Series,
    f_d: Series,
    lambda: Series,
    lambda_d: Series,
    alpha: Series,
    friction_cone: Series,
    mode: Series,
    slip_velocity: Series,
    f_d_signal: String,
    lambda_d_signal: String,
    /// The link contacts seen in contact so far, by link index.
    link_contacts: Vec<LinkContactView>,
}

impl FingerView {
    fn new(finger: &handsim_schemas::FingerDescription, joint_offset: usize, color: [u8; 3]) -> Self {
        let name = &finger.name;
        let desired = lighten(color);
        Self {
            name: name.clone(),
            joint_offset,
            dof: finger.dof as usize,
            tip_radius_m: finger.tip_radius_m,
            handedness: None,
            color,
            links: format!("scene/fingers/{name}/links").into(),
            joints: format!("scene/fingers/{name}/joints").into(),
            tip: format!("scene/fingers/{name}/tip").into(),
            normal_force: format!("scene/contacts/{name}/normal_force").into(),
            tangential_force: format!("scene/contacts/{name}/tangential_force").into(),
            contact_point: format!("scene/contacts/{name}/mode").into(),
            f: Series::new(
                format!("series/force/{name}/f"),
                format!("f, {name} tip [N]"),
                color,
                2.0,
            ),
            f_d: Series::new(
                format!("series/force/{name}/f_d"),
                format!("f_d desired, {name} tip [N]"),
                desired,
                1.5,
            ),
            lambda: Series::new(
                format!("series/tangential/{name}/lambda"),
                format!("λ, {name} tip [N]"),
                color,
                2.0,
            ),
            lambda_d: Series::new(
                format!("series/tangential/{name}/lambda_d"),
                format!("λ_d desired, {name} tip [N]"),
                desired,
                1.5,
            ),
            alpha: Series::new(
                format!("series/alpha/{name}"),
                format!("α, {name} tip [rad]"),
                color,
                2.0,
            ),
            friction_cone: Series::new(
                format!("series/friction_cone/{name}"),
                format!("|λ|/(μs·f), {name} tip [dimensionless]"),
                color,
                2.0,
            ),
            mode: Series::new(
                format!("series/contact_mode/{name}"),
                format!("mode, {name} tip [0 off, 1 stick, 2 slip]"),
                color,
                2.0,
            ),
            slip_velocity: Series::new(
                format!("series/slip_velocity/{name}"),
                format!("slip velocity, {name} tip [m/s]"),
                color,
                2.0,
            ),
            f_d_signal: format!("f_d_{name}_n"),
            lambda_d_signal: format!("lambda_d_{name}_n"),
            link_contacts: Vec::new(),
        }
    }

    /// The tip's contact: its point (grey while off), its force arrows (empty while off) and its
    /// series.
    fn log_tip_contact(
        &mut self,
        rec: &RecordingStream,
        contact: &ContactTruth,
        gt: &GroundTruth,
        force_arrow_m_per_n: f64,
    ) -> Result<(), ViewerError> {
        let colors = match contact_mode(contact) {
            ContactMode::Stick => TIP_STICK,
            ContactMode::Slip => TIP_SLIP,
            ContactMode::Off => TIP_OFF,
        };
        let (normal, tangential) = force_arrows(contact, self.handedness, force_arrow_m_per_n, colors);
        log(rec, &self.normal_force, &normal)?;
        log(rec, &self.tangential_force, &tangential)?;
        let point = Points2D::new([view(contact.contact_point_in_world_m)])
            .with_radii([Radius::new_ui_points(TIP_CONTACT_RADIUS_UI)])
            .with_colors([rgb(colors.point)])
            .with_labels([format!("{} tip: {}", self.name, mode_name(contact_mode(contact)))]);
        log(rec, &self.contact_point, &point)?;
        self.f.log(rec, contact.normal_force_n)?;
        self.lambda.log(rec, contact.tangential_force_n)?;
        self.alpha.log(rec, contact.alpha_rad)?;
        self.friction_cone.log(rec, contact.friction_cone_ratio)?;
        self.mode.log(rec, mode_value(contact_mode(contact)))?;
        self.slip_velocity.log(rec, contact.slip_velocity_m_per_s)?;
        if let Some(v) = signal(gt, &self.f_d_signal) {
            self.f_d.log(rec, v)?;
        }
        if let Some(v) = signal(gt, &self.lambda_d_signal) {
            self.lambda_d.log(rec, v)?;
        }
        Ok(())
    }

    /// A link's contact: nothing until the link first touches; then its point and arrows while in
    /// contact (cleared when it stops), its mode at every step, its slip velocity and cone ratio
    /// while in contact.
    fn log_link_contact(
        &mut self,
        rec: &RecordingStream,
        contact: &ContactTruth,
        link: u32,
        force_arrow_m_per_n: f64,
    ) -> Result<(), ViewerError> {
        let mode = contact_mode(contact);
        let index = match self.link_contacts.iter().position(|l| l.link == link) {
            Some(index) => index,
            None if mode == ContactMode::Off => return Ok(()),
            None => {
                self.link_contacts
                    .push(LinkContactView::new(&self.name, link, link_color(self.color, link)));
                self.link_contacts.len() - 1
            }
        };
        let handedness = self.handedness;
        let link_view = &mut self.link_contacts[index];
        link_view.mode.log(rec, mode_value(mode))?;
        let colors = match mode {
            ContactMode::Off => {
                if link_view.drawn {
                    log(rec, &link_view.point, &Clear::recursive())?;
                    link_view.drawn = false;
                }
                return Ok(());
            }
            ContactMode::Stick => LINK_STICK,
            ContactMode::Slip => LINK_SLIP,
        };
        let point = Points2D::new([view(contact.contact_point_in_world_m)])
            .with_radii([Radius::new_ui_points(LINK_CONTACT_RADIUS_UI)])
            .with_colors([rgb(colors.point)])
            .with_labels([format!("{}: {}", link_view.label, mode_name(mode))]);
        log(rec, &link_view.point, &point)?;
        let (normal, tangential) = force_arrows(contact, handedness, force_arrow_m_per_n, colors);
        log(rec, &link_view.normal_force, &normal)?;
        log(rec, &link_view.tangential_force, &tangential)?;
        link_view.drawn = true;
        link_view.slip_velocity.log(rec, contact.slip_velocity_m_per_s)?;
        link_view.friction_cone.log(rec, contact.friction_cone_ratio)
    }
}

/// One link contact's entity paths and series.
struct LinkContactView {
    link: u32,
    /// `<finger> link <j>`.
    label: String,
    /// The contact point; its children are the force arrows.
    point: EntityPath,
    normal_force: EntityPath,
    tangential_force: EntityPath,
    mode: Series,
    slip_velocity: Series,
    friction_cone: Series,
    /// The scene entities hold the last contact (to be cleared when it ends).
    drawn: bool,
}

impl LinkContactView {
    fn new(finger: &str, link: u32, color: [u8; 3]) -> Self {
        let label = format!("{finger} link {link}");
        let point = format!("scene/link_contacts/{finger}/{link}");
        Self {
            link,
            normal_force: format!("{point}/normal_force").into(),
            tangential_force: format!("{point}/tangential_force").into(),
            point: point.into(),
            mode: Series::new(
                format!("series/contact_mode/{finger}/link_{link}"),
                format!("mode, {label} [0 off, 1 stick, 2 slip]"),
                color,
                1.5,
            ),
            slip_velocity: Series::new(
                format!("series/slip_velocity/{finger}/link_{link}"),
                format!("slip velocity, {label} [m/s]"),
                color,
                1.5,
            ),
            friction_cone: Series::new(
                format!("series/friction_cone/{finger}/link_{link}"),
                format!("|λ|/(μs·f), {label} [dimensionless]"),
                color,
                1.5,
            ),
            label,
            drawn: false,
        }
    }
}

/// The mode, `Off` whenever the contact is not in contact (whatever the mode field says).
fn contact_mode(contact: &ContactTruth) -> ContactMode {
    if contact.in_contact {
        contact.mode
    } else {
        ContactMode::Off
    }
}

/// The mode as a series value: 0 off, 1 stick, 2 slip.
fn mode_value(mode: ContactMode) -> f64 {
    match mode {
        ContactMode::Off => 0.0,
        ContactMode::Stick => 1.0,
        ContactMode::Slip => 2.0,
    }
}

fn mode_name(mode: ContactMode) -> &'static str {
    match mode {
        ContactMode::Off => "off",
        ContactMode::Stick => "stick",
        ContactMode::Slip => "slip",
    }
}

/// `f·n` and `λ·t` (`t = s·n⊥`) at the contact point, in the mode's colours; empty while not
/// in contact (and the tangential one while the handedness `s` is unknown).
fn force_arrows(
    contact: &ContactTruth,
    handedness: Option<f64>,
    force_arrow_m_per_n: f64,
    colors: ModeColors,
) -> (Arrows2D, Arrows2D) {
    let n = contact.normal_in_world;
    let tangent = handedness.map(|s| scale(s, [-n[1], n[0]]));
    let origin = view(contact.contact_point_in_world_m);
    let arrow = |vector: Option<[f64; 2]>, color| {
        let vector = vector.filter(|_| contact.in_contact);
        Arrows2D::from_vectors(vector.map(|v| view(scale(force_arrow_m_per_n, v))))
            .with_origins(vector.map(|_| origin))
            .with_radii([Radius::new_ui_points(LINE_RADIUS_UI)])
            .with_colors([rgb(color)])
    };
    (
        arrow(Some(scale(contact.normal_force_n, n)), colors.normal),
        arrow(tangent.map(|t| scale(contact.tangential_force_n, t)), colors.tangential),
    )
}
/// The object's outline in its own frame, and its entity paths.
struct ObjectOutline {
    strips_in_object_m: Vec<Vec<[f64; 2]>>,
    mark_length_m: f64,
    outline: EntityPath,
    mark: EntityPath,
}

impl ObjectOutline {
    fn new(geometry: &ObjectGeometry, face_half_length_m: f64) -> Self {
        let mut strips_in_object_m: Vec<Vec<[f64; 2]>> = geometry
            .radius_m
            .map(|r| {
                (0..=CIRCLE_SEGMENTS)
                    .map(|i| scale(r, angle_dir(2.0 * PI * i as f64 / CIRCLE_SEGMENTS as f64)))
                    .collect()
            })
            .into_iter()
            .collect();
        for face in &geometry.faces {
            let [nx, ny] = face.normal_in_object;
            let norm = nx.hypot(ny);
            if norm == 0.0 {
                continue;
            }
            let n = [nx / norm, ny / norm];
            let foot = scale(face.offset_m, n);
            let along = scale(face_half_length_m, [-n[1], n[0]]);
            strips_in_object_m.push(vec![add(foot, scale(-1.0, along)), add(foot, along)]);
        }
        Self {
            strips_in_object_m,
            mark_length_m: geometry.radius_m.unwrap_or(face_half_length_m),
            outline: "scene/object".into(),
            mark: "scene/object/mark".into(),
        }
    }
}

/// Handedness `s` of a finger (link `j` points along `β0 + s·(q_1 + … + q_j)`) from one state:
/// the angle from link `j−1` to link `j` is `s·q_j`. `chain` is the joints then the tip centre;
/// `q` the finger's joint angles. Uses the distal joint farthest from zero; `None` when all are
/// near zero (or beyond ±π), or when the geometry does not match `q`.
fn infer_handedness(chain: &[[f64; 2]], q: &[f64]) -> Option<f64> {
    if chain.len() != q.len() + 1 {
        return None;
    }
    let link_angle = |j: usize| (chain[j + 1][1] - chain[j][1]).atan2(chain[j + 1][0] - chain[j][0]);
    let j = (1..q.len()).max_by(|&a, &b| q[a].abs().total_cmp(&q[b].abs()))?;
    if !(HANDEDNESS_MIN_JOINT_RAD..PI - HANDEDNESS_MIN_JOINT_RAD).contains(&q[j].abs()) {
        return None;
    }
    let relative = wrap_angle(link_angle(j) - link_angle(j - 1));
    ((relative.abs() - q[j].abs()).abs() < HANDEDNESS_TOLERANCE_RAD).then_some((relative * q[j]).signum())
}

fn wrap_angle(a: f64) -> f64 {
    (a + PI).rem_euclid(2.0 * PI) - PI
}
/// The series colour of link `j`'s contact: the finger's hue, lighter for each link, so that
/// the links of one finger (and its tip) stay apart in one panel.
fn link_color(finger_color: [u8; 3], link: u32) -> [u8; 3] {
    let toward_white = 0.3 + 0.15 * f64::from(link % 4);
    finger_color.map(|c| (f64::from(c) + (255.0 - f64::from(c)) * toward_white).round() as u8)
}

fn signal(gt: &GroundTruth, name: &str) -> Option<f64> {
    gt.signals.iter().find(|(n, _)| n == name).map(|&(_, v)| v)
}

fn strips<S: IntoIterator<Item = [f32; 2]>>(strips: impl IntoIterator<Item = S>, color: [u8; 3]) -> LineStrips2D {
    LineStrips2D::new(strips.into_iter().map(|s| s.into_iter().collect::<Vec<_>>()))
        .with_radii([Radius::new_ui_points(LINE_RADIUS_UI)])
        .with_colors([rgb(color)])
}

/// World metres ⇒ the 2-D view's coordinates (`y` down on screen, so negated).
fn view(p: [f64; 2]) -> [f32; 2] {
    [p[0] as f32, -p[1] as f32]
}

fn add(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] + b[0], a[1] + b[1]]
}

fn scale(s: f64, v: [f64; 2]) -> [f64; 2] {
    [s * v[0], s * v[1]]
}

fn angle_dir(a: f64) -> [f64; 2] {
    [a.cos(), a.sin()]
}

fn rotate(angle_rad: f64, [x, y]: [f64; 2]) -> [f64; 2] {
    let (s, c) = angle_rad.sin_cos();
    [c * x - s * y, s * x + c * y]
}
