//! Placement tables (SPEC 4): the tracking problem exported as its table
//! scores as the scenario does (SPEC 4.5), against the scenario's own
//! reference, on every shipped scenario and on random ones under every form
//! and detection model; the table oracle against closed forms worked by
//! hand; the file round trip; and every bad table of SPEC 4.4.

use crate::common;
use activesense::backend::reference::Reference;
use activesense::generate::{RandomSpec, random_scenario, uniform};
use activesense::placement::tables::{DEFAULT_D_SAFE_BY_M, wrap_angle};
use activesense::placement::{TableScore, TableSensor, Tables, file};
use activesense::tracking::scorer::Backend;
use activesense::{Detection, Problem, Scenario, ScoreForm, Scores};
use rand_chacha::ChaCha8Rng;
use rand_core::SeedableRng;

/// Agreement of two f64 evaluations of one score in different arithmetic
/// (the scenario's 4×4 model against the table's n×n, the camera's
/// geometry rounded once each way): `ln E_all` and `E_a` to 10⁻¹⁰ relative;
/// the score to that, times `|ln E_all|` in the paper form, whose `E_all =
/// e^{ln E_all}` turns an absolute error of `ln E_all` into a relative one.
fn assert_same(got: &Scores, want: &Scores, what: &str) {
    let close = |a: f64, b: f64, scale: f64| (a - b).abs() <= 1e-10 * scale * a.abs().max(b.abs()).max(1.0);
    assert!(close(got.ln_e_all, want.ln_e_all, 1.0), "{what}: ln_e_all {} vs {}", got.ln_e_all, want.ln_e_all);
    assert!(close(got.e_assoc, want.e_assoc, 1.0), "{what}: e_assoc {} vs {}", got.e_assoc, want.e_assoc);
    let scale = want.ln_e_all.abs().max(1.0);
    assert!(close(got.score, want.score, scale), "{what}: score {} vs {}", got.score, want.score);
}

/// Random placements of every width 1..=M of `p` (greedy's partial ones
/// included), scored on the scenario and on its table.
fn check_export(p: &Problem, rng: &mut ChaCha8Rng, what: &str) {
    let t = p.to_tables().unwrap();
    assert_eq!(t.candidate_counts(), p.candidate_counts(), "{what}");
    let counts = p.candidate_counts();
    for k in 0..60 {
        let width = 1 + k % p.n_sensors();
        let placement: Vec<u32> = (0..width).map(|j| (uniform(rng) * counts[j] as f64) as u32).collect();
        let want = Reference.score_batch(p, activesense::tracking::scorer::Batch::new(width, &placement)).unwrap();
        let got = Reference::score_tables(&t, &placement).unwrap();
        assert_same(&got, &want[0], &format!("{what}, placement {placement:?}"));
    }
}

#[test]
fn exported_tables_score_as_every_shipped_scenario() {
    let mut rng = ChaCha8Rng::seed_from_u64(common::fresh_seed("exported_tables_score_as_every_shipped_scenario"));
    let mut shipped = 0;
    for entry in std::fs::read_dir("scenarios").unwrap() {
        let path = entry.unwrap().path();
        let Ok(s) = Scenario::load(&path) else { continue }; // the tactile scenarios
        shipped += 1;
        for detection in [Detection::Certain, Detection::Probabilistic, Detection::Bearing] {
            let mut s = s.clone();
            s.score.detection = detection;
            check_export(&Problem::new(&s).unwrap(), &mut rng, &format!("{} {detection:?}", path.display()));
        }
    }
    assert_eq!(shipped, 10, "every shipped tracking scenario");
}

#[test]
fn exported_tables_score_as_random_scenarios() {
    let seed = common::fresh_seed("exported_tables_score_as_random_scenarios");
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let forms = [ScoreForm::Paper, ScoreForm::Log, ScoreForm::Constrained];
    let detections = [Detection::Certain, Detection::Probabilistic, Detection::Bearing];
    for case in 0..18u64 {
        let (sensors, objects) = [(1, 1), (2, 2), (3, 3), (2, 4), (1, 3), (3, 1)][case as usize % 6];
        let spec = RandomSpec { sensors, objects, max_pitches: 2, form: forms[case as usize % 3] };
        let mut s = random_scenario(seed.wrapping_add(case), &spec);
        s.score.detection = detections[case as usize / 3 % 3];
        if case % 4 == 3 {
            s.score.association_noise = activesense::AssociationNoise::Prediction;
        }
        let Ok(p) = Problem::new(&s) else { continue };
        check_export(&p, &mut rng, &format!("seed {seed} case {case}"));
    }
}

/// A table built by hand: `n = 2` (a position), objects with `P = σ² I`,
/// one range-bearing-like sensor with `m = 2`, `H = I`, `R = r I`.
fn planar(sigma2: [f64; 2], r: f64, h: [[f64; 2]; 2], angular: [bool; 2]) -> Tables {
    let covariances = sigma2.iter().map(|&v| vec![v, 0.0, 0.0, v]).collect();
    let sensor = TableSensor {
        m: 2,
        candidates: 1,
        visible: vec![true, true],
        jacobian: [1.0, 0.0, 0.0, 1.0].repeat(2),
        noise: [r, 0.0, 0.0, r].repeat(2),
        measurement: h.concat(),
        weight: None,
        angular: angular.to_vec(),
        search: Some(vec![0.25]),
    };
    Tables::new(2, covariances, vec![sensor], TableScore { form: ScoreForm::Log, ..TableScore::default() }).unwrap()
}

/// The oracle against SPEC 4.2 worked by hand. With `P_i = σ_i² I₂` and
/// `H = I`, `R = r I`: `J_i = (1/σ_i² + 1/r) I`, `E_i = (1/σ_i² + 1/r)²`;
/// `S_i = (σ_i² + r) I`, so `D = |Δ|² / (σ_a² + σ_b² + 2r)`.
#[test]
fn table_scores_match_closed_forms() {
    let (s2, r) = ([0.5, 2.0], 0.25);
    let t = planar(s2, r, [[1.0, 0.5], [-1.0, 2.0]], [false, false]);
    let got = Reference::score_tables(&t, &[0]).unwrap();
    let e: Vec<f64> = s2.iter().map(|v| (1.0 / v + 1.0 / r).powi(2)).collect();
    let e_all = 1.0 / (1.0 / e[0] + 1.0 / e[1]);
    let d = (2.0f64.powi(2) + 1.5f64.powi(2)) / (s2[0] + s2[1] + 2.0 * r);
    let cfg = t.score().config(2);
    let want_score = e_all.ln() - cfg.lambda / d + cfg.search_weight * 0.25;
    assert!((got.ln_e_all - e_all.ln()).abs() < 1e-13, "{} vs {}", got.ln_e_all, e_all.ln());
    assert!((got.e_assoc + 1.0 / d).abs() < 1e-13, "{} vs {}", got.e_assoc, -1.0 / d);
    assert!((got.score - want_score).abs() < 1e-12, "{} vs {want_score}", got.score);
    // Angular components: bearings 3.1 and −3.1 differ by 2π − 6.2, not 6.2.
    let t = planar(s2, r, [[3.1, 0.0], [-3.1, 0.0]], [true, false]);
    let got = Reference::score_tables(&t, &[0]).unwrap();
    let wrapped = std::f64::consts::TAU - 6.2;
    let d = wrapped * wrapped / (s2[0] + s2[1] + 2.0 * r);
    assert!((got.e_assoc + 1.0 / d).abs() < 1e-12 / d, "{} vs {}", got.e_assoc, -1.0 / d);
    for (x, want) in [(0.0, 0.0), (3.5, 3.5 - std::f64::consts::TAU), (-3.5, std::f64::consts::TAU - 3.5)] {
        assert!((wrap_angle(x) - want).abs() < 1e-15, "wrap({x}) = {}", wrap_angle(x));
    }
    assert_eq!(wrap_angle(std::f64::consts::PI), -std::f64::consts::PI, "[−π, π): π wraps to −π");
}

/// `2 χ²_m(0.99)` for m = 1..6 from the chi-square CDF in closed form
/// (even m: `1 − e^{−x/2} Σ_{k<m/2} (x/2)^k / k!`; odd m: `erf(√(x/2))`
/// less the same kind of sum), not from a quantile table: each default
/// lies within its rounding (0.005) of the quantile.
#[test]
fn default_d_safe_is_twice_the_99_percent_chi_square_quantile() {
    fn erf(x: f64) -> f64 {
        // Series, ample for x ≤ 3 (the terms alternate and shrink).
        let (mut sum, mut term, mut k) = (0.0, x, 0.0);
        while term.abs() > 1e-17 {
            sum += term / (2.0 * k + 1.0);
            k += 1.0;
            term *= -x * x / k;
        }
        2.0 / std::f64::consts::PI.sqrt() * sum
    }
    fn cdf(m: usize, x: f64) -> f64 {
        let y = x / 2.0;
        if m.is_multiple_of(2) {
            let mut term = 1.0;
            let mut sum = 0.0;
            for k in 0..m / 2 {
                if k > 0 {
                    term *= y / k as f64;
                }
                sum += term;
            }
            1.0 - (-y).exp() * sum
        } else {
            // P(m/2, y) = erf(√y) − e^{−y} Σ_{k=1}^{(m−1)/2} y^{k−1/2} / Γ(k + 1/2).
            let mut sum = 0.0;
            let mut gamma = std::f64::consts::PI.sqrt() / 2.0; // Γ(3/2)
            for k in 1..=(m - 1) / 2 {
                sum += y.powf(k as f64 - 0.5) / gamma;
                gamma *= k as f64 + 0.5;
            }
            erf(y.sqrt()) - (-y).exp() * sum
        }
    }
    for (k, &d) in DEFAULT_D_SAFE_BY_M.iter().enumerate() {
        let m = k + 1;
        let (lo, hi) = (cdf(m, (d - 0.005) / 2.0), cdf(m, (d + 0.005) / 2.0));
        assert!(lo <= 0.99 && 0.99 <= hi, "m = {m}: CDF({d}/2 ∓ 0.0025) = {lo}, {hi}");
    }
}

#[test]
fn table_files_round_trip_to_the_bit() {
    let s = Scenario::load("scenarios/three_cameras.json").unwrap();
    for detection in [Detection::Certain, Detection::Probabilistic] {
        let mut s = s.clone();
        s.score.detection = detection;
        s.candidates.max_pitches = 1;
        let t = Problem::new(&s).unwrap().to_tables().unwrap();
        let text = serde_json::to_string(&file::to_json(&t)).unwrap();
        assert_eq!(file::from_json(&text).unwrap(), t, "{detection:?}");
    }
    let t = planar([0.5, 2.0], 0.25, [[3.1, 0.0], [-3.1, 0.0]], [true, false]);
    let text = serde_json::to_string_pretty(&file::to_json(&t)).unwrap();
    assert_eq!(file::from_json(&text).unwrap(), t);
}

/// Every case of SPEC 4.4, each an error naming the array and index.
#[test]
fn bad_tables_are_errors_naming_the_array_and_index() {
    let good = planar([0.5, 2.0], 0.25, [[1.0, 0.5], [-1.0, 2.0]], [true, false]);
    let base = file::to_json(&good);
    assert!(file::from_json(&base.to_string()).is_ok());
    let cases: Vec<(&str, serde_json::Value, &str)> = vec![
        ("/n", 7.into(), "n: the state dimension must be 1 to 6, got 7"),
        ("/n", 0.into(), "n: the state dimension must be 1 to 6, got 0"),
        ("/version", 2.into(), "version: only version 1 is supported"),
        ("/kind", "scenario".into(), "kind: a table file has kind \"tables\""),
        ("/sensors/0/m", 7.into(), "sensors[0].m: the measurement dimension must be 1 to 6, got 7"),
        ("/sensors/0/H/0/1/0", serde_json::json!([1.0]), "sensors[0].H[0][1][0]: expected 2 entries (n), got 1"),
        ("/sensors/0/R/0/0/1/0", 0.3.into(), "sensors[0].R[0][0]: not symmetric"),
        ("/sensors/0/R/0/1", serde_json::json!([[-1.0, 0.0], [0.0, 1.0]]), "sensors[0].R[0][1]: not positive definite"),
        ("/sensors/0/visible/0", serde_json::json!([true]), "sensors[0].visible[0]: expected 2 entries (objects)"),
        ("/sensors/0/h/0/1", serde_json::json!([1.0]), "sensors[0].h[0][1]: expected 2 entries (m), got 1"),
        ("/sensors/0/h/0/1/0", 1e200.into(), "sensors[0].h[0][1][0]: must be finite and at most 1e100"),
        ("/sensors/0/p", serde_json::json!([[1.5, 1.0]]), "sensors[0].p[0][0]: must lie in [0, 1], got 1.5"),
        ("/sensors/0/search", serde_json::json!([-0.5]), "sensors[0].search[0]: must not be negative"),
        ("/sensors/0/search", serde_json::json!([1.0, 2.0]), "sensors[0].search: expected 1 entries (candidates)"),
        ("/sensors/0/angular", serde_json::json!([true]), "sensors[0].angular: expected 2 entries (m), got 1"),
        (
            "/sensors/0/H/0/0",
            serde_json::json!([[1e9, 0.0], [0.0, 1.0]]),
            "sensors[0].H[0][0]: the entry's information",
        ),
        ("/objects/1/covariance", serde_json::json!([[1.0, 2.0], [2.0, 1.0]]), "objects[1].covariance: not positive"),
        ("/objects/0/covariance/0", serde_json::json!([1.0]), "objects[0].covariance[0]: expected 2 entries (n)"),
        ("/objects", serde_json::json!([]), "objects: at least one object is required"),
        ("/sensors", serde_json::json!([]), "sensors: at least one sensor is required"),
        ("/sensors/0/visible", serde_json::json!([]), "sensors[0].visible: at least one candidate is required"),
        ("/score/lambda", (-1.0).into(), "score.lambda: must not be negative"),
        ("/score/d_safe", 0.0.into(), "score.d_safe: must be positive"),
        ("/score/detection", "certain".into(), "score.detection: unknown field `detection`"),
        ("/sensors/0/extra", 1.into(), "sensors[0].extra: unknown field `extra`"),
    ];
    for (pointer, value, want) in cases {
        let mut v = base.clone();
        let (parent, key) = pointer.rsplit_once('/').unwrap();
        let target = v.pointer_mut(parent).unwrap_or_else(|| panic!("{pointer}"));
        match target {
            serde_json::Value::Object(o) => {
                o.insert(key.to_string(), value);
            }
            serde_json::Value::Array(a) => a[key.parse::<usize>().unwrap()] = value,
            _ => panic!("{pointer}"),
        }
        let err = file::from_json(&v.to_string()).unwrap_err().to_string();
        assert!(err.starts_with(want), "{pointer}: got {err:?}, want {want:?}");
    }
    // A table past the memory limit is refused from its shapes alone.
    let err = activesense::placement::tables::check_table_shapes(6, 1000, &[(6, 1 << 20)]).unwrap_err().to_string();
    assert!(err.starts_with("sensors: 1000 objects and 1 sensors"), "{err}");
}
