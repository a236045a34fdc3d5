//! GPU time from timestamp queries, for the renderer and the shading stage.
//!
//! A [`GpuTimer`] holds a few timestamps that the passes write themselves
//! (`timestamp_writes`, which needs only `Features::TIMESTAMP_QUERY`, not the
//! inside-passes feature); [`GpuTimer::read_ms`] returns each one's time after
//! the first. [`super::Renderer::set_gpu_timing`] and
//! `ShadingPass::set_gpu_timing` turn it off.
//!
//! Two ways to read them back. By default each frame waits for its own
//! figures (exact per-frame numbers for `render` and `bench`; the frame does
//! not overlap the next one). *Deferred* (the viewer,
//! `set_gpu_timing_deferred`), a frame resolves its timestamps into one of a
//! ring of [`RING`] readback buffers and asks for it to be mapped; later
//! frames poll the device without blocking and take whatever mappings have
//! finished, so the figures of frame k arrive at frame k + 1 or later and
//! no frame ever waits for the GPU. When every buffer of the ring is still in
//! flight (the GPU is that far behind), a frame goes untimed rather than wait.
//!
//! The renderer's frame writes four: the start of its first pass, the end of
//! the splat work (for the compute path, the end of its resolve), the end of
//! the fill and the end of its last pass ([`GpuTimes`]). The shading pass writes two: its start and end.

use super::wgpu_util::map_and_read;
use super::{GpuFailure, RenderContext, RenderError};
use std::sync::mpsc::{self, Receiver, TryRecvError};
use std::sync::Mutex;

/// Readback buffers of a deferred timer: a frame's figures may arrive up to
/// this many frames late before frames go untimed.
pub const RING: usize = 3;

pub(crate) struct GpuTimer {
    query_set: wgpu::QuerySet,
    resolve: wgpu::Buffer,
    count: u32,
    /// Nanoseconds per timestamp tick.
    period_ns: f64,
    what: &'static str,
    deferred: bool,
    ring: Mutex<Ring>,
}

/// The readback buffers and what each holds.
struct Ring {
    slots: Vec<(wgpu::Buffer, Slot)>,
    /// Frames resolved so far (the current one included).
    frame: u64,
    /// The slot the current frame resolved into, if one was free.
    current: Option<usize>,
}

enum Slot {
    Free,
    /// Holds frame `.0`'s timestamps once the GPU gets there; not yet asked to map.
    Copied(u64),
    /// Asked to map; the receiver says when it is.
    Mapping(u64, Receiver<Result<(), wgpu::BufferAsyncError>>),
}

/// GPU time of one frame, ms.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpuTimes {
    /// The whole frame: splats, fill, normals.
    pub frame_ms: f64,
    /// The splat work alone: the quad pass, or the compute rasterizer and its resolve.
    pub splat_ms: f64,
    /// The fill pass and its copy back (0 with fill off); the rest of the
    /// frame after splats and fill is the normal pass.
    pub fill_ms: f64,
    /// Which frame of its renderer (1 for the first `render` call) these are
    /// the figures of: the frame itself, or with deferred timing an earlier one.
    pub frame: u64,
}

/// Timestamps of one frame, as ms after its first one.
pub(crate) struct Timed {
    pub frame: u64,
    pub ms: Vec<f64>,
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
        let slots = (0..RING)
            .map(|_| (buffer(wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ), Slot::Free))
            .collect();
        Some(GpuTimer {
            query_set,
            resolve,
            count,
            period_ns: f64::from(ctx.queue.get_timestamp_period()),
            what,
            deferred: false,
            ring: Mutex::new(Ring { slots, frame: 0, current: None }),
        })
    }

    /// Whether [`GpuTimer::read_ms`] waits for this frame's figures (false,
    /// the default) or returns those of earlier frames that have arrived.
    pub fn set_deferred(&mut self, deferred: bool) {
        self.deferred = deferred;
        // Mappings still in flight are dropped (unmapping cancels them).
        let ring = self.ring.get_mut().unwrap_or_else(std::sync::PoisonError::into_inner);
        for (buffer, slot) in &mut ring.slots {
            if matches!(slot, Slot::Mapping(..)) {
                buffer.unmap();
            }
            *slot = Slot::Free;
        }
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

    /// After the last pass: copies the timestamps into a free readback buffer
    /// of the ring, where [`GpuTimer::read_ms`] finds them (none free: this
    /// frame goes untimed).
    pub fn resolve(&self, encoder: &mut wgpu::CommandEncoder) {
        let mut ring = self.ring.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        ring.frame += 1;
        let frame = ring.frame;
        // A slot still `Copied` belongs to a frame that never reached `read_ms` (it failed).
        for (_, slot) in &mut ring.slots {
            if matches!(slot, Slot::Copied(_)) {
                *slot = Slot::Free;
            }
        }
        let free = ring.slots.iter().position(|(_, s)| matches!(s, Slot::Free));
        ring.current = free;
        if let Some(i) = free {
            let (buffer, slot) = &mut ring.slots[i];
            encoder.resolve_query_set(&self.query_set, 0..self.count, &self.resolve, 0);
            encoder.copy_buffer_to_buffer(&self.resolve, 0, buffer, 0, buffer.size());
            *slot = Slot::Copied(frame);
        }
    }

    /// After the submission, inside [`super::wgpu_util::scoped`]: the ms from
    /// timestamp 0 to each later one, of this frame (waiting for the GPU), or
    /// when deferred of the newest earlier frame whose figures arrived since
    /// the last call (never waiting; `None` when none did). `None` too if the
    /// ticks are out of order (a wrapped or reset counter).
    pub fn read_ms(&self, ctx: &RenderContext) -> Result<Option<Timed>, RenderError> {
        let mut ring = self.ring.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        let current = ring.current.take();
        if !self.deferred {
            let Some(i) = current else { return Ok(None) };
            let (buffer, slot) = &mut ring.slots[i];
            let Slot::Copied(frame) = std::mem::replace(slot, Slot::Free) else { return Ok(None) };
            let bytes = map_and_read(ctx, buffer, self.what)?;
            return Ok(self.ms(&bytes).map(|ms| Timed { frame, ms }));
        }
        // First what earlier frames left (so this frame's figures never come
        // back from its own call), then ask for this frame's mapping.
        let failed = |cause| RenderError::Gpu { what: self.what, cause };
        ctx.device.poll(wgpu::PollType::Poll).map_err(|e| failed(GpuFailure::Poll(e)))?;
        let mut newest: Option<Timed> = None;
        for (buffer, slot) in &mut ring.slots {
            let Slot::Mapping(frame, done) = slot else { continue };
            let frame = *frame;
            match done.try_recv() {
                Err(TryRecvError::Empty) => continue,
                Err(TryRecvError::Disconnected) => return Err(failed(GpuFailure::NoCallback)),
                Ok(Err(e)) => return Err(failed(GpuFailure::Map(e))),
                Ok(Ok(())) => {}
            }
            let bytes = buffer.get_mapped_range(..).map_err(|e| failed(GpuFailure::Range(e)))?.to_vec();
            buffer.unmap();
            *slot = Slot::Free;
            if newest.as_ref().is_none_or(|n| n.frame < frame) {
                newest = self.ms(&bytes).map(|ms| Timed { frame, ms });
            }
        }
        if let Some(i) = current {
            let (buffer, slot) = &mut ring.slots[i];
            if let Slot::Copied(frame) = *slot {
                let (sender, receiver) = mpsc::channel();
                buffer.map_async(wgpu::MapMode::Read, .., move |result| {
                    let _ = sender.send(result);
                });
                *slot = Slot::Mapping(frame, receiver);
            }
        }
        Ok(newest)
    }

    /// Ms after the first timestamp of each later one; `None` when out of order.
    fn ms(&self, bytes: &[u8]) -> Option<Vec<f64>> {
        let ticks: Vec<u64> =
            bytes.chunks_exact(8).map(|b| u64::from_le_bytes(std::array::from_fn(|i| b[i]))).collect();
        let ordered = ticks.windows(2).all(|w| w[0] <= w[1]);
        let ms = |t: u64| (t - ticks[0]) as f64 * self.period_ns / 1e6;
        ordered.then(|| ticks[1..].iter().map(|&t| ms(t)).collect())
    }
}
