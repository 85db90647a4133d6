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

/// One CLEAR switch: `object` matched to track `to`, its last match having
/// been track `from` at step `since` (steps counted by
/// [`IdentityAccumulator::update`] from 1).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Switch {
    /// The object.
    pub object: usize,
    /// The track it was last matched to.
    pub from: usize,
    /// The track it is matched to now.
    pub to: usize,
    /// When it was last matched.
    pub since: usize,
}

/// The most steps before a switch in which its cause is looked for.
pub const CAUSE_WINDOW: usize = 50;

/// Why objects changed tracks (the account of identity switches): each
/// CLEAR switch counted once, by the first of these that happened to the
/// object or its tracks from 5 steps before its last match to the switch
/// (at most [`CAUSE_WINDOW`] steps).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct SwitchCauses {
    /// Its new track was started again (re-initialised from a detection) in
    /// that span: a restart took the object.
    pub restart: u64,
    /// Its old track was declared lost while still within the lost distance
    /// of it: a false declaration let it go.
    pub false_declaration: u64,
    /// Association confused it with another object (a detection taken by
    /// the other's track, or the other's taken by its own): two objects close
    /// in one camera's image.
    pub association: u64,
    /// Two reported tracks lay within the lost distance of one object (any
    /// object): tracks merged on one object, which leaves another uncovered.
    pub merged: u64,
    /// None of these.
    pub other: u64,
}

impl SwitchCauses {
    /// Counts one switch of cause `cause` (a name of [`cause_of`]).
    pub fn count(&mut self, cause: &str) {
        match cause {
            "restart" => self.restart += 1,
            "false_declaration" => self.false_declaration += 1,
            "association" => self.association += 1,
            "merged" => self.merged += 1,
            _ => self.other += 1,
        }
    }

    /// The sum of two accounts.
    pub fn add(&mut self, o: &SwitchCauses) {
        self.restart += o.restart;
        self.false_declaration += o.false_declaration;
        self.association += o.association;
        self.merged += o.merged;
        self.other += o.other;
    }
}

/// What one step leaves for the account of later switches.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StepCauses {
    /// Tracks started again.
    pub restarted: Vec<usize>,
    /// Tracks declared lost, each with the objects within the lost
    /// distance of its estimate then.
    pub declared: Vec<(usize, Vec<usize>)>,
    /// Per object: association confused it.
    pub confused: Vec<bool>,
    /// Per object: two or more reported tracks within the lost distance.
    pub crowded: Vec<bool>,
}

/// The cause of `s` (see [`SwitchCauses`]) from the history of the steps
/// before and at it, `history[k]` being step `first + k`.
pub fn cause_of(s: &Switch, history: &std::collections::VecDeque<StepCauses>, first: usize) -> &'static str {
    let now = first + history.len().saturating_sub(1);
    let from = s.since.saturating_sub(5).max(now.saturating_sub(CAUSE_WINDOW)).max(first);
    let span = || history.iter().skip(from - first);
    if span().any(|h| h.restarted.contains(&s.to)) {
        "restart"
    } else if span().any(|h| h.declared.iter().any(|(t, near)| *t == s.from && near.contains(&s.object))) {
        "false_declaration"
    } else if span().any(|h| h.confused.get(s.object).copied().unwrap_or(false)) {
        "association"
    } else if span().any(|h| h.crowded.iter().any(|&c| c)) {
        "merged"
    } else {
        "other"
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
    /// Steps so far, and per object the step of its last match.
    step: usize,
    last_step: Vec<usize>,
}

impl IdentityAccumulator {
    /// Adds one step: the objects' true positions and each track's reported
    /// estimate (`None`: declared lost), matchable within `radius`. Returns
    /// the step's switches.
    pub fn update(&mut self, truth: &[[f64; 2]], reported: &[Option<[f64; 2]>], radius: f64) -> Vec<Switch> {
        let mut switched = Vec::new();
        let (n, m) = (truth.len(), reported.len());
        if self.last.len() != n || self.tracks != m {
            self.last = vec![None; n];
            self.both = vec![0; n * m];
            self.tracks = m;
            self.last_step = vec![0; n];
        }
        self.step += 1;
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
                self.last_step[o] = self.step;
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
                if let Some(l) = self.last[o].filter(|&l| l != h) {
                    self.counts.switches += 1;
                    switched.push(Switch { object: o, from: l, to: h, since: self.last_step[o] });
                }
                self.last[o] = Some(h);
                self.last_step[o] = self.step;
                object_done[o] = true;
                track_done[h] = true;
                self.counts.matches += 1;
            }
        }
        // 3. Misses and false positives.
        self.counts.misses += object_done.iter().filter(|&&d| !d).count() as u64;
        self.counts.false_positives += present.iter().filter(|&&h| !track_done[h]).count() as u64;
        switched
    }

    /// The accumulator's step count when object `o` was last matched (steps
    /// counted from 1 by [`Self::update`]; 0: never).
    pub fn last_matched(&self, o: usize) -> usize {
        self.last_step.get(o).copied().unwrap_or(0)
    }

    /// Steps given to [`Self::update`].
    pub fn steps(&self) -> usize {
        self.step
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
        assert!(acc.update(&truth, &[Some([0.0, 0.01]), Some([1.0, 0.01])], 0.05).is_empty());
        let switched = acc.update(&truth, &[Some([1.0, 0.0]), Some([0.0, 0.0])], 0.05);
        let sw = |object, from, to| Switch { object, from, to, since: 1 };
        assert_eq!(switched, vec![sw(0, 0, 1), sw(1, 1, 0)]);
        assert!(acc.update(&truth, &[Some([1.0, 0.02]), None], 0.05).is_empty());
        assert_eq!((acc.last_matched(0), acc.last_matched(1), acc.steps()), (2, 3, 3));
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

    /// Each cause found in the span before a switch, in the order of
    /// [`SwitchCauses`], and none outside it.
    #[test]
    fn switch_causes_are_found_in_the_span_before_the_switch() {
        use std::collections::VecDeque;
        let step = |f: &dyn Fn(&mut StepCauses)| {
            let mut c = StepCauses { confused: vec![false; 2], crowded: vec![false; 2], ..StepCauses::default() };
            f(&mut c);
            c
        };
        let quiet = || step(&|_| {});
        let switch = Switch { object: 0, from: 0, to: 1, since: 8 };
        // History of steps 1..=10; the span is steps 3..=10.
        let with = |k: usize, f: &dyn Fn(&mut StepCauses)| -> VecDeque<StepCauses> {
            (1..=10).map(|t| if t == k { step(f) } else { quiet() }).collect()
        };
        assert_eq!(cause_of(&switch, &with(4, &|c| c.restarted.push(1)), 1), "restart");
        assert_eq!(cause_of(&switch, &with(4, &|c| c.restarted.push(0)), 1), "other");
        assert_eq!(cause_of(&switch, &with(9, &|c| c.declared.push((0, vec![0]))), 1), "false_declaration");
        assert_eq!(cause_of(&switch, &with(9, &|c| c.declared.push((0, vec![1]))), 1), "other");
        assert_eq!(cause_of(&switch, &with(10, &|c| c.confused[0] = true), 1), "association");
        assert_eq!(cause_of(&switch, &with(10, &|c| c.confused[1] = true), 1), "other");
        assert_eq!(cause_of(&switch, &with(5, &|c| c.crowded[1] = true), 1), "merged");
        assert_eq!(cause_of(&switch, &with(2, &|c| c.restarted.push(1)), 1), "other", "before the span");
        let mut account = SwitchCauses::default();
        for cause in ["restart", "merged", "other", "restart"] {
            account.count(cause);
        }
        assert_eq!((account.restart, account.merged, account.other), (2, 1, 1));
    }
}
