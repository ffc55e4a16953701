//! The planar scene: ground truths of a planar plant ⇒ the 2-D scene and the series listed in
//! the [module doc of the viewer](super) (fingers, tips, object, force arrows, `θ̂`; forces, α,
//! object angle, energies, residuals).

use std::f64::consts::{FRAC_PI_2, PI};

use handsim_schemas::{ContactTruth, Description, GroundTruth, ObjectGeometry};
use rerun::blueprint::{Blueprint, Spatial2DView};
use rerun::{Arrows2D, EntityPath, LineStrips2D, Points2D, Radius, RecordingStream};

use super::{
    layout, log, rgb, Scene, Series, ViewerError, CIRCLE_SEGMENTS, FACE_LENGTH_TIP_RADII, FINGER_COLORS,
    HANDEDNESS_MIN_JOINT_RAD, HANDEDNESS_TOLERANCE_RAD, HEMISPHERE_SEGMENTS, JOINT_RADIUS_UI, LINE_RADIUS_UI,
    NORMAL_FORCE_COLOR, OBJECT_COLOR, TANGENTIAL_FORCE_COLOR,
};

const THETA_HAT_COLOR: [u8; 3] = [30, 30, 30];

/// What the planar scene draws, and its series.
pub(super) struct PlanarScene {
    fingers: Vec<FingerView>,
    object: ObjectOutline,
    theta_hat_line: EntityPath,
    theta: Series,
    theta_hat: Series,
    delta_theta_bar: Series,
    energy: [Series; 4],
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
        let [c0, c1, c2, c3, ..] = FINGER_COLORS;
        Self {
            fingers,
            object: ObjectOutline::new(
                &description.object_geometry,
                FACE_LENGTH_TIP_RADII / 2.0 * largest_tip_radius_m,
            ),
            theta_hat_line: "scene/theta_hat".into(),
            theta: Series::new("series/object/theta_cw", "θ (clockwise) [rad]", c0, 2.0),
            theta_hat: Series::new("series/object/theta_hat_cw", "θ̂ (clockwise) [rad]", c1, 2.0),
            delta_theta_bar: Series::new("series/object/delta_theta_bar_cw", "Δθ̄ = θ̂ − θ_d [rad]", c2, 1.0),
            energy: [
                Series::new("series/energy/kinetic", "kinetic [J]", c0, 1.5),
                Series::new("series/energy/gravity", "gravity [J]", c1, 1.5),
                Series::new("series/energy/elastic", "elastic [J]", c2, 1.5),
                Series::new("series/energy/total", "total [J]", c3, 2.5),
            ],
            residuals: [
                Series::new("series/residuals/position", "max |position constraint| [m]", c0, 1.5),
                Series::new("series/residuals/velocity", "max |constraint velocity| [m/s]", c1, 1.5),
                Series::new("series/residuals/no_slip", "max |slip velocity| [m/s]", c2, 1.5),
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
        for (series, value) in self
            .energy
            .iter_mut()
            .zip([e.kinetic_j, e.gravity_j, e.elastic_j, e.total_j])
        {
            series.log(rec, value)?;
        }
        let r = &gt.residuals;
        let residuals = [r.position_max_m, r.velocity_max_m_per_s, r.no_slip_max_m_per_s];
        for (series, value) in self.residuals.iter_mut().zip(residuals) {
            series.log(rec, value)?;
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
        let n = contact.normal_in_world;
        let tangent = finger.handedness.map(|s| scale(s, [-n[1], n[0]]));
        let origin = view(contact.contact_point_in_world_m);
        let arrow = |vector: Option<[f64; 2]>, color| {
            let vector = vector.filter(|_| contact.in_contact);
            Arrows2D::from_vectors(vector.map(|v| view(scale(force_arrow_m_per_n, v))))
                .with_origins(vector.map(|_| origin))
                .with_radii([Radius::new_ui_points(LINE_RADIUS_UI)])
                .with_colors([rgb(color)])
        };
        let normal = arrow(Some(scale(contact.normal_force_n, n)), NORMAL_FORCE_COLOR);
        let tangential = arrow(
            tangent.map(|t| scale(contact.tangential_force_n, t)),
            TANGENTIAL_FORCE_COLOR,
        );
        log(rec, &finger.normal_force, &normal)?;
        log(rec, &finger.tangential_force, &tangential)?;
        finger.f.log(rec, contact.normal_force_n)?;
        finger.lambda.log(rec, contact.tangential_force_n)?;
        finger.alpha.log(rec, contact.alpha_rad)?;
        finger.friction_cone.log(rec, contact.friction_cone_ratio)?;
        if let Some(v) = signal(gt, &finger.f_d_signal) {
            finger.f_d.log(rec, v)?;
        }
        if let Some(v) = signal(gt, &finger.lambda_d_signal) {
            finger.lambda_d.log(rec, v)?;
        }
        Ok(())
    }
}

impl Scene for PlanarScene {
    fn log(&mut self, rec: &RecordingStream, payload: &[u8], force_arrow_m_per_n: f64) -> Result<(), ViewerError> {
        let gt = super::decode_truth::<GroundTruth>(payload)?;
        self.log_truth(rec, &gt, force_arrow_m_per_n)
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
    f: Series,
    f_d: Series,
    lambda: Series,
    lambda_d: Series,
    alpha: Series,
    friction_cone: Series,
    f_d_signal: String,
    lambda_d_signal: String,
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
            f: Series::new(format!("series/force/{name}/f"), format!("f {name} [N]"), color, 2.0),
            f_d: Series::new(
                format!("series/force/{name}/f_d"),
                format!("f_d {name} [N]"),
                desired,
                1.0,
            ),
            lambda: Series::new(
                format!("series/tangential/{name}/lambda"),
                format!("λ {name} [N]"),
                color,
                2.0,
            ),
            lambda_d: Series::new(
                format!("series/tangential/{name}/lambda_d"),
                format!("λ_d {name} [N]"),
                desired,
                1.0,
            ),
            alpha: Series::new(format!("series/alpha/{name}"), format!("α {name} [rad]"), color, 2.0),
            friction_cone: Series::new(
                format!("series/friction_cone/{name}"),
                format!("|λ|/(μf) {name}"),
                color,
                2.0,
            ),
            f_d_signal: format!("f_d_{name}_n"),
            lambda_d_signal: format!("lambda_d_{name}_n"),
        }
    }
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
/// The planar blueprint: the 2-D scene beside the series.
pub(super) fn blueprint() -> Blueprint {
    layout(
        Spatial2DView::new("Scene (y up)").with_origin("scene").into(),
        &[
            ("Normal force f vs f_d [N]", "series/force"),
            ("Tangential force λ vs λ_d [N]", "series/tangential"),
            ("α [rad]", "series/alpha"),
            ("Object angle θ, θ̂, Δθ̄ (clockwise) [rad]", "series/object"),
            ("Energy [J]", "series/energy"),
            ("Constraint residuals", "series/residuals"),
            ("Friction-cone ratio |λ|/(μf)", "series/friction_cone"),
            ("Lockstep round trip [µs]", "series/lockstep"),
        ],
    )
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

/// Halfway to white: the colour of a desired value beside its measured one.
fn lighten(color: [u8; 3]) -> [u8; 3] {
    color.map(|c| c / 2 + 128)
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
