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
//! Series: `series/force/<name>/{f_n,predicted}` (the law's `predicted_normal_force_<i>_n`),
//! `series/friction_cone/<name>`, `series/eta/<name>/{u_f,v_f,u_o,v_o,psi}`,
//! `series/alpha_error/<signal>` (the law's `alpha_error_*`), `series/v_n/<i>/{v_n,v_n_d}`,
//! `series/energy/{kinetic,gravity,total}`, `series/residuals/{position,velocity,no_slip,no_spin}`.

use handsim_schemas::{Description, SpatialContactTruth, SpatialGroundTruth};
use rerun::blueprint::{Blueprint, Spatial3DView};
use rerun::{Arrows3D, EntityPath, FillMode, LineStrips3D, Points3D, Radius, RecordingStream};

use super::{
    decode_truth, layout, log, rgb, Scene, Series, ViewerError, FINGER_COLORS, JOINT_RADIUS_UI, LINE_RADIUS_UI,
    NORMAL_FORCE_COLOR, OBJECT_COLOR, TANGENTIAL_FORCE_COLOR,
};

const FRAME_COLORS: [[u8; 3]; 3] = [[214, 39, 40], [44, 160, 44], [31, 119, 180]];
const ETA_NAMES: [&str; 5] = ["u_f", "v_f", "u_o", "v_o", "psi"];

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
                        format!("f_N {name} [N]"),
                        color,
                        2.0,
                    ),
                    cone: Series::new(
                        format!("series/friction_cone/{name}"),
                        format!("cone ratio {name}"),
                        color,
                        2.0,
                    ),
                    eta: ETA_NAMES
                        .iter()
                        .enumerate()
                        .map(|(j, e)| {
                            let c = FINGER_COLORS[j % FINGER_COLORS.len()];
                            Series::new(format!("series/eta/{name}/{e}"), format!("{e} {name} [rad]"), c, 1.5)
                        })
                        .collect(),
                    name,
                }
            })
            .collect();
        let [c0, c1, c2, c3, ..] = FINGER_COLORS;
        Self {
            fingers,
            object_radius_m: description.object_geometry.radius_m.unwrap_or(0.0),
            object: "scene/object".into(),
            energy: [
                Series::new("series/energy/kinetic", "kinetic [J]", c0, 1.5),
                Series::new("series/energy/gravity", "gravity [J]", c1, 1.5),
                Series::new("series/energy/total", "total [J]", c3, 2.5),
            ],
            residuals: [
                Series::new("series/residuals/position", "max |δ| [m]", c0, 1.5),
                Series::new("series/residuals/velocity", "max |G·ν| row", c1, 1.5),
                Series::new("series/residuals/no_slip", "max |slip velocity| [m/s]", c2, 1.5),
                Series::new("series/residuals/no_spin", "max |spin velocity| [rad/s]", c3, 1.5),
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
        for ((signal, value), k) in gt.signals.iter().zip(0..) {
            let Some(path) = signal_series_path(signal) else {
                continue;
            };
            let at = match self.signals.iter().position(|(s, _)| s == signal) {
                Some(at) => at,
                None => {
                    let color = FINGER_COLORS[k % FINGER_COLORS.len()];
                    self.signals
                        .push((signal.clone(), Series::new(path, signal.clone(), color, 1.5)));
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
            series.log(rec, value)?;
        }
        Ok(())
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

/// Which law signals are plotted, and where: paper 002's regulated errors, its `v_N` tracking
/// and its predicted normal forces (beside the measured ones).
fn signal_series_path(signal: &str) -> Option<String> {
    if signal.starts_with("alpha_error_") {
        return Some(format!("series/alpha_error/{signal}"));
    }
    // `v_n_<i>_m_or_rad_per_s`, `v_n_d_<i>_m_or_rad_per_s`: the series is by component.
    let signal = signal.strip_suffix("_m_or_rad_per_s").unwrap_or(signal);
    if let Some(rest) = signal.strip_prefix("v_n_d_") {
        return Some(format!("series/v_n/{rest}/v_n_d"));
    }
    if let Some(rest) = signal.strip_prefix("v_n_") {
        return Some(format!("series/v_n/{rest}/v_n"));
    }
    signal
        .strip_prefix("predicted_normal_force_")
        .map(|rest| format!("series/force/predicted/{rest}"))
}

/// The 3-D run's blueprint: the 3-D scene and the events beside a grid of series.
impl Scene for SpatialScene {
    fn log(&mut self, rec: &RecordingStream, payload: &[u8], force_arrow_m_per_n: f64) -> Result<(), ViewerError> {
        let gt = decode_truth::<SpatialGroundTruth>(payload)?;
        self.log_truth(rec, &gt, force_arrow_m_per_n)
    }
}

pub(super) fn blueprint() -> Blueprint {
    layout(
        Spatial3DView::new("Scene").with_origin("scene").into(),
        &[
            ("Normal force f_N and the law's prediction [N]", "series/force"),
            ("Friction-cone ratio", "series/friction_cone"),
            ("Contact coordinates η [rad]", "series/eta"),
            ("Regulated contact-coordinate errors [rad]", "series/alpha_error"),
            ("v_N vs v_Nd", "series/v_n"),
            ("Energy [J]", "series/energy"),
            ("Constraint residuals", "series/residuals"),
            ("Lockstep round trip [µs]", "series/lockstep"),
        ],
    )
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
    fn the_law_signals_plotted_go_to_their_groups() {
        assert_eq!(
            signal_series_path("alpha_error_1u_rad").as_deref(),
            Some("series/alpha_error/alpha_error_1u_rad")
        );
        assert_eq!(
            signal_series_path("v_n_d_2_m_or_rad_per_s").as_deref(),
            Some("series/v_n/2/v_n_d")
        );
        assert_eq!(
            signal_series_path("v_n_2_m_or_rad_per_s").as_deref(),
            Some("series/v_n/2/v_n")
        );
        assert_eq!(
            signal_series_path("predicted_normal_force_1_n").as_deref(),
            Some("series/force/predicted/1_n")
        );
        assert_eq!(signal_series_path("u_f_1_n"), None);
        // y_f = n × x_f completes a right-handed frame.
        assert_eq!(cross([0.0, 0.0, 1.0], [1.0, 0.0, 0.0]), [0.0, 1.0, 0.0]);
    }
}
