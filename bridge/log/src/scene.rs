//! The Foxglove copy's scene: `foxglove.SceneUpdate` messages (JSON, checked against Foxglove's
//! own JSON Schema, vendored in `bridge/log/foxglove/` from `@foxglove/schemas` 2.1.0) drawn
//! from what the log holds: the description (finger names, tip radii, object outline) and the
//! ground truths (joint and tip positions, object pose, contact points, normals and forces).
//!
//! Everything is in frame [`FRAME_ID`] (the world). A planar plant is drawn in the z = 0 plane,
//! its angles about z (counter-clockwise, the plant's convention); a 3-D plant as it is.
//! Entities, re-sent whole by every update (same ids, so each replaces the last):
//!
//! | id | primitives |
//! |---|---|
//! | `links` | a line strip per finger: its joints, base first, then the tip centre |
//! | `tips` | a sphere per finger at its tip centre, the tip's diameter, in the finger's colour |
//! | `object` | planar: the disc's outline (line loop) and the flat faces (segments [`FACE_LENGTH_TIP_RADII`] tip radii long, centred on the foot of the face normal); 3-D: the sphere; both with an orientation mark along the object's x axis |
//! | `forces` | an arrow per contact in contact at its contact point, [`FORCE_ARROW_M_PER_N`] metres per newton: planar, the normal force `f·n` of the tip (or link) on the object; 3-D, the whole contact force `f_N·n + f_x·x_f + f_y·(n × x_f)` |
//!
//! The planar tangential force is not drawn: its direction needs the finger's handedness, which
//! the log does not hold (the Rerun view infers it from the link angles).

use handsim_schemas::{Description, GroundTruth, SpatialGroundTruth};
use serde_json::{json, Value};

/// The scene's topic in the Foxglove copy.
pub const TOPIC: &str = "/scene";
/// Its schema: Foxglove's, as published.
pub const SCHEMA_NAME: &str = "foxglove.SceneUpdate";
pub const SCHEMA_JSON: &str = include_str!("../foxglove/SceneUpdate.json");
/// One update per this much simulation time (50 Hz: smooth playback, a small file).
pub const PERIOD_NS: u64 = 20_000_000;
pub const FRAME_ID: &str = "world";
/// Force-arrow scale: 2.5 N (paper 000's `f_d`) draws 25 mm, half a 50 mm disc radius.
pub const FORCE_ARROW_M_PER_N: f64 = 0.01;
/// Length of a drawn flat face, in tip radii (the largest tip radius of the hand).
pub const FACE_LENGTH_TIP_RADII: f64 = 3.0;
/// Links are drawn this many pixels wide whatever the zoom (the log holds no link widths).
const LINK_THICKNESS_PX: f64 = 4.0;
const DISC_SEGMENTS: usize = 72;
/// Arrows shorter than this are left out (no contact force to show).
const MIN_ARROW_M: f64 = 1e-6;

/// Finger colours (matplotlib's "tab10", as the plots).
const FINGER_RGB: [[f64; 3]; 6] = [
    [0.12, 0.47, 0.71],
    [0.84, 0.15, 0.16],
    [0.17, 0.63, 0.17],
    [1.0, 0.5, 0.05],
    [0.58, 0.4, 0.74],
    [0.09, 0.75, 0.81],
];
const LINK_RGBA: [f64; 4] = [0.3, 0.3, 0.3, 1.0];
const OBJECT_RGBA: [f64; 4] = [0.1, 0.1, 0.1, 1.0];
const SPHERE_RGBA: [f64; 4] = [0.6, 0.6, 0.6, 0.5];
const FORCE_RGBA: [f64; 4] = [0.85, 0.1, 0.5, 1.0];

/// One step of the hand in 3-D coordinates (planar: z = 0), whichever the plant's space.
#[derive(Debug, Clone, PartialEq)]
pub struct Hand {
    /// Per finger: its joints, base first, then the tip centre.
    pub fingers: Vec<Vec<[f64; 3]>>,
    pub object: Option<ObjectPose>,
    /// `(contact point, force of the finger on the object in N)`, contacts in contact only.
    pub forces: Vec<([f64; 3], [f64; 3])>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectPose {
    pub position_in_world_m: [f64; 3],
    /// Object frame to world, `[w, x, y, z]`.
    pub orientation_wxyz: [f64; 4],
}

fn planar(p: [f64; 2]) -> [f64; 3] {
    [p[0], p[1], 0.0]
}

/// The rotation by `angle_rad` about z.
fn about_z(angle_rad: f64) -> [f64; 4] {
    let half = angle_rad / 2.0;
    [half.cos(), 0.0, 0.0, half.sin()]
}

impl Hand {
    pub fn planar(truth: &GroundTruth) -> Self {
        Hand {
            fingers: truth
                .tips
                .iter()
                .map(|tip| {
                    let joints = tip.joints_in_world_m.iter().copied().map(planar);
                    joints.chain([planar(tip.tip_center_in_world_m)]).collect()
                })
                .collect(),
            object: truth.object.map(|o| ObjectPose {
                position_in_world_m: planar(o.position_m),
                orientation_wxyz: about_z(o.angle_rad),
            }),
            forces: truth
                .contacts
                .iter()
                .filter(|c| c.in_contact)
                .map(|c| {
                    let n = planar(c.normal_in_world);
                    (planar(c.contact_point_in_world_m), scale(n, c.normal_force_n))
                })
                .collect(),
        }
    }

    pub fn spatial(truth: &SpatialGroundTruth) -> Self {
        Hand {
            fingers: truth
                .tips
                .iter()
                .map(|tip| {
                    let mut points = tip.joints_in_world_m.clone();
                    points.push(tip.tip_center_in_world_m);
                    points
                })
                .collect(),
            object: Some(ObjectPose {
                position_in_world_m: truth.object.position_in_world_m,
                orientation_wxyz: truth.object.orientation_wxyz,
            }),
            forces: truth
                .contacts
                .iter()
                .map(|c| {
                    let (n, x) = (c.normal_in_world, c.contact_frame_x_in_world);
                    let y = cross(n, x);
                    let [f_x, f_y] = c.tangential_force_n;
                    let force = add(add(scale(n, c.normal_force_n), scale(x, f_x)), scale(y, f_y));
                    (c.contact_point_in_world_m, force)
                })
                .collect(),
        }
    }
}

/// The `foxglove.SceneUpdate` of `hand` at `timestamp_ns` (ns since the Unix epoch).
pub fn update(description: &Description, hand: &Hand, timestamp_ns: u64) -> Value {
    let stamp = time(timestamp_ns);
    let tip_radii: Vec<f64> = description.fingers.iter().map(|f| f.tip_radius_m).collect();
    let largest_tip_m = tip_radii.iter().copied().fold(0.0, f64::max);
    let colour = |i: usize| {
        let [r, g, b] = FINGER_RGB[i % FINGER_RGB.len()];
        [r, g, b, 1.0]
    };
    let links = hand
        .fingers
        .iter()
        .map(|points| line(0, identity(), points, LINK_RGBA))
        .collect::<Vec<_>>();
    let tips = hand
        .fingers
        .iter()
        .enumerate()
        .filter_map(|(i, points)| {
            let centre = *points.last()?;
            let diameter_m = 2.0 * tip_radii.get(i).copied().unwrap_or(largest_tip_m);
            Some(json!({
                "pose": pose(centre, [1.0, 0.0, 0.0, 0.0]),
                "size": vector([diameter_m; 3]),
                "color": color(colour(i)),
            }))
        })
        .collect::<Vec<_>>();
    let forces = hand
        .forces
        .iter()
        .filter_map(|&(point, force_n)| arrow(point, scale(force_n, FORCE_ARROW_M_PER_N), largest_tip_m))
        .collect::<Vec<_>>();
    let mut entities = vec![
        entity(&stamp, "links", json!({ "lines": links })),
        entity(&stamp, "tips", json!({ "spheres": tips })),
        entity(&stamp, "forces", json!({ "arrows": forces })),
    ];
    if let Some(object) = &hand.object {
        entities.push(entity(
            &stamp,
            "object",
            object_primitives(description, object, largest_tip_m),
        ));
    }
    json!({ "deletions": [], "entities": entities })
}

/// The object's outline in its own frame, placed by its pose.
fn object_primitives(description: &Description, object: &ObjectPose, largest_tip_m: f64) -> Value {
    let at = pose(object.position_in_world_m, object.orientation_wxyz);
    let geometry = &description.object_geometry;
    let face_half_m = FACE_LENGTH_TIP_RADII * largest_tip_m / 2.0;
    let mark_m = geometry.radius_m.unwrap_or(face_half_m);
    let mut lines = vec![line(0, at.clone(), &[[0.0; 3], [mark_m, 0.0, 0.0]], OBJECT_RGBA)];
    let mut spheres = Vec::new();
    match (description.space, geometry.radius_m) {
        (handsim_schemas::Space::Spatial, Some(r)) => spheres.push(json!({
            "pose": at.clone(),
            "size": vector([2.0 * r; 3]),
            "color": color(SPHERE_RGBA),
        })),
        (handsim_schemas::Space::Planar, Some(r)) => {
            let rim: Vec<[f64; 3]> = (0..DISC_SEGMENTS)
                .map(|i| {
                    let a = std::f64::consts::TAU * i as f64 / DISC_SEGMENTS as f64;
                    [r * a.cos(), r * a.sin(), 0.0]
                })
                .collect();
            // LINE_LOOP: the last point joins the first.
            lines.push(line(1, at.clone(), &rim, OBJECT_RGBA));
        }
        (_, None) => {}
    }
    let faces: Vec<[f64; 3]> = geometry
        .faces
        .iter()
        .flat_map(|face| {
            let [nx, ny] = face.normal_in_object;
            let foot = [nx * face.offset_m, ny * face.offset_m];
            // Along the face: the normal turned a quarter.
            let along = [-ny * face_half_m, nx * face_half_m];
            [
                [foot[0] - along[0], foot[1] - along[1], 0.0],
                [foot[0] + along[0], foot[1] + along[1], 0.0],
            ]
        })
        .collect();
    if !faces.is_empty() {
        // LINE_LIST: one segment per face.
        lines.push(line(2, at, &faces, OBJECT_RGBA));
    }
    json!({ "lines": lines, "spheres": spheres })
}

/// A scene entity: `primitives` holds the primitive lists it has, the others are empty.
fn entity(stamp: &Value, id: &str, primitives: Value) -> Value {
    let mut e = json!({
        "timestamp": stamp,
        "frame_id": FRAME_ID,
        "id": id,
        // Zero: until replaced by the next update of the same id.
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": false,
        "metadata": [],
        "arrows": [], "cubes": [], "spheres": [], "cylinders": [], "lines": [],
        "triangles": [], "texts": [], "models": [],
    });
    if let (Some(e), Value::Object(p)) = (e.as_object_mut(), primitives) {
        e.extend(p);
    }
    e
}

/// A line primitive of `kind` (0 strip, 1 loop, 2 list), in the frame of `at`.
fn line(kind: u8, at: Value, points: &[[f64; 3]], rgba: [f64; 4]) -> Value {
    json!({
        "type": kind,
        "pose": at,
        "thickness": LINK_THICKNESS_PX,
        "scale_invariant": true,
        "points": points.iter().map(|&p| vector(p)).collect::<Vec<_>>(),
        "color": color(rgba),
        "colors": [],
        "indices": [],
    })
}

/// An arrow from `start` along `vector_m` (Foxglove's arrows point along their pose's x axis),
/// or `None` for one too short to draw.
fn arrow(start: [f64; 3], vector_m: [f64; 3], largest_tip_m: f64) -> Option<Value> {
    let length_m = norm(vector_m);
    if length_m.is_nan() || length_m < MIN_ARROW_M {
        return None;
    }
    let head_m = (0.25 * length_m).min(largest_tip_m);
    Some(json!({
        "pose": pose(start, rotation_from_x(scale(vector_m, 1.0 / length_m))),
        "shaft_length": length_m - head_m,
        "shaft_diameter": 0.15 * largest_tip_m,
        "head_length": head_m,
        "head_diameter": 0.4 * largest_tip_m,
        "color": color(FORCE_RGBA),
    }))
}

/// The shortest rotation taking the x axis to the unit vector `d`, `[w, x, y, z]`.
fn rotation_from_x(d: [f64; 3]) -> [f64; 4] {
    // q = (1 + x·d, x × d) normalised; opposite to x, half a turn about z.
    let q = [1.0 + d[0], 0.0, -d[2], d[1]];
    let n = q.iter().map(|c| c * c).sum::<f64>().sqrt();
    if n < 1e-9 {
        [0.0, 0.0, 0.0, 1.0]
    } else {
        q.map(|c| c / n)
    }
}

fn identity() -> Value {
    pose([0.0; 3], [1.0, 0.0, 0.0, 0.0])
}

fn pose(position: [f64; 3], wxyz: [f64; 4]) -> Value {
    let [w, x, y, z] = wxyz;
    json!({ "position": vector(position), "orientation": {"x": x, "y": y, "z": z, "w": w} })
}

fn vector([x, y, z]: [f64; 3]) -> Value {
    json!({ "x": x, "y": y, "z": z })
}

fn color([r, g, b, a]: [f64; 4]) -> Value {
    json!({ "r": r, "g": g, "b": b, "a": a })
}

/// Foxglove's `time`: whole seconds and nanoseconds.
pub fn time(ns: u64) -> Value {
    json!({ "sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000 })
}

fn scale(v: [f64; 3], s: f64) -> [f64; 3] {
    v.map(|c| c * s)
}

fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn norm(v: [f64; 3]) -> f64 {
    v.iter().map(|c| c * c).sum::<f64>().sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Applies the quaternion `q` to `v` (v' = q v q*).
    fn rotate(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
        let [w, x, y, z] = q;
        let u = [x, y, z];
        let t = scale(cross(u, v), 2.0);
        add(add(v, scale(t, w)), cross(u, t))
    }

    #[test]
    fn an_arrow_points_along_its_vector() {
        for d in [
            [1.0, 0.0, 0.0],
            [-1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, -1.0],
            [0.6, -0.48, 0.64],
        ] {
            let x = rotate(rotation_from_x(d), [1.0, 0.0, 0.0]);
            assert!(norm(add(x, scale(d, -1.0))) < 1e-12, "{d:?} ⇒ {x:?}");
        }
        // A planar angle: the object's x axis turned counter-clockwise.
        let x = rotate(about_z(0.3), [1.0, 0.0, 0.0]);
        assert!(norm(add(x, [-(0.3f64).cos(), -(0.3f64).sin(), 0.0])) < 1e-12, "{x:?}");
    }

    #[test]
    fn the_spatial_contact_force_is_the_sum_of_its_frame_components() {
        let truth = SpatialGroundTruth {
            contacts: vec![handsim_schemas::SpatialContactTruth {
                normal_force_n: 2.0,
                tangential_force_n: [0.5, -1.0],
                normal_in_world: [0.0, 0.0, 1.0],
                contact_frame_x_in_world: [1.0, 0.0, 0.0],
                contact_point_in_world_m: [0.1, 0.2, 0.3],
                ..Default::default()
            }],
            ..Default::default()
        };
        // y_f = n × x_f = +y.
        assert_eq!(Hand::spatial(&truth).forces, [([0.1, 0.2, 0.3], [0.5, -1.0, 2.0])]);
    }
}
