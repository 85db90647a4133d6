//! Why tracks are lost: per step and object, what the tracker did with the
//! object's detections (a byte of [`StepEvents`]), and, for every track lost
//! at the end of a run, the step it was lost and its first cause.
//!
//! A track is **lost** when its final position error exceeds the lost
//! distance (the closed loop's criterion). It was lost at the first step of
//! its final spell above that distance. Its **window** runs from just after
//! the last step at which its error was at most half the lost distance (the
//! last time it was surely on its object) to the step it was lost. The first
//! of these events in the window is the cause (on the same step, in this
//! order):
//!
//! * **association**: the track took another object's detection, or another
//!   track took this object's detection (eq. 13's nearest neighbour confused
//!   the two);
//! * **gated out**: a camera detected the object but the detection fell
//!   outside every gate, its own track's included, and updated nothing;
//! * **range**: the object's detections came from one camera only for
//!   [`RANGE_SPELL`] steps in a row (one bearing-only camera leaves the
//!   range unobserved and the estimate slides along the ray);
//! * **out of view**: no camera detected the object from some step on to the
//!   end of the run, and that spell began by the step it was lost;
//! * **other**: none of these (it drifted while seen by two cameras, or was
//!   unseen for a spell and found again too late).

use serde::Serialize;

/// Consecutive steps seen by a single camera that count as a range
/// divergence (1 s at the paper's Δt = 0.05).
pub const RANGE_SPELL: usize = 20;

/// What happened to one object's detections in one step, packed in a byte.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct StepEvents(pub u8);

impl StepEvents {
    const VIEWS: u8 = 0b0000_0111;
    const DETECTED: u8 = 1 << 3;
    const CONFUSED: u8 = 1 << 4;
    const GATED: u8 = 1 << 5;

    /// A camera detected the object.
    pub fn detected(&mut self) {
        self.0 |= Self::DETECTED;
    }
    /// The object's own detection updated its track (one more camera; the
    /// count saturates at 7).
    pub fn own_update(&mut self) {
        if self.0 & Self::VIEWS < Self::VIEWS {
            self.0 += 1;
        }
    }
    /// The track took another object's detection, or another track took this one's.
    pub fn confused(&mut self) {
        self.0 |= Self::CONFUSED;
    }
    /// A detection of the object updated no track (outside every gate).
    pub fn gated(&mut self) {
        self.0 |= Self::GATED;
    }
    /// Cameras whose detection of the object updated its own track.
    pub fn own_views(self) -> u8 {
        self.0 & Self::VIEWS
    }
    /// Whether any camera detected the object.
    pub fn was_detected(self) -> bool {
        self.0 & Self::DETECTED != 0
    }
    /// Whether association confused this object with another.
    pub fn was_confused(self) -> bool {
        self.0 & Self::CONFUSED != 0
    }
    /// Whether a detection of the object was gated out.
    pub fn was_gated(self) -> bool {
        self.0 & Self::GATED != 0
    }
}

/// The first cause of a lost track (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Cause {
    /// Another object's detection taken, or its own taken by another track.
    Association,
    /// Its own detections fell outside its gate.
    GatedOut,
    /// Seen by one camera only for [`RANGE_SPELL`] steps.
    Range,
    /// Out of every camera's view for good.
    OutOfView,
    /// None of the above.
    Other,
}

/// One lost track.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Loss {
    /// The object.
    pub object: usize,
    /// The first step of its final spell beyond the lost distance.
    pub step: usize,
    /// Its first cause.
    pub cause: Cause,
}

/// Lost tracks counted by first cause.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct LossCounts {
    /// [`Cause::OutOfView`].
    pub out_of_view: usize,
    /// [`Cause::Association`].
    pub association: usize,
    /// [`Cause::GatedOut`].
    pub gated_out: usize,
    /// [`Cause::Range`].
    pub range: usize,
    /// [`Cause::Other`].
    pub other: usize,
}

impl LossCounts {
    /// Counts `losses` by cause.
    pub fn of<'a>(losses: impl IntoIterator<Item = &'a Loss>) -> LossCounts {
        let mut c = LossCounts::default();
        for l in losses {
            *match l.cause {
                Cause::OutOfView => &mut c.out_of_view,
                Cause::Association => &mut c.association,
                Cause::GatedOut => &mut c.gated_out,
                Cause::Range => &mut c.range,
                Cause::Other => &mut c.other,
            } += 1;
        }
        c
    }

    /// All lost tracks.
    pub fn total(&self) -> usize {
        self.out_of_view + self.association + self.gated_out + self.range + self.other
    }
}

/// Per object, the last step at which its error was within the lost
/// distance and within half of it, updated step by step.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Watch {
    last_good: Vec<Option<usize>>,
    last_sure: Vec<Option<usize>>,
}

impl Watch {
    /// Records step `step`'s position errors.
    pub fn observe(&mut self, step: usize, errors: impl ExactSizeIterator<Item = f64>, lost_distance: f64) {
        if self.last_good.len() != errors.len() {
            self.last_good = vec![None; errors.len()];
            self.last_sure = vec![None; errors.len()];
        }
        for (i, e) in errors.enumerate() {
            if e <= lost_distance {
                self.last_good[i] = Some(step);
            }
            if e <= 0.5 * lost_distance {
                self.last_sure[i] = Some(step);
            }
        }
    }

    /// The lost tracks of a run whose final errors are `final_errors`, with
    /// `events[step * n + i]` (steps `0..=last`) for their causes.
    pub fn losses(&self, final_errors: &[f64], events: &[StepEvents], lost_distance: f64) -> Vec<Loss> {
        let n = final_errors.len();
        let steps = events.len() / n.max(1);
        let at = |s: usize, i: usize| events[s * n + i];
        (0..n)
            .filter(|&i| final_errors[i] > lost_distance)
            .map(|i| {
                let lost = self.last_good.get(i).copied().flatten().map_or(0, |s| s + 1);
                let from = self.last_sure.get(i).copied().flatten().map_or(0, |s| s + 1);
                let window = from..=lost.min(steps.saturating_sub(1));
                let first = |f: &dyn Fn(usize) -> bool| window.clone().find(|&s| f(s));
                // Out of view for good: the final undetected spell's start.
                let unseen_from = (0..steps).rev().take_while(|&s| !at(s, i).was_detected()).last();
                let range =
                    first(&|s| s + 1 >= RANGE_SPELL && (s + 1 - RANGE_SPELL..=s).all(|t| at(t, i).own_views() == 1));
                let candidates = [
                    (first(&|s| at(s, i).was_confused()), Cause::Association),
                    (first(&|s| at(s, i).was_gated()), Cause::GatedOut),
                    (range, Cause::Range),
                    (unseen_from.filter(|&s| s <= lost).map(|s| s.max(from)), Cause::OutOfView),
                ];
                let cause = candidates
                    .iter()
                    .filter_map(|&(s, c)| s.map(|s| (s, c)))
                    .min_by_key(|&(s, _)| s)
                    .map_or(Cause::Other, |(_, c)| c);
                Loss { object: i, step: lost, cause }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Events of one object over `steps` steps from a per-step closure.
    fn run(steps: usize, f: impl Fn(usize) -> StepEvents) -> Vec<StepEvents> {
        (0..steps).map(f).collect()
    }

    fn seen(views: u8) -> StepEvents {
        let mut e = StepEvents::default();
        e.detected();
        for _ in 0..views {
            e.own_update();
        }
        e
    }

    fn watch(errors: &[f64]) -> Watch {
        let mut w = Watch::default();
        for (s, &e) in errors.iter().enumerate() {
            w.observe(s, std::iter::once(e), 0.1);
        }
        w
    }

    #[test]
    fn each_cause_is_found_and_the_earliest_wins() {
        // Good until step 40, above half from 45, lost from 50.
        let errors: Vec<f64> = (0..100)
            .map(|s| {
                if s < 45 {
                    0.01
                } else if s < 50 {
                    0.08
                } else {
                    0.5
                }
            })
            .collect();
        let w = watch(&errors);
        let last = [0.5];
        // Association at 47.
        let ev = run(100, |s| {
            let mut e = seen(2);
            if s == 47 {
                e.confused();
            }
            e
        });
        assert_eq!(w.losses(&last, &ev, 0.1), vec![Loss { object: 0, step: 50, cause: Cause::Association }]);
        // Gated at 46 beats association at 47.
        let ev = run(100, |s| {
            let mut e = seen(2);
            if s == 47 {
                e.confused();
            }
            if s == 46 {
                e.gated();
            }
            e
        });
        assert_eq!(w.losses(&last, &ev, 0.1)[0].cause, Cause::GatedOut);
        // One camera since step 30: the spell reaches 20 steps at 49.
        let ev = run(100, |s| seen(if s >= 30 { 1 } else { 2 }));
        assert_eq!(w.losses(&last, &ev, 0.1)[0].cause, Cause::Range);
        // Never detected again from step 48.
        let ev = run(100, |s| if s >= 48 { StepEvents::default() } else { seen(2) });
        assert_eq!(w.losses(&last, &ev, 0.1)[0].cause, Cause::OutOfView);
        // Undetected from 60 on: after the loss, so not its cause.
        let ev = run(100, |s| if s >= 60 { StepEvents::default() } else { seen(2) });
        assert_eq!(w.losses(&last, &ev, 0.1)[0].cause, Cause::Other);
        // Association before the window (step 10) does not count.
        let ev = run(100, |s| {
            let mut e = seen(2);
            if s == 10 {
                e.confused();
            }
            e
        });
        assert_eq!(w.losses(&last, &ev, 0.1)[0].cause, Cause::Other);
        // A track that ends within the distance is not lost.
        assert!(w.losses(&[0.05], &ev, 0.1).is_empty());
    }

    #[test]
    fn counts_and_saturation() {
        let mut e = StepEvents::default();
        for _ in 0..10 {
            e.own_update();
        }
        assert_eq!(e.own_views(), 7);
        assert!(!e.was_detected() && !e.was_confused() && !e.was_gated());
        let l = |cause| Loss { object: 0, step: 0, cause };
        let c = LossCounts::of(&[l(Cause::Range), l(Cause::Range), l(Cause::Other)]);
        assert_eq!((c.range, c.other, c.total()), (2, 1, 3));
    }
}
