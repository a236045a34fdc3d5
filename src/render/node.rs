//! One node's points on the GPU.
//!
//! A node is one buffer of [`PointVertex`] (16 bytes a point), usable both as
//! the quad path's instance vertex buffer and as the compute path's storage
//! buffer. A node larger than what one storage binding may hold (128 MiB,
//! 8M points, on lavapipe; `max_storage_buffer_binding_size` and
//! `max_buffer_size` in general) is split into several buffers, each drawn
//! as its own draw; the caller does not see the split.

use super::gpu::PointVertex;
use wgpu::util::DeviceExt;

/// One node's points on the GPU (see [`super::Renderer::upload`]).
pub struct GpuNode {
    pub(crate) chunks: Vec<NodeChunk>,
    points: u32,
    bytes: u64,
}

/// One buffer of a node, with the compute path's bind group for it.
pub(crate) struct NodeChunk {
    pub buffer: wgpu::Buffer,
    pub bind_group: wgpu::BindGroup,
    pub points: u32,
}

impl GpuNode {
    /// GPU memory held, bytes.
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
}

/// The most points one buffer may hold on this device.
pub(crate) fn max_points_per_buffer(limits: &wgpu::Limits) -> u32 {
    let bytes = limits.max_storage_buffer_binding_size.min(limits.max_buffer_size);
    let by_bytes = bytes / std::mem::size_of::<PointVertex>() as u64;
    // The compute path's 2-D grid of 256-thread workgroups must reach every point.
    let per_dim = u64::from(limits.max_compute_workgroups_per_dimension.max(1));
    let by_dispatch = per_dim * per_dim * 256;
    by_bytes.min(by_dispatch).min(u64::from(u32::MAX)) as u32
}

/// Splits `len` points into buffers of at most `max` points.
pub(crate) fn split(len: usize, max: u32) -> impl Iterator<Item = std::ops::Range<usize>> {
    let max = max.max(1) as usize;
    (0..len.div_ceil(max)).map(move |i| i * max..((i + 1) * max).min(len))
}

pub(crate) fn upload(
    device: &wgpu::Device,
    points_layout: &wgpu::BindGroupLayout,
    max_points: u32,
    points: &[PointVertex],
) -> GpuNode {
    let count = u32::try_from(points.len())
        .unwrap_or_else(|_| panic!("a node holds at most {} points, not {}", u32::MAX, points.len()));
    let chunks: Vec<NodeChunk> = split(points.len(), max_points)
        .map(|range| {
            let buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("node points"),
                contents: bytemuck::cast_slice(&points[range.clone()]),
                usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::STORAGE,
            });
            let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("node points"),
                layout: points_layout,
                entries: &[wgpu::BindGroupEntry { binding: 0, resource: buffer.as_entire_binding() }],
            });
            NodeChunk { buffer, bind_group, points: range.len() as u32 }
        })
        .collect();
    let bytes = chunks.iter().map(|c| c.buffer.size()).sum();
    GpuNode { chunks, points: count, bytes }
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
}
