//! Node points on the GPU: a pool of a few large storage buffers,
//! sub-allocated per node.
//!
//! Every node's [`PointVertex`]es (16 bytes a point, and a 4-byte tag word in
//! a buffer beside each pool buffer) live in a range of one
//! of the renderer's pool buffers, usable both as the quad path's instance
//! vertex buffer (bound at the range's offset) and as the compute path's
//! storage buffer (one bind group per pool buffer, so a frame rasterizes all
//! the points of a pool buffer in one dispatch, whatever the number of
//! nodes). A pool buffer holds at most what one storage binding may hold
//! (128 MiB, 8M points, on lavapipe; `max_storage_buffer_binding_size` and
//! `max_buffer_size` in general); a node larger than that is split into
//! several ranges, each drawn as its own draw; the caller does not see the
//! split.
//!
//! Allocation is first fit over a sorted free list per pool buffer
//! (coalescing on free); when no buffer has room, a new one is made, of
//! twice the size of the last one (from [`MIN_POOL_POINTS`] up to the
//! binding limit). A [`GpuNode`] is a handle to its ranges and gives them
//! back when dropped; a pool buffer with nothing left in it is released.
//! [`GpuNode::bytes`] counts the node's own ranges, not the pool's slack.

use super::shader_structs::PointVertex;
use std::ops::Range;
use std::sync::{Arc, Mutex, MutexGuard};

/// The smallest pool buffer, points (16 MiB).
pub(crate) const MIN_POOL_POINTS: u32 = 1 << 20;

const POINT_BYTES: u64 = std::mem::size_of::<PointVertex>() as u64;

/// GPU memory a point takes: its vertex and its tag word ([`super::filter::PointTag`]).
pub const GPU_BYTES_PER_POINT: u64 = POINT_BYTES + 4;

/// Zero tag words, written where a node comes without tags.
static ZERO_TAGS: [u32; 16384] = [0; 16384];

/// One node's points on the GPU (see [`super::Renderer::upload`]): ranges of
/// the renderer's point pool, given back when the node is dropped.
pub struct GpuNode {
    pub(crate) chunks: Vec<NodeChunk>,
    pool: Option<Arc<Mutex<PoolState>>>,
    points: u32,
    bytes: u64,
}

/// One range of a node in the pool: `points` points from point `first` of pool buffer `buffer`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct NodeChunk {
    pub buffer: usize,
    pub first: u32,
    pub points: u32,
}

impl GpuNode {
    /// GPU memory held, bytes (20 a point: the node's ranges of the pool and of its tags).
    pub fn bytes(&self) -> u64 {
        self.bytes
    }

    pub fn points(&self) -> u32 {
        self.points
    }

    /// How many buffers the node was split into (1 unless it passed the binding limit).
    pub fn buffers(&self) -> usize {
        self.chunks.len()
    }

    /// Whether the node's ranges are in `pool` (a node drawn by another renderer is not).
    pub(crate) fn is_in(&self, pool: &PointPool) -> bool {
        self.pool.as_ref().is_some_and(|p| Arc::ptr_eq(p, &pool.state))
    }
}

impl Drop for GpuNode {
    fn drop(&mut self) {
        if let Some(pool) = &self.pool {
            let mut state = pool.lock().unwrap_or_else(|e| e.into_inner());
            for chunk in &self.chunks {
                state.free(chunk);
            }
        }
    }
}

/// One pool buffer, with the compute path's bind group for it.
pub(crate) struct PoolBuffer {
    pub buffer: wgpu::Buffer,
    /// Each point's tag word ([`super::filter::PointTag`]), at the point's index:
    /// what the splat passes' class and return filters read.
    pub tags: wgpu::Buffer,
    pub bind_group: wgpu::BindGroup,
    pub capacity: u32,
    /// Free ranges of points, sorted, disjoint and not adjacent.
    free: Vec<Range<u32>>,
}

impl PoolBuffer {
    fn used(&self) -> u32 {
        self.capacity - self.free.iter().map(|r| r.end - r.start).sum::<u32>()
    }
}

pub(crate) struct PoolState {
    /// Released buffers leave `None`, so that chunk indices stay valid.
    pub buffers: Vec<Option<PoolBuffer>>,
    next_capacity: u32,
}

impl PoolState {
    fn free(&mut self, chunk: &NodeChunk) {
        let Some(Some(buffer)) = self.buffers.get_mut(chunk.buffer) else { return };
        free_range(&mut buffer.free, chunk.first..chunk.first + chunk.points);
        if buffer.free.len() == 1 && buffer.free[0] == (0..buffer.capacity) {
            self.buffers[chunk.buffer] = None;
        }
    }
}

/// Gives `range` back to the sorted free list, merging it with its neighbours.
fn free_range(free: &mut Vec<Range<u32>>, range: Range<u32>) {
    if range.is_empty() {
        return;
    }
    let at = free.partition_point(|r| r.start < range.start);
    let merges_prev = at > 0 && free[at - 1].end == range.start;
    let merges_next = at < free.len() && free[at].start == range.end;
    match (merges_prev, merges_next) {
        (true, true) => {
            free[at - 1].end = free[at].end;
            free.remove(at);
        }
        (true, false) => free[at - 1].end = range.end,
        (false, true) => free[at].start = range.start,
        (false, false) => free.insert(at, range),
    }
}

/// Takes `n` points from the first free range that holds them.
fn take_first_fit(free: &mut Vec<Range<u32>>, n: u32) -> Option<u32> {
    let i = free.iter().position(|r| r.end - r.start >= n)?;
    let first = free[i].start;
    free[i].start += n;
    if free[i].is_empty() {
        free.remove(i);
    }
    Some(first)
}

/// The renderer's point pool (shared with the nodes, which free their ranges on drop).
pub(crate) struct PointPool {
    pub state: Arc<Mutex<PoolState>>,
    max_points: u32,
}

impl PointPool {
    pub fn new(max_points: u32) -> PointPool {
        let state = PoolState { buffers: Vec::new(), next_capacity: MIN_POOL_POINTS.min(max_points.max(1)) };
        PointPool { state: Arc::new(Mutex::new(state)), max_points: max_points.max(1) }
    }

    pub fn lock(&self) -> MutexGuard<'_, PoolState> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Points held by live nodes and the pool's capacity, points.
    #[allow(dead_code)]
    pub fn usage(&self) -> (u64, u64) {
        let state = self.lock();
        let live = state.buffers.iter().flatten();
        live.fold((0, 0), |(u, c), b| (u + u64::from(b.used()), c + u64::from(b.capacity)))
    }

    /// Copies the points and their tag words into the pool (written before
    /// the next submission); no tags (`tags` empty) writes zero words, so a
    /// range never keeps an earlier node's tags.
    pub fn upload(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        points_layout: &wgpu::BindGroupLayout,
        points: &[PointVertex],
        tags: &[u32],
    ) -> GpuNode {
        assert!(tags.is_empty() || tags.len() == points.len(), "a tag word a point, or none");
        let count = u32::try_from(points.len())
            .unwrap_or_else(|_| panic!("a node holds at most {} points, not {}", u32::MAX, points.len()));
        if count == 0 {
            return GpuNode { chunks: Vec::new(), pool: None, points: 0, bytes: 0 };
        }
        let mut state = self.lock();
        let chunks: Vec<NodeChunk> = split(points.len(), self.max_points)
            .map(|range| {
                let n = range.len() as u32;
                let chunk = self.allocate(&mut state, device, points_layout, n);
                let pooled = state.buffers[chunk.buffer].as_ref().expect("just allocated");
                let first = u64::from(chunk.first);
                queue.write_buffer(&pooled.buffer, first * POINT_BYTES, bytemuck::cast_slice(&points[range.clone()]));
                match tags.get(range.clone()) {
                    Some(t) if !t.is_empty() => queue.write_buffer(&pooled.tags, first * 4, bytemuck::cast_slice(t)),
                    _ => {
                        for part in split(range.len(), ZERO_TAGS.len() as u32) {
                            let at = (first + part.start as u64) * 4;
                            queue.write_buffer(&pooled.tags, at, bytemuck::cast_slice(&ZERO_TAGS[..part.len()]));
                        }
                    }
                }
                chunk
            })
            .collect();
        drop(state);
        GpuNode { chunks, pool: Some(self.state.clone()), points: count, bytes: u64::from(count) * GPU_BYTES_PER_POINT }
    }

    fn allocate(
        &self,
        state: &mut PoolState,
        device: &wgpu::Device,
        points_layout: &wgpu::BindGroupLayout,
        n: u32,
    ) -> NodeChunk {
        for (i, slot) in state.buffers.iter_mut().enumerate() {
            if let Some(buffer) = slot {
                if let Some(first) = take_first_fit(&mut buffer.free, n) {
                    return NodeChunk { buffer: i, first, points: n };
                }
            }
        }
        let capacity = state.next_capacity.max(n).min(self.max_points);
        state.next_capacity = capacity.saturating_mul(2).min(self.max_points);
        let buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("point pool"),
            size: u64::from(capacity) * POINT_BYTES,
            usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let tags = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("point pool tags"),
            size: u64::from(capacity) * 4,
            usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("point pool"),
            layout: points_layout,
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: buffer.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 1, resource: tags.as_entire_binding() },
            ],
        });
        let free = std::iter::once(0..capacity).collect();
        let mut pooled = PoolBuffer { buffer, tags, bind_group, capacity, free };
        let first = take_first_fit(&mut pooled.free, n).expect("a new buffer holds the chunk");
        let index = match state.buffers.iter().position(Option::is_none) {
            Some(i) => {
                state.buffers[i] = Some(pooled);
                i
            }
            None => {
                state.buffers.push(Some(pooled));
                state.buffers.len() - 1
            }
        };
        NodeChunk { buffer: index, first, points: n }
    }
}

/// The most points one buffer may hold on this device.
pub(crate) fn max_points_per_buffer(limits: &wgpu::Limits) -> u32 {
    let bytes = limits.max_storage_buffer_binding_size.min(limits.max_buffer_size);
    let by_bytes = bytes / POINT_BYTES;
    // The compute path's 2-D grid of 256-point workgroups must reach every point.
    let per_dim = u64::from(limits.max_compute_workgroups_per_dimension.max(1));
    let by_dispatch = per_dim * per_dim * 256;
    by_bytes.min(by_dispatch).min(u64::from(u32::MAX)) as u32
}

/// Splits `len` points into buffers of at most `max` points.
pub(crate) fn split(len: usize, max: u32) -> impl Iterator<Item = std::ops::Range<usize>> {
    let max = max.max(1) as usize;
    (0..len.div_ceil(max)).map(move |i| i * max..((i + 1) * max).min(len))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn split_covers_every_point_once_within_the_limit() {
        let ranges: Vec<_> = split(10, 4).collect();
        assert_eq!(ranges, vec![0..4, 4..8, 8..10]);
        assert_eq!(split(0, 4).count(), 0);
        assert_eq!(split(8, 4).count(), 2);
    }

    #[test]
    fn lavapipe_sized_limits_give_8m_points_a_buffer() {
        let limits = wgpu::Limits {
            max_storage_buffer_binding_size: 128 << 20,
            max_buffer_size: 1 << 40,
            ..wgpu::Limits::default()
        };
        assert_eq!(max_points_per_buffer(&limits), 8 << 20);
    }

    #[test]
    fn the_free_list_takes_first_fit_and_coalesces() {
        let mut free: Vec<Range<u32>> = std::iter::once(0..100).collect();
        assert_eq!(take_first_fit(&mut free, 30), Some(0));
        assert_eq!(take_first_fit(&mut free, 30), Some(30));
        assert_eq!(take_first_fit(&mut free, 30), Some(60));
        assert_eq!(free, vec![90..100]);
        assert_eq!(take_first_fit(&mut free, 11), None);
        free_range(&mut free, 30..60);
        assert_eq!(free, vec![30..60, 90..100]);
        assert_eq!(take_first_fit(&mut free, 10), Some(30));
        free_range(&mut free, 0..30);
        assert_eq!(free, vec![0..30, 40..60, 90..100]);
        free_range(&mut free, 30..40);
        free_range(&mut free, 60..90);
        assert_eq!(free, vec![0..100]);
    }
}
