//! Link collision geometry (`collision.rs`) against independent computations at random poses:
//! capsule–disc gaps against dense sampling + golden-section refinement of the distance along
//! the segment, face gaps against the endpoints' heights in the object's own frame, strip gaps
//! against points sampled along the segment and classified inside/outside, segment–segment
//! distances against a grid + nested golden-section minimisation, and the whole-finger
//! functions against the same references link by link (link axes rebuilt from the joint angles).
//! The random poses come from a fixed-seed xorshift generator: failures reproduce.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::f64::consts::PI;

use handsim_plant::collision::{
    finger_finger, finger_object, segment_disc, segment_face, segment_segment, segment_strip, BodyPair, FingerBodies,
    ObjectOutline, Proximity,
};
use handsim_plant::contact::ObjectState;
use handsim_plant::kinematics::FingerKinematics;
use handsim_plant::model::{Face, Finger, Link, Object};
use nalgebra::Vector2;

type V = Vector2<f64>;

const CASES: usize = 2000;

/// xorshift64* (Vigna): enough for test poses, no dependency.
struct Rng(u64);

impl Rng {
    fn new(seed: u64) -> Self {
        Self(seed.max(1))
    }

    /// Uniform in `[0, 1)`, 53 bits.
    fn unit(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
    }

    fn uniform(&mut self, low: f64, high: f64) -> f64 {
        low + (high - low) * self.unit()
    }

    fn point(&mut self, half_width_m: f64) -> V {
        V::new(
            self.uniform(-half_width_m, half_width_m),
            self.uniform(-half_width_m, half_width_m),
        )
    }
}

/// `R(θ)·v`, written out here (not the module's).
fn rotate(angle_rad: f64, v: V) -> V {
    V::new(
        angle_rad.cos() * v.x - angle_rad.sin() * v.y,
        angle_rad.sin() * v.x + angle_rad.cos() * v.y,
    )
}

/// Minimum of a convex (unimodal) `f` on `[low, high]` by golden section ⇒ `(x, f(x))`.
fn golden(f: impl Fn(f64) -> f64, mut low: f64, mut high: f64) -> (f64, f64) {
    let ratio = (5f64.sqrt() - 1.0) / 2.0;
    let mut x1 = high - ratio * (high - low);
    let mut x2 = low + ratio * (high - low);
    let (mut f1, mut f2) = (f(x1), f(x2));
    for _ in 0..90 {
        if f1 <= f2 {
            high = x2;
            (x2, f2) = (x1, f1);
            x1 = high - ratio * (high - low);
            f1 = f(x1);
        } else {
            low = x1;
            (x1, f1) = (x2, f2);
            x2 = low + ratio * (high - low);
            f2 = f(x2);
        }
    }
    let x = 0.5 * (low + high);
    // The endpoints too: golden section never evaluates them.
    [(x, f(x)), (low, f(low)), (high, f(high))]
        .into_iter()
        .fold((x, f64::INFINITY), |best, c| if c.1 < best.1 { c } else { best })
}

/// Minimum of `f` on `[0, 1]`: `n` samples, then golden section between the best sample's
/// neighbours ⇒ `(t, f(t))`.
fn sampled_then_golden(f: impl Fn(f64) -> f64, n: usize) -> (f64, f64) {
    let (mut best_k, mut best) = (0, f64::INFINITY);
    for k in 0..=n {
        let value = f(k as f64 / n as f64);
        if value < best {
            (best_k, best) = (k, value);
        }
    }
    let low = best_k.saturating_sub(1) as f64 / n as f64;
    let high = (best_k + 1).min(n) as f64 / n as f64;
    let refined = golden(&f, low, high);
    if refined.1 < best {
        refined
    } else {
        (best_k as f64 / n as f64, best)
    }
}

/// `min_{t ∈ [0,1]} |a + t(b − a) − c|` by sampling and refinement.
fn reference_point_segment_distance(a: V, b: V, c: V) -> f64 {
    sampled_then_golden(|t| (a + t * (b - a) - c).norm(), 2000).1
}

/// `min_{s,t ∈ [0,1]} |a1 + s·d1 − a2 − t·d2|`: a grid, then nested golden section (the inner
/// minimum over `t` is convex in `s`) ⇒ `(grid minimum, refined minimum)`.
fn reference_segment_distance(a1: V, b1: V, a2: V, b2: V) -> (f64, f64) {
    let g = |s: f64, t: f64| (a1 + s * (b1 - a1) - a2 - t * (b2 - a2)).norm();
    let n = 100;
    let mut grid = f64::INFINITY;
    for i in 0..=n {
        for j in 0..=n {
            grid = grid.min(g(i as f64 / n as f64, j as f64 / n as f64));
        }
    }
    let inner = |s: f64| golden(|t| g(s, t), 0.0, 1.0).1;
    (grid, golden(inner, 0.0, 1.0).1.min(grid))
}

/// Reference gap of a capsule to a strip `−l1 ≤ x ≤ l2` (object frame), from `n + 1` points
/// of the segment: apart ⇒ the nearest sample's distance to the strip; any sample inside ⇒
/// minus the shorter shift along `x` that takes every sample out ⇒ `(gap, any sample inside)`.
fn reference_strip_gap(a_obj: V, b_obj: V, l1: f64, l2: f64, radius_m: f64, n: usize) -> (f64, bool) {
    let (mut inside, mut nearest, mut shift_right, mut shift_left) = (false, f64::INFINITY, 0f64, 0f64);
    for k in 0..=n {
        let x = (a_obj + (k as f64 / n as f64) * (b_obj - a_obj)).x;
        if (-l1..=l2).contains(&x) {
            inside = true;
        }
        nearest = nearest.min((-l1 - x).max(x - l2));
        shift_right = shift_right.max(l2 - x);
        shift_left = shift_left.max(x + l1);
    }
    let gap = if inside { -shift_right.min(shift_left) } else { nearest };
    (gap - radius_m, inside)
}

/// Checks shared by every proximity: the point on the segment, `along_m`, the unit normal and
/// `point_on_object = point_on_segment + (gap + r)·normal`.
fn check_proximity(p: &Proximity, a: V, b: V, radius_m: f64, case: usize) {
    let length_m = (b - a).norm();
    assert!(
        (-1e-15..=length_m + 1e-15).contains(&p.along_m),
        "case {case}: along {} of {length_m}",
        p.along_m
    );
    if length_m > 0.0 {
        let from_along = a + p.along_m * (b - a) / length_m;
        assert!(
            (from_along - p.point_on_segment_in_world).norm() <= 1e-12,
            "case {case}: along_m inconsistent"
        );
    } else {
        assert_eq!(p.point_on_segment_in_world, a, "case {case}");
    }
    assert!(
        (p.normal_in_world.norm() - 1.0).abs() <= 1e-14,
        "case {case}: normal not unit"
    );
    let expected = p.point_on_segment_in_world + (p.gap_m + radius_m) * p.normal_in_world;
    assert!(
        (expected - p.point_on_object_in_world).norm() <= 1e-12,
        "case {case}: point_on_object"
    );
}

#[test]
fn capsule_disc_gap_matches_sampled_minimum() {
    let mut rng = Rng::new(0x00c0_111d_e0d1_5c00);
    let (mut overlapping, mut at_endpoint, mut interior, mut worst) = (0, 0, 0, 0f64);
    for case in 0..CASES {
        let (mut a, mut b, center) = (rng.point(0.1), rng.point(0.1), rng.point(0.1));
        let (disc_radius_m, capsule_radius_m) = (rng.uniform(0.005, 0.06), rng.uniform(0.0, 0.02));
        match case % 20 {
            0 => b = a, // a point
            1 => {
                // Through the centre (up to rounding).
                let (d, t) = (b - a, rng.uniform(0.1, 0.9));
                a = center - t * d;
                b = a + d;
            }
            _ => {}
        }
        let p = segment_disc(a, b, capsule_radius_m, center, disc_radius_m);
        let reference = reference_point_segment_distance(a, b, center) - disc_radius_m - capsule_radius_m;
        let error = (p.gap_m - reference).abs();
        worst = worst.max(error);
        assert!(error <= 1e-12, "case {case}: gap {} vs {reference}", p.gap_m);
        check_proximity(&p, a, b, capsule_radius_m, case);
        // The reported point attains the minimum, and the object point is on the circle.
        assert!(
            ((p.point_on_segment_in_world - center).norm() - disc_radius_m - capsule_radius_m - reference).abs()
                <= 1e-12
        );
        assert!(((p.point_on_object_in_world - center).norm() - disc_radius_m).abs() <= 1e-12);
        let length_m = (b - a).norm();
        overlapping += usize::from(reference < 0.0);
        if length_m > 0.0 && (p.along_m == 0.0 || p.along_m == length_m) {
            at_endpoint += 1;
        } else if length_m > 0.0 {
            interior += 1;
        }
    }
    eprintln!("disc: {CASES} cases, {overlapping} overlapping, {at_endpoint} at an endpoint, {interior} interior, worst {worst:.1e} m");
    assert!(overlapping > CASES / 10 && at_endpoint > CASES / 10 && interior > CASES / 10);
}

#[test]
fn face_gap_matches_endpoint_heights_in_object_frame() {
    let mut rng = Rng::new(0xface_0f0b_1ec7);
    let (mut inside, mut parallel, mut worst) = (0, 0, 0f64);
    for case in 0..CASES {
        let (position, angle) = (rng.point(0.2), rng.uniform(-PI, PI));
        let normal_angle = rng.uniform(-PI, PI);
        let m = V::new(normal_angle.cos(), normal_angle.sin());
        let (offset_m, capsule_radius_m) = (rng.uniform(0.0, 0.05), rng.uniform(0.0, 0.02));
        let a_obj = rng.point(0.1);
        let is_parallel = case % 10 == 0;
        let b_obj = if is_parallel {
            a_obj + rng.uniform(0.01, 0.1) * V::new(-m.y, m.x)
        } else {
            rng.point(0.1)
        };
        let (a, b) = (position + rotate(angle, a_obj), position + rotate(angle, b_obj));
        let normal_in_world = rotate(angle, m);
        let p = segment_face(a, b, capsule_radius_m, position, normal_in_world, offset_m);

        let (height_a, height_b) = (m.dot(&a_obj) - offset_m, m.dot(&b_obj) - offset_m);
        let reference = height_a.min(height_b) - capsule_radius_m;
        let error = (p.gap_m - reference).abs();
        worst = worst.max(error);
        assert!(error <= 1e-12, "case {case}: gap {} vs {reference}", p.gap_m);
        check_proximity(&p, a, b, capsule_radius_m, case);
        // The object point is on the face, seen from the object frame.
        let on_face = rotate(-angle, p.point_on_object_in_world - position);
        assert!((m.dot(&on_face) - offset_m).abs() <= 1e-12, "case {case}: off the face");
        assert!((p.normal_in_world + normal_in_world).norm() <= 1e-15);
        let length_m = (b - a).norm();
        if is_parallel {
            parallel += 1;
            assert!(
                (p.along_m - 0.5 * length_m).abs() <= 1e-12,
                "case {case}: parallel, not the middle"
            );
        } else if (height_a - height_b).abs() > 1e-9 {
            let deepest = if height_a < height_b { a } else { b };
            assert_eq!(
                p.point_on_segment_in_world, deepest,
                "case {case}: not the deeper endpoint"
            );
        }
        inside += usize::from(reference + capsule_radius_m < 0.0);
    }
    eprintln!("face: {CASES} cases, {inside} with an endpoint inside, {parallel} parallel, worst {worst:.1e} m");
    assert!(inside > CASES / 10 && inside < CASES * 9 / 10);
}

#[test]
fn strip_gap_matches_sampled_classification() {
    let mut rng = Rng::new(0x51ab_5eed);
    let (mut apart, mut partly, mut within, mut across, mut worst) = (0, 0, 0, 0, 0f64);
    for case in 0..CASES {
        let (position, angle) = (rng.point(0.2), rng.uniform(-PI, PI));
        let (l1, l2) = (rng.uniform(0.005, 0.05), rng.uniform(0.005, 0.05));
        let capsule_radius_m = rng.uniform(0.0, 0.02);
        let (mut a_obj, mut b_obj) = (rng.point(0.12), rng.point(0.12));
        match case % 10 {
            0 => {
                // Wholly inside.
                a_obj.x = rng.uniform(-l1, l2);
                b_obj.x = rng.uniform(-l1, l2);
            }
            1 => b_obj.x = a_obj.x, // parallel to the faces
            _ => {}
        }
        let (a, b) = (position + rotate(angle, a_obj), position + rotate(angle, b_obj));
        let right_normal = rotate(angle, V::x());
        let p = segment_strip(a, b, capsule_radius_m, position, right_normal, l1, l2);

        let (reference, any_inside) = reference_strip_gap(a_obj, b_obj, l1, l2, capsule_radius_m, 4000);
        let error = (p.gap_m - reference).abs();
        worst = worst.max(error);
        assert!(error <= 1e-12, "case {case}: gap {} vs {reference}", p.gap_m);
        let bare_gap = p.gap_m + capsule_radius_m;
        if bare_gap.abs() > 1e-12 {
            assert_eq!(bare_gap < 0.0, any_inside, "case {case}: inside/outside");
        }
        check_proximity(&p, a, b, capsule_radius_m, case);
        // The reported face is one of the two, and the object point is on it.
        let on_object = rotate(-angle, p.point_on_object_in_world - position);
        let normal_in_object = rotate(-angle, p.normal_in_world);
        if normal_in_object.x < 0.0 {
            assert!((normal_in_object + V::x()).norm() <= 1e-15 && (on_object.x - l2).abs() <= 1e-12);
        } else {
            assert!((normal_in_object - V::x()).norm() <= 1e-15 && (on_object.x + l1).abs() <= 1e-12);
        }
        let (low, high) = (a_obj.x.min(b_obj.x), a_obj.x.max(b_obj.x));
        if !any_inside {
            apart += 1;
        } else if low < -l1 && high > l2 {
            across += 1;
        } else if low >= -l1 && high <= l2 {
            within += 1;
        } else {
            partly += 1;
        }
    }
    eprintln!(
        "strip: {CASES} cases, {apart} apart, {partly} partly in, {within} within, {across} across, worst {worst:.1e} m"
    );
    assert!(apart > CASES / 20 && partly > CASES / 20 && within > CASES / 20 && across > CASES / 20);
}

#[test]
fn segment_distance_matches_grid_and_refinement() {
    let mut rng = Rng::new(0x5e65_e65e);
    let (mut crossing, mut parallel, mut worst) = (0, 0, 0f64);
    for case in 0..CASES {
        let (a1, mut b1, mut a2, mut b2) = (rng.point(0.1), rng.point(0.1), rng.point(0.1), rng.point(0.1));
        match case % 20 {
            0 | 1 => {
                // Parallel, at a random offset (sometimes overlapping along the line).
                b2 = a2 + rng.uniform(-1.5, 1.5) * (b1 - a1);
                parallel += 1;
            }
            2 => {
                // Collinear.
                a2 = a1 + rng.uniform(-1.0, 2.0) * (b1 - a1);
                b2 = a1 + rng.uniform(-1.0, 2.0) * (b1 - a1);
                parallel += 1;
            }
            3 => b1 = a1,
            4 => b2 = a2,
            _ => {}
        }
        let s = segment_segment(a1, b1, a2, b2);
        let (grid, reference) = reference_segment_distance(a1, b1, a2, b2);
        let error = (s.distance_m - reference).abs();
        worst = worst.max(error);
        assert!(error <= 1e-10, "case {case}: distance {} vs {reference}", s.distance_m);
        assert!(s.distance_m <= grid + 1e-15, "case {case}: above a grid point");
        // Points on their segments, consistent with `along`, and at the reported distance.
        for (point, along, a, b) in [
            (s.point_on_first_in_world, s.along_first_m, a1, b1),
            (s.point_on_second_in_world, s.along_second_m, a2, b2),
        ] {
            let length_m = (b - a).norm();
            assert!(
                (-1e-15..=length_m + 1e-15).contains(&along),
                "case {case}: along {along} of {length_m}"
            );
            if length_m > 0.0 {
                assert!(
                    (a + along * (b - a) / length_m - point).norm() <= 1e-12,
                    "case {case}: along"
                );
            } else {
                assert_eq!(point, a);
            }
        }
        let between = s.point_on_second_in_world - s.point_on_first_in_world;
        assert!((between.norm() - s.distance_m).abs() <= 1e-12, "case {case}");
        assert!(
            (s.normal_in_world.norm() - 1.0).abs() <= 1e-14,
            "case {case}: normal not unit"
        );
        // Sharing a point is decided in floating point: only clear-cut references are checked.
        if s.crossing {
            assert!(reference <= 1e-14, "case {case}: crossing, reference {reference}");
        } else if reference <= 1e-14 {
            assert!(
                s.distance_m <= 1e-14,
                "case {case}: touching, distance {}",
                s.distance_m
            );
        }
        if s.crossing {
            crossing += 1;
            assert_eq!(s.distance_m, 0.0);
            let d1 = b1 - a1;
            if d1.norm() > 0.0 {
                // Normal to the first segment, toward the side the second reaches farther into.
                assert!(s.normal_in_world.dot(&d1).abs() <= 1e-14 * d1.norm(), "case {case}");
                let (wa, wb) = (s.normal_in_world.dot(&(a2 - a1)), s.normal_in_world.dot(&(b2 - a1)));
                // (to rounding: collinear segments have both offsets at rounding level)
                assert!(
                    wa + wb >= -1e-15,
                    "case {case}: normal toward the shorter side, {wa:e} {wb:e}"
                );
            }
        } else {
            assert!(
                (s.normal_in_world - between / s.distance_m).norm() <= 1e-12,
                "case {case}"
            );
        }
    }
    eprintln!("segments: {CASES} cases, {crossing} crossing, {parallel} parallel, worst {worst:.1e} m");
    assert!(crossing > CASES / 20 && crossing < CASES / 2);
}

fn link(length_m: f64) -> Link {
    Link {
        length_m,
        com_m: 0.5 * length_m,
        mass_kg: 0.1,
        inertia_kgm2: 1e-4,
        viscous_nms_per_rad: 0.0,
        coulomb_nm: 0.0,
        coulomb_gain_s_per_rad: 100.0,
        radius_m: 0.0,
    }
}

/// A random finger of 1 to 4 links at random joint angles ⇒ its kinematics, and the link axes
/// rebuilt here from the absolute angles (`β_j = β_b + s·Σ q`).
fn random_finger(rng: &mut Rng) -> (FingerKinematics, Vec<(V, V)>) {
    let links: Vec<Link> = (0..1 + (rng.unit() * 4.0) as usize)
        .map(|_| link(rng.uniform(0.02, 0.1)))
        .collect();
    let finger = Finger {
        name: "f".into(),
        base_in_world: rng.point(0.1),
        base_link_angle_rad: rng.uniform(-PI, PI),
        sign: if rng.unit() < 0.5 { -1.0 } else { 1.0 },
        tip_radius_m: 0.01,
        links,
        first_dof: 0,
    };
    let q: Vec<f64> = finger.links.iter().map(|_| rng.uniform(-1.5, 1.5)).collect();
    let kin = FingerKinematics::at(&finger, &q, &vec![0.0; q.len()]);
    let (mut start, mut angle, mut axes) = (finger.base_in_world, finger.base_link_angle_rad, Vec::new());
    for (l, qj) in finger.links.iter().zip(&q) {
        angle += finger.sign * qj;
        let end = start + l.length_m * V::new(angle.cos(), angle.sin());
        axes.push((start, end));
        start = end;
    }
    (kin, axes)
}

#[test]
fn finger_object_picks_the_link_with_the_smallest_reference_gap() {
    let mut rng = Rng::new(0x000f_16e5);
    for case in 0..600 {
        let (kin, axes) = random_finger(&mut rng);
        let radii: Vec<f64> = axes.iter().map(|_| rng.uniform(0.0, 0.015)).collect();
        let state = ObjectState {
            position_in_world: rng.point(0.15),
            angle_rad: rng.uniform(-PI, PI),
            ..Default::default()
        };
        let (p, angle) = (state.position_in_world, state.angle_rad);
        let face = |angle_rad: f64, offset_m| Face {
            normal_in_object: V::new(angle_rad.cos(), angle_rad.sin()),
            offset_m,
        };
        // Reference gap of each capsule, by the independent computations above.
        let (object, gaps): (Object, Vec<f64>) = match case % 3 {
            0 => {
                let radius_m = rng.uniform(0.01, 0.08);
                let gaps = axes
                    .iter()
                    .zip(&radii)
                    .map(|(&(a, b), r)| reference_point_segment_distance(a, b, p) - radius_m - r)
                    .collect();
                let disc = Object::Disc {
                    mass_kg: 1.0,
                    inertia_kgm2: 1e-3,
                    radius_m,
                };
                (disc, gaps)
            }
            1 => {
                let (normal_angle, offset_m) = (rng.uniform(-PI, PI), rng.uniform(0.0, 0.05));
                let f = face(normal_angle, offset_m);
                let gaps = axes
                    .iter()
                    .zip(&radii)
                    .map(|(&(a, b), r)| {
                        let height = |x: V| f.normal_in_object.dot(&rotate(-angle, x - p)) - offset_m;
                        height(a).min(height(b)) - r
                    })
                    .collect();
                let pivoted = Object::Pivoted {
                    pivot_in_world: p,
                    inertia_kgm2: 1e-3,
                    face: f,
                };
                (pivoted, gaps)
            }
            _ => {
                let (l1, l2) = (rng.uniform(0.005, 0.05), rng.uniform(0.005, 0.05));
                let gaps = axes
                    .iter()
                    .zip(&radii)
                    .map(|(&(a, b), &r)| {
                        reference_strip_gap(rotate(-angle, a - p), rotate(-angle, b - p), l1, l2, r, 4000).0
                    })
                    .collect();
                let slab = Object::Slab {
                    mass_kg: 1.0,
                    inertia_kgm2: 1e-3,
                    faces: [face(PI, l1), face(0.0, l2)],
                };
                (slab, gaps)
            }
        };
        let outline = ObjectOutline::from_model(&object, &state).expect("an object");
        let (link, proximity) = finger_object(&kin, &radii, &outline);
        let smallest = gaps.iter().copied().fold(f64::INFINITY, f64::min);
        assert!(
            (proximity.gap_m - smallest).abs() <= 1e-12,
            "case {case}: {} vs {smallest}",
            proximity.gap_m
        );
        assert!(
            (gaps[link] - smallest).abs() <= 1e-12,
            "case {case}: link {link} is not the nearest"
        );
        let (a, b) = axes[link];
        check_proximity(&proximity, a, b, radii[link], case);
    }
}

#[test]
fn finger_finger_picks_the_closest_body_pair() {
    let mut rng = Rng::new(0x0f16_e2f1_06e2);
    for case in 0..300 {
        let (kin_a, axes_a) = random_finger(&mut rng);
        let (kin_b, axes_b) = random_finger(&mut rng);
        // Links' capsules, then the tip's sphere (a point axis at the tip's centre).
        let with_tip = |kin: &FingerKinematics, axes: &[(V, V)]| {
            let mut bodies = axes.to_vec();
            bodies.push((kin.tip_center_in_world, kin.tip_center_in_world));
            bodies
        };
        let (bodies_a, bodies_b) = (with_tip(&kin_a, &axes_a), with_tip(&kin_b, &axes_b));
        let radii_a: Vec<f64> = bodies_a.iter().map(|_| rng.uniform(0.0, 0.015)).collect();
        let radii_b: Vec<f64> = bodies_b.iter().map(|_| rng.uniform(0.0, 0.015)).collect();
        let pair = finger_finger(
            &FingerBodies::at(&kin_a, &radii_a),
            &FingerBodies::at(&kin_b, &radii_b),
            (0, 0),
        );
        let mut smallest = f64::INFINITY;
        let mut gap_of_reported = f64::NAN;
        for (i, (&(a1, b1), ra)) in bodies_a.iter().zip(&radii_a).enumerate() {
            for (j, (&(a2, b2), rb)) in bodies_b.iter().zip(&radii_b).enumerate() {
                let gap = reference_segment_distance(a1, b1, a2, b2).1 - ra - rb;
                smallest = smallest.min(gap);
                if (i, j) == (pair.body_a, pair.body_b) {
                    gap_of_reported = gap;
                }
            }
        }
        assert!(
            (pair.gap_m - smallest).abs() <= 1e-10,
            "case {case}: {} vs {smallest}",
            pair.gap_m
        );
        assert!(
            (gap_of_reported - smallest).abs() <= 1e-10,
            "case {case}: not the closest pair"
        );
        let (a1, b1) = bodies_a[pair.body_a];
        let on_first = pair.segments.point_on_first_in_world;
        let along = if a1 == b1 { V::zeros() } else { (b1 - a1).normalize() };
        assert!((a1 + pair.segments.along_first_m * along - on_first).norm() <= 1e-12);
    }
}

/// Every pair's [`segment_segment`] in order, the first smallest gap kept: what
/// [`finger_finger`]'s broad phase must reproduce bit for bit.
fn brute_force_pair(a: &FingerBodies, b: &FingerBodies) -> BodyPair {
    let mut best: Option<BodyPair> = None;
    for (i, p) in a.bodies().iter().enumerate() {
        for (j, q) in b.bodies().iter().enumerate() {
            let segments = segment_segment(p.a_in_world, p.b_in_world, q.a_in_world, q.b_in_world);
            let gap_m = segments.distance_m - p.radius_m - q.radius_m;
            if best.is_none_or(|best| gap_m < best.gap_m) {
                best = Some(BodyPair {
                    body_a: i,
                    body_b: j,
                    gap_m,
                    segments,
                });
            }
        }
    }
    best.expect("bodies")
}

#[test]
fn finger_finger_broad_phase_matches_brute_force_bit_for_bit() {
    let mut rng = Rng::new(0xb20a_d9a5_e001);
    let (mut pruned_somewhere, mut overlapping) = (false, 0);
    for case in 0..3000 {
        let (kin_a, _) = random_finger(&mut rng);
        let (mut kin_b, _) = random_finger(&mut rng);
        // From interpenetrating to well apart (where the bounding circles prune most pairs).
        let reach_m = 0.4 * rng.unit();
        let shift = rng.point(reach_m);
        for p in kin_b.joint_in_world.iter_mut().chain([&mut kin_b.tip_center_in_world]) {
            *p += shift;
        }
        let radius = |rng: &mut Rng| if rng.unit() < 0.2 { 0.0 } else { rng.uniform(0.0, 0.02) };
        let radii_a: Vec<f64> = (0..=kin_a.dof()).map(|_| radius(&mut rng)).collect();
        let radii_b: Vec<f64> = (0..=kin_b.dof()).map(|_| radius(&mut rng)).collect();
        let (a, b) = (FingerBodies::at(&kin_a, &radii_a), FingerBodies::at(&kin_b, &radii_b));
        let expected = brute_force_pair(&a, &b);
        overlapping += usize::from(expected.gap_m < 0.0);
        // Every seed, in range or not, gives the same pair: the seed only orders the search.
        let (na, nb) = (a.bodies().len(), b.bodies().len());
        for seed in [(0, 0), (na - 1, nb - 1), (na, 0), (usize::MAX, usize::MAX)]
            .into_iter()
            .chain((0..3).map(|_| ((rng.unit() * na as f64) as usize, (rng.unit() * nb as f64) as usize)))
        {
            let pair = finger_finger(&a, &b, seed);
            assert_eq!(pair, expected, "case {case}, seed {seed:?}");
            assert_eq!(pair.gap_m.to_bits(), expected.gap_m.to_bits(), "case {case}");
        }
        // The broad phase did skip something here (a pair's bound beyond the best gap).
        pruned_somewhere |= a.bodies().iter().any(|p| {
            b.bodies()
                .iter()
                .any(|q| (p.center_in_world - q.center_in_world).norm() - p.reach_m - q.reach_m > expected.gap_m + 1e-6)
        });
    }
    assert!(pruned_somewhere, "some poses exercise the pruning");
    assert!(overlapping > 100, "some poses overlap ({overlapping})");
}

#[test]
fn finger_finger_breaks_ties_toward_the_first_pair() {
    // Two one-link fingers side by side, parallel: their link pair and their tip pair are at
    // the same gap (radii 0) when the tips' sphere radii equal the links'.
    let finger = |x: f64| Finger {
        name: "f".into(),
        base_in_world: V::new(x, 0.0),
        base_link_angle_rad: PI / 2.0,
        sign: 1.0,
        tip_radius_m: 0.0,
        links: vec![link(0.05)],
        first_dof: 0,
    };
    let (fa, fb) = (finger(0.0), finger(0.03));
    let (kin_a, kin_b) = (
        FingerKinematics::at(&fa, &[0.0], &[0.0]),
        FingerKinematics::at(&fb, &[0.0], &[0.0]),
    );
    let (a, b) = (
        FingerBodies::at(&kin_a, &[0.0, 0.0]),
        FingerBodies::at(&kin_b, &[0.0, 0.0]),
    );
    let expected = brute_force_pair(&a, &b);
    assert_eq!((expected.body_a, expected.body_b), (0, 0), "the link pair comes first");
    for seed in [(0, 0), (1, 1), (0, 1), (1, 0)] {
        assert_eq!(finger_finger(&a, &b, seed), expected, "seed {seed:?}");
    }
}

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

// SAFETY: forwards to the system allocator; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.with(|n| n.set(n.get() + 1));
        // SAFETY: same contract as this method.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as this method.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static COUNTING: Counting = Counting;

#[test]
fn whole_finger_queries_allocate_nothing() {
    let mut rng = Rng::new(7);
    let (kin_a, axes_a) = random_finger(&mut rng);
    let (kin_b, axes_b) = random_finger(&mut rng);
    let radii_a = vec![0.01; axes_a.len()];
    // Links, then the tip.
    let (bodies_a, bodies_b) = (vec![0.01; axes_a.len() + 1], vec![0.005; axes_b.len() + 1]);
    let outlines = [
        ObjectOutline::Disc {
            center_in_world: rng.point(0.1),
            radius_m: 0.05,
        },
        ObjectOutline::Face {
            reference_in_world: rng.point(0.1),
            normal_in_world: V::new(0.6, 0.8),
            offset_m: 0.02,
        },
        ObjectOutline::Strip {
            reference_in_world: rng.point(0.1),
            right_normal_in_world: V::new(0.8, -0.6),
            left_offset_m: 0.02,
            right_offset_m: 0.03,
        },
    ];
    // Sized once; refilling them at a new pose allocates nothing.
    let (mut a, mut b) = (FingerBodies::at(&kin_a, &bodies_a), FingerBodies::at(&kin_b, &bodies_b));
    let before = ALLOCATIONS.with(Cell::get);
    let mut sink = 0.0;
    for outline in &outlines {
        sink += finger_object(&kin_a, &radii_a, outline).1.gap_m;
    }
    a.update(&kin_a, &bodies_a);
    b.update(&kin_b, &bodies_b);
    sink += finger_finger(&a, &b, (0, 0)).gap_m;
    let after = ALLOCATIONS.with(Cell::get);
    assert!(sink.is_finite());
    assert_eq!(after - before, 0, "collision queries allocated");
}
