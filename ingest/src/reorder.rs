//! The reorder buffer: holds poses up to a time window and releases them in time order.
//!
//! A pose with time `t` is released once a pose at least `window` newer has been seen (or the
//! input has ended), so poses that arrive up to `window` late are put back in order. A pose
//! older than `newest − window`, or older than one already released, cannot be placed and is
//! refused ([`Admit::Late`]); a second pose of a body at a time already held or just released
//! is refused too ([`Admit::Duplicate`]).
//!
//! Memory: the buffer holds the poses of one window — at a rate of `r` poses per second,
//! about `r · window + 1` — plus at most one message's poses; [`Reorder::new`]'s `max_len` caps
//! it whatever the times (past the cap the oldest pose is released early, and later poses older
//! than it are refused as late).

use std::cmp::{Ordering, Reverse};
use std::collections::{BinaryHeap, HashMap, HashSet};
use std::hash::{BuildHasherDefault, Hasher};

/// A multiply-rotate hasher (FxHash's) for small integer keys looked up per message (this
/// buffer's, the reader's channel ids): SipHash, the default, was ~3 % of the reading thread.
/// The keys are body indices, timestamps and channel ids, whose worst case is a slower lookup,
/// not a wrong one.
#[derive(Default, Clone, Copy)]
pub(crate) struct IntHasher(u64);

impl Hasher for IntHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(u64::from(b));
        }
    }
    fn write_u32(&mut self, n: u32) {
        self.write_u64(u64::from(n));
    }
    fn write_u64(&mut self, n: u64) {
        self.0 = (self.0.rotate_left(5) ^ n).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
    }
}

pub(crate) type IntBuild = BuildHasherDefault<IntHasher>;

/// Why a pose was not admitted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Admit {
    /// Admitted: call [`Reorder::push`].
    Accepted,
    /// Older than `floor`, the oldest time that can still be placed in order.
    Late { floor: u64 },
    /// The body already has a pose at this time.
    Duplicate,
}

struct Entry {
    time: u64,
    seq: u64,
    body: u32,
    /// Where the item waits in `Reorder::items`: the heap moves only these small keys around,
    /// not the items (sifting the items themselves was ~7 % of the reading thread's time).
    slot: usize,
}

impl PartialEq for Entry {
    fn eq(&self, other: &Self) -> bool {
        (self.time, self.seq) == (other.time, other.seq)
    }
}
impl Eq for Entry {}
impl PartialOrd for Entry {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Entry {
    /// By time, then arrival: poses of equal time keep their arrival order.
    fn cmp(&self, other: &Self) -> Ordering {
        (self.time, self.seq).cmp(&(other.time, other.seq))
    }
}

/// Time-ordered buffer of items (poses) of numbered bodies.
pub(crate) struct Reorder<T> {
    window_ns: u64,
    max_len: usize,
    heap: BinaryHeap<Reverse<Entry>>,
    items: Vec<Option<T>>,
    free_slots: Vec<usize>,
    next_seq: u64,
    newest: Option<u64>,
    last_released: Option<u64>,
    /// (body, time) of every held item.
    held: HashSet<(u32, u64), IntBuild>,
    /// Time of each body's last released item.
    released_by_body: HashMap<u32, u64, IntBuild>,
}

impl<T> Reorder<T> {
    /// A buffer releasing items `window_ns` behind the newest, holding at most `max_len` (≥ 1).
    pub(crate) fn new(window_ns: u64, max_len: usize) -> Self {
        Self {
            window_ns,
            max_len: max_len.max(1),
            heap: BinaryHeap::new(),
            items: Vec::new(),
            free_slots: Vec::new(),
            next_seq: 0,
            newest: None,
            last_released: None,
            held: HashSet::default(),
            released_by_body: HashMap::default(),
        }
    }

    /// The oldest time that can still be placed in order.
    pub(crate) fn floor(&self) -> Option<u64> {
        let behind_newest = self.newest.map(|n| n.saturating_sub(self.window_ns));
        match (behind_newest, self.last_released) {
            (Some(a), Some(b)) => Some(a.max(b)),
            (a, b) => a.or(b),
        }
    }

    /// Whether an item of `body` at `time` may be pushed.
    pub(crate) fn admit(&self, time: u64, body: u32) -> Admit {
        if let Some(floor) = self.floor()
            && time < floor
        {
            return Admit::Late { floor };
        }
        if self.held.contains(&(body, time)) || self.released_by_body.get(&body) == Some(&time) {
            return Admit::Duplicate;
        }
        Admit::Accepted
    }

    /// Adds an admitted item. Panics if [`Self::admit`] would not accept it (a broken invariant
    /// of the caller, not bad data).
    pub(crate) fn push(&mut self, time: u64, body: u32, item: T) {
        assert_eq!(
            self.admit(time, body),
            Admit::Accepted,
            "push without admit"
        );
        self.held.insert((body, time));
        self.newest = Some(self.newest.map_or(time, |n| n.max(time)));
        let seq = self.next_seq;
        self.next_seq += 1;
        let slot = match self.free_slots.pop() {
            Some(slot) => {
                self.items[slot] = Some(item);
                slot
            }
            None => {
                self.items.push(Some(item));
                self.items.len() - 1
            }
        };
        self.heap.push(Reverse(Entry {
            time,
            seq,
            body,
            slot,
        }));
    }

    /// The oldest item, if it is `window` behind the newest or the buffer is over its cap.
    pub(crate) fn pop_ready(&mut self) -> Option<(u64, T)> {
        let oldest = self.heap.peek()?.0.time;
        let newest = self.newest?;
        if oldest.saturating_add(self.window_ns) <= newest || self.heap.len() > self.max_len {
            self.pop()
        } else {
            None
        }
    }

    /// The oldest item, ready or not (at the end of the input).
    pub(crate) fn pop(&mut self) -> Option<(u64, T)> {
        let Reverse(entry) = self.heap.pop()?;
        self.held.remove(&(entry.body, entry.time));
        self.released_by_body.insert(entry.body, entry.time);
        self.last_released = Some(entry.time);
        let item = self.items[entry.slot].take();
        self.free_slots.push(entry.slot);
        assert!(item.is_some(), "a heap entry without its item");
        item.map(|item| (entry.time, item))
    }

    /// Items held.
    pub(crate) fn len(&self) -> usize {
        self.heap.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn drain<T>(r: &mut Reorder<T>) -> Vec<u64> {
        std::iter::from_fn(|| r.pop().map(|(t, _)| t)).collect()
    }

    #[test]
    fn reorders_within_the_window_and_refuses_beyond() {
        let mut r = Reorder::new(10, 1000);
        let mut out = Vec::new();
        for (t, body) in [
            (100, 0),
            (95, 1),
            (105, 0),
            (98, 2),
            (120, 0),
            (104, 1),
            (111, 2),
        ] {
            match r.admit(t, body) {
                Admit::Accepted => r.push(t, body, ()),
                Admit::Late { floor } => {
                    assert_eq!((t, floor), (104, 110), "only 104 arrives too late");
                    continue;
                }
                Admit::Duplicate => unreachable!(),
            }
            while let Some((t, ())) = r.pop_ready() {
                out.push(t);
            }
        }
        out.extend(drain(&mut r));
        assert_eq!(out, [95, 98, 100, 105, 111, 120]);
    }

    #[test]
    fn duplicates_held_or_just_released() {
        let mut r = Reorder::new(10, 1000);
        r.push(100, 7, ());
        assert_eq!(r.admit(100, 7), Admit::Duplicate);
        assert_eq!(
            r.admit(100, 8),
            Admit::Accepted,
            "another body may share the time"
        );
        r.push(110, 7, ());
        assert_eq!(r.pop_ready().map(|(t, ())| t), Some(100));
        // 100 was released: floor is 100, and body 7 already has 100.
        assert_eq!(r.admit(100, 7), Admit::Duplicate);
        assert_eq!(r.admit(100, 9), Admit::Accepted);
    }

    #[test]
    fn equal_times_keep_arrival_order() {
        let mut r = Reorder::new(0, 1000);
        for body in [3, 1, 2] {
            r.push(5, body, body);
        }
        let bodies: Vec<u32> = std::iter::from_fn(|| r.pop().map(|(_, b)| b)).collect();
        assert_eq!(bodies, [3, 1, 2]);
    }

    #[test]
    fn cap_releases_early_and_keeps_order() {
        let mut r = Reorder::new(u64::MAX / 2, 3);
        let mut out = Vec::new();
        for t in [10, 30, 20, 40, 50] {
            if r.admit(t, 0) == Admit::Accepted {
                r.push(t, 0, ());
            }
            while let Some((t, ())) = r.pop_ready() {
                out.push(t);
            }
            assert!(r.len() <= 3);
        }
        assert_eq!(r.admit(15, 1), Admit::Late { floor: 20 });
        out.extend(drain(&mut r));
        assert_eq!(out, [10, 20, 30, 40, 50]);
    }
}
