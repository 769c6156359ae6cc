//! Surge's GPU backend: every pass of the PIC/FLIP step (docs/ARCHITECTURE.md, "The step") as a
//! WGSL compute shader from `shaders/`, run through wgpu on Vulkan, Metal, DX12 and lavapipe alike.
//!
//! The library borrows the caller's `Device` and `Queue` and never owns them; [`GpuContext::headless`]
//! creates a device of its own for the CLI and the tests. An app creates its device with
//! [`required_limits`] (or [`required_limits_for_scene`]) and [`required_features`]; a device short
//! of them is refused with [`GpuError::Limit`] naming the limit, before anything is created. The
//! compiled pipelines of a device ([`Pipelines`]) are shared by every simulation built with
//! [`GpuSimulation::with_pipelines`], so a second simulation or a reset compiles nothing. An app
//! that has a raw Vulkan instance and device rather than wgpu's hands them over with `vulkan`
//! (native targets: `vulkan::context_from_raw`), which gives the particle buffers as `VkBuffer`s.
//!
//! # The public API
//! An embedding app uses [`GpuSimulation`] (created, stepped, read and reset; `step` and
//! `end_frame` take any [`timestamps::Encoder`], a plain `wgpu::CommandEncoder` included),
//! [`Pipelines`], [`GpuContext`], [`GpuError`], the limits functions above and
//! [`instance_flags`], the particle chunk views it draws from ([`ParticleChunk`], through
//! [`GpuSimulation::particles`]) and the frame readback ([`readback`]). The `surge` command line
//! also uses [`memory`] (the device memory estimate), [`render`], [`surface`], [`timestamps`] and
//! the copy bandwidth ([`measure_copy_bandwidth`]); [`Sizes`] is the buffer sizing behind
//! [`memory`] and the chunking, with which `surge bench` checks that a case fits the device.
//!
//! Everything else is internal: the three buffer sets (`buffers`: particle, field and scratch),
//! one small struct per pass holding only its pipelines (`kernel::ComputeKernel`, in `passes`),
//! the shader sources (`shader`), the limits tables (`limits`) and the buffer accounting
//! (`alloc`). The `testing` feature makes those modules public, with the test helpers in
//! `testing` (the tests' devices, uploads, blocking reads); this crate's tests and examples turn it
//! on through a dev-dependency on the crate itself. No production path calls test code.
//!
//! Particle order: with one particle chunk the simulation keeps the particles sorted by cell in
//! its buffers (the `reorder` pass; [`GpuSimulation::set_reorder`] turns it off), which changes
//! no result. Frames ([`readback::FrameRing`]), [`GpuSimulation::read_particles`] and the
//! statistics use the original order; [`GpuSimulation::ids`] maps the buffers' slots to it. The
//! step's sync points are described in `sim.rs` (see [`GpuSimulation`]).
//!
//! [`surface`] reconstructs the liquid surface (a particle level set meshed by marching
//! tetrahedra) from the simulation's particle buffer, the twin of `surge_io::surface`.

// The public API, what an embedding app or the `surge` command line uses: the simulation and its
// pipelines and device, the errors, the limits functions, the particle chunk views and frame
// readback, the surface reconstruction, the renderer and the pass timing.
mod context;
mod error;
pub mod live;
pub mod memory;
mod pipelines;
pub mod readback;
pub mod render;
mod sim;
mod support;
pub mod surface;
pub mod timestamps;
mod transfer;
// Surge on an app's own Vulkan device (raw handles), the only module allowed `unsafe`.
#[cfg(not(target_arch = "wasm32"))]
pub mod vulkan;

// Internals: public only with the `testing` feature, for the twin tests, the examples and tools
// that drive single passes, buffers and shaders. Nothing outside this crate needs them otherwise.
// Without the feature, what only the tests use (their helpers, the solver words they decode) is
// unused, hence `allow(dead_code)` there; the feature builds (clippy --all-targets, the tests)
// still report dead private code.
macro_rules! internal {
    ($($name:ident),* $(,)?) => {
        $(
            #[cfg(feature = "testing")]
            pub mod $name;
            #[cfg(not(feature = "testing"))]
            #[allow(dead_code)]
            mod $name;
        )*
    };
}
internal!(alloc, bandwidth, buffers, kernel, limits, passes, shader);
mod params;
#[cfg(any(test, feature = "testing"))]
pub mod testing;

pub use bandwidth::{CopyBandwidth, MAX_COPY_BYTES, copy_buffer_bytes, measure_copy_bandwidth};
pub use buffers::{ParticleChunk, Sizes};
pub use context::GpuContext;
pub use error::GpuError;
pub use limits::{
    PassSet, instance_flags, required_features, required_limits, required_limits_for_scene,
};
#[cfg(feature = "testing")]
pub use params::gpu_params;
pub use pipelines::Pipelines;
pub use sim::{
    CHECK_PASSES, DispatchCounts, GPU_PASSES, GpuPass, GpuSimulation, MAX_SUBSTEPS_PER_FRAME,
};
pub use support::{check_supported, unsupported_feature};

use shader::{pass_module, shader_source};
