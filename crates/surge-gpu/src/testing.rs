//! Helpers for tests and tools: upload plain data, read buffers back (blocking).

use crate::GpuError;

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

/// Copies `count` elements of `buffer` to the host, waiting for the GPU.
pub fn read<T: bytemuck::Pod>(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    buffer: &wgpu::Buffer,
    count: usize,
) -> Result<Vec<T>, GpuError> {
    let bytes = (count * std::mem::size_of::<T>()) as u64;
    if bytes == 0 {
        return Ok(Vec::new());
    }
    let staging = crate::alloc::buffer(
        device,
        &wgpu::BufferDescriptor {
            label: Some("surge.readback"),
            size: bytes.next_multiple_of(4),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        },
    );
    let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
        label: Some("surge.readback"),
    });
    encoder.copy_buffer_to_buffer(buffer, 0, &staging, 0, bytes.next_multiple_of(4));
    let index = queue.submit([encoder.finish()]);
    let slice = staging.slice(..);
    let (tx, rx) = std::sync::mpsc::channel();
    slice.map_async(wgpu::MapMode::Read, move |r| {
        let _ = tx.send(r);
    });
    let fail = |reason: String| GpuError::Readback {
        buffer: buffer_label(buffer),
        reason,
    };
    device
        .poll(wgpu::PollType::Wait {
            submission_index: Some(index),
            timeout: None,
        })
        .map_err(|e| fail(e.to_string()))?;
    rx.recv()
        .map_err(|e| fail(e.to_string()))?
        .map_err(|e| fail(e.to_string()))?;
    let data = slice.get_mapped_range().map_err(|e| fail(e.to_string()))?;
    let out = bytemuck::cast_slice::<u8, T>(&data[..bytes as usize]).to_vec();
    drop(data);
    staging.unmap();
    Ok(out)
}

fn buffer_label(_buffer: &wgpu::Buffer) -> String {
    "buffer".to_owned()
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
