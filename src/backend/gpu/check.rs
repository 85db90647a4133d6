//! The test-only kernel of the GPU backend: the shared packed Cholesky
//! log-determinant of `common.wgsl` (`shaders/linalg_check.wgsl`), checked
//! against faer in `tests/integration/gpu/`.

use super::*;

impl Gpu {
    /// `ln det` of packed symmetric matrices of order `order` ≤ 6 (21 floats
    /// each, see `shaders/common.wgsl`), computed on the device by the shared
    /// Cholesky code: a check of that code against the host.
    pub fn ln_det_packed(&self, order: u32, mats: &[[f32; 21]]) -> Result<Vec<f32>> {
        if !(1..=6).contains(&order) {
            return Err(backend_error(format!("matrix order {order} not in 1..=6")));
        }
        let pipeline = self
            .linalg_check
            .get_or_init(|| self.lazy_pipeline("linalg_check", LINALG_CHECK_WGSL, &["ln_det_check"]).remove(0));
        let count = mats.len() as u32;
        let flat: Vec<f32> = mats.iter().flatten().copied().collect();
        let params = self.uniform("check params", &CheckParams { order, count, ..Default::default() })?;
        let input = self.storage("mats", cast_slice(&flat))?;
        let output = self.storage("ln dets", &vec![0u8; mats.len() * 4])?;
        let bind = self.bind(pipeline, &[(0, &params), (1, &input), (2, &output)]);
        let mut enc = self.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("check") });
        self.pass(&mut enc, pipeline, &bind, self.dispatch_grid(count.div_ceil(64)));
        self.wait(self.submit(enc.finish()))?;
        let bytes = self.read(&output, mats.len() as u64 * 4)?;
        Ok(pod_collect_to_vec::<u8, f32>(&bytes))
    }
}
