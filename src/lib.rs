//! Surge: a cross-vendor PIC/FLIP liquid simulator.
//!
//! This facade re-exports the workspace's library crates as modules, so that a program embedding
//! Surge depends on one crate:
//!
//! - [`core`]: the scene model, its validation and the scene file (`surge_core`);
//! - [`cpu`]: the CPU backend, [`cpu::CpuSimulation`] (`surge_cpu`);
//! - [`gpu`]: the wgpu backend, [`gpu::GpuSimulation`] (`surge_gpu`);
//! - [`io`]: PLY frames, `stats.jsonl` and atomic output (`surge_io`);
//! - [`bake`]: a whole bake as `surge run` does it (backend choice, frame output, meshes,
//!   checkpoints), shared by the command line and the Python bindings (`crates/surge-py`).
//!
//! ```no_run
//! use surge::{core::Scene, cpu::CpuSimulation, io::OutputDir};
//!
//! # fn main() -> anyhow::Result<()> {
//! let scene = Scene::dam_break();
//! let out = OutputDir::create("out")?;
//! let mut sim = CpuSimulation::new(&scene)?;
//! for frame in 1..=scene.time.frames {
//!     sim.advance_frame()?;
//!     out.write_frame(frame, sim.positions(), sim.velocities(), "")?;
//! }
//! # Ok(())
//! # }
//! ```
//!
//! The `surge` command line (`surge run`, `surge check`, `surge info`) is described in README.md.

// Naming a re-export `core` shadows the `core` crate for relative paths in this file only; nothing
// here uses it, and `::core` (what macros expand to) is unaffected.
pub use surge_core as core;
pub use surge_cpu as cpu;
pub use surge_gpu as gpu;
pub use surge_io as io;

/// Prints a line to stdout, ignoring a closed pipe (`surge mesh | head -1` must not panic).
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout().lock(), $($arg)*);
    }};
}

pub mod bake;
// The command line's own parts that a bake needs; public for the `surge` binary only.
#[doc(hidden)]
pub mod checkpoint;
#[doc(hidden)]
pub mod limits;
#[doc(hidden)]
pub mod mesh;
pub mod runtime_dir;
