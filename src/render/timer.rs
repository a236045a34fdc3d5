//! GPU time of a frame from timestamp queries.
//!
//! Three timestamps: the start of the first pass of the frame, the end of
//! the splat work (for the compute path, the end of its resolve) and the end
//! of the last pass, written by the passes themselves (`timestamp_writes`, which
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

const QUERIES: u32 = 3;
const BYTES: u64 = QUERIES as u64 * std::mem::size_of::<u64>() as u64;

/// GPU time of one frame, ms.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpuTimes {
    /// The whole frame: splats, resolve, normals.
    pub frame_ms: f64,
    /// The splat work alone: the quad pass, or the compute rasterizer and its resolve.
    pub splat_ms: f64,
}

impl GpuTimer {
    /// `None` when the device has no timestamp queries.
    pub fn new(ctx: &RenderContext) -> Option<GpuTimer> {
        if !ctx.device.features().contains(wgpu::Features::TIMESTAMP_QUERY) {
            return None;
        }
        let query_set = ctx.device.create_query_set(&wgpu::QuerySetDescriptor {
            label: Some("frame timestamps"),
            ty: wgpu::QueryType::Timestamp,
            count: QUERIES,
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

    /// The splat render pass of the quad path: the frame's start and the splats' end.
    pub fn render_splats(&self) -> wgpu::RenderPassTimestampWrites<'_> {
        wgpu::RenderPassTimestampWrites {
            query_set: &self.query_set,
            beginning_of_pass_write_index: Some(0),
            end_of_pass_write_index: Some(1),
        }
    }

    /// The resolve pass of the compute path: the splats' end.
    pub fn render_splats_end(&self) -> wgpu::RenderPassTimestampWrites<'_> {
        wgpu::RenderPassTimestampWrites {
            query_set: &self.query_set,
            beginning_of_pass_write_index: None,
            end_of_pass_write_index: Some(1),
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
            end_of_pass_write_index: Some(2),
        }
    }

    /// After the last pass: copies the timestamps where [`GpuTimer::read`] finds them.
    pub fn resolve(&self, encoder: &mut wgpu::CommandEncoder) {
        encoder.resolve_query_set(&self.query_set, 0..QUERIES, &self.resolve, 0);
        encoder.copy_buffer_to_buffer(&self.resolve, 0, &self.readback, 0, BYTES);
    }

    /// After the submission: the frame's GPU times (waits for the GPU);
    /// `None` if the ticks are out of order (a wrapped or reset counter).
    pub fn read(&self, ctx: &RenderContext) -> Option<GpuTimes> {
        let bytes = super::gbuffer::map_and_read(ctx, &self.readback);
        let tick = |i: usize| u64::from_le_bytes(bytes[i * 8..i * 8 + 8].try_into().expect("8 bytes"));
        let (start, splats, end) = (tick(0), tick(1), tick(2));
        let ms = |ticks: u64| ticks as f64 * self.period_ns / 1e6;
        (start <= splats && splats <= end).then(|| GpuTimes { frame_ms: ms(end - start), splat_ms: ms(splats - start) })
    }
}
