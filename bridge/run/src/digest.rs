//! Events of a run kept in bounded memory: every event counted by kind, and of each kind the
//! first and the last [`KEPT_PER_KIND`] as examples.
//!
//! A run can produce events without bound — a flood of rejected commands, a contact that
//! switches every step for hours — and `summary.json` must not grow with them. The counts
//! are exact; the examples show how each kind began and how it ended. Examples come out in
//! the order they happened (a sequence number across kinds), so a short run, with fewer than
//! `2 · KEPT_PER_KIND` events of every kind, keeps every event in order.

use std::collections::{BTreeMap, VecDeque};

use serde::Serialize;

/// Examples kept at each end of every kind.
pub const KEPT_PER_KIND: usize = 64;

/// Events counted by kind, with the first and last examples of each.
#[derive(Debug, Clone, PartialEq)]
pub struct EventDigest<T> {
    kinds: BTreeMap<String, Kind<T>>,
    next_seq: u64,
}

#[derive(Debug, Clone, PartialEq)]
struct Kind<T> {
    count: u64,
    first: Vec<(u64, T)>,
    last: VecDeque<(u64, T)>,
}

/// What `summary.json` says of a digest besides its examples.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize)]
pub struct EventCounts {
    /// Events of the run.
    pub total: u64,
    /// Events counted but not among the examples (0: the examples are every event).
    pub omitted: u64,
    /// Events by kind (the event's tag; a rejected command's also with its reason,
    /// `command_rejected.wrong_step`).
    pub by_kind: BTreeMap<String, u64>,
}

impl<T> Default for EventDigest<T> {
    fn default() -> Self {
        Self {
            kinds: BTreeMap::new(),
            next_seq: 0,
        }
    }
}

impl<T: Clone> EventDigest<T> {
    /// Counts `event` under `kind`, keeping it while it is among the first or last of its kind.
    pub fn push(&mut self, kind: &str, event: T) {
        let seq = self.next_seq;
        self.next_seq += 1;
        let entry = match self.kinds.get_mut(kind) {
            Some(entry) => entry,
            None => self.kinds.entry(kind.to_string()).or_insert_with(|| Kind {
                count: 0,
                first: Vec::new(),
                last: VecDeque::new(),
            }),
        };
        entry.count += 1;
        if entry.first.len() < KEPT_PER_KIND {
            entry.first.push((seq, event));
        } else {
            if entry.last.len() == KEPT_PER_KIND {
                entry.last.pop_front();
            }
            entry.last.push_back((seq, event));
        }
    }

    /// Events counted.
    pub fn total(&self) -> u64 {
        self.next_seq
    }

    /// The examples, in the order they happened.
    pub fn examples(&self) -> Vec<T> {
        let mut kept: Vec<&(u64, T)> = self
            .kinds
            .values()
            .flat_map(|k| k.first.iter().chain(&k.last))
            .collect();
        kept.sort_unstable_by_key(|(seq, _)| *seq);
        kept.into_iter().map(|(_, e)| e.clone()).collect()
    }

    pub fn counts(&self) -> EventCounts {
        let kept: usize = self.kinds.values().map(|k| k.first.len() + k.last.len()).sum();
        EventCounts {
            total: self.next_seq,
            omitted: self.next_seq - kept as u64,
            by_kind: self.kinds.iter().map(|(name, k)| (name.clone(), k.count)).collect(),
        }
    }
}

/// The kind of an event's JSON object: its `event` tag, and for a rejected command its
/// reason's `kind` too (`command_rejected.wrong_step`).
pub fn kind_of(event: &serde_json::Value) -> String {
    let tag = event["event"].as_str().unwrap_or("unknown");
    match event["reason"]["kind"].as_str() {
        Some(reason) => format!("{tag}.{reason}"),
        None => tag.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_short_run_keeps_every_event_in_order() {
        let mut d = EventDigest::default();
        for (i, kind) in ["a", "b", "a", "c", "b"].into_iter().enumerate() {
            d.push(kind, i);
        }
        assert_eq!(d.examples(), vec![0, 1, 2, 3, 4]);
        let counts = d.counts();
        assert_eq!((counts.total, counts.omitted), (5, 0));
        assert_eq!(
            counts.by_kind,
            BTreeMap::from([("a".into(), 2), ("b".into(), 2), ("c".into(), 1)])
        );
    }

    #[test]
    fn a_flood_keeps_its_first_and_last_examples_and_every_rare_event() {
        let mut d = EventDigest::default();
        d.push("joined", 0u64);
        for i in 1..=1_000_000u64 {
            d.push("rejected", i);
        }
        d.push("left", 1_000_001);
        let examples = d.examples();
        assert_eq!(examples.len(), 2 + 2 * KEPT_PER_KIND);
        assert_eq!(examples[0], 0);
        assert_eq!(
            examples[1..=KEPT_PER_KIND],
            (1..=KEPT_PER_KIND as u64).collect::<Vec<_>>()[..]
        );
        let tail: Vec<u64> = (1_000_001 - KEPT_PER_KIND as u64..1_000_001).collect();
        assert_eq!(examples[1 + KEPT_PER_KIND..examples.len() - 1], tail[..]);
        assert_eq!(*examples.last().unwrap(), 1_000_001);
        let counts = d.counts();
        assert_eq!(counts.total, 1_000_002);
        assert_eq!(counts.omitted, 1_000_000 - 2 * KEPT_PER_KIND as u64);
        assert_eq!(counts.by_kind["rejected"], 1_000_000);
    }

    #[test]
    fn a_rejection_is_counted_by_its_reason() {
        let event = serde_json::json!({"event": "command_rejected", "k": 3, "reason": {"kind": "wrong_step"}});
        assert_eq!(kind_of(&event), "command_rejected.wrong_step");
        assert_eq!(kind_of(&serde_json::json!({"event": "contact_lost"})), "contact_lost");
    }
}
