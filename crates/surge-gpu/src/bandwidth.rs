//! Device memory bandwidth, measured by a copy kernel (`shaders/bandwidth_copy.wgsl`): the yardstick
//! `surge bench` holds each substep's estimated memory traffic against (docs/ARCHITECTURE.md,
//! "Targets": "the GPU step within 3× of the time its memory traffic would take at the device's
//! bandwidth measured in the same run").
//!
//! The copy reads a buffer of [`MIN_COPY_BYTES`]…[`MAX_COPY_BYTES`] once and writes another of the
//! same size once, so one copy moves twice the buffer size (the STREAM "copy" convention; caches
//! far smaller than the buffers make it DRAM traffic). Copies are timed in batches, each batch one
//! submission of back-to-back dispatches waited for once, so a submit-and-wait round trip is spread
//! over the batch; the best of a few batches is kept, as STREAM does.

use std::time::Instant;

use crate::GpuError;
use crate::kernel::{Binding, ComputeKernel};
use crate::shader_source;

/// Largest buffer the copy uses, bytes (each of the two).
pub const MAX_COPY_BYTES: u64 = 256 << 20;
/// Smallest buffer the copy aims for, bytes: smaller limits are used as they are, and the figure
/// then says so through [`CopyBandwidth::buffer_bytes`].
pub const MIN_COPY_BYTES: u64 = 64 << 20;
/// Bytes of one element of the copy (`vec4<u32>`).
const ELEMENT: u64 = 16;
/// Timed batches; the fastest is reported.
const BATCHES: u32 = 3;
/// Most copies in one batch.
const MAX_COPIES: u32 = 4096;

/// One measured copy bandwidth.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CopyBandwidth {
    /// Bytes of each of the two buffers.
    pub buffer_bytes: u64,
    /// Copies per timed batch (one submission, waited for once).
    pub copies_per_batch: u32,
    /// Batches timed; the fastest is kept.
    pub batches: u32,
    /// Wall-clock seconds of the fastest batch, from submission to completion.
    pub best_batch_seconds: f64,
}

impl CopyBandwidth {
    /// Bytes one copy moves: the source read once and the destination written once.
    pub fn bytes_per_copy(&self) -> u64 {
        2 * self.buffer_bytes
    }

    /// Bytes per second of the fastest batch.
    pub fn bytes_per_second(&self) -> f64 {
        self.bytes_per_copy() as f64 * f64::from(self.copies_per_batch) / self.best_batch_seconds
    }
}

/// The copy pipeline.
#[derive(Debug)]
pub struct CopyKernel {
    kernel: ComputeKernel,
}

impl CopyKernel {
    /// Compiles `shaders/bandwidth_copy.wgsl`.
    pub fn new(device: &wgpu::Device) -> Self {
        let kernel = ComputeKernel::single(
            device,
            "bandwidth_copy",
            shader_source!("bandwidth_copy.wgsl"),
            &[Binding::ReadOnly, Binding::ReadWrite],
        );
        Self { kernel }
    }

    /// Binds `src` (read) and `dst` (written); the copy covers `dst`'s length in 16-byte elements.
    pub fn bind(
        &self,
        device: &wgpu::Device,
        src: &wgpu::Buffer,
        dst: &wgpu::Buffer,
    ) -> wgpu::BindGroup {
        self.kernel.bind(device, &[src, dst])
    }

    /// Records one copy of `elements` 16-byte elements as its own compute pass.
    pub fn record(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        bind_group: &wgpu::BindGroup,
        elements: u32,
    ) {
        self.kernel.record(encoder, bind_group, elements);
    }
}

/// The buffer size the copy uses on a device with `limits`: [`MAX_COPY_BYTES`], or less where one
/// storage binding or buffer may not be that large, in whole 16-byte elements.
pub fn copy_buffer_bytes(limits: &wgpu::Limits) -> u64 {
    let largest = MAX_COPY_BYTES
        .min(limits.max_storage_buffer_binding_size)
        .min(limits.max_buffer_size);
    largest / ELEMENT * ELEMENT
}

/// Measures the copy bandwidth with two buffers of `buffer_bytes` (rounded down to 16-byte
/// elements, at least one). After an untimed warm-up copy (first dispatch of the pipeline, first
/// touch of the memory) a probe batch sizes the timed batches to about `batch_seconds` each.
pub fn measure_copy_bandwidth(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    buffer_bytes: u64,
    batch_seconds: f64,
) -> Result<CopyBandwidth, GpuError> {
    let elements = u32::try_from((buffer_bytes / ELEMENT).max(1)).map_err(|_| GpuError::Limit {
        what: "bandwidth copy elements",
        need: format!("{} elements of 16 bytes", buffer_bytes / ELEMENT),
        limit: format!("{}", u32::MAX),
    })?;
    let bytes = u64::from(elements) * ELEMENT;
    let memory = device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
    let validation = device.push_error_scope(wgpu::ErrorFilter::Validation);
    let buffer = |name: &str| {
        crate::alloc::buffer(
            device,
            &wgpu::BufferDescriptor {
                label: Some(&format!("surge.{name}")),
                size: bytes,
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            },
        )
    };
    let src = buffer("bandwidth_src");
    let dst = buffer("bandwidth_dst");
    let kernel = CopyKernel::new(device);
    let bind_group = kernel.bind(device, &src, &dst);
    // Clearing writes every page of both buffers before anything is timed.
    let mut encoder = device.create_command_encoder(&Default::default());
    encoder.clear_buffer(&src, 0, None);
    encoder.clear_buffer(&dst, 0, None);
    queue.submit([encoder.finish()]);
    let scope_error = |e: wgpu::Error| GpuError::Validation(e.to_string());
    if let Some(e) = pollster::block_on(validation.pop()) {
        return Err(scope_error(e));
    }
    if let Some(e) = pollster::block_on(memory.pop()) {
        return Err(GpuError::Limit {
            what: "device memory",
            need: format!("two buffers of {} MiB for the bandwidth copy", bytes >> 20),
            limit: e.to_string(),
        });
    }

    let batch = |copies: u32| -> Result<f64, GpuError> {
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("surge.bandwidth"),
        });
        for _ in 0..copies {
            kernel.record(&mut encoder, &bind_group, elements);
        }
        let commands = encoder.finish();
        let t0 = Instant::now();
        let index = queue.submit([commands]);
        device
            .poll(wgpu::PollType::Wait {
                submission_index: Some(index),
                timeout: None,
            })
            .map_err(|e| GpuError::DeviceLost(format!("during the bandwidth copy: {e}")))?;
        Ok(t0.elapsed().as_secs_f64())
    };
    batch(1)?;
    let probe = batch(2)? / 2.0;
    let copies = if probe > 0.0 {
        (batch_seconds / probe)
            .ceil()
            .clamp(2.0, f64::from(MAX_COPIES)) as u32
    } else {
        MAX_COPIES
    };
    let mut best = f64::INFINITY;
    for _ in 0..BATCHES {
        best = best.min(batch(copies)?);
    }
    Ok(CopyBandwidth {
        buffer_bytes: bytes,
        copies_per_batch: copies,
        batches: BATCHES,
        // A clock too coarse to see the batch would give an infinite bandwidth; one nanosecond
        // keeps the figure finite.
        best_batch_seconds: best.max(1e-9),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::{read, test_context, upload};

    /// The kernel copies every element exactly, on a length that is not a multiple of the workgroup
    /// size (the last workgroup's idle threads are bound-checked).
    #[test]
    fn copy_kernel_copies_every_element_exactly() {
        let Some(ctx) = test_context() else { return };
        let (device, queue) = (&ctx.device, &ctx.queue);
        let n = 256 * 5 + 37;
        let words: Vec<u32> = (0..4 * n as u32)
            .map(|i| i.wrapping_mul(2_654_435_761))
            .collect();
        let src = upload(device, queue, "test_src", &words);
        let sentinel = vec![0xdead_beefu32; 4 * n];
        let dst = upload(device, queue, "test_dst", &sentinel);
        let kernel = CopyKernel::new(device);
        let bind_group = kernel.bind(device, &src, &dst);
        let mut encoder = device.create_command_encoder(&Default::default());
        kernel.record(&mut encoder, &bind_group, n as u32);
        queue.submit([encoder.finish()]);
        let out: Vec<u32> = read(device, queue, &dst, 4 * n).expect("read back the copy");
        assert_eq!(out, words);
    }

    /// A small measurement reports what it moved and a finite, positive rate.
    #[test]
    fn measurement_reports_a_finite_rate() {
        let Some(ctx) = test_context() else { return };
        let bw = measure_copy_bandwidth(&ctx.device, &ctx.queue, (1 << 20) + 5, 0.005)
            .expect("measure a 1 MiB copy");
        assert_eq!(bw.buffer_bytes, 1 << 20);
        assert_eq!(bw.bytes_per_copy(), 2 << 20);
        assert!(bw.copies_per_batch >= 2 && bw.batches == BATCHES);
        let rate = bw.bytes_per_second();
        assert!(rate.is_finite() && rate > 0.0, "{bw:?}");
    }
}
