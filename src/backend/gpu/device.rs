//! Device plumbing of the GPU backend: bounded waits, buffers, readback,
//! dispatch grids, passes, bind groups and pipelines built on first use.

use super::*;
use wgpu::util::DeviceExt;

impl Gpu {
    pub(super) fn check_device(&self) -> Result<()> {
        if self.lost.load(Ordering::SeqCst) {
            return Err(backend_error(format!("device {} was lost", self.adapter.name)));
        }
        if let Some(e) = self.uncaptured.lock().unwrap_or_else(|p| p.into_inner()).take() {
            return Err(backend_error(format!("device error on {}: {e}", self.adapter.name)));
        }
        Ok(())
    }

    /// Submits one command buffer, counted ([`Backend::submits`]).
    pub(super) fn submit(&self, commands: wgpu::CommandBuffer) -> wgpu::SubmissionIndex {
        self.submits.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        self.queue.submit([commands])
    }

    /// Queue submissions so far ([`Backend::submits`]).
    pub(super) fn submitted(&self) -> u64 {
        self.submits.load(std::sync::atomic::Ordering::Relaxed)
    }

    pub(super) fn wait(&self, submission: wgpu::SubmissionIndex) -> Result<()> {
        self.device
            .poll(wgpu::PollType::Wait { submission_index: Some(submission), timeout: Some(DEVICE_TIMEOUT) })
            .map_err(|e| backend_error(format!("waiting for {}: {e}", self.adapter.name)))?;
        self.check_device()
    }

    pub(super) fn buffer(&self, label: &str, bytes: &[u8], usage: wgpu::BufferUsages) -> Result<wgpu::Buffer> {
        self.check_binding(label, bytes.len() as u64)?;
        // Zero-sized bindings are invalid: pad empty data.
        let padded;
        let contents = if bytes.is_empty() {
            padded = [0u8; 16];
            &padded[..]
        } else {
            bytes
        };
        Ok(self.device.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: Some(label), contents, usage }))
    }

    /// A storage buffer of `size` bytes that a shader writes and the host
    /// reads back: not filled from the host (wgpu zeroes it on the device).
    pub(super) fn output(&self, label: &str, size: u64) -> Result<wgpu::Buffer> {
        self.check_binding(label, size)?;
        Ok(self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: size.max(16),
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        }))
    }

    /// A binding of `size` bytes fits the device's largest storage binding.
    fn check_binding(&self, label: &str, size: u64) -> Result<()> {
        if size > self.limits.max_storage_buffer_binding_size {
            return Err(backend_error(format!(
                "{label}: {size} bytes exceed the device's largest storage binding ({} bytes)",
                self.limits.max_storage_buffer_binding_size
            )));
        }
        Ok(())
    }

    pub(super) fn storage(&self, label: &str, bytes: &[u8]) -> Result<wgpu::Buffer> {
        self.buffer(
            label,
            bytes,
            wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
        )
    }

    pub(super) fn uniform<T: bytemuck::Pod>(&self, label: &str, params: &T) -> Result<wgpu::Buffer> {
        self.buffer(label, bytes_of(params), wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST)
    }

    /// Copies `size` bytes of `src` back to the host (bounded wait).
    pub(super) fn read(&self, src: &wgpu::Buffer, size: u64) -> Result<Vec<u8>> {
        self.read_with(src, size, |bytes| Ok(bytes.to_vec()))
    }

    /// Hands `f` the first `size` bytes of `src`, mapped on the host
    /// (bounded wait), with no copy beyond the device's into the mapped
    /// buffer; `f`'s result.
    pub(super) fn read_with<R>(&self, src: &wgpu::Buffer, size: u64, f: impl FnOnce(&[u8]) -> Result<R>) -> Result<R> {
        let staging = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: size.max(4),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut enc = self.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("readback") });
        enc.copy_buffer_to_buffer(src, 0, &staging, 0, size);
        let idx = self.submit(enc.finish());
        let status = Arc::new(Mutex::new(None));
        let s = status.clone();
        staging.slice(..size).map_async(wgpu::MapMode::Read, move |r| *s.lock().unwrap() = Some(r));
        self.wait(idx)?;
        // Another thread's poll may be the one that runs our callback: wait for it, bounded.
        let start = std::time::Instant::now();
        loop {
            match status.lock().unwrap_or_else(|p| p.into_inner()).take() {
                Some(Ok(())) => break,
                Some(Err(e)) => return Err(backend_error(format!("mapping a result buffer failed: {e}"))),
                None if start.elapsed() > DEVICE_TIMEOUT => {
                    return Err(backend_error("result buffer was not mapped in time"));
                }
                None => {
                    let _ = self.device.poll(wgpu::PollType::Wait {
                        submission_index: None,
                        timeout: Some(Duration::from_millis(10)),
                    });
                    std::thread::yield_now();
                }
            }
        }
        let view = staging
            .slice(..size)
            .get_mapped_range()
            .map_err(|e| backend_error(format!("reading a result buffer failed: {e}")))?;
        let result = f(&view);
        drop(view);
        staging.unmap();
        result
    }

    pub(super) fn dispatch_grid(&self, groups: u32) -> (u32, u32) {
        let max = self.limits.max_compute_workgroups_per_dimension.max(1);
        if groups <= max { (groups.max(1), 1) } else { (max, groups.div_ceil(max)) }
    }

    pub(super) fn pass(
        &self,
        enc: &mut wgpu::CommandEncoder,
        pipeline: &wgpu::ComputePipeline,
        bind: &wgpu::BindGroup,
        grid: (u32, u32),
    ) {
        let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: None, timestamp_writes: None });
        pass.set_pipeline(pipeline);
        pass.set_bind_group(0, bind, &[]);
        pass.dispatch_workgroups(grid.0, grid.1, 1);
    }

    pub(super) fn bind(&self, pipeline: &wgpu::ComputePipeline, buffers: &[(u32, &wgpu::Buffer)]) -> wgpu::BindGroup {
        let entries: Vec<wgpu::BindGroupEntry> = buffers
            .iter()
            .map(|&(binding, b)| wgpu::BindGroupEntry { binding, resource: b.as_entire_binding() })
            .collect();
        self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: None,
            layout: &pipeline.get_bind_group_layout(0),
            entries: &entries,
        })
    }

    /// The tracking pipelines of `order` (the shaders' `ORDER`: 0, or a
    /// reduced table's k of 4 to 6), built on first use past 0.
    pub(super) fn pipelines_of(&self, order: u32) -> &Pipelines {
        match order {
            4..=6 => self.ordered[order as usize - 4].get_or_init(|| Pipelines::new(&self.device, order)),
            _ => &self.pipelines,
        }
    }

    /// Compute pipelines of `entries` of one shader (with common.wgsl), for
    /// the stages built on first use.
    pub(super) fn lazy_pipeline(&self, label: &str, source: &str, entries: &[&str]) -> Vec<wgpu::ComputePipeline> {
        let module = self.device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some(label),
            source: wgpu::ShaderSource::Wgsl(std::borrow::Cow::Owned(format!("{COMMON_WGSL}\n{source}"))),
        });
        entries
            .iter()
            .map(|entry| {
                self.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                    label: Some(entry),
                    layout: None,
                    module: &module,
                    entry_point: Some(entry),
                    compilation_options: wgpu::PipelineCompilationOptions {
                        constants: &[],
                        zero_initialize_workgroup_memory: false,
                    },
                    cache: None,
                })
            })
            .collect()
    }
}
