//! GPU time of a frame from timestamp queries.
//!
//! Two timestamps: the start of the first pass of the frame and the end of
//! the last, written by the passes themselves (`timestamp_writes`, which
//! needs only `Features::TIMESTAMP_QUERY`, not the inside-passes feature).
//! Reading them back waits for the frame to finish, so a frame with timing
//! does not overlap the next one; [`super::Renderer::set_gpu_timing`] turns it off.

use super::RenderContext;

pub(crate) struct GpuTimer {
    query_set: wgpu::QuerySet,
    resolve: wgpu::Buffer,
    readback: wgpu::Buffer,
    /// Nanoseconds per timestamp tick.
    period_ns: f64,
}

const BYTES: u64 = 2 * std::mem::size_of::<u64>() as u64;

impl GpuTimer {
    /// `None` when the device has no timestamp queries.
    pub fn new(ctx: &RenderContext) -> Option<GpuTimer> {
        if !ctx.device.features().contains(wgpu::Features::TIMESTAMP_QUERY) {
            return None;
        }
        let query_set = ctx.device.create_query_set(&wgpu::QuerySetDescriptor {
            label: Some("frame timestamps"),
            ty: wgpu::QueryType::Timestamp,
            count: 2,
        });
        let buffer = |label, usage| {
            ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: BYTES,
                usage,
                mapped_at_creation: false,
            })
        };
        let resolve =
            buffer("frame timestamps resolve", wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC);
        let readback = buffer("frame timestamps readback", wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ);
        Some(GpuTimer { query_set, resolve, readback, period_ns: f64::from(ctx.queue.get_timestamp_period()) })
    }

    pub fn render_begin(&self) -> wgpu::RenderPassTimestampWrites<'_> {
        wgpu::RenderPassTimestampWrites {
            query_set: &self.query_set,
            beginning_of_pass_write_index: Some(0),
            end_of_pass_write_index: None,
        }
    }

    pub fn compute_begin(&self) -> wgpu::ComputePassTimestampWrites<'_> {
        wgpu::ComputePassTimestampWrites {
            query_set: &self.query_set,
            beginning_of_pass_write_index: Some(0),
            end_of_pass_write_index: None,
        }
    }

    pub fn compute_end(&self) -> wgpu::ComputePassTimestampWrites<'_> {
        wgpu::ComputePassTimestampWrites {
            query_set: &self.query_set,
            beginning_of_pass_write_index: None,
            end_of_pass_write_index: Some(1),
        }
    }

    /// After the last pass: copies the timestamps where [`GpuTimer::read`] finds them.
    pub fn resolve(&self, encoder: &mut wgpu::CommandEncoder) {
        encoder.resolve_query_set(&self.query_set, 0..2, &self.resolve, 0);
        encoder.copy_buffer_to_buffer(&self.resolve, 0, &self.readback, 0, BYTES);
    }

    /// After the submission: the frame's GPU time, ms (waits for the GPU).
    pub fn read(&self, ctx: &RenderContext) -> Option<f64> {
        let bytes = super::gbuffer::map_and_read(ctx, &self.readback);
        let tick = |i: usize| u64::from_le_bytes(bytes[i * 8..i * 8 + 8].try_into().expect("8 bytes"));
        let (start, end) = (tick(0), tick(1));
        (end >= start).then(|| (end - start) as f64 * self.period_ns / 1e6)
    }
}
