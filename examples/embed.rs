//! Embedding Surge in an existing wgpu application: the app owns its device and queue, drives
//! Surge's frames without ever blocking (`GpuSimulation::submit_frame` and `poll_frame`: the next
//! frame is recorded while the one before runs), and draws the particles straight
//! from Surge's position and velocity buffers (bound as instance vertex buffers, one draw per
//! particle chunk) into an offscreen texture, saved as a PNG. The sprites are depth-tested, so the
//! picture does not depend on the order the particles are stored in: Surge keeps them in cell
//! order, not in their original order (`GpuSimulation::particles`, `GpuSimulation::ids`).
//!
//! `cargo run --release --example embed -- [OUT.png]` (default `embed.png`). The test
//! `tests/embed.rs` runs it headless with small settings.

use std::path::Path;

use anyhow::Context;
use surge::core::{FluidBox, Scene};
use surge::gpu::GpuSimulation;

/// Size of the picture, pixels.
pub const WIDTH: u32 = 320;
/// Height of the picture, pixels.
pub const HEIGHT: u32 = 180;
/// Background colour of the picture (RGBA8).
pub const BACKGROUND: [u8; 4] = [20, 24, 32, 255];

const DRAW_WGSL: &str = r#"
// Particles as shaded round sprites, coloured by speed, seen from the +z side (orthographic).
struct Camera { scale: vec2<f32>, offset: vec2<f32>, radius: f32, max_speed: f32, pad: vec2<f32> }
@group(0) @binding(0) var<uniform> camera: Camera;

struct Out {
    @builtin(position) clip: vec4<f32>,
    @location(0) corner: vec2<f32>,
    @location(1) speed: f32,
}

@vertex
fn vs(@builtin(vertex_index) v: u32, @location(0) position: vec4<f32>, @location(1) velocity: vec4<f32>) -> Out {
    var corners = array<vec2<f32>, 6>(
        vec2(-1.0, -1.0), vec2(1.0, -1.0), vec2(1.0, 1.0),
        vec2(-1.0, -1.0), vec2(1.0, 1.0), vec2(-1.0, 1.0),
    );
    let c = corners[v];
    let centre = position.xy * camera.scale + camera.offset;
    var out: Out;
    out.clip = vec4(centre + c * camera.radius * camera.scale, 0.5 - position.z * 0.1, 1.0);
    out.corner = c;
    out.speed = length(velocity.xyz) / camera.max_speed;
    return out;
}

@fragment
fn fs(in: Out) -> @location(0) vec4<f32> {
    let r2 = dot(in.corner, in.corner);
    if r2 > 1.0 { discard; }
    let shade = sqrt(1.0 - r2) * 0.7 + 0.3;
    let slow = vec3(0.10, 0.35, 0.85);
    let fast = vec3(0.90, 0.95, 1.00);
    return vec4(mix(slow, fast, clamp(in.speed, 0.0, 1.0)) * shade, 1.0);
}
"#;

/// A small dam break for the example.
pub fn example_scene() -> Scene {
    let mut scene = Scene::dam_break();
    scene.domain.size = [0.64, 0.32, 0.08];
    scene.domain.cell_size = 0.02;
    scene.fluid = vec![FluidBox {
        min: [0.0; 3],
        max: [0.2, 0.24, 0.08],
    }];
    scene
}

/// Runs `frames` frames of the example scene on a device of the app's own and writes the picture
/// of the last one to `out`. Returns the particle count.
pub fn run(out: &Path, frames: u32) -> anyhow::Result<u32> {
    run_with_limits(out, frames, |limits| limits).map(|(particles, _)| particles)
}

/// [`run`] on a device whose limits `limits` derives from the ones Surge asks for (an app that
/// asks for less, say). Returns the particle count and the number of particle chunks drawn.
pub fn run_with_limits(
    out: &Path,
    frames: u32,
    limits: impl FnOnce(wgpu::Limits) -> wgpu::Limits,
) -> anyhow::Result<(u32, usize)> {
    // The application's own device, with the limits and features Surge needs (this app's own
    // drawing needs nothing beyond wgpu's baseline, which they include): Surge borrows it.
    // Its instance without wgpu's validation dispatch before each indirect dispatch, which Surge's
    // pressure solve does not need (`surge_gpu::instance_flags`).
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
    desc.flags = surge_gpu::instance_flags(desc.flags);
    let instance = wgpu::Instance::new(desc);
    let adapter = pollster::block_on(wgpu::util::initialize_adapter_from_env_or_default(
        &instance, None,
    ))
    .context("no GPU adapter (install mesa-vulkan-drivers for lavapipe)")?;
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        label: Some("embed.device"),
        required_limits: limits(surge::gpu::required_limits(&adapter)),
        required_features: surge::gpu::required_features(),
        ..Default::default()
    }))?;

    let scene = example_scene();
    let mut sim = GpuSimulation::new(&device, &queue, &scene)?;

    let format = wgpu::TextureFormat::Rgba8Unorm;
    let target = device.create_texture(&wgpu::TextureDescriptor {
        label: Some("embed.target"),
        size: wgpu::Extent3d {
            width: WIDTH,
            height: HEIGHT,
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format,
        usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        view_formats: &[],
    });
    let view = target.create_view(&Default::default());
    // Nearer sprites (larger z, smaller depth) hide farther ones whatever the draw order.
    let depth_format = wgpu::TextureFormat::Depth32Float;
    let depth = device.create_texture(&wgpu::TextureDescriptor {
        label: Some("embed.depth"),
        size: target.size(),
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: depth_format,
        usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
        view_formats: &[],
    });
    let depth_view = depth.create_view(&Default::default());
    // World metres to clip space: the domain's x-y face fills the picture with a margin.
    let [sx, sy, _] = scene.domain.size.map(|v| v as f32);
    let fit = (1.8 / sx).min(1.8 * WIDTH as f32 / HEIGHT as f32 / sy);
    let scale = [fit * HEIGHT as f32 / WIDTH as f32, fit];
    let camera: [f32; 8] = [
        scale[0],
        scale[1],
        -sx * scale[0] / 2.0,
        -sy * scale[1] / 2.0,
        scene.domain.cell_size as f32 * 0.35,
        3.0,
        0.0,
        0.0,
    ];
    let camera_buffer = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("embed.camera"),
        size: 32,
        usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    queue.write_buffer(&camera_buffer, 0, bytemuck::cast_slice(&camera));
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("embed.draw"),
        source: wgpu::ShaderSource::Wgsl(DRAW_WGSL.into()),
    });
    let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some("embed.draw"),
        layout: None,
        vertex: wgpu::VertexState {
            module: &module,
            entry_point: Some("vs"),
            compilation_options: Default::default(),
            buffers: &[
                Some(wgpu::VertexBufferLayout {
                    array_stride: 16,
                    step_mode: wgpu::VertexStepMode::Instance,
                    attributes: &wgpu::vertex_attr_array![0 => Float32x4],
                }),
                Some(wgpu::VertexBufferLayout {
                    array_stride: 16,
                    step_mode: wgpu::VertexStepMode::Instance,
                    attributes: &wgpu::vertex_attr_array![1 => Float32x4],
                }),
            ],
        },
        primitive: wgpu::PrimitiveState::default(),
        depth_stencil: Some(wgpu::DepthStencilState {
            format: depth_format,
            depth_write_enabled: Some(true),
            depth_compare: Some(wgpu::CompareFunction::Less),
            stencil: Default::default(),
            bias: Default::default(),
        }),
        multisample: Default::default(),
        fragment: Some(wgpu::FragmentState {
            module: &module,
            entry_point: Some("fs"),
            compilation_options: Default::default(),
            targets: &[Some(format.into())],
        }),
        multiview_mask: None,
        cache: None,
    });
    let bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("embed.camera"),
        layout: &pipeline.get_bind_group_layout(0),
        entries: &[wgpu::BindGroupEntry {
            binding: 0,
            resource: camera_buffer.as_entire_binding(),
        }],
    });
    let row_bytes = (WIDTH * 4).next_multiple_of(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT);
    let readback = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("embed.readback"),
        size: u64::from(row_bytes * HEIGHT),
        usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
        mapped_at_creation: false,
    });

    // The app's loop, which never waits for the GPU: it asks Surge for the next frame
    // (`submit_frame`: recorded and submitted, or recorded ahead while the frame before runs),
    // collects finished frames with non-blocking polls (`poll_frame`), and draws from the
    // particle buffers in its own encoder and submission after each collected frame. (Surge can
    // also record its substeps into the app's encoder, blocking once a frame: `begin_frame`,
    // `step`, `end_frame`, submit, `finish_frame`.)
    let draw = |sim: &GpuSimulation, last: bool| {
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("embed.draw"),
        });
        {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("embed.draw"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &view,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color {
                            r: srgb(BACKGROUND[0]),
                            g: srgb(BACKGROUND[1]),
                            b: srgb(BACKGROUND[2]),
                            a: 1.0,
                        }),
                        store: wgpu::StoreOp::Store,
                    },
                })],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &depth_view,
                    depth_ops: Some(wgpu::Operations {
                        load: wgpu::LoadOp::Clear(1.0),
                        store: wgpu::StoreOp::Discard,
                    }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_pipeline(&pipeline);
            pass.set_bind_group(0, &bind, &[]);
            // One instanced draw per particle chunk (one chunk unless the scene outgrows the
            // device's buffer limits).
            for chunk in sim.particles() {
                pass.set_vertex_buffer(0, chunk.positions.slice(..));
                pass.set_vertex_buffer(1, chunk.velocities.slice(..));
                pass.draw(0..6, 0..chunk.count);
            }
        }
        if last {
            encoder.copy_texture_to_buffer(
                target.as_image_copy(),
                wgpu::TexelCopyBufferInfo {
                    buffer: &readback,
                    layout: wgpu::TexelCopyBufferLayout {
                        offset: 0,
                        bytes_per_row: Some(row_bytes),
                        rows_per_image: Some(HEIGHT),
                    },
                },
                target.size(),
            );
        }
        queue.submit([encoder.finish()]);
    };
    let (mut requested, mut collected) = (0, 0);
    while collected < frames {
        if requested < frames && sim.submit_frame(&device, &queue)? {
            requested += 1;
        }
        match sim.poll_frame(&device, &queue)? {
            Some(stats) => {
                collected += 1;
                anyhow::ensure!(
                    stats.max_speed.is_finite(),
                    "frame {}: non-finite speed",
                    stats.frame
                );
                draw(&sim, collected == frames);
            }
            // The app's other work (input, its own drawing, presenting) goes here.
            None => std::thread::sleep(std::time::Duration::from_micros(500)),
        }
    }

    let (tx, rx) = std::sync::mpsc::channel();
    readback.slice(..).map_async(wgpu::MapMode::Read, move |r| {
        let _ = tx.send(r);
    });
    device.poll(wgpu::PollType::wait_indefinitely())?;
    rx.recv()??;
    let pixels: Vec<u8> = {
        let data = readback.slice(..).get_mapped_range()?;
        data.chunks(row_bytes as usize)
            .flat_map(|row| row[..(WIDTH * 4) as usize].to_vec())
            .collect()
    };
    readback.unmap();
    let image = image::RgbaImage::from_raw(WIDTH, HEIGHT, pixels).context("picture buffer size")?;
    image
        .save(out)
        .with_context(|| format!("cannot write {}", out.display()))?;
    Ok((sim.particle_count(), sim.particles().len()))
}

/// sRGB byte to the linear value a clear colour takes (the target is a linear format, so exact).
fn srgb(v: u8) -> f64 {
    f64::from(v) / 255.0
}

#[allow(
    dead_code,
    reason = "the test includes this file as a module and calls `run` itself"
)]
fn main() -> anyhow::Result<()> {
    let out = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "embed.png".into());
    let n = run(Path::new(&out), 30)?;
    println!("drew {n} particles after 30 frames into {out}");
    Ok(())
}
