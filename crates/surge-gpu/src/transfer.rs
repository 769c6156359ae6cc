//! Blocking buffer readback: a copy into a staging buffer, one submission and a wait. What the
//! simulation's and the surface's `read_*` methods, the state snapshot and the pressure report
//! use (each naming what it reads, for the error message); `testing::read` re-exports [`read`]
//! for the tests.

use crate::GpuError;

/// Copies `count` elements of `buffer` to the host, waiting for the GPU; an error names the
/// buffer by its size. For the tests (`testing::read`); the library names what it reads.
#[cfg(feature = "testing")]
pub fn read<T: bytemuck::Pod>(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    buffer: &wgpu::Buffer,
    count: usize,
) -> Result<Vec<T>, GpuError> {
    let name = format!("a buffer of {} bytes", buffer.size());
    read_named(device, queue, buffer, count, &name)
}

/// [`read`], with an error naming the buffer `name` (`"particle positions"`).
pub fn read_named<T: bytemuck::Pod>(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    buffer: &wgpu::Buffer,
    count: usize,
    name: &str,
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
        buffer: name.to_owned(),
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
