//! What Zenoh callbacks hand to a service's loop, and how the loop waits for it.
//!
//! Zenoh runs subscriber callbacks on its own runtime threads. They decode the payload and
//! [`Inbox::push`] it; the service thread [`Inbox::pop`]s. Two wait strategies
//! (DESIGN-NOTES §3: time goes to thread wake-ups, not the wire):
//! * [`WaitStrategy::Block`] — a `Condvar`: no CPU while waiting, one futex wake-up per message;
//! * [`WaitStrategy::Spin`] — the loop spins on an atomic counter: no wake-up latency, but a
//!   core burns while waiting (on a 2-core machine the two spinning processes and Zenoh's
//!   threads share the cores; see the bench).

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Condvar, Mutex};
use std::time::{Duration, Instant};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum WaitStrategy {
    /// Sleep on a condition variable until something arrives.
    #[default]
    Block,
    /// Busy-poll an atomic counter (lowest latency, one core busy).
    Spin,
    /// Busy-poll for up to [`ADAPTIVE_SPIN`], then sleep on the condition variable.
    Adaptive,
}

impl WaitStrategy {
    /// The command-line name (what [`str::parse`] reads back).
    pub fn name(self) -> &'static str {
        match self {
            Self::Block => "block",
            Self::Spin => "spin",
            Self::Adaptive => "adaptive",
        }
    }
}

impl std::str::FromStr for WaitStrategy {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "block" | "blocking" => Ok(Self::Block),
            "spin" | "busy-poll" | "busy_poll" => Ok(Self::Spin),
            "adaptive" => Ok(Self::Adaptive),
            _ => Err(format!("unknown wait strategy {s:?} (block, spin, adaptive)")),
        }
    }
}

/// Spins with the CPU's pause hint before falling back to `sched_yield` between polls.
const PURE_SPINS: u32 = 256;
/// After spinning this long without a message, [`WaitStrategy::Spin`] sleeps 100 µs between
/// polls (a paused or starting run does not burn a core).
const LONG_WAIT: Duration = Duration::from_millis(20);
/// How long [`WaitStrategy::Adaptive`] spins before it sleeps.
pub const ADAPTIVE_SPIN: Duration = Duration::from_micros(50);

/// A multi-producer, single-consumer queue with a choice of wait; optionally each item stamped
/// with the time it was pushed (the lockstep's timing breakdown).
pub struct Inbox<T> {
    queue: Mutex<VecDeque<(T, Option<Instant>)>>,
    ready: Condvar,
    /// Items pushed and not yet popped (the spinner's flag).
    pending: AtomicUsize,
    /// An `Adaptive` waiter sleeps on `ready` (set and cleared under the queue's lock).
    parked: AtomicBool,
    strategy: WaitStrategy,
    /// Stamp each push with the clock.
    stamped: bool,
}

impl<T> Inbox<T> {
    pub fn new(strategy: WaitStrategy) -> Self {
        Self::stamped(strategy, false)
    }

    /// With `stamped`, [`Self::pop_stamped`] tells when each item was pushed.
    pub fn stamped(strategy: WaitStrategy, stamped: bool) -> Self {
        Self {
            queue: Mutex::new(VecDeque::new()),
            ready: Condvar::new(),
            pending: AtomicUsize::new(0),
            parked: AtomicBool::new(false),
            strategy,
            stamped,
        }
    }

    pub fn strategy(&self) -> WaitStrategy {
        self.strategy
    }

    /// Called from Zenoh callbacks: never blocks beyond the queue's short lock.
    pub fn push(&self, item: T) {
        let stamp = self.stamped.then(Instant::now);
        let mut q = self.queue.lock().unwrap_or_else(|e| e.into_inner());
        q.push_back((item, stamp));
        self.pending.fetch_add(1, Ordering::Release);
        drop(q);
        let notify = match self.strategy {
            WaitStrategy::Block => true,
            WaitStrategy::Spin => false,
            WaitStrategy::Adaptive => self.parked.load(Ordering::SeqCst),
        };
        if notify {
            self.ready.notify_one();
        }
    }

    /// The next item, waiting until `deadline` (`None`: for ever). `None` on timeout.
    pub fn pop(&self, deadline: Option<Instant>) -> Option<T> {
        self.pop_stamped(deadline).map(|(item, _)| item)
    }

    /// [`Self::pop`], with the time the item was pushed if the inbox is [`Self::stamped`].
    pub fn pop_stamped(&self, deadline: Option<Instant>) -> Option<(T, Option<Instant>)> {
        match self.strategy {
            WaitStrategy::Block => self.pop_blocking(deadline),
            WaitStrategy::Spin => self.pop_spinning(deadline),
            WaitStrategy::Adaptive => self.pop_adaptive(deadline),
        }
    }

    /// The next item if one is there.
    fn try_pop(&self) -> Option<(T, Option<Instant>)> {
        if self.pending.load(Ordering::Acquire) == 0 {
            return None;
        }
        let mut q = self.queue.lock().unwrap_or_else(|e| e.into_inner());
        let item = q.pop_front();
        if item.is_some() {
            self.pending.fetch_sub(1, Ordering::Release);
        }
        item
    }

    fn pop_blocking(&self, deadline: Option<Instant>) -> Option<(T, Option<Instant>)> {
        let mut q = self.queue.lock().unwrap_or_else(|e| e.into_inner());
        loop {
            if let Some(item) = q.pop_front() {
                self.pending.fetch_sub(1, Ordering::Release);
                return Some(item);
            }
            q = match deadline {
                None => self.ready.wait(q).unwrap_or_else(|e| e.into_inner()),
                Some(d) => {
                    let now = Instant::now();
                    if now >= d {
                        return None;
                    }
                    self.ready.wait_timeout(q, d - now).unwrap_or_else(|e| e.into_inner()).0
                }
            };
        }
    }

    fn pop_adaptive(&self, deadline: Option<Instant>) -> Option<(T, Option<Instant>)> {
        let until = Instant::now() + ADAPTIVE_SPIN;
        let until = deadline.map_or(until, |d| d.min(until));
        let mut spins: u32 = 0;
        loop {
            if let Some(item) = self.try_pop() {
                return Some(item);
            }
            std::hint::spin_loop();
            spins = spins.wrapping_add(1);
            if spins.is_multiple_of(64) && Instant::now() >= until {
                break;
            }
        }
        // Park: `parked` is set under the lock, so a push either is seen in the queue here or
        // sees `parked` and notifies.
        let mut q = self.queue.lock().unwrap_or_else(|e| e.into_inner());
        self.parked.store(true, Ordering::SeqCst);
        let item = loop {
            if let Some(item) = q.pop_front() {
                self.pending.fetch_sub(1, Ordering::Release);
                break Some(item);
            }
            q = match deadline {
                None => self.ready.wait(q).unwrap_or_else(|e| e.into_inner()),
                Some(d) => {
                    let now = Instant::now();
                    if now >= d {
                        break None;
                    }
                    self.ready.wait_timeout(q, d - now).unwrap_or_else(|e| e.into_inner()).0
                }
            };
        };
        self.parked.store(false, Ordering::SeqCst);
        item
    }

    fn pop_spinning(&self, deadline: Option<Instant>) -> Option<(T, Option<Instant>)> {
        let mut spins: u32 = 0;
        let mut started: Option<Instant> = None;
        loop {
            if let Some(item) = self.try_pop() {
                return Some(item);
            }
            spins = spins.wrapping_add(1);
            if spins < PURE_SPINS {
                std::hint::spin_loop();
                continue;
            }
            // Let Zenoh's runtime threads (which deliver the message) run on this core:
            // on 2 cores, two processes spinning flat out starve them (p99 of ms).
            std::thread::yield_now();
            // Reading the clock costs ~25 ns: look at it every 64 polls only.
            if spins.is_multiple_of(64) {
                let now = Instant::now();
                if deadline.is_some_and(|d| now >= d) {
                    return self.try_pop();
                }
                // A long wait (start-up, pause) is not worth a core: poll every 100 µs.
                if now - *started.get_or_insert(now) > LONG_WAIT {
                    std::thread::sleep(Duration::from_micros(100));
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;

    #[test]
    fn both_strategies_deliver_in_order_and_time_out() {
        for strategy in [WaitStrategy::Block, WaitStrategy::Spin, WaitStrategy::Adaptive] {
            let inbox = Arc::new(Inbox::new(strategy));
            let producer = {
                let inbox = inbox.clone();
                std::thread::spawn(move || {
                    for i in 0..10_000u32 {
                        inbox.push(i);
                    }
                })
            };
            for i in 0..10_000u32 {
                assert_eq!(inbox.pop(Some(Instant::now() + Duration::from_secs(5))), Some(i));
            }
            producer.join().unwrap();
            let t = Instant::now();
            assert_eq!(inbox.pop(Some(t + Duration::from_millis(20))), None);
            assert!(t.elapsed() >= Duration::from_millis(20));
        }
    }

    #[test]
    fn a_stamped_inbox_tells_when_an_item_was_pushed() {
        for stamped in [false, true] {
            let inbox = Inbox::stamped(WaitStrategy::Block, stamped);
            let before = Instant::now();
            inbox.push(1u8);
            let (item, at) = inbox.pop_stamped(Some(Instant::now())).unwrap();
            assert_eq!(item, 1);
            match at {
                Some(at) => assert!(stamped && before <= at && at <= Instant::now()),
                None => assert!(!stamped),
            }
        }
    }
}
