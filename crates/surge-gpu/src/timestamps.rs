//! GPU timestamp queries for per-pass times ([`crate::GpuSimulation::profile_frame`]).
//!
//! A profiled frame is recorded like [`crate::GpuSimulation::frame`], in one command buffer, with a
//! [`PassTimer`] riding along in a [`TimedEncoder`]: every step pass (an entry of
//! [`crate::GPU_PASSES`]) gets timestamp pairs, which are resolved at the end of the frame, read
//! back with the frame's statistics and converted with `queue.get_timestamp_period()`. How the
//! pairs are placed depends on what the device offers ([`PassTiming::of`]):
//!
//! - with `TIMESTAMP_QUERY_INSIDE_ENCODERS` ([`PassTiming::StepTimestamps`]): one pair per step
//!   pass, written on the encoder around everything the pass records (compute passes, copies,
//!   clears, and the barriers between them);
//! - with `TIMESTAMP_QUERY` alone ([`PassTiming::ComputePassTimestamps`], WebGPU and Apple GPUs):
//!   one pair per compute pass, through `ComputePassDescriptor::timestamp_writes`, attributed to
//!   the step pass that recorded it; copies and clears are not timed (a pass made only of copies,
//!   such as `save`, reads 0);
//! - without either ([`PassTiming::Submission`]): no queries; the profiled frame falls back to one
//!   submission and wait per pass, timed on the host clock.
//!
//! Nothing here touches [`crate::GpuSimulation::frame`]: a plain `CommandEncoder` is an
//! [`Encoder`] that writes no timestamps, so production frames carry no queries at all.

use std::ops::{Deref, DerefMut};
use std::sync::mpsc;

use crate::GpuError;

/// The features a profiling device should request where the adapter has them (both optional:
/// [`PassTiming::of`] reads what the device got).
pub const TIMESTAMP_FEATURES: wgpu::Features =
    wgpu::Features::TIMESTAMP_QUERY.union(wgpu::Features::TIMESTAMP_QUERY_INSIDE_ENCODERS);

/// Queries per query set. Sets are created as a frame needs them (a frame's compute passes depend on
/// its substeps, pressure solver and extrapolation layers); 1024 is a multiple of 32, so each set's
/// results start on the 256-byte boundary that `resolve_query_set` requires, and even, so a pair
/// never straddles two sets.
const SET_QUERIES: u32 = 1024;

/// How the per-pass times of a profiled frame are measured on a device.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum PassTiming {
    /// GPU timestamps written on the encoder before and after each step pass: everything the pass
    /// records is timed, copies and clears included.
    StepTimestamps,
    /// GPU timestamps at the start and end of each compute pass, summed per step pass; copies and
    /// clears between compute passes are not timed.
    ComputePassTimestamps,
    /// Host clock around one submission and wait per step pass (no timestamp queries): each pass
    /// includes a submit-and-wait round trip.
    Submission,
}

impl PassTiming {
    /// The method `device` allows, from the features it was created with.
    pub fn of(device: &wgpu::Device) -> Self {
        let f = device.features();
        if !f.contains(wgpu::Features::TIMESTAMP_QUERY) {
            Self::Submission
        } else if f.contains(wgpu::Features::TIMESTAMP_QUERY_INSIDE_ENCODERS) {
            Self::StepTimestamps
        } else {
            Self::ComputePassTimestamps
        }
    }

    /// `"timestamp"` or `"submission"`, as `surge bench --json` reports it (`pass_timing`).
    pub fn name(self) -> &'static str {
        match self {
            Self::StepTimestamps | Self::ComputePassTimestamps => "timestamp",
            Self::Submission => "submission",
        }
    }

    /// One line for humans: what the numbers include.
    pub fn describe(self) -> &'static str {
        match self {
            Self::StepTimestamps => {
                "GPU timestamp queries around each pass, one command buffer (copies and clears included)"
            }
            Self::ComputePassTimestamps => {
                "GPU timestamp queries per compute pass, one command buffer (copies and clears not timed: the adapter lacks TIMESTAMP_QUERY_INSIDE_ENCODERS)"
            }
            Self::Submission => {
                "one submission per pass, each including a submit-and-wait round trip (the adapter lacks TIMESTAMP_QUERY)"
            }
        }
    }
}

/// Hands out timestamp queries while a frame is recorded and remembers which step pass each pair
/// belongs to. Create one per profiled frame with [`PassTimer::new`], record through a
/// [`TimedEncoder`], then [`PassTimer::resolve`] into the same encoder.
#[derive(Debug)]
pub struct PassTimer {
    device: wgpu::Device,
    /// Pairs around step passes on the encoder (`TIMESTAMP_QUERY_INSIDE_ENCODERS`), else per
    /// compute pass.
    brackets: bool,
    sets: Vec<wgpu::QuerySet>,
    /// Queries taken from the last set.
    used: u32,
    /// (step pass, index of the pair's first query counted over all sets), in recording order.
    spans: Vec<(usize, u32)>,
    /// The step pass being recorded, if any: compute passes outside one get no queries.
    current: Option<usize>,
    /// The end query of the open bracket.
    open: Option<(wgpu::QuerySet, u32)>,
}

impl PassTimer {
    /// A timer for `device`, or `None` when the device was created without `TIMESTAMP_QUERY`.
    pub fn new(device: &wgpu::Device) -> Option<Self> {
        let brackets = match PassTiming::of(device) {
            PassTiming::Submission => return None,
            PassTiming::StepTimestamps => true,
            PassTiming::ComputePassTimestamps => false,
        };
        Some(Self {
            device: device.clone(),
            brackets,
            sets: Vec::new(),
            used: 0,
            spans: Vec::new(),
            current: None,
            open: None,
        })
    }

    /// How this timer measures: [`PassTiming::StepTimestamps`] or
    /// [`PassTiming::ComputePassTimestamps`].
    pub fn timing(&self) -> PassTiming {
        if self.brackets {
            PassTiming::StepTimestamps
        } else {
            PassTiming::ComputePassTimestamps
        }
    }

    /// Two consecutive queries for the current step pass: the set and the first one's index in it.
    fn pair(&mut self, pass: usize) -> (wgpu::QuerySet, u32) {
        if self.sets.is_empty() || self.used == SET_QUERIES {
            self.sets
                .push(self.device.create_query_set(&wgpu::QuerySetDescriptor {
                    label: Some("surge.timestamps"),
                    ty: wgpu::QueryType::Timestamp,
                    count: SET_QUERIES,
                }));
            self.used = 0;
        }
        let first = self.used;
        self.used += 2;
        let set_index = self.sets.len() as u32 - 1;
        self.spans.push((pass, set_index * SET_QUERIES + first));
        (self.sets[set_index as usize].clone(), first)
    }

    /// Starts step pass `pass`: its bracket's first timestamp, or nothing in per-compute-pass mode.
    fn begin_pass(&mut self, encoder: &mut wgpu::CommandEncoder, pass: usize) {
        self.current = Some(pass);
        if self.brackets {
            let (set, first) = self.pair(pass);
            encoder.write_timestamp(&set, first);
            self.open = Some((set, first + 1));
        }
    }

    /// Ends the current step pass.
    fn end_pass(&mut self, encoder: &mut wgpu::CommandEncoder) {
        if let Some((set, end)) = self.open.take() {
            encoder.write_timestamp(&set, end);
        }
        self.current = None;
    }

    /// The queries of the next compute pass (per-compute-pass mode, inside a step pass).
    fn compute_pass(&mut self) -> Option<(wgpu::QuerySet, u32)> {
        match self.current {
            Some(pass) if !self.brackets => Some(self.pair(pass)),
            _ => None,
        }
    }

    /// Records the resolve of every query taken into `encoder` (after everything timed) and the
    /// copy of the results into a mappable buffer; map it with [`TimestampReadback::map`] after
    /// the submission.
    pub fn resolve(self, encoder: &mut wgpu::CommandEncoder) -> TimestampReadback {
        let mut readback = TimestampReadback {
            staging: None,
            spans: self.spans,
            mapped: None,
        };
        let Some(last) = self.sets.len().checked_sub(1) else {
            return readback;
        };
        let bytes = u64::from(SET_QUERIES) * u64::from(wgpu::QUERY_SIZE) * self.sets.len() as u64;
        let resolved = crate::alloc::buffer(
            &self.device,
            &wgpu::BufferDescriptor {
                label: Some("surge.timestamps_resolved"),
                size: bytes,
                usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            },
        );
        for (i, set) in self.sets.iter().enumerate() {
            // Only queries that were written: every one of a full set, the taken ones of the last.
            let count = if i == last { self.used } else { SET_QUERIES };
            let offset = i as u64 * u64::from(SET_QUERIES) * u64::from(wgpu::QUERY_SIZE);
            encoder.resolve_query_set(set, 0..count, &resolved, offset);
        }
        let staging = crate::alloc::buffer(
            &self.device,
            &wgpu::BufferDescriptor {
                label: Some("surge.timestamps_staging"),
                size: bytes,
                usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
                mapped_at_creation: false,
            },
        );
        encoder.copy_buffer_to_buffer(&resolved, 0, &staging, 0, bytes);
        readback.staging = Some(staging);
        readback
    }
}

/// The resolved timestamps of one frame on their way to the host.
#[derive(Debug)]
pub struct TimestampReadback {
    /// `None` when no query was taken.
    staging: Option<wgpu::Buffer>,
    spans: Vec<(usize, u32)>,
    mapped: Option<mpsc::Receiver<Result<(), wgpu::BufferAsyncError>>>,
}

impl TimestampReadback {
    /// Asks for the results to be mapped (call after submitting the encoder they were resolved
    /// into; the frame's wait completes the mapping).
    pub fn map(&mut self) {
        if let Some(staging) = &self.staging {
            let (tx, rx) = mpsc::channel();
            staging.slice(..).map_async(wgpu::MapMode::Read, move |r| {
                let _ = tx.send(r);
            });
            self.mapped = Some(rx);
        }
    }

    /// Milliseconds per step pass (`passes` entries, indexed like [`crate::GPU_PASSES`]), each the
    /// sum of its pairs' `end − begin` over the frame, with `period` nanoseconds per tick
    /// (`queue.get_timestamp_period()`). Waits for the mapping if the frame's wait has not
    /// completed it. A pair that reads backwards (some drivers' clocks) counts 0.
    pub fn pass_ms(
        self,
        device: &wgpu::Device,
        period: f32,
        passes: usize,
    ) -> Result<Vec<f64>, GpuError> {
        let mut ms = vec![0.0f64; passes];
        let (Some(staging), Some(rx)) = (&self.staging, &self.mapped) else {
            return Ok(ms);
        };
        let fail = |reason: String| GpuError::Readback {
            buffer: "surge.timestamps_staging".into(),
            reason,
        };
        device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| GpuError::DeviceLost(format!("while reading timestamps: {e}")))?;
        rx.recv()
            .map_err(|e| fail(e.to_string()))?
            .map_err(|e| fail(e.to_string()))?;
        let ticks: Vec<u64> = {
            let view = staging
                .slice(..)
                .get_mapped_range()
                .map_err(|e| fail(e.to_string()))?;
            bytemuck::cast_slice(&view).to_vec()
        };
        staging.unmap();
        let ns_per_tick = f64::from(period);
        for &(pass, first) in &self.spans {
            let first = first as usize;
            let (Some(&begin), Some(&end)) = (ticks.get(first), ticks.get(first + 1)) else {
                return Err(fail(format!(
                    "query {first} beyond the {} resolved",
                    ticks.len()
                )));
            };
            if let Some(total) = ms.get_mut(pass) {
                *total += end.saturating_sub(begin) as f64 * ns_per_tick * 1e-6;
            }
        }
        Ok(ms)
    }
}

/// What GPU passes are recorded into: a plain `CommandEncoder` (no timestamps: production frames)
/// or a [`TimedEncoder`] (timestamps while a [`PassTimer`] rides along). Pass recorders take
/// `&mut impl Encoder` so that both work.
pub trait Encoder {
    /// A timed view of this encoder (with no timer for a plain `CommandEncoder`).
    fn timed(&mut self) -> TimedEncoder<'_>;

    /// Begins a compute pass labelled `label`, with the timestamp writes the timer hands out (if
    /// any).
    fn compute_pass(&mut self, label: &str) -> wgpu::ComputePass<'_> {
        self.timed().into_compute_pass(label)
    }
}

impl Encoder for wgpu::CommandEncoder {
    fn timed(&mut self) -> TimedEncoder<'_> {
        TimedEncoder {
            encoder: self,
            timer: None,
        }
    }
}

/// A command encoder with an optional [`PassTimer`]; derefs to the encoder for copies and clears.
#[derive(Debug)]
pub struct TimedEncoder<'a> {
    encoder: &'a mut wgpu::CommandEncoder,
    timer: Option<&'a mut PassTimer>,
}

impl<'a> TimedEncoder<'a> {
    /// Records into `encoder`, timing with `timer` when given.
    pub fn new(encoder: &'a mut wgpu::CommandEncoder, timer: Option<&'a mut PassTimer>) -> Self {
        Self { encoder, timer }
    }

    /// Begins a compute pass borrowing the underlying encoder, with the timer's next pair as its
    /// `timestamp_writes` in per-compute-pass mode.
    pub fn into_compute_pass(self, label: &str) -> wgpu::ComputePass<'a> {
        let queries = self.timer.and_then(PassTimer::compute_pass);
        let timestamp_writes =
            queries
                .as_ref()
                .map(|(set, first)| wgpu::ComputePassTimestampWrites {
                    query_set: set,
                    beginning_of_pass_write_index: Some(*first),
                    end_of_pass_write_index: Some(first + 1),
                });
        self.encoder
            .begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some(label),
                timestamp_writes,
            })
    }

    /// Starts step pass `pass` (an index into [`crate::GPU_PASSES`]): what is recorded until
    /// [`Self::end_pass`] is timed as that pass.
    pub fn begin_pass(&mut self, pass: usize) {
        if let Some(t) = self.timer.as_deref_mut() {
            t.begin_pass(self.encoder, pass);
        }
    }

    /// Ends the step pass begun last.
    pub fn end_pass(&mut self) {
        if let Some(t) = self.timer.as_deref_mut() {
            t.end_pass(self.encoder);
        }
    }
}

impl Encoder for TimedEncoder<'_> {
    fn timed(&mut self) -> TimedEncoder<'_> {
        TimedEncoder {
            encoder: self.encoder,
            timer: self.timer.as_deref_mut(),
        }
    }
}

impl Deref for TimedEncoder<'_> {
    type Target = wgpu::CommandEncoder;

    fn deref(&self) -> &wgpu::CommandEncoder {
        self.encoder
    }
}

impl DerefMut for TimedEncoder<'_> {
    fn deref_mut(&mut self) -> &mut wgpu::CommandEncoder {
        self.encoder
    }
}
