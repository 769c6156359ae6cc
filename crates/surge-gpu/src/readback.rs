//! Frames leave the GPU asynchronously (the paper's async copy): a ring of staging buffers, each
//! mapped while the next frame simulates. [`FrameRing::record_copy`] records the particle copy into
//! the frame's encoder; after the submit, [`FrameRing::map`] starts the mapping, whose callback
//! fires a futures-intrusive oneshot channel; [`FrameRing::collect`] hands back every frame whose
//! mapping has completed, without blocking, and [`FrameRing::finish`] waits for the rest.
//! A slot is reused only after its frame was collected, so at most `slots` frames are in flight.

use futures_intrusive::channel::shared::{OneshotReceiver, oneshot_channel};
use glam::Vec3;

use crate::GpuError;
use crate::buffers::ParticleBuffers;

/// One frame's particle data on the host.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameData {
    /// Frame number.
    pub frame: u32,
    /// Positions, world metres.
    pub positions: Vec<Vec3>,
    /// Velocities, m/s.
    pub velocities: Vec<Vec3>,
}

/// Completion of one staging buffer's mapping.
type MapDone = OneshotReceiver<Result<(), wgpu::BufferAsyncError>>;

struct Slot {
    buffer: wgpu::Buffer,
    /// Frame and particle count of the copy in flight, with its mapping's completion.
    pending: Option<(u32, u64, Option<MapDone>)>,
}

/// The staging ring.
pub struct FrameRing {
    slots: Vec<Slot>,
    /// Index of the slot the next copy uses.
    next: usize,
    /// Slots in the order their frames were recorded.
    order: std::collections::VecDeque<usize>,
}

const VEC4: u64 = 16;

impl FrameRing {
    /// A ring of `slots` staging buffers, each holding positions and velocities of `capacity`
    /// particles.
    pub fn new(device: &wgpu::Device, capacity: u64, slots: usize) -> Self {
        let slots = (0..slots.max(1))
            .map(|i| Slot {
                buffer: device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some(&format!("surge.frame_staging_{i}")),
                    size: (2 * capacity * VEC4).max(16),
                    usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                }),
                pending: None,
            })
            .collect();
        Self {
            slots,
            next: 0,
            order: Default::default(),
        }
    }

    /// Whether every slot holds a frame not yet collected (the caller must `collect`/`finish` first).
    pub fn is_full(&self) -> bool {
        self.slots[self.next].pending.is_some()
    }

    /// Records the copy of `count` particles of frame `frame` into the next free slot. Returns false
    /// (and records nothing) when the ring is full.
    pub fn record_copy(
        &mut self,
        encoder: &mut wgpu::CommandEncoder,
        particles: &ParticleBuffers,
        count: u64,
        frame: u32,
    ) -> bool {
        if self.is_full() {
            return false;
        }
        let slot = &mut self.slots[self.next];
        let bytes = count * VEC4;
        if bytes > 0 {
            encoder.copy_buffer_to_buffer(&particles.positions, 0, &slot.buffer, 0, bytes);
            encoder.copy_buffer_to_buffer(&particles.velocities, 0, &slot.buffer, bytes, bytes);
        }
        slot.pending = Some((frame, count, None));
        self.order.push_back(self.next);
        self.next = (self.next + 1) % self.slots.len();
        true
    }

    /// Starts mapping every recorded copy (call after the submit that contains them).
    pub fn map(&mut self) {
        for slot in &mut self.slots {
            if let Some((_, count, rx @ None)) = &mut slot.pending {
                let (tx, receiver) = oneshot_channel();
                let bytes = (2 * *count * VEC4).max(16);
                slot.buffer
                    .slice(..bytes)
                    .map_async(wgpu::MapMode::Read, move |r| {
                        tx.send(r).ok();
                    });
                *rx = Some(receiver);
            }
        }
    }

    /// Frames whose mapping completed, oldest first, without waiting (polls the device once).
    pub fn collect(&mut self, device: &wgpu::Device) -> Result<Vec<FrameData>, GpuError> {
        device
            .poll(wgpu::PollType::Poll)
            .map_err(|e| GpuError::DeviceLost(e.to_string()))?;
        self.take_ready(false)
    }

    /// Waits for every frame in flight and returns them, oldest first.
    pub fn finish(&mut self, device: &wgpu::Device) -> Result<Vec<FrameData>, GpuError> {
        self.map();
        device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| GpuError::DeviceLost(e.to_string()))?;
        self.take_ready(true)
    }

    fn take_ready(&mut self, wait: bool) -> Result<Vec<FrameData>, GpuError> {
        let mut out = Vec::new();
        while let Some(&s) = self.order.front() {
            let slot = &mut self.slots[s];
            let Some((frame, count, Some(rx))) = &slot.pending else {
                break;
            };
            let result = if wait {
                pollster::block_on(rx.receive())
            } else {
                match rx.receive().now_or_never_ready() {
                    Some(r) => r,
                    None => break,
                }
            };
            let fail = |reason: String| GpuError::Readback {
                buffer: format!("frame {frame}"),
                reason,
            };
            match result {
                Some(Ok(())) => {}
                Some(Err(e)) => return Err(fail(e.to_string())),
                None => return Err(fail("mapping was cancelled".into())),
            }
            let (frame, count) = (*frame, *count as usize);
            let bytes = (2 * count as u64 * VEC4).max(16);
            {
                let view = slot
                    .buffer
                    .slice(..bytes)
                    .get_mapped_range()
                    .map_err(|e| fail(e.to_string()))?;
                let words: &[[f32; 4]] = bytemuck::cast_slice(&view[..2 * count * VEC4 as usize]);
                let (p, v) = words.split_at(count);
                out.push(FrameData {
                    frame,
                    positions: p.iter().map(|w| Vec3::new(w[0], w[1], w[2])).collect(),
                    velocities: v.iter().map(|w| Vec3::new(w[0], w[1], w[2])).collect(),
                });
            }
            slot.buffer.unmap();
            slot.pending = None;
            self.order.pop_front();
        }
        Ok(out)
    }
}

/// Non-blocking check of a future that is ready or not.
trait NowOrNever: std::future::Future + Sized {
    fn now_or_never_ready(self) -> Option<Self::Output> {
        let waker = std::task::Waker::noop();
        let mut cx = std::task::Context::from_waker(waker);
        let mut fut = std::pin::pin!(self);
        match fut.as_mut().poll(&mut cx) {
            std::task::Poll::Ready(v) => Some(v),
            std::task::Poll::Pending => None,
        }
    }
}

impl<F: std::future::Future> NowOrNever for F {}
