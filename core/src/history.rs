//! The rolling feature history an agent feeds its LSTM online.

use std::collections::VecDeque;

use crate::dataset::{HistoryRow, FEATURE_LEN, WINDOW_LEN};

/// The last `len` rows of consecutive ticks. A tick that does not follow the previous one (a gap,
/// a repeat, a restart) empties the history first, so a full history is always a window the
/// LSTM was trained on (see [`windows`](crate::windows)).
#[derive(Clone, Debug)]
pub struct RollingHistory {
    len: usize,
    rows: VecDeque<[f32; FEATURE_LEN]>,
    last_tick: Option<u64>,
}

impl Default for RollingHistory {
    /// The paper's 20-tick window.
    fn default() -> Self {
        Self::new(WINDOW_LEN)
    }
}

impl RollingHistory {
    /// An empty history of `len` ticks (at least 1).
    pub fn new(len: usize) -> Self {
        let len = len.max(1);
        Self {
            len,
            rows: VecDeque::with_capacity(len + 1),
            last_tick: None,
        }
    }

    /// Appends a row; see the type docs for gaps.
    pub fn push(&mut self, row: &HistoryRow) {
        if self.last_tick.and_then(|t| t.checked_add(1)) != Some(row.tick) {
            self.rows.clear();
        }
        self.rows.push_back(row.features);
        if self.rows.len() > self.len {
            self.rows.pop_front();
        }
        self.last_tick = Some(row.tick);
    }

    /// Forgets everything.
    pub fn clear(&mut self) {
        self.rows.clear();
        self.last_tick = None;
    }

    /// Number of rows held.
    pub fn len(&self) -> usize {
        self.rows.len()
    }

    /// Whether no row is held.
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// Whether `len` consecutive rows are held (a prediction can be made).
    pub fn is_full(&self) -> bool {
        self.rows.len() == self.len
    }

    /// The window, oldest first, once full.
    pub fn window(&self) -> Option<Vec<[f32; FEATURE_LEN]>> {
        self.is_full().then(|| self.rows.iter().copied().collect())
    }

    /// The window flattened row-major (`len × 8`), once full.
    pub fn flat(&self) -> Option<Vec<f32>> {
        self.is_full()
            .then(|| self.rows.iter().flatten().copied().collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(tick: u64) -> HistoryRow {
        HistoryRow {
            tick,
            features: [tick as f32; FEATURE_LEN],
        }
    }

    #[test]
    fn fills_slides_and_resets_on_gaps() {
        let mut h = RollingHistory::new(3);
        assert!(h.window().is_none());
        for t in 0..3 {
            assert!(!h.is_full());
            h.push(&row(t));
        }
        assert!(h.is_full());
        h.push(&row(3));
        let w = h.window().unwrap();
        assert_eq!(
            w.iter().map(|r| r[0]).collect::<Vec<_>>(),
            vec![1.0, 2.0, 3.0]
        );
        assert_eq!(h.flat().unwrap().len(), 24);
        h.push(&row(5)); // gap
        assert_eq!(h.len(), 1);
        h.push(&row(5)); // repeat
        assert_eq!(h.len(), 1);
        h.clear();
        assert!(h.is_empty());
        assert_eq!(RollingHistory::default().len, WINDOW_LEN);
    }
}
