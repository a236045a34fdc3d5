//! Eye-Dome Lighting's term pass (shaders/shade_edl.wgsl; the CPU twin: [`crate::shading::cpu::edl`]).

use super::{depth_pass_shader, pipeline, TermPass};
use crate::render::RenderContext;
use crate::shading::uniform::ShadeUniform;
use crate::shading::{pattern, FrameConsts, ShadeParams};

pub(crate) const SHADER: &str = depth_pass_shader!("shade_edl.wgsl");

/// EDL samples no table: its 8 neighbours travel in the uniform.
pub(crate) struct EdlPass {
    pipeline: wgpu::ComputePipeline,
}

impl EdlPass {
    pub fn new(device: &wgpu::Device, layout: &wgpu::BindGroupLayout) -> EdlPass {
        EdlPass { pipeline: pipeline(device, "shade_edl.wgsl", SHADER, layout) }
    }
}

impl TermPass for EdlPass {
    fn prepare(&mut self, _: &RenderContext, params: &ShadeParams, _: &FrameConsts, uniform: &mut ShadeUniform) {
        let edl = &params.edl;
        uniform.samples = 8;
        uniform.strength = if edl.strength.is_finite() { edl.strength.max(0.0) } else { 0.0 };
        let offsets = pattern::edl_offsets(edl.radius).map(|o| o.map(|v| v as i32));
        uniform.edl_offsets = std::array::from_fn(|r| {
            let (a, b) = (offsets[2 * r], offsets[2 * r + 1]);
            [a[0], a[1], b[0], b[1]]
        });
    }

    fn pipeline(&self) -> &wgpu::ComputePipeline {
        &self.pipeline
    }

    fn table(&self) -> Option<&wgpu::Buffer> {
        None
    }
}
