//! The tracking problem as its placement table (SPEC 4.5): `n = 4`,
//! `m_j = 1`, `P_i` the prediction of SPEC 1.1 and, per candidate of 1.3,
//! `visible`, `H`, `R` and `h` of 1.2; under SPEC 1.8's detection models,
//! `p` with `H` wherever `η > min_depth` and `R` at the clamped `h`.

use crate::error::Result;
use crate::placement::{TableScore, TableSensor, Tables};
use crate::scenario::Detection;
use crate::tracking::problem::Problem;

impl Problem {
    /// This problem's placement table (SPEC 4.5): its plans and scores are
    /// the problem's (`tests/integration/tables.rs` checks it against the
    /// reference on every shipped scenario and on random ones).
    ///
    /// ```
    /// let s = activesense::Scenario::load("scenarios/paper_tracking.json").unwrap();
    /// let t = activesense::Problem::new(&s).unwrap().to_tables().unwrap();
    /// assert_eq!((t.n(), t.n_objects(), t.candidate_counts()), (4, 2, vec![729, 729]));
    /// ```
    pub fn to_tables(&self) -> Result<Tables> {
        let cfg = self.score();
        let big = self.n_objects();
        let covariances = self.objects().iter().map(|o| o.cov.as_flattened().to_vec()).collect();
        let sensors = (0..self.n_sensors())
            .map(|j| {
                let table = self.sensor(j);
                let count = table.candidates.len();
                let mut s = TableSensor {
                    m: 1,
                    candidates: count,
                    visible: Vec::with_capacity(count * big),
                    jacobian: Vec::with_capacity(count * big * 4),
                    noise: Vec::with_capacity(count * big),
                    measurement: Vec::with_capacity(count * big),
                    weight: (cfg.detection != Detection::Certain).then(|| Vec::with_capacity(count * big)),
                    angular: vec![false],
                    search: (!table.search.is_empty()).then(|| table.search.clone()),
                };
                for c in 0..count {
                    for i in 0..big {
                        let e = self.entry(j, c, i);
                        s.visible.push(e.obs.is_some());
                        s.measurement.push(e.obs.map_or(0.0, |o| o.h));
                        // Certain detection: H and R of the observation
                        // where visible. SPEC 1.8: where η > min_depth,
                        // whether in view or not. Elsewhere zero, R = 1.
                        let (grad, r) = match (&mut s.weight, e.expected) {
                            (None, _) => e.obs.map_or(([0.0; 2], 1.0), |o| (o.grad, o.variance)),
                            (Some(p), expected) => {
                                p.push(expected.map_or(0.0, |x| x.p));
                                expected.map_or(([0.0; 2], 1.0), |x| (x.grad, x.variance))
                            }
                        };
                        s.jacobian.extend([grad[0], grad[1], 0.0, 0.0]);
                        s.noise.push(r);
                    }
                }
                s
            })
            .collect();
        let score = TableScore {
            form: cfg.form,
            lambda: cfg.lambda,
            d_floor: cfg.d_floor,
            association_noise: cfg.association_noise,
            d_safe: Some(cfg.d_safe),
            search_weight: cfg.search_weight,
        };
        Tables::new(4, covariances, sensors, score)
    }
}
