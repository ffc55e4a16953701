//! Exact clearances at a reference position and how far the bodies have moved since: the
//! dynamics' cheapest apart test for link contacts and finger pairs.
//!
//! # Why it holds
//!
//! A link's direction is `(cos β_j, sin β_j)`, whose change is at most `|Δβ_j|` (a chord is
//! shorter than its arc), so every joint and the tip centre (the chain's points, each the base
//! plus a sum of `L_j·(cos β_j, sin β_j)`) has moved by at most
//! `D_f = Σ_j L_j·|β_j − β_j,ref|`. Every point of a link's axis is an affine combination of its
//! two ends, so it has moved by at most `D_f` too; a disc's outline is its centre's (it turns
//! into itself). A capsule–disc gap is a distance between the axis and the centre minus
//! constants, so it has changed by at most the axis's displacement plus the centre's. The
//! same holds for two fingers' bodies (each link's capsule and the tip's sphere about the
//! last link's end). With `|·|₁ ≥ |·|₂` as the centre's displacement (no square root):
//!
//! ```text
//! gap(now) ≥ gap(reference) − D_f − |Δc|₁        (a link of finger f against the disc)
//! gap(now) ≥ gap(reference) − D_a − D_b          (fingers a and b)
//! ```
//!
//! A positive right side (beyond a rounding margin) proves the contact apart without its
//! geometry, and the smallest gap of a finger's links settles all of them at once: the
//! dynamics then visits only the [`live`](ClearanceBound::live_contacts) contacts. The
//! reference is the last report's position, where every gap is computed exactly anyway; within
//! a step the bodies move little, and far links are settled by a few multiplications. Other
//! outlines (faces, which turn with the object) are never settled here.

use std::ops::Range;

use nalgebra::Vector2;

use crate::contact::{ContactKinematics, ObjectState};
use crate::kinematics::FingerKinematics;
use crate::model::{ContactKind, ContactLaw, Model, Object};

/// Margin of the bound, relative to the lengths and coordinates involved: far above their
/// rounding (≈ 1e-16 relative), far below any clearance that matters.
const MARGIN: f64 = 1e-12;

/// A link's length and its angle at the reference.
#[derive(Debug, Clone, Copy)]
struct LinkAtReference {
    length_m: f64,
    angle_rad: f64,
}

/// The reference, and each finger's motion since.
#[derive(Debug, Clone)]
pub struct ClearanceBound {
    /// Whether a reference was taken (nothing is proved before).
    has_reference: bool,
    /// Per joint (the model's joint order), the link's length and its angle `β_j` at the
    /// reference.
    links_at_reference: Vec<LinkAtReference>,
    /// Per finger, its joints in that order.
    finger_dofs: Vec<Range<usize>>,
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
    /// Per finger, `D_f` at the last update, and whether its links are all proved apart.
    finger_motion_m: Vec<f64>,
    finger_settled: Vec<bool>,
    /// The link contacts of the settled fingers, and the other contacts in the model's order.
    settled_links: Vec<Range<usize>>,
    live: Vec<usize>,
    object_motion_m: f64,
}

impl ClearanceBound {
    /// The model ⇒ no reference yet, nothing settled; each finger's link contacts and whether
    /// the bound applies to them (soft links against a disc; its outline turns into itself).
    pub fn new(model: &Model) -> Self {
        let n = model.fingers().len();
        let disc = matches!(model.object(), Object::Disc { .. });
        let contacts = model.all_contacts().len();
        let mut bound = Self {
            has_reference: false,
            links_at_reference: model
                .fingers()
                .iter()
                .flat_map(|f| &f.links)
                .map(|l| LinkAtReference {
                    length_m: l.length_m,
                    angle_rad: f64::NAN,
                })
                .collect(),
            finger_dofs: model.fingers().iter().map(|f| f.dofs()).collect(),
            object_at_reference_in_world: Vector2::zeros(),
            scale_m: 0.0,
            gap_at_reference_m: vec![f64::NEG_INFINITY; contacts],
            finger_links: vec![0..0; n],
            finger_applies: vec![disc; n],
            finger_gap_at_reference_m: vec![f64::NEG_INFINITY; n],
            pair_gap_at_reference_m: Vec::new(),
            finger_motion_m: vec![f64::NAN; n],
            finger_settled: vec![false; n],
            settled_links: Vec::new(),
            live: (0..contacts).collect(),
            object_motion_m: f64::NAN,
        };
        for (c, contact) in model.all_contacts().iter().enumerate() {
            if matches!(contact.kind, ContactKind::Link { .. }) {
                let links = &mut bound.finger_links[contact.finger];
                // The model keeps a finger's link contacts together, in link order.
                let start = if links.start == links.end { c } else { links.start };
                *links = start..c + 1;
                bound.finger_applies[contact.finger] &= matches!(contact.law, ContactLaw::Soft { .. });
            }
        }
        bound
    }

    /// Exact geometry of every link contact and the gap of every finger pair (in the order of
    /// the finger touches) at the current position ⇒ the new reference (no allocation once
    /// sized).
    pub fn take_reference(
        &mut self,
        fingers: &[FingerKinematics],
        object: &ObjectState,
        contacts: &[ContactKinematics],
        pair_gaps_m: impl IntoIterator<Item = f64>,
    ) {
        let mut scale_m = object.position_in_world.amax();
        for (dofs, kin) in self.finger_dofs.iter().zip(fingers) {
            let mut chain_m = kin.joint_in_world[0].amax();
            for (link, &angle_rad) in self.links_at_reference[dofs.clone()]
                .iter_mut()
                .zip(&kin.link_angle_rad)
            {
                link.angle_rad = angle_rad;
                chain_m += link.length_m;
            }
            // Every point of the chain lies within the base's magnitude plus its length.
            scale_m = scale_m.max(chain_m);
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
        self.has_reference = true;
    }

    /// Finger and object positions ⇒ each finger's motion since the reference, which fingers
    /// have all their links proved apart, and the contacts left live.
    pub fn update_motion(&mut self, fingers: &[FingerKinematics], object: &ObjectState) {
        if !self.has_reference {
            return;
        }
        let moved = object.position_in_world - self.object_at_reference_in_world;
        self.object_motion_m = moved.x.abs() + moved.y.abs();
        let mut changed = false;
        for (f, (kin, dofs)) in fingers.iter().zip(&self.finger_dofs).enumerate() {
            let mut motion_m = 0.0;
            for (beta_rad, link) in kin.link_angle_rad.iter().zip(&self.links_at_reference[dofs.clone()]) {
                motion_m += link.length_m * (beta_rad - link.angle_rad).abs();
            }
            // A NaN angle gives a NaN motion, which proves nothing (comparisons are false).
            self.finger_motion_m[f] = motion_m;
            let settled = self.proved(self.finger_gap_at_reference_m[f], motion_m + self.object_motion_m);
            if settled != self.finger_settled[f] {
                self.finger_settled[f] = settled;
                changed = true;
            }
        }
        if changed {
            self.settled_links.clear();
            for (links, &settled) in self.finger_links.iter().zip(&self.finger_settled) {
                if settled {
                    self.settled_links.push(links.clone());
                }
            }
            let settled = &self.settled_links;
            self.live.clear();
            self.live
                .extend((0..self.gap_at_reference_m.len()).filter(|c| !settled.iter().any(|l| l.contains(c))));
        }
    }

    /// `gap(reference) − moved > margin`.
    fn proved(&self, gap_m: f64, moved_m: f64) -> bool {
        gap_m - moved_m > MARGIN * (gap_m.abs() + moved_m + self.scale_m)
    }

    /// The contacts of no finger whose links are all proved apart, in the model's order.
    pub fn live_contacts(&self) -> &[usize] {
        &self.live
    }

    /// The link contacts of each finger whose links are all proved apart.
    pub fn settled_links(&self) -> impl Iterator<Item = Range<usize>> + '_ {
        self.settled_links.iter().cloned()
    }

    /// Whether link contact `c` of finger `finger` is proved apart.
    pub fn link_apart(&self, c: usize, finger: usize) -> bool {
        self.has_reference
            && self.proved(
                self.gap_at_reference_m[c],
                self.finger_motion_m[finger] + self.object_motion_m,
            )
    }

    /// Whether the fingers of pair `k` (fingers `a`, `b`) are proved apart.
    pub fn pair_apart(&self, k: usize, a: usize, b: usize) -> bool {
        match self.pair_gap_at_reference_m.get(k) {
            Some(&gap_m) => self.proved(gap_m, self.finger_motion_m[a] + self.finger_motion_m[b]),
            None => false,
        }
    }
}
