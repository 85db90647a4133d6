//! Multi-target tracking with hand-eye cameras (paper Section IV, Fig. 2).
//!
//! * [`scorer`] — the contract every backend implements: [`scorer::Backend`];
//! * [`problem`] — a prepared scenario: predictions and the stage-1 table;
//! * [`stage1`] — that table on the host: measurements, information, `1/D_j`, the search term;
//! * [`magnitudes`] — the bounds on a problem's information and the rounding of its scores;
//! * [`export`] — the problem as its placement table (SPEC 4.5, [`crate::placement`]);
//! * [`reduce`] — a placement table as a problem: each object on the subspace its Jacobians span;
//! * [`sweeps`] — the single-sensor searches of greedy and refine, part of that contract;
//! * [`score`] — `E_all`, `D_j`, `E_a`, `I` (eq. 13–20);
//! * [`search`] — greedy, refine, exact (branch and bound) and exhaustive;
//! * [`bound`] — the certified upper bound of every plan;
//! * [`tracker`] — EKF tracks and gated (global) nearest-neighbour association;
//! * [`jpda`] — joint probabilistic data association: tracks that hedge between close detections;
//! * [`simulate`] — the closed tracking loop and its truth simulator;
//! * [`losses`] — when and why the closed loop loses a track;
//! * [`reacquire`] — the tracker's own loss test, search densities and re-initialisation;
//! * [`runs`] — many closed-loop runs, streamed, with their summary;
//! * [`study`] — greedy against the optimum on random scenarios;
//! * [`topk`] — the k best placements, kept as they are offered.

pub mod bound;
pub mod export;
pub mod jpda;
pub mod losses;
pub mod magnitudes;
pub mod problem;
pub mod reacquire;
pub mod reduce;
pub mod runs;
pub mod score;
pub mod scorer;
pub mod search;
pub mod simulate;
pub mod stage1;
pub mod study;
pub mod sweeps;
pub mod topk;
pub mod tracker;
