//! The streamed top-k of every search (SPEC 1.5's tie rule).

use std::sync::atomic::{AtomicU64, Ordering};

/// The k best `(score, key)` pairs seen so far; "better" is a higher score,
/// then a smaller key (the lexicographic tie rule of SPEC 1.5).
///
/// A threshold buffer: entries that beat the current floor go into an
/// unsorted buffer of at most 2k, which is cut back to its k best with a
/// linear-time selection when it fills, raising the floor. An offer is
/// amortised O(1) whatever k is (a sorted insertion costs O(k), which made
/// `--top 100000` take minutes). NaN scores never enter.
#[derive(Debug, Clone)]
pub struct TopK {
    k: usize,
    /// Candidates for the k best, unsorted; at most 2k.
    buf: Vec<(f64, u64)>,
    /// The worst of the k best at the last cut: an entry must beat it.
    floor: Option<(f64, u64)>,
    /// The best entry seen.
    best: Option<(f64, u64)>,
}

impl TopK {
    /// An empty set keeping at most `k` (≥ 1) entries.
    pub fn new(k: usize) -> TopK {
        let k = k.max(1);
        TopK { k, buf: Vec::with_capacity((2 * k).min(64)), floor: None, best: None }
    }

    #[inline(always)]
    fn better(a: (f64, u64), b: (f64, u64)) -> bool {
        a.0 > b.0 || (a.0 == b.0 && a.1 < b.1)
    }

    fn order(a: &(f64, u64), b: &(f64, u64)) -> std::cmp::Ordering {
        b.0.total_cmp(&a.0).then(a.1.cmp(&b.1))
    }

    /// A score an entry must reach to enter (−∞ until k entries were seen):
    /// a lower bound of the current k-th best, so filtering by it loses nothing.
    #[inline(always)]
    pub fn threshold(&self) -> f64 {
        self.floor.map_or(f64::NEG_INFINITY, |f| f.0)
    }

    /// The `k` it keeps.
    pub fn capacity(&self) -> usize {
        self.k
    }

    /// Entries held: min(seen, k).
    pub fn len(&self) -> usize {
        self.buf.len().min(self.k)
    }

    /// Whether nothing entered yet.
    pub fn is_empty(&self) -> bool {
        self.buf.is_empty()
    }

    /// The best entry.
    pub fn best(&self) -> Option<(f64, u64)> {
        self.best
    }

    /// Offers one entry.
    #[inline]
    pub fn offer(&mut self, score: f64, key: u64) {
        let e = (score, key);
        if score.is_nan() || self.floor.is_some_and(|f| !Self::better(e, f)) {
            return;
        }
        if self.best.is_none_or(|b| Self::better(e, b)) {
            self.best = Some(e);
        }
        self.buf.push(e);
        if self.buf.len() == 2 * self.k || (self.floor.is_none() && self.buf.len() == self.k) {
            self.cut();
        }
    }

    /// Keeps the k best of the buffer and raises the floor to the k-th.
    fn cut(&mut self) {
        if self.buf.len() > self.k {
            self.buf.select_nth_unstable_by(self.k - 1, Self::order);
            self.buf.truncate(self.k);
        }
        self.floor = self.buf.iter().copied().max_by(Self::order);
    }

    /// Merges another set into this one.
    pub fn merge(mut self, other: TopK) -> TopK {
        for (s, key) in other.buf {
            self.offer(s, key);
        }
        self
    }

    /// The k best entries, best first.
    pub fn sorted(&self) -> Vec<(f64, u64)> {
        let mut v = self.buf.clone();
        v.sort_unstable_by(Self::order);
        v.truncate(self.k);
        v
    }
}

/// An `f64` maximum shared between threads (an incumbent score, or a floor
/// every thread may prune below).
pub(crate) struct SharedMax(AtomicU64);

impl SharedMax {
    pub(crate) fn new(v: f64) -> SharedMax {
        SharedMax(AtomicU64::new(v.to_bits()))
    }
    pub(crate) fn get(&self) -> f64 {
        f64::from_bits(self.0.load(Ordering::Relaxed))
    }
    /// Raises the maximum to `v`; whether it rose.
    pub(crate) fn raise(&self, v: f64) -> bool {
        let mut cur = self.0.load(Ordering::Relaxed);
        while v > f64::from_bits(cur) {
            match self.0.compare_exchange_weak(cur, v.to_bits(), Ordering::Relaxed, Ordering::Relaxed) {
                Ok(_) => return true,
                Err(now) => cur = now,
            }
        }
        false
    }
}

#[cfg(test)]
mod topk_tests {
    use super::TopK;
    use rand_chacha::ChaCha8Rng;
    use rand_core::{Rng, SeedableRng};

    /// Against a full sort, on random streams with many ties and NaNs, for
    /// k from 1 to past the stream's length; merged halves too.
    #[test]
    fn top_k_matches_a_full_sort() {
        let seed = crate::generate::test_seed("top_k_matches_a_full_sort");
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        for k in [1usize, 2, 3, 7, 64, 500, 2000] {
            let n = 1 + (rng.next_u64() % 1500) as usize;
            let stream: Vec<(f64, u64)> = (0..n as u64)
                .map(|key| {
                    let r = rng.next_u64();
                    let s = if r % 50 == 0 { f64::NAN } else { (r % 97) as f64 - 40.0 };
                    (s, key ^ (r >> 40))
                })
                .collect();
            let mut want: Vec<(f64, u64)> = stream.iter().copied().filter(|e| !e.0.is_nan()).collect();
            want.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
            want.truncate(k);
            let mut whole = TopK::new(k);
            let (mut left, mut right) = (TopK::new(k), TopK::new(k));
            for (i, &(s, key)) in stream.iter().enumerate() {
                whole.offer(s, key);
                if i % 2 == 0 {
                    left.offer(s, key)
                } else {
                    right.offer(s, key)
                }
                assert!(whole.threshold() <= whole.sorted().last().map_or(f64::INFINITY, |e| e.0));
            }
            assert_eq!(whole.sorted(), want, "k {k}");
            assert_eq!(whole.len(), want.len());
            assert_eq!(whole.best(), want.first().copied());
            assert_eq!(left.merge(right).sorted(), want, "k {k}, merged");
        }
    }
}
