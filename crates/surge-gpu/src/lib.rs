//! Surge's GPU backend: every pass of the PIC/FLIP step (docs/ARCHITECTURE.md, "The step") as a
//! WGSL compute shader from `shaders/`, run through wgpu on Vulkan, Metal, DX12 and lavapipe alike.
//!
//! The library borrows the caller's `Device` and `Queue` and never owns them; [`GpuContext::headless`]
//! creates a device of its own for the CLI and the tests. An app creates its device with
//! [`required_limits`] (or [`required_limits_for_scene`]) and [`required_features`]; a device short
//! of them is refused with [`GpuError::Limit`] naming the limit, before anything is created. The
//! compiled pipelines of a device ([`Pipelines`]) are shared by every simulation built with
//! [`GpuSimulation::with_pipelines`], so a second simulation or a reset compiles nothing.
//!
//! Buffers live in three sets ([`buffers::ParticleBuffers`], [`buffers::FieldBuffers`],
//! [`buffers::ScratchBuffers`]); each pass is a small struct holding only its pipelines
//! ([`kernel::ComputeKernel`]), in [`passes`].
//!
//! Particle order: with one particle chunk the simulation keeps the particles sorted by cell in
//! its buffers ([`passes::reorder`]; [`GpuSimulation::set_reorder`] turns it off), which changes
//! no result. Frames ([`readback::FrameRing`]), [`GpuSimulation::read_particles`] and the
//! statistics use the original order; [`GpuSimulation::ids`] maps the buffers' slots to it. The
//! step's sync points are described in `sim.rs` (see [`GpuSimulation`]).
//!
//! [`surface`] reconstructs the liquid surface (a particle level set meshed by marching
//! tetrahedra) from the simulation's particle buffer, the twin of `surge_io::surface`.

pub mod alloc;
pub mod bandwidth;
pub mod buffers;
mod context;
mod error;
pub mod kernel;
pub mod limits;
pub mod memory;
mod params;
pub mod passes;
mod pipelines;
pub mod readback;
pub mod render;
pub mod shader;
mod sim;
mod support;
pub mod surface;
pub mod testing;
pub mod timestamps;

pub use context::GpuContext;
pub use error::GpuError;
pub use limits::{instance_flags, required_features, required_limits, required_limits_for_scene};
pub use params::gpu_params;
pub use pipelines::Pipelines;
pub use sim::{
    CHECK_PASSES, DispatchCounts, GPU_PASSES, GpuPass, GpuSimulation, MAX_SUBSTEPS_PER_FRAME,
};
pub use support::{check_supported, unsupported_feature};
