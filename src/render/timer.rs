//! GPU time from timestamp queries, for the renderer and the shading stage.
//!
//! A [`GpuTimer`] holds a few timestamps that the passes write themselves
//! (`timestamp_writes`, which needs only `Features::TIMESTAMP_QUERY`, not the
//! inside-passes feature); [`GpuTimer::read_ms`] returns each one's time after
//! the first. Reading them back waits for the work to finish, so a timed frame
//! does not overlap the next one; [`super::Renderer::set_gpu_timing`] and
//! `ShadingPass::set_gpu_timing` turn it off.
//!
//! The renderer's frame writes three: the start of its first pass, the end of
//! the splat work (for the compute path, the end of its resolve) and the end
//! of its last pass ([`GpuTimes`]). The shading pass writes two: its start and end.

use super::wgpu_util::map_and_read;
use super::{RenderContext, RenderError};

pub(crate) struct GpuTimer {
    query_set: wgpu::QuerySet,
    resolve: wgpu::Buffer,
    readback: wgpu::Buffer,
    count: u32,
    /// Nanoseconds per timestamp tick.
    period_ns: f64,
    what: &'static str,
}

/// GPU time of one frame, ms.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpuTimes {
    /// The whole frame: splats, resolve, normals.
    pub frame_ms: f64,
    /// The splat work alone: the quad pass, or the compute rasterizer and its resolve.
    pub splat_ms: f64,
}

impl GpuTimer {
    /// `count` timestamps (at least 2); `what` names their readback in an
    /// error ("reading back the frame's timestamps"). `None` when the device has no timestamp queries.
    pub fn new(ctx: &RenderContext, what: &'static str, count: u32) -> Option<GpuTimer> {
        if !ctx.device.features().contains(wgpu::Features::TIMESTAMP_QUERY) {
            return None;
        }
        let count = count.max(2);
        let query_set = ctx.device.create_query_set(&wgpu::QuerySetDescriptor {
            label: Some(what),
            ty: wgpu::QueryType::Timestamp,
            count,
        });
        let buffer = |usage| {
            ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(what),
                size: u64::from(count) * size_of::<u64>() as u64,
                usage,
                mapped_at_creation: false,
            })
        };
        let resolve = buffer(wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC);
        let readback = buffer(wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ);
        Some(GpuTimer {
            query_set,
            resolve,
            readback,
            count,
            period_ns: f64::from(ctx.queue.get_timestamp_period()),
            what,
        })
    }

    /// A render pass's writes: timestamp `begin` at its start, `end` at its end.
    pub fn render_pass(&self, begin: Option<u32>, end: Option<u32>) -> wgpu::RenderPassTimestampWrites<'_> {
        wgpu::RenderPassTimestampWrites {
            query_set: &self.query_set,
            beginning_of_pass_write_index: begin,
            end_of_pass_write_index: end,
        }
    }

    /// A compute pass's writes: timestamp `begin` at its start, `end` at its end.
    pub fn compute_pass(&self, begin: Option<u32>, end: Option<u32>) -> wgpu::ComputePassTimestampWrites<'_> {
        wgpu::ComputePassTimestampWrites {
            query_set: &self.query_set,
            beginning_of_pass_write_index: begin,
            end_of_pass_write_index: end,
        }
    }

    /// After the last pass: copies the timestamps where [`GpuTimer::read_ms`] finds them.
    pub fn resolve(&self, encoder: &mut wgpu::CommandEncoder) {
        encoder.resolve_query_set(&self.query_set, 0..self.count, &self.resolve, 0);
        encoder.copy_buffer_to_buffer(&self.resolve, 0, &self.readback, 0, self.readback.size());
    }

    /// After the submission, inside [`super::wgpu_util::scoped`] (waits for the GPU): the ms from timestamp 0 to
    /// each later one; `None` if the ticks are out of order (a wrapped or reset counter).
    pub fn read_ms(&self, ctx: &RenderContext) -> Result<Option<Vec<f64>>, RenderError> {
        let bytes = map_and_read(ctx, &self.readback, self.what)?;
        let ticks: Vec<u64> =
            bytes.chunks_exact(8).map(|b| u64::from_le_bytes(std::array::from_fn(|i| b[i]))).collect();
        let ordered = ticks.windows(2).all(|w| w[0] <= w[1]);
        let ms = |t: u64| (t - ticks[0]) as f64 * self.period_ns / 1e6;
        Ok(ordered.then(|| ticks[1..].iter().map(|&t| ms(t)).collect()))
    }
}
