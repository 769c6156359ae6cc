//! The profiled frame: [`GpuSimulation::profile_frame`], per-pass times from GPU timestamp
//! queries where the device has them ([`crate::timestamps`]), else from one submission per pass.

use std::time::Instant;

use surge_core::FrameStats;

use super::{GPU_PASSES, GpuPass, GpuSimulation};
use crate::GpuError;
use crate::timestamps::{Encoder, PassTimer, TimedEncoder};

impl GpuSimulation {
    /// Simulates the next frame like [`Self::frame`] (same results to the bit) and returns its
    /// statistics with `pass_ms`: milliseconds per entry of [`GPU_PASSES`], summed over the
    /// frame's substeps, measured as [`crate::timestamps::PassTiming::of`]`(device)` says.
    ///
    /// With `TIMESTAMP_QUERY` the frame is one command buffer, as in [`Self::frame`], with GPU
    /// timestamp pairs around each pass (`TIMESTAMP_QUERY_INSIDE_ENCODERS`) or each of its
    /// compute passes; the queries exist only in this call. Without it, every pass of every
    /// substep is its own submission, waited for and timed on the host clock, so each pass
    /// includes a submit-and-wait round trip. Request [`crate::timestamps::TIMESTAMP_FEATURES`]
    /// when creating the device to get timestamps; use [`Self::frame`] for production stepping.
    pub fn profile_frame(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
    ) -> Result<FrameStats, GpuError> {
        match PassTimer::new(device) {
            Some(timer) => self.profile_frame_timestamps(device, queue, timer),
            None => self.profile_frame_submissions(device, queue),
        }
    }

    /// [`Self::profile_frame`] with timestamp queries: one encoder, one submission, one wait.
    fn profile_frame_timestamps(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        mut timer: PassTimer,
    ) -> Result<FrameStats, GpuError> {
        let start = Instant::now();
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let substeps = self.begin_frame(queue)?;
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("surge.profile_frame"),
        });
        {
            let mut timed = TimedEncoder::new(&mut encoder, Some(&mut timer));
            for _ in 0..substeps {
                self.step(&mut timed);
            }
        }
        self.end_frame(&mut encoder);
        let mut readback = timer.resolve(&mut encoder);
        queue.submit([encoder.finish()]);
        readback.map();
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(GpuError::Validation(e.to_string()));
        }
        let mut stats = self.finish_frame(device)?;
        stats.wall_ms = start.elapsed().as_secs_f64() * 1e3;
        let ms = readback.pass_ms(device, queue.get_timestamp_period(), GPU_PASSES.len())?;
        stats.pass_ms = GPU_PASSES.iter().copied().zip(ms).collect();
        Ok(stats)
    }

    /// [`Self::profile_frame`] without timestamp queries: one submission and wait per pass.
    fn profile_frame_submissions(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
    ) -> Result<FrameStats, GpuError> {
        let start = Instant::now();
        let substeps = self.begin_frame(queue)?;
        let mut ms = [0.0f64; GPU_PASSES.len()];
        for _ in 0..substeps {
            for (pass, total) in GpuPass::ALL.into_iter().zip(ms.iter_mut()) {
                let t0 = Instant::now();
                let mut encoder = device.create_command_encoder(&Default::default());
                self.record_pass(&mut encoder.timed(), pass);
                let index = queue.submit([encoder.finish()]);
                device
                    .poll(wgpu::PollType::Wait {
                        submission_index: Some(index),
                        timeout: None,
                    })
                    .map_err(|e| GpuError::DeviceLost(e.to_string()))?;
                *total += t0.elapsed().as_secs_f64() * 1e3;
            }
            self.permuted |= self.reorders();
            self.substeps_recorded += 1;
        }
        let mut encoder = device.create_command_encoder(&Default::default());
        self.end_frame(&mut encoder);
        queue.submit([encoder.finish()]);
        let mut stats = self.finish_frame(device)?;
        stats.wall_ms = start.elapsed().as_secs_f64() * 1e3;
        stats.pass_ms = GPU_PASSES.iter().copied().zip(ms).collect();
        Ok(stats)
    }
}
