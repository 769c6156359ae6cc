//! Helpers for tests and tools: upload plain data, read buffers back (blocking), the tests'
//! devices and scenes. Compiled only with the `testing` feature (and for this crate's unit tests);
//! no production path calls into it.

/// Copies `count` elements of a buffer to the host, waiting for the GPU (the crate's own blocking
/// readback, which the `read_*` methods of the simulation and the surface use too).
pub use crate::transfer::read;

/// Creates a storage buffer holding `data`.
pub fn upload<T: bytemuck::Pod>(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    label: &str,
    data: &[T],
) -> wgpu::Buffer {
    let bytes: &[u8] = bytemuck::cast_slice(data);
    let buffer = crate::alloc::buffer(
        device,
        &wgpu::BufferDescriptor {
            label: Some(label),
            size: (bytes.len() as u64).max(16).next_multiple_of(16),
            usage: wgpu::BufferUsages::STORAGE
                | wgpu::BufferUsages::COPY_SRC
                | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        },
    );
    queue.write_buffer(&buffer, 0, bytes);
    buffer
}

/// The device of the GPU tests. Tests run for real on whatever adapter wgpu finds (lavapipe in CI);
/// only `SURGE_SKIP_GPU_TESTS=1` skips them (returns `None`), so a missing driver fails loudly.
pub fn test_context() -> Option<crate::GpuContext> {
    if std::env::var("SURGE_SKIP_GPU_TESTS").is_ok_and(|v| v == "1") {
        eprintln!("SURGE_SKIP_GPU_TESTS=1: skipping a GPU test");
        return None;
    }
    match crate::GpuContext::headless() {
        Ok(ctx) => Some(ctx),
        Err(e) => panic!("{e} (set SURGE_SKIP_GPU_TESTS=1 to skip GPU tests explicitly)"),
    }
}

/// A device like [`test_context`]'s but with `max_storage_buffer_binding_size` lowered to `binding`
/// and `max_buffer_size` to `max_buffer` bytes (each at most the adapter's own), so that small
/// scenes need several particle chunks. Panics, like [`test_context`], when no device can be made.
pub fn test_context_with_buffer_limits(binding: u64, max_buffer: u64) -> Option<crate::GpuContext> {
    if std::env::var("SURGE_SKIP_GPU_TESTS").is_ok_and(|v| v == "1") {
        eprintln!("SURGE_SKIP_GPU_TESTS=1: skipping a GPU test");
        return None;
    }
    let lowered = |limits: wgpu::Limits| wgpu::Limits {
        max_storage_buffer_binding_size: binding.min(limits.max_storage_buffer_binding_size),
        max_buffer_size: max_buffer.min(limits.max_buffer_size),
        ..limits
    };
    match crate::GpuContext::headless_with_limits(lowered) {
        Ok(ctx) => Some(ctx),
        Err(e) => panic!("{e} (set SURGE_SKIP_GPU_TESTS=1 to skip GPU tests explicitly)"),
    }
}

/// Writes `params` into a new uniform buffer.
pub fn params_uniform(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    params: &surge_core::gpu::GpuParams,
) -> wgpu::Buffer {
    let buffer = crate::buffers::params_buffer(device);
    queue.write_buffer(&buffer, 0, bytemuck::bytes_of(params));
    buffer
}

/// A small dam break for GPU tests: 13 × 11 × 7 cells of 2.5 cm with a 6 × 8 × 7-cell column,
/// 2688 particles (10.5 workgroups), every other setting the default scene's.
pub fn small_dam_break() -> surge_core::Scene {
    let mut s = surge_core::Scene::dam_break();
    s.domain.size = [0.325, 0.275, 0.175];
    s.domain.cell_size = 0.025;
    s.fluid = vec![surge_core::FluidBox {
        min: [0.0; 3],
        max: [0.15, 0.2, 0.175],
    }];
    s
}

/// The bits of each vector's components, for exact comparisons.
pub fn bits(v: &[glam::Vec3]) -> Vec<[u32; 3]> {
    v.iter().map(|x| x.to_array().map(f32::to_bits)).collect()
}
