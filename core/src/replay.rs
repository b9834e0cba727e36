//! The experience replay buffer and the transition it stores.

use rand::Rng;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::state::State;

/// One step of experience: `(s_t, a_t, R_t, Cr, s_{t+1})`.
///
/// `reward` is R_t, measured on the observation that follows `action`; `cr` is the anticipation
/// term (0 without anticipation), weighted by k only when the Bellman target is formed.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Transition {
    /// State in which the action was taken.
    pub state: State,
    /// Index of the action taken (into [`ACTIONS_RADPS`](crate::ACTIONS_RADPS)).
    pub action: usize,
    /// Immediate reward R_t.
    pub reward: f32,
    /// Anticipation term Cr.
    pub cr: f32,
    /// State observed after the action.
    pub next_state: State,
}

/// A replay buffer cannot be empty-capacity.
#[derive(Debug, Error, Clone, PartialEq, Eq)]
#[error("a replay buffer needs a capacity of at least 1")]
pub struct ZeroCapacityError;

/// A fixed-capacity ring of experience: once full, each push overwrites the oldest item.
#[derive(Clone, Debug)]
pub struct ReplayBuffer<T: Clone> {
    items: Vec<T>,
    capacity: usize,
    /// Slot the next push writes once full (= index of the oldest item).
    next: usize,
}

impl<T: Clone> ReplayBuffer<T> {
    /// An empty buffer holding at most `capacity` items (the paper's size is unstated;
    /// docs/design.md §2 uses 10 000).
    pub fn new(capacity: usize) -> Result<Self, ZeroCapacityError> {
        if capacity == 0 {
            return Err(ZeroCapacityError);
        }
        Ok(Self {
            items: Vec::with_capacity(capacity.min(1 << 20)),
            capacity,
            next: 0,
        })
    }

    /// Adds `item`, overwriting the oldest one if the buffer is full.
    pub fn push(&mut self, item: T) {
        if self.items.len() < self.capacity {
            self.items.push(item);
        } else {
            self.items[self.next] = item;
            self.next = (self.next + 1) % self.capacity;
        }
    }

    /// Number of items held.
    pub fn len(&self) -> usize {
        self.items.len()
    }

    /// Whether nothing was pushed yet.
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// Maximum number of items held.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Removes every item.
    pub fn clear(&mut self) {
        self.items.clear();
        self.next = 0;
    }

    /// Items from oldest to newest.
    pub fn iter(&self) -> impl Iterator<Item = &T> {
        let (newer, older) = self.items.split_at(self.next);
        older.iter().chain(newer)
    }

    /// `batch` items drawn uniformly **with replacement** (one `random_range(0..len)` per item,
    /// so a seeded `rng` gives the same batch in every language binding). Empty if the buffer is.
    pub fn sample(&self, batch: usize, rng: &mut impl Rng) -> Vec<T> {
        self.sample_refs(batch, rng).into_iter().cloned().collect()
    }

    /// As [`ReplayBuffer::sample`], without cloning (same draws for the same `rng` state).
    pub fn sample_refs(&self, batch: usize, rng: &mut impl Rng) -> Vec<&T> {
        if self.items.is_empty() {
            return Vec::new();
        }
        (0..batch)
            .map(|_| &self.items[rng.random_range(0..self.items.len())])
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    use super::*;

    #[test]
    fn capacity_wraps_oldest_first() {
        let mut b = ReplayBuffer::new(3).unwrap();
        assert!(b.is_empty());
        for i in 0..5 {
            b.push(i);
        }
        assert_eq!(b.len(), 3);
        assert_eq!(b.capacity(), 3);
        assert_eq!(b.iter().copied().collect::<Vec<_>>(), vec![2, 3, 4]);
        b.push(5);
        assert_eq!(b.iter().copied().collect::<Vec<_>>(), vec![3, 4, 5]);
        b.clear();
        assert!(b.is_empty());
        b.push(9);
        assert_eq!(b.iter().copied().collect::<Vec<_>>(), vec![9]);
        assert_eq!(ReplayBuffer::<u8>::new(0).unwrap_err(), ZeroCapacityError);
    }

    #[test]
    fn seeded_sampling_is_deterministic() {
        let mut b = ReplayBuffer::new(100).unwrap();
        for i in 0..250u32 {
            b.push(i);
        }
        let s1 = b.sample(32, &mut ChaCha8Rng::seed_from_u64(5));
        let s2 = b.sample(32, &mut ChaCha8Rng::seed_from_u64(5));
        assert_eq!(s1, s2);
        assert_eq!(s1.len(), 32);
        assert!(s1.iter().all(|&v| (150..250).contains(&v)));
        let r: Vec<u32> = b
            .sample_refs(32, &mut ChaCha8Rng::seed_from_u64(5))
            .into_iter()
            .copied()
            .collect();
        assert_eq!(r, s1);
        assert!(ReplayBuffer::<u8>::new(4)
            .unwrap()
            .sample(8, &mut ChaCha8Rng::seed_from_u64(0))
            .is_empty());
    }

    #[test]
    fn sampling_is_roughly_uniform() {
        let mut b = ReplayBuffer::new(10).unwrap();
        for i in 0..10usize {
            b.push(i);
        }
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let mut counts = [0usize; 10];
        let n = 100_000;
        for v in b.sample(n, &mut rng) {
            counts[v] += 1;
        }
        // Expected 10 000 each, σ ≈ 95.
        for c in counts {
            assert!((c as i64 - 10_000).abs() < 500, "{counts:?}");
        }
    }

    #[test]
    fn transition_serde_round_trip() {
        let t = Transition {
            state: [0.1; 11],
            action: 2,
            reward: -0.2,
            cr: 0.2,
            next_state: [0.3; 11],
        };
        let json = serde_json::to_string(&t).unwrap();
        assert_eq!(serde_json::from_str::<Transition>(&json).unwrap(), t);
    }
}
