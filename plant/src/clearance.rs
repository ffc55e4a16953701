//! Exact clearances at a reference position and how far the bodies have moved since: the
//! dynamics' cheapest apart test for link contacts and finger pairs.
//!
//! # Why it holds
//!
//! Every point of a link's axis is an affine combination of its two ends, so it has moved by
//! at most the larger of their displacements; a disc's outline is its centre's (it turns
//! into itself). A capsule–disc gap is a distance between the axis and the centre minus
//! constants, so it has changed by at most the axis's displacement plus the centre's. The
//! same holds for two fingers' bodies (each link's capsule and the tip's sphere about the
//! last joint's end). With `|·|₁ ≥ |·|₂` as the displacement (no square root):
//!
//! ```text
//! gap(now) ≥ gap(reference) − 2·D_f − |Δc|₁        (a link of finger f against the disc)
//! gap(now) ≥ gap(reference) − D_a − D_b              (fingers a and b)
//! ```
//!
//! with `D_f = max_j |Δp_j|₁` over the finger's joints and tip centre (the sum of a link's two
//! ends bounds the larger; 2·D_f bounds the sum). A positive right side (beyond a rounding
//! margin) proves the contact apart without its geometry, and the smallest gap of a finger's
//! links settles all of them at once. The reference is the last report's position, where every gap is computed
//! exactly anyway; within a step the bodies move little, and far links are settled by a few
//! subtractions. Other outlines (faces, which turn with the object) are never settled here.

use std::ops::Range;

use nalgebra::Vector2;

use crate::contact::{ContactKinematics, ObjectState};
use crate::kinematics::FingerKinematics;
use crate::model::{ContactKind, ContactLaw, Model, Object};

/// Margin of the bound, relative to the lengths and coordinates involved: far above their
/// rounding (≈ 1e-16 relative), far below any clearance that matters.
const MARGIN: f64 = 1e-12;

/// The reference, and each finger's motion since.
#[derive(Debug, Clone, Default)]
pub struct ClearanceBound {
    /// Per finger, its joints and tip centre at the reference; empty until one is taken.
    joints_at_reference_in_world: Vec<Vec<Vector2<f64>>>,
    object_at_reference_in_world: Vector2<f64>,
    /// Coordinates' magnitude at the reference, for the rounding margin.
    scale_m: f64,
    /// Per contact, the gap at the reference (−∞ where the bound does not apply: tips, rigid
    /// links, outlines other than a disc).
    gap_at_reference_m: Vec<f64>,
    /// Per finger, its link contacts (contiguous in the model's order), whether the bound
    /// applies to them, and their smallest gap.
    finger_links: Vec<Range<usize>>,
    finger_applies: Vec<bool>,
    finger_gap_at_reference_m: Vec<f64>,
    /// Per finger pair, in the order of the finger touches, the gap at the reference.
    pair_gap_at_reference_m: Vec<f64>,
    /// Per finger, `D_f` at the last update, and whether its links are all proved apart; per
    /// contact, whether it belongs to such a finger.
    finger_motion_m: Vec<f64>,
    finger_settled: Vec<bool>,
    settled: Vec<bool>,
    object_motion_m: f64,
}

impl ClearanceBound {
    /// Exact geometry of every link contact and the gap of every finger pair (in the order of
    /// the finger touches) at the current position ⇒ the new reference (no allocation once
    /// sized).
    pub fn take_reference(
        &mut self,
        model: &Model,
        fingers: &[FingerKinematics],
        object: &ObjectState,
        contacts: &[ContactKinematics],
        pair_gaps_m: impl IntoIterator<Item = f64>,
    ) {
        if self.joints_at_reference_in_world.len() != fingers.len() {
            self.size_for(model);
        }
        let mut scale_m = object.position_in_world.amax();
        for (joints, kin) in self.joints_at_reference_in_world.iter_mut().zip(fingers) {
            joints.clear();
            joints.extend_from_slice(&kin.joint_in_world);
            joints.push(kin.tip_center_in_world);
            for p in joints.iter() {
                scale_m = scale_m.max(p.amax());
            }
        }
        self.object_at_reference_in_world = object.position_in_world;
        self.scale_m = scale_m;
        for ((links, finger_gap_m), &applies) in self
            .finger_links
            .iter()
            .zip(&mut self.finger_gap_at_reference_m)
            .zip(&self.finger_applies)
        {
            let gaps = &mut self.gap_at_reference_m[links.clone()];
            *finger_gap_m = f64::INFINITY;
            for (gap_m, k) in gaps.iter_mut().zip(&contacts[links.clone()]) {
                *gap_m = if applies { k.distance_m } else { f64::NEG_INFINITY };
                *finger_gap_m = finger_gap_m.min(*gap_m);
            }
        }
        self.pair_gap_at_reference_m.clear();
        self.pair_gap_at_reference_m.extend(pair_gaps_m);
    }

    /// The model ⇒ buffers sized, each finger's link contacts and whether the bound applies to
    /// them (soft links against a disc; its outline turns into itself).
    fn size_for(&mut self, model: &Model) {
        let n = model.fingers().len();
        let disc = matches!(model.object(), Object::Disc { .. });
        self.joints_at_reference_in_world = vec![Vec::new(); n];
        self.finger_motion_m = vec![f64::NAN; n];
        self.finger_settled = vec![false; n];
        self.settled = vec![false; model.all_contacts().len()];
        self.finger_links = vec![0..0; n];
        self.finger_applies = vec![disc; n];
        self.finger_gap_at_reference_m = vec![f64::NEG_INFINITY; n];
        self.gap_at_reference_m = vec![f64::NEG_INFINITY; model.all_contacts().len()];
        for (c, contact) in model.all_contacts().iter().enumerate() {
            if matches!(contact.kind, ContactKind::Link { .. }) {
                let links = &mut self.finger_links[contact.finger];
                // The model keeps a finger's link contacts together, in link order.
                let start = if links.start == links.end { c } else { links.start };
                *links = start..c + 1;
                self.finger_applies[contact.finger] &= matches!(contact.law, ContactLaw::Soft { .. });
            }
        }
    }

    /// Finger and object positions ⇒ each finger's motion since the reference, and which
    /// fingers have all their links proved apart.
    pub fn update_motion(&mut self, fingers: &[FingerKinematics], object: &ObjectState) {
        if self.joints_at_reference_in_world.len() != fingers.len() {
            return; // no reference yet
        }
        let l1 = |d: Vector2<f64>| d.x.abs() + d.y.abs();
        self.object_motion_m = l1(object.position_in_world - self.object_at_reference_in_world);
        for (f, kin) in fingers.iter().enumerate() {
            let reference = &self.joints_at_reference_in_world[f];
            let n = kin.joint_in_world.len();
            let mut largest_m = l1(kin.tip_center_in_world - reference[n]);
            let mut total_m = largest_m;
            for (p, r) in kin.joint_in_world.iter().zip(reference) {
                let moved_m = l1(p - r);
                total_m += moved_m;
                if moved_m > largest_m {
                    largest_m = moved_m;
                }
            }
            // A NaN position proves nothing (comparisons with NaN are false: never apart).
            let motion_m = if total_m.is_nan() { f64::NAN } else { largest_m };
            self.finger_motion_m[f] = motion_m;
            let settled = self.proved(self.finger_gap_at_reference_m[f], 2.0 * motion_m + self.object_motion_m);
            if settled != self.finger_settled[f] {
                self.finger_settled[f] = settled;
                self.settled[self.finger_links[f].clone()].fill(settled);
            }
        }
    }

    /// `gap(reference) − moved > margin`.
    fn proved(&self, gap_m: f64, moved_m: f64) -> bool {
        gap_m - moved_m > MARGIN * (gap_m.abs() + moved_m + self.scale_m)
    }

    /// Whether contact `c` is a link of a finger whose links are all proved apart.
    pub fn settled(&self, c: usize) -> bool {
        self.settled.get(c).copied().unwrap_or(false)
    }

    /// Whether link contact `c` of finger `finger` is proved apart.
    pub fn link_apart(&self, c: usize, finger: usize) -> bool {
        match self.finger_motion_m.get(finger) {
            Some(&motion_m) => self.proved(self.gap_at_reference_m[c], 2.0 * motion_m + self.object_motion_m),
            None => false,
        }
    }

    /// Whether the fingers of pair `k` (fingers `a`, `b`) are proved apart.
    pub fn pair_apart(&self, k: usize, a: usize, b: usize) -> bool {
        match self.pair_gap_at_reference_m.get(k) {
            Some(&gap_m) => self.proved(gap_m, self.finger_motion_m[a] + self.finger_motion_m[b]),
            None => false,
        }
    }
}
