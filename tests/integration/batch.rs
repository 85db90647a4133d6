//! Batch scoring into columns: every combination of columns, blocks around
//! the parallel block size, object counts past the fused loops, the
//! reference's scores, and bad indices reported as validation reports them.

use crate::common;
use crate::common::assert_scores_close;
use activesense::backend::cpu::{Cpu, Kernel};
use activesense::backend::reference::Reference;
use activesense::generate::{RandomSpec, random_scenario};
use activesense::tracking::scorer::{Backend, Batch, Columns};
use activesense::{Error, Problem, ScoreForm};

/// Pseudo-random placements of the first `width` sensors.
fn placements(p: &Problem, width: usize, n: usize, mut x: u64) -> Vec<u32> {
    let counts = p.candidate_counts();
    (0..n * width)
        .map(|k| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x % counts[k % width] as u64) as u32
        })
        .collect()
}

/// Every column set gives the scores of `score_batch` (the searches'
/// rescoring) to the bit, whatever is asked for: the paper form's score
/// without a logarithm is the same number. 1–6 objects (the fused loops and
/// the general one), full and partial placements, the three forms, batches
/// of 1, one block, one block and one, and several blocks; the batch scores
/// agree with the reference backend.
#[test]
fn columns_are_the_batch_scores_whatever_is_asked() {
    let seed = common::fresh_seed("columns_are_the_batch_scores_whatever_is_asked");
    let cpu = Cpu::default();
    for t in 0..18u64 {
        let form = [ScoreForm::Paper, ScoreForm::Log, ScoreForm::Constrained][(t % 3) as usize];
        let spec = RandomSpec { sensors: 3, objects: 1 + (t % 6) as usize, max_pitches: 1, form };
        let p = Problem::new(&random_scenario(seed.wrapping_add(t * 7_777), &spec)).unwrap();
        let width = 1 + (t % 3) as usize;
        let n = [1, 8192, 8193, 20_000][(t % 4) as usize];
        let flat = placements(&p, width, n, seed | 1);
        let batch = Batch::new(width, &flat);
        let want = cpu.score_batch(&p, batch).unwrap();
        common::assert_columns_are_scores(&cpu, &p, batch, &want, &format!("case {t}"));
        // The generic kernel and the reference, on a sample.
        let factor = Cpu { kernel: Kernel::Factor }.score_batch(&p, batch).unwrap();
        for k in (0..n).step_by(997) {
            let r = Reference::score(&p, batch.get(k)).unwrap();
            assert_scores_close(&want[k], &r, &format!("case {t}, placement {k}"));
            assert_scores_close(&factor[k], &r, &format!("case {t}, placement {k}, factor kernel"));
        }
    }
}

/// An index out of range is the error validation gives (the first bad
/// placement, its message), in whichever block it lies; a column of the
/// wrong length is an error, not a panic.
#[test]
fn bad_indices_are_found_in_any_block() {
    let s = activesense::Scenario::load("scenarios/paper_tracking.json").unwrap();
    let p = Problem::new(&s).unwrap();
    let cpu = Cpu::default();
    for bad in [0, 8191, 8192, 19_999] {
        let mut flat = placements(&p, 2, 20_000, 99);
        flat[2 * bad + 1] = 729;
        // A later bad one, which must not be the one reported.
        flat[2 * 19_999] = 5000;
        let batch = Batch::new(2, &flat);
        let want = batch.validate(&p).unwrap_err().to_string();
        let mut s = vec![0.0; 20_000];
        let got = cpu.score_into(&p, batch, Columns { score: &mut s, ln_e_all: None, e_assoc: None }).unwrap_err();
        assert!(matches!(got, Error::Placement { index, .. } if index == bad), "{got}");
        assert_eq!(got.to_string(), want);
        assert_eq!(cpu.score_batch(&p, batch).unwrap_err().to_string(), want);
    }
    let flat = placements(&p, 2, 10, 5);
    let mut short = vec![0.0; 9];
    let e = cpu
        .score_into(&p, Batch::new(2, &flat), Columns { score: &mut short, ln_e_all: None, e_assoc: None })
        .unwrap_err();
    assert!(e.to_string().contains("9 values for 10 placements"), "{e}");
}
