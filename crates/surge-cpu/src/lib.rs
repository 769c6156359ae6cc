//! Surge's CPU backend: every pass of the PIC/FLIP step (docs/ARCHITECTURE.md, "The step") as plain
//! Rust, parallel with rayon where it pays and independent of the thread count.
//!
//! Each pass is a free function in its own module with explicit inputs and outputs, so that it reads
//! next to its WGSL twin and serves as the reference the GPU backend is tested against.
//! [`CpuSimulation`] strings them together into substeps and frames.

pub mod advect;
pub mod bin;
pub mod boundary;
pub mod classify;
pub mod divergence;
pub mod emit;
pub mod extrapolate;
pub mod field;
pub mod forces;
pub mod g2p;
pub mod ghost;
pub mod interp;
pub mod kernel;
pub mod p2g;
pub mod pressure;
pub mod project;
pub mod reorder;
pub mod seed;
mod sim;
pub mod solid;
pub mod tension;
pub mod viscosity;
pub mod volume;

pub use sim::{
    CpuError, CpuSimulation, MAX_SUBSTEPS_PER_FRAME, PASSES, ParticleBuffers, RUNAWAY_CELLS,
    SubstepStats, runaway_speed,
};
