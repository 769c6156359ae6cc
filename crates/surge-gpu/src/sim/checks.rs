//! Instability checks of the GPU step, and the test-only fault that exercises them.
//!
//! The step checks itself on the GPU, inside the substep, with no readback of its own: advection
//! flags a NaN/Inf position, the pressure solve a NaN/Inf residual, G2P a NaN/Inf velocity or a
//! speed beyond the runaway bound [`surge_core::timestep::runaway_speed`] (`RUNAWAY_CELLS · cfl · Δx
//! / Δt`, the bound both backends use, set per frame in the parameter block), and the end-of-frame max-speed
//! reduction a NaN/Inf velocity. Each sets a flag word of the status block and, first writer
//! only, the code of its check point ([`CHECK_PASSES`]); every substep copies the flags into its
//! row of the frame block, so the host, at the frame's one wait, finds the first substep whose
//! row has a flag and names frame, substep and pass ([`GpuSimulation::instability`]).
//!
//! The fault ([`GpuSimulation::poison_velocity`], the CLI's `SURGE_TEST_POISON`): before G2P of
//! the chosen substep a copy puts a particle's original index and a velocity into status words
//! 8..11, G2P writes that velocity for that particle (and checks it like any other), and a clear
//! after G2P removes it, so the real checks catch it in that substep. Only that substep runs the
//! G2P variant that reads those words (`FAULT_HOOK` in `g2p.wgsl`); every other G2P, and every G2P
//! of a run without a fault, is built without the hook and reads nothing more per particle.

use std::sync::Arc;

use glam::Vec3;

use super::{GpuSimulation, MAX_SUBSTEPS_PER_FRAME, VISCOSITY_WORD};
use crate::GpuError;
use crate::kernel::ComputeKernel;
use crate::timestamps::TimedEncoder;

/// Check points of the GPU step by code (`PASS_*` in `shaders/shared/common.wgsl`; 0: none).
pub const CHECK_PASSES: [&str; 5] = ["", "advect", "pressure", "g2p", "max_speed"];

/// Status word of the first failed check's code (`STATUS_FIRST_PASS`).
const STATUS_FIRST_PASS: usize = 6;
/// Status word of the largest runaway speed's f32 bits (`STATUS_RUNAWAY_SPEED`).
const STATUS_RUNAWAY_SPEED: usize = 7;
/// Byte offset of the fault record in the status block (`STATUS_FAULT`, 4 words).
const FAULT_OFFSET: u64 = 8 * 4;
/// Bits of the flag word (`FLAG_NAN`, `FLAG_RUNAWAY`).
const FLAG_NAN: u32 = 1;
const FLAG_RUNAWAY: u32 = 2;

/// A planned fault: frame (1-based), substep, the 16-byte record G2P reads, and the G2P variant
/// that reads it ([`crate::passes::g2p::G2pPass::with_fault_hook`]), run in that substep only.
pub(super) struct Fault {
    frame: u32,
    substep: u32,
    record: wgpu::Buffer,
    pub(super) g2p: Arc<ComputeKernel>,
}

impl GpuSimulation {
    /// Test-only fault injection: in substep `substep` (0-based) of frame `frame`, G2P gives the
    /// particle of original index `particle` the velocity `velocity` (NaN, or a huge finite one
    /// for the runaway bound), so tests can check that the GPU's checks catch it in that substep
    /// and name frame, substep and pass (`g2p`), as on the CPU backend
    /// (`surge_cpu::CpuSimulation::poison_velocity_with`).
    #[doc(hidden)]
    pub fn poison_velocity(
        &mut self,
        device: &wgpu::Device,
        frame: u32,
        substep: u32,
        particle: u32,
        velocity: Vec3,
    ) {
        let words = [
            particle.wrapping_add(1),
            velocity.x.to_bits(),
            velocity.y.to_bits(),
            velocity.z.to_bits(),
        ];
        let record = crate::alloc::buffer_init(
            device,
            &wgpu::util::BufferInitDescriptor {
                label: Some("surge.fault"),
                contents: bytemuck::cast_slice(&words),
                usage: wgpu::BufferUsages::COPY_SRC,
            },
        );
        let g2p = self.pipelines.g2p_fault_hook();
        self.fault = Some(Fault {
            frame,
            substep,
            record,
            g2p,
        });
    }

    /// The fault for the substep being recorded, if one is planned there.
    pub(super) fn fault_now(&self) -> Option<&Fault> {
        self.fault
            .as_ref()
            .filter(|f| f.frame == self.frame + 1 && f.substep == self.substeps_recorded)
    }

    /// G2P of the substep fault `f` is planned in: arm its record, run the hooked G2P variant,
    /// disarm.
    pub(super) fn record_faulted_g2p(&self, f: &Fault, encoder: &mut TimedEncoder<'_>) {
        encoder.copy_buffer_to_buffer(&f.record, 0, &self.scratch.status, FAULT_OFFSET, 16);
        f.g2p.record_chunks(encoder, &self.bind.g2p);
        encoder.clear_buffer(&self.scratch.status, FAULT_OFFSET, Some(16));
    }

    /// The frame's first instability from the frame block `words` (rows, then `status`): the
    /// first substep whose row has a flag, the earliest check point that failed in it (advect,
    /// viscosity, pressure, G2P in step order), and what was seen; `None` when the frame is sound.
    pub(super) fn instability(
        &self,
        frame: u32,
        words: &[u32],
        status: &[u32],
    ) -> Option<GpuError> {
        let row_words = (self.row / 4) as usize;
        let first_pass = CHECK_PASSES
            .get(status[STATUS_FIRST_PASS] as usize)
            .copied()
            .unwrap_or("");
        let speed = f32::from_bits(status[STATUS_RUNAWAY_SPEED]);
        let bound = self.params.runaway_speed;
        // The first flagged particle (by original index) as of a row's substep.
        let particle_what = |flags: u32, particle: u32| {
            if flags & FLAG_NAN != 0 {
                format!("particle {particle} has a NaN/Inf position or velocity")
            } else {
                debug_assert!(flags & FLAG_RUNAWAY != 0);
                format!(
                    "particle {particle} has a speed (up to {speed:.4e} m/s) beyond the runaway \
                     bound {bound:.4e} m/s ({} cells per substep)",
                    surge_core::timestep::RUNAWAY_CELLS
                )
            }
        };
        let recorded = self.substeps_recorded.min(MAX_SUBSTEPS_PER_FRAME) as usize;
        for s in 0..recorded {
            let row = &words[s * row_words..][..row_words];
            let pressure_bad = !f32::from_bits(row[1]).is_finite() || row[5] != 0;
            let viscosity_bad =
                self.viscosity.is_some() && !f32::from_bits(row[VISCOSITY_WORD + 1]).is_finite();
            let particles_bad = row[4] != 0;
            if !(pressure_bad || viscosity_bad || particles_bad) {
                continue;
            }
            // Several checks may have failed in this substep: the earliest in step order names
            // it. The GPU's own first-writer code covers advect, pressure and G2P; the viscosity
            // residual is checked here, between advection and the pressure solve.
            let unstable = |pass: &'static str, what: String| GpuError::Unstable {
                frame,
                substep: s as u32,
                pass,
                what,
            };
            // The first-writer code is this substep's when the GPU flagged something in it.
            let gpu_pass = if particles_bad || row[5] != 0 {
                first_pass
            } else {
                ""
            };
            let pass = match gpu_pass {
                "advect" => "advect",
                _ if viscosity_bad => "viscosity",
                "" if pressure_bad => "pressure",
                "" => "g2p",
                p => p,
            };
            return Some(match pass {
                "viscosity" => unstable(pass, "the viscosity solve diverged (NaN residual)".into()),
                "pressure" => unstable(pass, "the pressure solve diverged (NaN residual)".into()),
                _ => unstable(pass, particle_what(row[4], row[6])),
            });
        }
        if status[0] != 0 {
            // Flagged after the last substep's row: the end-of-frame max-speed reduction.
            return Some(GpuError::Unstable {
                frame,
                substep: self.substeps_recorded.saturating_sub(1),
                pass: "max_speed",
                what: particle_what(status[0], status[2]),
            });
        }
        None
    }
}
