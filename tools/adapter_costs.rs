//! What a full-screen compute pass pays for on this adapter, access by access:
//! the figures behind the renderer's choices for CPU adapters (docs/benchmarks.md,
//! "What a pass costs on lavapipe").
//!
//! Each row is one 1280×720 dispatch (one invocation a pixel) doing one kind
//! of work, timed as the wall clock of 5 dispatches submitted together over
//! 5, median of 3 after a warm-up. On lavapipe every access whose address
//! differs per invocation is a loop over the SIMD lanes, whatever the memory
//! (texture, storage buffer or workgroup memory), so a pass costs about its
//! accesses a pixel.
//!
//! ```sh
//! cargo run --release --features adapter-costs --example adapter_costs
//! ```

use pointao::render::RenderContext;
use std::time::Instant;

const WIDTH: u32 = 1280;
const HEIGHT: u32 = 720;

/// The bindings every kernel may use; each kernel's body below uses some.
const HEADER: &str = r#"
@group(0) @binding(0) var input: texture_2d<u32>;
@group(0) @binding(1) var output: texture_storage_2d<r32float, write>;
@group(0) @binding(4) var output_rgba16: texture_storage_2d<rgba16float, write>;
@group(0) @binding(2) var<storage, read> input_buffer: array<u32>;
@group(0) @binding(3) var<storage, read_write> output_buffer: array<f32>;
@group(0) @binding(5) var<uniform> offsets: array<vec4<i32>, 8>;
const W: u32 = 1280u;
const H: u32 = 720u;
var<workgroup> tile: array<f32, 576>;
var<workgroup> flag: atomic<u32>;
fn clamped(p: vec2<i32>) -> u32 {
    return u32(clamp(p.y, 0, i32(H) - 1)) * W + u32(clamp(p.x, 0, i32(W) - 1));
}
"#;

/// (what it measures, workgroup side, `main`'s body with `id`, `li` and `group` in scope).
const KERNELS: &[(&str, u32, &str)] = &[
    ("nothing", 16, "if id.x == W { output_buffer[0] = 1.0; }"),
    ("1 buffer load, 1 buffer store", 16, "output_buffer[id.y * W + id.x] = f32(input_buffer[id.y * W + id.x]);"),
    ("1 texture load, 1 buffer store", 16, "output_buffer[id.y * W + id.x] = f32(textureLoad(input, vec2<i32>(id.xy), 0).x);"),
    (
        "1 texture load, 1 texture store",
        16,
        "textureStore(output, vec2<i32>(id.xy), vec4<f32>(f32(textureLoad(input, vec2<i32>(id.xy), 0).x)));",
    ),
    (
        "9 texture loads",
        16,
        "var s = 0u; for (var k = 0; k < 9; k++) { s += textureLoad(input, clamp(vec2<i32>(id.xy) + vec2<i32>(k % 3 - 1, k / 3 - 1), vec2<i32>(0), vec2<i32>(i32(W) - 1, i32(H) - 1)), 0).x; } output_buffer[id.y * W + id.x] = f32(s);",
    ),
    (
        "9 buffer loads",
        16,
        "var s = 0u; for (var k = 0; k < 9; k++) { s += input_buffer[clamped(vec2<i32>(id.xy) + vec2<i32>(k % 3 - 1, k / 3 - 1))]; } output_buffer[id.y * W + id.x] = f32(s);",
    ),
    (
        "a barrier",
        16,
        "tile[li] = f32(li); workgroupBarrier(); output_buffer[id.y * W + id.x] = tile[255u - li];",
    ),
    (
        "a barrier and a workgroup atomic",
        16,
        "tile[li] = f32(li); if (li & 7u) == 0u { atomicAdd(&flag, 1u); } if workgroupUniformLoad(&flag) == 0u { return; } output_buffer[id.y * W + id.x] = tile[255u - li];",
    ),
    (
        "a 24×24 tile of texture loads (2.25 a pixel), a barrier",
        16,
        "let origin = vec2<i32>(group.xy) * 16 - vec2<i32>(4); for (var k = li; k < 576u; k += 256u) { tile[k] = f32(textureLoad(input, clamp(origin + vec2<i32>(i32(k) % 24, i32(k) / 24), vec2<i32>(0), vec2<i32>(i32(W) - 1, i32(H) - 1)), 0).x); } workgroupBarrier(); output_buffer[id.y * W + id.x] = tile[li];",
    ),
    (
        "a barrier, 49 workgroup-memory loads",
        16,
        "tile[li] = f32(li); workgroupBarrier(); var s = 0.0; for (var j = 0; j < 7; j++) { for (var i = 0; i < 7; i++) { s += tile[(i32(li) + j * 22 + i) % 576]; } } output_buffer[id.y * W + id.x] = s;",
    ),
    (
        "a barrier, 25 workgroup-memory loads",
        16,
        "tile[li] = f32(li); workgroupBarrier(); var s = 0.0; for (var j = 0; j < 5; j++) { for (var i = 0; i < 5; i++) { s += tile[(i32(li) + j * 22 + i) % 576]; } } output_buffer[id.y * W + id.x] = s;",
    ),
    (
        "1 texture load, 1 rgba16float store",
        16,
        "textureStore(output_rgba16, vec2<i32>(id.xy), vec4<f32>(f32(textureLoad(input, vec2<i32>(id.xy), 0).x)));",
    ),
    (
        "a barrier, 81 workgroup-memory loads in nested 9×9 loops",
        16,
        "tile[li] = f32(li); workgroupBarrier(); var s = 0.0; for (var j = 0; j < 9; j++) { for (var i = 0; i < 9; i++) { s += tile[(i32(li) + j * 24 + i) % 576]; } } output_buffer[id.y * W + id.x] = s;",
    ),
    (
        "a barrier, 81 workgroup-memory loads in one flat loop",
        16,
        "tile[li] = f32(li); workgroupBarrier(); var s = 0.0; for (var k = 0; k < 81; k++) { s += tile[(i32(li) + (k / 9) * 24 + k % 9) % 576]; } output_buffer[id.y * W + id.x] = s;",
    ),
    (
        "a barrier the invocations return before, 1 buffer store",
        16,
        "if id.x < W { output_buffer[id.y * W + id.x] = 1.0; return; } tile[li] = 1.0; workgroupBarrier(); output_buffer[0] = tile[255u - li];",
    ),
    (
        "EDL's loop: 9 texture loads, its 8 offsets from a storage buffer",
        8,
        "let p = vec2<i32>(id.xy); var s = f32(textureLoad(input, p, 0).x); for (var k = 0u; k < 8u; k++) { let q = clamp(p + vec2<i32>(i32(input_buffer[2u * k]), i32(input_buffer[2u * k + 1u])), vec2<i32>(0), vec2<i32>(i32(W) - 1, i32(H) - 1)); s += f32(textureLoad(input, q, 0).x); } textureStore(output, p, vec4<f32>(s));",
    ),
    (
        "EDL's loop: 9 texture loads, its 8 offsets from a uniform array",
        8,
        "let p = vec2<i32>(id.xy); var s = f32(textureLoad(input, p, 0).x); for (var k = 0u; k < 8u; k++) { let q = clamp(p + offsets[k].xy, vec2<i32>(0), vec2<i32>(i32(W) - 1, i32(H) - 1)); s += f32(textureLoad(input, q, 0).x); } textureStore(output, p, vec4<f32>(s));",
    ),
];

fn main() {
    let ctx = RenderContext::headless().expect("a wgpu adapter");
    let device = &ctx.device;
    println!("{}, {WIDTH}×{HEIGHT}, one invocation a pixel", ctx.describe());
    let extent = wgpu::Extent3d { width: WIDTH, height: HEIGHT, depth_or_array_layers: 1 };
    let texture = |format, usage| {
        device
            .create_texture(&wgpu::TextureDescriptor {
                label: None,
                size: extent,
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
            .create_view(&Default::default())
    };
    let input = texture(wgpu::TextureFormat::R32Uint, wgpu::TextureUsages::TEXTURE_BINDING);
    let output = texture(wgpu::TextureFormat::R32Float, wgpu::TextureUsages::STORAGE_BINDING);
    let output_rgba16 = texture(wgpu::TextureFormat::Rgba16Float, wgpu::TextureUsages::STORAGE_BINDING);
    let buffer = || {
        device.create_buffer(&wgpu::BufferDescriptor {
            label: None,
            size: u64::from(WIDTH * HEIGHT * 4),
            usage: wgpu::BufferUsages::STORAGE,
            mapped_at_creation: false,
        })
    };
    let (input_buffer, output_buffer) = (buffer(), buffer());
    let offsets = device.create_buffer(&wgpu::BufferDescriptor {
        label: None,
        size: 128,
        usage: wgpu::BufferUsages::UNIFORM,
        mapped_at_creation: false,
    });
    println!("| work a pixel | ms a pass |\n|---|---:|");
    for &(what, side, body) in KERNELS {
        let source = format!(
            "{HEADER}@compute @workgroup_size({side}, {side}) fn main(@builtin(global_invocation_id) id: vec3<u32>, \
             @builtin(local_invocation_index) li: u32, @builtin(workgroup_id) group: vec3<u32>) {{ {body} }}"
        );
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some(what),
            source: wgpu::ShaderSource::Wgsl(source.into()),
        });
        let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(what),
            layout: None,
            module: &module,
            entry_point: Some("main"),
            compilation_options: Default::default(),
            cache: None,
        });
        // The derived layout holds only the bindings the body uses.
        let uses = |name: &str| body.contains(name);
        let mut entries = Vec::new();
        if uses("textureLoad(input") {
            entries.push(wgpu::BindGroupEntry { binding: 0, resource: wgpu::BindingResource::TextureView(&input) });
        }
        if uses("textureStore(output,") {
            entries.push(wgpu::BindGroupEntry { binding: 1, resource: wgpu::BindingResource::TextureView(&output) });
        }
        if uses("textureStore(output_rgba16") {
            entries.push(wgpu::BindGroupEntry {
                binding: 4,
                resource: wgpu::BindingResource::TextureView(&output_rgba16),
            });
        }
        if uses("input_buffer[") {
            entries.push(wgpu::BindGroupEntry { binding: 2, resource: input_buffer.as_entire_binding() });
        }
        if uses("offsets[") {
            entries.push(wgpu::BindGroupEntry { binding: 5, resource: offsets.as_entire_binding() });
        }
        if uses("output_buffer[") {
            entries.push(wgpu::BindGroupEntry { binding: 3, resource: output_buffer.as_entire_binding() });
        }
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(what),
            layout: &pipeline.get_bind_group_layout(0),
            entries: &entries,
        });
        let dispatches = 5;
        let mut ms: Vec<f64> = (0..4)
            .map(|_| {
                let start = Instant::now();
                let mut encoder = device.create_command_encoder(&Default::default());
                {
                    let mut pass = encoder.begin_compute_pass(&Default::default());
                    pass.set_pipeline(&pipeline);
                    pass.set_bind_group(0, &bind_group, &[]);
                    for _ in 0..dispatches {
                        pass.dispatch_workgroups(WIDTH.div_ceil(side), HEIGHT.div_ceil(side), 1);
                    }
                }
                ctx.queue.submit([encoder.finish()]);
                device.poll(wgpu::PollType::wait_indefinitely()).expect("the device answers");
                start.elapsed().as_secs_f64() * 1e3 / f64::from(dispatches)
            })
            .skip(1)
            .collect();
        ms.sort_by(f64::total_cmp);
        println!("| {what} | {:.1} |", ms[1]);
    }
}
