//! The gpu backend's batch scoring (SPEC 1.4): `shaders/tracking/batch.wgsl`
//! writes each placement's `ln E_all − shift` and `E_a` in f32, a chunk of
//! placements per dispatch; the host reads them straight from the mapped
//! result and writes, in parallel, only the columns the caller asked for
//! ([`Columns`]): the score (eq. 19–20, in f64 from the device's two
//! values), `ln E_all`, and `E_a` summed in f64 from the stage-1 table's
//! `1/D_j` (eq. 16).

use super::*;
use crate::tracking::scorer::Columns;
use rayon::prelude::*;

/// Placements per host task writing the columns of a chunk.
const FILL_ROWS: usize = 1 << 14;

impl Gpu {
    /// Scores `batch` into `out` (the [`Backend::score_into`] of `gpu`).
    pub(super) fn batch_into(&self, problem: &Problem, batch: Batch<'_>, mut out: Columns<'_>) -> Result<()> {
        batch.validate(problem)?;
        out.check(batch.len())?;
        let rank = super::tracking::entry_vectors(problem);
        if batch_trips(problem.n_objects() as u64, batch.width as u64, rank as u64) > self.loop_budget - LOOP_MARGIN {
            // One placement overruns an invocation's loop budget (about 250
            // sensors of two objects): scored on the host, in f64.
            return self.host.score_into(problem, batch, out);
        }
        let p = self.prepare(problem)?;
        let (cfg, width, shift, n_objects, with_assoc) =
            (*problem.score(), batch.width, p.shift, p.n_objects, p.with_gain);
        let per_dispatch = BATCH_CHUNK.min(self.chunk as usize);
        for (c, mut cols) in out.chunks_mut(per_dispatch).into_iter().enumerate() {
            let count = cols.score.len();
            let chunk = &batch.indices[c * per_dispatch * width..(c * per_dispatch + count) * width];
            let grid = self.dispatch_grid((count as u32).div_ceil(256));
            let params = self.uniform(
                "batch params",
                &BatchParams {
                    n_objects: n_objects as u32,
                    width: width as u32,
                    count: count as u32,
                    with_assoc: with_assoc as u32,
                    row: grid.0 * 256,
                    rank: p.rank as u32,
                    ..Default::default()
                },
            )?;
            let placements = self.storage("placements", cast_slice(chunk))?;
            let result = self.output("batch out", count as u64 * 8)?;
            let bind = self.bind(
                &self.pipelines_of(p.order).batch,
                &[
                    (0, &params),
                    (1, &p.wtab),
                    (2, &p.neg_gain),
                    (3, &p.offsets_buf),
                    (4, &p.weight),
                    (5, &placements),
                    (6, &result),
                ],
            );
            let mut enc = self.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("batch") });
            self.pass(&mut enc, &self.pipelines_of(p.order).batch, &bind, grid);
            self.wait(self.submit(enc.finish()))?;
            self.read_with(&result, count as u64 * 8, |bytes| {
                let values: &[[f32; 2]] = bytemuck::try_cast_slice(bytes)
                    .map_err(|e| backend_error(format!("reading the batch's result: {e}")))?;
                cols.chunks_mut(FILL_ROWS).into_par_iter().enumerate().for_each(|(t, mut part)| {
                    let lo = t * FILL_ROWS;
                    let rows = chunk[lo * width..].chunks_exact(width);
                    for (k, (&[ln, gain], row)) in values[lo..lo + part.score.len()].iter().zip(rows).enumerate() {
                        let ln_e_all = shift + ln as f64;
                        let gain = if with_assoc { gain as f64 } else { 0.0 };
                        part.score[k] = with_gain(ln_e_all, gain, &cfg);
                        if let Some(c) = part.ln_e_all.as_deref_mut() {
                            c[k] = ln_e_all;
                        }
                        if let Some(c) = part.e_assoc.as_deref_mut() {
                            c[k] = if n_objects > 1 {
                                -row.iter().enumerate().map(|(j, &c)| problem.sensor(j).inv_d[c as usize]).sum::<f64>()
                            } else {
                                0.0
                            };
                        }
                    }
                });
                Ok(())
            })?;
        }
        Ok(())
    }
}
