//! The live renderer (`surge_gpu::live`) headless, into offscreen textures: a still pool drawn
//! as its surface covers the pixels its particles cover, both modes draw the obstacle, a tank with
//! no liquid yet draws none, and a simulation whose particles are split into chunks (no level set)
//! draws its particles in the surface modes, the same picture as the particle mode.
//!
//! Run: `cargo test --release -p surge-gpu --test gpu_live`.

use glam::Vec3;
use surge_core::emitter::{Emitter, Region};
use surge_core::{FluidBox, Obstacle, ObstacleShape, Scene};
use surge_gpu::GpuSimulation;
use surge_gpu::live::{DEPTH_FORMAT, LiveMode, LiveRenderer, LiveView};
use surge_gpu::testing::{test_context, test_context_with_buffer_limits};

const WIDTH: u32 = 200;
const HEIGHT: u32 = 120;
const FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
const BACKGROUND: wgpu::Color = wgpu::Color {
    r: 0.01,
    g: 0.012,
    b: 0.02,
    a: 1.0,
};

/// A 0.24 × 0.12 × 0.08 m tank of 1 cm cells, water 6 cm deep, a sphere half in it.
fn pool() -> Scene {
    let mut s = Scene::dam_break();
    s.domain.size = [0.24, 0.12, 0.08];
    s.domain.cell_size = 0.01;
    s.fluid = vec![FluidBox {
        min: [0.0; 3],
        max: [0.24, 0.06, 0.08],
    }];
    s.obstacles = vec![Obstacle {
        shape: ObstacleShape::Sphere { radius: 0.02 },
        center: [0.08, 0.05, 0.04],
        rotation: [0.0; 3],
        keyframes: vec![],
    }];
    s
}

/// Looking at the tank from the front, up and to the side.
fn camera(scene: &Scene) -> LiveView {
    let size = Vec3::from(scene.domain.size.map(|v| v as f32));
    let target = 0.5 * size;
    let eye = target + Vec3::new(0.12, 0.12, 0.3);
    LiveView {
        view: glam::camera::rh::view::look_at_mat4(eye, target, Vec3::Y),
        // Depth in [0, 1], as wgpu's clip space.
        proj: glam::camera::rh::proj::directx::perspective(
            40f32.to_radians(),
            WIDTH as f32 / HEIGHT as f32,
            0.01,
            2.0,
        ),
        eye,
    }
}

/// One picture of `sim` in `mode`: RGBA8 rows.
fn draw(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    live: &mut LiveRenderer,
    sim: &GpuSimulation,
    mode: LiveMode,
) -> Vec<[u8; 4]> {
    let texture = |format, usage| {
        device.create_texture(&wgpu::TextureDescriptor {
            label: None,
            size: wgpu::Extent3d {
                width: WIDTH,
                height: HEIGHT,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format,
            usage,
            view_formats: &[],
        })
    };
    let colour = texture(
        FORMAT,
        wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
    );
    let depth = texture(DEPTH_FORMAT, wgpu::TextureUsages::RENDER_ATTACHMENT);
    let row = 4 * WIDTH;
    let padded = row.next_multiple_of(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT);
    let buffer = device.create_buffer(&wgpu::BufferDescriptor {
        label: None,
        size: u64::from(padded * HEIGHT),
        usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
        mapped_at_creation: false,
    });
    let mut encoder = device.create_command_encoder(&Default::default());
    if mode.surface() {
        live.record_surface(queue, &mut encoder, sim)
            .expect("level set");
    }
    live.draw(
        queue,
        &mut encoder,
        &colour.create_view(&Default::default()),
        &depth.create_view(&Default::default()),
        BACKGROUND,
        &camera(sim.scene()),
        mode,
        sim,
    );
    encoder.copy_texture_to_buffer(
        colour.as_image_copy(),
        wgpu::TexelCopyBufferInfo {
            buffer: &buffer,
            layout: wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(padded),
                rows_per_image: Some(HEIGHT),
            },
        },
        colour.size(),
    );
    queue.submit([encoder.finish()]);
    buffer.slice(..).map_async(wgpu::MapMode::Read, |_| {});
    device
        .poll(wgpu::PollType::wait_indefinitely())
        .expect("the GPU finishes");
    let mapped = buffer.slice(..).get_mapped_range().expect("mapped");
    (0..HEIGHT as usize)
        .flat_map(|r| {
            mapped[r * padded as usize..][..row as usize]
                .chunks_exact(4)
                .map(|p| [p[0], p[1], p[2], p[3]])
                .collect::<Vec<_>>()
        })
        .collect()
}

/// Liquid pixels (as the viewer test classifies them): blue well above red.
fn liquid(p: &[u8; 4]) -> bool {
    let (r, b) = (i32::from(p[0]), i32::from(p[2]));
    b >= r + 20 && b >= 60
}

/// The obstacle's orange: red well above blue.
fn orange(p: &[u8; 4]) -> bool {
    i32::from(p[0]) >= i32::from(p[2]) + 60
}

fn count(pixels: &[[u8; 4]], keep: fn(&[u8; 4]) -> bool) -> usize {
    pixels.iter().filter(|p| keep(p)).count()
}

#[test]
fn the_surface_covers_the_particles_and_a_dry_tank_draws_no_liquid() {
    let Some(ctx) = test_context() else { return };
    let (device, queue) = (&ctx.device, &ctx.queue);
    let scene = pool();
    let mut sim = GpuSimulation::new(device, queue, &scene).expect("valid scene");
    sim.frame(device, queue, None).expect("stable");
    let mut live = LiveRenderer::new(device, queue, &sim, FORMAT).expect("the live renderer");
    assert!(live.has_surface());
    let particles = draw(device, queue, &mut live, &sim, LiveMode::Particles);
    let surface = draw(device, queue, &mut live, &sim, LiveMode::Surface);
    let (p, w) = (count(&particles, liquid), count(&surface, liquid));
    let both = particles
        .iter()
        .zip(&surface)
        .filter(|(a, b)| liquid(a) && liquid(b))
        .count();
    let overlap = both as f64 / p.max(1) as f64;
    eprintln!(
        "liquid pixels: particles {p}, surface {w}, the particles' covered by water {:.1} %",
        100.0 * overlap
    );
    assert!(p > 2000, "{p} particle pixels");
    assert!(overlap >= 0.8, "{:.1} %", 100.0 * overlap);
    assert!((w as f64) < 1.5 * p as f64, "surface {w}, particles {p}");
    for (name, picture) in [("particles", &particles), ("surface", &surface)] {
        assert!(count(picture, orange) > 100, "{name}: no obstacle drawn");
    }

    // No liquid yet (a faucet that opens later): the tank and the sphere, nothing blue, in every
    // mode.
    let mut dry = pool();
    dry.fluid.clear();
    dry.emitter.push(Emitter {
        region: Region::Box {
            min: [0.2, 0.08, 0.02],
            max: [0.22, 0.1, 0.04],
        },
        velocity: [0.0, -1.0, 0.0],
        start: 100.0,
        stop: None,
    });
    let empty = GpuSimulation::new(device, queue, &dry).expect("valid scene");
    live.attach(device, queue, &empty).expect("attach");
    for mode in [LiveMode::Particles, LiveMode::Surface, LiveMode::Both] {
        let picture = draw(device, queue, &mut live, &empty, mode);
        assert_eq!(count(&picture, liquid), 0, "{mode:?}: liquid in a dry tank");
        assert!(count(&picture, orange) > 100, "{mode:?}: no obstacle drawn");
    }
}

#[test]
fn particles_in_several_chunks_stand_in_for_the_surface() {
    let Some(small) = test_context_with_buffer_limits(64 << 10, 384 << 10) else {
        return;
    };
    let (device, queue) = (&small.device, &small.queue);
    let scene = pool();
    let sim = GpuSimulation::new(device, queue, &scene).expect("valid scene");
    assert!(
        sim.particles().len() > 1,
        "{} chunks",
        sim.particles().len()
    );
    let mut live = LiveRenderer::new(device, queue, &sim, FORMAT).expect("the live renderer");
    assert!(!live.has_surface());
    let particles = draw(device, queue, &mut live, &sim, LiveMode::Particles);
    assert!(count(&particles, liquid) > 2000);
    for mode in [LiveMode::Surface, LiveMode::Both] {
        assert!(
            draw(device, queue, &mut live, &sim, mode) == particles,
            "{mode:?} differs from the particle mode"
        );
    }
}
