//! The non-blocking frame: [`GpuSimulation::submit_frame`] and [`GpuSimulation::poll_frame`].
//!
//! [`GpuSimulation::frame`] plans, records, submits and then waits for the frame's small block,
//! because the next frame's plan (its substep count from the frame's max speed, the pressure and
//! viscosity iterations to record from its solver report, the live count) comes from that block.
//! An app that embeds Surge must not block its render thread, and the GPU should not idle while
//! the host records. Here:
//!
//! ```text
//!  app thread                                   GPU queue
//!  ──────────                                   ─────────
//!  submit_frame   (nothing in flight)  ═══════▶ frame k runs
//!  submit_frame   records frame k+1 ahead,
//!                 from frame k−1's plan, and
//!                 keeps it (not submitted)
//!  poll_frame     frame k not done: None
//!  …              (the app draws, polls)
//!  poll_frame     frame k's block is mapped:
//!                 its statistics; frame k+1's
//!                 true plan == the plan it was
//!                 recorded with? submit it      ═▶ frame k+1 runs
//!                 (else record it again, then
//!                 submit); returns Some(k)
//! ```
//!
//! - **The same frames as [`GpuSimulation::frame`], to the bit.** A frame recorded ahead is
//!   submitted only if everything its recording read from the frame before it is what that frame
//!   produced: the substep count, the pressure and viscosity iterations to record, the live
//!   count. The frame index and time are known in advance (k/fps). Otherwise it is recorded again
//!   from the true state ([`GpuSimulation::rerecorded_frames`] counts those). Scenes with emitters
//!   or sinks are recorded when the frame before has been collected, since their plan needs its
//!   live count.
//! - **Queue writes of a frame recorded ahead** (its parameter block, the status reset, the
//!   obstacles' substep records) are ordered by wgpu before the next submission and after the
//!   frame in flight, so they reach the GPU just before the frame they belong to; a frame recorded
//!   again writes them again, and the later write wins.
//! - **The frame block's staging buffer** is mapped while its frame's statistics are read, so the
//!   frame recorded ahead is submitted only after the block has been read and unmapped: one frame
//!   runs at a time, and one more waits recorded. The GPU's queue is empty from the end of a frame
//!   until the app's next `poll_frame`; the recording, the expensive host part, is done before.
//! - Between these calls the blocking ones ([`GpuSimulation::frame`], `begin_frame`…) refuse to
//!   run while a frame is in flight; [`GpuSimulation::wait_frames`] collects what is left.

use std::sync::Arc;
use std::sync::atomic::{AtomicU8, Ordering};
use std::time::Instant;

use surge_core::FrameStats;
use surge_core::gpu::GpuParams;

use super::GpuSimulation;
use crate::GpuError;

/// The staging buffer's mapping has not completed yet.
const PENDING: u8 = 0;
/// The staging buffer is mapped: the frame has finished.
const MAPPED: u8 = 1;
/// Mapping failed (device lost).
const FAILED: u8 = 2;

/// The frames of [`GpuSimulation::submit_frame`] not collected yet.
#[derive(Default)]
pub(super) struct FramePipeline {
    /// The submitted frame, whose block is being mapped.
    flight: Option<InFlight>,
    /// The frame after it, requested by `submit_frame`.
    ahead: Option<Ahead>,
    /// An error of planning or submitting the next frame, met while collecting the one before:
    /// returned by the next `poll_frame`.
    deferred: Option<GpuError>,
    /// Frames recorded ahead whose plan turned out different, and that were recorded again.
    rerecorded: u32,
    /// Frames submitted as recorded ahead.
    reused: u32,
}

/// A submitted frame.
struct InFlight {
    /// [`PENDING`], [`MAPPED`] or [`FAILED`], set by the mapping callback.
    state: Arc<AtomicU8>,
    /// When it was submitted (its statistics' `wall_ms` runs from here to its collection).
    submitted: Instant,
}

/// The frame after the one in flight.
struct Ahead {
    /// Its commands and what they were recorded with; `None` when it is to be recorded once the
    /// frame in flight is collected.
    recorded: Option<Recorded>,
}

/// A frame recorded ahead.
struct Recorded {
    commands: wgpu::CommandBuffer,
    plan: FramePlan,
    /// Its parameter block (written to the queue when it was recorded).
    params: GpuParams,
}

/// Everything a frame's recording reads from the frame before it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct FramePlan {
    substeps: u32,
    pressure_iterations: u32,
    viscosity_iterations: u32,
    particle_count: u32,
}

impl GpuSimulation {
    /// Requests the next frame without waiting for anything. With no frame in flight it is
    /// recorded and submitted now; with one in flight it is recorded now, ahead, and submitted by
    /// [`Self::poll_frame`] when the frame in flight has been collected (module docs of
    /// `sim/pipelined.rs`: the results are [`Self::frame`]'s to the bit). Returns `false`, doing
    /// nothing, when a frame is in flight and the next one is already requested: collect one
    /// first.
    ///
    /// The frame is its own submission on `queue`; commands the app submits afterwards (drawing
    /// from [`Self::particles`]) run after it.
    pub fn submit_frame(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
    ) -> Result<bool, GpuError> {
        if self.pipeline.flight.is_none() {
            let commands = self.record_frame(device, queue)?;
            self.launch(device, queue, commands)?;
            return Ok(true);
        }
        if self.pipeline.ahead.is_some() {
            return Ok(false);
        }
        // Emitters plan from the live count, which the frame in flight may change.
        let recorded = if self.emit.is_some() {
            None
        } else {
            self.record_ahead(device, queue)
        };
        self.pipeline.ahead = Some(Ahead { recorded });
        Ok(true)
    }

    /// Collects the frame in flight if it has finished, without waiting: polls `device`
    /// (`PollType::Poll`), and if the frame's block is mapped returns its statistics (`wall_ms`:
    /// from its submission to this collection) and submits the frame requested after it. `None`
    /// while it runs, and when nothing is in flight. Errors are [`Self::frame`]'s, for the frame
    /// collected or (on the next call) for planning the one after it.
    pub fn poll_frame(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
    ) -> Result<Option<FrameStats>, GpuError> {
        if let Some(e) = self.pipeline.deferred.take() {
            return Err(e);
        }
        let Some(flight) = &self.pipeline.flight else {
            return Ok(None);
        };
        device
            .poll(wgpu::PollType::Poll)
            .map_err(|e| GpuError::DeviceLost(format!("while polling: {e}")))?;
        match flight.state.load(Ordering::Acquire) {
            PENDING => return Ok(None),
            MAPPED => {}
            _ => {
                self.pipeline = FramePipeline::default();
                return Err(GpuError::Readback {
                    buffer: "surge.frame_rows_staging".into(),
                    reason: "mapping the frame block failed".into(),
                });
            }
        }
        let submitted = flight.submitted;
        self.pipeline.flight = None;
        let collected = self
            .read_frame_block()
            .and_then(|words| self.frame_block_stats(&words));
        let mut stats = match collected {
            Ok(s) => s,
            Err(e) => {
                self.pipeline.ahead = None;
                return Err(e);
            }
        };
        stats.wall_ms = submitted.elapsed().as_secs_f64() * 1e3;
        if let Some(ahead) = self.pipeline.ahead.take()
            && let Err(e) = self.launch_ahead(device, queue, ahead)
        {
            self.pipeline.deferred = Some(e);
        }
        Ok(Some(stats))
    }

    /// Blocks until every frame requested with [`Self::submit_frame`] has run and returns their
    /// statistics, oldest first (for shutdown, a reset, or a blocking call after non-blocking
    /// ones).
    pub fn wait_frames(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
    ) -> Result<Vec<FrameStats>, GpuError> {
        let mut done = Vec::new();
        while self.pipeline.flight.is_some() || self.pipeline.deferred.is_some() {
            if let Some(s) = self.poll_frame(device, queue)? {
                done.push(s);
                continue;
            }
            device
                .poll(wgpu::PollType::wait_indefinitely())
                .map_err(|e| GpuError::DeviceLost(format!("while waiting for frames: {e}")))?;
        }
        Ok(done)
    }

    /// Frames requested with [`Self::submit_frame`] and not collected yet (0, 1 or 2).
    pub fn frames_in_flight(&self) -> u32 {
        u32::from(self.pipeline.flight.is_some()) + u32::from(self.pipeline.ahead.is_some())
    }

    /// How many frames recorded ahead by [`Self::submit_frame`] had to be recorded again because
    /// the frame before them changed their plan (a new substep count, iteration cap or live
    /// count).
    pub fn rerecorded_frames(&self) -> u32 {
        self.pipeline.rerecorded
    }

    /// How many frames were submitted as [`Self::submit_frame`] recorded them ahead, while the
    /// frame before them ran.
    pub fn frames_recorded_ahead(&self) -> u32 {
        self.pipeline.reused
    }

    /// [`GpuError::Unsupported`] while frames of [`Self::submit_frame`] are in flight (the
    /// blocking calls would read and write the state they are about to change).
    pub(super) fn check_no_frame_in_flight(&self) -> Result<(), GpuError> {
        if self.frames_in_flight() > 0 || self.pipeline.deferred.is_some() {
            return Err(GpuError::Unsupported(
                "a blocking frame while non-blocking frames are in flight: collect them first (poll_frame or wait_frames)",
            ));
        }
        Ok(())
    }

    /// Plans and records the next frame into a command buffer of its own (validation errors are
    /// returned).
    fn record_frame(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
    ) -> Result<wgpu::CommandBuffer, GpuError> {
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let recorded = self.begin_frame(queue).map(|n| {
            let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("surge.frame"),
            });
            for _ in 0..n {
                self.step(&mut encoder);
            }
            self.end_frame(&mut encoder);
            encoder.finish()
        });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(GpuError::Validation(e.to_string()));
        }
        recorded
    }

    /// Records the frame after the one in flight, planned as if that one changed nothing the plan
    /// reads (its index and time advanced). The state the collection of the frame in flight
    /// needs is put back. `None` when it cannot be recorded now (it will be when it is
    /// collected).
    fn record_ahead(&mut self, device: &wgpu::Device, queue: &wgpu::Queue) -> Option<Recorded> {
        let saved = (
            self.frame,
            self.time,
            self.substeps_planned,
            self.substeps_recorded,
            self.params,
            self.gate_plan.clone(),
        );
        self.frame += 1;
        self.time = f64::from(self.frame) / self.scene.time.fps;
        let commands = self.record_frame(device, queue);
        let plan = FramePlan {
            substeps: self.substeps_recorded,
            pressure_iterations: self.recorded_iterations,
            viscosity_iterations: self.viscosity_recorded,
            particle_count: self.particle_count,
        };
        let params = self.params;
        (
            self.frame,
            self.time,
            self.substeps_planned,
            self.substeps_recorded,
            self.params,
            self.gate_plan,
        ) = saved;
        Some(Recorded {
            commands: commands.ok()?,
            plan,
            params,
        })
    }

    /// Submits the frame requested after the one just collected: as recorded ahead if its plan
    /// holds, else recorded again now.
    fn launch_ahead(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        ahead: Ahead,
    ) -> Result<(), GpuError> {
        let truth = FramePlan {
            substeps: self.plan_substeps()?,
            pressure_iterations: self.recorded_iterations,
            viscosity_iterations: self.viscosity_recorded,
            particle_count: self.particle_count,
        };
        let commands = match ahead.recorded {
            Some(r) if r.plan == truth => {
                self.pipeline.reused += 1;
                self.substeps_planned = r.plan.substeps;
                self.substeps_recorded = r.plan.substeps;
                self.params = r.params;
                r.commands
            }
            stale => {
                self.pipeline.rerecorded += u32::from(stale.is_some());
                self.record_frame(device, queue)?
            }
        };
        self.launch(device, queue, commands)
    }

    /// Submits a frame's commands and starts mapping its block.
    fn launch(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        commands: wgpu::CommandBuffer,
    ) -> Result<(), GpuError> {
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        queue.submit([commands]);
        let state = Arc::new(AtomicU8::new(PENDING));
        let flag = Arc::clone(&state);
        self.frame_staging
            .slice(..)
            .map_async(wgpu::MapMode::Read, move |r| {
                flag.store(if r.is_ok() { MAPPED } else { FAILED }, Ordering::Release);
            });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(GpuError::Validation(e.to_string()));
        }
        self.pipeline.flight = Some(InFlight {
            state,
            submitted: Instant::now(),
        });
        Ok(())
    }
}
