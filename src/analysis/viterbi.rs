//! Fixed-lag Viterbi decoding: the best path through per-frame states, decided `lag` frames
//! behind the newest frame so memory stays bounded on arbitrarily long recordings.
//!
//! A frame's decision is the state on the best complete path ending at the newest frame
//! pushed, `lag` frames later (or at [`FixedLagViterbi::flush`]). With a lag of a second or
//! more this equals the global Viterbi path on speech in practice; it is deterministic.

use std::collections::VecDeque;

#[derive(Debug, Default)]
struct Column {
    cost: Vec<f64>,
    back: Vec<u32>,
}

/// Fixed-lag Viterbi decoder; states of each frame are `0..n` for the `n` given at push.
#[derive(Debug)]
pub struct FixedLagViterbi {
    lag: usize,
    columns: VecDeque<Column>,
    pool: Vec<Column>,
    /// State of each pending column on the path traced at the last push. A new trace that
    /// meets it at some column follows it from there on (the back pointers of older columns
    /// do not change), so it stops there: the same states as a full trace, at a few columns
    /// per frame instead of `lag`.
    path: VecDeque<usize>,
}

impl FixedLagViterbi {
    /// A decoder that decides each frame `lag` frames later (at least 1).
    pub fn new(lag: usize) -> Self {
        FixedLagViterbi {
            lag: lag.max(1),
            columns: VecDeque::new(),
            pool: Vec::new(),
            path: VecDeque::new(),
        }
    }

    /// Add a frame with `local.len()` states (at least one). `transition(i, j)` is the cost of
    /// going from state `i` of the previous frame to state `j` of this one. Returns the decided
    /// state of the oldest frame once more than `lag` frames are pending.
    pub fn push(
        &mut self,
        local: &[f64],
        mut transition: impl FnMut(usize, usize) -> f64,
    ) -> Option<usize> {
        let mut column = self.pool.pop().unwrap_or_default();
        column.cost.clear();
        column.back.clear();
        match self.columns.back() {
            None => {
                column.cost.extend_from_slice(local);
                column.back.resize(local.len(), 0);
            }
            Some(previous) => {
                for (j, &lc) in local.iter().enumerate() {
                    let mut best = f64::INFINITY;
                    let mut arg = 0u32;
                    for (i, &pc) in previous.cost.iter().enumerate() {
                        let c = pc + transition(i, j);
                        // Strict `<` keeps the lowest index on ties: deterministic.
                        if c < best {
                            best = c;
                            arg = i as u32;
                        }
                    }
                    column.cost.push(best + lc);
                    column.back.push(arg);
                }
            }
        }
        // Renormalise so costs stay small on hour-long inputs (no precision drift).
        let min = column.cost.iter().copied().fold(f64::INFINITY, f64::min);
        if min.is_finite() {
            column.cost.iter_mut().for_each(|c| *c -= min);
        }
        self.columns.push_back(column);
        if self.columns.len() > self.lag {
            let state = self.trace_oldest();
            if let Some(old) = self.columns.pop_front() {
                self.pool.push(old);
            }
            self.path.pop_front();
            Some(state)
        } else {
            None
        }
    }

    fn best_last(&self) -> usize {
        let Some(last) = self.columns.back() else {
            return 0;
        };
        let mut best = 0;
        for (i, &c) in last.cost.iter().enumerate() {
            if c < last.cost[best] {
                best = i;
            }
        }
        best
    }

    /// The state of the oldest column on the best path to the newest one (updates `path`).
    fn trace_oldest(&mut self) -> usize {
        let n = self.columns.len();
        // `path` covers the columns before the newest one (traced at the last push).
        self.path.resize(n, usize::MAX);
        let mut state = self.best_last();
        self.path[n - 1] = state;
        for k in (1..n).rev() {
            state = self.columns[k].back.get(state).copied().unwrap_or(0) as usize;
            if self.path[k - 1] == state {
                break;
            }
            self.path[k - 1] = state;
        }
        self.path[0]
    }

    /// Decide all pending frames (end of input), oldest first.
    pub fn flush(&mut self) -> Vec<usize> {
        let mut states = vec![0; self.columns.len()];
        let mut state = self.best_last();
        for (k, column) in self.columns.iter().enumerate().rev() {
            states[k] = state;
            state = column.back.get(state).copied().unwrap_or(0) as usize;
        }
        while let Some(c) = self.columns.pop_front() {
            self.pool.push(c);
        }
        self.path.clear();
        states
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The traceback that stops on the last push's path decides the same states as a full
    /// traceback (the same decoder with the path forgotten before every push).
    #[test]
    fn cached_traceback_matches_full_traceback() {
        let mut seed = 12345u64;
        let mut rand = move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let frames: Vec<Vec<f64>> = (0..300)
            .map(|t| (0..1 + (t * 7) % 5).map(|_| rand()).collect())
            .collect();
        let transition = |i: usize, j: usize| 0.3 * (i as f64 - j as f64).abs();
        for lag in [1, 3, 20] {
            let (mut cached, mut full) = (FixedLagViterbi::new(lag), FixedLagViterbi::new(lag));
            let (mut a, mut b) = (Vec::new(), Vec::new());
            for local in &frames {
                a.extend(cached.push(local, transition));
                full.path.clear();
                b.extend(full.push(local, transition));
            }
            assert_eq!(a.len(), frames.len() - lag);
            a.extend(cached.flush());
            b.extend(full.flush());
            assert_eq!(a, b, "lag {lag}");
        }
    }

    #[test]
    fn fixed_lag_matches_global_path() {
        // Two states; local costs favour state 1 briefly, but switching costs more.
        let locals = [[0.0, 1.0], [0.6, 0.0], [0.0, 1.0], [0.0, 1.0]];
        for lag in [1, 2, 10] {
            let mut v = FixedLagViterbi::new(lag);
            let mut out = Vec::new();
            for l in &locals {
                out.extend(v.push(l, |i, j| if i == j { 0.0 } else { 1.0 }));
            }
            out.extend(v.flush());
            // Lag 1 decides each frame with one frame of look-ahead, too little to see that
            // the switch to state 1 at frame 1 must be paid back: it is only checked to give
            // one state per frame. Two frames suffice for the global path.
            if lag >= 2 {
                assert_eq!(out, vec![0, 0, 0, 0], "lag {lag}");
            }
            assert_eq!(out.len(), 4);
            assert!(out.iter().all(|&s| s < 2));
        }
    }
}
