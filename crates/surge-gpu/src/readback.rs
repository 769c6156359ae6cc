//! Frames leave the GPU asynchronously (the paper's async copy): a ring of staging buffers, each
//! mapped while the next frame simulates. [`FrameRing::record_copy`] records the particle copy into
//! the frame's encoder; after the submit, [`FrameRing::map`] starts the mapping, whose callback
//! fires a futures-intrusive oneshot channel; [`FrameRing::collect`] hands back every frame whose
//! mapping has completed, without blocking, and [`FrameRing::finish`] waits for the rest.
//! A slot is reused only after its frame was collected, so at most `slots` frames are in flight.
//! The particles come in chunks ([`crate::buffers::ParticleChunk`]); each slot packs every chunk's
//! positions and velocities into staging buffers no larger than `max_buffer_size` (one buffer
//! whenever it fits), and the host puts the chunks back together in particle order. The copy reads
//! the buffers [`crate::GpuSimulation::record_original_order`] names ([`FrameSource`]): the
//! particles in their original order, so that particle i of every frame is the same particle.

use futures_intrusive::channel::shared::{OneshotReceiver, oneshot_channel};
use glam::Vec3;

use crate::GpuError;
use crate::buffers::ParticleChunk;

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

/// The buffers one chunk's particles are copied from: `count` particles (original indices
/// `first ..`), positions and velocities as `array<vec4<f32>>`.
#[derive(Clone, Copy, Debug)]
pub struct FrameSource<'a> {
    /// Positions, world metres (w = 1).
    pub positions: &'a wgpu::Buffer,
    /// Velocities, m/s (w = 0).
    pub velocities: &'a wgpu::Buffer,
    /// Index of the first particle.
    pub first: u32,
    /// Particles.
    pub count: u32,
}

/// Completion of one staging buffer's mapping.
type MapDone = OneshotReceiver<Result<(), wgpu::BufferAsyncError>>;

const VEC4: u64 = 16;

/// Where one chunk's positions or velocities land in a slot's staging buffers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Segment {
    /// Index of the chunk.
    pub chunk: usize,
    /// Velocities (else positions).
    pub velocities: bool,
    /// Index of the staging buffer within the slot.
    pub staging: usize,
    /// Byte offset in that staging buffer.
    pub offset: u64,
}

/// The staging layout of one slot: chunk 0's positions, then its velocities, then chunk 1's …,
/// packed in order into staging buffers of at most `max_buffer_size` bytes, a new one started
/// where the next segment does not fit (one chunk that fits: one buffer, its positions then its
/// velocities). Returns the segments (in that order) and the size of each staging buffer, bytes.
pub fn staging_layout(chunk_counts: &[u64], max_buffer_size: u64) -> (Vec<Segment>, Vec<u64>) {
    let mut segments = Vec::with_capacity(2 * chunk_counts.len());
    let mut sizes: Vec<u64> = Vec::new();
    for (chunk, &count) in chunk_counts.iter().enumerate() {
        for velocities in [false, true] {
            let bytes = count * VEC4;
            let fits = sizes
                .last()
                .is_some_and(|&used| used + bytes <= max_buffer_size);
            if !fits {
                sizes.push(0);
            }
            let staging = sizes.len() - 1;
            segments.push(Segment {
                chunk,
                velocities,
                staging,
                offset: sizes[staging],
            });
            sizes[staging] += bytes;
        }
    }
    (segments, sizes)
}

/// A recorded copy: its frame, its particle count and, once [`FrameRing::map`] ran, one mapping per
/// staging buffer (`None` once that mapping has completed).
struct Pending {
    frame: u32,
    count: u64,
    maps: Option<Vec<Option<MapDone>>>,
}

struct Slot {
    buffers: Vec<wgpu::Buffer>,
    pending: Option<Pending>,
}

/// The staging ring.
pub struct FrameRing {
    slots: Vec<Slot>,
    /// Where each chunk's positions and velocities land (the same in every slot).
    segments: Vec<Segment>,
    /// First particle and particle count of each chunk.
    chunks: Vec<(u64, u64)>,
    /// Index of the slot the next copy uses.
    next: usize,
    /// Slots in the order their frames were recorded.
    order: std::collections::VecDeque<usize>,
}

impl FrameRing {
    /// A ring of `slots` staging sets, each holding positions and velocities of the particles of
    /// `chunks` (as [`crate::GpuSimulation::particles`] gives them), in staging buffers no larger
    /// than the device's `max_buffer_size` ([`staging_layout`]).
    pub fn new(device: &wgpu::Device, chunks: &[ParticleChunk], slots: usize) -> Self {
        let counts: Vec<u64> = chunks.iter().map(|c| u64::from(c.count)).collect();
        let (segments, sizes) = staging_layout(&counts, device.limits().max_buffer_size);
        let several = sizes.len() > 1;
        let slots = (0..slots.max(1))
            .map(|i| Slot {
                buffers: sizes
                    .iter()
                    .enumerate()
                    .map(|(b, &size)| {
                        let label = if several {
                            format!("surge.frame_staging_{i}_{b}")
                        } else {
                            format!("surge.frame_staging_{i}")
                        };
                        crate::alloc::buffer(
                            device,
                            &wgpu::BufferDescriptor {
                                label: Some(&label),
                                size: size.max(16),
                                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                                mapped_at_creation: false,
                            },
                        )
                    })
                    .collect(),
                pending: None,
            })
            .collect();
        Self {
            slots,
            segments,
            chunks: chunks
                .iter()
                .map(|c| (u64::from(c.first), u64::from(c.count)))
                .collect(),
            next: 0,
            order: Default::default(),
        }
    }

    /// Staging buffers per slot.
    pub fn staging_buffers(&self) -> usize {
        self.slots[0].buffers.len()
    }

    /// Whether every slot holds a frame not yet collected (the caller must `collect`/`finish` first).
    pub fn is_full(&self) -> bool {
        self.slots[self.next].pending.is_some()
    }

    /// Particles of chunk `chunk` among the first `count`.
    fn live(&self, chunk: usize, count: u64) -> u64 {
        let (first, n) = self.chunks[chunk];
        count.saturating_sub(first).min(n)
    }

    /// Records the copy of the first `count` particles of frame `frame` (from `sources`, one per
    /// chunk of the layout the ring was made for, as
    /// [`crate::GpuSimulation::record_original_order`] returns them) into the next free slot.
    /// Returns false (and records nothing) when the ring is full.
    pub fn record_copy(
        &mut self,
        encoder: &mut wgpu::CommandEncoder,
        sources: &[FrameSource<'_>],
        count: u64,
        frame: u32,
    ) -> bool {
        if self.is_full() {
            return false;
        }
        let slot = &self.slots[self.next];
        for s in &self.segments {
            let bytes = self.live(s.chunk, count) * VEC4;
            if bytes == 0 {
                continue;
            }
            let chunk = &sources[s.chunk];
            let source = if s.velocities {
                chunk.velocities
            } else {
                chunk.positions
            };
            encoder.copy_buffer_to_buffer(source, 0, &slot.buffers[s.staging], s.offset, bytes);
        }
        self.slots[self.next].pending = Some(Pending {
            frame,
            count,
            maps: None,
        });
        self.order.push_back(self.next);
        self.next = (self.next + 1) % self.slots.len();
        true
    }

    /// Lowers the particle count of frame `frame`'s pending copy to `count` (never raises it): a
    /// frame with sinks is copied with an upper bound of its live count, which the host learns
    /// only when the frame has run ([`crate::GpuSimulation::frame`] calls this).
    pub fn trim(&mut self, frame: u32, count: u64) {
        for slot in &mut self.slots {
            if let Some(p) = &mut slot.pending
                && p.frame == frame
            {
                p.count = p.count.min(count);
            }
        }
    }

    /// Starts mapping every recorded copy (call after the submit that contains them).
    pub fn map(&mut self) {
        for slot in &mut self.slots {
            if let Some(Pending {
                maps: maps @ None, ..
            }) = &mut slot.pending
            {
                let receivers = slot
                    .buffers
                    .iter()
                    .map(|buffer| {
                        let (tx, receiver) = oneshot_channel();
                        buffer.slice(..).map_async(wgpu::MapMode::Read, move |r| {
                            tx.send(r).ok();
                        });
                        Some(receiver)
                    })
                    .collect();
                *maps = Some(receivers);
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
            let Some(Pending {
                frame,
                count,
                maps: Some(maps),
            }) = &mut slot.pending
            else {
                break;
            };
            let (frame, count) = (*frame, *count);
            let fail = |reason: String| GpuError::Readback {
                buffer: format!("frame {frame}"),
                reason,
            };
            // Every staging buffer of the slot must be mapped; a mapping that completed is taken
            // out (its channel yields once), so a later call waits only for the rest.
            let mut ready = true;
            for map in maps.iter_mut() {
                let Some(rx) = map else { continue };
                let result = if wait {
                    pollster::block_on(rx.receive())
                } else {
                    match rx.receive().now_or_never_ready() {
                        Some(r) => r,
                        None => {
                            ready = false;
                            continue;
                        }
                    }
                };
                match result {
                    Some(Ok(())) => *map = None,
                    Some(Err(e)) => return Err(fail(e.to_string())),
                    None => return Err(fail("mapping was cancelled".into())),
                }
            }
            if !ready {
                break;
            }
            let n = count as usize;
            let mut data = FrameData {
                frame,
                positions: Vec::with_capacity(n),
                velocities: Vec::with_capacity(n),
            };
            {
                let views = slot
                    .buffers
                    .iter()
                    .map(|b| b.slice(..).get_mapped_range())
                    .collect::<Result<Vec<_>, _>>()
                    .map_err(|e| fail(e.to_string()))?;
                for seg in &self.segments {
                    let (first, chunk_count) = self.chunks[seg.chunk];
                    let live = count.saturating_sub(first).min(chunk_count) as usize;
                    let start = seg.offset as usize;
                    let bytes = &views[seg.staging][start..start + live * VEC4 as usize];
                    let words: &[[f32; 4]] = bytemuck::cast_slice(bytes);
                    let target = if seg.velocities {
                        &mut data.velocities
                    } else {
                        &mut data.positions
                    };
                    target.extend(words.iter().map(|w| Vec3::new(w[0], w[1], w[2])));
                }
            }
            for b in &slot.buffers {
                b.unmap();
            }
            slot.pending = None;
            self.order.pop_front();
            out.push(data);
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_chunk_stages_positions_then_velocities_in_one_buffer() {
        let (segments, sizes) = staging_layout(&[1000], 1 << 30);
        assert_eq!(sizes, vec![2 * 1000 * 16]);
        assert_eq!(
            segments,
            vec![
                Segment {
                    chunk: 0,
                    velocities: false,
                    staging: 0,
                    offset: 0
                },
                Segment {
                    chunk: 0,
                    velocities: true,
                    staging: 0,
                    offset: 16_000
                },
            ]
        );
    }

    /// Segments never straddle buffers, buffers never exceed the limit, and a buffer is only
    /// started when the next segment does not fit the last one.
    #[test]
    fn chunks_are_packed_within_max_buffer_size() {
        let counts = [4096, 4096, 4096, 1152];
        let max = 384 << 10;
        let (segments, sizes) = staging_layout(&counts, max);
        assert_eq!(segments.len(), 8);
        assert!(sizes.iter().all(|&s| s <= max), "{sizes:?}");
        // Three chunks' 64 KiB segments exactly fill the first buffer; the last chunk's two 18 KiB
        // segments go to the second.
        assert_eq!(sizes, vec![6 * 65536, 2 * 1152 * 16]);
        let mut end = vec![0u64; sizes.len()];
        for (i, s) in segments.iter().enumerate() {
            assert_eq!((s.chunk, s.velocities), (i / 2, i % 2 == 1));
            assert_eq!(s.offset, end[s.staging], "segments packed in order");
            end[s.staging] += counts[s.chunk] * 16;
        }
        assert_eq!(end, sizes);
    }
}
