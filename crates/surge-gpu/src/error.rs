//! Errors of the GPU backend.

/// What can go wrong on the GPU side.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum GpuError {
    /// No adapter could be found.
    #[error(
        "no GPU adapter found: install a Vulkan driver (Debian/Ubuntu: apt-get install mesa-vulkan-drivers libvulkan1), or use --backend cpu"
    )]
    NoAdapter,
    /// `WGPU_ADAPTER_NAME` names no adapter.
    #[error("no GPU adapter's name contains WGPU_ADAPTER_NAME={0:?} (`surge info` lists them)")]
    NoMatchingAdapter(String),
    /// The adapter refused to create a device.
    #[error("cannot create a device on {adapter}: {reason}")]
    Device {
        /// Adapter name.
        adapter: String,
        /// wgpu's message.
        reason: String,
    },
    /// The scene, or Surge's pipelines, need more than the device allows: a wgpu limit named by
    /// `what` (`max_storage_buffers_per_shader_stage`, `max_storage_buffer_binding_size`, …; see
    /// [`crate::required_limits`]) or another bound.
    #[error("Surge needs {need} but the device allows {limit} ({what})")]
    Limit {
        /// Which limit (wgpu's name of it where it is a device limit).
        what: &'static str,
        /// The scene's need, with units.
        need: String,
        /// The device's limit, with units.
        limit: String,
    },
    /// The device was lost or a submission failed.
    #[error("GPU device lost or failed: {0}")]
    DeviceLost(String),
    /// Mapping a buffer for readback failed.
    #[error("reading back `{buffer}` failed: {reason}")]
    Readback {
        /// Buffer label.
        buffer: String,
        /// wgpu's message.
        reason: String,
    },
    /// `GpuSimulation::move_obstacle` was given an obstacle the scene does not have.
    #[error("cannot move obstacle {index}: the scene has {count} obstacles")]
    NoObstacle {
        /// The index asked for.
        index: usize,
        /// Obstacles in the scene.
        count: usize,
    },
    /// `GpuSimulation::add_particles` was given particles it cannot add (the message says why).
    #[error("cannot add particles: {0}")]
    InvalidParticles(String),
    /// The scene is invalid.
    #[error("invalid scene: {0}")]
    InvalidScene(String),
    /// The simulation became unstable (NaN/Inf, runaway time step).
    #[error("simulation unstable at frame {frame}, substep {substep}, after pass `{pass}`: {what}")]
    Unstable {
        /// Frame being computed.
        frame: u32,
        /// Substep within the frame (0-based).
        substep: u32,
        /// The check point that detected it ([`crate::CHECK_PASSES`], or `cfl` for a step
        /// that would need more than the substep cap).
        pass: &'static str,
        /// What was seen.
        what: String,
    },
    /// The scene uses a feature the GPU backend cannot run yet (see [`crate::check_supported`]).
    #[error("{0} is not supported by the GPU backend yet; run with --backend cpu")]
    Unsupported(&'static str),
    /// The emitters would take the particles beyond `solver.max_particles` (as on the CPU backend).
    #[error(
        "solver.max_particles = {max} is full at frame {frame}, t = {time:.6} s: the emitters would make {needed} particles; raise solver.max_particles"
    )]
    ParticlesFull {
        /// The capacity.
        max: u64,
        /// Frame being computed.
        frame: u32,
        /// Simulated time at the end of the substep that overflowed, seconds.
        time: f64,
        /// Particles there would have been.
        needed: u64,
    },
    /// [`crate::Pipelines`] made on one device were given to a simulation on another.
    #[error("the shared pipelines were made on another device than the simulation's")]
    OtherDevice,
    /// wgpu rejected a call (shader, pipeline or command validation).
    #[error("GPU validation error: {0}")]
    Validation(String),
    /// Rendering a preview image failed (waiting for the GPU or mapping the image).
    #[error("rendering failed: {0}")]
    Render(String),
}
