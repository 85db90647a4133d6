//! The CLEAR MOT accuracy (Bernardin & Stiefelhagen 2008) and the identity
//! measures (Ristani et al. 2016) of a run, as py-motmetrics 1.4 computes
//! them (`MOTAccumulator.update`, `id_global_assignment`), with the objects
//! as ground truth, the reported tracks (not declared lost) as hypotheses,
//! each named by its track label, and `mm.distances.norm2squared_matrix`
//! with `max_d2 = r²`: a pair is matchable when the estimate lies within
//! the coverage radius `r` of the object. `tests/python/test_lasting.py`
//! checks both against py-motmetrics on closed-loop runs.
//!
//! Per step (steps 1..=N):
//! 1. every object keeps the track it was last matched to (ever) if that
//!    track is reported and matchable, objects in label order;
//! 2. the rest are matched by the assignment of most pairs, then least
//!    total squared distance; a match to another track than the object's
//!    last is a **switch**;
//! 3. unmatched objects are misses, unmatched tracks false positives.
//!
//! `MOTA = 1 − (misses + switches + false positives) / objects`, summed over
//! the steps. `IDF1 = 2 IDTP / (objects + hypotheses)`, where IDTP is the
//! largest number of (step, object) pairs that one fixed assignment of
//! tracks to objects makes matchable.

use crate::tracking::tracker::hungarian;

/// The counts of one run (or of many, summed).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct IdentityCounts {
    /// Ground-truth instances: (step, object) pairs.
    pub objects: u64,
    /// Hypothesis instances: (step, reported track) pairs.
    pub hypotheses: u64,
    /// Matched pairs (CLEAR MOT).
    pub matches: u64,
    /// Objects left unmatched.
    pub misses: u64,
    /// Tracks left unmatched.
    pub false_positives: u64,
    /// Matches to another track than the object's last (CLEAR MOT's switches).
    pub switches: u64,
    /// The identity true positives of the best fixed assignment.
    pub idtp: u64,
}

impl IdentityCounts {
    /// `1 − (misses + switches + false positives) / objects` (1 with none).
    pub fn mota(&self) -> f64 {
        1.0 - (self.misses + self.switches + self.false_positives) as f64 / self.objects.max(1) as f64
    }

    /// `2 IDTP / (objects + hypotheses)` (0 with none).
    pub fn idf1(&self) -> f64 {
        if self.objects + self.hypotheses == 0 {
            0.0
        } else {
            2.0 * self.idtp as f64 / (self.objects + self.hypotheses) as f64
        }
    }

    /// The sum of two runs' counts.
    pub fn add(&mut self, other: &IdentityCounts) {
        self.objects += other.objects;
        self.hypotheses += other.hypotheses;
        self.matches += other.matches;
        self.misses += other.misses;
        self.false_positives += other.false_positives;
        self.switches += other.switches;
        self.idtp += other.idtp;
    }
}

/// One run's accumulator.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct IdentityAccumulator {
    counts: IdentityCounts,
    /// Per object, the track it was last matched to.
    last: Vec<Option<usize>>,
    /// `both[o · tracks + h]`: steps in which object `o` and track `h` were
    /// matchable (the identity measures' co-occurrences).
    both: Vec<u64>,
    tracks: usize,
}

impl IdentityAccumulator {
    /// Adds one step: the objects' true positions and each track's reported
    /// estimate (`None`: declared lost), matchable within `radius`.
    pub fn update(&mut self, truth: &[[f64; 2]], reported: &[Option<[f64; 2]>], radius: f64) {
        let (n, m) = (truth.len(), reported.len());
        if self.last.len() != n || self.tracks != m {
            self.last = vec![None; n];
            self.both = vec![0; n * m];
            self.tracks = m;
        }
        let r2 = radius * radius;
        // Squared distances, `None` where not matchable (or not reported).
        let d2: Vec<Option<f64>> = truth
            .iter()
            .flat_map(|x| {
                reported
                    .iter()
                    .map(move |y| y.map(|y| (x[0] - y[0]).powi(2) + (x[1] - y[1]).powi(2)).filter(|&d| d <= r2))
            })
            .collect();
        let present: Vec<usize> = (0..m).filter(|&h| reported[h].is_some()).collect();
        self.counts.objects += n as u64;
        self.counts.hypotheses += present.len() as u64;
        for (k, d) in d2.iter().enumerate() {
            self.both[k] += d.is_some() as u64;
        }
        let (mut object_done, mut track_done) = (vec![false; n], vec![false; m]);
        // 1. Keep each object's last match where it still holds.
        for o in 0..n {
            if let Some(h) = self.last[o].filter(|&h| !track_done[h] && d2[o * m + h].is_some()) {
                object_done[o] = true;
                track_done[h] = true;
                self.counts.matches += 1;
            }
        }
        // 2. The rest: most pairs, then least total d² (motmetrics' expensive
        //    edges: an unmatchable pair costs more than any matching of
        //    matchable ones).
        let rows: Vec<usize> = (0..n).filter(|&o| !object_done[o]).collect();
        let cols: Vec<usize> = present.iter().copied().filter(|&h| !track_done[h]).collect();
        if !rows.is_empty() && !cols.is_empty() {
            let size = rows.len().max(cols.len());
            let worst = r2.max(f64::MIN_POSITIVE);
            let infeasible = (2 * size) as f64 * worst + 1.0;
            let mut cost = vec![infeasible; size * size];
            for (a, &o) in rows.iter().enumerate() {
                for (b, &h) in cols.iter().enumerate() {
                    if let Some(d) = d2[o * m + h] {
                        cost[a * size + b] = d;
                    }
                }
            }
            for (a, b) in hungarian(&cost, size).into_iter().enumerate().take(rows.len()) {
                let Some(&h) = cols.get(b) else { continue };
                let o = rows[a];
                if d2[o * m + h].is_none() {
                    continue;
                }
                if self.last[o].is_some_and(|l| l != h) {
                    self.counts.switches += 1;
                }
                self.last[o] = Some(h);
                object_done[o] = true;
                track_done[h] = true;
                self.counts.matches += 1;
            }
        }
        // 3. Misses and false positives.
        self.counts.misses += object_done.iter().filter(|&&d| !d).count() as u64;
        self.counts.false_positives += present.iter().filter(|&&h| !track_done[h]).count() as u64;
    }

    /// The run's counts, IDTP from the best fixed assignment of tracks to
    /// objects (the assignment maximising the matchable co-occurrences).
    pub fn counts(&self) -> IdentityCounts {
        let (n, m) = (self.last.len(), self.tracks);
        let mut out = self.counts.clone();
        let size = n.max(m);
        if size > 0 {
            let most = self.both.iter().copied().max().unwrap_or(0);
            let mut cost = vec![most as f64; size * size];
            for o in 0..n {
                for h in 0..m {
                    cost[o * size + h] = (most - self.both[o * m + h]) as f64;
                }
            }
            out.idtp = hungarian(&cost, size)
                .into_iter()
                .enumerate()
                .filter(|&(o, h)| o < n && h < m)
                .map(|(o, h)| self.both[o * m + h])
                .sum();
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Three steps worked by hand: the tracks trade objects at step 2 (two
    /// switches), and at step 3 track 1 is lost (a miss) while track 0 keeps
    /// object 1. The best fixed assignment (object 0 ↔ track 1, object 1 ↔
    /// track 0) has 1 + 2 matchable co-occurrences.
    #[test]
    fn a_trade_of_objects_counts_as_motmetrics_does() {
        let mut acc = IdentityAccumulator::default();
        let truth = [[0.0, 0.0], [1.0, 0.0]];
        acc.update(&truth, &[Some([0.0, 0.01]), Some([1.0, 0.01])], 0.05);
        acc.update(&truth, &[Some([1.0, 0.0]), Some([0.0, 0.0])], 0.05);
        acc.update(&truth, &[Some([1.0, 0.02]), None], 0.05);
        let c = acc.counts();
        let want = IdentityCounts {
            objects: 6,
            hypotheses: 5,
            matches: 5,
            misses: 1,
            false_positives: 0,
            switches: 2,
            idtp: 3,
        };
        assert_eq!(c, want);
        assert_eq!(c.mota(), 0.5);
        assert_eq!(c.idf1(), 6.0 / 11.0);
        // A track that lies beyond the radius of every object is a false
        // positive, and its object a miss.
        let mut far = IdentityAccumulator::default();
        far.update(&[[0.0, 0.0]], &[Some([0.1, 0.0])], 0.05);
        let c = far.counts();
        assert_eq!((c.misses, c.false_positives, c.matches, c.idtp), (1, 1, 0, 0));
    }
}
