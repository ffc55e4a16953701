//! Link collision geometry: signed gaps between a finger's links and the object's outline (a
//! disc, one flat face, a slab's strip) or another finger's links.
//!
//! A link is a capsule: the segment from joint `j` to joint `j + 1` (the last link ends at the
//! tip centre) swept by a radius `r` (`r = 0`: a bare segment). Pure geometry, no allocation:
//! these functions run at every evaluation of the dynamics.
//!
//! # Conventions
//!
//! * **Gap.** `gap_m` is signed: the distance between the capsule's surface and the object's
//!   when they are apart, and minus the penetration depth when they overlap, the depth being the
//!   shortest translation that separates them (exact for a disc and a face; for a strip, along
//!   its normal, the only direction it is bounded in). Every link–object function takes the
//!   capsule radius and subtracts it. [`segment_segment`] works on bare segments
//!   ([`SegmentPair::distance_m`] is between the axes) and [`finger_finger`] subtracts both radii.
//! * **Normal.** `normal_in_world` is a unit vector from the link into the object: translating
//!   the object by `−gap_m·normal` (or the link by `+gap_m·normal`) brings the surfaces to touch.
//! * **Points.** `point_on_segment_in_world` is on the link's axis, `along_m` its arc length from
//!   the first endpoint `a`, and `point_on_object_in_world = point_on_segment +
//!   (gap_m + capsule_radius_m)·normal` is the facing point of the object's boundary.
//! * **Face.** World line `{x : m·(x − p) = h}` with `m` the outward unit normal, `p` the
//!   object's reference point and `h` the offset; the body is behind it, `m·(x − p) ≤ h`.
//! * **Strip** (slab): `−h_left ≤ m·(x − p) ≤ h_right`, `m` the right face's outward normal (the
//!   left face's is `−m`), unbounded along `m⊥`.
//! * **Parallel.** A segment counts as parallel to a face or to another segment when the sine of
//!   their angle is at most [`PARALLEL_SINE`]; the reported point is then the middle of the
//!   segment (of the overlap, for two segments), where a resting link's contact is centred,
//!   instead of an endpoint picked by rounding. The gap so reported differs from the exact one by
//!   at most about `PARALLEL_SINE·length` (below a nanometre for links under a metre), and two
//!   such segments that cross at a smaller angle report that small distance, not a crossing.

use nalgebra::Vector2;

use crate::contact::ObjectState;
use crate::kinematics::{perp, FingerKinematics};
use crate::model::Object;

/// Sine of the angle below which a segment is treated as parallel to a face or to another
/// segment (well above rounding, far below any physical tilt).
pub const PARALLEL_SINE: f64 = 1e-9;

/// Where a capsule is nearest to (or deepest into) an object. Conventions: module docs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Proximity {
    /// Signed: surface-to-surface distance when apart, minus the penetration depth when overlapping.
    pub gap_m: f64,
    /// `gap_m` of the bare axis (capsule radius 0), bit for bit: a link's clearance, which the
    /// report needs beside its contact's gap.
    pub axis_gap_m: f64,
    /// Arc length from the segment's first endpoint `a` to `point_on_segment_in_world`.
    pub along_m: f64,
    /// The nearest (deepest) point of the link's axis.
    pub point_on_segment_in_world: Vector2<f64>,
    /// The point of the object's boundary facing it.
    pub point_on_object_in_world: Vector2<f64>,
    /// Unit, from the link into the object.
    pub normal_in_world: Vector2<f64>,
}

/// Closest points of two bare segments.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SegmentPair {
    /// Distance between the segments (0 when they share a point).
    pub distance_m: f64,
    /// Arc length from the first segment's first endpoint to `point_on_first_in_world`.
    pub along_first_m: f64,
    /// Arc length from the second segment's first endpoint to `point_on_second_in_world`.
    pub along_second_m: f64,
    pub point_on_first_in_world: Vector2<f64>,
    pub point_on_second_in_world: Vector2<f64>,
    /// Unit, from the first segment to the second. When they share a point: the first segment's
    /// unit normal turned toward the side of its line where the second reaches farther (pushing
    /// the second along it clears the shorter way); the second's `+90°` normal if the first is
    /// a point; `(1, 0)` if both are the same point.
    pub normal_in_world: Vector2<f64>,
    /// The segments share a point (they cross, touch or overlap): `distance_m = 0`.
    pub crossing: bool,
}

/// The bodies of two fingers nearest to each other. A finger's bodies are its links' capsules
/// (body `j` is link `j`) and its tip's sphere (body `dof`, a capsule of zero length at the tip's
/// centre).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyPair {
    /// Body of the first finger.
    pub body_a: usize,
    /// Body of the second finger.
    pub body_b: usize,
    /// `segments.distance_m` minus both radii (negative when overlapping).
    pub gap_m: f64,
    /// Closest points of the two axes (first = body of finger a), normal from a to b.
    pub segments: SegmentPair,
}

/// An object's boundary in world coordinates at one pose (decoupled from [`Object`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ObjectOutline {
    Disc {
        center_in_world: Vector2<f64>,
        radius_m: f64,
    },
    /// One flat face; the body is behind it (`normal·(x − reference) ≤ offset`).
    Face {
        reference_in_world: Vector2<f64>,
        /// Outward unit normal.
        normal_in_world: Vector2<f64>,
        offset_m: f64,
    },
    /// The strip `−left_offset ≤ right_normal·(x − reference) ≤ right_offset`.
    Strip {
        reference_in_world: Vector2<f64>,
        /// Outward unit normal of the right face (the left face's is its opposite).
        right_normal_in_world: Vector2<f64>,
        left_offset_m: f64,
        right_offset_m: f64,
    },
}

impl ObjectOutline {
    /// Model object and its pose ⇒ its outline in world (`None` without an object).
    pub fn from_model(object: &Object, state: &ObjectState) -> Option<Self> {
        let reference_in_world = state.position_in_world;
        Some(match *object {
            Object::None => return None,
            Object::Disc { radius_m, .. } => ObjectOutline::Disc {
                center_in_world: reference_in_world,
                radius_m,
            },
            Object::Pivoted { face, .. } => ObjectOutline::Face {
                reference_in_world,
                normal_in_world: rotated(state.angle_rad, face.normal_in_object),
                offset_m: face.offset_m,
            },
            Object::Slab {
                faces: [left, right], ..
            } => {
                // The model builds the two faces back to back; the strip form relies on it.
                debug_assert!((left.normal_in_object + right.normal_in_object).norm() < 1e-12);
                ObjectOutline::Strip {
                    reference_in_world,
                    right_normal_in_world: rotated(state.angle_rad, right.normal_in_object),
                    left_offset_m: left.offset_m,
                    right_offset_m: right.offset_m,
                }
            }
        })
    }

    /// Capsule `[a, b]` of radius `capsule_radius_m` ⇒ its proximity to this outline.
    pub fn capsule_proximity(&self, a: Vector2<f64>, b: Vector2<f64>, capsule_radius_m: f64) -> Proximity {
        match *self {
            ObjectOutline::Disc {
                center_in_world,
                radius_m,
            } => segment_disc(a, b, capsule_radius_m, center_in_world, radius_m),
            ObjectOutline::Face {
                reference_in_world,
                normal_in_world,
                offset_m,
            } => segment_face(a, b, capsule_radius_m, reference_in_world, normal_in_world, offset_m),
            ObjectOutline::Strip {
                reference_in_world,
                right_normal_in_world,
                left_offset_m,
                right_offset_m,
            } => segment_strip(
                a,
                b,
                capsule_radius_m,
                reference_in_world,
                right_normal_in_world,
                left_offset_m,
                right_offset_m,
            ),
        }
    }
}

/// Capsule `[a, b]` (radius `capsule_radius_m`), disc (centre, radius) ⇒ the capsule's proximity
/// to the disc, at the point of the segment closest to the centre.
///
/// A segment through the centre gets the normal `perp((b − a)/|b − a|)` (`(1, 0)` if `a = b`).
pub fn segment_disc(
    a: Vector2<f64>,
    b: Vector2<f64>,
    capsule_radius_m: f64,
    center_in_world: Vector2<f64>,
    disc_radius_m: f64,
) -> Proximity {
    let ab = b - a;
    let length_m = ab.norm();
    let t = clamped_parameter(a, ab, center_in_world);
    let point = a + t * ab;
    let to_center = center_in_world - point;
    let distance_m = to_center.norm();
    let normal = if distance_m > 0.0 {
        to_center / distance_m
    } else {
        // Every direction is as deep; the segment's normal keeps the point where it is.
        fallback_normal(ab, length_m)
    };
    let axis_gap_m = distance_m - disc_radius_m;
    Proximity {
        gap_m: axis_gap_m - capsule_radius_m,
        axis_gap_m,
        along_m: t * length_m,
        point_on_segment_in_world: point,
        point_on_object_in_world: center_in_world - disc_radius_m * normal,
        normal_in_world: normal,
    }
}

/// Capsule `[a, b]`, face (reference point, outward unit normal, offset) ⇒ the capsule's
/// proximity to the half-plane body behind the face, at the endpoint nearer the body.
///
/// The height above the face is linear along the segment, so the nearest (deepest) point is an
/// endpoint; a segment parallel to the face reports its middle (`along_m = |b − a|/2`).
pub fn segment_face(
    a: Vector2<f64>,
    b: Vector2<f64>,
    capsule_radius_m: f64,
    reference_in_world: Vector2<f64>,
    normal_in_world: Vector2<f64>,
    offset_m: f64,
) -> Proximity {
    let height_m = |x: Vector2<f64>| normal_in_world.dot(&(x - reference_in_world)) - offset_m;
    let (height_a_m, height_b_m) = (height_m(a), height_m(b));
    let length_m = (b - a).norm();
    let (along_m, point) = if (height_a_m - height_b_m).abs() <= PARALLEL_SINE * length_m {
        (0.5 * length_m, 0.5 * (a + b))
    } else if height_a_m < height_b_m {
        (0.0, a)
    } else {
        (length_m, b)
    };
    let height = height_m(point);
    Proximity {
        gap_m: height - capsule_radius_m,
        axis_gap_m: height,
        along_m,
        point_on_segment_in_world: point,
        point_on_object_in_world: point - height * normal_in_world,
        normal_in_world: -normal_in_world,
    }
}

/// Capsule `[a, b]`, strip (reference point, right face's outward unit normal, left and right
/// offsets) ⇒ the capsule's proximity to the strip: the better (larger gap) of its two faces.
///
/// The larger gap is the strip's separation along its normal in every case: outside, the nearer
/// face; overlapping, the face the capsule leaves by the shorter translation (penetration = the
/// smaller of the two depths). A segment crossing the whole strip therefore reports a depth
/// larger than the strip's width: that of the face it is pushed back through, at the endpoint
/// beyond the other face. Ties go to the right face.
pub fn segment_strip(
    a: Vector2<f64>,
    b: Vector2<f64>,
    capsule_radius_m: f64,
    reference_in_world: Vector2<f64>,
    right_normal_in_world: Vector2<f64>,
    left_offset_m: f64,
    right_offset_m: f64,
) -> Proximity {
    let right = segment_face(
        a,
        b,
        capsule_radius_m,
        reference_in_world,
        right_normal_in_world,
        right_offset_m,
    );
    let left = segment_face(
        a,
        b,
        capsule_radius_m,
        reference_in_world,
        -right_normal_in_world,
        left_offset_m,
    );
    // The bare axis picks its face by its own gaps (with a radius, rounding may tie them).
    let axis_gap_m = if left.axis_gap_m > right.axis_gap_m {
        left.axis_gap_m
    } else {
        right.axis_gap_m
    };
    Proximity {
        axis_gap_m,
        ..if left.gap_m > right.gap_m { left } else { right }
    }
}

/// Segments `[a1, b1]`, `[a2, b2]` ⇒ their closest points and distance (closed form).
///
/// Segments that share a point report it on both (`crossing`, distance 0, normal: see
/// [`SegmentPair::normal_in_world`]). Otherwise, in the plane, the closest pair has an endpoint
/// of one segment and its clamped projection on the other: the best of the four. Parallel
/// segments whose projections overlap report the middle of the overlap.
pub fn segment_segment(a1: Vector2<f64>, b1: Vector2<f64>, a2: Vector2<f64>, b2: Vector2<f64>) -> SegmentPair {
    let (d1, d2) = (b1 - a1, b2 - a2);
    let (length1_m, length2_m) = (d1.norm(), d2.norm());
    let r = a2 - a1;
    // Parallel (or one is a point): no crossing angle to intersect at.
    let parallel = cross(d1, d2).abs() <= PARALLEL_SINE * length1_m * length2_m;
    // Sides of each segment's endpoints about the other's line.
    let (side_a2, side_b2) = (cross(d1, a2 - a1), cross(d1, b2 - a1));
    let (side_a1, side_b1) = (cross(d2, a1 - a2), cross(d2, b1 - a2));
    // Not parallel, and each segment's endpoints on both sides of (or on) the other's line.
    let intersect = !parallel && straddles(side_a2, side_b2) && straddles(side_a1, side_b1);
    let (s, t) = if intersect {
        // s = side_a1/(side_a1 − side_b1): opposite signs, so no cancellation and s ∈ [0, 1];
        // the point on the second is that of the first projected on it, so the two agree to
        // rounding even at a small crossing angle.
        let s = ratio(side_a1, side_b1);
        (s, clamped_parameter(a2, d2, a1 + s * d1))
    } else {
        let candidates = [
            (0.0, clamped_parameter(a2, d2, a1)),
            (1.0, clamped_parameter(a2, d2, b1)),
            (clamped_parameter(a1, d1, a2), 0.0),
            (clamped_parameter(a1, d1, b2), 1.0),
        ];
        let squared = |(s, t): (f64, f64)| (a2 + t * d2 - a1 - s * d1).norm_squared();
        let mut best = candidates[0];
        for &c in &candidates[1..] {
            if squared(c) < squared(best) {
                best = c;
            }
        }
        if parallel && length1_m > 0.0 && length2_m > 0.0 {
            // The middle of the overlap, if the projections overlap.
            let norm1 = d1.norm_squared();
            let (sa, sb) = (r.dot(&d1) / norm1, (b2 - a1).dot(&d1) / norm1);
            let (low, high) = (sa.min(sb).max(0.0), sa.max(sb).min(1.0));
            if low <= high {
                let s = 0.5 * (low + high);
                best = (s, clamped_parameter(a2, d2, a1 + s * d1));
            }
        }
        best
    };
    let (point1, point2) = (a1 + s * d1, a2 + t * d2);
    let difference = point2 - point1;
    let distance_m = if intersect { 0.0 } else { difference.norm() };
    let crossing = distance_m == 0.0;
    let normal = if crossing {
        if length1_m > 0.0 {
            // side/|d1| is the signed offset from the first segment's line along `n`.
            let n = perp(d1 / length1_m);
            if side_a2 + side_b2 >= 0.0 {
                n
            } else {
                -n
            }
        } else {
            fallback_normal(d2, length2_m)
        }
    } else {
        difference / distance_m
    };
    SegmentPair {
        distance_m,
        along_first_m: s * length1_m,
        along_second_m: t * length2_m,
        point_on_first_in_world: point1,
        point_on_second_in_world: point2,
        normal_in_world: normal,
        crossing,
    }
}

/// Finger kinematics, link index `j` ⇒ the link's axis `(joint j, joint j + 1 or the tip centre)`.
pub fn link_segment_in_world(kin: &FingerKinematics, link: usize) -> (Vector2<f64>, Vector2<f64>) {
    let end = kin
        .joint_in_world
        .get(link + 1)
        .copied()
        .unwrap_or(kin.tip_center_in_world);
    (kin.joint_in_world[link], end)
}

/// Finger kinematics, one capsule radius per link, object outline ⇒ the link with the smallest
/// gap (the most proximal on ties) and its proximity.
///
/// # Panics
/// If `link_radii_m` does not have one entry per link.
pub fn finger_object(kin: &FingerKinematics, link_radii_m: &[f64], outline: &ObjectOutline) -> (usize, Proximity) {
    assert_eq!(
        link_radii_m.len(),
        kin.joint_in_world.len(),
        "one capsule radius per link"
    );
    let proximity = |j: usize| {
        let (a, b) = link_segment_in_world(kin, j);
        outline.capsule_proximity(a, b, link_radii_m[j])
    };
    let mut best = (0, proximity(0));
    for j in 1..link_radii_m.len() {
        let candidate = proximity(j);
        if candidate.gap_m < best.1.gap_m {
            best = (j, candidate);
        }
    }
    best
}

/// Finger kinematics, body `j` ⇒ its axis: link `j`'s, or the tip's centre twice for the tip
/// (body `dof`).
pub fn body_segment_in_world(kin: &FingerKinematics, body: usize) -> (Vector2<f64>, Vector2<f64>) {
    if body == kin.joint_in_world.len() {
        (kin.tip_center_in_world, kin.tip_center_in_world)
    } else {
        link_segment_in_world(kin, body)
    }
}

/// One body of a finger at one pose, for the nearest-pair search: its axis, its radius and a
/// bounding circle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Body {
    /// Axis `[a, b]` (`a = b` for the tip's sphere).
    pub a_in_world: Vector2<f64>,
    pub b_in_world: Vector2<f64>,
    pub radius_m: f64,
    /// Middle of the axis: the bounding circle's centre.
    pub center_in_world: Vector2<f64>,
    /// Half the axis length plus the radius: every point of the body is within it of the centre.
    pub reach_m: f64,
}

/// A finger's bodies at one pose (links' capsules, then the tip's sphere; see [`BodyPair`]), with
/// their bounding circles: filled once per evaluation, used against every other finger.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FingerBodies {
    bodies: Vec<Body>,
    /// At least the largest `|coordinate|` of a body's axis: the scale of the rounding in its
    /// distances.
    scale_m: f64,
}

impl FingerBodies {
    /// Finger kinematics and its bodies' radii (one per link, then the tip's) ⇒ the bodies
    /// (allocates only when the number of bodies changes).
    ///
    /// # Panics
    /// If `body_radii_m` does not have one entry per link and one for the tip.
    pub fn update(&mut self, kin: &FingerKinematics, body_radii_m: &[f64]) {
        assert_eq!(
            body_radii_m.len(),
            kin.joint_in_world.len() + 1,
            "one radius per link and the tip's"
        );
        let zero = Vector2::zeros();
        let empty = Body {
            a_in_world: zero,
            b_in_world: zero,
            radius_m: 0.0,
            center_in_world: zero,
            reach_m: 0.0,
        };
        self.bodies.resize(body_radii_m.len(), empty);
        // The chain starts at the base and no body is longer than twice its reach.
        let base = kin.joint_in_world.first().copied().unwrap_or(kin.tip_center_in_world);
        let mut scale_m = base.x.abs() + base.y.abs();
        for (j, (body, &radius_m)) in self.bodies.iter_mut().zip(body_radii_m).enumerate() {
            let (a, b) = body_segment_in_world(kin, j);
            *body = Body {
                a_in_world: a,
                b_in_world: b,
                radius_m,
                center_in_world: 0.5 * (a + b),
                reach_m: 0.5 * (b - a).norm() + radius_m,
            };
            scale_m += 2.0 * body.reach_m;
        }
        self.scale_m = scale_m;
    }

    /// The bodies of `kin` (allocates; for tests and one-off queries).
    pub fn at(kin: &FingerKinematics, body_radii_m: &[f64]) -> Self {
        let mut bodies = Self::default();
        bodies.update(kin, body_radii_m);
        bodies
    }

    pub fn bodies(&self) -> &[Body] {
        &self.bodies
    }

    /// The tip's body index (the last).
    pub fn tip(&self) -> usize {
        self.bodies.len().saturating_sub(1)
    }
}

/// Margin of the broad phase's lower bound, relative to the coordinates' scale: far above the
/// rounding of a distance between points of that size (≈ 1e-15 relative), far below any gap
/// that matters.
const BROAD_PHASE_MARGIN: f64 = 1e-12;

/// Two fingers' bodies ⇒ the pair of bodies with the smallest gap (axis distance minus both
/// radii; the first pair in order, body of `a` then body of `b`, on ties): the same pair, bit
/// for bit, as computing every pair's [`segment_segment`] in order.
///
/// Broad phase: the pair `seed` (the nearest at the previous evaluation, say) is computed first;
/// every other pair whose bounding circles are farther apart than the best gap so far, by more
/// than the rounding margin, cannot have a gap as small and is skipped with one squared
/// distance. An out-of-range `seed` is replaced by the two tips.
///
/// # Panics
/// If a finger has no bodies.
pub fn finger_finger(a: &FingerBodies, b: &FingerBodies, seed: (usize, usize)) -> BodyPair {
    let (bodies_a, bodies_b) = (a.bodies(), b.bodies());
    assert!(!bodies_a.is_empty() && !bodies_b.is_empty(), "a finger has bodies");
    let exact = |i: usize, j: usize| {
        let (p, q) = (&bodies_a[i], &bodies_b[j]);
        let segments = segment_segment(p.a_in_world, p.b_in_world, q.a_in_world, q.b_in_world);
        BodyPair {
            body_a: i,
            body_b: j,
            gap_m: segments.distance_m - p.radius_m - q.radius_m,
            segments,
        }
    };
    let seed = if seed.0 < bodies_a.len() && seed.1 < bodies_b.len() {
        seed
    } else {
        (a.tip(), b.tip())
    };
    let mut best = exact(seed.0, seed.1);
    let margin_m = BROAD_PHASE_MARGIN * (a.scale_m + b.scale_m);
    for (i, p) in bodies_a.iter().enumerate() {
        for (j, q) in bodies_b.iter().enumerate() {
            if (i, j) == seed {
                continue;
            }
            // gap ≥ |c_a − c_b| − reach_a − reach_b: skip unless that bound can reach the best.
            let reach_m = best.gap_m + p.reach_m + q.reach_m + margin_m;
            if reach_m < 0.0 || (p.center_in_world - q.center_in_world).norm_squared() > reach_m * reach_m {
                continue;
            }
            let candidate = exact(i, j);
            if candidate.gap_m < best.gap_m || (candidate.gap_m == best.gap_m && (i, j) < (best.body_a, best.body_b)) {
                best = candidate;
            }
        }
    }
    best
}

/// Finger kinematics, its bodies' radii ⇒ an axis-aligned box around all its bodies: the
/// extremes of its joints and tip centre (every axis lies in their hull), widened by its
/// largest radius.
fn finger_box(kin: &FingerKinematics, body_radii_m: &[f64]) -> (Vector2<f64>, Vector2<f64>) {
    let tip = kin.tip_center_in_world;
    let (mut low, mut high) = (tip, tip);
    // Plain comparisons (a NaN joint is left out; its exact gap would be NaN, no force either).
    for p in &kin.joint_in_world {
        if p.x < low.x {
            low.x = p.x;
        }
        if p.x > high.x {
            high.x = p.x;
        }
        if p.y < low.y {
            low.y = p.y;
        }
        if p.y > high.y {
            high.y = p.y;
        }
    }
    let radius_m = body_radii_m.iter().copied().fold(0.0, f64::max);
    (low.add_scalar(-radius_m), high.add_scalar(radius_m))
}

/// Two fingers' kinematics and bodies' radii (each link's, then the tip's) ⇒ whether some pair
/// of their bodies may overlap: false only when boxes around all of each finger's bodies are
/// apart by more than [`finger_finger`]'s rounding margin, so that every gap it would compute
/// is positive. Decided without building the bodies (the common case: fingers on both sides
/// of an object).
pub fn fingers_may_touch(
    kin_a: &FingerKinematics,
    radii_a_m: &[f64],
    kin_b: &FingerKinematics,
    radii_b_m: &[f64],
) -> bool {
    let ((low_a, high_a), (low_b, high_b)) = (finger_box(kin_a, radii_a_m), finger_box(kin_b, radii_b_m));
    let scale_m = [low_a, high_a, low_b, high_b].iter().fold(0.0, |m, v| v.amax().max(m));
    let margin_m = BROAD_PHASE_MARGIN * scale_m;
    let apart = low_b.x - high_a.x > margin_m
        || low_a.x - high_b.x > margin_m
        || low_b.y - high_a.y > margin_m
        || low_a.y - high_b.y > margin_m;
    !apart
}

/// `u, v` ⇒ `u × v = u_x·v_y − u_y·v_x`.
fn cross(u: Vector2<f64>, v: Vector2<f64>) -> f64 {
    u.x * v.y - u.y * v.x
}

/// Two orientations ⇒ whether they are on both sides of 0 (or one is 0).
fn straddles(u: f64, v: f64) -> bool {
    (u <= 0.0 && v >= 0.0) || (u >= 0.0 && v <= 0.0)
}

/// Orientations `u`, `v` of opposite signs ⇒ `u/(u − v) ∈ [0, 1]`, where the sides cross.
fn ratio(u: f64, v: f64) -> f64 {
    let total = u - v;
    if total != 0.0 {
        (u / total).clamp(0.0, 1.0)
    } else {
        0.0
    }
}

/// Segment `a + t·ab`, point `x` ⇒ the `t ∈ [0, 1]` of the closest point (0 if `ab = 0`).
fn clamped_parameter(a: Vector2<f64>, ab: Vector2<f64>, x: Vector2<f64>) -> f64 {
    let norm_squared = ab.norm_squared();
    if norm_squared > 0.0 {
        ((x - a).dot(&ab) / norm_squared).clamp(0.0, 1.0)
    } else {
        0.0
    }
}

/// Segment direction `ab` and length ⇒ `perp(ab/|ab|)`, or `(1, 0)` for a point.
fn fallback_normal(ab: Vector2<f64>, length_m: f64) -> Vector2<f64> {
    if length_m > 0.0 {
        perp(ab / length_m)
    } else {
        Vector2::x()
    }
}

/// Angle `θ`, vector `v` ⇒ `R(θ)·v`.
fn rotated(angle_rad: f64, v: Vector2<f64>) -> Vector2<f64> {
    let (s, c) = angle_rad.sin_cos();
    Vector2::new(c * v.x - s * v.y, s * v.x + c * v.y)
}

#[cfg(test)]
mod tests {
    use super::*;

    const EPS: f64 = 1e-15;

    fn v(x: f64, y: f64) -> Vector2<f64> {
        Vector2::new(x, y)
    }

    fn close(u: Vector2<f64>, w: Vector2<f64>) -> bool {
        (u - w).norm() <= 1e-14
    }

    #[test]
    fn disc_interior_closest_point() {
        let p = segment_disc(v(-1.0, 0.0), v(1.0, 0.0), 0.1, v(0.25, 2.0), 0.5);
        assert!((p.gap_m - (2.0 - 0.5 - 0.1)).abs() < EPS);
        assert!((p.along_m - 1.25).abs() < EPS);
        assert!(close(p.point_on_segment_in_world, v(0.25, 0.0)));
        assert!(close(p.point_on_object_in_world, v(0.25, 1.5)));
        assert!(close(p.normal_in_world, v(0.0, 1.0)));
    }

    #[test]
    fn disc_endpoint_closest_point() {
        // Centre beyond b: b is closest, the normal is along the segment.
        let p = segment_disc(v(0.0, 0.0), v(1.0, 0.0), 0.0, v(3.0, 0.0), 1.0);
        assert!((p.gap_m - 1.0).abs() < EPS);
        assert!((p.along_m - 1.0).abs() < EPS);
        assert!(close(p.point_on_segment_in_world, v(1.0, 0.0)));
        assert!(close(p.point_on_object_in_world, v(2.0, 0.0)));
        assert!(close(p.normal_in_world, v(1.0, 0.0)));
        // Centre behind a.
        let p = segment_disc(v(0.0, 0.0), v(1.0, 0.0), 0.0, v(-1.0, -1.0), 0.5);
        assert_eq!(p.along_m, 0.0);
        assert!((p.gap_m - (2f64.sqrt() - 0.5)).abs() < EPS);
    }

    #[test]
    fn disc_penetrated_keeps_normal_toward_centre() {
        let p = segment_disc(v(-1.0, 0.0), v(1.0, 0.0), 0.05, v(0.0, 0.2), 0.5);
        assert!((p.gap_m - (0.2 - 0.5 - 0.05)).abs() < EPS);
        assert!(close(p.normal_in_world, v(0.0, 1.0)));
        // point_on_object = point_on_segment + (gap + r)·n, on the far side of the centre here.
        assert!(close(p.point_on_object_in_world, v(0.0, -0.3)));
    }

    #[test]
    fn segment_through_disc_centre() {
        let p = segment_disc(v(-1.0, -1.0), v(1.0, 1.0), 0.1, v(0.0, 0.0), 0.5);
        assert!((p.gap_m + 0.6).abs() < EPS);
        assert!((p.along_m - 2f64.sqrt()).abs() < 1e-14);
        assert!(close(p.point_on_segment_in_world, v(0.0, 0.0)));
        let s = 0.5f64.sqrt();
        assert!(close(p.normal_in_world, v(-s, s)));
        assert!(close(p.point_on_object_in_world, v(0.5 * s, -0.5 * s)));
    }

    #[test]
    fn degenerate_segment_on_disc() {
        let p = segment_disc(v(1.0, 1.0), v(1.0, 1.0), 0.0, v(1.0, 3.0), 1.0);
        assert_eq!(p.along_m, 0.0);
        assert!((p.gap_m - 1.0).abs() < EPS);
        assert!(close(p.normal_in_world, v(0.0, 1.0)));
        // A point at the centre: the documented (1, 0).
        let p = segment_disc(v(1.0, 3.0), v(1.0, 3.0), 0.0, v(1.0, 3.0), 1.0);
        assert_eq!(p.normal_in_world, v(1.0, 0.0));
        assert_eq!(p.gap_m, -1.0);
        assert!(close(p.point_on_object_in_world, v(0.0, 3.0)));
    }

    #[test]
    fn face_deepest_endpoint() {
        // Face y = 1 (normal +y, reference at the origin): body below.
        let (p0, m) = (v(0.0, 0.0), v(0.0, 1.0));
        let p = segment_face(v(0.0, 3.0), v(2.0, 1.5), 0.25, p0, m, 1.0);
        assert!((p.gap_m - 0.25).abs() < EPS);
        assert!((p.along_m - (4.0f64 + 2.25).sqrt()).abs() < 1e-14);
        assert!(close(p.point_on_segment_in_world, v(2.0, 1.5)));
        assert!(close(p.point_on_object_in_world, v(2.0, 1.0)));
        assert!(close(p.normal_in_world, v(0.0, -1.0)));
        // Crossing the face: the endpoint inside, negative gap.
        let p = segment_face(v(0.0, 0.5), v(2.0, 1.5), 0.0, p0, m, 1.0);
        assert!((p.gap_m + 0.5).abs() < EPS);
        assert_eq!(p.along_m, 0.0);
        assert!(close(p.point_on_object_in_world, v(0.0, 1.0)));
    }

    #[test]
    fn face_parallel_reports_middle() {
        let angle = 0.7f64;
        let m = v(angle.cos(), angle.sin());
        let (a, b) = (1.3 * m + 0.4 * perp(m), 1.3 * m - 2.0 * perp(m));
        let p = segment_face(a, b, 0.1, v(0.0, 0.0), m, 1.0);
        assert!((p.gap_m - 0.2).abs() < 1e-14);
        assert!((p.along_m - 1.2).abs() < 1e-14);
        assert!(close(p.point_on_segment_in_world, 0.5 * (a + b)));
        // Degenerate segment: the point itself.
        let p = segment_face(a, a, 0.0, v(0.0, 0.0), m, 1.0);
        assert_eq!(p.along_m, 0.0);
        assert!(close(p.point_on_segment_in_world, a));
    }

    #[test]
    fn strip_outside_inside_and_across() {
        // Strip −1 ≤ x ≤ 2 about reference (0, 0).
        let strip = |a, b, r| segment_strip(a, b, r, v(0.0, 0.0), v(1.0, 0.0), 1.0, 2.0);
        // Outside right: the right face.
        let p = strip(v(3.0, 0.0), v(5.0, 1.0), 0.5);
        assert!((p.gap_m - 0.5).abs() < EPS);
        assert!(close(p.normal_in_world, v(-1.0, 0.0)));
        // Outside left.
        let p = strip(v(-4.0, 0.0), v(-1.5, 1.0), 0.0);
        assert!((p.gap_m - 0.5).abs() < EPS);
        assert!(close(p.normal_in_world, v(1.0, 0.0)));
        assert!(close(p.point_on_object_in_world, v(-1.0, 1.0)));
        // Inside, x ∈ [−0.7, −0.2]: leaving through the left face takes 0.8, the right 2.7.
        let p = strip(v(-0.7, 0.0), v(-0.2, 3.0), 0.0);
        assert!((p.gap_m + 0.8).abs() < EPS, "{}", p.gap_m);
        assert!(close(p.normal_in_world, v(1.0, 0.0)));
        assert!(close(p.point_on_segment_in_world, v(-0.2, 3.0)));
        // Across the whole strip, x ∈ [−1.5, 3]: pushing left needs 3 + 1, right 2 + 1.5.
        let p = strip(v(-1.5, 0.0), v(3.0, 0.0), 0.1);
        assert!((p.gap_m + 3.6).abs() < EPS);
        assert!(close(p.normal_in_world, v(-1.0, 0.0)));
        assert!(close(p.point_on_segment_in_world, v(-1.5, 0.0)));
        assert!(close(p.point_on_object_in_world, v(2.0, 0.0)));
        // Parallel inside: the middle.
        let p = strip(v(1.5, -1.0), v(1.5, 3.0), 0.0);
        assert!((p.gap_m + 0.5).abs() < EPS);
        assert!((p.along_m - 2.0).abs() < EPS);
    }

    #[test]
    fn segments_crossing() {
        let s = segment_segment(v(-1.0, 0.0), v(1.0, 0.0), v(0.5, -1.0), v(0.5, 3.0));
        assert!(s.crossing);
        assert_eq!(s.distance_m, 0.0);
        assert!((s.along_first_m - 1.5).abs() < EPS);
        assert!((s.along_second_m - 1.0).abs() < EPS);
        assert!(close(s.point_on_first_in_world, v(0.5, 0.0)));
        assert!(close(s.point_on_second_in_world, v(0.5, 0.0)));
        // The second reaches farther above the first: +perp of the first.
        assert!(close(s.normal_in_world, v(0.0, 1.0)));
        let s = segment_segment(v(-1.0, 0.0), v(1.0, 0.0), v(0.5, -3.0), v(0.5, 1.0));
        assert!(close(s.normal_in_world, v(0.0, -1.0)));
    }

    #[test]
    fn segments_touching_and_disjoint() {
        // T: the second's endpoint on the first.
        let s = segment_segment(v(0.0, 0.0), v(2.0, 0.0), v(1.0, 0.0), v(1.0, -2.0));
        assert!(s.crossing);
        assert!(close(s.normal_in_world, v(0.0, -1.0)));
        // Endpoint to interior.
        let s = segment_segment(v(0.0, 0.0), v(2.0, 0.0), v(1.0, 0.5), v(3.0, 2.0));
        assert!(!s.crossing);
        assert!((s.distance_m - 0.5).abs() < EPS);
        assert!(close(s.normal_in_world, v(0.0, 1.0)));
        assert!((s.along_first_m - 1.0).abs() < EPS);
        assert_eq!(s.along_second_m, 0.0);
        // Endpoint to endpoint.
        let s = segment_segment(v(0.0, 0.0), v(1.0, 0.0), v(2.0, 1.0), v(3.0, 3.0));
        assert!((s.distance_m - 2f64.sqrt()).abs() < EPS);
        assert!((s.along_first_m - 1.0).abs() < EPS);
        assert_eq!(s.along_second_m, 0.0);
    }

    #[test]
    fn segments_parallel() {
        // Overlap x ∈ [1, 2]: its middle.
        let s = segment_segment(v(0.0, 0.0), v(2.0, 0.0), v(3.0, 1.0), v(1.0, 1.0));
        assert!(!s.crossing);
        assert!((s.distance_m - 1.0).abs() < EPS);
        assert!(close(s.point_on_first_in_world, v(1.5, 0.0)));
        assert!(close(s.point_on_second_in_world, v(1.5, 1.0)));
        assert!((s.along_second_m - 1.5).abs() < EPS);
        assert!(close(s.normal_in_world, v(0.0, 1.0)));
        // Disjoint along the line: nearest endpoints.
        let s = segment_segment(v(0.0, 0.0), v(1.0, 0.0), v(2.0, 1.0), v(4.0, 1.0));
        assert!((s.distance_m - 2f64.sqrt()).abs() < EPS);
        assert!(close(s.point_on_first_in_world, v(1.0, 0.0)));
        assert!(close(s.point_on_second_in_world, v(2.0, 1.0)));
        // Collinear overlap: sharing points.
        let s = segment_segment(v(0.0, 0.0), v(2.0, 0.0), v(1.0, 0.0), v(3.0, 0.0));
        assert!(s.crossing);
        assert_eq!(s.distance_m, 0.0);
        assert!(close(s.point_on_first_in_world, v(1.5, 0.0)));
    }

    #[test]
    fn segments_degenerate() {
        let s = segment_segment(v(1.0, 1.0), v(1.0, 1.0), v(0.0, 0.0), v(4.0, 0.0));
        assert!((s.distance_m - 1.0).abs() < EPS);
        assert!(close(s.normal_in_world, v(0.0, -1.0)));
        assert!((s.along_second_m - 1.0).abs() < EPS);
        let s = segment_segment(v(1.0, 1.0), v(1.0, 1.0), v(4.0, 5.0), v(4.0, 5.0));
        assert!((s.distance_m - 5.0).abs() < EPS);
        assert!(close(s.normal_in_world, v(0.6, 0.8)));
        // A point on the second segment, and two equal points.
        let s = segment_segment(v(1.0, 0.0), v(1.0, 0.0), v(0.0, 0.0), v(4.0, 0.0));
        assert!(s.crossing);
        assert!(close(s.normal_in_world, v(0.0, 1.0)));
        let s = segment_segment(v(1.0, 0.0), v(1.0, 0.0), v(1.0, 0.0), v(1.0, 0.0));
        assert!(s.crossing);
        assert_eq!(s.normal_in_world, v(1.0, 0.0));
    }

    #[test]
    fn outline_from_model_rotates_faces() {
        use crate::model::Face;
        let state = ObjectState {
            position_in_world: v(1.0, 2.0),
            angle_rad: std::f64::consts::FRAC_PI_2,
            ..Default::default()
        };
        let face = |normal_in_object, offset_m| Face {
            normal_in_object,
            offset_m,
        };
        let slab = Object::Slab {
            mass_kg: 1.0,
            inertia_kgm2: 1.0,
            faces: [face(v(-1.0, 0.0), 0.1), face(v(1.0, 0.0), 0.2)],
        };
        let Some(ObjectOutline::Strip {
            reference_in_world,
            right_normal_in_world,
            left_offset_m,
            right_offset_m,
        }) = ObjectOutline::from_model(&slab, &state)
        else {
            panic!("a slab is a strip")
        };
        assert_eq!(
            (reference_in_world, left_offset_m, right_offset_m),
            (v(1.0, 2.0), 0.1, 0.2)
        );
        assert!(close(right_normal_in_world, v(0.0, 1.0)));
        let pivoted = Object::Pivoted {
            pivot_in_world: v(1.0, 2.0),
            inertia_kgm2: 1.0,
            face: face(v(0.0, 1.0), 0.3),
        };
        let Some(ObjectOutline::Face { normal_in_world, .. }) = ObjectOutline::from_model(&pivoted, &state) else {
            panic!("a pivoted body is a face")
        };
        assert!(close(normal_in_world, v(-1.0, 0.0)));
        assert_eq!(ObjectOutline::from_model(&Object::None, &state), None);
    }
}
