//! Buffer creation with a byte counter: every buffer the crate creates goes through `buffer` or
//! `buffer_init`, which add its size to a process-wide total, so tests can check the device
//! memory estimate ([`crate::memory`]) against what a simulation really allocates.

use std::sync::atomic::{AtomicU64, Ordering};

use wgpu::util::DeviceExt;

static CREATED: AtomicU64 = AtomicU64::new(0);

/// Bytes of every buffer this crate has created in this process so far (dropped ones included).
pub fn created_bytes() -> u64 {
    CREATED.load(Ordering::Relaxed)
}

/// `device.create_buffer(desc)`, counted.
pub(crate) fn buffer(device: &wgpu::Device, desc: &wgpu::BufferDescriptor<'_>) -> wgpu::Buffer {
    CREATED.fetch_add(desc.size, Ordering::Relaxed);
    device.create_buffer(desc)
}

/// `device.create_buffer_init(desc)`, counted (wgpu pads the contents to 4 bytes).
pub(crate) fn buffer_init(
    device: &wgpu::Device,
    desc: &wgpu::util::BufferInitDescriptor<'_>,
) -> wgpu::Buffer {
    let size = (desc.contents.len() as u64).max(4).next_multiple_of(4);
    CREATED.fetch_add(size, Ordering::Relaxed);
    device.create_buffer_init(desc)
}

/// A read-only storage buffer of `count` f32, every one `value`, counted: the constant per-face
/// fields that stand in for an absent pass (all-open face fractions, θ = 1, no jump), with which
/// the kernels that read them change no bit.
pub(crate) fn constant_f32(
    device: &wgpu::Device,
    label: &str,
    value: f32,
    count: usize,
) -> wgpu::Buffer {
    buffer_init(
        device,
        &wgpu::util::BufferInitDescriptor {
            label: Some(label),
            contents: bytemuck::cast_slice(&vec![value; count]),
            usage: wgpu::BufferUsages::STORAGE,
        },
    )
}
